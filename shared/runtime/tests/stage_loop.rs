//! The stage loop in one process over local::Service: stamps, seq gaps, Health, deadlines,
//! shutdown.

mod common;
use clearance_messages::{
    geometry::VALID, health::fault, monotonic_ns, reason, services, ArmState, Clearance, Health,
    SourceKind, Stage as StageId, StageHealth, StageStatus,
};
use clearance_runtime::{
    create_node, run_stage, Anticipation, Input, Output, Shutdown, Stage, StageSettings,
};
use common::isolated_config;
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
    s.q = [0.0; 28];
    s.q[0] = q0;
    s.dq = [0.0; 28];
    s.t_acquired_ns = monotonic_ns();
    s.stamps.acquire_ns = s.t_acquired_ns;
    s.validate(true);
    s
}

#[test]
fn stage_loop_stamps_flags_and_stops() {
    let cfg = isolated_config("rt");
    let shutdown = Shutdown::new();
    let settings = StageSettings {
        input_deadline_ms: 30,
        tick_ms: 5,
        health_stage: "acquire".into(),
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
    let cfg = isolated_config("rt");
    let node = create_node::<local::Service>("pub_count", &cfg).unwrap();
    let input = Input::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    assert_eq!(input.publishers(), 0);
    let output = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    assert_eq!(input.publishers(), 1);
    drop(output);
    assert_eq!(input.publishers(), 0);
}

/// Echo with anticipation: counts its warm-ups.
struct Anticipating {
    warm_ups: std::sync::Arc<std::sync::atomic::AtomicU64>,
    poll: Duration,
}

impl Stage for Anticipating {
    type In = ArmState;
    type Out = Clearance;
    const STAGE: StageId = StageId::Distance;
    const INPUT: &'static str = services::ARM_STATE;
    const OUTPUT: &'static str = services::CLEARANCE;

    fn process(&mut self, s: &ArmState) -> Clearance {
        Echo.process(s)
    }

    fn anticipation(&self) -> Option<Anticipation> {
        Some(Anticipation {
            lead: Duration::from_micros(500),
            tail: Duration::from_micros(300),
            poll: self.poll,
        })
    }

    fn warm_up(&mut self) {
        self.warm_ups
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

/// An anticipating stage takes every sample of a periodic input (on time, late and early), warms
/// up before them, and once the input stops it waits instead of polling on.
#[test]
fn an_anticipating_stage_takes_every_sample_and_stops_polling_when_the_input_stops() {
    anticipation_takes_every_sample(Duration::ZERO);
}

/// The same when it sleeps between its polls instead of spinning.
#[test]
fn an_anticipating_stage_that_sleeps_between_polls_takes_every_sample_too() {
    anticipation_takes_every_sample(Duration::from_micros(20));
}

fn anticipation_takes_every_sample(poll: Duration) {
    use std::sync::atomic::Ordering;
    let cfg = isolated_config("rt");
    let shutdown = Shutdown::new();
    let settings = StageSettings {
        input_deadline_ms: 1000,
        tick_ms: 50,
        ..StageSettings::default()
    };
    let node = create_node::<local::Service>("test_driver", &cfg).unwrap();
    let out = Input::<local::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let arm = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let warm_ups = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let (cfg2, sd2, set2, w2) = (
        cfg.clone(),
        shutdown.clone(),
        settings.clone(),
        warm_ups.clone(),
    );
    let worker = std::thread::spawn(move || {
        let node = create_node::<local::Service>("anticipating_stage", &cfg2).unwrap();
        run_stage(&node, &mut Anticipating { warm_ups: w2, poll }, &set2, &sd2)
    });
    assert!(arm.wait_for_subscribers(1, Duration::from_secs(5)));

    // 200 samples every 2 ms, one of them 5 ms late and the one after it early (on schedule);
    // each output read before the next sample (the test's reader buffers only 64).
    let period = Duration::from_millis(2);
    let start = std::time::Instant::now();
    let mut seqs = Vec::new();
    for seq in 1..=200u64 {
        let mut due = start + period * seq as u32;
        if seq == 100 {
            due += Duration::from_millis(5);
        }
        std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
        arm.publish(state(seq, seq as f64)).unwrap();
        let c = out
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("every sample comes out");
        seqs.push(c.seq);
    }
    assert_eq!(seqs, (1..=200).collect::<Vec<_>>());
    let warmed = warm_ups.load(Ordering::Relaxed);
    assert!(warmed > 0, "the stage anticipated no sample");
    // The input has stopped: at most one more anticipation (of the sample that never comes).
    std::thread::sleep(Duration::from_millis(200));
    let after = warm_ups.load(Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(
        warm_ups.load(Ordering::Relaxed),
        after,
        "still anticipating a stopped input"
    );
    assert!(
        after <= warmed + 1,
        "{after} warm-ups after the input stopped, {warmed} before"
    );
    shutdown.request();
    let summary = worker.join().unwrap().unwrap();
    assert_eq!((summary.received, summary.published), (200, 200));
    assert!(
        summary.anticipation_hits > 0 && summary.anticipation_hits <= summary.anticipated,
        "{summary:?}"
    );
}
