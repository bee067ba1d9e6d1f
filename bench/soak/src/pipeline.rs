//! The pipeline under test: the soak's config file made private to this run (own iceoryx2
//! prefix and root, free loopback ports, the event log on its own small filesystem, control
//! sockets for the simulators), the supervisor started on it and stopped at the end.

use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clearance_runtime::Isolation;
use toml::{Table, Value};

use crate::plan::Limits;

/// The files of one soak run, all under one folder that is removed at the end.
pub struct RunDir {
    pub root: PathBuf,
    pub prefix: String,
}

impl RunDir {
    pub fn new() -> Result<Self> {
        let prefix = format!("soak{}_", std::process::id());
        let root = std::env::temp_dir().join(format!("clearance-{prefix}"));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root)?;
        Ok(Self { root, prefix })
    }

    pub fn isolation(&self) -> Isolation {
        Isolation {
            prefix: Some(self.prefix.clone()),
            root: Some(self.iox_root().display().to_string()),
        }
    }

    pub fn iox_root(&self) -> PathBuf {
        self.root.join("iox")
    }

    /// The event log's folder: the small filesystem of the disk-full fault when mounted.
    pub fn events_dir(&self) -> PathBuf {
        self.root.join("events")
    }

    pub fn control_socket(&self, sim: &str) -> PathBuf {
        self.root.join(format!("{sim}.sock"))
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        // CLEARANCE_SOAK_KEEP=1 keeps the folder (the pipeline's log, its config) to look into.
        if std::env::var_os("CLEARANCE_SOAK_KEEP").is_some_and(|v| v == "1") {
            eprintln!("kept {}", self.root.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// A tmpfs mounted on the event log's folder, unmounted when dropped.
pub struct SmallDisk {
    pub dir: PathBuf,
    filler: PathBuf,
}

/// Size of the event log's filesystem: room for thousands of transitions.
const SMALL_DISK: &str = "size=1m";

impl SmallDisk {
    /// Mounts it, or says why it cannot (not root, no mount permission in a container, ...).
    pub fn mount(dir: &Path) -> std::result::Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("create {}: {e}", dir.display()))?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", SMALL_DISK, "tmpfs"])
            .arg(dir)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("mount not runnable: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "mount -t tmpfs refused ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Self {
            dir: dir.to_owned(),
            filler: dir.join("filler"),
        })
    }

    /// Fills the filesystem up to the last byte; the bytes written.
    pub fn fill(&self) -> Result<u64> {
        use std::io::Write;
        let mut f = std::fs::File::create(&self.filler)?;
        let block = vec![0u8; 4096];
        let mut written = 0u64;
        loop {
            match f.write(&block) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(e) if e.raw_os_error() == Some(libc::ENOSPC) => break,
                Err(e) => return Err(e).context("fill the event log's filesystem"),
            }
        }
        // The last partial block, byte by byte, so that not even one line fits.
        while f.write(&[0u8]).is_ok_and(|n| n == 1) {
            written += 1;
        }
        Ok(written)
    }

    pub fn free(&self) -> Result<()> {
        std::fs::remove_file(&self.filler).context("free the event log's filesystem")
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.filler);
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

/// A free loopback port for both TCP and UDP (the simulated arm uses both numbers).
fn free_port(taken: &mut Vec<u16>) -> Result<u16> {
    for _ in 0..200 {
        let tcp = TcpListener::bind("127.0.0.1:0")?;
        let port = tcp.local_addr()?.port();
        if taken.contains(&port) || UdpSocket::bind(("127.0.0.1", port)).is_err() {
            continue;
        }
        taken.push(port);
        return Ok(port);
    }
    bail!("no free loopback port")
}

/// What the private config says about the run.
pub struct Prepared {
    pub config: PathBuf,
    pub stages: Vec<String>,
    pub limits: Limits,
    pub kortex: bool,
    pub event_log: PathBuf,
}

/// Writes the private copy of `source`: `[isolation]`, the event log, the recorder's folder,
/// free ports for the view, the simulated arms and the tracker, and `--control` sockets for the
/// simulators when `sim_control`.
pub fn prepare(source: &Path, run: &RunDir, sim_control: bool) -> Result<Prepared> {
    let text = std::fs::read_to_string(source)
        .with_context(|| format!("cannot read {}", source.display()))?;
    let mut doc: Table = text
        .parse()
        .with_context(|| format!("{}: not a pipeline TOML", source.display()))?;
    let mut taken = Vec::new();

    let iso = table(&mut doc, "isolation");
    iso.insert("prefix".into(), run.prefix.clone().into());
    iso.insert("root".into(), run.iox_root().display().to_string().into());

    let event_log = run.events_dir().join("alert-events.jsonl");
    let alert = table(&mut doc, "alert");
    alert.insert("event_log".into(), event_log.display().to_string().into());
    alert.insert("status".into(), "off".into());
    alert.insert("sound".into(), "null".into());
    let staleness_limit_ms = alert
        .get("staleness_limit_ms")
        .and_then(number)
        .unwrap_or(10.0);

    if doc.contains_key("record") {
        let rec = table(&mut doc, "record");
        rec.insert(
            "dir".into(),
            run.root.join("recordings").display().to_string().into(),
        );
    }
    if doc.contains_key("view") {
        let (a, b) = (free_port(&mut taken)?, free_port(&mut taken)?);
        let view = table(&mut doc, "view");
        view.insert("bind".into(), format!("127.0.0.1:{a}").into());
        view.insert("foxglove_bind".into(), format!("127.0.0.1:{b}").into());
    }

    let kortex = doc
        .get("acquire")
        .and_then(|a| a.get("backend"))
        .and_then(Value::as_str)
        == Some("kortex");
    let mut limits = Limits {
        staleness_limit_ms,
        arm_max_age_ms: f64::NAN,
        tracker_max_age_ms: f64::NAN,
        tracker_poll_hz: f64::NAN,
    };
    let mut arm_ports = Vec::new();
    let mut tracker_port = None;
    if kortex {
        let k = table(&mut doc, "kortex");
        // The arm readings' age limit is the staleness limit (acquire derives it from [alert]).
        limits.arm_max_age_ms = staleness_limit_ms;
        if let Some(Value::Array(arms)) = k.get_mut("arm") {
            for arm in arms.iter_mut().filter_map(Value::as_table_mut) {
                let (t, u) = (free_port(&mut taken)?, free_port(&mut taken)?);
                arm.insert("tcp_port".into(), Value::Integer(t.into()));
                arm.insert("udp_port".into(), Value::Integer(u.into()));
                arm_ports.push((t, u));
            }
        }
        if let Some(Value::Table(tr)) = k.get_mut("tracker") {
            limits.tracker_max_age_ms = tr.get("max_age_ms").and_then(number).unwrap_or(50.0);
            limits.tracker_poll_hz = tr.get("poll_hz").and_then(number).unwrap_or(60.0);
            if tr.get("mode").and_then(Value::as_str) == Some("capi") {
                let p = free_port(&mut taken)?;
                tr.insert("port".into(), Value::Integer(p.into()));
                tracker_port = Some(p);
            }
        }
    }

    let mut stages = Vec::new();
    let sup = table(&mut doc, "supervisor");
    sup.remove("max_seconds");
    sup.remove("summary_json");
    let Some(Value::Array(list)) = sup.get_mut("stages") else {
        bail!("{}: no [[supervisor.stages]]", source.display());
    };
    let mut arm_index = 0;
    for st in list.iter_mut().filter_map(Value::as_table_mut) {
        let name = st
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_owned();
        let binary = st
            .get("binary")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_owned();
        if st.get("enabled").and_then(Value::as_bool) != Some(false) {
            stages.push(name.clone());
        }
        let mut args: Vec<String> = st
            .get("args")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(str::to_owned))
                    .collect()
            })
            .unwrap_or_default();
        match binary.as_str() {
            "clearance-sim-gen3" => {
                let (t, u) = *arm_ports
                    .get(arm_index)
                    .ok_or_else(|| anyhow!("more simulated arms than [[kortex.arm]] entries"))?;
                arm_index += 1;
                set_flag(&mut args, "--tcp-port", &t.to_string());
                set_flag(&mut args, "--udp-port", &u.to_string());
            }
            "clearance-sim-ndi" => {
                if let Some(p) = tracker_port {
                    set_flag(&mut args, "--port", &p.to_string());
                }
            }
            _ => continue,
        }
        if sim_control {
            set_flag(
                &mut args,
                "--control",
                &run.control_socket(&name).display().to_string(),
            );
        }
        st.insert(
            "args".into(),
            Value::Array(args.into_iter().map(Value::String).collect()),
        );
    }

    let config = run.root.join("pipeline.toml");
    let header = format!(
        "# Written by clearance-soak from {} for this run only.\n",
        source.display()
    );
    std::fs::write(&config, header + &toml::to_string(&doc)?)?;
    Ok(Prepared {
        config,
        stages,
        limits,
        kortex,
        event_log,
    })
}

