//! The supervisor with the design's mock publisher as its stage: real processes, real shared memory,
//! each test in its own iceoryx2 prefix and root path.

use std::time::Duration;

use clearance_e2e::{process_exists, HealthWatch, Run};
use clearance_messages::health::fault;
use clearance_messages::StageStatus;

const PUBLISHER: &str = env!("CARGO_BIN_EXE_clearance-e2e-mock-publisher");

/// A one-stage pipeline: the mock publisher on arm_state.
fn pipeline(publisher_args: &str, extra: &str) -> String {
    format!(
        r#"
[supervisor]
tick_ms = 50
drain_ms = 200
grace_ms = 2000
{extra}

[[supervisor.stages]]
name = "acquire"
binary = "{PUBLISHER}"
ports = "acquire"
args = [{publisher_args}]
deadline_ms = 20
hop_budget_us = 5000
finishes_run = true
restart = {{ mode = "on-failure", backoff_ms = 50, backoff_max_ms = 400, max_restarts = 3 }}
"#
    )
}

#[test]
fn no_sample_lost_at_1khz_over_10s() {
    let mut run = Run::new(&pipeline(
        r#""--rate-hz", "1000", "--samples", "10000""#,
        "",
    ))
    .unwrap();
    run.start_supervisor().unwrap();
    let code = run.wait_supervisor(Duration::from_secs(25)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let s = run.summary().unwrap();
    assert_eq!(s["stop_reason"], "finished", "{s:#}");
    let t = &s["topics"][0];
    assert_eq!(t["topic"], "clearance/arm_state");
    assert_eq!(t["received"], 10000, "{s:#}");
    assert_eq!(t["seqs"], 10000, "{s:#}");
    assert_eq!(t["lost"], 0, "{s:#}");
    assert_eq!(
        (t["first_seq"].as_u64(), t["last_seq"].as_u64()),
        (Some(1), Some(10000))
    );
    assert!(
        run.leftovers().is_empty(),
        "left behind: {:?}",
        run.leftovers()
    );
}

#[test]
fn kill_9_is_a_fault_at_once_then_restart_and_healthy_again() {
    let mut run = Run::new(&pipeline(r#""--rate-hz", "1000""#, "")).unwrap();
    run.start_supervisor().unwrap();
    let health = HealthWatch::open(&run).unwrap();
    let alive = |h: &clearance_messages::Health| {
        h.stage("acquire")
            .is_some_and(|s| s.is_healthy() && s.pid != 0)
    };
    let (h, _) = health
        .wait_for(Duration::from_secs(10), alive)
        .expect("acquire alive");
    let first_pid = h.stage("acquire").unwrap().pid;

    let killed_ns = clearance_messages::monotonic_ns();
    // SAFETY: plain syscall on a child of our supervisor.
    unsafe { libc::kill(first_pid as i32, libc::SIGKILL) };
    let (h, _) = health
        .wait_for(Duration::from_secs(5), |h| {
            h.stage("acquire")
                .is_some_and(|s| s.faults & fault::CRASHED != 0)
        })
        .expect("a CRASHED fault in Health");
    // CRASHED comes from waitpid, at once (a deadline would give OUTPUT_SILENT); the bound is
    // loose so that a loaded machine cannot fail it. From the supervisor's own publish stamp.
    let budget = Duration::from_secs(1);
    let after = Duration::from_nanos(h.t_acquired_ns.saturating_sub(killed_ns));
    assert!(after <= budget, "fault published {after:?} after the kill");
    assert_ne!(h.faults, 0, "the pipeline-wide fault bits carry the crash");

    let (h, _) = health
        .wait_for(Duration::from_secs(5), |h| {
            alive(h) && h.stage("acquire").unwrap().pid != first_pid
        })
        .unwrap_or_else(|e| panic!("restarted and publishing again: {e}\n{}", run.logs()));
    let s = h.stage("acquire").unwrap();
    assert_eq!(s.restarts, 1);
    assert_eq!(s.status(), Some(StageStatus::Alive));
    assert!(!process_exists(first_pid));

    run.signal_supervisor(libc::SIGINT);
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(10)).unwrap(),
        0,
        "{}",
        run.logs()
    );
    let summary = run.summary().unwrap();
    assert_eq!(summary["stages"][0]["crashes"], 1, "{summary:#}");
    assert_eq!(summary["stages"][0]["restarts"], 1, "{summary:#}");
}

#[test]
fn a_live_but_silent_stage_misses_its_deadline_then_recovers() {
    // 300 samples, 300 ms of silence (15 deadlines of 20 ms), then the rest.
    let mut run = Run::new(&pipeline(
        r#""--rate-hz", "1000", "--samples", "1500", "--pause-after", "300", "--pause-ms", "300""#,
        "",
    ))
    .unwrap();
    run.start_supervisor().unwrap();
    let health = HealthWatch::open(&run).unwrap();
    let silent = |h: &clearance_messages::Health| {
        h.stage("acquire")
            .is_some_and(|s| s.faults & fault::OUTPUT_SILENT != 0 && s.pid != 0)
    };
    let (h, _) = health
        .wait_for(Duration::from_secs(10), silent)
        .unwrap_or_else(|e| panic!("OUTPUT_SILENT in Health: {e}\n{}", run.logs()));
    assert_ne!(
        h.faults, 0,
        "the pipeline-wide fault bits carry the silence"
    );
    health
        .wait_for(Duration::from_secs(5), |h| {
            h.stage("acquire").is_some_and(|s| s.is_healthy())
        })
        .unwrap_or_else(|e| panic!("healthy again after the pause: {e}\n{}", run.logs()));
    assert_eq!(run.wait_supervisor(Duration::from_secs(20)).unwrap(), 0);
    let s = run.summary().unwrap();
    let misses = s["stages"][0]["deadline_misses"].as_u64().unwrap();
    // 300 ms of silence against a 20 ms deadline, watched every 5 ms: 14 or 15 misses (fewer if
    // a loaded machine delays the watch; never one per watch period, never none).
    assert!((5..=16).contains(&misses), "{misses} misses: {s:#}");
    assert_eq!(s["topics"][0]["lost"], 0, "{s:#}");
    assert_eq!(s["topics"][0]["seqs"], 1500, "{s:#}");
    assert_eq!(s["stages"][0]["crashes"], 0, "{s:#}");
}

#[test]
fn ctrl_c_stops_every_child_and_leaves_no_iceoryx2_resource() {
    let mut run = Run::new(&pipeline(r#""--rate-hz", "1000""#, "")).unwrap();
    run.start_supervisor().unwrap();
    let pid = {
        let health = HealthWatch::open(&run).unwrap();
        let (h, _) = health
            .wait_for(Duration::from_secs(10), |h| {
                h.stage("acquire").is_some_and(|s| s.is_healthy())
            })
            .expect("acquire alive");
        h.stage("acquire").unwrap().pid
    }; // the test's own node is gone before the check
    assert!(process_exists(pid));
    run.signal_supervisor(libc::SIGINT);
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(10)).unwrap(),
        0,
        "{}",
        run.logs()
    );
    assert!(!process_exists(pid), "stage {pid} still running");
    let summary = run.summary().unwrap();
    assert_eq!(summary["stop_reason"], "signal");
    assert!(
        run.leftovers().is_empty(),
        "left behind: {:?}",
        run.leftovers()
    );
}

#[test]
fn restart_limit_ends_the_run_with_exit_code_3() {
    // A publisher that cannot start (bad argument) exits 2 at once, every time.
    let mut run = Run::new(&pipeline(r#""--no-such-flag""#, "")).unwrap();
    run.start_supervisor().unwrap();
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(15)).unwrap(),
        3,
        "{}",
        run.logs()
    );
    let summary = run.summary().unwrap();
    assert_eq!(summary["gave_up"], "acquire");
    assert_eq!(summary["stages"][0]["restarts"], 3);
}

#[test]
fn an_observer_at_its_restart_limit_stays_down_and_the_run_goes_on() {
    let observer = format!(
        r#"
[[supervisor.stages]]
name = "view"
binary = "{PUBLISHER}"
args = ["--no-such-flag"]
observer = true
restart = {{ mode = "on-failure", backoff_ms = 50, backoff_max_ms = 100, max_restarts = 1 }}
"#
    );
    let text = pipeline(r#""--rate-hz", "1000", "--samples", "3000""#, "") + &observer;
    let mut run = Run::new(&text).unwrap();
    run.start_supervisor().unwrap();
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(20)).unwrap(),
        0,
        "{}",
        run.logs()
    );
    let summary = run.summary().unwrap();
    assert_eq!(summary["stop_reason"], "finished", "{summary:#}");
    assert!(summary["gave_up"].is_null(), "{summary:#}");
    assert_eq!(summary["stages"][1]["name"], "view");
    assert_eq!(summary["stages"][1]["restarts"], 1, "{summary:#}");
    assert_eq!(summary["topics"][0]["received"], 3000, "{summary:#}");
}

