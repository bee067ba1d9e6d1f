//! The clearance-sim-gen3 binary as a process: ephemeral ports printed, a scenario's arm played,
//! injected loss counted by the client, wrong credentials refused, clean exit on SIGTERM.

use clearance_acquire::Scenario;
use clearance_hardware::kortex::{ArmClient, ArmConfig, Credentials, KortexError};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};

struct Sim {
    child: Child,
    tcp: SocketAddr,
    udp: SocketAddr,
}

impl Sim {
    fn start(args: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_clearance-sim-gen3"))
            .args(args)
            .env_remove("KORTEX_USERNAME")
            .env_remove("KORTEX_PASSWORD")
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        // "tcp=127.0.0.1:PORT udp=127.0.0.1:PORT"
        let mut parts = line.split_whitespace();
        let tcp = parts
            .next()
            .unwrap()
            .strip_prefix("tcp=")
            .unwrap()
            .parse()
            .unwrap();
        let udp = parts
            .next()
            .unwrap()
            .strip_prefix("udp=")
            .unwrap()
            .parse()
            .unwrap();
        Sim { child, tcp, udp }
    }

    fn client(&self, password: &str) -> ArmClient {
        let mut cfg = ArmConfig::new("127.0.0.1", self.tcp.port(), self.udp.port());
        // Far beyond scheduling delays on a loaded CI machine: only injected drops time out.
        cfg.request_timeout_us = 200_000;
        cfg.credentials = Some(Credentials {
            username: "admin".into(),
            password: password.into(),
        });
        ArmClient::new(cfg)
    }

    fn terminate(mut self) -> i32 {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        self.child.wait().unwrap().code().unwrap_or(-1)
    }
}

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
