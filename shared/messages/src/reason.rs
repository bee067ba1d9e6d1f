//! Why a sample is not valid: one bitmask shared by ArmState, ArmGeometry, Clearance and
//! NeuralClearance. A downstream stage ORs its own reasons into the ones it received, so the
//! alert sees the root cause. 0 = no reason (only meaningful together with the VALID flag).

/// At least one joint angle is NaN or infinite (or missing from the source).
pub const JOINTS_NOT_FINITE: u32 = 1 << 0;
/// At least one joint is outside its limit (limits::check_limits).
pub const JOINTS_OUT_OF_LIMITS: u32 = 1 << 1;
/// The base pose of robot 2 is missing, not finite or not a rigid transform.
pub const BASE_INVALID: u32 = 1 << 2;
/// Joint velocities are missing, not finite or implausible (beyond the plausibility bound of
/// the joint speed limits; informational: the distance does not need them, the prediction does).
pub const VELOCITIES_INVALID: u32 = 1 << 3;
/// The stage's input missed its deadline: this sample is a fail-safe placeholder.
pub const INPUT_STALE: u32 = 1 << 4;
/// The upstream stage is dead or restarting (learned from Health).
pub const UPSTREAM_DOWN: u32 = 1 << 5;
/// The computation produced a non-finite result.
pub const COMPUTE_FAILED: u32 = 1 << 6;
/// No model is loaded or the model failed on this input (infer).
pub const MODEL_FAILED: u32 = 1 << 7;
/// The source (hardware backend, replay file) reported a fault for this sample.
pub const SOURCE_FAULT: u32 = 1 << 8;
/// A sequence gap was seen on the input (samples lost before this one).
pub const SEQ_GAP: u32 = 1 << 9;

/// Reasons that make a sample unusable for a distance decision (everything but the
/// informational VELOCITIES_INVALID).
pub const BLOCKING: u32 = !VELOCITIES_INVALID;

const NAMES: [(u32, &str); 10] = [
    (JOINTS_NOT_FINITE, "joints_not_finite"),
    (JOINTS_OUT_OF_LIMITS, "joints_out_of_limits"),
    (BASE_INVALID, "base_invalid"),
    (VELOCITIES_INVALID, "velocities_invalid"),
    (INPUT_STALE, "input_stale"),
    (UPSTREAM_DOWN, "upstream_down"),
    (COMPUTE_FAILED, "compute_failed"),
    (MODEL_FAILED, "model_failed"),
    (SOURCE_FAULT, "source_fault"),
    (SEQ_GAP, "seq_gap"),
];

/// The names of the set bits, e.g. for logs: `["joints_not_finite", "input_stale"]`.
pub fn names(bits: u32) -> impl Iterator<Item = &'static str> {
    NAMES
        .iter()
        .filter(move |(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
}

/// The names of the set bits joined by '|', "none" for 0 (allocates: not for the sample path).
pub fn describe(bits: u32) -> String {
    let v: Vec<&str> = names(bits).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join("|")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_describe() {
        assert_eq!(describe(0), "none");
        assert_eq!(
            describe(JOINTS_NOT_FINITE | INPUT_STALE),
            "joints_not_finite|input_stale"
        );
        let all = NAMES.iter().fold(0, |a, (b, _)| a | b);
        assert_eq!(all.count_ones() as usize, NAMES.len());
        assert_eq!(BLOCKING & VELOCITIES_INVALID, 0);
        assert_ne!(BLOCKING & SEQ_GAP, 0);
    }
}
