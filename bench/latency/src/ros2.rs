//! The ROS 2 runs: a pipeline file whose `[acquire] backend = "ros2"` (config/bench-ros2.toml)
//! is measured against a JointState publisher at 1 kHz, `clearance-ros2-play play` (the mock
//! scenario, header stamps taken when each message is written), and in the same run the raw DDS
//! one-way latency of the same messages to a second reader, `clearance-ros2-play listen`, placed
//! like acquire (issue 23, item 6). The supervisor's end-to-end figure is then the JointState's
//! header stamp to the alert's decision (the ros2 source dates a sample by its stamp).
//!
//! DDS must never reach a real interface: the harness re-executes itself in a private network
//! namespace (clearance_ros2::netns: loopback only, multicast on) before anything starts.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context, Result};
use clearance_supervisor::config::Realtime;
use serde::{Deserialize, Serialize};

/// The raw DDS one-way latency of one run (what `clearance-ros2-play listen` writes).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RawDds {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// Whether the pipeline file runs acquire on ROS 2.
pub fn is_ros2(config: &Path) -> bool {
    std::fs::read_to_string(config)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|d| {
            d.get("acquire")?
                .get("backend")?
                .as_str()
                .map(|b| b == "ros2")
        })
        .unwrap_or(false)
}

/// Outside the private namespace: this harness again inside one, with the same arguments (its
/// exit status); inside: None after checking that loopback is the only interface.
pub fn in_private_netns() -> Result<Option<std::process::ExitStatus>> {
    use clearance_ros2::netns;
    if netns::marked_inside() {
        if !netns::loopback_only() {
            bail!(
                "inside the private network namespace, interfaces {:?}: loopback only expected",
                netns::interfaces()?
            );
        }
        return Ok(None);
    }
    eprintln!("ROS 2 bench: re-running in a private network namespace (DDS on loopback only)");
    let status = netns::command(&std::env::current_exe()?)
        .args(std::env::args_os().skip(1))
        .status()
        .context("run unshare -n (util-linux; needs root)")?;
    Ok(Some(status))
}

/// The publisher and the raw reader of one run.
pub struct Peers {
    play: Child,
    listen: Child,
    json: PathBuf,
}

impl Peers {
    /// Start the raw reader (placed like acquire: `listen_rt`) and the publisher (on
    /// `play_rt`), which waits for two readers (acquire's and the raw one) before its first
    /// message and plays for `seconds`.
    pub fn start(
        bin_dir: &Path,
        root: &Path,
        seconds: f64,
        listen_rt: &Realtime,
        play_rt: &Realtime,
        place: impl Fn(u32, &Realtime),
    ) -> Result<Peers> {
        let exe = bin_dir.join("clearance-ros2-play");
        let json = root.join("raw-dds.json");
        let _ = std::fs::remove_file(&json);
        let listen = Command::new(&exe)
            .args(["listen", "--seconds", &format!("{seconds}"), "--json"])
            .arg(&json)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .with_context(|| format!("start {}", exe.display()))?;
        place(listen.id(), listen_rt);
        let play = Command::new(&exe)
            .args([
                "play",
                "--rate",
                "1000",
                "--repeat",
                "--seconds",
                &format!("{seconds}"),
                "--wait-readers",
                "2",
            ])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .with_context(|| format!("start {}", exe.display()))?;
        place(play.id(), play_rt);
        Ok(Peers { play, listen, json })
    }

    /// Wait for both and read the raw figures.
    pub fn finish(mut self) -> Result<RawDds> {
        let play = self.play.wait()?;
        let listen = self.listen.wait()?;
        if !play.success() || !listen.success() {
            bail!("clearance-ros2-play failed: play {play}, listen {listen}");
        }
        let text = std::fs::read_to_string(&self.json)
            .with_context(|| format!("read {}", self.json.display()))?;
        Ok(serde_json::from_str(&text)?)
    }
}
