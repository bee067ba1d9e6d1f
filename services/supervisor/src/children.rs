//! Child processes: spawning a stage, real-time settings, reaping exits the moment they happen,
//! and stopping.

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam::channel::{Receiver, Sender};

use crate::config::{Realtime, StageConfig};

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitKind {
    Code(i32),
    Signal(i32),
}

impl ExitKind {
    pub fn clean(self) -> bool {
        self == ExitKind::Code(0)
    }

    fn from_status(status: libc::c_int) -> Option<Self> {
        if libc::WIFEXITED(status) {
            Some(ExitKind::Code(libc::WEXITSTATUS(status)))
        } else if libc::WIFSIGNALED(status) {
            Some(ExitKind::Signal(libc::WTERMSIG(status)))
        } else {
            None // stopped or continued: not an exit
        }
    }
}

impl std::fmt::Display for ExitKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExitKind::Code(c) => write!(f, "exit status {c}"),
            ExitKind::Signal(s) => write!(f, "killed by signal {s}"),
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Exit {
    pub pid: u32,
    pub kind: ExitKind,
    /// When the reaper's waitpid returned it (the kernel had torn the process down).
    pub reaped: std::time::Instant,
}

/// Starts `binary --config <config> <args..>` in its own process group (so that a terminal Ctrl-C
/// reaches only the supervisor, which then stops the stages in order) and with a parent-death
/// signal (so that no stage outlives a killed supervisor).
/// `log`: where the stage's stderr (its log) goes; inherited when None.
pub fn spawn(
    stage: &StageConfig,
    binary: &Path,
    config: &Path,
    log: Option<&std::fs::File>,
) -> std::io::Result<u32> {
    let mut cmd = Command::new(binary);
    if let Some(f) = log {
        cmd.stderr(f.try_clone()?);
    }
    cmd.arg("--config").arg(config).args(&stage.args);
    cmd.envs(&stage.env);
    cmd.env("CLEARANCE_STAGE", &stage.name);
    // The stage applies its real-time settings itself (the runtime, at its first node): SCHED_FIFO
    // and the CPU set on every one of its threads, and mlockall, which does not survive exec.
    if stage.realtime.is_off() {
        cmd.env_remove(clearance_runtime::realtime::ENV);
    } else {
        cmd.env(clearance_runtime::realtime::ENV, stage.realtime.to_inline());
    }
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd.spawn()?;
    // The reaper thread collects the exit status with waitpid; the Child handle is not needed.
    Ok(child.id())
}

/// Applies the CPU set and SCHED_FIFO of `rt` to every thread of a running process; returns a
/// warning per setting that the system refused. For tools that place a process they started
/// (the latency harness); the stages apply their own settings (clearance-runtime `realtime`).
pub fn apply_realtime(pid: u32, rt: &Realtime) -> Vec<String> {
    let rt = Realtime {
        mlockall: false,
        ..rt.clone()
    };
    clearance_runtime::realtime::apply_to_process(pid, &rt).refused
}

/// Sends `signal` to a stage (and its process group, should it have forked).
pub fn signal(pid: u32, signal: libc::c_int) {
    // SAFETY: plain syscalls; a stale pid at worst gives ESRCH.
    unsafe {
        libc::kill(-(pid as libc::pid_t), signal);
        libc::kill(pid as libc::pid_t, signal);
    }
}

/// A thread that blocks in waitpid(-1) and reports every child exit at once.
pub struct Reaper {
    spawned: Sender<()>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Reaper {
    /// `wake` is called after each exit was queued, so that the main loop looks at `exits`.
    pub fn start(wake: impl Fn() + Send + 'static) -> (Self, Receiver<Exit>) {
        let (exit_tx, exit_rx) = crossbeam::channel::unbounded();
        let (spawned_tx, spawned_rx) = crossbeam::channel::unbounded::<()>();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("reaper".into())
            .spawn(move || reap(exit_tx, spawned_rx, stop_flag, wake))
            .expect("spawn reaper thread");
        (
            Self {
                spawned: spawned_tx,
                stop,
                handle: Some(handle),
            },
            exit_rx,
        )
    }

    /// Tells the reaper that there is a child to wait for (it sleeps while there is none).
    pub fn child_started(&self) {
        let _ = self.spawned.send(());
    }
}

impl Drop for Reaper {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.spawned.send(());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn reap(exits: Sender<Exit>, spawned: Receiver<()>, stop: Arc<AtomicBool>, wake: impl Fn()) {
    loop {
        let mut status: libc::c_int = 0;
        // SAFETY: plain syscall.
        let pid = unsafe { libc::waitpid(-1, &mut status, 0) };
        if pid > 0 {
            if let Some(kind) = ExitKind::from_status(status) {
                let _ = exits.send(Exit {
                    pid: pid as u32,
                    kind,
                    reaped: std::time::Instant::now(),
                });
                wake();
            }
            continue;
        }
        let err = std::io::Error::last_os_error();
        if err.raw_os_error() == Some(libc::EINTR) {
            continue;
        }
        // ECHILD: no child right now; sleep until one is started (or we are told to stop).
        if stop.load(Ordering::SeqCst) {
            return;
        }
        let _ = spawned.recv_timeout(Duration::from_millis(200));
        while spawned.try_recv().is_ok() {}
        if stop.load(Ordering::SeqCst) {
            // Collect what is left without blocking, then end.
            // SAFETY: plain syscall.
            while unsafe { libc::waitpid(-1, &mut status, libc::WNOHANG) } > 0 {}
            return;
        }
    }
}
