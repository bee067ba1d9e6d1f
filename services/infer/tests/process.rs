//! The real clearance-infer process with the shipped model over real shared memory: every
//! sample comes back by seq with the same prediction as the library, invalid in -> invalid out,
//! and a model whose signature differs from the config stops it with a clear error.

use clearance_infer::{InferConfig, InferStage};
use clearance_messages::{monotonic_ns, reason, services, ArmState, NeuralClearance};
use clearance_runtime::{config::unique_suffix, create_node, Input, Isolation, Output, Stage};
use clearance_scenario::Scenario;
use iceoryx2::prelude::*;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn model() -> PathBuf {
    clearance_neural::default_model_path()
}

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn infer_process_predicts_every_sample() {
    let id = unique_suffix();
    let iso = Isolation {
        prefix: Some(format!("inf{id}_")),
        root: Some(format!("/tmp/clearance-infer-test-{id}/")),
    };
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso.clone());
    let root = iso.root.clone().unwrap();
    std::fs::create_dir_all(&root).unwrap();
    let config = format!("{root}pipeline.toml");
    std::fs::write(
        &config,
        format!(
            "[infer]\nmodel = {:?}\nquantity = \"axis_distance_m\"\n",
            model()
        ),
    )
    .unwrap();

    let node = create_node::<ipc::Service>("infer_test", &iso.iox_config().unwrap()).unwrap();
    let arm = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let out =
        Input::<ipc::Service, NeuralClearance>::open(&node, services::NEURAL_CLEARANCE).unwrap();
    let _child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_clearance-infer"))
            .args(["--config", &config])
            .env("CLEARANCE_IOX_PREFIX", iso.prefix.as_ref().unwrap())
            .env("CLEARANCE_IOX_ROOT", &root)
            .spawn()
            .unwrap(),
    );
    assert!(
        arm.wait_for_subscribers(1, Duration::from_secs(60)),
        "infer never subscribed"
    );

    let scenario = Scenario::load(&workspace().join("config/scenarios/faults.toml")).unwrap();
    let mut offline = InferStage::load(&InferConfig::default(), &model()).unwrap();
    let states: Vec<ArmState> = scenario.run(1).skip(1980).take(100).collect();
    for burst in states.chunks(10) {
        for s in burst {
            let mut s = *s;
            s.t_acquired_ns = monotonic_ns();
            s.stamps.acquire_ns = s.t_acquired_ns;
            arm.publish(s).unwrap();
        }
        for s in burst {
            let n = out
                .recv_timeout(Duration::from_secs(10))
                .unwrap()
                .expect("a prediction for every sample");
            assert_eq!(n.seq, s.seq);
            assert_eq!(n.model_id, offline.model_id());
            assert_eq!(n.model_name(), "clearance-axis");
            assert!(n.stamps.infer_ns >= n.stamps.acquire_ns && n.stamps.acquire_ns > 0);
            assert_eq!(n.is_valid(), s.is_valid(), "seq {}", s.seq);
            if s.is_valid() {
                let want = offline.process(s);
                assert_eq!(n.predicted_m, want.predicted_m);
                assert!(n.predicted_m.is_finite());
                // The network's own prediction at the alert's default horizon (read from
                // [alert], not sent), as offline.
                assert_eq!(n.extrapolated_m.to_bits(), want.extrapolated_m.to_bits());
                assert!(n.extrapolated().is_some(), "seq {}", s.seq);
            } else {
                assert_eq!(
                    n.reason & reason::JOINTS_NOT_FINITE,
                    reason::JOINTS_NOT_FINITE
                );
            }
        }
    }
    drop(_child);
    drop((arm, out, node));
    iso.remove_all();
}

#[test]
fn signature_mismatch_stops_with_a_clear_error() {
    let id = unique_suffix();
    let dir = std::env::temp_dir().join(format!("clearance-infer-sig-{id}"));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("pipeline.toml");
    std::fs::write(
        &config,
        format!(
            "[isolation]\nprefix = \"sig{id}_\"\nroot = {:?}\n[infer]\nmodel = {:?}\nencoding = \"sincos8\"\n",
            dir.join("iox"),
            model()
        ),
    )
    .unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_clearance-infer"))
        .args(["--config", config.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(
        err.contains("encoding") && err.contains("sincos8") && err.contains("clearance-axis"),
        "{err}"
    );

    let missing = Command::new(env!("CARGO_BIN_EXE_clearance-infer"))
        .args([
            "--config",
            config.to_str().unwrap(),
            "--model",
            "/nonexistent/m.onnx",
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(missing.status.code(), Some(1));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(err.contains("/nonexistent/m"), "{err}");
}
