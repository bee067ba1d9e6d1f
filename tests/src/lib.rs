//! Helpers of the end-to-end tests: an isolated pipeline run (own iceoryx2 prefix and root path),
//! locating the built binaries, starting the supervisor, reading Health, finding leftovers.
//!
//! The binaries are built before the tests (scripts/test):
//! `cargo build --release -p clearance-supervisor` (and the stage packages); the tests look for them
//! in $CLEARANCE_BIN_DIR, else the release, else the debug directory of the target dir these tests
//! were built in.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clearance_messages::{services, Health};
use clearance_supervisor::iox::{self, Isolation};
use iceoryx2::prelude::*;

pub mod browser;
pub mod netns;
pub mod pipeline_toml;

pub use pipeline_toml::Pipeline;

static RUN_COUNTER: AtomicU32 = AtomicU32::new(0);

/// The build profile directories to search: this test executable lives in
/// <target>/<profile>/deps/, whatever the target directory is called (CARGO_TARGET_DIR).
fn profile_dirs() -> Vec<PathBuf> {
    let exe = std::env::current_exe().expect("current exe");
    let target = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .map(Path::to_owned)
        .unwrap_or_else(|| PathBuf::from("target"));
    vec![target.join("release"), target.join("debug")]
}

/// Polls `ok` every 20 ms until it holds or `timeout` passes; whether it held (checked once
/// more at the end).
pub fn wait_until(timeout: Duration, mut ok: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    ok()
}

/// A pipeline binary built before the tests.
pub fn binary(name: &str) -> Result<PathBuf> {
    let mut dirs = Vec::new();
    if let Ok(d) = std::env::var("CLEARANCE_BIN_DIR") {
        dirs.push(PathBuf::from(d));
    }
    dirs.extend(profile_dirs());
    dirs.iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .ok_or_else(|| anyhow!("{name} not found in {dirs:?}: run `cargo build --release -p clearance-supervisor` (scripts/test does)"))
}

/// One isolated run: its own iceoryx2 prefix and root path, its own folder for files.
pub struct Run {
    pub prefix: String,
    pub dir: PathBuf,
    pub root: PathBuf,
    pub config: PathBuf,
    supervisor: Option<Child>,
}