#[test]
fn config_errors_name_the_field_and_exit_2() {
    let mut run =
        Run::new(&pipeline("", "").replace("deadline_ms = 20", "deadline_ms = 0")).unwrap();
    run.start_supervisor().unwrap();
    assert_eq!(run.wait_supervisor(Duration::from_secs(10)).unwrap(), 2);
    let logs = run.logs();
    assert!(logs.contains("stages[0] (acquire).deadline_ms"), "{logs}");
}

#[test]
fn a_missing_stage_binary_exits_5() {
    let mut run =
        Run::new(&pipeline("", "").replace(PUBLISHER, "clearance-no-such-stage")).unwrap();
    run.start_supervisor().unwrap();
    assert_eq!(run.wait_supervisor(Duration::from_secs(10)).unwrap(), 5);
    assert!(
        run.logs().contains("clearance-no-such-stage"),
        "{}",
        run.logs()
    );
}

/// A death reaches Health at once even while the supervisor removes the resources of dead
/// iceoryx2 nodes. The removal is file-system work of unknown length (a killed stage's node took
/// tens of milliseconds on a loaded machine); in the run loop, as it was, a death learned meanwhile
/// waited for the whole removal (the soak's alert kill reported after 28 ms, docs/soak.md). Many
/// dead nodes make a removal long enough to kill a stage in the middle of it; the stage's restart
/// line, which the supervisor logs after the Health that reports the death, must come before the
/// removal's line. No timing is asserted: only that order.
#[test]
fn a_death_is_reported_while_dead_nodes_are_removed() {
    use std::os::unix::process::ExitStatusExt;
    const DEAD_NODES: &str = env!("CARGO_BIN_EXE_clearance-e2e-dead-nodes");
    const REMOVED: &str = "removed the stale iceoryx2 resources of ";
    // No restart within the test: a restarted stage's new node removes dead nodes itself.
    let config = pipeline(r#""--rate-hz", "1000""#, "").replace(
        "backoff_ms = 50, backoff_max_ms = 400",
        "backoff_ms = 60000, backoff_max_ms = 60000",
    );
    let mut run = Run::new(&config).unwrap();
    run.start_supervisor().unwrap();
    let health = HealthWatch::open(&run).unwrap();
    let (h, _) = health
        .wait_for(Duration::from_secs(10), |h| {
            h.stage("acquire")
                .is_some_and(|s| s.is_healthy() && s.pid != 0)
        })
        .unwrap_or_else(|e| panic!("acquire alive: {e}\n{}", run.logs()));
    let pid = h.stage("acquire").unwrap().pid;

    let removals = |logs: &str| -> Vec<(usize, f64)> {
        logs.lines()
            .filter_map(|l| {
                let rest = &l[l.find(REMOVED)? + REMOVED.len()..];
                let (count, rest) = rest.split_once(" dead node(s) in ")?;
                let ms = rest.strip_suffix(" ms")?;
                Some((count.parse().ok()?, ms.parse().ok()?))
            })
            .collect()
    };
    // The first removal after the `before`th of at least `min` nodes (a pass that began while the
    // helper died may have seen only some of its nodes dead): its index, count and time.
    let wait_removal = |before: usize, min: usize| -> (usize, usize, f64) {
        let end = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            let found = removals(&run.logs())
                .into_iter()
                .enumerate()
                .skip(before)
                .find(|(_, (count, _))| *count >= min);
            if let Some((i, (count, ms))) = found {
                return (i, count, ms);
            }
            assert!(
                std::time::Instant::now() < end,
                "no removal of the dead nodes logged\n{}",
                run.logs()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let leave_dead_nodes = |nodes: usize| {
        let out = std::process::Command::new(DEAD_NODES)
            .args(["--nodes", &nodes.to_string(), "--services", "8"])
            .env("CLEARANCE_IOX_PREFIX", &run.prefix)
            .env("CLEARANCE_IOX_ROOT", &run.root)
            .output()
            .unwrap();
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGKILL),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };

    // How many dead nodes this machine takes at least half a second to remove.
    let mut nodes = 25;
    loop {
        let before = removals(&run.logs()).len();
        leave_dead_nodes(nodes);
        let (_, count, ms) = wait_removal(before, nodes / 2);
        eprintln!("{count} dead nodes removed in {ms:.1} ms");
        if ms >= 500.0 || nodes >= 1600 {
            break;
        }
        nodes *= 2;
    }
    nodes *= 2;

    // The next removal begins within a tick (50 ms) and lasts a second or more: kill the stage
    // 100 ms into it.
    let before = removals(&run.logs()).len();
    leave_dead_nodes(nodes);
    std::thread::sleep(Duration::from_millis(100));
    // SAFETY: plain syscall on a child of our supervisor.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    health
        .wait_for(Duration::from_secs(60), |h| {
            h.stage("acquire")
                .is_some_and(|s| s.faults & fault::CRASHED != 0)
        })
        .unwrap_or_else(|e| panic!("a CRASHED fault in Health: {e}\n{}", run.logs()));
    let (nth, count, ms) = wait_removal(before, nodes / 2);
    eprintln!("killed during the removal of {count} dead nodes in {ms:.1} ms");
    let logs = run.logs();
    let line = |needle: &str, nth: usize| {
        logs.lines()
            .enumerate()
            .filter(|(_, l)| l.contains(needle))
            .nth(nth)
            .map(|(i, _)| i)
    };
    let killed = line("killed by signal 9", 0).expect("the kill logged");
    let removed = line(REMOVED, nth).expect("the removal logged");
    assert!(
        killed < removed,
        "the death was told only after the removal of {count} dead nodes ({ms:.1} ms)\n{logs}"
    );

    run.signal_supervisor(libc::SIGINT);
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(30)).unwrap(),
        0,
        "{}",
        run.logs()
    );
}
