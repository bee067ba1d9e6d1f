//! Issue 10: a recorder whose disk fills up, under the supervisor. Its files cannot grow past
//! 2 MiB (RLIMIT_FSIZE, set by a wrapper that starts the real recorder: the kernel refuses the
//! writes with EFBIG, as a full disk refuses them with ENOSPC, partial writes included; no root
//! needed; 2 MiB and not less, because the limit is also that of the recorder's iceoryx2 shared
//! memory, which must still be created). The recorder must keep running, count every sample it could not write and say so in
//! Health (NOT_RECORDING with the OS error, `dropped`), while the analytical chain keeps deciding
//! and nothing of it reaches the alert; every seq missing from the files is counted.

use std::collections::BTreeMap;
use std::os::unix::fs::PermissionsExt;
use std::time::Duration;

use clearance_e2e::{
    binary, config_dir, python_mcap, read_event_log, recordings, HealthWatch, Pipeline, Run,
};
use clearance_messages::health::fault;
use clearance_messages::services;
use clearance_recording::summary::summarize;

const LIMIT_KIB: u64 = 2048;

/// The recorder's own summary table (stdout): per topic (received, written, dropped, lost).
fn recorder_counts(out: &str) -> BTreeMap<String, (u64, u64, u64, u64)> {
    out.lines()
        .filter(|l| l.starts_with("clearance/"))
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let n = |i: usize| f.get(i)?.parse::<u64>().ok();
            Some((f[0].to_owned(), (n(1)?, n(2)?, n(3)?, n(4)?)))
        })
        .collect()
}

