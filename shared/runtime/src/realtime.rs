//! A process's real-time settings applied to itself: SCHED_FIFO and the CPU set on every thread,
//! and `mlockall(MCL_CURRENT | MCL_FUTURE)`, from its `realtime` table (clearance-config
//! [`Realtime`], the pipeline's one real-time schema).
//!
//! The supervisor passes a stage its table in `CLEARANCE_REALTIME` ([`ENV`]); the stage applies
//! it when it creates its first iceoryx2 node ([`crate::create_node`] calls [`init`]), so every
//! stage process honours it without a line of its own. The scheduling class and the CPU set are
//! per thread in Linux: they are set on every thread that exists then (`/proc/self/task`), and
//! threads made later inherit them. Memory locks do not survive exec, so mlockall can only be
//! the process's own.
//!
//! A setting the system refuses (no CAP_SYS_NICE or rtprio limit, a CPU outside the allowed set,
//! no CAP_IPC_LOCK and a memlock limit below the process's size) is a warning naming the
//! setting, and the process runs on with normal scheduling; with `required = true` it is an
//! error and the process exits with [`EXIT_REFUSED`] (the supervisor does not restart it).

use std::sync::OnceLock;

pub use clearance_config::realtime::{ENV, EXIT_REFUSED};
pub use clearance_config::Realtime;

/// What was applied and what the system refused, in words.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Report {
    /// SCHED_FIFO is set on every thread of the process.
    pub fifo: bool,
    /// The CPU set is applied to every thread.
    pub affinity: bool,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) succeeded.
    pub locked: bool,
    /// One line per refused setting: the setting, the system's error and what would permit it.
    pub refused: Vec<String>,
}

impl Report {
    pub fn ok(&self) -> bool {
        self.refused.is_empty()
    }
}

/// Applies `rt` to every thread of the calling process (and mlockall to the process).
pub fn apply(rt: &Realtime) -> Report {
    let mut report = place(
        &threads(None),
        rt,
        " (needs CAP_SYS_NICE or an rtprio limit, e.g. LimitRTPRIO in deploy/realtime.conf)",
    );
    if rt.mlockall {
        // SAFETY: plain syscall.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            report.locked = true;
        } else {
            let e = std::io::Error::last_os_error();
            report.refused.push(format!(
                "mlockall(MCL_CURRENT | MCL_FUTURE) refused (needs CAP_IPC_LOCK or a memlock \
                 limit above the process's size, now {}; LimitMEMLOCK in \
                 deploy/realtime.conf): {e}",
                memlock_limit()
            ));
        }
    }
    report
}

/// Applies the CPU set and SCHED_FIFO of `rt` to every thread of another process (mlockall
/// cannot be: it is the process's own). For tools that place a process they started (the
/// latency harness's raw hop); the pipeline's stages apply their settings themselves.
pub fn apply_to_process(pid: u32, rt: &Realtime) -> Report {
    let mut report = place(
        &threads(Some(pid)),
        rt,
        " (needs CAP_SYS_NICE or an rtprio limit)",
    );
    if rt.mlockall {
        report
            .refused
            .push("mlockall cannot be applied to another process".into());
    }
    report
}

/// The CPU set and SCHED_FIFO of `rt` on `tids`; `fifo_hint` says what a refused priority needs.
fn place(tids: &[libc::pid_t], rt: &Realtime, fifo_hint: &str) -> Report {
    let mut report = Report::default();
    if !rt.cpus.is_empty() {
        match set_affinity(tids, &rt.cpus) {
            Ok(()) => report.affinity = true,
            Err(e) => report
                .refused
                .push(format!("CPU affinity {:?} not applied: {e}", rt.cpus)),
        }
    }
    if let Some(priority) = rt.fifo_priority {
        match set_fifo(tids, priority) {
            Ok(()) => report.fifo = true,
            Err(e) => report.refused.push(format!(
                "SCHED_FIFO priority {priority} not applied{fifo_hint}: {e}"
            )),
        }
    }
    report
}

static APPLIED: OnceLock<Option<Report>> = OnceLock::new();

