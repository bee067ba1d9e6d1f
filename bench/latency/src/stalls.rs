//! The machine-stall probe: one thread per CPU at SCHED_FIFO 99 that sleeps to an absolute
//! deadline every `period` and records how late it woke (cyclictest's method). A thread of the
//! highest real-time priority that wakes many milliseconds late means the machine itself did not
//! run (a hypervisor that descheduled the vCPU, a non-preemptible kernel section): nothing of the
//! pipeline could have run then either. The harness uses the stalls to tell the FAULTs the machine
//! caused from the FAULTs the pipeline caused.
//!
//! The fault soak compiles this same file (bench/soak/src/main.rs, `#[path]`) to classify its
//! FAULTs alike: keep its dependencies to libc, serde, serde_json and clearance-messages.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use clearance_messages::monotonic_ns;
use serde::Serialize;

/// Wake-ups later than this are recorded as stalls.
const RECORD_OVER_NS: u64 = 1_000_000;

/// One late wake-up: the thread was due at `due_ns` and ran at `woke_ns` (CLOCK_MONOTONIC).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Stall {
    pub cpu: usize,
    pub due_ns: u64,
    pub woke_ns: u64,
}

impl Stall {
    pub fn late_ns(&self) -> u64 {
        self.woke_ns - self.due_ns
    }
}

/// Per-CPU figures of a probe run.
#[derive(Debug, Serialize)]
pub struct StallFigures {
    pub cpu: usize,
    /// Whether the probe thread got SCHED_FIFO 99 (without it, its lateness includes ordinary
    /// scheduling and proves nothing about the machine).
    pub fifo: bool,
    pub wakeups: u64,
    pub over_1ms: u64,
    pub over_5ms: u64,
    pub over_10ms: u64,
    pub max_late_us: f64,
}

pub struct StallProbe {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<(StallFigures, Vec<Stall>)>>,
}

impl StallProbe {
    /// One probe thread on each CPU of `cpus`, waking every `period_ns`.
    pub fn start(cpus: &[usize], period_ns: u64) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = cpus
            .iter()
            .map(|&cpu| {
                let stop = stop.clone();
                std::thread::spawn(move || probe(cpu, period_ns, &stop))
            })
            .collect();
        StallProbe { stop, threads }
    }

    pub fn finish(self) -> (Vec<StallFigures>, Vec<Stall>) {
        self.stop.store(true, Ordering::Relaxed);
        let mut figures = Vec::new();
        let mut stalls = Vec::new();
        for t in self.threads {
            if let Ok((f, s)) = t.join() {
                figures.push(f);
                stalls.extend(s);
            }
        }
        stalls.sort_by_key(|s| s.due_ns);
        (figures, stalls)
    }
}

fn probe(cpu: usize, period_ns: u64, stop: &AtomicBool) -> (StallFigures, Vec<Stall>) {
    let mut r = Recorder::new(cpu, pin_fifo99(cpu), period_ns);
    let mut due = monotonic_ns() + period_ns;
    while !stop.load(Ordering::Relaxed) {
        sleep_until(due);
        due = r.on_wake(due, monotonic_ns());
    }
    (r.figures, r.stalls)
}

/// The bookkeeping of one probe thread, apart from the sleeping (so it can be tested on times).
struct Recorder {
    period_ns: u64,
    figures: StallFigures,
    stalls: Vec<Stall>,
}

impl Recorder {
    fn new(cpu: usize, fifo: bool, period_ns: u64) -> Self {
        Recorder {
            period_ns,
            figures: StallFigures {
                cpu,
                fifo,
                wakeups: 0,
                over_1ms: 0,
                over_5ms: 0,
                over_10ms: 0,
                max_late_us: 0.0,
            },
            stalls: Vec::new(),
        }
    }

    /// Woke at `woke_ns` for a wake-up due at `due_ns`; returns the next due time.
    fn on_wake(&mut self, due_ns: u64, woke_ns: u64) -> u64 {
        let late = woke_ns.saturating_sub(due_ns);
        let f = &mut self.figures;
        f.wakeups += 1;
        f.max_late_us = f.max_late_us.max(late as f64 / 1e3);
        if late <= RECORD_OVER_NS {
            return due_ns + self.period_ns;
        }
        f.over_1ms += 1;
        f.over_5ms += u64::from(late > 5_000_000);
        f.over_10ms += u64::from(late > 10_000_000);
        self.stalls.push(Stall {
            cpu: f.cpu,
            due_ns,
            woke_ns,
        });
        // Start the schedule again from now: one stall is one record, not a burst.
        woke_ns + self.period_ns
    }
}

/// Pins the calling thread to `cpu` and asks for SCHED_FIFO 99; false when refused (no root).
fn pin_fifo99(cpu: usize) -> bool {
    // SAFETY: plain syscalls on the calling thread (tid 0) with structs we own.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        let param = libc::sched_param { sched_priority: 99 };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    }
}

fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: plain syscall on a timespec we own; a null remainder is allowed with ABSTIME.
    // EINTR only ends one sleep early: the next wake-up is then simply early, not recorded.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// A FAULT transition of the alert's event log.
