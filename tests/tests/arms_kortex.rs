//! Three and four arms on the kortex backend end to end (issue 24): one simulated Gen3 per arm
//! (a clearance-sim-gen3 process each, on its own loopback address, playing arm k of
//! config/scenarios/arms3_approach.toml or arms4_approach.toml over the Kortex protocol) and one
//! simulated NDI tracker with a tool per cart, started by the supervisor with acquire's kortex
//! backend (one session per arm), fk, distance and alert, real processes over real sockets and
//! shared memory. The approach of arms 2 and 3 (three arms) or 3 and 4 (four) is a WARNING naming
//! that pair, SAFE when clear; the last arm's link cut is a FAULT naming it, arm 2's hidden tool
//! one naming arm 2, arm 1's NaN joints one naming arm 1; `--check` refuses a wrong N-arm kortex
//! file (exit 2, naming it).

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

/// The scenarios' carts as NDI tools (qw,qx,qy,qz,tx,ty,tz; mm), tool k on arm k's: tool 1 at
/// the tracker's origin 1.5 m away, tool 2 1.2 m along x turned 180 deg about z (base2), tool 3
/// at (1.2, 1.2) and tool 4 at (0, 1.2), both turned -90 deg (base3, base4 of
/// arms3_approach.toml and arms4_approach.toml); every base is measured relative to tool 1.
const TOOLS: [&str; 4] = [
    "1,0,0,0,0,0,-1500",
    "0,0,0,1,1200,0,-1500",
    "0.7071067811865476,0,0,-0.7071067811865476,1200,1200,-1500",
    "0.7071067811865476,0,0,-0.7071067811865476,0,1200,-1500",
];

const NAMES: [&str; 4] = ["camera", "left", "right", "assist"];

#[test]
fn three_kortex_arms_warn_on_their_pair_and_a_silent_arm_is_a_fault_naming_it() {
    kortex_arms_end_to_end(3, "arms3_approach.toml", [2, 3]);
}

#[test]
fn four_kortex_arms_warn_on_their_pair_and_a_silent_arm_4_is_a_fault_naming_it() {
    kortex_arms_end_to_end(4, "arms4_approach.toml", [3, 4]);
}

