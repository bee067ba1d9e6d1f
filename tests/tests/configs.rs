//! The shipped pipeline files keep the order that makes a clean stop quiet.

use clearance_supervisor::config::SupervisorConfig;
use std::path::Path;

/// The supervisor stops the stages in config order. A hardware simulator listed before acquire
/// vanished under a running acquire at every stop: "session dropped" warnings, invalid samples
/// and a last-moment FAULT. Every simulator must come after acquire.
#[test]
fn simulators_are_stopped_after_acquire() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let Ok(cfg) = SupervisorConfig::load(&path) else {
            continue; // not a pipeline file with a [supervisor] table
        };
        let names: Vec<&str> = cfg.stages.iter().map(|s| s.name.as_str()).collect();
        let Some(acquire) = names.iter().position(|&n| n == "acquire") else {
            continue;
        };
        for (i, stage) in cfg.stages.iter().enumerate() {
            if stage.binary.starts_with("clearance-sim-") {
                assert!(
                    i > acquire,
                    "{}: simulator {:?} is listed before acquire ({names:?})",
                    path.display(),
                    stage.name
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 3, "config/kortex-sim.toml has three simulators");
}
