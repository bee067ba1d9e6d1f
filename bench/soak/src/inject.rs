//! Putting one fault into the running pipeline and waiting until it is over: signals to a
//! stage's process, lines to a simulator's control socket, the event log's filesystem filled.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clearance_messages::{monotonic_ns, AlertState, StageStatus};
use serde::Serialize;

use crate::observe::Observer;
use crate::pipeline::{RunDir, SmallDisk};
use crate::plan::{Action, Fault};

/// What happened during one injection, in CLOCK_MONOTONIC nanoseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Injected {
    pub fault: Fault,
    /// The moment the fault was put in (just before the signal or the control line).
    pub t_inject_ns: u64,
    /// The moment it was lifted: SIGCONT sent, the simulator's duration over, or a killed stage
    /// up again (Health: Alive with a new pid).
    pub t_end_ns: u64,
    /// Process of the stage before and after (kills, freezes, the alert around a full disk).
    pub pid_before: u32,
    pub pid_after: u32,
    /// Disk full: when the filesystem was filled and freed, and the bytes it took.
    pub disk: Option<DiskFull>,
    /// Disk full: the fk freezes it took until a transition no longer reached the log, and
    /// whether one did not.
    pub disk_probes: u32,
    pub log_write_failed: bool,
    /// The injection could not be done as planned (e.g. a control socket refused the line).
    pub error: Option<String>,
    /// Simulator faults: each control command with the moment it was sent and answered.
    pub commands: Vec<Sent>,
}

#[derive(Debug, Clone, Serialize)]
pub struct DiskFull {
    pub t_filled_ns: u64,
    /// The first fk freeze (before it, the full disk alone must change nothing).
    pub t_first_freeze_ns: u64,
    pub t_freed_ns: u64,
    pub bytes_filled: u64,
}

/// At most this many fk freezes to fill the event log's last page (a transition is about 300
/// bytes, two per freeze, a page 4 KiB).
const MAX_DISK_PROBES: u32 = 12;

/// The pid Health gives a stage now (0: none or not alive).
fn stage_pid(obs: &Observer, stage: &str) -> u32 {
    obs.with(|t| {
        t.last_health()
            .and_then(|h| h.stage(stage))
            .filter(|s| s.status == Some(StageStatus::Alive))
            .map_or(0, |s| s.pid)
    })
}

fn signal(pid: u32, sig: libc::c_int) -> Result<()> {
    // SAFETY: plain syscall; the pid is a stage of our supervisor (from Health).
    if unsafe { libc::kill(pid as libc::pid_t, sig) } != 0 {
        bail!("kill({pid}, {sig}): {}", std::io::Error::last_os_error());
    }
    Ok(())
}

/// Polls `cond` on the timeline every 5 ms until it holds or `timeout` passes.
pub fn wait_for<R>(
    obs: &Observer,
    timeout: Duration,
    mut cond: impl FnMut(&crate::observe::Timeline) -> Option<R>,
) -> Option<R> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(r) = obs.with(&mut cond) {
            return Some(r);
        }
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The restarted stage: Health shows it Alive with a pid other than `old`; that Health's time.
fn wait_restarted(
    obs: &Observer,
    stage: &str,
    old: u32,
    after_ns: u64,
    timeout: Duration,
) -> Option<(u64, u32)> {
    wait_for(obs, timeout, |t| {
        t.health_since(after_ns).iter().find_map(|h| {
            h.stage(stage)
                .filter(|s| s.status == Some(StageStatus::Alive) && s.pid != 0 && s.pid != old)
                .map(|s| (h.t_ns, s.pid))
        })
    })
}

/// One control command as sent: when it went out and when the simulator answered.
#[derive(Debug, Clone, Serialize)]
pub struct Sent {
    pub command: String,
    pub t_sent_ns: u64,
    pub t_answered_ns: u64,
}

/// Sends each `;`-separated command of `line` to the control socket; every answer must be "ok".
/// Each command's times go into `sent` (the moment it is sent is taken after the connection
/// is open, just before the write).
fn control(socket: &Path, line: &str, sent: &mut Vec<Sent>) -> Result<()> {
    for cmd in line.split(';').map(str::trim).filter(|c| !c.is_empty()) {
        let mut s = UnixStream::connect(socket)
            .with_context(|| format!("connect to {}", socket.display()))?;
        let t_sent_ns = monotonic_ns();
        s.set_read_timeout(Some(Duration::from_secs(5)))?;
        s.write_all(format!("{cmd}\n").as_bytes())?;
        let mut answer = String::new();
        BufReader::new(&s)
            .read_line(&mut answer)
            .with_context(|| format!("answer of {} to {cmd:?}", socket.display()))?;
        sent.push(Sent {
            command: cmd.to_owned(),
            t_sent_ns,
            t_answered_ns: monotonic_ns(),
        });
        if answer.trim() != "ok" {
            bail!(
                "{} answered {:?} to {cmd:?}",
                socket.display(),
                answer.trim()
            );
        }
    }
    Ok(())
}