/// `n` simulated Kortex arms (one clearance-sim-gen3 each on 127.0.0.k playing arm k of
/// config/scenarios/`scenario`) and one sim-ndi with a tool per cart, through the whole
/// pipeline: the scenario's approach a WARNING naming `pair`, SAFE when clear; arm n's link cut
/// a FAULT naming arm n; arm 2's tool hidden a FAULT naming arm 2; arm 1's joints NaN a FAULT
/// naming arm 1; a clean stop.
fn kortex_arms_end_to_end(n: usize, scenario: &str, pair: [u64; 2]) {
    let mut run = Run::new("").unwrap();
    // Ports of this run's own (the same on the loopback addresses: each arm has its own), and
    // apart for each arm count (the tests run at once).
    let port = 13000 + (std::process::id() % 400) as u16 * 20 + (n as u16 - 3) * 10;
    let (udp, ndi) = (port + 1, port + 9);
    let scenario = config_dir().join("scenarios").join(scenario);
    let scenario = scenario.display();
    let dir = run.dir.display().to_string();
    let mut tables = String::new();
    let mut sims = String::new();
    for k in 1..=n {
        let base = if k > 1 { "base = \"ndi\"\n" } else { "" };
        tables.push_str(&format!(
            "\n[[arms]]\nname = \"{}\"\nkortex = \"127.0.0.{k}\"\n{base}",
            NAMES[k - 1]
        ));
        sims.push_str(&format!(
            r#"
[[supervisor.stages]]
name = "sim-arm{k}"
binary = "clearance-sim-gen3"
args = ["--bind", "127.0.0.{k}", "--tcp-port", "{port}", "--udp-port", "{udp}", "--scenario", "{scenario}", "--arm", "{k}", "--control", "{dir}/sim-arm{k}.sock"]
"#
        ));
    }
    tables.push_str("\n[kortex]\nrate_hz = 1000\n");
    tables.push_str(
        &format!(
            "\n[[kortex.arm]]\ntcp_port = {port}\nudp_port = {udp}\nrequest_timeout_us = 50000\nreconnect_backoff_ms = 100\n"
        )
        .repeat(n),
    );
    let calibration =
        "    { translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n"
            .repeat(n);
    tables.push_str(&format!(
        "\n[kortex.tracker]\nmode = \"capi\"\nhost = \"127.0.0.1\"\nport = {ndi}\npoll_hz = 60\n\
         timeout_ms = 200\nmax_age_ms = 500\nreconnect_backoff_ms = 100\ncalibration = [\n{calibration}]\n"
    ));
    let tools: String = TOOLS[..n]
        .iter()
        .map(|t| format!(", \"--tool\", \"{t}\""))
        .collect();
    sims.push_str(&format!(
        "\n[[supervisor.stages]]\nname = \"sim-ndi\"\nbinary = \"clearance-sim-ndi\"\n\
         args = [\"--port\", \"{ndi}\"{tools}, \"--control\", \"{dir}/sim-ndi.sock\"]\n"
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

    // The approach of `pair` (7 s scenario): SAFE, WARNING naming that pair, SAFE.
    let approached = wait_until(Duration::from_secs(60), || {
        let states: Vec<String> = transitions(&run).iter().map(|v| to(v).to_owned()).collect();
        states.ends_with(&["WARNING".into(), "SAFE".into()])
    });
    let t = transitions(&run);
    assert!(approached, "{t:#?}\n{}", run.logs());
    // Before every session is up the samples are invalid (FAULT): from the first SAFE on.
    let first = t.iter().position(|v| to(v) == "SAFE").unwrap();
    let states: Vec<&str> = t[first..].iter().map(to).collect();
    assert_eq!(
        states,
        ["SAFE", "WARNING", "SAFE"],
        "{t:#?}\n{}",
        run.logs()
    );
    let warning = &t[first + 1];
    assert_eq!(warning["arms"], serde_json::json!(pair), "{warning:#}");
    let words = format!("arm {} and arm {}", pair[0], pair[1]);
    assert!(
        warning["pair"].as_str().unwrap().starts_with(&words),
        "{warning:#}"
    );
    let seen = t.len();

    // Arm n's link cut for 3 s (longer than the 500 ms staleness limit): a FAULT naming arm n.
    let answer = control(&run.dir.join(format!("sim-arm{n}.sock")), "drop-link 3000");
    assert_eq!(answer, "ok");
    // Every decision while the arm is lost names it (the Alert's bad_arms).
    let named = alert_where(Duration::from_secs(20), &|a| {
        a.state() == AlertState::Fault && a.bad_arms == 1 << (n - 1)
    });
    assert!(named.is_some(), "no FAULT naming arm {n}\n{}", run.logs());
    let faulted = wait_until(Duration::from_secs(20), || {
        transitions(&run)
            .iter()
            .skip(seen)
            .any(|v| to(v) == "FAULT")
    });
    let t = transitions(&run);
    assert!(faulted, "{t:#?}\n{}", run.logs());
    // The transition itself names arm n: stale because arm n's reading lags the others', from
    // the first decision (a loaded machine may add a FAULT of its own, naming none, before it).
    let named = format!("arm {n} invalid");
    let fault = t[seen..]
        .iter()
        .filter(|v| to(v) == "FAULT")
        .find(|v| v["arms_invalid"] == named.as_str());
    assert!(
        fault.is_some(),
        "no FAULT transition naming arm {n}: {t:#?}"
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

    // `command` to the simulator behind `socket`: the first FAULT after it names `arm`.
    let fault_names = |socket: &str, command: &str, arm: &str| {
        let n = transitions(&run).len();
        assert_eq!(control(&run.dir.join(socket), command), "ok");
        let faulted = wait_until(Duration::from_secs(20), || {
            transitions(&run).iter().skip(n).any(|v| to(v) == "FAULT")
        });
        let t = transitions(&run);
        assert!(faulted, "{t:#?}\n{}", run.logs());
        let fault = t[n..].iter().find(|v| to(v) == "FAULT").unwrap();
        assert_eq!(fault["arms_invalid"], arm, "{fault:#}");
    };

    // Arm 2's tool hidden: its base invalid, a FAULT naming arm 2.
    fault_names("sim-ndi.sock", "missing 2 3000", "arm 2 invalid");

    // Arm 1's joints NaN (fresh data, so no race with staleness): a FAULT naming arm 1.
    let recovered = wait_until(Duration::from_secs(30), || {
        transitions(&run).last().is_some_and(|v| to(v) == "SAFE")
    });
    assert!(recovered, "{:#?}\n{}", transitions(&run), run.logs());
    fault_names("sim-arm1.sock", "nan 1000", "arm 1 invalid");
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
