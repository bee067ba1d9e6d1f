//! Issue 10: a quiet run is recorded without loss. The whole pipeline (infer included, so every
//! topic is published) plays a scripted mock scenario under the supervisor with the recorder;
//! the file, read back with the Python `mcap` package (scripts/setup-test-python), holds every
//! seq of every topic from the first sample on, and the recorder counted nothing dropped or lost.
//!
//! No `wait_for_subscribers` and no start delay in `[acquire]`: the start gate is the one the
//! supervisor announces (every reader of ArmState it started, the recorder included), so a
//! first sample published before the recorder listened would be missing from the file. The
//! scenario runs at 250 Hz: a subscriber buffer of 64 samples then covers a 256 ms stall of the
//! recorder, so that a loaded machine cannot make this test lose samples (the 1 kHz lossless
//! figure is a measurement: docs/recording.md).

use std::collections::BTreeSet;
use std::time::Duration;

use clearance_e2e::{config_dir, python_mcap, python_seqs as seqs, recordings, Pipeline, Run};
use clearance_messages::services;

fn pipeline(run: &Run) -> String {
    let scenario = config_dir().join("scenarios/fast_approach.toml");
    let acquire = format!(
        "backend = \"mock\"\nscenario = \"{}\"\nrate_hz = 250",
        scenario.display()
    );
    Pipeline::new(run, &acquire)
        .without_start_gate()
        .deadline_ms(1000)
        .infer()
        .record(r#"mode = "never""#)
        .render()
}

#[test]
fn a_quiet_run_is_recorded_without_losing_a_sample() {
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, pipeline(&run)).unwrap();
    run.start_supervisor().unwrap();
    let code = run.wait_supervisor(Duration::from_secs(120)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let summary = run.summary().unwrap();
    let files = recordings(&run);
    assert_eq!(files.len(), 1, "{files:?}\n{}", run.logs());
    let py = python_mcap(&files[0], false);
    assert_eq!(py["complete"], true, "{py}");

    // The scenario: 6 s at 250 Hz.
    let topics = summary["topics"].as_array().unwrap();
    let published = |topic: &str| {
        topics
            .iter()
            .find(|t| t["topic"] == topic)
            .and_then(|t| t["last_seq"].as_u64())
            .unwrap_or_else(|| panic!("{topic} not in the summary: {summary}"))
    };
    assert_eq!(published(services::ARM_STATE), 1500);
    // Every stage's output, every seq from 1 on: nothing published before the recorder
    // listened, nothing lost while it recorded.
    for topic in [
        services::ARM_STATE,
        services::ARM_GEOMETRY,
        services::CLEARANCE,
        services::NEURAL_CLEARANCE,
        services::ALERT,
    ] {
        let n = published(topic);
        let recorded: BTreeSet<u64> = seqs(&py, topic).into_iter().filter(|&s| s != 0).collect();
        let want: BTreeSet<u64> = (1..=n).collect();
        let missing: Vec<u64> = want.difference(&recorded).copied().take(10).collect();
        assert!(
            missing.is_empty(),
            "{topic}: {} of {n} seqs missing from the file (first {missing:?})\n{}",
            want.len() - recorded.len().min(want.len()),
            run.logs()
        );
        assert_eq!(py["topics"][topic]["log_time_monotonic"], true, "{topic}");
    }
    // Health: every publication from the recorder's first on (the supervisor publishes Health
    // from before the recorder starts).
    let health = seqs(&py, services::HEALTH);
    assert!(health.len() > 50, "{}", health.len());
    assert!(
        health.windows(2).all(|w| w[1] == w[0] + 1),
        "a Health publication is missing"
    );
    // The network's own prediction is in the file.
    let fields = &py["topics"][services::NEURAL_CLEARANCE]["fields"];
    assert!(
        fields
            .as_array()
            .is_some_and(|f| f.iter().any(|k| k == "extrapolated_m")),
        "{fields}"
    );
    // Every decision is recorded with its alarm priority (issue 25).
    let fields = &py["topics"][services::ALERT]["fields"];
    assert!(
        ["priority", "priority_name"].iter().all(|want| fields
            .as_array()
            .is_some_and(|f| f.iter().any(|k| k == want))),
        "{fields}"
    );
    // And the recorder says so itself: nothing dropped (queue full), nothing lost (overflow).
    let out = std::fs::read_to_string(run.dir.join("stdout.txt")).unwrap();
    assert!(out.contains("lossless:"), "{out}");
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
}
