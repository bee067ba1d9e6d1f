//! Absolute-deadline pacing on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME): no drift, no
//! busy loop.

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
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    k: u64,
    /// Ticks whose due time had already passed by more than one period (overruns).
    pub late: u64,
}

impl Pacer {
    pub fn new(period_ns: u64) -> Self {
        Pacer {
            start_ns: monotonic_ns(),
            period_ns,
            k: 0,
            late: 0,
        }
    }

    /// Wait for the next tick; false if `stop` said so first. A tick more than one period late
    /// (the process or the machine stalled) is taken at once and the schedule goes on from it:
    /// the missed ticks are not made up in a burst, which would overflow the consumers' buffers
    /// (64 samples) and lose samples; every sample is still published, later.
    pub fn wait(&mut self, stop: impl Fn() -> bool) -> bool {
        let mut due = self.start_ns + self.k * self.period_ns;
        let now = monotonic_ns();
        if now > due + self.period_ns {
            self.late += 1;
            self.start_ns += now - due;
            due = now;
        }
        self.k += 1;
        sleep_until_or(due, stop)
    }

    /// Shift the schedule by `ns` (a scripted pause).
    pub fn delay(&mut self, ns: u64) {
        self.start_ns += ns;
    }
}

/// Sleep until `t_ns`, in steps of at most 50 ms so that a shutdown request is seen; returns
/// false if shutdown was requested.
pub fn sleep_until_or(t_ns: u64, stop: impl Fn() -> bool) -> bool {
    const STEP: u64 = 50_000_000;
    loop {
        if stop() {
            return false;
        }
        let now = monotonic_ns();
        if now >= t_ns {
            return true;
        }
        sleep_until_ns(t_ns.min(now + STEP));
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

    #[test]
    fn a_stall_shifts_the_schedule_instead_of_a_burst() {
        let mut p = Pacer::new(1_000_000);
        assert!(p.wait(|| false));
        std::thread::sleep(std::time::Duration::from_millis(30)); // a stall of 30 periods
        assert!(p.wait(|| false)); // late: at once
        assert_eq!(p.late, 1);
        // The next ticks keep the period: 10 more take at least 10 ms (a burst would take none).
        let t0 = monotonic_ns();
        for _ in 0..10 {
            assert!(p.wait(|| false));
        }
        assert!(monotonic_ns() - t0 >= 9_000_000);
        assert_eq!(p.late, 1);
    }
}
