//! The alert state and the reasons bitmask that explains it.

use serde::{Deserialize, Serialize};

/// The alert state, ordered by severity: `Safe < Warning < Fault`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum AlertState {
    Safe = 0,
    Warning = 1,
    Fault = 2,
}

impl AlertState {
    pub fn name(self) -> &'static str {
        match self {
            AlertState::Safe => "SAFE",
            AlertState::Warning => "WARNING",
            AlertState::Fault => "FAULT",
        }
    }

    /// The state from its numeric code (as carried by the Alert payload).
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(AlertState::Safe),
            1 => Some(AlertState::Warning),
            2 => Some(AlertState::Fault),
            _ => None,
        }
    }
}

impl std::fmt::Display for AlertState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why the state is what it is: a bitmask. Warning reasons raise WARNING, fault reasons FAULT;
/// notices (a missed latency budget, an absent neural path) raise nothing: they are counted and
/// shown, because the analytical decision they accompany is still fresh and valid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Reasons(pub u32);

impl Reasons {
    pub const NONE: Reasons = Reasons(0);
    /// The analytical axis-to-axis distance is below its threshold (with hysteresis).
    pub const AXIS_BELOW: Reasons = Reasons(1 << 0);
    /// The analytical surface (capsule) distance is below its optional threshold.
    pub const SURFACE_BELOW: Reasons = Reasons(1 << 1);
    /// The neural estimate is below the axis threshold.
    pub const NEURAL_BELOW: Reasons = Reasons(1 << 2);
    /// Blind: the latest fresh, valid analytical decision is older than the staleness limit
    /// (the input fell silent, or a sample arrived older than the limit), Health (when required)
    /// is silent beyond its deadline, or no data has arrived yet.
    pub const STALE_INPUT: Reasons = Reasons(1 << 3);
    /// A sample is missing: a gap or a step back in the sequence numbers.
    pub const SEQ_GAP: Reasons = Reasons(1 << 4);
    /// The analytical sample is flagged invalid, or a distance is NaN, infinite or negative.
    pub const INVALID_DATA: Reasons = Reasons(1 << 5);
    /// A pipeline stage is dead or restarting (from Health).
    pub const STAGE_DOWN: Reasons = Reasons(1 << 6);
    /// Notice: a sample arrived older than its end-to-end budget (but within the staleness
    /// limit), or the supervisor reported a missed hop or end-to-end budget.
    pub const MISSED_BUDGET: Reasons = Reasons(1 << 7);
    /// |analytical - neural| stayed above its bound for N consecutive samples.
    pub const DISAGREEMENT: Reasons = Reasons(1 << 8);
    /// Notice: the neural estimate was missing, invalid or late for N consecutive samples (the
    /// second opinion is absent; the analytical path still decides).
    pub const NEURAL_MISSING: Reasons = Reasons(1 << 9);
    /// The axis distance predicted over the stopping horizon (distance + rate x horizon; the
    /// surface distance too where it has a threshold) is below the warning threshold, with the
    /// same hysteresis: WARNING before the distance itself crosses.
    pub const PREDICTED_BELOW: Reasons = Reasons(1 << 10);
    /// Notice: no prediction for this sample (its distance rates are missing or invalid: joint
    /// velocities invalid); the distance thresholds still decide.
    pub const PREDICTION_UNAVAILABLE: Reasons = Reasons(1 << 11);
    /// The prediction is required (`prediction_required`) and unavailable for this sample.
    pub const PREDICTION_MISSING: Reasons = Reasons(1 << 12);
    /// The mesh surface clearance (the Gen3 link meshes' convex hulls) is below `warn_mesh_m`
    /// (with hysteresis), on a sample that carries one.
    pub const MESH_BELOW: Reasons = Reasons(1 << 13);

    /// The reasons that raise WARNING.
    pub const WARNING_MASK: Reasons = Reasons(0b10_0100_0000_0111);
    /// The reasons that raise FAULT.
    pub const FAULT_MASK: Reasons = Reasons(0b1_0001_0111_1000);
    /// The reasons that are counted and shown but raise nothing.
    pub const NOTICE_MASK: Reasons = Reasons(0b1010_1000_0000);