fn sleep_until_ns(t_ns: u64) {
    let now = monotonic_ns();
    if t_ns > now {
        std::thread::sleep(Duration::from_nanos(t_ns - now));
    }
}

/// Freezes `stage` for `ms`; (SIGSTOP time, SIGCONT time, pid).
fn freeze(obs: &Observer, stage: &str, ms: u64) -> Result<(u64, u64, u32)> {
    let pid = stage_pid(obs, stage);
    if pid == 0 {
        bail!("{stage} is not running");
    }
    let t0 = monotonic_ns();
    signal(pid, libc::SIGSTOP)?;
    sleep_until_ns(t0 + ms * 1_000_000);
    let r = signal(pid, libc::SIGCONT);
    let t1 = monotonic_ns();
    r?;
    Ok((t0, t1, pid))
}

/// Puts `fault` in and returns once it is lifted (for a kill: once the stage is up again).
pub fn inject(
    fault: &Fault,
    obs: &Observer,
    run: &RunDir,
    disk: Option<&SmallDisk>,
    restart_timeout: Duration,
) -> Injected {
    let mut out = Injected {
        fault: fault.clone(),
        t_inject_ns: monotonic_ns(),
        t_end_ns: 0,
        pid_before: 0,
        pid_after: 0,
        disk: None,
        disk_probes: 0,
        log_write_failed: false,
        error: None,
        commands: Vec::new(),
    };
    let result = (|| -> Result<()> {
        match &fault.action {
            Action::Kill { stage } => {
                let pid = stage_pid(obs, stage);
                if pid == 0 {
                    bail!("{stage} is not running");
                }
                out.pid_before = pid;
                out.t_inject_ns = monotonic_ns();
                signal(pid, libc::SIGKILL)?;
                let (t, new) = wait_restarted(obs, stage, pid, out.t_inject_ns, restart_timeout)
                    .ok_or_else(|| anyhow!("{stage} not up again within {restart_timeout:?}"))?;
                out.t_end_ns = t;
                out.pid_after = new;
            }
            Action::Freeze { stage } => {
                let (t0, t1, pid) = freeze(obs, stage, fault.duration_ms)?;
                out.t_inject_ns = t0;
                out.t_end_ns = t1;
                out.pid_before = pid;
                out.pid_after = stage_pid(obs, stage);
            }
            Action::Control { sim, command } => {
                let r = control(&run.control_socket(sim), command, &mut out.commands);
                // Timed from the last command (the one the pipeline can see), lasting from the
                // first (Action::Control).
                if let (Some(first), Some(last)) = (out.commands.first(), out.commands.last()) {
                    out.t_inject_ns = last.t_sent_ns;
                    out.t_end_ns = first.t_sent_ns + fault.duration_ms * 1_000_000;
                }
                r?;
                sleep_until_ns(out.t_end_ns);
            }
            Action::DiskFull => {
                let disk = disk.ok_or_else(|| anyhow!("no small filesystem mounted"))?;
                out.pid_before = stage_pid(obs, "alert");
                let t_filled_ns = monotonic_ns();
                let bytes_filled = disk.fill()?;
                // The pipeline runs on with the full disk ...
                std::thread::sleep(Duration::from_millis(300));
                // ... and blind spells while it is full make transitions the log cannot take.
                // The log's last page still has room (tmpfs allocates whole pages), so the
                // spells go on until a transition no longer reaches the file.
                let log = disk.dir.join("alert-events.jsonl");
                let size = || std::fs::metadata(&log).map_or(0, |m| m.len());
                let mut probe = Err(anyhow!("no freeze done"));
                let mut recovered = false;
                let mut refused = false;
                let mut t_first_freeze_ns = 0;
                for _ in 0..MAX_DISK_PROBES {
                    let before = size();
                    probe = freeze(obs, "fk", fault.duration_ms);
                    recovered = match &probe {
                        Ok((_, t1, _)) => wait_for(obs, restart_timeout, |t| {
                            t.alerts_since(*t1)
                                .iter()
                                .any(|a| a.state == AlertState::Safe)
                                .then_some(())
                        })
                        .is_some(),
                        Err(_) => false,
                    };
                    if let (0, Ok((t0, _, _))) = (t_first_freeze_ns, &probe) {
                        t_first_freeze_ns = *t0;
                    }
                    out.disk_probes += 1;
                    refused = size() == before;
                    if probe.is_err() || !recovered || refused {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(300));
                }
                out.log_write_failed = refused;
                let freed = disk.free();
                out.disk = Some(DiskFull {
                    t_filled_ns,
                    t_first_freeze_ns,
                    t_freed_ns: monotonic_ns(),
                    bytes_filled,
                });
                let (t0, t1, _) = probe?;
                out.t_inject_ns = t0;
                out.t_end_ns = t1;
                out.pid_after = stage_pid(obs, "alert");
                freed?;
                if !recovered {
                    bail!("not SAFE again while the disk was full");
                }
            }
        }
        Ok(())
    })();
    if let Err(e) = result {
        out.error = Some(format!("{e:#}"));
        if out.t_end_ns == 0 {
            out.t_end_ns = monotonic_ns();
        }
    }
    out
}
