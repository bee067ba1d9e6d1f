//! ROS 2 in and out, against an independent DDS: Eclipse Cyclone DDS's Python binding (the DDS
//! of rmw_cyclonedds_cpp, tests/python/ros2_peer.py) publishes JointState and tf as a dual-arm
//! ros2_kortex launch does and reads every topic clearance-ros2 publishes, while the real
//! pipeline runs on acquire's ros2 backend (docs/ros2.md).
//!
//! Every test runs inside a private network namespace it creates (clearance_e2e::netns): loopback
//! only, so no discovery or data traffic reaches the machine's real interface.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use clearance_e2e::netns::inside_private_netns;
use clearance_e2e::{config_dir, read_event_log, LoggedTransition, Pipeline, Run};
use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The Python environment with cyclonedds (scripts/setup-test-python): outside the namespace,
/// where the package index can be reached.
fn python_ready() {
    let out = Command::new(root().join("scripts/setup-test-python"))
        .output()
        .expect("run scripts/setup-test-python");
    assert!(
        out.status.success(),
        "scripts/setup-test-python failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The ros2 pipeline of a test: acquire on ROS 2 (`source`: more [ros2_source] keys), fk,
/// distance, the alert (no neural estimate) and the observer clearance-ros2, with the tests'
/// generous limits (staleness 500 ms: a loaded machine must not make a FAULT of a late sample;
/// the source's max_age_ms is derived from it).
fn ros2_pipeline(run: &Run, source: &str, record: bool) -> String {
    let acquire = if record {
        format!(
            "backend = \"ros2\"\nrecord = \"{}\"",
            run.dir.join("acquired.csv").display()
        )
    } else {
        "backend = \"ros2\"".to_owned()
    };
    Pipeline::new(run, &acquire)
        .finishes_run(false)
        .tables(&format!(
            "\n[ros2_source]\npublisher_window_ms = 300\n{source}\n\n[ros2]\nstatus_hz = 20\nmarkers_hz = 5\nstale_ms = 1000\n"
        ))
        .stages(
            r#"
[[supervisor.stages]]
name = "ros2"
binary = "clearance-ros2"
observer = true
restart = { mode = "never" }"#,
        )
        .render()
}

/// The Cyclone DDS peer with `args`, its JSON lines to `out`.
fn peer(args: &[&str], out: &Path) -> Child {
    Command::new(root().join(".venv-test/bin/python"))
        .arg(root().join("tests/python/ros2_peer.py"))
        .args(args)
        .stdout(std::fs::File::create(out).unwrap())
        .stderr(std::fs::File::create(out.with_extension("err")).unwrap())
        .stdin(Stdio::null())
        .spawn()
        .expect("start the Cyclone DDS peer")
}

fn wait_child(mut c: Child, timeout: Duration, what: &str, err: &Path) {
    let end = std::time::Instant::now() + timeout;
    loop {
        if let Some(status) = c.try_wait().unwrap() {
            assert!(
                status.success(),
                "{what} failed ({status}):\n{}",
                std::fs::read_to_string(err).unwrap_or_default()
            );
            return;
        }
        if std::time::Instant::now() > end {
            let _ = c.kill();
            panic!(
                "{what} did not end within {timeout:?}:\n{}",
                std::fs::read_to_string(err).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The peer's output, split by the script's step labels: (label, lines read during it).
fn by_step(out: &Path) -> Vec<(String, Vec<Value>)> {
    let mut steps: Vec<(String, Vec<Value>)> = vec![("before".into(), Vec::new())];
    for line in std::fs::read_to_string(out).unwrap().lines() {
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        if v["event"] == "step" {
            steps.push((v["label"].as_str().unwrap().to_owned(), Vec::new()));
        } else if v["event"] == "script done" {
            // What is read after the script (the silence at its end) is no step's.
            steps.push(("after".into(), Vec::new()));
        } else {
            steps.last_mut().unwrap().1.push(v);
        }
    }
    steps
}

fn step<'a>(steps: &'a [(String, Vec<Value>)], label: &str) -> &'a [Value] {
    &steps
        .iter()
        .find(|(l, _)| l == label)
        .unwrap_or_else(|| panic!("no step {label}"))
        .1
}

fn on<'a>(lines: &'a [Value], topic: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
    lines.iter().filter(move |v| v["topic"] == topic)
}

/// The levels of the `clearance` DiagnosticStatus on `topic` during a step.
fn levels(lines: &[Value], topic: &str) -> Vec<u64> {
    on(lines, topic)
        .map(|v| {
            let s = &v["status"][0];
            assert_eq!(s["name"], "clearance", "{v}");
            s["level"].as_u64().unwrap()
        })
        .collect()
}

fn floats(lines: &[Value], topic: &str) -> Vec<f64> {
    on(lines, topic)
        .map(|v| v["data"].as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// The last part of a step (what it settled to): from its middle on.
fn tail(v: &[Value]) -> &[Value] {
    &v[v.len() / 2..]
}

/// The peer plays `steps` (written to the run's script.json) and listens `listen_s` seconds
/// (within `timeout_s`), with more peer arguments `extra`; what it read, by step.
fn play_script(
    run: &Run,
    steps: Value,
    listen_s: &str,
    timeout_s: u64,
    extra: &[&str],
) -> Vec<(String, Vec<Value>)> {
    let script = run.dir.join("script.json");
    std::fs::write(&script, serde_json::to_string_pretty(&steps).unwrap()).unwrap();
    let out = run.dir.join("peer.jsonl");
    let mut args = vec![
        "script",
        "--script",
        script.to_str().unwrap(),
        "--base2",
        BASE2,
        "--listen-seconds",
        listen_s,
    ];
    args.extend_from_slice(extra);
    let p = peer(&args, &out);
    wait_child(
        p,
        Duration::from_secs(timeout_s),
        "the Cyclone DDS peer",
        &out.with_extension("err"),
    );
    by_step(&out)
}

/// Both arms leaning in on joint 2 by `j2` rad, robot 2 facing robot 1 from 1.2 m (the approach
/// scenario's geometry): 0.2 rad is 0.84 m apart, 0.65 rad about 0.14 m (WARNING).
fn q(j2: f64) -> Value {
    let mut q = vec![0.0; 14];
    q[1] = j2;
    q[8] = j2;
    serde_json::json!(q)
}

const BASE2: &str = "1.2,0,0,3.141592653589793";

fn stop(run: &mut Run) {
    run.signal_supervisor(libc::SIGINT);
    let code = run.wait_supervisor(Duration::from_secs(20)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    assert!(
        run.leftovers().is_empty(),
        "left behind: {:?}",
        run.leftovers()
    );
}

#[test]
fn a_cyclone_peer_drives_the_pipeline_and_reads_every_clearance_topic() {
    python_ready();
    if !inside_private_netns("a_cyclone_peer_drives_the_pipeline_and_reads_every_clearance_topic") {
        return;
    }
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, ros2_pipeline(&run, "", false)).unwrap();
    run.start_supervisor().unwrap();
    let zero = vec![0.0; 14];
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q(0.2), "dq": zero},
        {"label": "far", "hold_s": 1.5, "rate": 400, "q": q(0.2), "dq": zero},
        {"label": "close", "hold_s": 1.5, "rate": 400, "q": q(0.65), "dq": zero},
        {"label": "silent", "hold_s": 2.0, "silent": true},
        {"label": "back", "hold_s": 2.5, "rate": 400, "q": q(0.2), "dq": zero},
    ]);
    let steps = play_script(&run, steps, "11.5", 90, &[]);
    stop(&mut run);
    let logs = run.logs();

    // Far apart: SAFE (OK), the distances above the threshold, full speed.
    let far = step(&steps, "far");
    let l = levels(far, "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 0),
        "far: {l:?}\n{logs}"
    );
    assert!(!levels(far, "/diagnostics").is_empty());
    let axis = floats(far, "/clearance/axis_distance");
    assert!(
        axis.len() > 100 && axis.iter().all(|&d| d > 0.5),
        "far: {axis:?}"
    );
    let surface = floats(far, "/clearance/surface_distance");
    assert!(!surface.is_empty() && surface.iter().all(|&d| d > 0.3 && d < 0.84));
    let scale = floats(far, "/clearance/velocity_scale");
    assert!(
        !scale.is_empty() && scale.iter().all(|&s| s == 1.0),
        "far: {scale:?}"
    );
    let st = &on(far, "/clearance/status").last().unwrap()["status"][0];
    for key in [
        "state",
        "priority",
        "seq",
        "axis_distance_m",
        "surface_distance_m",
        "mesh_distance_m",
        "neural_distance_m",
        "predicted_distance_m",
        "closest_links",
    ] {
        assert!(st["values"][key].is_string(), "no {key}: {st}");
    }
    assert_eq!(st["values"]["state"], "SAFE");
    assert_eq!(st["values"]["priority"], "none", "{st}");
    assert!(
        st["message"]
            .as_str()
            .unwrap()
            .starts_with("SAFE, no alarm"),
        "{st}"
    );

    // Close: WARNING (WARN), the axis distance below 0.2 m, the scale between 0 and 1.
    let close = tail(step(&steps, "close"));
    let l = levels(close, "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 1),
        "close: {l:?}\n{logs}"
    );
    let axis = floats(close, "/clearance/axis_distance");
    assert!(
        !axis.is_empty() && axis.iter().all(|&d| d < 0.2 && d > 0.0),
        "close: {axis:?}"
    );
    let scale = floats(close, "/clearance/velocity_scale");
    assert!(
        !scale.is_empty() && scale.iter().all(|&s| s > 0.0 && s < 1.0),
        "close: {scale:?}"
    );
    // The alarm priority as the Alert carries it (issue 25): medium, in the value and the words.
    for v in on(close, "/clearance/status") {
        let st = &v["status"][0];
        assert_eq!(st["values"]["priority"], "medium", "{st}");
        assert!(
            st["message"]
                .as_str()
                .unwrap()
                .starts_with("WARNING, medium priority !!"),
            "{st}"
        );
    }

    // ROS silent: blind, FAULT (ERROR) and the scale 0; never OK.
    let silent = step(&steps, "silent");
    let l = levels(silent, "/clearance/status");
    assert!(l.contains(&2) && !l.contains(&0), "silent: {l:?}\n{logs}");
    let fault = on(silent, "/clearance/status")
        .find(|v| v["status"][0]["level"] == 2)
        .unwrap();
    let message = fault["status"][0]["message"].as_str().unwrap();
    assert!(
        message.starts_with("FAULT, high priority !!!") && message.contains("blind"),
        "{fault}"
    );
    assert_eq!(fault["status"][0]["values"]["priority"], "high", "{fault}");
    let scale = floats(tail(silent), "/clearance/velocity_scale");
    assert!(
        !scale.is_empty() && scale.iter().all(|&s| s == 0.0),
        "silent: {scale:?}"
    );

    // Back: SAFE again.
    let back = tail(step(&steps, "back"));
    let l = levels(back, "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 0),
        "back: {l:?}\n{logs}"
    );

    // rviz markers in robot 1's base frame: both arms' capsules and the closest pair's line.
    let markers: Vec<&Value> = steps
        .iter()
        .flat_map(|(_, v)| on(v, "/clearance/markers"))
        .collect();
    assert!(!markers.is_empty(), "no MarkerArray");
    let m = markers.last().unwrap()["markers"].as_array().unwrap();
    let shaped: Vec<&Value> = m.iter().filter(|m| m["action"] == 0).collect();
    assert!(shaped.iter().all(|m| m["frame"] == "arm_1_base_link"));
    let cylinders = shaped.iter().filter(|m| m["type"] == 3).count();
    // Six links per arm have a length (the base point and the first joint's coincide).
    assert!(cylinders >= 12, "{cylinders} cylinders: {m:?}");
    let line = shaped
        .iter()
        .find(|m| m["ns"] == "closest_pair" && m["type"] == 4)
        .expect("the closest pair's line");
    assert_eq!(line["points"].as_array().unwrap().len(), 2);

    // The alert's own log: SAFE, WARNING, FAULT (blind), SAFE again.
    let log = read_event_log(&run.dir.join("alert-events.jsonl")).unwrap();
    let states: Vec<&str> = log.iter().map(|t| t.to.as_str()).collect();
    let want = ["SAFE", "WARNING", "FAULT", "SAFE"];
    let mut it = states.iter();
    for w in want {
        assert!(it.any(|s| *s == w), "{w} missing in {states:?}");
    }
}

/// Count of log lines containing `needle`.
fn count(logs: &str, needle: &str) -> usize {
    logs.lines().filter(|l| l.contains(needle)).count()
}

#[test]
fn bad_ros2_input_is_never_safe_is_logged_once_and_recovers() {
    python_ready();
    if !inside_private_netns("bad_ros2_input_is_never_safe_is_logged_once_and_recovers") {
        return;
    }
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, ros2_pipeline(&run, "", true)).unwrap();
    run.start_supervisor().unwrap();
    const TAG: f64 = 0.123;
    let tagged = |mut v: Vec<f64>| {
        v[0] = TAG;
        v
    };
    let good_q: Vec<f64> = serde_json::from_value(q(0.2)).unwrap();
    let names: Vec<String> = (1..=2)
        .flat_map(|a| (1..=7).map(move |j| format!("arm_{a}_joint_{j}")))
        .collect();
    let good =
        |label: &str| serde_json::json!({"label": label, "hold_s": 1.5, "rate": 400, "q": good_q});
    let mut nan = tagged(good_q.clone())
        .into_iter()
        .map(serde_json::Value::from)
        .collect::<Vec<_>>();
    nan[9] = "nan".into();
    let mut limits = tagged(good_q.clone());
    limits[8] = 2.5; // arm 2 joint 2: its limit is 2.24 rad
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": good_q},
        {"label": "missing", "hold_s": 1.0, "rate": 400, "q": good_q,
         "names": names[..13], "position": tagged(good_q.clone())[..13]},
        good("good 1"),
        {"label": "nan", "hold_s": 1.0, "rate": 400, "q": good_q, "names": names, "position": nan},
        good("good 2"),
        {"label": "limits", "hold_s": 1.0, "rate": 400, "q": limits},
        good("good 3"),
        {"label": "future", "hold_s": 1.0, "rate": 400, "q": tagged(good_q.clone()), "offset_ms": 1000},
        good("good 4"),
        {"label": "old", "hold_s": 1.0, "rate": 400, "q": tagged(good_q.clone()), "offset_ms": -2000},
        good("good 5"),
        {"label": "lengths", "hold_s": 1.0, "rate": 400, "q": tagged(good_q.clone()), "velocity": [0.0, 0.0, 0.0]},
        good("good 6"),
        {"label": "two writers", "hold_s": 1.0, "rate": 400, "q": good_q, "two_writers": true},
        // The window of the two writers (300 ms), then the FAULT hold (200 samples): a loaded
        // machine needs more than a second for both.
        {"label": "good 7", "hold_s": 3.0, "rate": 400, "q": good_q},
        {"label": "silent", "hold_s": 1.5, "silent": true},
        {"label": "good 8", "hold_s": 2.0, "rate": 400, "q": good_q},
    ]);
    let steps = play_script(&run, steps, "27", 120, &[]);
    stop(&mut run);
    let logs = run.logs();

    for (bad, after) in [
        ("missing", "good 1"),
        ("nan", "good 2"),
        ("limits", "good 3"),
        ("future", "good 4"),
        ("old", "good 5"),
        ("lengths", "good 6"),
        ("two writers", "good 7"),
        ("silent", "good 8"),
    ] {
        let l = levels(tail(step(&steps, bad)), "/clearance/status");
        assert!(
            !l.is_empty() && l.contains(&2) && !l.contains(&0),
            "{bad}: never SAFE, FAULT: {l:?}\n{logs}"
        );
        let l = levels(tail(step(&steps, after)), "/clearance/status");
        assert!(
            !l.is_empty() && l.iter().all(|&l| l == 0),
            "{after} after {bad}: recovered: {l:?}\n{logs}"
        );
    }
    // Each problem in one clear line, not one per sample.
    for (needle, n) in [
        ("missing from the JointState", 1),
        ("which is not a finite number", 1),
        ("outside its limit", 1),
        ("in the future", 1),
        ("old on arrival", 1),
        ("arrays of different lengths", 1),
    ] {
        assert_eq!(count(&logs, needle), n, "{needle:?}:\n{logs}");
    }
    let two = count(&logs, "published by two writers");
    assert!((1..=2).contains(&two), "two writers: {two}\n{logs}");
    let silent = count(&logs, "newest JointState is");
    assert!((1..=2).contains(&silent), "silence: {silent}\n{logs}");
    assert!(count(&logs, "ros2 input recovered") >= 8, "{logs}");

    // No bad message ever became a valid sample: every sample that carries a bad message's
    // values is invalid, and the refused ones never reached a sample at all.
    let samples = clearance_recording::read_recording(&run.dir.join("acquired.csv")).unwrap();
    let from_bad: Vec<_> = samples.iter().filter(|s| s.state.q[0] == TAG).collect();
    assert!(from_bad.len() > 100, "{} tagged samples", from_bad.len());
    for s in &from_bad {
        assert!(
            !s.state.revalidated().is_valid(),
            "seq {} is valid: {:?}",
            s.state.seq,
            s.state
        );
    }
}

