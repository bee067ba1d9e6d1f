//! NDI optical tracker (docs/hardware.md): NDI Track CSV import and the Combined API over TCP.

pub mod capi;
pub mod csv;
pub mod sim;
pub mod tracked_base;

/// A tracked marker pose: rotation (unit quaternion, scalar first as NDI writes it) and
/// translation in millimetres, the tracker's units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerPose {
    /// Q0, Qx, Qy, Qz.
    pub q: [f64; 4],
    /// Tx, Ty, Tz, mm.
    pub t_mm: [f64; 3],
    /// RMS fit error, mm.
    pub error_mm: f64,
}

/// Why a tool has no pose in a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseProblem {
    /// Not seen (state Missing / Too Few Markers, BX status missing, BAD_FLOAT values).
    Missing,
    /// Seen but (partially) out of the measurement volume.
    OutOfVolume,
    /// Tool port disabled.
    Disabled,
}

/// One tool in one tracker frame.
pub type ToolPose = Result<MarkerPose, PoseProblem>;

/// NDI's BAD_FLOAT sentinel test: |x| > 1e20 (or not finite) is missing.
pub fn is_bad_float(x: f64) -> bool {
    !x.is_finite() || x.abs() > 1e20
}
