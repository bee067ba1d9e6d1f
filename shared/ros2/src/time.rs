//! ROS time (a header stamp: CLOCK_REALTIME unless the system runs on simulated time) against
//! the pipeline's CLOCK_MONOTONIC.

use crate::msg::Time;

fn clock_ns(clock: libc::clockid_t) -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; both clocks always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128
}

/// CLOCK_REALTIME now, in ns.
pub fn realtime_ns() -> i128 {
    clock_ns(libc::CLOCK_REALTIME)
}

/// A ROS stamp of CLOCK_REALTIME `ns`.
pub fn stamp_of(ns: i128) -> Time {
    Time {
        sec: ns.div_euclid(1_000_000_000) as i32,
        nanosec: ns.rem_euclid(1_000_000_000) as u32,
    }
}

/// The stamp now.
pub fn now_stamp() -> Time {
    stamp_of(realtime_ns())
}

pub fn stamp_ns(t: &Time) -> i128 {
    t.sec as i128 * 1_000_000_000 + t.nanosec as i128
}

/// How a header stamp relates to now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dated {
    /// The stamp's time on CLOCK_MONOTONIC (at most `mono_now`).
    At(u64),
    /// Later than now by this many ns (beyond the tolerance).
    Future(u64),
    /// Zero or before CLOCK_MONOTONIC's origin: no usable time.
    Unset,
}

/// The monotonic time of `stamp`, given the two clocks read together now (`real_now`,
/// `mono_now`); a stamp up to `tolerance_ns` in the future is taken as now (clock skew between
/// machines), a later one is [`Dated::Future`].
pub fn date(stamp: &Time, real_now: i128, mono_now: u64, tolerance_ns: u64) -> Dated {
    let s = stamp_ns(stamp);
    if s <= 0 {
        return Dated::Unset;
    }
    let age = real_now - s;
    if age < 0 {
        let ahead = (-age) as u64;
        return if ahead > tolerance_ns {
            Dated::Future(ahead)
        } else {
            Dated::At(mono_now)
        };
    }
    match u64::try_from(age) {
        Ok(a) if a < mono_now => Dated::At(mono_now - a),
        _ => Dated::Unset,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_dated_on_the_monotonic_clock() {
        let real = 1_700_000_000_000_000_000i128;
        let mono = 5_000_000_000u64;
        let t = stamp_of(real - 3_000_000);
        assert_eq!(date(&t, real, mono, 1_000_000), Dated::At(mono - 3_000_000));
        let soon = stamp_of(real + 500_000);
        assert_eq!(date(&soon, real, mono, 1_000_000), Dated::At(mono));
        let future = stamp_of(real + 2_000_000);
        assert_eq!(
            date(&future, real, mono, 1_000_000),
            Dated::Future(2_000_000)
        );
        assert_eq!(date(&Time::default(), real, mono, 0), Dated::Unset);
        let ancient = stamp_of(real - 10_000_000_000);
        assert_eq!(date(&ancient, real, mono, 0), Dated::Unset);
        assert_eq!(stamp_ns(&stamp_of(real)), real);
    }
}