#[test]
fn a_base_frame_missing_from_the_tf_tree_is_never_safe() {
    python_ready();
    if !inside_private_netns("a_base_frame_missing_from_the_tf_tree_is_never_safe") {
        return;
    }
    let mut run = Run::new("").unwrap();
    let source = "base_frames = [\"arm_1_base_link\", \"arm_9_base_link\"]";
    std::fs::write(&run.config, ros2_pipeline(&run, source, false)).unwrap();
    run.start_supervisor().unwrap();
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 2.0, "rate": 400, "q": q(0.2)},
        {"label": "good joints", "hold_s": 2.0, "rate": 400, "q": q(0.2)},
    ]);
    let steps = play_script(&run, steps, "4.5", 60, &[]);
    stop(&mut run);
    let logs = run.logs();
    let l = levels(step(&steps, "good joints"), "/clearance/status");
    assert!(!l.is_empty() && l.iter().all(|&l| l == 2), "{l:?}\n{logs}");
    assert_eq!(
        count(&logs, "frame \"arm_9_base_link\" is not in the tf tree"),
        1,
        "{logs}"
    );
}

/// Transitions decided on samples (not the end-of-run silence), seq shifted by `offset`.
fn on_samples(log: &[LoggedTransition], offset: u64, last: u64) -> Vec<(u64, String, String)> {
    log.iter()
        .filter(|t| t.source == "analytical" || t.source == "neural")
        .filter(|t| t.seq > offset && t.seq <= offset + last)
        .map(|t| (t.seq - offset, t.from.clone(), t.to.clone()))
        .collect()
}

