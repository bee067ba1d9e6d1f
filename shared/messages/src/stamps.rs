//! Publish times of every stage, carried by every payload, so that any consumer computes per-hop
//! and end-to-end latency.

use iceoryx2::prelude::*;

/// The stages that stamp a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    Acquire,
    Fk,
    Distance,
    Infer,
    Alert,
}

impl Stage {
    pub const ALL: [Stage; 5] = [
        Stage::Acquire,
        Stage::Fk,
        Stage::Distance,
        Stage::Infer,
        Stage::Alert,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Acquire => "acquire",
            Stage::Fk => "fk",
            Stage::Distance => "distance",
            Stage::Infer => "infer",
            Stage::Alert => "alert",
        }
    }
}

/// CLOCK_MONOTONIC publish time of each stage in nanoseconds; 0 = that stage has not (yet)
/// published this sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("clearance::Stamps")]
pub struct Stamps {
    pub acquire_ns: u64,
    pub fk_ns: u64,
    pub distance_ns: u64,
    pub infer_ns: u64,
    pub alert_ns: u64,
}

impl Stamps {
    pub fn get(&self, stage: Stage) -> u64 {
        match stage {
            Stage::Acquire => self.acquire_ns,
            Stage::Fk => self.fk_ns,
            Stage::Distance => self.distance_ns,
            Stage::Infer => self.infer_ns,
            Stage::Alert => self.alert_ns,
        }
    }

    pub fn set(&mut self, stage: Stage, t_ns: u64) {
        *match stage {
            Stage::Acquire => &mut self.acquire_ns,
            Stage::Fk => &mut self.fk_ns,
            Stage::Distance => &mut self.distance_ns,
            Stage::Infer => &mut self.infer_ns,
            Stage::Alert => &mut self.alert_ns,
        } = t_ns;
    }

    /// Nanoseconds from `from`'s publish to `to`'s publish; `None` if either is missing or the
    /// order is reversed.
    pub fn hop_ns(&self, from: Stage, to: Stage) -> Option<u64> {
        let (a, b) = (self.get(from), self.get(to));
        (a != 0 && b != 0 && b >= a).then(|| b - a)
    }

    /// Nanoseconds from acquisition to `stage`'s publish.
    pub fn since_acquired_ns(&self, t_acquired_ns: u64, stage: Stage) -> Option<u64> {
        let b = self.get(stage);
        (t_acquired_ns != 0 && b != 0 && b >= t_acquired_ns).then(|| b - t_acquired_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_need_both_stamps() {
        let mut s = Stamps::default();
        s.set(Stage::Acquire, 100);
        assert_eq!(s.hop_ns(Stage::Acquire, Stage::Fk), None);
        s.set(Stage::Fk, 150);
        s.set(Stage::Distance, 170);
        assert_eq!(s.hop_ns(Stage::Acquire, Stage::Fk), Some(50));
        assert_eq!(s.hop_ns(Stage::Distance, Stage::Fk), None);
        assert_eq!(s.since_acquired_ns(90, Stage::Distance), Some(80));
        assert_eq!(s.since_acquired_ns(90, Stage::Alert), None);
        for st in Stage::ALL {
            s.set(st, 7);
            assert_eq!(s.get(st), 7);
        }
    }
}
