//! The two floors measured in the same run as the pipeline: the pipeline's computation in one
//! thread of one process (compute floor) and a raw iceoryx2 publish-subscribe plus event hop
//! between two processes (IPC floor).

use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use clearance_alert::{AlertConfig, AnalyticalInput, Policy};
use clearance_kinematics::{BasePose, Scene};
use clearance_messages::{monotonic_ns, ArmState, SourceKind};
use clearance_supervisor::iox::{self, Isolation};
use clearance_supervisor::latency::{Latency, LatencyReport};
use iceoryx2::prelude::*;

const IPC_SERVICE: &str = "bench/ipc_floor";
/// seq of the sample that tells the IPC floor's subscriber that the run is over.
const END_SEQ: u64 = u64::MAX;

/// Joint angles of the approach scenario at sample `i` (joint 2 of both arms 0.2 -> 0.75 -> 0.2 rad).
fn approach_q(i: u64) -> [f64; 14] {
    let phase = (i % 6000) as f64 / 3000.0; // 0..2
    let a = if phase < 1.0 { phase } else { 2.0 - phase };
    let j2 = 0.2 + 0.55 * a;
    let mut q = [0.0; 14];
    q[1] = j2;
    q[8] = j2;
    q
}

/// Validation, forward kinematics of both arms, the exact distance and the alert decision, per
/// sample, in one thread: what the pipeline computes for a sample, without any IPC.
pub fn compute_floor(samples: u64) -> LatencyReport {
    let scene = Scene::default();
    let base2 = BasePose::from_xyz_yaw(1.2, 0.0, 0.0, std::f64::consts::PI);
    let mut policy = Policy::new(AlertConfig::default(), monotonic_ns());
    let mut lat = Latency::new("compute floor", u64::MAX);
    let mut sink = 0.0;
    for seq in 1..=samples {
        let t0 = monotonic_ns();
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.q[..14].copy_from_slice(&approach_q(seq));
        s.dq = [0.0; 28];
        s.bases[1] = clearance_messages::RigidTransform::from(base2);
        s.t_acquired_ns = t0;
        s.validate(true);
        let r = scene.evaluate(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
        let d = policy.on_analytical(
            AnalyticalInput {
                seq,
                t_acquired_ns: t0,
                axis_m: r.distance.axis.distance,
                surface_m: r.distance.surface.distance,
                valid: s.is_valid(),
                link_r1: r.distance.axis.link_a,
                link_r2: r.distance.axis.link_b,
            },
            t0,
        );
        let t1 = monotonic_ns();
        sink += r.distance.axis.distance + d.state as u8 as f64;
        lat.record(t1 - t0);
    }
    std::hint::black_box(sink);
    let mut r = lat.report();
    r.budget_us = 0.0;
    r
}

/// The publisher side of the IPC floor: `seconds` at `rate_hz`, then the end marker.
pub fn ipc_publish(iso: &Isolation, seconds: f64, rate_hz: f64) -> Result<()> {
    let cfg = iso.iceoryx_config()?;
    let node = iox::create_node("bench-ipc-pub", &cfg)?;
    let out = iox::announce::<ArmState>(&node, IPC_SERVICE)?;
    // Give the subscriber (started first) time to connect.
    std::thread::sleep(Duration::from_millis(300));
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let n = (seconds * rate_hz) as u64;
    let start = Instant::now();
    for seq in 1..=n {
        if let Some(wait) =
            (start + period.mul_f64(seq as f64)).checked_duration_since(Instant::now())
        {
            std::thread::sleep(wait);
        }
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.t_acquired_ns = monotonic_ns();
        out.send(s)?;
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut end = ArmState::empty(END_SEQ, SourceKind::Mock);
    end.t_acquired_ns = monotonic_ns();
    out.send(end)?;
    Ok(())
}

/// The subscriber side of the IPC floor: waits on the listener (no polling), measures publish to
/// receive; prints the report as JSON on stdout.
pub fn ipc_subscribe(iso: &Isolation, timeout_s: f64) -> Result<()> {
    let cfg = iso.iceoryx_config()?;
    let node = iox::create_node("bench-ipc-sub", &cfg)?;
    let w = iox::watch::<ArmState>(&node, IPC_SERVICE)?;
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
    let _guard = ws
        .attach_notification(&w.listener)
        .map_err(|e| anyhow!("attach: {e:?}"))?;
    let mut lat = Latency::new("ipc floor (raw hop)", u64::MAX);
    let mut last_seq = 0u64;
    let mut lost = 0u64;
    let mut done = false;
    let end = Instant::now() + Duration::from_secs_f64(timeout_s);
    while !done && Instant::now() < end {
        // A wake-up of the listener or the timeout: the drain below takes what came either way.
        ws.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(100),
        )
        .map_err(|e| anyhow!("wait: {e:?}"))?;
        // Drained after a timeout too: iceoryx2 can lose a listener's wake-up for good until it
        // is drained (docs/pipeline.md, "A lost wake-up"); such samples count, late, as they are.
        let _ = w.listener.try_wait(|_| {});
        while let Ok(Some(s)) = w.subscriber.receive() {
            let now = monotonic_ns();
            if s.seq == END_SEQ {
                done = true;
                break;
            }
            if last_seq != 0 && s.seq > last_seq + 1 {
                lost += s.seq - last_seq - 1;
            }
            last_seq = s.seq;
            lat.record(now.saturating_sub(s.t_acquired_ns));
        }
    }
    let mut r = lat.report();
    r.budget_us = 0.0;
    println!(
        "{}",
        serde_json::to_string(&serde_json::json!({"report": r, "lost": lost}))?
    );
    Ok(())
}
