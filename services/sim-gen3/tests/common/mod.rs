//! The clearance-sim-gen3 binary started for a test (binary.rs, velocities.rs): its ephemeral
//! ports from the first line it prints, a client of it, SIGTERM; killed when dropped.

// Each test file uses a part.
#![allow(dead_code)]

use clearance_hardware::kortex::{ArmClient, ArmConfig, Credentials};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};

pub struct Sim {
    pub child: Child,
    pub tcp: SocketAddr,
    pub udp: SocketAddr,
}

impl Sim {
    /// `clearance-sim-gen3 ARGS` on ephemeral ports, the credentials of the environment unset.
    pub fn start(args: &[&str]) -> Sim {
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
        let mut addr = |key: &str| -> SocketAddr {
            parts
                .next()
                .and_then(|p| p.strip_prefix(key))
                .unwrap_or_else(|| panic!("no {key} in {line:?}"))
                .parse()
                .unwrap()
        };
        let tcp = addr("tcp=");
        let udp = addr("udp=");
        Sim { child, tcp, udp }
    }

    /// A client of the simulator logging in as admin with `password`.
    pub fn client(&self, password: &str) -> ArmClient {
        let mut cfg = ArmConfig::new("127.0.0.1", self.tcp.port(), self.udp.port());
        // Far beyond scheduling delays on a loaded CI machine: only injected drops time out.
        cfg.request_timeout_us = 200_000;
        cfg.reconnect_backoff_ms = 20;
        cfg.credentials = Some(Credentials {
            username: "admin".into(),
            password: password.into(),
        });
        ArmClient::new(cfg)
    }

    /// SIGTERM; the exit code.
    pub fn terminate(mut self) -> i32 {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success());
        self.child.wait().unwrap().code().unwrap_or(-1)
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
