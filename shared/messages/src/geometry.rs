//! ArmGeometry: the model points and flange poses of two to four arms (fk's output).

use crate::arm_state::RigidTransform;
use crate::stamps::Stamps;
use crate::{JOINTS, MAX_ARMS};
use iceoryx2::prelude::*;

/// p0 (base origin) .. p7 (flange origin), plus the tool tip when the arm holds a tool.
pub const MODEL_POINTS: usize = 9;

/// ArmGeometry / Clearance / NeuralClearance validity flag.
pub const VALID: u32 = 1 << 0;
/// ArmGeometry: `point_velocities` are the exact velocities of the points, from valid joint
/// velocities (without it they are NaN and no distance rate can be computed).
pub const VELOCITIES_VALID: u32 = 1 << 1;

/// Every arm in arm 1's base frame (the world).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::ArmGeometry")]
pub struct ArmGeometry {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Per arm: p0..p7 then the tool tip (index 8, only when `point_count` is 9), metres.
    pub points: [[[f64; 3]; MODEL_POINTS]; MAX_ARMS],
    /// Flange frame of each arm in arm 1's base frame.
    pub flange: [RigidTransform; MAX_ARMS],
    /// Points used per arm: 8 without a tool, 9 with one (0 beyond `arm_count`).
    pub point_count: [u8; MAX_ARMS],
    /// Arms carried, 2 to [`MAX_ARMS`] (the ArmState's).
    pub arm_count: u8,
    /// The ArmState's `bad_arms` (bit k: arm k + 1 invalid or lost).
    pub bad_arms: u8,
    /// The ArmState's `lagging_arms`.
    pub lagging_arms: u8,
    pub _pad: [u8; 1],
    /// [`VALID`] when the points are the FK of a valid ArmState.
    pub flags: u32,
    /// [`crate::reason`] bits, carried from the ArmState plus fk's own.
    pub reason: u32,
    /// Velocity of each point in `points` (m/s, arm 1's frame; the bases do not move), from
    /// the joint velocities through the kinematic chain; meaningful only with
    /// [`VELOCITIES_VALID`].
    pub point_velocities: [[[f64; 3]; MODEL_POINTS]; MAX_ARMS],
    /// The joint angles the points were computed from (the ArmState's order), rad: the mesh
    /// clearance places each link's body frame from them (docs/geometry.md).
    pub joints: [f64; MAX_ARMS * JOINTS],
    /// Every arm's base in arm 1's frame, as the points used it (`bases[0]` the identity).
    pub bases: [RigidTransform; MAX_ARMS],
}

impl ArmGeometry {
    /// An invalid two-arm placeholder for `seq` with `reason` (points NaN).
    pub fn invalid(seq: u64, t_acquired_ns: u64, stamps: Stamps, reason: u32) -> Self {
        ArmGeometry {
            seq,
            t_acquired_ns,
            stamps,
            points: [[[f64::NAN; 3]; MODEL_POINTS]; MAX_ARMS],
            flange: [RigidTransform::IDENTITY; MAX_ARMS],
            point_count: [0; MAX_ARMS],
            arm_count: 2,
            bad_arms: 0,
            lagging_arms: 0,
            _pad: [0; 1],
            flags: 0,
            reason,
            point_velocities: [[[f64::NAN; 3]; MODEL_POINTS]; MAX_ARMS],
            joints: [f64::NAN; MAX_ARMS * JOINTS],
            bases: [RigidTransform::IDENTITY; MAX_ARMS],
        }
    }

    /// Arms carried: `arm_count` within 2..=[`MAX_ARMS`].
    pub fn arms(&self) -> usize {
        (self.arm_count as usize).clamp(2, MAX_ARMS)
    }

    /// Joint angles of arm `arm` (0-based) the points were computed from.
    pub fn joints_of(&self, arm: usize) -> [f64; JOINTS] {
        self.joints[arm * JOINTS..(arm + 1) * JOINTS]
            .try_into()
            .expect("7 joints")
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    /// Point velocities are there: VELOCITIES_VALID on valid geometry.
    pub fn has_velocities(&self) -> bool {
        self.is_valid() && self.flags & VELOCITIES_VALID != 0
    }

    /// The velocities of the chain points of `arm` (0-based).
    pub fn chain_velocities(&self, arm: usize) -> &[[f64; 3]] {
        let n = (self.point_count[arm] as usize).min(MODEL_POINTS);
        &self.point_velocities[arm][..n]
    }

    /// The points of `arm` (0-based) that form its chain.
    pub fn chain(&self, arm: usize) -> &[[f64; 3]] {
        let n = (self.point_count[arm] as usize).min(MODEL_POINTS);
        &self.points[arm][..n]
    }
}
