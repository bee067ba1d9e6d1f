//! Restart decisions with exponential backoff and a give-up limit (pure, so it is unit-tested).

use std::time::{Duration, Instant};

use crate::config::{RestartMode, RestartPolicy};

/// What to do after a stage exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Start it again after this delay.
    RestartAfter(Duration),
    /// Leave it stopped (policy `never`, or `on-failure` after a clean exit).
    Stay,
    /// Too many restarts within the window: the pipeline cannot be kept alive.
    GiveUp,
}

/// Per-stage restart bookkeeping.
#[derive(Debug, Clone)]
pub struct Restarter {
    policy: RestartPolicy,
    recent: Vec<Instant>,
    next_delay: Duration,
}

impl Restarter {
    pub fn new(policy: RestartPolicy) -> Self {
        let next_delay = Duration::from_millis(policy.backoff_ms);
        Self {
            policy,
            recent: Vec::new(),
            next_delay,
        }
    }

    /// Decides after an exit at `now`; `clean` is exit status 0.
    pub fn on_exit(&mut self, clean: bool, now: Instant) -> Decision {
        match self.policy.mode {
            RestartMode::Never => return Decision::Stay,
            RestartMode::OnFailure if clean => return Decision::Stay,
            _ => {}
        }
        let window = Duration::from_secs(self.policy.window_s);
        self.recent.retain(|t| now.duration_since(*t) < window);
        if self.recent.len() >= self.policy.max_restarts as usize {
            return Decision::GiveUp;
        }
        self.recent.push(now);
        let delay = self.next_delay;
        self.next_delay = (delay * 2).min(Duration::from_millis(self.policy.backoff_max_ms));
        Decision::RestartAfter(delay)
    }

    /// A stage that ran well for a whole window earns its short backoff back.
    pub fn on_healthy_for(&mut self, uptime: Duration) {
        if uptime >= Duration::from_secs(self.policy.window_s) {
            self.next_delay = Duration::from_millis(self.policy.backoff_ms);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(mode: RestartMode) -> RestartPolicy {
        RestartPolicy {
            mode,
            max_restarts: 3,
            window_s: 10,
            backoff_ms: 50,
            backoff_max_ms: 150,
        }
    }

    #[test]
    fn backs_off_exponentially_up_to_the_cap_then_gives_up() {
        let mut r = Restarter::new(policy(RestartMode::OnFailure));
        let t = Instant::now();
        assert_eq!(
            r.on_exit(false, t),
            Decision::RestartAfter(Duration::from_millis(50))
        );
        assert_eq!(
            r.on_exit(false, t),
            Decision::RestartAfter(Duration::from_millis(100))
        );
        assert_eq!(
            r.on_exit(false, t),
            Decision::RestartAfter(Duration::from_millis(150))
        );
        assert_eq!(r.on_exit(false, t), Decision::GiveUp);
    }

    #[test]
    fn old_restarts_leave_the_window() {
        let mut r = Restarter::new(policy(RestartMode::Always));
        let t = Instant::now();
        for _ in 0..3 {
            assert!(matches!(r.on_exit(true, t), Decision::RestartAfter(_)));
        }
        let later = t + Duration::from_secs(11);
        assert!(matches!(r.on_exit(false, later), Decision::RestartAfter(_)));
    }

    #[test]
    fn clean_exit_and_never_stay_stopped() {
        let t = Instant::now();
        assert_eq!(
            Restarter::new(policy(RestartMode::OnFailure)).on_exit(true, t),
            Decision::Stay
        );
        assert_eq!(
            Restarter::new(policy(RestartMode::Never)).on_exit(false, t),
            Decision::Stay
        );
    }

    #[test]
    fn healthy_run_resets_the_backoff() {
        let mut r = Restarter::new(policy(RestartMode::OnFailure));
        let t = Instant::now();
        r.on_exit(false, t);
        r.on_exit(false, t);
        r.on_healthy_for(Duration::from_secs(10));
        assert_eq!(
            r.on_exit(false, t),
            Decision::RestartAfter(Duration::from_millis(50))
        );
    }
}
