//! ArmGeometry: the model points and flange poses of both arms (fk's output).

use crate::arm_state::RigidTransform;
use crate::stamps::Stamps;
use iceoryx2::prelude::*;

/// p0 (base origin) .. p7 (flange origin), plus the tool tip when the arm holds a tool.
pub const MODEL_POINTS: usize = 9;

/// ArmGeometry / Clearance / NeuralClearance validity flag.
pub const VALID: u32 = 1 << 0;
/// ArmGeometry: `point_velocities` are the exact velocities of the points, from valid joint
/// velocities (without it they are NaN and no distance rate can be computed).
pub const VELOCITIES_VALID: u32 = 1 << 1;

/// Both arms in robot 1's base frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::ArmGeometry")]
pub struct ArmGeometry {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Per arm: p0..p7 then the tool tip (index 8, only when `point_count` is 9), metres.
    pub points: [[[f64; 3]; MODEL_POINTS]; 2],
    /// Flange frame of each arm in robot 1's base frame.
    pub flange: [RigidTransform; 2],
    /// Points used per arm: 8 without a tool, 9 with one.
    pub point_count: [u8; 2],
    pub _pad: [u8; 2],
    /// [`VALID`] when the points are the FK of a valid ArmState.
    pub flags: u32,
    /// [`crate::reason`] bits, carried from the ArmState plus fk's own.
    pub reason: u32,
    pub _pad2: u32,
    /// Velocity of each point in `points` (m/s, robot 1's frame; the bases do not move), from
    /// the joint velocities through the kinematic chain; meaningful only with
    /// [`VELOCITIES_VALID`].
    pub point_velocities: [[[f64; 3]; MODEL_POINTS]; 2],
    /// The joint angles the points were computed from (robot 1's q1..q7, then robot 2's), rad:
    /// the mesh clearance places each link's body frame from them (docs/geometry.md).
    pub joints: [f64; 14],
    /// Robot 2's base in robot 1's frame, as the points used it.
    pub base2: RigidTransform,
}

impl ArmGeometry {
    /// An invalid placeholder for `seq` with `reason` (points NaN).
    pub fn invalid(seq: u64, t_acquired_ns: u64, stamps: Stamps, reason: u32) -> Self {
        ArmGeometry {
            seq,
            t_acquired_ns,
            stamps,
            points: [[[f64::NAN; 3]; MODEL_POINTS]; 2],
            flange: [RigidTransform::IDENTITY; 2],
            point_count: [0; 2],
            _pad: [0; 2],
            flags: 0,
            reason,
            _pad2: 0,
            point_velocities: [[[f64::NAN; 3]; MODEL_POINTS]; 2],
            joints: [f64::NAN; 14],
            base2: RigidTransform::IDENTITY,
        }
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    /// Point velocities are there: VELOCITIES_VALID on valid geometry.
    pub fn has_velocities(&self) -> bool {
        self.is_valid() && self.flags & VELOCITIES_VALID != 0
    }

    /// The velocities of the chain points of `arm` (0 or 1).
    pub fn chain_velocities(&self, arm: usize) -> &[[f64; 3]] {
        let n = (self.point_count[arm] as usize).min(MODEL_POINTS);
        &self.point_velocities[arm][..n]
    }

    /// The points of `arm` (0 or 1) that form its chain.
    pub fn chain(&self, arm: usize) -> &[[f64; 3]] {
        let n = (self.point_count[arm] as usize).min(MODEL_POINTS);
        &self.points[arm][..n]
    }
}
