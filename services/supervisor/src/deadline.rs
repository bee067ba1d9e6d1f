//! Topic deadlines checked on the supervisor's watch period: a topic that has delivered nothing
//! for its deadline misses it, and misses again every further deadline while it stays silent
//! (the behaviour of a WaitSet deadline attachment, without being woken by every sample).

use std::time::{Duration, Instant};

pub struct TopicDeadlines {
    deadline: Vec<Duration>,
    due: Vec<Instant>,
}

impl TopicDeadlines {
    /// One deadline per topic, all counted from `now`.
    pub fn new(deadline: Vec<Duration>, now: Instant) -> Self {
        let due = deadline.iter().map(|d| now + *d).collect();
        TopicDeadlines { deadline, due }
    }

    /// Record a watch of topic `i` at `now` (`fresh`: it delivered samples since the last watch);
    /// returns whether it has just missed its deadline.
    pub fn missed(&mut self, i: usize, fresh: bool, now: Instant) -> bool {
        if fresh {
            self.due[i] = now + self.deadline[i];
            return false;
        }
        if now < self.due[i] {
            return false;
        }
        self.due[i] = now + self.deadline[i];
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_flowing_topic_never_misses() {
        let t0 = Instant::now();
        let mut d = TopicDeadlines::new(vec![20 * MS], t0);
        for k in 1..100 {
            assert!(!d.missed(0, true, t0 + 5 * k * MS));
        }
    }

    #[test]
    fn silence_misses_once_per_deadline() {
        let t0 = Instant::now();
        let mut d = TopicDeadlines::new(vec![20 * MS, 50 * MS], t0);
        let mut misses = [0, 0];
        // 200 ms of silence watched every 5 ms.
        for k in 1..=40 {
            for (i, m) in misses.iter_mut().enumerate() {
                if d.missed(i, false, t0 + 5 * k * MS) {
                    *m += 1;
                }
            }
        }
        assert_eq!(misses, [10, 4]);
    }

    #[test]
    fn fresh_samples_restart_the_count() {
        let t0 = Instant::now();
        let mut d = TopicDeadlines::new(vec![20 * MS], t0);
        assert!(!d.missed(0, false, t0 + 15 * MS));
        assert!(!d.missed(0, true, t0 + 19 * MS));
        assert!(!d.missed(0, false, t0 + 35 * MS));
        assert!(d.missed(0, false, t0 + 40 * MS));
        assert!(!d.missed(0, false, t0 + 45 * MS));
    }
}
