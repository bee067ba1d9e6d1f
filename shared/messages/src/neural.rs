//! NeuralClearance: the network's distance estimate (infer's output).

use crate::geometry::VALID;
use crate::stamps::Stamps;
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
    /// Predicted axis-to-axis minimum distance, metres.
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
    /// (limited joints held at their limits), metres: its own prediction of the axis distance
    /// `horizon_ms` ahead, the second opinion of the alert's predicted distance; meaningful
    /// only with [`EXTRAPOLATED_VALID`].
    pub extrapolated_m: f64,
    /// The horizon of `extrapolated_m` (ms); 0 = none computed.
    pub horizon_ms: u32,
    pub _pad_end: [u8; 4],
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
            horizon_ms: 0,
            _pad_end: [0; 4],
        }
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    /// The network's prediction at the horizon: `(extrapolated_m, horizon_ms)` when valid.
    pub fn extrapolated(&self) -> Option<(f64, u32)> {
        (self.is_valid()
            && self.flags & EXTRAPOLATED_VALID != 0
            && self.horizon_ms > 0
            && self.extrapolated_m.is_finite())
        .then_some((self.extrapolated_m, self.horizon_ms))
    }

    pub fn model_name(&self) -> &str {
        crate::str_of(&self.model_name)
    }
}
