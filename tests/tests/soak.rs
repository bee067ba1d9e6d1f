//! The fault soak's short version (docs/soak.md): `clearance-soak --minutes 0` injects every
//! fault once, back to back, each after the pipeline is SAFE again, on the mock and on the
//! kortex-sim backend. The test holds the soak to every check that does not depend on timing
//! (FAULT seen, no SAFE while a fault lasts, SAFE again only on fresh data, observers and the
//! neural stage never a FAULT, restarts, the alert surviving a full disk, a readable event log)
//! and to its report being complete; detection budgets, losses under load, false FAULTs and
//! memory growth are figures of the long soak, not of a test on a busy machine.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clearance_e2e::binary;
use serde_json::Value;

fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// Runs the short soak; its JSON report and its output.
fn short_soak(backend: &str) -> (Value, String) {
    let dir = std::env::temp_dir().join(format!(
        "clearance-soak-test-{backend}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("soak.json");
    let out_path = dir.join("out.txt");
    let mut child = Command::new(binary("clearance-soak").unwrap())
        .current_dir(repo_root())
        .args(["--minutes", "0", "--repeat", "1", "--backend", backend])
        .args(["--settle-timeout-s", "90", "--json"])
        .arg(&json)
        .env("RUST_LOG", "warn")
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("err.txt")).unwrap(),
        ))
        .spawn()
        .unwrap();
    let soak_pid = child.id();
    let end = Instant::now() + Duration::from_secs(900);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the short soak ran longer than 15 min");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    let output = format!(
        "--- stdout\n{}--- stderr\n{}",
        read("out.txt"),
        read("err.txt")
    );
    // Exit 1 is a failed check (judged below, timing ones excepted); 2 could not run at all.
    assert!(
        matches!(status.code(), Some(0) | Some(1)),
        "clearance-soak: {status:?}\n{output}"
    );
    let report: Value = serde_json::from_str(&read("soak.json")).unwrap_or_else(|e| {
        panic!("no JSON report ({e})\n{output}");
    });
    // Nothing of the run is left: its iceoryx2 files and its folder.
    let prefix = format!("soak{soak_pid}_");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(&prefix))
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    assert!(
        !std::env::temp_dir()
            .join(format!("clearance-{prefix}"))
            .exists(),
        "the soak's run folder is left"
    );
    let _ = std::fs::remove_dir_all(&dir);
    (report, output)
}

/// Every injection passed every check that does not depend on timing.
fn assert_untimed_checks(report: &Value, output: &str) {
    let injections = report["injections"].as_array().expect("injections");
    for inj in injections {
        for c in inj["checks"].as_array().expect("checks") {
            if c["timing"] == false {
                assert_eq!(
                    c["pass"], true,
                    "{}: {} failed: {}\n{output}",
                    inj["name"], c["name"], c["detail"]
                );
            }
        }
    }
    for s in report["skipped"].as_array().expect("skipped") {
        assert!(
            s["why"].as_str().is_some_and(|w| !w.is_empty()),
            "a skipped fault without a reason: {s}"
        );
    }
    assert_eq!(report["supervisor_exit_code"], 0, "{output}");
    assert_eq!(report["event_log_readable"], true, "{output}");
    assert!(
        report["samples"]["decided"].as_u64().unwrap() > 1000,
        "{output}"
    );
    assert!(
        !report["processes"].as_array().unwrap().is_empty(),
        "{output}"
    );
    // Never SAFE on data older than the staleness limit, under any load (a decision the
    // machine's own stall delayed between deciding and publishing is told apart by the probe).
    assert_eq!(report["safe_on_stale_data"], 0, "{output}");
}

fn names(report: &Value) -> Vec<String> {
    let mut v: Vec<String> = report["injections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap().to_owned())
        .collect();
    v.extend(
        report["skipped"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| format!("skipped {}", i["name"].as_str().unwrap())),
    );
    v
}

#[test]
fn short_soak_mock_every_fault_once() {
    let (report, output) = short_soak("mock");
    assert_untimed_checks(&report, &output);
    let n = names(&report);
    for f in [
        "kill-acquire",
        "kill-fk",
        "kill-distance",
        "kill-infer",
        "kill-alert",
        "kill-view",
        "kill-record",
        "freeze-fk",
        "freeze-infer",
    ] {
        assert!(n.iter().any(|x| x == f), "{f} not in {n:?}");
    }
    // The full disk is either injected or skipped with its reason, never silently passed.
    assert!(
        n.iter()
            .any(|x| x == "disk-full" || x == "skipped disk-full"),
        "{n:?}"
    );
    // The hardware faults need the kortex backend: skipped here, with the reason.
    assert!(n.iter().any(|x| x == "skipped arm-nan"), "{n:?}");
}

#[test]
fn short_soak_kortex_sim_every_fault_once() {
    let (report, output) = short_soak("kortex-sim");
    assert_untimed_checks(&report, &output);
    let n = names(&report);
    for f in ["kill-acquire", "kill-alert", "freeze-fk"] {
        assert!(n.iter().any(|x| x == f), "{f} not in {n:?}");
    }
    for f in [
        "arm-drop-link",
        "arm-late-replies",
        "arm-delay",
        "arm-refuse-login",
        "arm-nan",
        "tracker-silence",
        "tracker-freeze",
        "tracker-out-of-volume",
    ] {
        assert!(
            n.iter().any(|x| x == f || *x == format!("skipped {f}")),
            "{f} neither injected nor skipped: {n:?}"
        );
    }
    // Replies 2 ms late (within the staleness limit): every decision dated by its data, at
    // least 2 ms old (its check, not a timing one, passed above), where the sample's own
    // composition time would be younger: the end to end of the kortex simulator's `delay`.
    if n.iter().any(|x| x == "arm-late-replies") {
        let late = report["injections"]
            .as_array()
            .unwrap()
            .iter()
            .find(|i| i["name"] == "arm-late-replies")
            .unwrap();
        let dated = late["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == "decisions dated by their data")
            .unwrap_or_else(|| panic!("no dating check: {late}"));
        assert_eq!(
            dated["pass"], true,
            "{dated}
{output}"
        );
    }
}
