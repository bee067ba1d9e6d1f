//! Alert: the fused decision of the alert stage.

use crate::stamps::Stamps;
use iceoryx2::prelude::*;

/// The alert state. 0 is no state: [`Alert::state`] reads any unknown value as FAULT.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum AlertState {
    Safe = 1,
    Warning = 2,
    Fault = 3,
}

impl AlertState {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(AlertState::Safe),
            2 => Some(AlertState::Warning),
            3 => Some(AlertState::Fault),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            AlertState::Safe => "SAFE",
            AlertState::Warning => "WARNING",
            AlertState::Fault => "FAULT",
        }
    }
}

/// Why the alert is in its state (`Alert::reason`).
pub mod reason {
    /// Analytical axis-to-axis distance below the warning threshold.
    pub const AXIS_BELOW_THRESHOLD: u32 = 1 << 0;
    /// Analytical surface distance below its (optional) threshold.
    pub const SURFACE_BELOW_THRESHOLD: u32 = 1 << 1;
    /// Neural estimate below the warning threshold.
    pub const NEURAL_BELOW_THRESHOLD: u32 = 1 << 2;
    /// Kept by hysteresis or the minimum hold time although the distance is clear again.
    pub const HELD: u32 = 1 << 3;
    /// An input is stale or missing (deadline missed).
    pub const STALE_INPUT: u32 = 1 << 4;
    /// An input sample is invalid (NaN, out of range, upstream invalid).
    pub const INVALID_DATA: u32 = 1 << 5;
    /// A stage is dead or restarting (Health).
    pub const STAGE_DOWN: u32 = 1 << 6;
    /// Notice: a latency budget was missed (Health or own measurement) while the decision stayed
    /// within the staleness limit. Counted and shown; it raises no state by itself.
    pub const BUDGET_MISSED: u32 = 1 << 7;
    /// Analytical and neural estimates disagree persistently.
    pub const DISAGREEMENT: u32 = 1 << 8;
    /// A sequence gap: samples were lost.
    pub const SAMPLES_LOST: u32 = 1 << 9;
    /// Notice: the neural estimate has been absent (missing, late or invalid) for longer than
    /// its limit; the analytical path still decides. Raises no state by itself.
    pub const NEURAL_MISSING: u32 = 1 << 10;
    /// The axis distance predicted over the stopping horizon (distance + rate x horizon) is
    /// below the warning threshold (same hysteresis): WARNING before the distance itself is.
    pub const PREDICTED_BELOW: u32 = 1 << 11;
    /// Notice: no prediction for this sample (joint velocities missing or invalid); the
    /// distance thresholds still decide. Raises no state by itself.
    pub const PREDICTION_UNAVAILABLE: u32 = 1 << 12;
    /// The prediction is required (`[alert] prediction_required`) and unavailable: FAULT.
    pub const PREDICTION_MISSING: u32 = 1 << 13;
    /// The mesh surface clearance (the Gen3 link meshes' convex hulls) is below `[alert]
    /// warn_mesh_m` (with hysteresis).
    pub const MESH_BELOW_THRESHOLD: u32 = 1 << 14;
    /// Notice: the alert stage cannot sound its audible warning (no player, or no sound
    /// device); set on every Alert while so. Raises no state: the operator must be told.
    pub const NO_SOUND: u32 = 1 << 15;

    /// Each bit with its name and what it means in words.
    pub const ALL: [(u32, &str, &str); 16] = [
        (AXIS_BELOW_THRESHOLD, "axis_below", "arms too close"),
        (
            SURFACE_BELOW_THRESHOLD,
            "surface_below",
            "surfaces too close",
        ),
        (NEURAL_BELOW_THRESHOLD, "neural_below", "network: too close"),
        (HELD, "held", "held by hysteresis or hold time"),
        (
            STALE_INPUT,
            "stale_input",
            "blind: no fresh data within the staleness limit",
        ),
        (INVALID_DATA, "invalid_data", "invalid data"),
        (STAGE_DOWN, "stage_down", "a stage is down"),
        (BUDGET_MISSED, "missed_budget", "late sample (notice)"),
        (
            DISAGREEMENT,
            "disagreement",
            "analytical and neural estimates disagree",
        ),
        (SAMPLES_LOST, "seq_gap", "samples lost"),
        (NEURAL_MISSING, "neural_missing", "network absent (notice)"),
        (
            PREDICTED_BELOW,
            "predicted_below",
            "approaching: predicted too close",
        ),
        (
            PREDICTION_UNAVAILABLE,
            "prediction_unavailable",
            "no prediction (notice)",
        ),
        (
            PREDICTION_MISSING,
            "prediction_missing",
            "required prediction unavailable",
        ),
        (MESH_BELOW_THRESHOLD, "mesh_below", "arm shapes too close"),
        (NO_SOUND, "no_sound", "no audible warning (notice)"),
    ];