/// Once per process: reads [`ENV`], applies it, logs what was refused; `stage` names the process
/// in the log. A malformed variable, or a refusal with `required = true`, ends the process with
/// [`EXIT_REFUSED`] after an error line. Returns the report (None: nothing asked for).
pub fn init(stage: &str) -> Option<&'static Report> {
    APPLIED
        .get_or_init(|| {
            let text = std::env::var(ENV).ok().filter(|t| !t.trim().is_empty())?;
            let rt = match Realtime::from_inline(&text) {
                Ok(rt) => rt,
                Err(e) => {
                    tracing::error!(stage, "{e}");
                    eprintln!("{stage}: {e}");
                    std::process::exit(EXIT_REFUSED);
                }
            };
            let report = apply(&rt);
            log(stage, &rt, &report);
            if rt.required && !report.ok() {
                tracing::error!(
                    stage,
                    "required real-time settings refused: exiting with status {EXIT_REFUSED}"
                );
                std::process::exit(EXIT_REFUSED);
            }
            Some(report)
        })
        .as_ref()
}

/// The report of [`init`], once it ran (None: nothing asked for, or not yet).
pub fn applied() -> Option<&'static Report> {
    APPLIED.get().and_then(Option::as_ref)
}

fn log(stage: &str, rt: &Realtime, report: &Report) {
    for r in &report.refused {
        if rt.required {
            tracing::error!(stage, "{r}");
        } else {
            tracing::warn!(stage, "{r}; running on without it");
        }
    }
    tracing::info!(
        stage,
        realtime = %rt.to_inline(),
        fifo = report.fifo,
        affinity = report.affinity,
        mlockall = report.locked,
        "real-time settings"
    );
}

/// The thread ids of process `pid` (None: this one); the process id alone when /proc cannot be
/// read.
fn threads(pid: Option<u32>) -> Vec<libc::pid_t> {
    let dir = match pid {
        Some(p) => format!("/proc/{p}/task"),
        None => "/proc/self/task".into(),
    };
    let mut tids: Vec<libc::pid_t> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    if tids.is_empty() {
        // SAFETY: plain syscall.
        tids.push(pid.map_or_else(|| unsafe { libc::getpid() }, |p| p as libc::pid_t));
    }
    tids
}

fn set_affinity(tids: &[libc::pid_t], cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_SET is only called below CPU_SETSIZE.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
        }
        // SAFETY: cpu is below CPU_SETSIZE.
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    for &tid in tids {
        // SAFETY: plain syscall on a set we own; a thread that has just exited gives ESRCH.
        let rc =
            unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(e);
            }
        }
    }
    Ok(())
}

fn set_fifo(tids: &[libc::pid_t], priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    for &tid in tids {
        // SAFETY: plain syscall on a parameter we own.
        if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(e);
            }
        }
    }
    Ok(())
}

/// RLIMIT_MEMLOCK in words, for the refusal's message.
fn memlock_limit() -> String {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: plain syscall filling a struct we own.
    if unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } != 0 {
        return "unknown".into();
    }
    if lim.rlim_cur == libc::RLIM_INFINITY {
        "unlimited".into()
    } else {
        format!("{} kB", lim.rlim_cur / 1024)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CPU of this thread's own affinity mask (pinning to it is always permitted).
    fn allowed_cpu() -> usize {
        // SAFETY: sched_getaffinity fills the set we own.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            assert_eq!(
                libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
                0
            );
            (0..libc::CPU_SETSIZE as usize)
                .find(|&c| libc::CPU_ISSET(c, &set))
                .unwrap()
        }
    }

    #[test]
    fn nothing_asked_nothing_done() {
        assert_eq!(apply(&Realtime::default()), Report::default());
    }

    #[test]
    fn pinning_another_process_is_applied_and_an_impossible_cpu_is_reported() {
        // A child of ours, so that this test's own threads keep their placement.
        let mut child = std::process::Command::new("sleep")
            .arg("5")
            .spawn()
            .unwrap();
        let cpu = allowed_cpu();
        let rt = Realtime {
            cpus: vec![cpu],
            ..Realtime::default()
        };
        let r = apply_to_process(child.id(), &rt);
        assert!(r.affinity && r.ok(), "{r:?}");
        let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
        let list = status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .unwrap()
            .trim()
            .to_owned();
        assert_eq!(list, cpu.to_string());
        let r = apply_to_process(
            child.id(),
            &Realtime {
                cpus: vec![1023],
                mlockall: true,
                ..Realtime::default()
            },
        );
        assert!(!r.affinity, "{r:?}");
        assert_eq!(r.refused.len(), 2, "{r:?}");
        assert!(r.refused[0].contains("[1023]"), "{r:?}");
        let _ = child.kill();
        let _ = child.wait();
    }
}
