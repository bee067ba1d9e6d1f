//! The samples the clearance pipeline exchanges through iceoryx2 shared memory.
//!
//! Every payload is `#[repr(C)]`, fixed-size and `ZeroCopySend`, and carries `seq` (assigned by
//! acquire from 1 and carried through every stage), `t_acquired_ns` (CLOCK_MONOTONIC at
//! acquisition) and [`Stamps`] (the publish time of every stage that touched it). Validity is
//! always explicit: a flag bitmask plus a [`reason`] bitmask saying why a sample is not valid;
//! zeros never mean "valid". Units: radians, metres, nanoseconds.

pub mod alarm;
pub mod alert;
pub mod arm_state;
pub mod clearance;
pub mod clock;
pub mod geometry;
pub mod health;
pub mod limits;
pub mod neural;
pub mod reason;
pub mod record;
pub mod services;
pub mod stamps;
pub mod topics;

pub use alarm::{AlarmAudio, AlarmPause, PauseSource};
pub use alert::{Alert, AlertState};
pub use arm_state::{ArmState, RigidTransform, SourceKind};
pub use clearance::{Clearance, ClosestPair};
pub use clock::monotonic_ns;
pub use geometry::{ArmGeometry, MODEL_POINTS};
pub use health::{Health, InputStatus, StageHealth, StageStatus, MAX_STAGES, STAGE_NAME_LEN};
pub use neural::{NeuralClearance, MODEL_NAME_LEN};
pub use record::{RecordStatus, RECORD_TOPICS};
pub use stamps::{Stage, Stamps};
pub use topics::{Payload, Topic};

/// Number of joints of one arm.
pub const JOINTS: usize = 7;
/// Number of arms.
pub const ARMS: usize = 2;

/// Copy `s` into a fixed, zero-padded byte field (truncated at `N` bytes on a char boundary).
pub fn fixed_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// The text of a fixed, zero-padded byte field written by [`fixed_str`].
pub fn str_of(bytes: &[u8]) -> &str {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    std::str::from_utf8(&bytes[..end]).unwrap_or("<invalid utf-8>")
}