#[test]
fn a_scenario_played_over_ros2_gives_the_mock_backends_alert_log() {
    python_ready();
    if !inside_private_netns("a_scenario_played_over_ros2_gives_the_mock_backends_alert_log") {
        return;
    }
    // The mock backend: the approach scenario, recorded.
    let mut mock = Run::new("").unwrap();
    let scenario = config_dir().join("scenarios/approach.toml");
    let acquire = format!(
        "backend = \"mock\"\nscenario = \"{}\"\nrecord = \"{}\"",
        scenario.display(),
        mock.dir.join("mock.csv").display()
    );
    std::fs::write(&mock.config, Pipeline::new(&mock, &acquire).render()).unwrap();
    mock.start_supervisor().unwrap();
    let code = mock.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", mock.logs());
    let played = clearance_recording::read_recording(&mock.dir.join("mock.csv")).unwrap();
    let mock_log = read_event_log(&mock.dir.join("alert-events.jsonl")).unwrap();

    // The same samples as JointState from the Cyclone DDS peer (1 kHz, stamped when sent).
    let mut ros = Run::new("").unwrap();
    // Idle samples only after a long stall of the peer, and histories deep enough on both ends
    // that a stalled acquire on a loaded machine loses no message: each message is one sample.
    std::fs::write(
        &ros.config,
        ros2_pipeline(&ros, "idle_publish_ms = 200\ndepth = 1000", true),
    )
    .unwrap();
    ros.start_supervisor().unwrap();
    let out = ros.dir.join("peer.jsonl");
    let p = peer(
        &[
            "play",
            "--csv",
            mock.dir.join("mock.csv").to_str().unwrap(),
            "--rate",
            "1000",
            "--base2",
            BASE2,
            "--depth",
            "1000",
        ],
        &out,
    );
    wait_child(
        p,
        Duration::from_secs(120),
        "the Cyclone DDS peer",
        &out.with_extension("err"),
    );
    std::thread::sleep(Duration::from_millis(1500));
    stop(&mut ros);
    let acquired = clearance_recording::read_recording(&ros.dir.join("acquired.csv")).unwrap();
    let first = acquired
        .iter()
        .position(|s| s.state.q[..14] == played[0].state.q[..14])
        .expect("the scenario's first sample over ROS 2");
    // Every message one sample, none lost, none repeated, bit for bit.
    for (k, m) in played.iter().enumerate() {
        let r = &acquired[first + k];
        assert_eq!(
            r.state.q[..14],
            m.state.q[..14],
            "sample {} of the scenario",
            k + 1
        );
        assert_eq!(
            r.state.dq[..14],
            m.state.dq[..14],
            "sample {} of the scenario",
            k + 1
        );
        assert!(
            r.state.revalidated().is_valid(),
            "sample {}: {:?}",
            k + 1,
            r.state
        );
    }
    let offset = acquired[first].state.seq - 1;
    let ros_log = read_event_log(&ros.dir.join("alert-events.jsonl")).unwrap();
    let n = played.len() as u64;
    let want = on_samples(&mock_log, 0, n);
    let got = on_samples(&ros_log, offset, n);
    assert!(want.len() >= 3, "{want:?}");
    assert_eq!(got, want, "ROS 2 log {ros_log:?}\nmock log {mock_log:?}");
}