#[test]
fn a_recorder_on_a_full_disk_counts_every_sample_it_drops_in_health_and_the_chain_decides_on() {
    let mut run = Run::new("").unwrap();
    let dir = run.dir.display().to_string();
    let wrapper = run.dir.join("record-small-disk");
    std::fs::write(
        &wrapper,
        format!(
            "#!/usr/bin/env bash\nulimit -f {LIMIT_KIB}\nexec \"{}\" \"$@\" >>\"{dir}/record-stdout.txt\" 2>>\"{dir}/record-stderr.txt\"\n",
            binary("clearance-record").unwrap().display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    let scenario = config_dir().join("scenarios/approach.toml");
    let text = Pipeline::new(
        &run,
        &format!(
            "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"repeat\"",
            scenario.display()
        ),
    )
    .record(r#"mode = "never""#)
    .record_binary(wrapper.to_str().unwrap())
    .render();
    std::fs::write(&run.config, text).unwrap();
    let health = HealthWatch::open(&run).unwrap();
    run.start_supervisor().unwrap();
    let logs = |run: &Run| {
        format!(
            "{}\n--- recorder\n{}",
            run.logs(),
            std::fs::read_to_string(run.dir.join("record-stderr.txt")).unwrap_or_default()
        )
    };

    // Health says it: not recording, why, and how many samples are not in a file.
    let (h, _) = health
        .wait_for(Duration::from_secs(30), |h| {
            h.stage("record")
                .is_some_and(|s| s.faults & fault::NOT_RECORDING != 0 && s.dropped > 0)
        })
        .unwrap_or_else(|e| panic!("{e}\n{}", logs(&run)));
    let rec = *h.stage("record").unwrap();
    assert_eq!(rec.write_error, libc::EFBIG as u32, "{rec:?}");
    assert!(rec.is_observer());
    assert_eq!(h.faults, 0, "the pipeline's faults: {h:?}");
    let alert_seq = h.stage("alert").unwrap().last_seq;
    // The chain decides on, and the count grows.
    health
        .wait_for(Duration::from_secs(30), |h| {
            h.stage("alert")
                .is_some_and(|s| s.is_healthy() && s.last_seq > alert_seq + 500)
                && h.stage("record")
                    .is_some_and(|s| s.dropped > rec.dropped && s.pid == rec.pid)
                && h.faults == 0
        })
        .unwrap_or_else(|e| panic!("{e}\n{}", logs(&run)));
    // Until it has begun a third file (it tries a new one every second after a failure).
    let end = std::time::Instant::now() + Duration::from_secs(60);
    while recordings(&run).len() < 3 {
        assert!(
            std::time::Instant::now() < end,
            "no third file\n{}",
            logs(&run)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    run.signal_supervisor(libc::SIGTERM);
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", logs(&run));
    // No decision was made on Health: the recorder's trouble never reached the alert.
    let log = read_event_log(&run.dir.join("alert-events.jsonl")).unwrap();
    assert!(
        log.iter().all(|t| t.source != "health"),
        "a transition on Health: {log:?}"
    );
    assert!(log.iter().any(|t| t.to == "WARNING"), "{log:?}");

    // The recorder ran the whole run (never restarted), said what it dropped.
    let summary = run.summary().unwrap();
    let stage = summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "record")
        .unwrap()
        .clone();
    assert_eq!(stage["restarts"], 0, "{stage}");
    let not_recorded = stage["not_recorded"].as_u64().unwrap();
    assert!(not_recorded > 0, "{stage}");
    let out = std::fs::read_to_string(run.dir.join("record-stdout.txt")).unwrap();
    assert!(out.contains("NOT LOSSLESS"), "{out}");
    let counts = recorder_counts(&out);

    // Several files, each cut at the limit and readable up to its last complete chunk; what
    // they hold per topic is what the recorder counted written.
    let files = recordings(&run);
    assert!(files.len() >= 3, "{files:?}\n{out}");
    let mut in_files: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for f in &files {
        assert!(std::fs::metadata(f).unwrap().len() <= LIMIT_KIB * 1024);
        let mut seqs_of = BTreeMap::<String, Vec<u64>>::new();
        clearance_recording::for_each_message(f, |m| {
            if let Some(seq) = clearance_recording::read::seq_of(m.data) {
                seqs_of.entry(m.topic.to_owned()).or_default().push(seq);
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
        for (t, s) in seqs_of {
            in_files.entry(t).or_default().extend(s);
        }
    }
    // The independent reader agrees on the first (cut) file.
    let py = python_mcap(&files[0], true);
    let ours = summarize(&files[0]).unwrap();
    assert!(!ours.complete);
    for t in &ours.topics {
        assert_eq!(
            Some(t.messages),
            py["topics"][&t.topic]["count"].as_u64(),
            "{}",
            t.topic
        );
    }
    let mut counted = 0;
    for (topic, &(received, written, dropped, lost)) in &counts {
        let file_n = in_files.get(topic).map_or(0, Vec::len) as u64;
        assert_eq!(
            file_n, written,
            "{topic}: the files hold what was counted written"
        );
        assert_eq!(
            received,
            written + dropped,
            "{topic}: received = written + dropped"
        );
        counted += dropped + lost;
    }
    assert_eq!(
        counted, not_recorded,
        "the supervisor's count is the recorder's"
    );
    // Every seq the chain published is in a file or counted (from 1: the start gate waits
    // for the recorder; to the last: it is stopped last).
    let published = |topic: &str| {
        summary["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["topic"] == topic)
            .and_then(|t| t["last_seq"].as_u64())
            .unwrap()
    };
    for topic in [
        services::ARM_STATE,
        services::ARM_GEOMETRY,
        services::CLEARANCE,
    ] {
        let n = published(topic);
        let mut seqs = in_files.get(topic).cloned().unwrap_or_default();
        seqs.sort_unstable();
        let len = seqs.len();
        seqs.dedup();
        assert_eq!(seqs.len(), len, "{topic}: a seq twice");
        assert!(seqs.iter().all(|&s| (1..=n).contains(&s)), "{topic}");
        let (_, _, dropped, lost) = counts[topic];
        assert!(dropped > 0, "{topic}");
        assert_eq!(
            n - seqs.len() as u64,
            dropped + lost,
            "{topic}: every seq missing from the files is counted"
        );
    }
    // Nothing of the run's processes is left (the test's own Health subscriber gone first; its
    // process leaves the prefix's management segment, which iceoryx2 never removes: Run's drop
    // does).
    drop(health);
    let left: Vec<_> = run
        .leftovers()
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
