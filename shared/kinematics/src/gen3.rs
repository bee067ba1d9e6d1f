//! Gen3 forward kinematics from the classic DH table (docs/gen3.md):
//! T_i = Rz(theta_i) Tz(d_i) Rx(alpha_i) (all a_i = 0), after a fixed base row Rx(pi).

use crate::base::BasePose;
use clearance_geometry::Real;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};

/// Joints per arm.
pub const JOINTS: usize = 7;
/// Model points per arm: the base origin and the origins of frames 1..7.
pub const POINTS: usize = 8;

/// d_i of DH rows 1..7 (metres).
pub const DH_D: [f64; JOINTS] = [-0.2848, -0.0118, -0.4208, -0.0128, -0.3143, 0.0, -0.1674];

/// Rows 1..6 have alpha = pi/2, row 7 (flange) alpha = pi; rows 2..7 add pi to the joint angle.
/// Both are folded into the kernel below instead of multiplying full matrices.
///
/// Returns the 8 model points and the flange axes (columns), in the frame of `base`.
#[inline(always)]
pub fn fk_kernel<R: Real>(
    q: &[R; JOINTS],
    base_pos: [R; 3],
    base_axes: [[R; 3]; 3],
) -> ([[R; 3]; POINTS], [[R; 3]; 3]) {
    let [mut c0, mut c1, mut c2] = base_axes;
    // Fixed base row: Rx(pi) flips the y and z axes.
    c1 = neg(c1);
    c2 = neg(c2);
    let mut p = base_pos;
    let mut points = [base_pos; POINTS];
    for i in 0..JOINTS {
        let (mut s, mut c) = q[i].sin_cos();
        if i > 0 {
            // theta = q + pi
            s = -s;
            c = -c;
        }
        p = add(p, scale(c2, R::splat(DH_D[i])));
        // Rz(theta)
        let n0 = add(scale(c0, c), scale(c1, s));
        let n1 = sub(scale(c1, c), scale(c0, s));
        c0 = n0;
        if i < JOINTS - 1 {
            // Rx(pi/2): y' = z, z' = -y
            let n2 = neg(n1);
            c1 = c2;
            c2 = n2;
        } else {
            // Rx(pi): y' = -y, z' = -z
            c1 = neg(n1);
            c2 = neg(c2);
        }
        points[i + 1] = p;
    }
    (points, [c0, c1, c2])
}

/// Model points and flange pose of one arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    /// p0 (base origin) .. p7 (flange origin), in robot 1's base frame.
    pub points: [Point3<f64>; POINTS],
    /// Flange frame in robot 1's base frame.
    pub flange: Isometry3<f64>,
}

/// Forward kinematics of one arm whose base sits at `base` in robot 1's frame.
/// Angles in radians, any 2 pi representation.
pub fn forward(q: &[f64; JOINTS], base: &BasePose) -> ArmPose {
    let (pts, axes) = fk_kernel(q, base.position, base.axes);
    let [x, y, z] = axes;
    let m = Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
    let p7 = pts[POINTS - 1];
    ArmPose {
        points: pts.map(|p| Point3::new(p[0], p[1], p[2])),
        flange: Isometry3::from_parts(
            Translation3::new(p7[0], p7[1], p7[2]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
        ),
    }
}

#[inline(always)]
pub(crate) fn add<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
fn sub<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub(crate) fn scale<R: Real>(a: [R; 3], k: R) -> [R; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
fn neg<R: Real>(a: [R; 3]) -> [R; 3] {
    [-a[0], -a[1], -a[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn zero_configuration_matches_gen3_reference() {
        let pose = forward(&[0.0; 7], &BasePose::IDENTITY);
        let z = [0.0, 0.2848, 0.2848, 0.7056, 0.7056, 1.0199, 1.0199, 1.1873];
        let y = [
            0.0, 0.0, -0.0118, -0.0118, -0.0246, -0.0246, -0.0246, -0.0246,
        ];
        for i in 0..POINTS {
            let p = pose.points[i];
            assert!(p.x.abs() < 1e-12, "p{i}.x = {}", p.x);
            assert!((p.y - y[i]).abs() < 1e-12, "p{i}.y = {}", p.y);
            assert!((p.z - z[i]).abs() < 1e-12, "p{i}.z = {}", p.z);
        }
        let f = pose.flange.translation.vector;
        assert!((f - Vector3::new(0.0, -0.0246, 1.1873)).norm() < 1e-12);
    }

    #[test]
    fn home_configuration_matches_gen3_reference() {
        let q = [0.0f64, 15.0, 180.0, 230.0, 0.0, 55.0, 90.0].map(f64::to_radians);
        let f = forward(&q, &BasePose::IDENTITY).flange.translation.vector;
        // docs/gen3.md quotes 0.1 mm precision.
        assert!(
            (f - Vector3::new(0.4566, 0.0010, 0.4338)).norm() < 1.5e-4,
            "{f:?}"
        );
    }

    #[test]
    fn angles_are_periodic() {
        let q = [0.3, -1.1, 2.0, 0.7, -2.5, 1.2, 0.4];
        let shifted = [
            0.3 + 2.0 * std::f64::consts::PI,
            -1.1,
            2.0 - 4.0 * std::f64::consts::PI,
            0.7,
            -2.5 + 2.0 * std::f64::consts::PI,
            1.2,
            0.4,
        ];
        let a = forward(&q, &BasePose::IDENTITY);
        let b = forward(&shifted, &BasePose::IDENTITY);
        for i in 0..POINTS {
            assert!((a.points[i] - b.points[i]).norm() < 1e-12);
        }
    }

    #[test]
    fn base_pose_moves_the_whole_arm_rigidly() {
        let q = [0.3, -1.1, 2.0, 0.7, -2.5, 1.2, 0.4];
        let base = BasePose::from_xyz_rpy(0.8, -0.1, 0.02, 0.1, -0.2, 2.5);
        let local = forward(&q, &BasePose::IDENTITY);
        let world = forward(&q, &base);
        let iso = base.to_isometry();
        for i in 0..POINTS {
            assert!((iso * local.points[i] - world.points[i]).norm() < 1e-12);
        }
        let expected = iso * local.flange;
        assert!((expected.translation.vector - world.flange.translation.vector).norm() < 1e-12);
        assert!(expected.rotation.angle_to(&world.flange.rotation) < 1e-9);
    }
}