impl Run {
    /// Writes `config` (a pipeline TOML) into a fresh folder.
    pub fn new(config: &str) -> Result<Self> {
        let n = RUN_COUNTER.fetch_add(1, Ordering::SeqCst);
        let prefix = format!("e2e{}x{n}_", std::process::id());
        let dir = std::env::temp_dir().join(format!("clearance-{prefix}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let root = dir.join("iox");
        let config_path = dir.join("pipeline.toml");
        std::fs::write(&config_path, config)?;
        Ok(Self {
            prefix,
            dir,
            root,
            config: config_path,
            supervisor: None,
        })
    }

    pub fn isolation(&self) -> Isolation {
        Isolation {
            prefix: Some(self.prefix.clone()),
            root: Some(self.root.display().to_string()),
        }
    }

    pub fn iox_config(&self) -> iceoryx2::config::Config {
        self.isolation().iceoryx_config().expect("valid isolation")
    }

    /// The supervisor command for this run (isolation through the environment).
    pub fn supervisor_command(&self) -> Result<Command> {
        let mut cmd = Command::new(binary("clearance-supervisor")?);
        cmd.arg("--config")
            .arg(&self.config)
            .arg("--summary-json")
            .arg(self.dir.join("summary.json"))
            .env("CLEARANCE_IOX_PREFIX", &self.prefix)
            .env("CLEARANCE_IOX_ROOT", &self.root)
            .env("RUST_LOG", "info")
            .stdout(std::fs::File::create(self.dir.join("stdout.txt"))?)
            .stderr(std::fs::File::create(self.dir.join("stderr.txt"))?);
        Ok(cmd)
    }

    pub fn start_supervisor(&mut self) -> Result<u32> {
        let child = self
            .supervisor_command()?
            .spawn()
            .context("start the supervisor")?;
        let pid = child.id();
        self.supervisor = Some(child);
        Ok(pid)
    }

    /// The supervisor of this run when the test started it itself (from [`Run::supervisor_command`]).
    pub fn set_supervisor(&mut self, child: Child) {
        self.supervisor = Some(child);
    }

    pub fn signal_supervisor(&self, signal: libc::c_int) {
        if let Some(c) = &self.supervisor {
            // SAFETY: plain syscall on our child.
            unsafe { libc::kill(c.id() as libc::pid_t, signal) };
        }
    }

    /// Waits for the supervisor to exit; its exit code.
    pub fn wait_supervisor(&mut self, timeout: Duration) -> Result<i32> {
        let child = self
            .supervisor
            .as_mut()
            .ok_or_else(|| anyhow!("no supervisor started"))?;
        let end = Instant::now() + timeout;
        loop {
            if let Some(status) = child.try_wait()? {
                self.supervisor = None;
                return status.code().ok_or_else(|| {
                    anyhow!("supervisor killed by a signal: {status:?}\n{}", self.logs())
                });
            }
            if Instant::now() > end {
                bail!(
                    "supervisor still running after {timeout:?}\n{}",
                    self.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn summary(&self) -> Result<serde_json::Value> {
        let text = std::fs::read_to_string(self.dir.join("summary.json"))
            .with_context(|| format!("summary.json\n{}", self.logs()))?;
        Ok(serde_json::from_str(&text)?)
    }

    pub fn logs(&self) -> String {
        let read = |f: &str| std::fs::read_to_string(self.dir.join(f)).unwrap_or_default();
        format!(
            "--- stdout\n{}--- stderr\n{}",
            read("stdout.txt"),
            read("stderr.txt")
        )
    }

    /// Every iceoryx2 file of this run still present: /dev/shm entries with its prefix and any
    /// file below its root path.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().contains(&self.prefix) {
                    found.push(e.path());
                }
            }
        }
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p, out);
                    } else {
                        out.push(p);
                    }
                }
            }
        }
        walk(&self.root, &mut found);
        found
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(mut c) = self.supervisor.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        for p in self.leftovers() {
            let _ = std::fs::remove_file(p);
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The test's own view of Health: a subscriber on the run's Health topic.
pub struct HealthWatch {
    _node: Node<ipc::Service>,
    sub: iceoryx2::port::subscriber::Subscriber<ipc::Service, Health, ()>,
}

impl HealthWatch {
    pub fn open(run: &Run) -> Result<Self> {
        let node = iox::create_node("e2e-test", &run.iox_config())?;
        let w = iox::watch::<Health>(&node, services::HEALTH)?;
        Ok(Self {
            sub: w.subscriber,
            _node: node,
        })
    }

    /// Polls Health until `pred` holds for a publication; that publication and when it was seen.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut pred: impl FnMut(&Health) -> bool,
    ) -> Result<(Health, Instant)> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            while let Some(s) = self.sub.receive().map_err(|e| anyhow!("{e:?}"))? {
                if pred(&s) {
                    return Ok((*s, Instant::now()));
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        bail!("no Health publication matched within {timeout:?}")
    }
}

/// Whether a process exists (and is not a zombie of ours).
pub fn process_exists(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z'),
        Err(_) => false,
    }
}

/// The repository's config folder (scenario files).
pub fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
}

/// `clearance-supervisor --check` on a pipeline file's `text` (written to a scratch file of
/// its own, run from the repository root): its exit code and its stderr then stdout.
pub fn check_pipeline_text(text: &str) -> (i32, String) {
    static N: AtomicU32 = AtomicU32::new(0);
    let dir = std::env::temp_dir().join(format!(
        "clearance-check-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("p.toml");
    std::fs::write(&file, text).unwrap();
    let out = Command::new(binary("clearance-supervisor").unwrap())
        .arg("--check")
        .arg(&file)
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout),
    )
}

