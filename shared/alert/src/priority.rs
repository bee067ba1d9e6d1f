//! Alarm priorities in the sense of IEC 60601-1-8 (medical electrical equipment, alarm systems):
//! the one table that gives every alarm condition of the policy its priority. The sound
//! ([`crate::tone`]), the status line, the page, the Alert topic and the event log all take the
//! priority from [`priority`], never from a table of their own. docs/alert.md shows the table.

use crate::reasons::AlertState;
use serde::Serialize;

/// How urgently an operator must respond, ordered: `None < Medium < High`. The standard's low
/// priority has no condition here: every condition of a collision monitor needs a response.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AlarmPriority {
    /// No alarm condition (SAFE): silence, a steady banner.
    None = 0,
    /// Prompt response: the arms are (or are predicted to be) closer than the threshold.
    Medium = 2,
    /// Immediate response: the system is blind or fed bad data, or the arms touch.
    High = 3,
}

impl AlarmPriority {
    /// The priority's name in words, for the operator.
    pub fn words(self) -> &'static str {
        match self {
            AlarmPriority::None => "no alarm",
            AlarmPriority::Medium => "medium priority",
            AlarmPriority::High => "high priority",
        }
    }

    /// The marks that carry the priority without colour (the standard's convention: `!!!` high,
    /// `!!` medium); empty for no alarm.
    pub fn marks(self) -> &'static str {
        match self {
            AlarmPriority::None => "",
            AlarmPriority::Medium => "!!",
            AlarmPriority::High => "!!!",
        }
    }

    /// The wire code (the Alert payload's `priority` byte; 0 = none).
    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(AlarmPriority::None),
            2 => Some(AlarmPriority::Medium),
            3 => Some(AlarmPriority::High),
            _ => None,
        }
    }
}

impl std::fmt::Display for AlarmPriority {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.words())
    }
}

/// One row of the priority table: the condition, its priority, and why.
pub struct Condition {
    pub condition: &'static str,
    pub priority: AlarmPriority,
    pub why: &'static str,
}

/// The alarm conditions and their priorities, in the order docs/alert.md lists them.
pub const TABLE: [Condition; 5] = [
    Condition {
        condition: "FAULT: blind (no fresh data), invalid data, a stage down, lost samples, \
                    disagreement, a required prediction missing",
        priority: AlarmPriority::High,
        why: "the system cannot vouch for the clearance: stop or take manual care at once",
    },
    Condition {
        condition: "contact or penetration: the capsule or mesh surface clearance at or below 0",
        priority: AlarmPriority::High,
        why: "the arms touch",
    },
    Condition {
        condition: "WARNING: a distance below its threshold, or predicted below it",
        priority: AlarmPriority::Medium,
        why: "the arms are closer than the margin: slow down, move apart",
    },
    Condition {
        condition: "WARNING held by hysteresis or the hold time",
        priority: AlarmPriority::Medium,
        why: "the condition has only just cleared",
    },
    Condition {
        condition: "SAFE",
        priority: AlarmPriority::None,
        why: "fresh, valid data and clear of every threshold",
    },
];

/// The priority of a decision: its state, and for WARNING whether the surfaces touch
/// (`surface_m`, the capsule clearance, and `mesh_m`, the mesh clearance where measured; a
/// non-finite value is not contact: invalid data is already a FAULT).
pub fn priority(state: AlertState, surface_m: f64, mesh_m: Option<f64>) -> AlarmPriority {
    match state {
        AlertState::Safe => AlarmPriority::None,
        AlertState::Fault => AlarmPriority::High,
        AlertState::Warning if contact(surface_m, mesh_m) => AlarmPriority::High,
        AlertState::Warning => AlarmPriority::Medium,
    }
}

/// The surfaces touch: the capsule clearance `surface_m` or the mesh clearance `mesh_m` (where
/// measured) at or below 0; a non-finite value is no contact (invalid data is a FAULT already).
pub fn contact(surface_m: f64, mesh_m: Option<f64>) -> bool {
    let touches = |d: f64| d.is_finite() && d <= 0.0;
    touches(surface_m) || mesh_m.is_some_and(touches)
}

impl crate::policy::Decision {
    /// This decision's alarm priority ([`priority`]).
    pub fn priority(&self) -> AlarmPriority {
        priority(self.state, self.surface_m, self.mesh_m)
    }

    /// This decision as the annunciator sees it: its priority, and whether the arms touch
    /// (contact ends an audio pause at once; SAFE is never contact).
    pub fn condition(&self) -> crate::annunciator::Condition {
        crate::annunciator::Condition {
            priority: self.priority(),
            contact: self.state != AlertState::Safe && contact(self.surface_m, self.mesh_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_map_to_priorities_and_contact_is_high() {
        assert_eq!(priority(AlertState::Safe, 0.5, None), AlarmPriority::None);
        assert_eq!(priority(AlertState::Fault, 0.5, None), AlarmPriority::High);
        assert_eq!(
            priority(AlertState::Warning, 0.05, None),
            AlarmPriority::Medium
        );
        assert_eq!(
            priority(AlertState::Warning, 0.0, None),
            AlarmPriority::High
        );
        assert_eq!(
            priority(AlertState::Warning, -0.01, None),
            AlarmPriority::High
        );
        // The mesh touches while the capsules (which enclose it) are still apart: impossible
        // for real geometry, but the mesh is the finer model and decides.
        assert_eq!(
            priority(AlertState::Warning, 0.02, Some(-0.001)),
            AlarmPriority::High
        );
        assert_eq!(
            priority(AlertState::Warning, 0.02, Some(0.004)),
            AlarmPriority::Medium
        );
        assert_eq!(
            priority(AlertState::Warning, f64::NAN, None),
            AlarmPriority::Medium
        );
    }

    #[test]
    fn codes_round_trip_and_order_by_urgency() {
        for p in [
            AlarmPriority::None,
            AlarmPriority::Medium,
            AlarmPriority::High,
        ] {
            assert_eq!(AlarmPriority::from_code(p.code()), Some(p));
        }
        assert_eq!(AlarmPriority::from_code(1), None);
        assert!(AlarmPriority::None < AlarmPriority::Medium);
        assert!(AlarmPriority::Medium < AlarmPriority::High);
        assert_eq!(AlarmPriority::High.marks(), "!!!");
        assert_eq!(AlarmPriority::Medium.marks(), "!!");
    }

    #[test]
    fn the_table_covers_every_state() {
        for state in [AlertState::Safe, AlertState::Warning, AlertState::Fault] {
            let p = priority(state, 1.0, None);
            assert!(TABLE.iter().any(|c| c.priority == p), "{state:?}");
        }
    }
}
