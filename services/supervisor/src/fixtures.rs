//! Test fixtures shared by the machine's and the run loop's unit tests: a small pipeline of
//! stage configs and the machine with every stage of it running.

use std::time::Instant;

use clearance_messages::services;

use crate::children::ExitKind;
use crate::config::{RestartMode, RestartPolicy, StageConfig};
use crate::machine::Machine;
use crate::monitor::Drained;

/// A stage as the config file gives it (defaults for every key not named here).
pub fn stage(name: &str, inputs: &[&str], publishes: Option<&str>) -> StageConfig {
    let text = format!("[supervisor]\n[[supervisor.stages]]\nname = \"{name}\"\nbinary = \"b\"\n");
    let mut s = crate::config::SupervisorConfig::parse(std::path::Path::new("t.toml"), &text)
        .unwrap()
        .stages
        .remove(0);
    // The ports by hand (a binary of no known kind has none).
    s.publishes = publishes.map(str::to_owned);
    s.inputs = inputs.iter().map(|t| t.to_string()).collect();
    s
}

/// acquire -> fk -> alert, and an observer reading acquire's topic.
pub fn pipeline() -> Vec<StageConfig> {
    let mut acquire = stage("acquire", &[], Some(services::ARM_STATE));
    acquire.finishes_run = true;
    let fk = stage("fk", &[services::ARM_STATE], Some(services::ARM_GEOMETRY));
    let alert = stage("alert", &[services::ARM_GEOMETRY], Some(services::ALERT));
    let mut view = stage("view", &[services::ARM_STATE], None);
    view.observer = true;
    let mut v = vec![acquire, fk, alert, view];
    for s in &mut v {
        s.restart = RestartPolicy {
            mode: RestartMode::OnFailure,
            max_restarts: 3,
            window_s: 10,
            backoff_ms: 50,
            backoff_max_ms: 200,
        };
    }
    v
}

/// One drain that found `n` samples, none late or lost.
pub fn flowing(n: u64) -> Drained {
    Drained {
        samples: n,
        ..Drained::default()
    }
}

/// Every stage started (pid 100 + i), up and publishing at `t`.
pub fn running(t: Instant) -> Machine {
    let mut m = Machine::new(&pipeline(), t);
    start_all(&mut m, t);
    m
}

/// Starts every stage of `m` (pid 100 + i) at `t`, sees them up and the topics flowing.
pub fn start_all(m: &mut Machine, t: Instant) {
    for i in 0..m.stages.len() {
        m.started(i, 100 + i as u32, t);
    }
    let pids: Vec<u32> = (0..m.stages.len() as u32).map(|i| 100 + i).collect();
    assert_eq!(
        m.nodes_alive(&pids),
        (0..m.stages.len()).collect::<Vec<_>>()
    );
    for i in 0..m.stages.len() {
        if m.stages[i].publishes {
            m.samples(i, &flowing(5), t);
        }
    }
}

pub fn killed() -> ExitKind {
    ExitKind::Signal(libc::SIGKILL)
}