/// `--check` passes the pipeline file `base` (exit 0) and refuses each edit of it (`from`'s
/// first occurrence replaced by `to`): exit 2, naming the file and saying `want`.
pub fn assert_check_refuses(base: &str, edits: &[(&str, &str, &str)]) {
    let (code, out) = check_pipeline_text(base);
    assert_eq!(code, 0, "{out}");
    for (from, to, want) in edits {
        assert!(base.contains(from), "{from}");
        let (code, out) = check_pipeline_text(&base.replacen(from, to, 1));
        assert_eq!(code, 2, "{from} -> {to}: {out}");
        assert!(out.contains(want), "{from} -> {to}: {out}");
        assert!(out.contains("p.toml:"), "the file and line: {out}");
    }
}

/// One line of the alert stage's JSONL event log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoggedTransition {
    pub seq: u64,
    pub from: String,
    pub to: String,
    pub source: String,
}

/// The transitions of an event log (the annunciator's lines, with an `event` field, are
/// skipped: [`read_log_events`] has them).
pub fn read_event_log(path: &Path) -> Result<Vec<LoggedTransition>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .filter_map(
            |(i, l)| match serde_json::from_str::<serde_json::Value>(l) {
                Ok(v) if v.get("event").is_some() => None,
                parsed => Some((i, parsed)),
            },
        )
        .map(|(i, parsed)| {
            let v = parsed.with_context(|| format!("{}:{}", path.display(), i + 1))?;
            let s = |k: &str| {
                v[k].as_str()
                    .map(str::to_owned)
                    .ok_or_else(|| anyhow!("{}:{}: no {k}", path.display(), i + 1))
            };
            Ok(LoggedTransition {
                seq: v["seq"]
                    .as_u64()
                    .ok_or_else(|| anyhow!("{}:{}: no seq", path.display(), i + 1))?,
                from: s("from")?,
                to: s("to")?,
                source: s("source")?,
            })
        })
        .collect()
}

/// The annunciator's lines of an event log (audio pauses, their ends, escalations), in order.
pub fn read_log_events(path: &Path) -> Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("event").is_some())
        .collect())
}

/// The state in force at `seq` given the transitions (the initial state is FAULT).
pub fn state_at(transitions: &[LoggedTransition], seq: u64) -> &str {
    transitions
        .iter()
        .take_while(|t| t.seq <= seq)
        .last()
        .map_or("FAULT", |t| t.to.as_str())
}

/// The files of the run's `recordings/` folder (the recorder's), sorted by name: by start time
/// and part.
pub fn recordings(run: &Run) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run.dir.join("recordings"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    files.sort();
    files
}

/// The independent reader's view of an MCAP file: the Python `mcap` package
/// (tests/python/check_mcap.py, in .venv-test, set up by scripts/setup-test-python), as JSON.
/// `stream`: read without the summary section (a file cut short has none).
pub fn python_mcap(file: &Path, stream: bool) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let setup = Command::new(root.join("scripts/setup-test-python"))
        .output()
        .expect("run scripts/setup-test-python");
    assert!(
        setup.status.success(),
        "scripts/setup-test-python failed:\n{}",
        String::from_utf8_lossy(&setup.stderr)
    );
    let mut cmd = Command::new(root.join(".venv-test/bin/python"));
    cmd.arg(root.join("tests/python/check_mcap.py")).arg(file);
    if stream {
        cmd.arg("--stream");
    }
    let o = cmd.output().expect("run check_mcap.py");
    assert!(
        o.status.success(),
        "check_mcap.py {}:\n{}",
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("check_mcap.py prints JSON")
}

/// The seqs of `topic` in a [`python_mcap`] answer, in file order.
pub fn python_seqs(py: &serde_json::Value, topic: &str) -> Vec<u64> {
    py["topics"][topic]["seqs"]
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_u64).collect())
        .unwrap_or_default()
}
