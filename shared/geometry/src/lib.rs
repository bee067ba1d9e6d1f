//! Geometry of the arm model: exact minimum distances between line segments and between two
//! arms modelled as chains of segments (the seed paper's "linear Bezier" model), with optional
//! per-link capsule radii for a surface distance, and the exact rate of change of both minimum
//! distances from the velocities of the chains' points ([`rate`]).
//!
//! The numeric kernels are written once, generic over [`Real`], so that the same code runs on
//! one configuration (`f64`) and on a batch of configurations laid out across SIMD lanes
//! ([`Lanes`]), where the compiler vectorises every operation.

pub mod chain;
pub mod rate;
pub mod real;
pub mod segment;

pub use chain::{
    arm_distance, arm_distance_points, axis_distance, axis_distance_points, ArmChain, ArmDistance,
    Closest, LinkRadii, MAX_LINKS,
};
pub use rate::{
    arm_distance_rate_points, scan_pairs_rates, segment_distance_rate, ArmDistanceRate,
    PairRateScan, SegmentMotion, TIE_M,
};
pub use real::{Lanes, Real};
pub use segment::{closest_points, segment_distance_sq, SegmentClosest};