    const NAMES: [(Reasons, &'static str); 14] = [
        (Reasons::AXIS_BELOW, "axis_below"),
        (Reasons::SURFACE_BELOW, "surface_below"),
        (Reasons::NEURAL_BELOW, "neural_below"),
        (Reasons::STALE_INPUT, "stale_input"),
        (Reasons::SEQ_GAP, "seq_gap"),
        (Reasons::INVALID_DATA, "invalid_data"),
        (Reasons::STAGE_DOWN, "stage_down"),
        (Reasons::MISSED_BUDGET, "missed_budget"),
        (Reasons::DISAGREEMENT, "disagreement"),
        (Reasons::NEURAL_MISSING, "neural_missing"),
        (Reasons::PREDICTED_BELOW, "predicted_below"),
        (Reasons::PREDICTION_UNAVAILABLE, "prediction_unavailable"),
        (Reasons::PREDICTION_MISSING, "prediction_missing"),
        (Reasons::MESH_BELOW, "mesh_below"),
    ];

    pub fn bits(self) -> u32 {
        self.0
    }

    pub fn contains(self, other: Reasons) -> bool {
        self.0 & other.0 == other.0
    }

    pub fn intersects(self, other: Reasons) -> bool {
        self.0 & other.0 != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn set(&mut self, other: Reasons, on: bool) {
        if on {
            self.0 |= other.0;
        } else {
            self.0 &= !other.0;
        }
    }

    /// The state these reasons call for.
    pub fn state(self) -> AlertState {
        if self.intersects(Reasons::FAULT_MASK) {
            AlertState::Fault
        } else if self.intersects(Reasons::WARNING_MASK) {
            AlertState::Warning
        } else {
            AlertState::Safe
        }
    }

    /// The names of the set bits, in bit order.
    pub fn names(self) -> Vec<&'static str> {
        Reasons::NAMES
            .iter()
            .filter(|(r, _)| self.intersects(*r))
            .map(|(_, n)| *n)
            .collect()
    }

    /// What the set bits mean, in words for the operator, most severe first; "clear" when none.
    pub fn words(self) -> String {
        const WORDS: [(Reasons, &str); 14] = [
            (Reasons::STALE_INPUT, "blind: no fresh data"),
            (Reasons::STAGE_DOWN, "a stage is down"),
            (Reasons::INVALID_DATA, "invalid data"),
            (Reasons::SEQ_GAP, "samples lost"),
            (Reasons::DISAGREEMENT, "estimates disagree"),
            (Reasons::PREDICTION_MISSING, "no prediction (required)"),
            (Reasons::AXIS_BELOW, "arms too close"),
            (Reasons::SURFACE_BELOW, "surfaces too close"),
            (Reasons::MESH_BELOW, "arm shapes too close"),
            (Reasons::NEURAL_BELOW, "network: too close"),
            (Reasons::PREDICTED_BELOW, "approaching fast"),
            (Reasons::MISSED_BUDGET, "late sample"),
            (Reasons::NEURAL_MISSING, "network absent"),
            (Reasons::PREDICTION_UNAVAILABLE, "no prediction"),
        ];
        let words: Vec<&str> = WORDS
            .iter()
            .filter(|(r, _)| self.intersects(*r))
            .map(|(_, w)| *w)
            .collect();
        if words.is_empty() {
            "clear".into()
        } else {
            words.join(", ")
        }
    }

    /// The names joined by '|', "none" when empty.
    pub fn describe(self) -> String {
        let names = self.names();
        if names.is_empty() {
            "none".into()
        } else {
            names.join("|")
        }
    }
}

impl std::ops::BitOr for Reasons {
    type Output = Reasons;
    fn bitor(self, rhs: Reasons) -> Reasons {
        Reasons(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for Reasons {
    fn bitor_assign(&mut self, rhs: Reasons) {
        self.0 |= rhs.0;
    }
}

impl std::ops::BitAnd for Reasons {
    type Output = Reasons;
    fn bitand(self, rhs: Reasons) -> Reasons {
        Reasons(self.0 & rhs.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_partition_the_names() {
        let all = Reasons::NAMES
            .iter()
            .fold(Reasons::NONE, |a, (r, _)| a | *r);
        assert_eq!(
            all,
            Reasons::WARNING_MASK | Reasons::FAULT_MASK | Reasons::NOTICE_MASK,
            "every reason is a warning, a fault or a notice"
        );
        assert!((Reasons::WARNING_MASK & Reasons::FAULT_MASK).is_empty());
        assert!((Reasons::WARNING_MASK & Reasons::NOTICE_MASK).is_empty());
        assert!((Reasons::FAULT_MASK & Reasons::NOTICE_MASK).is_empty());
        assert_eq!(Reasons::MISSED_BUDGET.state(), AlertState::Safe);
        assert_eq!(Reasons::NEURAL_MISSING.state(), AlertState::Safe);
        assert_eq!(Reasons::PREDICTED_BELOW.state(), AlertState::Warning);
        assert_eq!(Reasons::PREDICTION_UNAVAILABLE.state(), AlertState::Safe);
        assert_eq!(Reasons::PREDICTION_MISSING.state(), AlertState::Fault);
        // The new bits come after the existing ones (the event log's reason_bits are stable).
        assert_eq!(Reasons::PREDICTED_BELOW.bits(), 1 << 10);
        assert_eq!(Reasons::MESH_BELOW.bits(), 1 << 13);
        assert_eq!(Reasons::MESH_BELOW.state(), AlertState::Warning);
    }

    #[test]
    fn state_is_the_most_severe_reason() {
        assert_eq!(Reasons::NONE.state(), AlertState::Safe);
        assert_eq!(Reasons::SURFACE_BELOW.state(), AlertState::Warning);
        assert_eq!(
            (Reasons::AXIS_BELOW | Reasons::SEQ_GAP).state(),
            AlertState::Fault
        );
        assert_eq!(
            (Reasons::NEURAL_BELOW | Reasons::STALE_INPUT).describe(),
            "neural_below|stale_input"
        );
        assert_eq!(Reasons::NONE.describe(), "none");
        assert_eq!(
            (Reasons::AXIS_BELOW | Reasons::STALE_INPUT).words(),
            "blind: no fresh data, arms too close"
        );
        assert_eq!(Reasons::NONE.words(), "clear");
        assert!(AlertState::Safe < AlertState::Warning && AlertState::Warning < AlertState::Fault);
        for s in [AlertState::Safe, AlertState::Warning, AlertState::Fault] {
            assert_eq!(AlertState::from_code(s as u8), Some(s));
        }
        assert_eq!(AlertState::from_code(3), None);
    }
}