/// SAFE in the tail of step `label`, and FAULT without any OK in the tail of each of `faults`.
fn settles(steps: &[(String, Vec<Value>)], safe: &[&str], faults: &[&str], logs: &str) {
    for label in safe {
        let l = levels(tail(step(steps, label)), "/clearance/status");
        assert!(
            !l.is_empty() && l.iter().all(|&l| l == 0),
            "{label}: SAFE: {l:?}\n{logs}"
        );
    }
    for label in faults {
        let l = levels(tail(step(steps, label)), "/clearance/status");
        assert!(
            !l.is_empty() && l.contains(&2) && !l.contains(&0),
            "{label}: FAULT, never SAFE: {l:?}\n{logs}"
        );
    }
}

#[test]
fn one_joint_state_topic_per_arm_from_config_end_to_end() {
    python_ready();
    if !inside_private_netns("one_joint_state_topic_per_arm_from_config_end_to_end") {
        return;
    }
    // One namespace per arm, both arms' joints named joint_1 .. joint_7.
    let mut run = Run::new("").unwrap();
    let source = "joint_states = [\"/arm_1/joint_states\", \"/arm_2/joint_states\"]\njoint_prefix = [\"\", \"\"]";
    std::fs::write(&run.config, ros2_pipeline(&run, source, false)).unwrap();
    run.start_supervisor().unwrap();
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q(0.2)},
        {"label": "far", "hold_s": 1.5, "rate": 400, "q": q(0.2)},
        {"label": "close", "hold_s": 1.5, "rate": 400, "q": q(0.65)},
        {"label": "arm 2 silent", "hold_s": 1.5, "rate": 400, "q": q(0.2), "topic_index": 0},
        {"label": "back", "hold_s": 2.5, "rate": 400, "q": q(0.2)},
    ]);
    let extra = [
        "--topics",
        "/arm_1/joint_states,/arm_2/joint_states",
        "--prefixes",
        ",",
    ];
    let steps = play_script(&run, steps, "11.5", 90, &extra);
    stop(&mut run);
    let logs = run.logs();
    settles(&steps, &["far", "back"], &["arm 2 silent"], &logs);
    // Both arms' readings reach the decision (SAFE needs both): close is WARNING.
    let l = levels(tail(step(&steps, "close")), "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 1),
        "close: {l:?}\n{logs}"
    );
    let silent = count(&logs, "arm 2: newest JointState is");
    assert!((1..=2).contains(&silent), "arm 2 silent: {silent}\n{logs}");
}

