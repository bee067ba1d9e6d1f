//! The pipeline's forward kinematics on its messages (ArmState -> ArmGeometry): every arm (two
//! to four) in arm 1's base frame with optional instrument tips, and the exact velocity of every point
//! from the joint velocities. The fk stage (services/fk) publishes it; tests and benches compute
//! the same geometry offline.

use crate::{forward, forward_velocity, BasePose, MAX_ARMS, POINTS};
use clearance_messages::arm_state::flags as state_flags;
use clearance_messages::geometry::{VALID, VELOCITIES_VALID};
use clearance_messages::{reason, ArmGeometry, ArmState, RigidTransform, MODEL_POINTS};

pub struct GeometryFk {
    tool_length_m: [f64; MAX_ARMS],
}

impl GeometryFk {
    /// `tool_length_m`: the instrument length of arms 1 and 2 along the flange z axis; 0 = none.
    pub fn new(tool_length_m: [f64; 2]) -> Self {
        let mut all = [0.0; MAX_ARMS];
        all[..2].copy_from_slice(&tool_length_m);
        GeometryFk { tool_length_m: all }
    }

    /// The instrument length of every arm (up to four; 0 = none).
    pub fn with_tools(tool_length_m: [f64; MAX_ARMS]) -> Self {
        GeometryFk { tool_length_m }
    }

    /// The geometry of any state: flags and reasons rechecked from the data (the publisher's are
    /// not trusted), invalid in, invalid out (its reasons carried).
    pub fn checked(&self, s: &ArmState) -> ArmGeometry {
        let s = &s.revalidated();
        if s.is_valid() {
            self.geometry(s)
        } else {
            let mut g = ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
            g.arm_count = s.arms() as u8;
            g.bad_arms = s.bad_arms;
            g.lagging_arms = s.lagging_arms;
            g
        }
    }

    /// The geometry of a valid state: every one of its `arm_count` arms.
    pub fn geometry(&self, s: &ArmState) -> ArmGeometry {
        let mut g = ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
        let n = s.arms();
        g.arm_count = n as u8;
        g.bad_arms = s.bad_arms;
        g.lagging_arms = s.lagging_arms;
        // What the points are computed from, for the distance stage's mesh clearance.
        g.joints = s.q;
        g.bases = s.bases;
        g.bases[0] = RigidTransform::IDENTITY;
        let bases: [BasePose; MAX_ARMS] = std::array::from_fn(|k| BasePose::from(g.bases[k]));
        for (arm, base) in bases.iter().enumerate().take(n) {
            let pose = forward(&s.joints_of(arm), base);
            for (dst, p) in g.points[arm].iter_mut().zip(&pose.points) {
                *dst = [p.x, p.y, p.z];
            }
            g.flange[arm] = RigidTransform::from(BasePose::from_isometry(&pose.flange));
            let length = self.tool_length_m[arm];
            if length > 0.0 {
                let z = g.flange[arm].axes[2];
                let p7 = g.points[arm][POINTS - 1];
                g.points[arm][POINTS] = std::array::from_fn(|i| p7[i] + z[i] * length);
                g.point_count[arm] = MODEL_POINTS as u8;
            } else {
                g.point_count[arm] = POINTS as u8;
            }
        }
        let finite = (0..n).all(|arm| g.chain(arm).iter().flatten().all(|v| v.is_finite()));
        if finite {
            g.flags = VALID;
            if s.flags & state_flags::VELOCITIES_VALID != 0 {
                self.add_velocities(s, &bases, &mut g);
            }
        } else {
            g.reason |= reason::COMPUTE_FAILED;
        }
        g
    }

    /// The velocity of every chain point (the tool tip included) from the joint velocities.
    fn add_velocities(&self, s: &ArmState, bases: &[BasePose; MAX_ARMS], g: &mut ArmGeometry) {
        let n = s.arms();
        for (arm, base) in bases.iter().enumerate().take(n) {
            let m = forward_velocity(&s.joints_of(arm), &s.velocities_of(arm), base);
            g.point_velocities[arm][..POINTS].copy_from_slice(&m.velocities);
            let length = self.tool_length_m[arm];
            if length > 0.0 {
                g.point_velocities[arm][POINTS] = m.tool_tip(length).1;
            }
        }
        let finite = (0..n).all(|arm| {
            g.chain_velocities(arm)
                .iter()
                .flatten()
                .all(|v| v.is_finite())
        });
        if finite {
            g.flags |= VELOCITIES_VALID;
        } else {
            g.point_velocities = [[[f64::NAN; 3]; MODEL_POINTS]; MAX_ARMS];
        }
    }
}
