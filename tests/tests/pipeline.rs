//! The real pipeline (acquire, fk, distance, alert) under the supervisor: real processes over real
//! shared memory, each test in its own iceoryx2 prefix and root path. Budgets and deadlines are
//! generous so that a loaded CI machine cannot turn a late sample into a FAULT: these tests check
//! decisions, the latency harness checks timing.

use std::path::Path;
use std::time::{Duration, Instant};

use clearance_alert::{offline, AlertConfig, AnalyticalInput, OfflineSample, RateInput};
use clearance_e2e::{
    config_dir, read_event_log, state_at, HealthWatch, LoggedTransition, Pipeline, Run,
};
use clearance_kinematics::{BasePose, Scene};
use clearance_messages::health::fault;
use clearance_messages::{services, Alert, AlertState};
use clearance_supervisor::iox;

/// A pipeline file for `run`: the mock (or replay) acquire with `acquire` keys, fk, distance and
/// alert (no neural estimate), event log and recording in the run's folder.
fn pipeline(run: &Run, acquire: &str, restart: &str) -> String {
    Pipeline::new(run, acquire).restart(restart).render()
}

const NO_RESTART: &str = r#"mode = "never""#;

fn scenario(name: &str) -> String {
    config_dir()
        .join("scenarios")
        .join(name)
        .display()
        .to_string()
}