#[test]
fn a_best_effort_joint_state_publisher_drives_the_pipeline() {
    python_ready();
    if !inside_private_netns("a_best_effort_joint_state_publisher_drives_the_pipeline") {
        return;
    }
    // The sensor-data profile on both ends (a reliable reader does not match a best-effort
    // writer in DDS: the config says which).
    let mut run = Run::new("").unwrap();
    let source = "reliability = \"best_effort\"";
    std::fs::write(&run.config, ros2_pipeline(&run, source, false)).unwrap();
    run.start_supervisor().unwrap();
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q(0.2)},
        {"label": "far", "hold_s": 1.5, "rate": 400, "q": q(0.2)},
        {"label": "close", "hold_s": 1.5, "rate": 400, "q": q(0.65)},
        {"label": "silent", "hold_s": 1.5, "silent": true},
        {"label": "back", "hold_s": 2.5, "rate": 400, "q": q(0.2)},
    ]);
    let steps = play_script(&run, steps, "10.5", 90, &["--best-effort"]);
    stop(&mut run);
    let logs = run.logs();
    settles(&steps, &["far", "back"], &["silent"], &logs);
    let l = levels(tail(step(&steps, "close")), "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 1),
        "close: {l:?}\n{logs}"
    );
    let axis = floats(step(&steps, "far"), "/clearance/axis_distance");
    assert!(axis.len() > 100, "far: {} decisions", axis.len());
}

#[test]
fn a_stale_dynamic_transform_invalidates_the_base_and_recovers() {
    python_ready();
    if !inside_private_netns("a_stale_dynamic_transform_invalidates_the_base_and_recovers") {
        return;
    }
    // Robot 2's base only on /tf (a tracker or a mobile base, not latched), every tenth joint
    // message (40 Hz); older than tf_max_age_ms, the base is invalid: never SAFE.
    let mut run = Run::new("").unwrap();
    std::fs::write(
        &run.config,
        ros2_pipeline(&run, "tf_max_age_ms = 300", false),
    )
    .unwrap();
    run.start_supervisor().unwrap();
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q(0.2)},
        {"label": "tf live", "hold_s": 1.5, "rate": 400, "q": q(0.2)},
        {"label": "tf stale", "hold_s": 1.5, "rate": 400, "q": q(0.2), "tf_silent": true},
        {"label": "tf again", "hold_s": 2.5, "rate": 400, "q": q(0.2)},
    ]);
    let steps = play_script(&run, steps, "9", 90, &["--dynamic-tf"]);
    stop(&mut run);
    let logs = run.logs();
    settles(&steps, &["tf live", "tf again"], &["tf stale"], &logs);
    // One line for the ageing transform, not one per sample (its age is no part of the key).
    let stale = count(&logs, "robot 2's base: the transform of");
    assert!((1..=2).contains(&stale), "stale tf: {stale}\n{logs}");
}

/// The ros2 pipeline of a test (`source`: more [ros2_source] keys) with a simulated NDI Vega on
/// loopback for `base = "ndi"`: the `[ros2_source.tracker]` table (one identity calibration per
/// tool, tool k on arm k's cart) and the clearance-sim-ndi stage placing `tools`
/// ("qw,qx,qy,qz,tx,ty,tz", mm); the config and the simulator's control socket.
fn tracker_pipeline(run: &Run, source: &str, tools: &[&str]) -> (String, PathBuf) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let control = run.dir.join("sim-ndi.sock");
    let calibration =
        "    { translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n"
            .repeat(tools.len());
    let table = format!(
        "{source}\n\n[ros2_source.tracker]\nmode = \"capi\"\nhost = \"127.0.0.1\"\nport = {port}\n\
         poll_hz = 60\ntimeout_ms = 100\nmax_age_ms = 300\nreconnect_backoff_ms = 100\n\
         calibration = [\n{calibration}]"
    );
    let tools: String = tools
        .iter()
        .map(|t| format!(", \"--tool\", \"{t}\""))
        .collect();
    let mut config = ros2_pipeline(run, &table, false);
    config.push_str(&format!(
        "\n[[supervisor.stages]]\nname = \"sim-ndi\"\nbinary = \"clearance-sim-ndi\"\n\
         args = [\"--port\", \"{port}\", \"--control\", \"{}\"{tools}]\n",
        control.display()
    ));
    (config, control)
}

