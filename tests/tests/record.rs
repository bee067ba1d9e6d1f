//! The recorder under the supervisor: a real run recorded into MCAP and read back by an
//! independent reader (the Python `mcap` package, installed by scripts/setup-test-python) and by
//! ours; a replay of the recording reproduces the alert log; kill -9 of the recorder leaves a
//! readable file and the restart starts a new one; a damaged file is a clear error.

use std::collections::BTreeSet;
use std::process::Command;
use std::time::{Duration, Instant};

use clearance_e2e::{
    binary, config_dir, python_mcap as python_read, python_seqs as seqs, read_event_log,
    recordings, HealthWatch, LoggedTransition, Pipeline, Run,
};
use clearance_messages::services;
use clearance_recording::summary::summarize;
use serde_json::Value;

/// The pipeline of the run (mock or replay acquire, fk, distance, alert without the neural
/// estimate) plus the recorder writing into the run's folder. `record_restart`: its restart policy.
fn pipeline(run: &Run, acquire: &str, record_restart: &str) -> String {
    Pipeline::new(run, acquire).record(record_restart).render()
}

fn scenario(name: &str) -> String {
    config_dir()
        .join("scenarios")
        .join(name)
        .display()
        .to_string()
}

fn run_to_end(run: &mut Run) -> Vec<LoggedTransition> {
    run.start_supervisor().unwrap();
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    read_event_log(&run.dir.join("alert-events.jsonl"))
        .unwrap_or_else(|e| panic!("{e:#}\n{}", run.logs()))
}

fn on_samples(log: &[LoggedTransition]) -> Vec<(u64, String, String)> {
    log.iter()
        .filter(|t| t.source == "analytical" || t.source == "neural")
        .map(|t| (t.seq, t.from.clone(), t.to.clone()))
        .collect()
}

#[test]
fn a_supervised_run_is_recorded_whole_and_its_replay_reproduces_the_alert_log() {
    let mut live = Run::new("").unwrap();
    let text = pipeline(
        &live,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"",
            scenario("approach.toml")
        ),
        "mode = \"never\"",
    );
    std::fs::write(&live.config, text).unwrap();
    let live_log = run_to_end(&mut live);
    let live_t = on_samples(&live_log);
    assert!(live_t.iter().any(|t| t.2 == "WARNING"), "{live_t:?}");
    let summary = live.summary().unwrap();
    let files = recordings(&live);
    assert_eq!(files.len(), 1, "{files:?}\n{}", live.logs());
    let file = &files[0];

    // The independent reader: channels, schemas, every seq, log times in order, attachments.
    let py = python_read(file, false);
    assert_eq!(py["complete"], true, "{py}");
    for topic in services::ALL {
        let c = &py["channels"][topic];
        if topic == services::NEURAL_CLEARANCE {
            continue; // no infer stage in this pipeline
        }
        if topic == services::ALARM_PAUSE && c.is_null() {
            continue; // no view and no pause asked in this run: nothing was recorded on it
        }
        assert_eq!(c["schema_encoding"], "jsonschema", "{topic}: {c}");
        assert_eq!(c["message_encoding"], "json", "{topic}: {c}");
        assert_eq!(c["schema_is_json"], true, "{topic}: {c}");
        assert!(
            c["schema"].as_str().unwrap().starts_with("clearance."),
            "{c}"
        );
        if topic == services::ALARM_PAUSE {
            continue; // no one asked for a pause in this run
        }
        assert_eq!(py["topics"][topic]["log_time_monotonic"], true, "{topic}");
    }
    assert_eq!(
        py["channels"]["clearance/scene"]["schema"],
        "foxglove.SceneUpdate"
    );
    assert!(py["topics"]["clearance/scene"]["count"].as_u64().unwrap() > 100);
    let attachments: Vec<&str> = py["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert!(attachments.contains(&"pipeline.toml"), "{attachments:?}");
    for t in summary["topics"].as_array().unwrap() {
        let topic = t["topic"].as_str().unwrap();
        let n = t["last_seq"].as_u64().unwrap();
        let recorded: BTreeSet<u64> = seqs(&py, topic).into_iter().filter(|&s| s != 0).collect();
        let published: BTreeSet<u64> = (1..=n).collect();
        assert_eq!(
            recorded.len() as u64,
            t["seqs"].as_u64().unwrap(),
            "{topic}"
        );
        assert_eq!(
            recorded, published,
            "{topic}: a seq is missing from the file"
        );
        if topic != services::ALERT {
            assert_eq!(
                seqs(&py, topic).len() as u64,
                n,
                "{topic}: one message per seq"
            );
        }
    }

    // Ours agrees.
    let ours = summarize(file).unwrap();
    assert!(ours.complete);
    for t in &ours.topics {
        assert_eq!(t.missing_seqs, 0, "{}", t.topic);
        assert_eq!(t.log_time_reversals, 0, "{}", t.topic);
        assert_eq!(
            t.messages,
            py["topics"][&t.topic]["count"].as_u64().unwrap(),
            "{}",
            t.topic
        );
    }
    let recorder_out = std::fs::read_to_string(live.dir.join("stdout.txt")).unwrap();
    assert!(recorder_out.contains("lossless:"), "{recorder_out}");

    // The replay of the MCAP file reproduces the live alert log exactly.
    let mut replay = Run::new("").unwrap();
    let text = pipeline(
        &replay,
        &format!(
            "backend = \"replay\"\nreplay = \"{}\"\nreplay_timing = \"fast\"\nfast_period_us = 500",
            file.display()
        ),
        "mode = \"never\"",
    );
    std::fs::write(&replay.config, text).unwrap();
    let replay_log = run_to_end(&mut replay);
    assert_eq!(
        on_samples(&replay_log),
        live_t,
        "the replay's transitions differ"
    );
    assert!(replay.leftovers().is_empty(), "{:?}", replay.leftovers());
}