/// Runs a finite scenario to its end; the run's event log.
fn run_to_end(run: &mut Run) -> Vec<LoggedTransition> {
    run.start_supervisor().unwrap();
    let code = run.wait_supervisor(Duration::from_secs(40)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let summary = run.summary().unwrap();
    assert_eq!(summary["stop_reason"], "finished", "{summary:#}");
    for t in summary["topics"].as_array().unwrap() {
        assert_eq!(t["lost"], 0, "{summary:#}");
    }
    assert!(
        run.leftovers().is_empty(),
        "left behind: {:?}",
        run.leftovers()
    );
    read_event_log(&run.dir.join("alert-events.jsonl")).unwrap()
}

/// Transitions decided on samples (not the end-of-run silence).
fn on_samples(log: &[LoggedTransition]) -> Vec<(u64, String, String)> {
    log.iter()
        .filter(|t| t.source == "analytical" || t.source == "neural")
        .map(|t| (t.seq, t.from.clone(), t.to.clone()))
        .collect()
}

/// The alert transitions the library computes offline from a recording, with the pipeline's own
/// alert config and the distance computed by the kinematics crate.
fn offline_transitions(
    recording: &Path,
    alert: &AlertConfig,
) -> (Vec<(u64, String, String)>, Vec<f64>) {
    let samples = clearance_recording::read_recording(recording).unwrap();
    let scene = Scene::default();
    let mut axis = Vec::new();
    let offline: Vec<OfflineSample> = samples
        .iter()
        .map(|r| {
            let s = &r.state;
            let valid = s.is_valid();
            // With valid joint velocities the pipeline also computes the distance rates (and
            // its distances with the same kernel): the prediction decides too.
            // (finite and plausible: ArmState::validate's verdict, as the stages see it).
            let velocities = s.flags & clearance_messages::arm_state::flags::VELOCITIES_VALID != 0;
            let (d, rate) = if valid && velocities {
                let (dq1, dq2) = (
                    s.dq[..7].try_into().unwrap(),
                    s.dq[7..14].try_into().unwrap(),
                );
                let r =
                    scene.evaluate_rates(&s.q1(), dq1, &s.q2(), dq2, &BasePose::from(s.bases[1]));
                let rate = RateInput {
                    axis_m_s: r.axis_rate,
                    surface_m_s: r.surface_rate,
                };
                (Some(r.distance), Some(rate))
            } else if valid {
                let d = scene.evaluate(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
                (Some(d.distance), None)
            } else {
                (None, None)
            };
            let (axis_m, surface_m, l1, l2) = match d {
                Some(d) => (
                    d.axis.distance,
                    d.surface.distance,
                    d.axis.link_a,
                    d.axis.link_b,
                ),
                None => (f64::NAN, f64::NAN, 0, 0),
            };
            axis.push(axis_m);
            OfflineSample::analytical(AnalyticalInput {
                seq: s.seq,
                t_acquired_ns: r.t_receive_ns.max(1),
                axis_m,
                surface_m,
                valid,
                link_r1: l1,
                link_r2: l2,
            })
            .with_rate(rate)
        })
        .collect();
    let (_, transitions) = offline::replay(alert, &offline);
    let logged: Vec<LoggedTransition> = transitions
        .iter()
        .map(|t| {
            let v = serde_json::to_value(t).unwrap();
            LoggedTransition {
                seq: t.seq,
                from: v["from"].as_str().unwrap().to_owned(),
                to: v["to"].as_str().unwrap().to_owned(),
                source: v["source"].as_str().unwrap().to_owned(),
            }
        })
        .collect();
    (on_samples(&logged), axis)
}

fn alert_config(run: &Run) -> AlertConfig {
    AlertConfig::from_pipeline_str(&std::fs::read_to_string(&run.config).unwrap()).unwrap()
}

#[test]
fn live_alert_sequence_equals_the_offline_library_and_a_replay_reproduces_it() {
    // The recorded run: the approach scenario through the live pipeline.
    let mut live = Run::new("").unwrap();
    let recording = live.dir.join("session.csv");
    let text = pipeline(
        &live,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nrecord = \"{}\"",
            scenario("approach.toml"),
            recording.display()
        ),
        NO_RESTART,
    );
    std::fs::write(&live.config, text).unwrap();
    let live_log = run_to_end(&mut live);
    let live_t = on_samples(&live_log);
    assert!(
        live_t.iter().any(|t| t.2 == "WARNING"),
        "the approach must warn: {live_t:?}"
    );

    let (offline_t, _) = offline_transitions(&recording, &alert_config(&live));
    assert_eq!(
        live_t, offline_t,
        "live alert transitions differ from the offline library"
    );

    // Determinism: replaying the recording reproduces the alert log exactly.
    let mut replay = Run::new("").unwrap();
    let text = pipeline(
        &replay,
        &format!(
            "backend = \"replay\"\nreplay = \"{}\"\nreplay_timing = \"fast\"\nfast_period_us = 500",
            recording.display()
        ),
        NO_RESTART,
    );
    std::fs::write(&replay.config, text).unwrap();
    let replay_log = run_to_end(&mut replay);
    assert_eq!(
        on_samples(&replay_log),
        live_t,
        "the replay's transitions differ"
    );
}

#[test]
fn nan_and_out_of_range_joints_reach_alert_as_fault_never_safe() {
    let mut run = Run::new("").unwrap();
    let text = pipeline(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"",
            scenario("faults.toml")
        ),
        NO_RESTART,
    );
    std::fs::write(&run.config, text).unwrap();
    let log = run_to_end(&mut run);
    // faults.toml: NaN on robot 1 joint 3 at seq 2000..2049, robot 2 joint 4 out of range at 4000..4049.
    for seq in (2000..2050).chain(4000..4050) {
        assert_eq!(state_at(&log, seq), "FAULT", "seq {seq}: {log:?}");
    }
    assert_eq!(state_at(&log, 1999), "SAFE", "{log:?}");
    assert_eq!(state_at(&log, 3999), "SAFE", "{log:?}");
    // Leaving FAULT needs fresh valid data: not before the first valid sample after the fault.
    let left = log
        .iter()
        .find(|t| t.from == "FAULT" && t.seq > 2000)
        .unwrap();
    assert!(left.seq >= 2050, "{log:?}");
}

