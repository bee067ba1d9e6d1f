//! NeuralClearance: the network's distance estimate (infer's output).

use crate::geometry::VALID;
use crate::stamps::Stamps;
use crate::MAX_PAIRS;
use iceoryx2::prelude::*;

pub const MODEL_NAME_LEN: usize = 32;

/// NeuralClearance: `extrapolated_m` is the model's finite output for the extrapolated
/// configuration of a sample with valid joint velocities.
pub const EXTRAPOLATED_VALID: u32 = 1 << 1;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::NeuralClearance")]
pub struct NeuralClearance {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Predicted axis-to-axis minimum distance, metres: the minimum over every pair.
    pub predicted_m: f64,
    /// Identity of the model file (FNV-1a 64 of its bytes), 0 = none.
    pub model_id: u64,
    /// Model name (file stem), zero-padded UTF-8.
    pub model_name: [u8; MODEL_NAME_LEN],
    /// [`VALID`] when `predicted_m` is the model's finite output for a valid ArmState.
    pub flags: u32,
    /// [`crate::reason`] bits.
    pub reason: u32,
    /// The network's estimate at the extrapolated configuration `q + q_dot x horizon_ms`
    /// (limited joints held at their limits; the horizon is `[alert] horizon_ms`, which infer
    /// and the alert read from that one place), metres: its own prediction of the axis distance
    /// `horizon_ms` ahead, the second opinion of the alert's predicted distance; meaningful
    /// only with [`EXTRAPOLATED_VALID`].
    pub extrapolated_m: f64,
    /// Where the horizon (ms, u32) was sent until the horizon had one home: zero now, kept so
    /// that the size and layout stay those of the recordings made before.
    pub _pad_end: [u8; 8],
    /// Pairs in `pair_predicted_m` / `pair_extrapolated_m` ([`crate::PAIRS`] order): 1 for
    /// two arms.
    pub pair_count: u8,
    pub _pad_pairs: [u8; 7],
    /// Every pair's estimate (each in its lower arm's frame: the model is two-arm), metres.
    pub pair_predicted_m: [f64; MAX_PAIRS],
    /// Every pair's estimate at the extrapolated configuration (with EXTRAPOLATED_VALID).
    pub pair_extrapolated_m: [f64; MAX_PAIRS],
}

impl NeuralClearance {
    pub fn invalid(seq: u64, t_acquired_ns: u64, stamps: Stamps, reason: u32) -> Self {
        NeuralClearance {
            seq,
            t_acquired_ns,
            stamps,
            predicted_m: f64::NAN,
            model_id: 0,
            model_name: [0; MODEL_NAME_LEN],
            flags: 0,
            reason,
            extrapolated_m: f64::NAN,
            _pad_end: [0; 8],
            pair_count: 0,
            _pad_pairs: [0; 7],
            pair_predicted_m: [f64::NAN; MAX_PAIRS],
            pair_extrapolated_m: [f64::NAN; MAX_PAIRS],
        }
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    /// The network's prediction at the horizon, `extrapolated_m`, when valid.
    pub fn extrapolated(&self) -> Option<f64> {
        (self.is_valid() && self.flags & EXTRAPOLATED_VALID != 0 && self.extrapolated_m.is_finite())
            .then_some(self.extrapolated_m)
    }

    pub fn model_name(&self) -> &str {
        crate::str_of(&self.model_name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The horizon's old place is padding; the two-arm fields keep their offsets, the pairs
    /// follow them.
    #[test]
    fn the_layout_is_unchanged() {
        assert_eq!(
            std::mem::size_of::<NeuralClearance>(),
            128 + 8 + 2 * 8 * MAX_PAIRS
        );
        assert_eq!(std::mem::align_of::<NeuralClearance>(), 8);
        assert_eq!(std::mem::offset_of!(NeuralClearance, _pad_end), 120);
    }
}