fn clearance_cli(args: &[&str]) -> std::process::Output {
    Command::new(binary("clearance").unwrap())
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn kill_9_of_the_recorder_leaves_a_readable_file_and_its_restart_starts_a_new_one() {
    let mut run = Run::new("").unwrap();
    let text = pipeline(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"repeat\"",
            scenario("approach.toml")
        ),
        "mode = \"on-failure\", backoff_ms = 50",
    );
    std::fs::write(&run.config, text).unwrap();
    let health = HealthWatch::open(&run).unwrap();
    run.start_supervisor().unwrap();
    let (h, _) = health
        .wait_for(Duration::from_secs(30), |h| {
            h.stage("record").is_some_and(|s| s.pid != 0)
                && h.stage("alert").is_some_and(|s| s.last_seq > 1500)
        })
        .unwrap();
    let pid = h.stage("record").unwrap().pid;
    // Wait until something was flushed, then kill -9.
    let end = Instant::now() + Duration::from_secs(20);
    while recordings(&run)
        .first()
        .is_none_or(|f| std::fs::metadata(f).map_or(0, |m| m.len()) < 100_000)
    {
        assert!(Instant::now() < end, "nothing flushed\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: plain syscall on a process of this run.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    health
        .wait_for(Duration::from_secs(30), |h| {
            h.stage("record")
                .is_some_and(|s| s.pid != 0 && s.pid != pid && s.restarts >= 1)
        })
        .unwrap();
    // Let the new recorder write a little, then stop the run.
    let end = Instant::now() + Duration::from_secs(20);
    while recordings(&run).len() < 2 {
        assert!(Instant::now() < end, "no second file\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    run.signal_supervisor(libc::SIGTERM);
    run.wait_supervisor(Duration::from_secs(30)).unwrap();

    let files = recordings(&run);
    assert_eq!(files.len(), 2, "{files:?}");
    let (killed, restarted) = (&files[0], &files[1]);

    // The killed file: read by both readers up to its last complete chunk, every seq in order.
    let ours = summarize(killed).unwrap();
    assert!(!ours.complete);
    let arm = ours
        .topics
        .iter()
        .find(|t| t.topic == services::ARM_STATE)
        .expect("ArmState in the killed file");
    assert!(arm.messages > 500, "{arm:?}");
    assert_eq!((arm.first_seq, arm.missing_seqs), (Some(1), 0), "{arm:?}");
    let py = python_read(killed, true);
    assert_eq!(py["complete"], false, "{py}");
    let s = seqs(&py, services::ARM_STATE);
    assert_eq!(s, (1..=s.len() as u64).collect::<Vec<_>>());
    assert_eq!(s.len() as u64, arm.messages);

    // The restart's file is complete and new.
    assert!(summarize(restarted).unwrap().complete);
    assert_eq!(python_read(restarted, false)["complete"], true);

    // The CLI: a warning for the cut file, a named error for a damaged one.
    let k = killed.to_str().unwrap();
    let o = clearance_cli(&["recording", "summary", k]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("truncated"));
    let mut bytes = std::fs::read(killed).unwrap();
    // One bit inside the first chunk's compressed records (found by walking the records, so that
    // it never lands on a length field, which would read as a cut, however much the recorder
    // wrote before the kill on a busy machine).
    let at = first_chunk_data_middle(&bytes).expect("a complete chunk in the killed file");
    bytes[at] ^= 0x10;
    let damaged = run.dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let o = clearance_cli(&["recording", "summary", damaged.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        // named as damage to the records, or as the message it made unreadable
        err.contains("damaged.mcap")
            && (err.contains("damaged after") || err.contains(": message ")),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    // recover: a complete copy of what the cut file holds.
    let recovered = run.dir.join("recovered.mcap");
    let o = clearance_cli(&["recording", "recover", k, "-o", recovered.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = summarize(&recovered).unwrap();
    assert!(r.complete);
    assert_eq!(r.messages, ours.messages);
}

/// The offset of the middle of the first Chunk record's compressed records (MCAP: 8 magic bytes,
/// then records of opcode u8, length u64 LE, content; a Chunk, opcode 0x06, holds start and end
/// time u64, uncompressed size u64, crc u32, the compression name (u32 length + bytes), then the
/// records (u64 length + bytes)).
fn first_chunk_data_middle(bytes: &[u8]) -> Option<usize> {
    let u64_at =
        |i: usize| Some(u64::from_le_bytes(bytes.get(i..i + 8)?.try_into().ok()?) as usize);
    let u32_at =
        |i: usize| Some(u32::from_le_bytes(bytes.get(i..i + 4)?.try_into().ok()?) as usize);
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let (op, len) = (bytes[pos], u64_at(pos + 1)?);
        let content = pos + 9;
        if op == 0x06 && content + len <= bytes.len() {
            let name_len = u32_at(content + 28)?;
            let records_len_at = content + 32 + name_len;
            let records_len = u64_at(records_len_at)?;
            return (records_len > 0).then_some(records_len_at + 8 + records_len / 2);
        }
        pos = content + len;
    }
    None
}

const THREE_ARMS: &str =
    "[[arms]]\nname = \"camera\"\n\n[[arms]]\nname = \"left\"\nbase = \"scenario\"\n\n\
                          [[arms]]\nname = \"right\"\nbase = \"scenario\"\n";

/// The decisions on samples of a run with the pair each names ("arm 2 and arm 3, ...").
fn pairs_decided(run: &Run) -> Vec<(u64, String, String)> {
    let text = std::fs::read_to_string(run.dir.join("alert-events.jsonl")).unwrap();
    text.lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["source"] == "analytical" || v["source"] == "neural")
        .map(|v| {
            (
                v["seq"].as_u64().unwrap_or(0),
                v["to"].as_str().unwrap_or("").to_owned(),
                v["pair"].as_str().unwrap_or("").to_owned(),
            )
        })
        .collect()
}

/// The replay of a three-arm recording (fast timing, the same `[[arms]]`) decides the same
/// transitions as the live run, naming the same pairs.
fn assert_replay_decides(recording: &std::path::Path, live_t: &[(u64, String, String)]) {
    let mut replay = Run::new("").unwrap();
    let text = Pipeline::new(
        &replay,
        &format!(
            "backend = \"replay\"\nreplay = \"{}\"\nreplay_timing = \"fast\"\nfast_period_us = 500",
            recording.display()
        ),
    )
    .tables(THREE_ARMS)
    .render();
    std::fs::write(&replay.config, text).unwrap();
    run_to_end(&mut replay);
    assert_eq!(
        pairs_decided(&replay),
        live_t,
        "the replay's transitions differ"
    );
    assert!(replay.leftovers().is_empty(), "{:?}", replay.leftovers());
}

/// Three arms (issue 24) recorded whole: the independent reader sees three arms in ArmState
/// and ArmGeometry, three pairs in Clearance, every arm and every pair's label in the scene;
/// the replay of the file (three [[arms]] on the replay backend) decides the same transitions,
/// naming the same pair; `clearance recording export` gives the third arm's columns.
#[test]
fn three_arms_are_recorded_and_their_replay_names_the_same_pair() {
    let mut live = Run::new("").unwrap();
    let text = Pipeline::new(
        &live,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"",
            scenario("arms3_approach.toml")
        ),
    )
    .tables(THREE_ARMS)
    .record("mode = \"never\"")
    .render();
    std::fs::write(&live.config, text).unwrap();
    run_to_end(&mut live);
    let live_t = pairs_decided(&live);
    let warning = live_t
        .iter()
        .find(|t| t.1 == "WARNING")
        .unwrap_or_else(|| panic!("no WARNING: {live_t:?}\n{}", live.logs()));
    assert!(warning.2.starts_with("arm 2 and arm 3"), "{live_t:?}");
    let files = recordings(&live);
    assert_eq!(files.len(), 1, "{files:?}\n{}", live.logs());
    let file = &files[0];

    let py = python_read(file, false);
    assert_eq!(py["complete"], true, "{py}");
    for topic in [services::ARM_STATE, services::ARM_GEOMETRY] {
        assert_eq!(
            py["topics"][topic]["arm_counts"],
            serde_json::json!([3]),
            "{topic}: {}",
            py["topics"][topic]
        );
    }
    let fields = &py["topics"][services::CLEARANCE]["fields"];
    assert!(
        fields.as_array().unwrap().iter().any(|f| f == "pairs"),
        "{fields}"
    );
    let scene = &py["topics"]["clearance/scene"];
    assert_eq!(
        py["channels"]["clearance/scene"]["schema"],
        "foxglove.SceneUpdate"
    );
    let ids: BTreeSet<&str> = scene["entity_ids"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(
        ids,
        BTreeSet::from(["arm1", "arm2", "arm3", "closest_pair"]),
        "{scene}"
    );
    let texts: Vec<&str> = scene["texts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    // The closest pair's label names its arms; the two other pairs are labelled as well.
    assert!(
        texts.iter().any(|t| t.starts_with("arms 2-3 axis")),
        "{texts:?}"
    );
    for other in ["arms 1-2 axis", "arms 1-3 axis"] {
        assert!(
            texts.iter().any(|t| t.starts_with(other)),
            "{other}: {texts:?}"
        );
    }

    // Ours agrees: every seq there.
    let ours = summarize(file).unwrap();
    assert!(ours.complete);
    for t in &ours.topics {
        assert_eq!(t.missing_seqs, 0, "{}", t.topic);
    }

    // `clearance recording export`: ArmState as CSV with the third arm's joints and base.
    let csv = live.dir.join("arm_state.csv");
    let out = clearance_cli(&[
        "recording",
        "export",
        file.to_str().unwrap(),
        "--topic",
        services::ARM_STATE,
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "q.20",
        "bases.2.position.0",
        "bases.2.position.1",
        "arm_count",
    ] {
        assert!(header.contains(&col), "{col}: {header:?}");
    }
    assert!(!header.contains(&"q.21"), "{header:?}");
    let count = header.iter().position(|c| *c == "arm_count").unwrap();
    let x3 = header
        .iter()
        .position(|c| *c == "bases.2.position.0")
        .unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(
        rows.len() as u64,
        py["topics"][services::ARM_STATE]["count"].as_u64().unwrap()
    );
    assert!(
        rows.iter().all(|r| r[count] == "3" && r[x3] == "1.2"),
        "{:?}",
        &rows[..2]
    );

    // The replay of the three-arm file decides the same, naming the same pairs.
    assert_replay_decides(file, &live_t);
}

/// Three arms recorded by acquire into the CSV replay format (`r3_*` columns, docs/recording.md)
/// and replayed: the replay decides the same transitions, naming the same pairs.
#[test]
fn three_arms_recorded_to_csv_replay_naming_the_same_pairs() {
    let mut live = Run::new("").unwrap();
    let csv = live.dir.join("session.csv");
    let text = Pipeline::new(
        &live,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nrecord = \"{}\"",
            scenario("arms3_approach.toml"),
            csv.display()
        ),
    )
    .tables(THREE_ARMS)
    .render();
    std::fs::write(&live.config, text).unwrap();
    run_to_end(&mut live);
    let live_t = pairs_decided(&live);
    assert!(
        live_t
            .iter()
            .any(|t| t.1 == "WARNING" && t.2.starts_with("arm 2 and arm 3")),
        "{live_t:?}\n{}",
        live.logs()
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.contains(",r3_q7,") && header.contains(",r3_base_x,"),
        "{header}"
    );
    let rows = clearance_recording::read_recording(&csv).unwrap();
    assert!(!rows.is_empty() && rows.iter().all(|r| r.state.arms() == 3));

    assert_replay_decides(&csv, &live_t);
}