/// Sends `command` to a simulator's control socket `control` as soon as the peer (writing its
/// lines to `out`) begins the step `label`; the answer, or why there is none.
fn at_step(
    out: PathBuf,
    label: &'static str,
    control: PathBuf,
    command: &'static str,
) -> std::thread::JoinHandle<Result<String, String>> {
    std::thread::spawn(move || {
        let end = std::time::Instant::now() + Duration::from_secs(90);
        let spaced = format!("\"label\": \"{label}\"");
        let tight = format!("\"label\":\"{label}\"");
        while std::time::Instant::now() < end {
            let text = std::fs::read_to_string(&out).unwrap_or_default();
            if text.contains(&spaced) || text.contains(&tight) {
                return clearance_hardware::sim_control::send_command(&control, command)
                    .map_err(|e| e.to_string());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Err(format!("the peer never began the step {label:?}"))
    })
}

/// Tool 1 at the tracker's origin 1.5 m away, tool 2 1.2 m along x turned 180 deg about z, tool
/// 3 at (1.2, 1.2) turned -90 deg (the scripts' bases, BASE2 and THREE_BASES).
const TOOLS: [&str; 3] = [
    "1,0,0,0,0,0,-1500",
    "0,0,0,1,1200,0,-1500",
    "0.7071067811865476,0,0,-0.7071067811865476,1200,1200,-1500",
];

#[test]
fn robot_2s_base_from_the_ndi_tracker_with_ros2_joints() {
    python_ready();
    if !inside_private_netns("robot_2s_base_from_the_ndi_tracker_with_ros2_joints") {
        return;
    }
    // The joints from ROS 2, robot 2's base from a (simulated) NDI Vega on loopback: robot 1's
    // marker at the tracker's origin, robot 2's 1.2 m along x turned 180 deg about z (the
    // script's geometry); the peer's tf is not read (base = "ndi" subscribes no tf). The
    // tracker falls silent for 2 s in the middle: the base goes stale, FAULT, then recovers.
    let mut run = Run::new("").unwrap();
    let (config, control) = tracker_pipeline(&run, "base = \"ndi\"", &TOOLS[..2]);
    std::fs::write(&run.config, config).unwrap();
    run.start_supervisor().unwrap();
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q(0.2)},
        {"label": "far", "hold_s": 1.5, "rate": 400, "q": q(0.2)},
        {"label": "close", "hold_s": 1.5, "rate": 400, "q": q(0.65)},
        {"label": "tracker silent", "hold_s": 2.0, "rate": 400, "q": q(0.2)},
        {"label": "back", "hold_s": 3.0, "rate": 400, "q": q(0.2)},
    ]);
    // The tracker's silence starts with its step (the peer says when a step begins).
    let silencer = at_step(
        run.dir.join("peer.jsonl"),
        "tracker silent",
        control,
        "silence 2000",
    );
    // --dynamic-tf: the peer's bases on /tf, which nobody reads here (it would wait for a reader
    // of /tf_static).
    let steps = play_script(&run, steps, "11", 90, &["--dynamic-tf"]);
    let answer = silencer.join().unwrap();
    stop(&mut run);
    let logs = run.logs();
    assert_eq!(
        answer.as_deref(),
        Ok("ok"),
        "the simulator's control socket\n{logs}"
    );
    settles(&steps, &["far", "back"], &["tracker silent"], &logs);
    let l = levels(tail(step(&steps, "close")), "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 1),
        "close: WARNING with the tracker's base: {l:?}\n{logs}"
    );
    assert!(
        logs.contains("robot 2's base: newest tracker frame is"),
        "the stale base said in words:\n{logs}"
    );
}

/// Three arms on their own carts (issue 24): arms 1 and 2 from one dual-arm launch on
/// `/joint_states` (prefixes arm_1_, arm_2_), arm 3 from its own namespace (`/arm_3/joint_states`,
/// joints joint_1 ..), every base from `/tf_static` (arms3_in_turn's layout: arm 2 at 1.2 m on
/// x facing arm 1, arm 3 at (1.2, 1.2) facing -y).
const THREE_ARMS: &str = r#"
[[arms]]
name = "camera"
ros2_prefix = "arm_1_"

[[arms]]
name = "left"
base = "tf"
ros2_prefix = "arm_2_"

[[arms]]
name = "right"
base = "tf"
ros2_topic = "/arm_3/joint_states"
ros2_prefix = ""
ros2_base_frame = "arm_3_base_link"
"#;

const THREE_BASES: &str = "1.2,0,0,3.141592653589793;1.2,1.2,0,-1.5707963267948966";

/// Three arms: arm 2 turned on joint 1 towards arm 3, arms 2 and 3 leaning in by `j2` (0.2 rad
/// far apart, 0.65 rad about 0.14 m: WARNING), arm 1 at 0.2 rad.
fn q3(j2: f64) -> Value {
    let mut q = vec![0.0; 21];
    q[1] = 0.2;
    q[7] = std::f64::consts::FRAC_PI_2;
    q[8] = j2;
    q[15] = j2;
    serde_json::json!(q)
}

