//! Three arms on the kortex backend end to end (issue 24): three simulated Gen3 arms (one
//! clearance-sim-gen3 process each, on its own loopback address, playing arms 1-3 of
//! config/scenarios/arms3_approach.toml over the Kortex protocol) and one simulated NDI tracker
//! with a tool per cart, started by the supervisor with acquire's kortex backend (one session
//! per arm), fk, distance and alert, real processes over real sockets and shared memory. The
//! approach of arms 2 and 3 is a WARNING naming that pair, SAFE when clear; arm 3's link cut is
//! a FAULT naming arm 3; `--check` refuses a wrong N-arm kortex file (exit 2, naming it).

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

use clearance_e2e::{config_dir, wait_until, Pipeline, Run};
use clearance_messages::{services, Alert, AlertState};
use clearance_supervisor::iox;

/// The decisions of the run's event log (the annunciator's lines skipped), as JSON.
fn transitions(run: &Run) -> Vec<serde_json::Value> {
    let Ok(text) = std::fs::read_to_string(run.dir.join("alert-events.jsonl")) else {
        return Vec::new();
    };
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("event").is_none())
        .filter(|v| v["source"] == "analytical" || v["source"] == "neural")
        .collect()
}

fn to(v: &serde_json::Value) -> &str {
    v["to"].as_str().unwrap_or("")
}

/// One command to a simulator's control socket; its answer.
fn control(path: &Path, command: &str) -> String {
    let mut s = UnixStream::connect(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    writeln!(s, "{command}").unwrap();
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).unwrap();
    line.trim().to_owned()
}

