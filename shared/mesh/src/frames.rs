//! Body frames of the Gen3: the DH frames of gen3.md that carry the meshes at run time, the URDF
//! chain of Kinova's xacro that the meshes are drawn in, and the fixed transform between them.
//!
//! Body `k` is the part that joint `k` moves (0 = base, 1 = shoulder, ..., 7 = bracelet); it is
//! rigid in DH frame `k` (the frame after DH row `k`) and in URDF link frame `k`.

use clearance_kinematics::gen3::DH_D;
use clearance_kinematics::JOINTS;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Bodies per arm: the base and the seven moving links.
pub const BODIES: usize = JOINTS + 1;

/// Frame of every body in the frame of `base`.
pub type BodyFrames = [Isometry3<f64>; BODIES];

/// DH frames of the bodies (gen3.md): body 0 is the arm's base frame itself, body `k` the frame
/// after DH row `k`, T_k = Rx(pi) prod_i Rz(theta_i) Tz(d_i) Rx(alpha_i).
pub fn dh_frames(q: &[f64; JOINTS], base: &Isometry3<f64>) -> BodyFrames {
    let mut frames = [*base; BODIES];
    let rx_pi = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0));
    let rx_half_pi = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
    let mut rotation = base.rotation * rx_pi;
    let mut position = base.translation.vector;
    for i in 0..JOINTS {
        let theta = if i == 0 { q[i] } else { q[i] + PI };
        position += rotation * Vector3::new(0.0, 0.0, DH_D[i]);
        let alpha = if i == JOINTS - 1 { rx_pi } else { rx_half_pi };
        rotation = rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta) * alpha;
        frames[i + 1] = Isometry3::from_parts(Translation3::from(position), rotation);
    }
    frames
}

/// `<origin xyz rpy>` of joints 1..7 in gen3_macro.xacro (ros2_kortex, BSD-3); the xacro writes
/// pi/2 and pi rounded to 1.5708 and 3.1416 with 1e-16 residues in the other angles, read here as
/// the exact right angles they stand for.
pub const URDF_JOINT_ORIGINS: [([f64; 3], [f64; 3]); JOINTS] = [
    ([0.0, 0.0, 0.15643], [PI, 0.0, 0.0]),
    ([0.0, 0.005375, -0.12838], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.21038, -0.006375], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.006375, -0.21038], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.20843, -0.006375], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.00017505, -0.10593], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.10593, -0.00017505], [-FRAC_PI_2, 0.0, 0.0]),
];

/// A URDF `<origin>`: translation, then R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn urdf_origin((xyz, rpy): ([f64; 3], [f64; 3])) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// URDF link frames of the bodies: base_link at `base`, then joint origin and a rotation about
/// the local z axis per joint.
pub fn urdf_frames(q: &[f64; JOINTS], base: &Isometry3<f64>) -> BodyFrames {
    let mut frames = [*base; BODIES];
    for i in 0..JOINTS {
        frames[i + 1] = frames[i]
            * urdf_origin(URDF_JOINT_ORIGINS[i])
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
    }
    frames
}

/// The fixed transform from URDF link frame `k` to DH frame `k` (a point's URDF coordinates to
/// its DH coordinates), taken at the zero configuration: DH_k(0)^-1 URDF_k(0). The two chains
/// rotate about the same joint axes, so it holds for every configuration up to the DH table's
/// rounding (tested against the xacro chain).
pub fn urdf_to_dh() -> BodyFrames {
    let dh = dh_frames(&[0.0; JOINTS], &Isometry3::identity());
    let urdf = urdf_frames(&[0.0; JOINTS], &Isometry3::identity());
    std::array::from_fn(|k| dh[k].inverse() * urdf[k])
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::{forward, BasePose};

    #[test]
    fn dh_frames_agree_with_the_kinematics_crate() {
        let q = [0.3, -1.1, 2.0, 0.7, -2.5, 1.2, 0.4];
        let base = BasePose::from_xyz_rpy(0.8, -0.1, 0.02, 0.1, -0.2, 2.5);
        let pose = forward(&q, &base);
        let frames = dh_frames(&q, &base.to_isometry());
        for (k, frame) in frames.iter().enumerate() {
            let origin = frame.translation.vector;
            assert!((origin - pose.points[k].coords).norm() < 1e-12, "body {k}");
        }
        assert!(frames[7].rotation.angle_to(&pose.flange.rotation) < 1e-9);
    }
}