/// The transitions of the alert's event log as JSON (the annunciator's lines skipped), every
/// source: a silent input's FAULT may be decided on a sample or by the staleness timer.
fn decisions(run: &Run) -> Vec<Value> {
    std::fs::read_to_string(run.dir.join("alert-events.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v.get("event").is_none())
        .collect()
}

/// The peer's arms of THREE_ARMS: arms 1 and 2 on /joint_states, arm 3 on its own topic.
const THREE_PEER: [&str; 8] = [
    "--topics",
    "/joint_states,/arm_3/joint_states",
    "--arm-topics",
    "0,0,1",
    "--prefixes",
    "arm_1_,arm_2_,",
    "--bases",
    THREE_BASES,
];

/// Three arms (the pipeline of `run` started) through warmup, far, close (arms 2 and 3
/// approach), clear, `fault` (arm 3 at fault: `fault_keys` added to that step, `command` sent
/// to a simulator's control socket as it begins) and back, the peer with `extra` arguments; then
/// what every three-arm test checks: SAFE far, clear and back, FAULT and never OK in `fault`,
/// WARNING naming arms 2 and 3 while close, arm 3 named during the fault (never arms 1 or 2),
/// and the alert's log in order WARNING [2, 3], SAFE, FAULT, SAFE. The steps and the logs.
fn three_arms_decide(
    run: &mut Run,
    fault: &'static str,
    fault_keys: Value,
    command: Option<(PathBuf, &'static str)>,
    extra: &[&str],
) -> (Vec<(String, Vec<Value>)>, String) {
    let mut fault_step =
        serde_json::json!({"label": fault, "hold_s": 1.5, "rate": 400, "q": q3(0.2)});
    for (k, v) in fault_keys.as_object().into_iter().flatten() {
        fault_step[k] = v.clone();
    }
    let steps = serde_json::json!([
        {"label": "warmup", "hold_s": 3.0, "rate": 400, "q": q3(0.2)},
        {"label": "far", "hold_s": 1.5, "rate": 400, "q": q3(0.2)},
        {"label": "close", "hold_s": 2.0, "rate": 400, "q": q3(0.65)},
        {"label": "clear", "hold_s": 2.0, "rate": 400, "q": q3(0.2)},
        fault_step,
        {"label": "back", "hold_s": 2.5, "rate": 400, "q": q3(0.2)},
    ]);
    let sender = command
        .map(|(control, command)| at_step(run.dir.join("peer.jsonl"), fault, control, command));
    let mut args = THREE_PEER.to_vec();
    args.extend_from_slice(extra);
    let steps = play_script(run, steps, "14", 100, &args);
    let answer = sender.map(|s| s.join().unwrap());
    stop(run);
    let logs = run.logs();
    if let Some(answer) = answer {
        assert_eq!(
            answer.as_deref(),
            Ok("ok"),
            "the simulator's control socket\n{logs}"
        );
    }
    settles(&steps, &["far", "clear", "back"], &[fault], &logs);

    // The approach of arms 2 and 3: WARNING naming that pair, on ROS 2 too.
    let close = tail(step(&steps, "close"));
    let l = levels(close, "/clearance/status");
    assert!(
        !l.is_empty() && l.iter().all(|&l| l == 1),
        "close: {l:?}\n{logs}"
    );
    for v in on(close, "/clearance/status") {
        let st = &v["status"][0];
        let pair = st["values"]["pair"].as_str().unwrap();
        assert!(pair.starts_with("arm 2 and arm 3"), "{st}");
        assert!(
            st["values"]["closest_links"]
                .as_str()
                .unwrap()
                .starts_with("robot 2 link"),
            "{st}"
        );
        for key in ["pair_1_2_axis_distance_m", "pair_1_3_axis_distance_m"] {
            let d: f64 = st["values"][key].as_str().unwrap().parse().unwrap();
            assert!(d > 0.3, "{key} {d}: {st}");
        }
        let d: f64 = st["values"]["pair_2_3_axis_distance_m"]
            .as_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(d > 0.0 && d < 0.2, "pair 2-3 {d}: {st}");
    }

    // Arm 3 at fault: a FAULT naming arm 3 (a silent arm's from its first decision: its reading
    // lags the others'), on ROS 2; arms 1 and 2 are never named.
    let named: Vec<&Value> = on(tail(step(&steps, fault)), "/clearance/status")
        .filter(|v| v["status"][0]["level"] == 2)
        .filter(|v| v["status"][0]["values"]["arms_invalid"] == "arm 3 invalid")
        .collect();
    assert!(!named.is_empty(), "{fault}: no FAULT naming arm 3\n{logs}");
    assert!(
        named[0]["status"][0]["message"]
            .as_str()
            .unwrap()
            .ends_with("; arm 3 invalid"),
        "{}",
        named[0]
    );
    // (Before the first reading and after the last, every arm is named: no step's.)
    for label in ["far", "close", "clear", fault, "back"] {
        for v in on(step(&steps, label), "/clearance/status") {
            let invalid = &v["status"][0]["values"]["arms_invalid"];
            assert!(
                invalid == "none" || invalid == "arm 3 invalid" || invalid.is_null(),
                "{label}: {v}"
            );
        }
    }
    let log = decisions(run);
    let warning = log
        .iter()
        .find(|v| v["to"] == "WARNING")
        .unwrap_or_else(|| panic!("no WARNING: {log:#?}"));
    assert_eq!(warning["arms"], serde_json::json!([2, 3]), "{warning:#}");
    // In order (a loaded machine may add a FAULT of its own between them): WARNING, SAFE when
    // clear, FAULT while arm 3 is at fault, SAFE again.
    let mut states = log
        .iter()
        .skip_while(|v| v["to"] != "WARNING")
        .map(|v| v["to"].as_str().unwrap_or(""));
    for want in ["WARNING", "SAFE", "FAULT", "SAFE"] {
        assert!(states.any(|s| s == want), "{want} missing: {log:#?}");
    }
    // The transition to that FAULT names arm 3 itself, not only the Alerts after it.
    let named = log
        .iter()
        .skip_while(|v| v["to"] != "WARNING")
        .filter(|v| v["to"] == "FAULT")
        .any(|v| v["arms_invalid"] == "arm 3 invalid");
    assert!(named, "no FAULT transition naming arm 3: {log:#?}");
    (steps, logs)
}

#[test]
fn three_arms_over_ros2_name_the_pair_and_the_silent_arm() {
    python_ready();
    if !inside_private_netns("three_arms_over_ros2_name_the_pair_and_the_silent_arm") {
        return;
    }
    let mut run = Run::new("").unwrap();
    let mut config = ros2_pipeline(&run, "", false);
    config.push_str(THREE_ARMS);
    std::fs::write(&run.config, config).unwrap();
    run.start_supervisor().unwrap();
    let silent = serde_json::json!({"without_arms": [3]});
    let (steps, logs) = three_arms_decide(&mut run, "arm 3 silent", silent, None, &[]);
    let silent_lines = count(&logs, "arm 3: newest JointState is");
    assert!(
        (1..=2).contains(&silent_lines),
        "arm 3 silent: {silent_lines}\n{logs}"
    );
    // Arms 1 and 2 at most once: the silence after the script, when every arm stops.
    for arm in [1, 2] {
        let n = count(&logs, &format!("arm {arm}: newest JointState is"));
        assert!(n <= 1, "arm {arm} said silent {n} times\n{logs}");
    }

    // rviz: every arm's capsules, every pair's witness line and label, the closest pair's line.
    let markers = on(step(&steps, "far"), "/clearance/markers")
        .last()
        .unwrap_or_else(|| panic!("no MarkerArray while far\n{logs}"));
    let m: Vec<&Value> = markers["markers"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["action"] == 0)
        .collect();
    assert!(m.iter().all(|m| m["frame"] == "arm_1_base_link"));
    for arm in 1..=3 {
        let ns = format!("robot_{arm}");
        let cylinders = m
            .iter()
            .filter(|m| m["ns"] == ns.as_str() && m["type"] == 3)
            .count();
        assert!(cylinders >= 6, "{ns}: {cylinders} cylinders: {m:?}");
    }
    let pairs = m
        .iter()
        .filter(|m| m["ns"] == "pairs" && m["type"] == 4)
        .count();
    assert_eq!(pairs, 3, "every pair's witness line: {m:?}");
    let mut labels: Vec<&str> = m
        .iter()
        .filter(|m| m["ns"] == "pair_labels")
        .map(|m| m["text"].as_str().unwrap())
        .collect();
    labels.sort();
    assert_eq!(labels.len(), 3, "{labels:?}");
    for (label, pair) in labels.iter().zip(["arms 1-2", "arms 1-3", "arms 2-3"]) {
        assert!(label.starts_with(pair), "{labels:?}");
    }
    assert!(
        m.iter()
            .any(|m| m["ns"] == "closest_pair" && m["type"] == 4),
        "the closest pair's line: {m:?}"
    );
}

#[test]
fn three_arms_over_ros2_with_bases_from_the_ndi_tracker_name_the_pair_and_the_hidden_tool() {
    python_ready();
    if !inside_private_netns(
        "three_arms_over_ros2_with_bases_from_the_ndi_tracker_name_the_pair_and_the_hidden_tool",
    ) {
        return;
    }
    // THREE_ARMS with arm 2's and arm 3's bases from one (simulated) NDI Vega, tool k on arm
    // k's cart, instead of tf (which nobody reads then); tool 3 hidden for 1.5 s in the middle.
    let mut run = Run::new("").unwrap();
    let (mut config, control) = tracker_pipeline(&run, "", &TOOLS);
    config.push_str(&THREE_ARMS.replace("base = \"tf\"", "base = \"ndi\""));
    std::fs::write(&run.config, config).unwrap();
    run.start_supervisor().unwrap();
    // --dynamic-tf: the peer's bases on /tf, which nobody reads here (it would wait for a reader
    // of /tf_static).
    let hide = Some((control, "missing 3 1500"));
    let (_, logs) = three_arms_decide(
        &mut run,
        "tool 3 hidden",
        Value::Null,
        hide,
        &["--dynamic-tf"],
    );
    // Said once in words.
    let said = count(
        &logs,
        "robot 3's base: marker of robot 3 missing (NDI tracker)",
    );
    assert!((1..=2).contains(&said), "tool 3 hidden: {said}\n{logs}");
    assert_eq!(count(&logs, "robot 2's base: marker"), 0, "{logs}");
}

#[test]
fn check_refuses_what_three_ros2_arms_cannot_be() {
    // The shipped three-arm file passes; each mismatch is refused (exit 2), named.
    let base = std::fs::read_to_string(config_dir().join("ros2-3arms.toml")).unwrap();
    clearance_e2e::assert_check_refuses(&base, &[
        (
            "[ros2_source]\n",
            "[ros2_source]\njoint_prefix = [\"arm_1_\", \"arm_2_\"]\n",
            "[ros2_source] joint_prefix: with [[arms]] each arm's joint-name prefix is its [[arms]] ros2_prefix (one home)",
        ),
        (
            "[ros2_source]\n",
            "[ros2_source]\nbase_frames = [\"a\", \"b\"]\n",
            "[ros2_source] base_frames: with [[arms]] each arm's base frame is its [[arms]] ros2_base_frame",
        ),
        (
            "[ros2_source]\n",
            "[ros2_source]\njoint_states = [\"/joint_states\"]\n",
            "is its [[arms]] ros2_topic (one home)",
        ),
        (
            "ros2_prefix = \"arm_2_\"",
            "ros2_prefix = \"arm_1_\"",
            "arms 1 and 2 both read the joints arm_1_joint_1 .. on /joint_states",
        ),
        (
            "ros2_base_frame = \"arm_3_base_link\"",
            "ros2_base_frame = \"arm_2_base_link\"",
            "arms 2 and 3 both have the base frame \"arm_2_base_link\"",
        ),
        (
            "base = \"tf\"                  # or",
            "base = \"ndi\"                 # or",
            "[ros2_source] tracker: arm 3 (\"right\") has base = \"ndi\": it needs a [ros2_source.tracker] table",
        ),
        (
            "ros2_topic = \"/arm_3/joint_states\"",
            "ros2_topic = \"arm_3/joint_states\"",
            "[arms] ros2_topic: arm 3 (\"right\"): \"arm_3/joint_states\"",
        ),
    ]);
}

#[test]
fn check_refuses_a_wrong_tracker_of_three_ros2_arms() {
    // The shipped NDI file passes; its tracker is refused as the kortex backend's would be.
    let base = std::fs::read_to_string(config_dir().join("ros2-ndi-3arms.toml")).unwrap();
    let third =
        "    { translation_m = [0.0, 0.0, 0.05], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n]";
    clearance_e2e::assert_check_refuses(&base, &[
        (
            third,
            "]",
            "[ros2_source] tracker.calibration: mode = \"capi\" needs one calibration per arm (tool k on arm k's cart): 3 arms, found 2",
        ),
        (
            "mode = \"capi\"",
            "mode = \"fixed\"\nbase2 = { xyz = [1.0, 0.0, 0.0] }",
            "[ros2_source] tracker.mode: mode = \"fixed\": with [[arms]] a measured base is the arm's own base = \"fixed\"",
        ),
        ("host = \"192.168.1.20\"", "hots = \"192.168.1.20\"", "hots"),
        (
            "\n[ros2_source.tracker]\n",
            "\n[not_the_tracker]\n",
            "arm 2 (\"left\") has base = \"ndi\": it needs a [ros2_source.tracker] table",
        ),
    ]);
}
