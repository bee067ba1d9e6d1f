//! Opt-in real-time settings of a stage (SCHED_FIFO priority, CPU affinity, mlockall). Each
//! one degrades with a clear warning where the system does not permit it: a stage still runs
//! correctly without them, only with more jitter.

use crate::config::StageSettings;

/// What was applied, for logs and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Applied {
    pub fifo: bool,
    pub affinity: bool,
    pub locked: bool,
}

/// Apply the real-time settings of `s` to the calling thread / process.
pub fn apply(stage: &str, s: &StageSettings) -> Applied {
    let mut applied = Applied::default();
    if let Some(cpu) = s.cpu {
        // SAFETY: cpu_set_t is plain data; CPU_SET writes inside it; sched_setaffinity(0) is
        // this thread.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc == 0 {
            applied.affinity = true;
        } else {
            tracing::warn!(stage, cpu, error = %std::io::Error::last_os_error(), "cannot pin to the CPU; running unpinned");
        }
    }
    if s.realtime_priority > 0 {
        let param = libc::sched_param {
            sched_priority: s.realtime_priority as i32,
        };
        // SAFETY: plain syscall on a parameter we own; 0 = this thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            applied.fifo = true;
        } else {
            tracing::warn!(stage, priority = s.realtime_priority, error = %std::io::Error::last_os_error(),
                "cannot use SCHED_FIFO (needs CAP_SYS_NICE or an rtprio limit); running with normal scheduling");
        }
    }
    if s.lock_memory {
        // SAFETY: plain syscall.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            applied.locked = true;
        } else {
            tracing::warn!(stage, error = %std::io::Error::last_os_error(),
                "cannot lock memory (needs CAP_IPC_LOCK or a memlock limit); pages may be swapped");
        }
    }
    applied
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_by_default_and_pinning_works() {
        assert_eq!(apply("t", &StageSettings::default()), Applied::default());
        // Pinning to a CPU of our own affinity mask is always permitted.
        // SAFETY: sched_getaffinity fills the set we own.
        let allowed = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            assert_eq!(
                libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
                0
            );
            (0..libc::CPU_SETSIZE as usize)
                .find(|&c| libc::CPU_ISSET(c, &set))
                .unwrap()
        };
        let s = StageSettings {
            cpu: Some(allowed),
            ..StageSettings::default()
        };
        let handle = std::thread::spawn(move || apply("t", &s));
        assert!(handle.join().unwrap().affinity);
        // An impossible CPU degrades with a warning instead of failing.
        let s = StageSettings {
            cpu: Some(1000),
            ..StageSettings::default()
        };
        assert!(
            !std::thread::spawn(move || apply("t", &s))
                .join()
                .unwrap()
                .affinity
        );
    }
}
