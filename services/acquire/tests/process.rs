//! The real clearance-acquire process over real shared memory: a 1 kHz scenario arrives
//! complete (no sample lost, seq from 1, the offline samples bit for bit, the scripted pause),
//! is recorded with --record, and replaying the recording publishes the same samples with the
//! original timing.

use clearance_messages::{services, ArmState, SourceKind};
use clearance_recording::read_recording;
use clearance_runtime::{config::unique_suffix, create_node, Input, Isolation};
use clearance_scenario::Scenario;
use iceoryx2::prelude::*;
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const SCENARIO: &str = r#"
name = "short"
rate_hz = 1000
base2 = { xyz = [1.2, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }
start = [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]
[[segment]]
kind = "move"
to = [0.1, 0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
duration_s = 1.5
[[fault]]
kind = "nan"
at_seq = 100
joint = 5
[[fault]]
kind = "pause"
at_seq = 1000
duration_ms = 200
"#;

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Real-time priority for this collecting thread (and so for the acquire it starts), where the
/// system allows it: the 64-sample subscriber buffer must not overflow because a busy machine
/// left the test's own reader unscheduled for 64 ms. Without the permission the test runs as it
/// is (an idle machine needs none).
fn collect_in_real_time() {
    let param = libc::sched_param { sched_priority: 10 };
    // SAFETY: plain syscall on the calling thread with a valid parameter.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
}

/// Start acquire with `args`, collect every ArmState until it exits.
fn run_and_collect(iso: &Isolation, node: &Node<ipc::Service>, args: &[&str]) -> Vec<ArmState> {
    collect_in_real_time();
    let input = Input::<ipc::Service, ArmState>::open(node, services::ARM_STATE).unwrap();
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_clearance-acquire"))
            .args(args)
            .env("CLEARANCE_IOX_PREFIX", iso.prefix.as_ref().unwrap())
            .env("CLEARANCE_IOX_ROOT", iso.root.as_ref().unwrap())
            .spawn()
            .unwrap(),
    );
    let mut got = Vec::new();
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        while let Some(s) = input.recv_timeout(Duration::from_millis(20)).unwrap() {
            got.push(s);
        }
        if let Some(status) = child.0.try_wait().unwrap() {
            assert!(status.success(), "{status:?}");
            while let Some(s) = input.recv_timeout(Duration::from_millis(50)).unwrap() {
                got.push(s);
            }
            return got;
        }
        assert!(Instant::now() < end, "acquire did not finish");
    }
}

#[test]
fn publishes_records_and_replays_every_sample() {
    let id = unique_suffix();
    let root = format!("/tmp/clearance-acquire-test-{id}/");
    let iso = Isolation {
        prefix: Some(format!("acq{id}_")),
        root: Some(root.clone()),
    };
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso.clone());
    std::fs::create_dir_all(&root).unwrap();
    let scenario_path = format!("{root}short.toml");
    std::fs::write(&scenario_path, SCENARIO).unwrap();
    let config = format!("{root}pipeline.toml");
    std::fs::write(
        &config,
        "[acquire]\nscenario = \"short.toml\"\nwait_for_subscribers = 1\n",
    )
    .unwrap();
    let record = format!("{root}rec.csv");
    let node = create_node::<ipc::Service>("acquire_test", &iso.iox_config().unwrap()).unwrap();

    let live = run_and_collect(&iso, &node, &["--config", &config, "--record", &record]);
    let offline: Vec<ArmState> = Scenario::load(Path::new(&scenario_path))
        .unwrap()
        .run(1)
        .collect();
    assert_eq!(live.len(), 1500, "samples lost");
    for (l, o) in live.iter().zip(&offline) {
        assert_eq!(l.seq, o.seq);
        assert_eq!(l.q.map(f64::to_bits), o.q.map(f64::to_bits));
        assert_eq!((l.flags, l.reason), (o.flags, o.reason));
        assert_eq!(l.source_kind(), Some(SourceKind::Mock));
        assert!(l.t_acquired_ns > 0 && l.stamps.acquire_ns >= l.t_acquired_ns);
    }
    assert!(!live[99].is_valid() && live[100].is_valid());
    let gap = live[999].t_acquired_ns - live[998].t_acquired_ns;
    assert!(gap >= 190_000_000, "the scripted pause: {gap} ns");
    let span = live[1499].t_acquired_ns - live[0].t_acquired_ns;
    // 1499 periods + the 200 ms pause, less up to one period: a first tick up to one period
    // late is on schedule by design (a busy machine may start it late).
    assert!(span >= 1_697_000_000, "paced at 1 kHz: {span} ns");

    let rec = read_recording(Path::new(&record)).unwrap();
    assert_eq!(rec.len(), 1500);
    assert_eq!(rec[10].t_receive_ns, live[10].t_acquired_ns);

    let replayed = run_and_collect(&iso, &node, &["--config", &config, "--replay", &record]);
    assert_eq!(replayed.len(), 1500, "samples lost in replay");
    for (r, l) in replayed.iter().zip(&live) {
        assert_eq!(r.seq, l.seq);
        // The two arms' joints (the slots of arms 3 and 4 are no part of a two-arm sample).
        assert_eq!(r.arm_count, l.arm_count);
        let bits = |q: &[f64]| q[..14].iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.q), bits(&l.q));
        assert_eq!(r.bases[1], l.bases[1]);
        assert_eq!((r.flags, r.reason), (l.flags, l.reason));
        assert_eq!(r.source_kind(), Some(SourceKind::Replay));
        assert_eq!(r.t_source_ns, l.t_acquired_ns);
    }
    let gap = replayed[999].t_acquired_ns - replayed[998].t_acquired_ns;
    assert!(
        gap >= 190_000_000,
        "original timing keeps the pause: {gap} ns"
    );

    drop(node);
    iso.remove_all();
}