    /// The names of the set bits, in bit order.
    pub fn names(bits: u32) -> Vec<&'static str> {
        ALL.iter()
            .filter(|(b, _, _)| bits & b != 0)
            .map(|(_, n, _)| *n)
            .collect()
    }

    /// What a named bit means in words ("" for an unknown name).
    pub fn words(name: &str) -> &'static str {
        ALL.iter()
            .find(|(_, n, _)| *n == name)
            .map_or("", |(_, _, w)| *w)
    }
}

/// The alarm priority of the decision (`Alert::priority`), after IEC 60601-1-8: the codes of
/// clearance-alert's `AlarmPriority` (its one table says which condition has which).
pub mod priority {
    /// SAFE: no alarm condition.
    pub const NONE: u8 = 0;
    /// WARNING: closer than the threshold, or predicted to be.
    pub const MEDIUM: u8 = 2;
    /// FAULT, or contact (a surface clearance at or below 0).
    pub const HIGH: u8 = 3;

    /// The code's name in recordings and the Foxglove / ROS outputs: "none", "medium", "high"
    /// (an unknown code is "high", fail-safe like [`super::Alert::priority`]).
    pub fn name(code: u8) -> &'static str {
        match code {
            NONE => "none",
            MEDIUM => "medium",
            _ => "high",
        }
    }
}

/// Which estimates the decision used (`Alert::estimates`).
pub mod estimates {
    pub const AXIS: u32 = 1 << 0;
    pub const SURFACE: u32 = 1 << 1;
    pub const NEURAL: u32 = 1 << 2;
    /// The prediction (rate, predicted distance, time to threshold) is meaningful.
    pub const PREDICTION: u32 = 1 << 3;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::Alert")]
pub struct Alert {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Analytical axis distance used, metres (meaningful only with estimates::AXIS).
    pub axis_m: f64,
    /// Analytical surface distance used, metres (only with estimates::SURFACE).
    pub surface_m: f64,
    /// Neural estimate used, metres (only with estimates::NEURAL).
    pub neural_m: f64,
    /// [`AlertState`] as u8.
    pub state: u8,
    /// [`priority`] code.
    pub priority: u8,
    pub _pad: [u8; 2],
    /// [`reason`] bits.
    pub reason: u32,
    /// [`estimates`] bits.
    pub estimates: u32,
    pub _pad2: u32,
    /// d/dt of the axis distance (m/s, negative = closing); only with estimates::PREDICTION.
    pub axis_rate_m_s: f64,
    /// Axis distance predicted over the horizon, `axis_m + rate x horizon` (m); only with
    /// estimates::PREDICTION.
    pub predicted_axis_m: f64,
    /// Time until the axis distance reaches the warning threshold at the current rate (s): 0 at
    /// or below it, +infinity when not closing; NaN without estimates::PREDICTION.
    pub time_to_threshold_s: f64,
    /// The pair of arms the decision is about (1-based, the lower first): the pair that raised
    /// a WARNING, else the closest pair; `[0, 0]` when none (no valid data).
    pub arms: [u8; 2],
    /// The closest links of that pair (1-based, 8 = tool; 0 = unknown), `arms[0]`'s first.
    pub links: [u8; 2],
    /// Bit k: arm k + 1 is invalid or lost (a FAULT that names the arm).
    pub bad_arms: u8,
    pub _pad3: [u8; 3],
}

impl Alert {
    /// The state; an unknown byte is FAULT (fail-safe).
    pub fn state(&self) -> AlertState {
        AlertState::from_u8(self.state).unwrap_or(AlertState::Fault)
    }

    /// The priority code; an unknown byte is [`priority::HIGH`] (fail-safe).
    pub fn priority(&self) -> u8 {
        match self.priority {
            priority::NONE | priority::MEDIUM => self.priority,
            _ => priority::HIGH,
        }
    }
}
