//! The real clearance-fk process over real shared memory: every sample of a scenario with
//! faults comes back by seq, with stamps, exact geometry and the fault reasons; SIGTERM stops it
//! cleanly and leaves no resource of the run behind.

use clearance_fk::{FkConfig, FkStage};
use clearance_messages::{reason, services, ArmGeometry, ArmState};
use clearance_runtime::{config::unique_suffix, create_node, Input, Isolation, Output};
use clearance_scenario::Scenario;
use iceoryx2::prelude::*;
use std::process::Command;
use std::time::Duration;

#[test]
fn fk_process_maps_every_sample() {
    let id = unique_suffix();
    let iso = Isolation {
        prefix: Some(format!("fkt{id}_")),
        root: Some(format!("/tmp/clearance-fk-test-{id}/")),
    };
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso.clone());
    std::fs::create_dir_all(iso.root.as_ref().unwrap()).unwrap();
    let config = format!("{}pipeline.toml", iso.root.as_ref().unwrap());
    std::fs::write(
        &config,
        "[fk]\ninput_deadline_ms = 50\nhealth_stage = \"acquire\"\n",
    )
    .unwrap();

    let node = create_node::<ipc::Service>("fk_test", &iso.iox_config().unwrap()).unwrap();
    let arm = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let geo = Input::<ipc::Service, ArmGeometry>::open(&node, services::ARM_GEOMETRY).unwrap();
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_clearance-fk"))
            .args(["--config", &config])
            .env("CLEARANCE_IOX_PREFIX", iso.prefix.as_ref().unwrap())
            .env("CLEARANCE_IOX_ROOT", iso.root.as_ref().unwrap())
            .spawn()
            .unwrap(),
    );
    assert!(
        arm.wait_for_subscribers(1, Duration::from_secs(20)),
        "fk never subscribed"
    );

    let scenario = Scenario::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/scenarios/faults.toml"),
    )
    .unwrap();
    let expect = FkStage::new(&FkConfig::default());
    let mut got = 0u64;
    // Samples 1950..4100 cover the NaN and out-of-range faults; sent in bursts of 10 (within
    // the subscriber buffer), each burst drained before the next.
    let samples: Vec<ArmState> = scenario.run(1).skip(1949).take(2150).collect();
    for burst in samples.chunks(10) {
        for s in burst {
            let mut s = *s;
            s.t_acquired_ns = clearance_messages::monotonic_ns();
            s.stamps.acquire_ns = s.t_acquired_ns;
            arm.publish(s).unwrap();
        }
        for s in burst {
            let g = geo
                .recv_timeout(Duration::from_secs(5))
                .unwrap()
                .expect("geometry for every sample");
            assert_eq!(g.seq, s.seq);
            assert!(g.stamps.fk_ns >= g.stamps.acquire_ns && g.stamps.acquire_ns > 0);
            let want = if s.is_valid() {
                expect.geometry(s)
            } else {
                ArmGeometry::invalid(s.seq, 0, Default::default(), s.reason)
            };
            assert_eq!(g.is_valid(), s.is_valid(), "seq {}", s.seq);
            assert_eq!(g.reason & !reason::SEQ_GAP, want.reason, "seq {}", s.seq);
            if s.is_valid() {
                assert_eq!(g.point_count, want.point_count);
                assert_eq!(g.chain(0), want.chain(0));
                assert_eq!(g.chain(1), want.chain(1));
            }
            got += 1;
        }
    }
    assert_eq!(got, 2150);

    // SIGTERM: a clean exit with status 0.
    unsafe { libc_kill(child.0.id() as i32) };
    let status = child.0.wait().unwrap();
    assert!(status.success(), "{status:?}");
    drop((arm, geo, node));
    let left: Vec<_> = iso
        .shm_files()
        .into_iter()
        .filter(|f| !f.to_string_lossy().ends_with("global_mgmt"))
        .collect();
    iso.remove_all();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// Kills the child if the test fails before it exits.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}

unsafe fn libc_kill(pid: i32) {
    const SIGTERM: i32 = 15;
    kill(pid, SIGTERM);
}