/// The fast approach through the live pipeline: the joint velocities flow through fk and
/// distance into the alert, whose first WARNING is the prediction's (`predicted_below`, with the
/// predicted distance and the time to the threshold in the event log) well before the distance
/// itself crosses 0.2 m, and the live sequence equals the offline library's.
#[test]
fn fast_approach_warns_on_the_prediction_before_the_threshold() {
    let mut run = Run::new("").unwrap();
    let recording = run.dir.join("session.csv");
    let text = pipeline(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nrecord = \"{}\"",
            scenario("fast_approach.toml"),
            recording.display()
        ),
        NO_RESTART,
    );
    std::fs::write(&run.config, text).unwrap();
    let live = on_samples(&run_to_end(&mut run));
    let cfg = alert_config(&run);
    assert!(cfg.horizon_ms > 0, "the prediction is on by default");
    let (offline, axis) = offline_transitions(&recording, &cfg);
    assert_eq!(
        live, offline,
        "live alert transitions differ from the offline library"
    );
    let text = std::fs::read_to_string(run.dir.join("alert-events.jsonl")).unwrap();
    let first = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|v| v["to"] == "WARNING")
        .expect("the fast approach warns");
    assert_eq!(
        first["reasons"],
        serde_json::json!(["predicted_below"]),
        "{first}"
    );
    let predicted = first["predicted_axis_m"].as_f64().unwrap();
    let ttt = first["time_to_threshold_s"].as_f64().unwrap();
    assert!(predicted < cfg.warn_axis_m && first["axis_m"].as_f64().unwrap() > cfg.warn_axis_m);
    assert!(ttt > 0.0 && ttt < cfg.horizon_ms as f64 / 1000.0, "{first}");
    // The first sample below the threshold (the recording's seqs start at 1).
    let below = axis.iter().position(|d| *d < cfg.warn_axis_m).unwrap() as u64 + 1;
    let seq = first["seq"].as_u64().unwrap();
    assert!(
        below >= seq + 100,
        "predictive WARNING at seq {seq}, threshold crossed at {below}"
    );
}

#[test]
fn slow_noisy_threshold_crossing_warns_once_without_chattering() {
    let mut run = Run::new("").unwrap();
    let recording = run.dir.join("session.csv");
    let text = pipeline(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nrecord = \"{}\"",
            scenario("threshold_crossing.toml"),
            recording.display()
        ),
        NO_RESTART,
    );
    std::fs::write(&run.config, text).unwrap();
    let log = on_samples(&run_to_end(&mut run));
    let cfg = alert_config(&run);
    let (_, axis) = offline_transitions(&recording, &cfg);
    // The noisy distance crosses the warning threshold many times...
    let crossings = axis
        .windows(2)
        .filter(|w| (w[0] < cfg.warn_axis_m) != (w[1] < cfg.warn_axis_m))
        .count();
    assert!(
        crossings > 2,
        "the scenario should cross 0.2 m repeatedly with noise, crossed {crossings} times"
    );
    // ... but the alert enters WARNING once and leaves it once (hysteresis + hold time).
    let entered: Vec<_> = log.iter().filter(|t| t.2 == "WARNING").collect();
    let left: Vec<_> = log.iter().filter(|t| t.1 == "WARNING").collect();
    assert_eq!((entered.len(), left.len()), (1, 1), "{log:?}");
    // It left only after hold_samples samples without a warning reason, and above the clearing
    // level (hysteresis). seq = index + 1.
    let last_below_warn = axis.iter().rposition(|&d| d < cfg.warn_axis_m).unwrap() as u64 + 1;
    let left_seq = left[0].0;
    assert!(
        left_seq >= last_below_warn + cfg.hold_samples as u64,
        "{log:?} last below warn {last_below_warn}"
    );
    assert!(
        axis[left_seq as usize - 1] >= cfg.clear_axis_m,
        "{log:?}: left WARNING below the clearing level"
    );
}

