//! The stage loop in one process over local::Service: stamps, seq gaps, Health, deadlines,
//! shutdown.

use clearance_messages::{
    geometry::VALID, health::fault, monotonic_ns, reason, services, ArmState, Clearance, Health,
    SourceKind, Stage as StageId, StageHealth, StageStatus,
};
use clearance_runtime::{
    config::unique_suffix, create_node, run_stage, Input, Isolation, Output, Shutdown, Stage,
    StageSettings,
};
use iceoryx2::prelude::*;
use std::time::Duration;

/// A stage that reports q[0] as the axis distance, invalid in -> invalid out.
struct Echo;

impl Stage for Echo {
    type In = ArmState;
    type Out = Clearance;
    const STAGE: StageId = StageId::Distance;
    const INPUT: &'static str = services::ARM_STATE;
    const OUTPUT: &'static str = services::CLEARANCE;

    fn process(&mut self, s: &ArmState) -> Clearance {
        let mut c = Clearance::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
        if s.is_valid() {
            c.axis.distance_m = s.q[0];
            c.flags = VALID;
        }
        c
    }
}

fn state(seq: u64, q0: f64) -> ArmState {
    let mut s = ArmState::empty(seq, SourceKind::Mock);
    s.q = [0.0; 14];
    s.q[0] = q0;
    s.dq = [0.0; 14];
    s.t_acquired_ns = monotonic_ns();
    s.stamps.acquire_ns = s.t_acquired_ns;
    s.validate(true);
    s
}

#[test]
fn stage_loop_stamps_flags_and_stops() {
    let iso = Isolation {
        prefix: Some(format!("rt{}_", unique_suffix())),
        root: None,
    };
    let cfg = iso.iox_config().unwrap();
    let shutdown = Shutdown::new();
    let settings = StageSettings {
        input_deadline_ms: 30,
        tick_ms: 5,
        health_stage: "acquire".into(),
        ..StageSettings::default()
    };

    let node = create_node::<local::Service>("test_driver", &cfg).unwrap();
    let out = Input::<local::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let arm = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let health = Output::<local::Service, Health>::open(&node, services::HEALTH).unwrap();

    let (cfg2, sd2, set2) = (cfg.clone(), shutdown.clone(), settings.clone());
    let worker = std::thread::spawn(move || {
        let node = create_node::<local::Service>("echo_stage", &cfg2).unwrap();
        run_stage(&node, &mut Echo, &set2, &sd2)
    });
    assert!(arm.wait_for_subscribers(1, Duration::from_secs(5)));
    assert!(health.wait_for_subscribers(1, Duration::from_secs(5)));

    let recv = || {
        out.recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("an output")
    };
    for seq in 1..=50 {
        arm.publish(state(seq, seq as f64)).unwrap();
        let c = recv();
        assert_eq!(c.seq, seq);
        assert!(c.is_valid());
        assert_eq!(c.axis.distance_m, seq as f64);
        assert!(c.stamps.distance_ns >= c.stamps.acquire_ns && c.stamps.acquire_ns > 0);
    }
    // Invalid in, invalid out with the reason.
    let mut bad = state(51, 0.0);
    bad.q[2] = f64::NAN;
    bad.validate(true);
    arm.publish(bad).unwrap();
    let c = recv();
    assert!(!c.is_valid());
    assert_eq!(
        c.reason & reason::JOINTS_NOT_FINITE,
        reason::JOINTS_NOT_FINITE
    );

    // A gap: 52..54 never sent.
    arm.publish(state(55, 1.0)).unwrap();
    let c = recv();
    assert_eq!(c.seq, 55);
    assert_ne!(c.reason & reason::SEQ_GAP, 0);
    assert!(!c.is_valid());

    // Health: acquire restarting -> UPSTREAM_DOWN on outputs; alive again -> clear.
    let mut h = Health::EMPTY;
    h.seq = 1;
    h.stages[0] = StageHealth::new("acquire");
    h.stages[0].status = StageStatus::Restarting as u8;
    h.stages[0].faults = fault::RESTARTING;
    h.stage_count = 1;
    health.publish(h).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    arm.publish(state(56, 1.0)).unwrap();
    let c = recv();
    assert_ne!(c.reason & reason::UPSTREAM_DOWN, 0);
    h.seq = 2;
    h.stages[0].status = StageStatus::Alive as u8;
    h.stages[0].faults = 0;
    health.publish(h).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    arm.publish(state(57, 1.0)).unwrap();
    let c = recv();
    assert!(c.is_valid(), "{c:?}");

    // Silence longer than the deadline: nothing is published, the miss is counted.
    std::thread::sleep(Duration::from_millis(100));
    assert!(out
        .recv_timeout(Duration::from_millis(1))
        .unwrap()
        .is_none());
    // A restarted source (seq from 1 again) is a new stream, not a gap.
    arm.publish(state(1, 2.0)).unwrap();
    let c = recv();
    assert!(c.is_valid());

    shutdown.request();
    let summary = worker.join().unwrap().unwrap();
    assert_eq!(summary.received, 55);
    assert_eq!(summary.published, 55);
    assert_eq!(summary.seq_gaps, 1);
    assert_eq!(summary.source_restarts, 1);
    assert!(summary.deadline_misses >= 1, "{summary:?}");
}

/// A stopped upstream is told from a silent one by its publisher being gone (the stage logs
/// the first at info, the second as a missed deadline).
#[test]
fn an_input_sees_its_publisher_come_and_go() {
    let iso = Isolation {
        prefix: Some(format!("rp{}_", unique_suffix())),
        root: None,
    };
    let cfg = iso.iox_config().unwrap();
    let node = create_node::<local::Service>("pub_count", &cfg).unwrap();
    let input = Input::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    assert_eq!(input.publishers(), 0);
    let output = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    assert_eq!(input.publishers(), 1);
    drop(output);
    assert_eq!(input.publishers(), 0);
}
