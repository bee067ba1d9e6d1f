//! Absolute-deadline pacing on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME): no drift, no
//! busy loop.

use crate::source::sleep_until_or;
use clearance_messages::monotonic_ns;

/// Sleep until CLOCK_MONOTONIC reaches `t_ns` (returns at once if it already has).
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: plain syscall on a timespec we own; a null remainder is allowed with ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // EINTR (a signal): sleep on to the same absolute deadline.
        if rc != libc::EINTR {
            break;
        }
    }
}

/// A fixed-period schedule: tick k is due at start + k * period.
///
/// A late tick (the process or the machine stalled) is published late, never skipped: every
/// sample the source produces reaches the pipeline. When a tick is more than one period late,
/// the schedule shifts to it instead of making up the missed ticks in a burst (which would
/// overflow the consumers' 64-sample buffers and lose samples); the periods not produced are
/// counted in `shifted_ticks`, so the effective rate is (ticks) / (elapsed time).
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    k: u64,
    /// Ticks whose due time had already passed by more than one period (published late).
    pub late: u64,
    /// Periods the schedule was shifted by after late ticks (samples never produced).
    pub shifted_ticks: u64,
}

impl Pacer {
    pub fn new(period_ns: u64) -> Self {
        Self::starting_at(monotonic_ns(), period_ns)
    }

    /// A schedule whose tick 0 is due at `start_ns`.
    pub fn starting_at(start_ns: u64, period_ns: u64) -> Self {
        Pacer {
            start_ns,
            period_ns,
            k: 0,
            late: 0,
            shifted_ticks: 0,
        }
    }

    /// The due time of the next tick, asked at `now_ns`; a tick more than one period late is
    /// due at once and the schedule goes on from it.
    pub fn next_due(&mut self, now_ns: u64) -> u64 {
        let mut due = self.start_ns + self.k * self.period_ns;
        if now_ns > due + self.period_ns {
            self.late += 1;
            self.shifted_ticks += (now_ns - due) / self.period_ns;
            self.start_ns += now_ns - due;
            due = now_ns;
        }
        self.k += 1;
        due
    }

    /// Wait for the next tick; false if `stop` said so first.
    pub fn wait(&mut self, stop: impl Fn() -> bool) -> bool {
        let due = self.next_due(monotonic_ns());
        sleep_until_or(due, stop)
    }

    /// Shift the schedule by `ns` (a scripted pause).
    pub fn delay(&mut self, ns: u64) {
        self.start_ns += ns;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paces_without_drift() {
        let mut p = Pacer::new(1_000_000);
        let t0 = monotonic_ns();
        for _ in 0..21 {
            assert!(p.wait(|| false));
        }
        assert!(!p.wait(|| true));
        let elapsed = monotonic_ns() - t0;
        assert!(elapsed >= 20_000_000, "{elapsed}");
    }

    // The schedule is tested on explicit times: a busy machine cannot change what it decides.
    #[test]
    fn a_stall_shifts_the_schedule_instead_of_a_burst() {
        const MS: u64 = 1_000_000;
        let mut p = Pacer::starting_at(1000 * MS, MS);
        assert_eq!(p.next_due(1000 * MS), 1000 * MS);
        assert_eq!(
            p.next_due(1000 * MS + 10),
            1001 * MS,
            "on time: the next period"
        );
        // Asked 30 periods after tick 2 was due: due at once, counted once.
        assert_eq!(p.next_due(1032 * MS), 1032 * MS);
        assert_eq!((p.late, p.shifted_ticks), (1, 30));
        // The next ticks keep the period from there: no burst.
        assert_eq!(p.next_due(1032 * MS + 5), 1033 * MS);
        assert_eq!(p.next_due(1033 * MS + 5), 1034 * MS);
        assert_eq!((p.late, p.shifted_ticks), (1, 30));
        // Up to one period late is on schedule (published at once, not counted).
        assert_eq!(p.next_due(1035 * MS + MS / 2), 1035 * MS);
        assert_eq!(p.late, 1);
    }

    #[test]
    fn a_late_wait_returns_at_once() {
        let mut p = Pacer::new(1_000_000);
        assert!(p.wait(|| false));
        std::thread::sleep(std::time::Duration::from_millis(5));
        assert!(p.wait(|| false));
        assert_eq!(p.late, 1);
        assert!(p.shifted_ticks >= 3, "{}", p.shifted_ticks);
    }
}