#[test]
fn kill_9_of_each_stage_is_fault_then_restart_and_safe_only_after_fresh_data() {
    let mut run = Run::new("").unwrap();
    let restart =
        r#"mode = "on-failure", backoff_ms = 50, backoff_max_ms = 200, max_restarts = 10"#;
    let text = pipeline(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"repeat\"",
            config_dir().join("test-safe-hold.toml").display()
        ),
        restart,
    );
    // Tighter topic deadlines here: the budget within which a kill must show as FAULT.
    let text = text.replace("deadline_ms = 500\nhop", "deadline_ms = 100\nhop");
    std::fs::write(&run.config, &text).unwrap();
    run.start_supervisor().unwrap();
    let health = HealthWatch::open(&run).unwrap();
    let node = iox::create_node("e2e-alert-watch", &run.iox_config()).unwrap();
    let alerts = iox::watch::<Alert>(&node, services::ALERT).unwrap();
    // The CRASHED bit comes from waitpid (a deadline would give OUTPUT_SILENT), which is what
    // this test checks; how fast, on an idle machine, is measured by scripts/bench-latency and
    // the soak. The bound only has to hold on a loaded machine too.
    let budget = Duration::from_secs(1);

    let wait_alert = |timeout: Duration,
                      mut pred: Box<dyn FnMut(&Alert) -> bool + '_>|
     -> Option<(Alert, Instant)> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            while let Ok(Some(a)) = alerts.subscriber.receive() {
                if pred(&a) {
                    return Some((*a, Instant::now()));
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        None
    };

    for stage in ["fk", "distance", "alert", "acquire"] {
        let (_, _) = wait_alert(
            Duration::from_secs(15),
            Box::new(|a| a.state() == AlertState::Safe),
        )
        .unwrap_or_else(|| panic!("SAFE before killing {stage}\n{}", run.logs()));
        let (h, _) = health
            .wait_for(Duration::from_secs(5), |h| {
                h.stage(stage).is_some_and(|s| s.pid != 0)
            })
            .unwrap();
        let pid = h.stage(stage).unwrap().pid;
        let killed_ns = clearance_messages::monotonic_ns();
        // SAFETY: plain syscall on a stage of our supervisor.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        // Reaction times from the publishers' own stamps (CLOCK_MONOTONIC), so that a slow test
        // process cannot blur them.
        let (h, _) = health
            .wait_for(Duration::from_secs(5), |h| {
                h.stage(stage)
                    .is_some_and(|s| s.faults & fault::CRASHED != 0)
            })
            .unwrap();
        let health_after = Duration::from_nanos(h.t_acquired_ns.saturating_sub(killed_ns));
        assert!(
            health_after <= budget,
            "{stage}: Health fault after {health_after:?}\n{}",
            run.logs()
        );
        if stage != "alert" {
            let (a, _) = wait_alert(
                Duration::from_secs(5),
                Box::new(|a| a.state() == AlertState::Fault),
            )
            .unwrap_or_else(|| panic!("no FAULT after killing {stage}\n{}", run.logs()));
            let fault_after = Duration::from_nanos(a.stamps.alert_ns.saturating_sub(killed_ns));
            assert!(
                fault_after <= budget,
                "{stage}: FAULT after {fault_after:?} (seq {})",
                a.seq
            );
        }
        // Restarted, and SAFE again only on data acquired after the kill.
        let (safe, _) = wait_alert(
            Duration::from_secs(15),
            Box::new(|a| a.state() == AlertState::Safe),
        )
        .unwrap_or_else(|| panic!("never SAFE again after killing {stage}\n{}", run.logs()));
        assert!(
            safe.t_acquired_ns > killed_ns,
            "{stage}: SAFE on a sample acquired before the kill"
        );
        let (h, _) = health
            .wait_for(Duration::from_secs(5), |h| {
                h.stage(stage)
                    .is_some_and(|s| s.is_healthy() && s.pid != pid)
            })
            .unwrap();
        assert_eq!(h.stage(stage).unwrap().restarts, 1, "{stage}");
    }
    drop(alerts);
    drop(node);
    drop(health);
    run.signal_supervisor(libc::SIGINT);
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(15)).unwrap(),
        0,
        "{}",
        run.logs()
    );
    assert!(
        run.leftovers().is_empty(),
        "left behind: {:?}",
        run.leftovers()
    );
}

