//! The stop's order as a pure sequence of steps: SIGTERM to each running stage in config order
//! (upstream first, so that no stage sees its input die while it still runs), SIGKILL after the
//! grace time, the next stage once it has exited (or [`AFTER_KILL`] after its SIGKILL). The run
//! loop sends the signals, drains the topics while it waits and hands the exits to the machine.

use std::time::{Duration, Instant};

use crate::machine::Machine;

/// How long a killed stage's exit is waited for before the stop goes on without it.
pub const AFTER_KILL: Duration = Duration::from_secs(5);

/// What the stop asks for next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopStep {
    /// SIGTERM to stage `stage`'s process `pid`.
    Term { stage: usize, pid: u32 },
    /// SIGKILL: it did not stop within the grace time.
    Kill { stage: usize, pid: u32 },
    /// Wait at most this long for an exit, draining the topics meanwhile.
    Wait(Duration),
    /// No stage is running (or waited for) any more.
    Done,
}

/// The stage being stopped.
#[derive(Debug, Clone, Copy)]
struct Stopping {
    stage: usize,
    pid: u32,
    /// The end of its grace time.
    deadline: Instant,
    killed: bool,
}

pub struct Stopper {
    grace: Duration,
    /// The longest wait: the topics are drained at least this often while the stages stop, so
    /// that those still running cannot overflow the watchers' buffers (lost samples).
    watch: Duration,
    next: usize,
    current: Option<Stopping>,
}

impl Stopper {
    pub fn new(grace: Duration, watch: Duration) -> Self {
        Stopper {
            grace,
            watch,
            next: 0,
            current: None,
        }
    }

    /// The next step at `now`, with the machine's stages as they are (their exits handed to it).
    pub fn next(&mut self, m: &Machine, now: Instant) -> StopStep {
        if let Some(c) = &mut self.current {
            if m.stages[c.stage].pid == Some(c.pid) {
                let left = c.deadline.saturating_duration_since(now);
                if left.is_zero() && !c.killed {
                    c.killed = true;
                    return StopStep::Kill {
                        stage: c.stage,
                        pid: c.pid,
                    };
                }
                if !(c.killed && now >= c.deadline + AFTER_KILL) {
                    let wait = if c.killed {
                        AFTER_KILL
                    } else {
                        left.max(Duration::from_millis(1))
                    };
                    return StopStep::Wait(wait.min(self.watch));
                }
            }
            self.current = None;
        }
        let Some(stage) = (self.next..m.stages.len()).find(|&i| m.stages[i].pid.is_some()) else {
            return StopStep::Done;
        };
        let pid = m.stages[stage].pid.expect("found running");
        self.next = stage + 1;
        self.current = Some(Stopping {
            stage,
            pid,
            deadline: now + self.grace,
            killed: false,
        });
        StopStep::Term { stage, pid }
    }

    /// No exit can come any more (the reaper is gone): the stage being stopped is not waited for.
    pub fn stop_waiting(&mut self) {
        self.current = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::children::ExitKind;
    use crate::fixtures::{killed, running};

    const MS: Duration = Duration::from_millis(1);
    const TERM: ExitKind = ExitKind::Signal(libc::SIGTERM);

    #[test]
    fn each_running_stage_is_stopped_in_config_order_once_the_one_before_exited() {
        let t = Instant::now();
        let mut m = running(t);
        m.stop();
        let mut s = Stopper::new(500 * MS, 5 * MS);
        for (i, pid) in (100..104).enumerate() {
            assert_eq!(s.next(&m, t), StopStep::Term { stage: i, pid });
            assert_eq!(
                s.next(&m, t),
                StopStep::Wait(5 * MS),
                "the topics drained meanwhile"
            );
            m.exited(pid, TERM, t).unwrap();
        }
        assert_eq!(s.next(&m, t), StopStep::Done);
    }

    #[test]
    fn a_stage_not_running_is_skipped() {
        let t = Instant::now();
        let mut m = running(t);
        m.exited(101, killed(), t).unwrap();
        m.stop();
        let mut s = Stopper::new(500 * MS, 5 * MS);
        assert_eq!(s.next(&m, t), StopStep::Term { stage: 0, pid: 100 });
        m.exited(100, TERM, t).unwrap();
        assert_eq!(s.next(&m, t), StopStep::Term { stage: 2, pid: 102 });
    }

    #[test]
    fn a_stage_that_ignores_sigterm_is_killed_after_the_grace_and_given_up_after_5_s() {
        let t = Instant::now();
        let mut m = running(t);
        m.stop();
        let mut s = Stopper::new(20 * MS, 50 * MS);
        assert_eq!(s.next(&m, t), StopStep::Term { stage: 0, pid: 100 });
        // The wait never reaches past the grace time.
        assert_eq!(s.next(&m, t + 15 * MS), StopStep::Wait(5 * MS));
        assert_eq!(
            s.next(&m, t + 20 * MS),
            StopStep::Kill { stage: 0, pid: 100 }
        );
        assert_eq!(s.next(&m, t + 21 * MS), StopStep::Wait(50 * MS));
        assert_eq!(s.next(&m, t + 4 * AFTER_KILL / 5), StopStep::Wait(50 * MS));
        // Never killed twice; 5 s after the kill the next stage's turn.
        assert_eq!(
            s.next(&m, t + 20 * MS + AFTER_KILL),
            StopStep::Term { stage: 1, pid: 101 }
        );
    }

    #[test]
    fn without_exits_to_wait_for_the_next_stage_is_signalled_at_once() {
        let t = Instant::now();
        let mut m = running(t);
        m.stop();
        let mut s = Stopper::new(500 * MS, 5 * MS);
        assert_eq!(s.next(&m, t), StopStep::Term { stage: 0, pid: 100 });
        s.stop_waiting();
        assert_eq!(s.next(&m, t), StopStep::Term { stage: 1, pid: 101 });
    }
}
