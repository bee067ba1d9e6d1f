//! The clearance-sim-gen3 binary as a process: ephemeral ports printed, a scenario's arm played,
//! injected loss counted by the client, wrong credentials refused, clean exit on SIGTERM.

mod common;

use clearance_hardware::kortex::{ArmClient, KortexError};
use clearance_scenario::Scenario;
use common::Sim;
use std::path::Path;

#[test]
fn plays_a_scenario_arm_with_exact_injected_loss_and_exits_on_sigterm() {
    let scenario_path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios/approach.toml");
    let sim = Sim::start(&[
        "--scenario",
        scenario_path.to_str().unwrap(),
        "--arm",
        "2",
        "--drop-every",
        "5",
    ]);
    let scenario = Scenario::load(&scenario_path).unwrap();
    let arm2: Vec<[f64; 7]> = scenario
        .run(1)
        .map(|s| std::array::from_fn(|j| s.q[7 + j]))
        .collect();
    let mut c = sim.client("admin");
    let mut timeouts = 0;
    for _ in 0..100 {
        match c.poll() {
            Ok(r) => {
                // Every reading is one of the scenario's arm-2 samples (f32 degrees on the wire).
                let nearest = arm2
                    .iter()
                    .map(|q| {
                        q.iter()
                            .zip(&r.q)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max)
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    nearest < 1e-4,
                    "reading {:?} not on the trajectory ({nearest})",
                    r.q
                );
            }
            Err(KortexError::Timeout { .. }) => timeouts += 1,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(timeouts, 20);
    assert_eq!(c.stats().feedback, 80);
    assert_eq!(sim.terminate(), 0);
}

#[test]
fn refuses_wrong_credentials() {
    let sim = Sim::start(&["--password", "cart-secret"]);
    let e = sim.client("admin").poll().unwrap_err();
    assert!(e.is_auth_refused(), "{e}");
    assert!(sim.client("cart-secret").poll().is_ok());
    assert_eq!(sim.terminate(), 0);
}

/// A control socket path of this test process (removed by the simulator when it exits).
fn control_path(tag: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "clearance-sim-gen3-{tag}-{}.sock",
        std::process::id()
    ))
}

/// Poll until `ok` holds for a result, or panic after `secs` seconds.
fn poll_until(
    c: &mut ArmClient,
    secs: u64,
    what: &str,
    ok: impl Fn(&Result<clearance_hardware::kortex::ArmReading, KortexError>) -> bool,
) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        let r = c.poll();
        if ok(&r) {
            return;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "{what}: last poll {r:?}, stats {:?}",
            c.stats()
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

#[test]
fn the_control_socket_drops_the_link_refuses_logins_and_sends_nan() {
    use clearance_hardware::sim_control::send_command;
    let path = control_path("faults");
    let sim = Sim::start(&["--control", path.to_str().unwrap()]);
    let mut c = sim.client("admin");
    assert!(c.poll().is_ok());
    // A bad command is answered with the reason, and changes nothing.
    let reply = send_command(&path, "drop-link soon").unwrap();
    assert!(reply.starts_with("error drop-link: \"soon\""), "{reply}");
    let reply = send_command(&path, "explode 5").unwrap();
    assert!(reply.starts_with("error unknown command"), "{reply}");
    assert!(c.poll().is_ok());

    // NaN joints for a while, then real ones again.
    assert_eq!(send_command(&path, "nan 400").unwrap(), "ok");
    poll_until(
        &mut c,
        10,
        "NaN joints",
        |r| matches!(r, Ok(r) if r.q.iter().all(|q| q.is_nan())),
    );
    poll_until(
        &mut c,
        10,
        "finite joints again",
        |r| matches!(r, Ok(r) if r.q.iter().all(|q| q.is_finite())),
    );

    // Logins refused, then the link dropped: the reconnection is refused until both end.
    assert_eq!(send_command(&path, "refuse-login 600").unwrap(), "ok");
    assert_eq!(send_command(&path, "drop-link 100").unwrap(), "ok");
    poll_until(&mut c, 10, "the link is cut", |r| r.is_err());
    poll_until(
        &mut c,
        10,
        "login refused",
        |r| matches!(r, Err(e) if e.is_auth_refused()),
    );
    poll_until(&mut c, 20, "back after the fault", |r| r.is_ok());
    assert!(c.stats().reconnects >= 1, "{:?}", c.stats());

    // Replies delayed past the request timeout.
    assert_eq!(send_command(&path, "delay 300 500").unwrap(), "ok");
    poll_until(&mut c, 10, "delayed replies time out", |r| {
        matches!(r, Err(KortexError::Timeout { .. }))
    });
    poll_until(&mut c, 20, "prompt replies again", |r| r.is_ok());

    assert_eq!(sim.terminate(), 0);
    assert!(!path.exists(), "the control socket is removed at exit");
}