#[test]
fn three_kortex_arms_warn_on_their_pair_and_a_silent_arm_is_a_fault_naming_it() {
    let mut run = Run::new("").unwrap();
    // Ports of this run's own (the same on the three loopback addresses: each arm has its own).
    let port = 13000 + (std::process::id() % 400) as u16 * 20;
    let scenario = config_dir().join("scenarios/arms3_approach.toml");
    let scenario = scenario.display();
    let dir = run.dir.display().to_string();
    let tables = format!(
        r#"
[[arms]]
name = "camera"
kortex = "127.0.0.1"

[[arms]]
name = "left"
kortex = "127.0.0.2"
base = "ndi"

[[arms]]
name = "right"
kortex = "127.0.0.3"
base = "ndi"

[kortex]
rate_hz = 1000

[[kortex.arm]]
tcp_port = {port}
udp_port = {udp}
request_timeout_us = 50000
reconnect_backoff_ms = 100

[[kortex.arm]]
tcp_port = {port}
udp_port = {udp}
request_timeout_us = 50000
reconnect_backoff_ms = 100

[[kortex.arm]]
tcp_port = {port}
udp_port = {udp}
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
    {{ translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] }},
]
"#,
        udp = port + 1,
        ndi = port + 9,
    );
    let mut sims = String::new();
    for k in 1..=3 {
        sims.push_str(&format!(
            r#"
[[supervisor.stages]]
name = "sim-arm{k}"
binary = "clearance-sim-gen3"
args = ["--bind", "127.0.0.{k}", "--tcp-port", "{port}", "--udp-port", "{udp}", "--scenario", "{scenario}", "--arm", "{k}", "--control", "{dir}/sim-arm{k}.sock"]
"#,
            udp = port + 1,
        ));
    }
    // Tools placing arms 2 and 3 as the scenario's bases (1.2 m along x turned 180 degrees; at
    // (1.2, 1.2) turned -90 degrees), every base relative to tool 1.
    sims.push_str(&format!(
        r#"
[[supervisor.stages]]
name = "sim-ndi"
binary = "clearance-sim-ndi"
args = ["--port", "{ndi}", "--tool", "1,0,0,0,0,0,-1500", "--tool", "0,0,0,1,1200,0,-1500", "--tool", "0.7071067811865476,0,0,-0.7071067811865476,1200,1200,-1500", "--control", "{dir}/sim-ndi.sock"]
"#,
        ndi = port + 9,
    ));
    let text = Pipeline::new(&run, "backend = \"kortex\"")
        .finishes_run(false)
        .tables(&tables)
        .stages(&sims)
        .render();
    std::fs::write(&run.config, &text).unwrap();
    run.start_supervisor().unwrap();
    let node = iox::create_node("e2e-arms-kortex", &run.iox_config()).unwrap();
    let alerts = iox::watch::<Alert>(&node, services::ALERT).unwrap();
    // The first Alert after `since` (older ones drained) that `pred` accepts, within `timeout`.
    let alert_where = |timeout: Duration, pred: &dyn Fn(&Alert) -> bool| -> Option<Alert> {
        while let Ok(Some(_)) = alerts.subscriber.receive() {}
        let end = std::time::Instant::now() + timeout;
        while std::time::Instant::now() < end {
            while let Ok(Some(a)) = alerts.subscriber.receive() {
                if pred(&a) {
                    return Some(*a);
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        None
    };

    // The approach of arms 2 and 3 (7 s scenario): SAFE, WARNING naming that pair, SAFE.
    let approached = wait_until(Duration::from_secs(60), || {
        let states: Vec<String> = transitions(&run).iter().map(|v| to(v).to_owned()).collect();
        states.ends_with(&["WARNING".into(), "SAFE".into()])
    });
    let t = transitions(&run);
    assert!(approached, "{t:#?}\n{}", run.logs());
    // Before the three sessions are up the samples are invalid (FAULT): from the first SAFE on.
    let first = t.iter().position(|v| to(v) == "SAFE").unwrap();
    let states: Vec<&str> = t[first..].iter().map(to).collect();
    assert_eq!(
        states,
        ["SAFE", "WARNING", "SAFE"],
        "{t:#?}\n{}",
        run.logs()
    );
    let warning = &t[first + 1];
    assert_eq!(warning["arms"], serde_json::json!([2, 3]), "{warning:#}");
    assert!(
        warning["pair"]
            .as_str()
            .unwrap()
            .starts_with("arm 2 and arm 3"),
        "{warning:#}"
    );
    let seen = t.len();

    // Arm 3's link cut for 3 s (longer than the 500 ms staleness limit): a FAULT naming arm 3.
    let answer = control(&run.dir.join("sim-arm3.sock"), "drop-link 3000");
    assert_eq!(answer, "ok");
    // Every decision while the arm is lost names it (the Alert's bad_arms).
    let named = alert_where(Duration::from_secs(20), &|a| {
        a.state() == AlertState::Fault && a.bad_arms == 0b100
    });
    assert!(named.is_some(), "no FAULT naming arm 3\n{}", run.logs());
    let faulted = wait_until(Duration::from_secs(20), || {
        transitions(&run)
            .iter()
            .skip(seen)
            .any(|v| to(v) == "FAULT")
    });
    let t = transitions(&run);
    assert!(faulted, "{t:#?}\n{}", run.logs());
    // The transition itself: arm 3 named, or (when the alert judged the held reading too old a
    // moment before acquire stopped serving it) blindness, stale_input, which names no arm.
    let fault = t[seen..].iter().find(|v| to(v) == "FAULT").unwrap();
    let stale = fault["reasons"]
        .as_array()
        .is_some_and(|r| r.iter().any(|x| x == "stale_input"));
    assert!(
        fault["arms_invalid"] == "arm 3 invalid" || stale,
        "{fault:#}"
    );
    // Back once the arm answers again; never SAFE in between.
    let recovered = wait_until(Duration::from_secs(30), || {
        transitions(&run).last().is_some_and(|v| to(v) == "SAFE")
    });
    let t = transitions(&run);
    assert!(recovered, "{t:#?}\n{}", run.logs());
    let after: Vec<&str> = t[seen..].iter().map(to).collect();
    assert_eq!(after.first(), Some(&"FAULT"), "{t:#?}");
    assert!(!after[..after.len() - 1].contains(&"SAFE"), "{t:#?}");

    // Arm 2's tool hidden: its base invalid, a FAULT naming arm 2.
    let n = t.len();
    let answer = control(&run.dir.join("sim-ndi.sock"), "missing 2 3000");
    assert_eq!(answer, "ok");
    let faulted = wait_until(Duration::from_secs(20), || {
        transitions(&run).iter().skip(n).any(|v| to(v) == "FAULT")
    });
    let t = transitions(&run);
    assert!(faulted, "{t:#?}\n{}", run.logs());
    let fault = t[n..].iter().find(|v| to(v) == "FAULT").unwrap();
    assert_eq!(fault["arms_invalid"], "arm 2 invalid", "{fault:#}");

    // Arm 1's joints NaN (fresh data, so no race with staleness): a FAULT naming arm 1.
    let recovered = wait_until(Duration::from_secs(30), || {
        transitions(&run).last().is_some_and(|v| to(v) == "SAFE")
    });
    assert!(recovered, "{:#?}\n{}", transitions(&run), run.logs());
    let n = transitions(&run).len();
    let answer = control(&run.dir.join("sim-arm1.sock"), "nan 1000");
    assert_eq!(answer, "ok");
    let faulted = wait_until(Duration::from_secs(20), || {
        transitions(&run).iter().skip(n).any(|v| to(v) == "FAULT")
    });
    let t = transitions(&run);
    assert!(faulted, "{t:#?}\n{}", run.logs());
    let fault = t[n..].iter().find(|v| to(v) == "FAULT").unwrap();
    assert_eq!(fault["arms_invalid"], "arm 1 invalid", "{fault:#}");
    drop(alerts);
    drop(node);

    run.signal_supervisor(libc::SIGINT);
    assert_eq!(
        run.wait_supervisor(Duration::from_secs(20)).unwrap(),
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

#[test]
fn check_refuses_a_wrong_n_arm_kortex_file() {
    let base = std::fs::read_to_string(config_dir().join("kortex-sim-3arms.toml")).unwrap();
    let table = "[[kortex.arm]]\ntcp_port = 21100\nudp_port = 21101\ncredentials = { username = \"admin\", password = \"admin\" }\nrequest_timeout_us = 20000\nreconnect_backoff_ms = 100\n\n";
    clearance_e2e::assert_check_refuses(&base, &[
        (
            "kortex = \"127.0.0.3\"\n",
            "",
            "arm 3 (\"right\") has no Kortex address",
        ),
        (
            "kortex = \"127.0.0.3\"",
            "kortex = \"127.0.0.2\"",
            "the Kortex address 127.0.0.2 is used by arms 2 and 3",
        ),
        (
            "[[kortex.arm]]\ntcp_port",
            "[[kortex.arm]]\nhost = \"127.0.0.1\"\ntcp_port",
            "[[kortex.arm]] 1 writes host",
        ),
        (
            table,
            "",
            "2 [[kortex.arm]] tables for 3 [[arms]] entries",
        ),
        (
            "    { translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n]",
            "]",
            "one calibration per arm (tool k on arm k's cart): 3 arms, found 2",
        ),
        (
            "base = \"ndi\"",
            "base = \"tf\"",
            "not a base source of the Kortex backend",
        ),
        (
            "[[arms]]\nname = \"camera\"",
            "[[arms]]\nname = \"a\"\nkortex = \"10.0.0.1\"\n\n[[arms]]\nname = \"b\"\nkortex = \"10.0.0.2\"\nbase = \"ndi\"\n\n[[arms]]\nname = \"camera\"",
            "5 [[arms]] entries",
        ),
    ]);
}
