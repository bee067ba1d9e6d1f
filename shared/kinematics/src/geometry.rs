//! The pipeline's forward kinematics on its messages (ArmState -> ArmGeometry): both arms in
//! robot 1's base frame with optional instrument tips, and the exact velocity of every point
//! from the joint velocities. The fk stage (services/fk) publishes it; tests and benches compute
//! the same geometry offline.

use crate::{forward, forward_velocity, BasePose, POINTS};
use clearance_messages::arm_state::flags as state_flags;
use clearance_messages::geometry::{VALID, VELOCITIES_VALID};
use clearance_messages::{reason, ArmGeometry, ArmState, RigidTransform, MODEL_POINTS};

pub struct GeometryFk {
    tool_length_m: [f64; 2],
}

impl GeometryFk {
    /// `tool_length_m`: the instrument length per arm along the flange z axis; 0 = none.
    pub fn new(tool_length_m: [f64; 2]) -> Self {
        GeometryFk { tool_length_m }
    }

    /// The geometry of any state: flags and reasons rechecked from the data (the publisher's are
    /// not trusted), invalid in, invalid out (its reasons carried).
    pub fn checked(&self, s: &ArmState) -> ArmGeometry {
        let s = &s.revalidated();
        if s.is_valid() {
            self.geometry(s)
        } else {
            ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason)
        }
    }

    /// The geometry of a valid state.
    pub fn geometry(&self, s: &ArmState) -> ArmGeometry {
        let mut g = ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
        // What the points are computed from, for the distance stage's mesh clearance.
        g.joints = s.q;
        g.base2 = s.base2;
        let bases = [BasePose::IDENTITY, BasePose::from(s.base2)];
        let qs = [s.q1(), s.q2()];
        for arm in 0..2 {
            let pose = forward(&qs[arm], &bases[arm]);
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
        let finite = (0..2).all(|arm| g.chain(arm).iter().flatten().all(|v| v.is_finite()));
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
    fn add_velocities(&self, s: &ArmState, bases: &[BasePose; 2], g: &mut ArmGeometry) {
        let q = [s.q1(), s.q2()];
        let dq: [[f64; 7]; 2] = [
            s.dq[..7].try_into().expect("7 joints"),
            s.dq[7..].try_into().expect("7 joints"),
        ];
        for arm in 0..2 {
            let m = forward_velocity(&q[arm], &dq[arm], &bases[arm]);
            g.point_velocities[arm][..POINTS].copy_from_slice(&m.velocities);
            let length = self.tool_length_m[arm];
            if length > 0.0 {
                g.point_velocities[arm][POINTS] = m.tool_tip(length).1;
            }
        }
        let finite = (0..2).all(|arm| {
            g.chain_velocities(arm)
                .iter()
                .flatten()
                .all(|v| v.is_finite())
        });
        if finite {
            g.flags |= VELOCITIES_VALID;
        } else {
            g.point_velocities = [[[f64::NAN; 3]; MODEL_POINTS]; 2];
        }
    }
}