#[derive(Clone, Debug, Serialize)]
pub struct FaultEntry {
    pub t_ns: u64,
    /// Acquisition time of the latest sample the decision knew (the blind window starts there).
    pub t_acquired_ns: u64,
    pub reasons: Vec<String>,
    /// The machine stall (longest late wake-up of the probe, any CPU) inside the blind window
    /// [t_acquired_ns, t_ns], in µs; None when the probe saw none over 1 ms.
    pub machine_stall_us: Option<f64>,
}

impl FaultEntry {
    /// Caused by the machine: blind (stale input) while the machine itself stalled for at least
    /// half the staleness limit.
    pub fn explained_by_machine(&self, staleness_limit_ns: u64) -> bool {
        self.reasons.iter().any(|r| r == "stale_input")
            && self
                .machine_stall_us
                .is_some_and(|us| us * 1e3 >= staleness_limit_ns as f64 / 2.0)
    }
}

/// The entries into FAULT that the alert logged between `from_ns` and `to_ns`, each with the
/// longest machine stall inside its blind window.
pub fn faults_in_window(
    event_log: &str,
    from_ns: u64,
    to_ns: u64,
    stalls: &[Stall],
) -> Vec<FaultEntry> {
    event_log
        .lines()
        .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .filter(|e| e["to"] == "FAULT")
        .filter_map(|e| {
            let t_ns = e["t_ns"].as_u64()?;
            (from_ns..=to_ns).contains(&t_ns).then_some(())?;
            let t_acquired_ns = e["t_acquired_ns"].as_u64().unwrap_or(t_ns);
            let reasons = e["reasons"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|r| r.as_str().map(str::to_owned))
                        .collect()
                })
                .unwrap_or_default();
            let machine_stall_us = stalls
                .iter()
                .filter(|s| s.woke_ns >= t_acquired_ns && s.due_ns <= t_ns)
                .map(|s| s.late_ns() as f64 / 1e3)
                .reduce(f64::max);
            Some(FaultEntry {
                t_ns,
                t_acquired_ns,
                reasons,
                machine_stall_us,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_line(to: &str, t_ns: u64, t_acq: u64, reason: &str) -> String {
        format!(
            r#"{{"seq":1,"t_ns":{t_ns},"t_acquired_ns":{t_acq},"from":"SAFE","to":"{to}","reasons":["{reason}"]}}"#
        )
    }

    #[test]
    fn a_stale_fault_during_a_long_stall_is_the_machines() {
        let log = [
            log_line("FAULT", 100_000_000, 88_000_000, "stale_input"),
            log_line("SAFE", 300_000_000, 299_000_000, "none"),
            log_line("FAULT", 500_000_000, 488_000_000, "stale_input"),
            log_line("FAULT", 900_000_000, 899_000_000, "disagreement"),
            log_line("FAULT", 5_000_000_000, 4_988_000_000, "stale_input"),
        ]
        .join("\n");
        let stalls = [
            // 9 ms inside the first blind window: the machine's.
            Stall {
                cpu: 1,
                due_ns: 89_000_000,
                woke_ns: 98_000_000,
            },
            // 2 ms inside the second one: too short to explain 12 ms of blindness.
            Stall {
                cpu: 0,
                due_ns: 490_000_000,
                woke_ns: 492_000_000,
            },
        ];
        let f = faults_in_window(&log, 0, 1_000_000_000, &stalls);
        assert_eq!(
            f.len(),
            3,
            "the SAFE entry and the one outside the window are left out"
        );
        let limit = 10_000_000;
        assert!(f[0].explained_by_machine(limit));
        assert_eq!(f[0].machine_stall_us, Some(9000.0));
        assert!(!f[1].explained_by_machine(limit));
        assert!(
            !f[2].explained_by_machine(limit),
            "not blindness: the pipeline's own FAULT"
        );
    }

    #[test]
    fn a_late_wake_up_is_one_stall_and_the_schedule_restarts_from_it() {
        let mut r = Recorder::new(1, true, 1_000_000);
        assert_eq!(
            r.on_wake(1_000_000, 1_020_000),
            2_000_000,
            "20 µs late: on schedule"
        );
        // 12 ms late: one stall, and the next wake-up 1 ms after it (no burst of catch-ups).
        assert_eq!(r.on_wake(2_000_000, 14_000_000), 15_000_000);
        assert_eq!(r.on_wake(15_000_000, 15_000_100), 16_000_000);
        let f = &r.figures;
        assert_eq!(
            (f.wakeups, f.over_1ms, f.over_5ms, f.over_10ms),
            (3, 1, 1, 1)
        );
        assert_eq!(f.max_late_us, 12_000.0);
        assert_eq!(r.stalls.len(), 1);
        assert_eq!(r.stalls[0].late_ns(), 12_000_000);
    }

    #[test]
    fn a_probe_thread_runs_and_stops() {
        let p = StallProbe::start(&[0], 1_000_000);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let (figures, _) = p.finish();
        assert_eq!(figures.len(), 1);
        assert!(figures[0].wakeups > 0);
    }
}