/// The hardware path end to end: two simulated Gen3 arms and a simulated NDI tracker on
/// loopback (real sockets), acquire's `kortex` backend recording what it received, fk, distance
/// and alert. The live alert transitions must equal those the library computes offline from the
/// very samples acquire took from the simulators' trajectories.
#[test]
fn kortex_backend_with_simulated_arms_and_tracker_alerts_as_computed_offline() {
    let mut live = Run::new("").unwrap();
    let recording = live.dir.join("kortex-session.csv");
    // Ports of this run's own (tests of other processes may run at the same time).
    let base = 23000 + (std::process::id() % 500) as u16 * 20;
    let approach = scenario("approach.toml");
    let acquire = format!("backend = \"kortex\"\nrecord = \"{}\"", recording.display());
    let kortex = format!(
        r#"
[kortex]
rate_hz = 1000

[[kortex.arm]]
host = "127.0.0.1"
tcp_port = {a1t}
udp_port = {a1u}
request_timeout_us = 50000
reconnect_backoff_ms = 100

[[kortex.arm]]
host = "127.0.0.1"
tcp_port = {a2t}
udp_port = {a2u}
request_timeout_us = 50000
reconnect_backoff_ms = 100

[kortex.tracker]
mode = "capi"
host = "127.0.0.1"
port = {ndi}
poll_hz = 60
timeout_ms = 200
max_age_ms = 500
reconnect_backoff_ms = 100
calibration = [
    {{ translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] }},
    {{ translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] }},
]
"#,
        a1t = base,
        a1u = base + 1,
        a2t = base + 10,
        a2u = base + 11,
        ndi = base + 19,
    );
    let mut text = pipeline(&live, &acquire, NO_RESTART);
    // The kortex source runs until stopped: the simulators play the 9 s approach, then hold.
    text = text.replace("finishes_run = true", "finishes_run = false");
    text = text.replace("tick_ms = 50", "tick_ms = 50\nmax_seconds = 12");
    // The simulators start first, as stages of the same supervisor (robot 2's marker 1.2 m along
    // x and turned 180 degrees about z: the scenario's base).
    let sims = format!(
        r#"
[[supervisor.stages]]
name = "sim-arm1"
binary = "clearance-sim-gen3"
args = ["--tcp-port", "{a1t}", "--udp-port", "{a1u}", "--scenario", "{approach}", "--arm", "1"]

[[supervisor.stages]]
name = "sim-arm2"
binary = "clearance-sim-gen3"
args = ["--tcp-port", "{a2t}", "--udp-port", "{a2u}", "--scenario", "{approach}", "--arm", "2"]

[[supervisor.stages]]
name = "sim-ndi"
binary = "clearance-sim-ndi"
args = ["--port", "{ndi}", "--tool", "1,0,0,0,0,0,-1500", "--tool", "0,0,0,1,1200,0,-1500"]
"#,
        a1t = base,
        a1u = base + 1,
        a2t = base + 10,
        a2u = base + 11,
        ndi = base + 19,
    );
    let first_stage = text.find("[[supervisor.stages]]").unwrap();
    text.insert_str(first_stage, &sims);
    text.push_str(&kortex);
    std::fs::write(&live.config, text).unwrap();

    live.start_supervisor().unwrap();
    let code = live.wait_supervisor(Duration::from_secs(40)).unwrap();
    assert_eq!(code, 0, "{}", live.logs());
    assert!(
        live.leftovers().is_empty(),
        "left behind: {:?}",
        live.leftovers()
    );
    let live_log = read_event_log(&live.dir.join("alert-events.jsonl")).unwrap();
    let live_t = on_samples(&live_log);
    assert!(
        live_t.iter().any(|t| t.2 == "WARNING"),
        "the simulated approach must warn: {live_t:?}\n{}",
        live.logs()
    );
    let (offline_t, axis) = offline_transitions(&recording, &alert_config(&live));
    assert!(axis.len() > 8000, "{} samples recorded", axis.len());
    assert_eq!(
        live_t, offline_t,
        "live alert transitions differ from the offline library"
    );
}
