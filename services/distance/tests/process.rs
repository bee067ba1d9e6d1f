//! The real clearance-distance process over real shared memory at 1 kHz: the approach
//! scenario's geometry in, every Clearance back (none lost), equal to the kinematics library's
//! scene evaluation by seq.

use clearance_distance::{DistanceConfig, DistanceStage};
use clearance_kinematics::{BasePose, GeometryFk, Scene, Tool};
use clearance_messages::{monotonic_ns, services, ArmGeometry, ArmState, Clearance};
use clearance_runtime::pacing::Pacer;
use clearance_runtime::{config::unique_suffix, create_node, Input, Isolation, Output};
use clearance_scenario::Scenario;
use iceoryx2::prelude::*;
use std::process::Command;
use std::time::Duration;

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn distance_process_at_1khz_loses_nothing() {
    let id = unique_suffix();
    let iso = Isolation {
        prefix: Some(format!("dst{id}_")),
        root: Some(format!("/tmp/clearance-distance-test-{id}/")),
    };
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso.clone());
    let root = iso.root.clone().unwrap();
    std::fs::create_dir_all(&root).unwrap();
    let config = format!("{root}pipeline.toml");
    std::fs::write(&config, "[distance]\nradii = \"paper\"\n").unwrap();

    let node = create_node::<ipc::Service>("distance_test", &iso.iox_config().unwrap()).unwrap();
    let geo = Output::<ipc::Service, ArmGeometry>::open(&node, services::ARM_GEOMETRY).unwrap();
    let out = Input::<ipc::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let _child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_clearance-distance"))
            .args(["--config", &config])
            .env("CLEARANCE_IOX_PREFIX", iso.prefix.as_ref().unwrap())
            .env("CLEARANCE_IOX_ROOT", &root)
            .spawn()
            .unwrap(),
    );
    assert!(geo.wait_for_subscribers(1, Duration::from_secs(20)));

    let scenario = Scenario::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/scenarios/approach.toml"),
    )
    .unwrap();
    let fk = GeometryFk::new([0.2, 0.2]);
    let states: Vec<ArmState> = scenario.run(1).skip(2000).take(2000).collect();
    let mut received: Vec<Clearance> = Vec::with_capacity(states.len());
    let mut pacer = Pacer::new(1_000_000);
    for s in &states {
        pacer.wait(|| false);
        let mut g = fk.checked(s);
        g.t_acquired_ns = monotonic_ns();
        g.stamps.fk_ns = g.t_acquired_ns;
        geo.publish(g).unwrap();
        out.drain(|c| received.push(*c)).unwrap();
    }
    while received.len() < states.len() {
        match out.recv_timeout(Duration::from_secs(5)).unwrap() {
            Some(c) => received.push(c),
            None => break,
        }
    }
    assert_eq!(received.len(), states.len(), "samples lost");

    let scene = Scene {
        tools: [Some(Tool { length: 0.2 }); 2],
        radii: [clearance_geometry::LinkRadii::PAPER; 2],
    };
    let mut offline =
        DistanceStage::new(clearance_distance::link_radii(&DistanceConfig::default()).unwrap());
    let mut below = 0;
    for (s, c) in states.iter().zip(&received) {
        assert_eq!(c.seq, s.seq);
        assert!(c.is_valid());
        assert!(c.stamps.distance_ns >= c.stamps.fk_ns && c.stamps.fk_ns > 0);
        let want = scene
            .evaluate(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]))
            .distance;
        assert!(
            (c.axis.distance_m - want.axis.distance).abs() < 1e-12,
            "seq {}",
            s.seq
        );
        assert!((c.surface.distance_m - want.surface.distance).abs() < 1e-12);
        assert_eq!(c.axis.link, [want.axis.link_a, want.axis.link_b]);
        // Radii only change the surface distance.
        let gen3 = offline.clearance(&fk.checked(s));
        assert_eq!(gen3.axis.distance_m, c.axis.distance_m);
        below += usize::from(c.axis.distance_m < 0.2);
    }
    assert!(below > 100, "the window reaches below 0.2 m: {below}");
    drop(_child);
    drop((geo, out, node));
    iso.remove_all();
}
