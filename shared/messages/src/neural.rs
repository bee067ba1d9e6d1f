//! NeuralClearance: the network's distance estimate (infer's output).

use crate::geometry::VALID;
use crate::stamps::Stamps;
use iceoryx2::prelude::*;

pub const MODEL_NAME_LEN: usize = 32;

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
        }
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    pub fn model_name(&self) -> &str {
        crate::str_of(&self.model_name)
    }
}