fn table<'a>(doc: &'a mut Table, key: &str) -> &'a mut Table {
    let v = doc
        .entry(key.to_owned())
        .or_insert(Value::Table(Table::new()));
    if !v.is_table() {
        *v = Value::Table(Table::new());
    }
    v.as_table_mut().expect("just made a table")
}

fn number(v: &Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Sets `--flag value` in an argument list (replaces the value when the flag is there).
fn set_flag(args: &mut Vec<String>, flag: &str, value: &str) {
    match args.iter().position(|a| a == flag) {
        Some(i) if i + 1 < args.len() => args[i + 1] = value.to_owned(),
        Some(_) => args.push(value.to_owned()),
        None => {
            args.push(flag.to_owned());
            args.push(value.to_owned());
        }
    }
}

/// Whether a binary's `--help` offers `flag` (the simulators' `--control` is newer than them).
pub fn offers_flag(binary: &Path, flag: &str) -> bool {
    Command::new(binary)
        .arg("--help")
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains(flag))
}

/// The supervisor running the private config.
pub struct Supervisor {
    child: Option<Child>,
    pub summary_path: PathBuf,
    pub log_path: PathBuf,
}

impl Supervisor {
    pub fn start(bin_dir: &Path, cwd: &Path, prepared: &Prepared, run: &RunDir) -> Result<Self> {
        let exe = bin_dir.join("clearance-supervisor");
        let summary_path = run.root.join("summary.json");
        let log_path = run.root.join("pipeline.log");
        let child = Command::new(&exe)
            .current_dir(cwd)
            .arg("--config")
            .arg(&prepared.config)
            .arg("--summary-json")
            .arg(&summary_path)
            .arg("--log-file")
            .arg(&log_path)
            .env("CLEARANCE_IOX_PREFIX", &run.prefix)
            .env("CLEARANCE_IOX_ROOT", run.iox_root())
            .env_remove("CLEARANCE_RUN_DIR")
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(run.root.join("supervisor.out"))?)
            .stderr(std::fs::File::create(run.root.join("supervisor.err"))?)
            .spawn()
            .with_context(|| format!("start {}", exe.display()))?;
        Ok(Self {
            child: Some(child),
            summary_path,
            log_path,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Whether it has exited (its code, if so).
    pub fn exited(&mut self) -> Option<i32> {
        let c = self.child.as_mut()?;
        match c.try_wait() {
            Ok(Some(st)) => Some(st.code().unwrap_or(-1)),
            _ => None,
        }
    }

    /// SIGINT, then its exit code (killed after `timeout`: -1).
    pub fn stop(&mut self, timeout: Duration) -> i32 {
        let Some(mut c) = self.child.take() else {
            return -1;
        };
        // SAFETY: plain syscall on our own child.
        unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGINT) };
        let end = Instant::now() + timeout;
        loop {
            if let Ok(Some(st)) = c.try_wait() {
                return st.code().unwrap_or(-1);
            }
            if Instant::now() > end {
                let _ = c.kill();
                let _ = c.wait();
                return -1;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn summary(&self) -> Option<serde_json::Value> {
        serde_json::from_str(&std::fs::read_to_string(&self.summary_path).ok()?).ok()
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        if self.child.is_some() {
            self.stop(Duration::from_secs(10));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_flag_replaces_or_appends() {
        let mut a = vec![
            "--port".to_string(),
            "21020".into(),
            "--tool".into(),
            "x".into(),
        ];
        set_flag(&mut a, "--port", "4000");
        set_flag(&mut a, "--control", "/tmp/s.sock");
        assert_eq!(
            a,
            ["--port", "4000", "--tool", "x", "--control", "/tmp/s.sock"]
        );
    }
}
