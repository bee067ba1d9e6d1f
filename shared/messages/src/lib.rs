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
pub use arm_state::{ArmState, RigidTransform, SourceKind, SourceTimes};
pub use clearance::{Clearance, ClosestPair, PairClearance};
pub use clock::monotonic_ns;
pub use geometry::{ArmGeometry, MODEL_POINTS};
pub use health::{Health, InputStatus, StageHealth, StageStatus, MAX_STAGES, STAGE_NAME_LEN};
pub use neural::{NeuralClearance, MODEL_NAME_LEN};
pub use record::{RecordStatus, RECORD_TOPICS};
pub use stamps::{Stage, Stamps};
pub use topics::{Payload, Topic};

/// Number of joints of one arm.
pub const JOINTS: usize = 7;
/// Most arms a message carries (two to four Gen3 arms on independent carts); every message is
/// sized for them with a count, so nothing on the path allocates.
pub const MAX_ARMS: usize = 4;
/// Pairs of [`MAX_ARMS`] arms.
pub const MAX_PAIRS: usize = MAX_ARMS * (MAX_ARMS - 1) / 2;

/// The arm pairs `(i, j)`, `i < j`, 0-based, ordered by `j` then `i`: the pairs of the first
/// `n` arms are the first `pair_count(n)` entries whatever `n` is, so one table serves every
/// arm count (and pair 0 is always arms 1 and 2, the two-arm scene). Every per-pair array of
/// the messages is in this order.
pub const PAIRS: [(usize, usize); MAX_PAIRS] = [(0, 1), (0, 2), (1, 2), (0, 3), (1, 3), (2, 3)];

/// Number of pairs of `arms` arms.
pub const fn pair_count(arms: usize) -> usize {
    arms * arms.saturating_sub(1) / 2
}

/// Index into [`PAIRS`] of arms `i < j` (0-based).
pub const fn pair_index(i: usize, j: usize) -> usize {
    assert!(
        i < j && j < MAX_ARMS,
        "a pair is two distinct arms, the lower first"
    );
    j * (j - 1) / 2 + i
}

/// The 1-based arm numbers of `bits` (bit k = arm k + 1), e.g. for "arm 3 invalid".
pub fn arms_of(bits: u8) -> impl Iterator<Item = usize> {
    (0..MAX_ARMS)
        .filter(move |k| bits & (1 << k) != 0)
        .map(|k| k + 1)
}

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
