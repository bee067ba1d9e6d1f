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
    // Fixed base row: Rx(pi) flips the y and z axes (also in fk_velocity_kernel).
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
        [c0, c1, c2] = joint_rotation(i, [c0, c1, c2], s, c);
        points[i + 1] = p;
    }
    (points, [c0, c1, c2])
}

/// Frame i-1 to frame i: Rz(theta_i) about the current z axis, then the row's Rx(alpha).
#[inline(always)]
fn joint_rotation<R: Real>(i: usize, [c0, c1, c2]: [[R; 3]; 3], s: R, c: R) -> [[R; 3]; 3] {
    // Rz(theta)
    let n0 = add(scale(c0, c), scale(c1, s));
    let n1 = sub(scale(c1, c), scale(c0, s));
    if i < JOINTS - 1 {
        // Rx(pi/2): y' = z, z' = -y
        [n0, c2, neg(n1)]
    } else {
        // Rx(pi): y' = -y, z' = -z
        [n0, neg(n1), neg(c2)]
    }
}

/// The kinematics kernel with velocities: the model points, their velocities, the flange axes
/// and the flange's angular velocity, from the joint angles `q` and joint velocities `dq`
/// (rad/s), for a base that does not move.
///
/// The chain's own recursion, exact (no finite differences): joint i turns about the z axis of
/// frame i-1, so the angular velocity of frame i is `w_i = w_(i-1) + dq_i z_(i-1)`; the origin of
/// frame i is `p_i = p_(i-1) + d_i z_(i-1)` (Rz and Tz commute, so joint i does not move it), and
/// `z_(i-1)` turns with frame i-1, so `v_i = v_(i-1) + w_(i-1) x (d_i z_(i-1))`.
#[inline(always)]
#[allow(clippy::type_complexity)]
pub fn fk_velocity_kernel<R: Real>(
    q: &[R; JOINTS],
    dq: &[R; JOINTS],
    base_pos: [R; 3],
    base_axes: [[R; 3]; 3],
) -> ([[R; 3]; POINTS], [[R; 3]; POINTS], [[R; 3]; 3], [R; 3]) {
    let [c0, mut c1, mut c2] = base_axes;
    c1 = neg(c1);
    c2 = neg(c2);
    let mut axes = [c0, c1, c2];
    let zero = [R::splat(0.0); 3];
    let (mut p, mut v, mut w) = (base_pos, zero, zero);
    let mut points = [base_pos; POINTS];
    let mut velocities = [zero; POINTS];
    for i in 0..JOINTS {
        let (mut s, mut c) = q[i].sin_cos();
        if i > 0 {
            s = -s;
            c = -c;
        }
        let offset = scale(axes[2], R::splat(DH_D[i]));
        p = add(p, offset);
        v = add(v, cross(w, offset));
        // theta = q (+ pi): d theta / dt = dq.
        w = add(w, scale(axes[2], dq[i]));
        axes = joint_rotation(i, axes, s, c);
        points[i + 1] = p;
        velocities[i + 1] = v;
    }
    (points, velocities, axes, w)
}

/// Model points of one arm with their velocities, in robot 1's base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmMotion {
    /// p0 (base origin) .. p7 (flange origin), metres.
    pub points: [[f64; 3]; POINTS],
    /// Velocity of each point, m/s (p0 is the base: 0).
    pub velocities: [[f64; 3]; POINTS],
    /// The flange's x, y and z axes.
    pub flange_axes: [[f64; 3]; 3],
    /// The flange's angular velocity, rad/s.
    pub angular_velocity: [f64; 3],
}

impl ArmMotion {
    /// Position and velocity of a point `length` metres along the flange z axis (a tool tip).
    pub fn tool_tip(&self, length: f64) -> ([f64; 3], [f64; 3]) {
        let z = scale(self.flange_axes[2], length);
        (
            add(self.points[POINTS - 1], z),
            add(self.velocities[POINTS - 1], cross(self.angular_velocity, z)),
        )
    }
}

/// Forward kinematics with velocities of one arm whose (fixed) base sits at `base`.
pub fn forward_velocity(q: &[f64; JOINTS], dq: &[f64; JOINTS], base: &BasePose) -> ArmMotion {
    let (points, velocities, flange_axes, angular_velocity) =
        fk_velocity_kernel(q, dq, base.position, base.axes);
    ArmMotion {
        points,
        velocities,
        flange_axes,
        angular_velocity,
    }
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
#[inline(always)]
pub(crate) fn cross<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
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
    fn velocity_kernel_has_the_same_points_and_axes() {
        let q = [0.3, -1.1, 2.0, 0.7, -2.5, 1.2, 0.4];
        let base = BasePose::from_xyz_rpy(0.8, -0.1, 0.02, 0.1, -0.2, 2.5);
        let (points, axes) = fk_kernel(&q, base.position, base.axes);
        let m = forward_velocity(&q, &[0.0; 7], &base);
        assert_eq!(m.points, points);
        assert_eq!(m.flange_axes, axes);
        assert_eq!(m.velocities, [[0.0; 3]; POINTS]);
    }

    #[test]
    fn point_velocities_match_central_differences() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let h = 1e-6;
        for _ in 0..2000 {
            let q: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-3.2..3.2));
            let dq: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-1.4..1.4));
            let base = BasePose::from_xyz_rpy(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                0.0,
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-3.2..3.2),
            );
            let at = |t: f64| {
                let qt: [f64; 7] = std::array::from_fn(|j| q[j] + dq[j] * t);
                forward_velocity(&qt, &dq, &base)
            };
            let (m, plus, minus) = (at(0.0), at(h), at(-h));
            let tool = 0.3;
            for k in 0..=POINTS {
                let (v, p1, p0) = if k < POINTS {
                    (m.velocities[k], plus.points[k], minus.points[k])
                } else {
                    (
                        m.tool_tip(tool).1,
                        plus.tool_tip(tool).0,
                        minus.tool_tip(tool).0,
                    )
                };
                for c in 0..3 {
                    let fd = (p1[c] - p0[c]) / (2.0 * h);
                    assert!((fd - v[c]).abs() < 1e-7, "point {k}[{c}]: {} vs {fd}", v[c]);
                }
            }
            // The flange's angular velocity turns its axes: dz/dt = w x z.
            for a in 0..3 {
                let turn = cross(m.angular_velocity, m.flange_axes[a]);
                for (c, t) in turn.iter().enumerate() {
                    let fd = (plus.flange_axes[a][c] - minus.flange_axes[a][c]) / (2.0 * h);
                    assert!((fd - t).abs() < 1e-7);
                }
            }
        }
    }

    #[test]
    fn single_joint_velocities() {
        // Joint 1 alone turns the arm about the base's vertical axis: each point moves at
        // dq1 x its horizontal radius; q7 moves no model point (docs/gen3.md).
        let q = [0.0, 0.5, 0.0, 1.0, 0.0, 0.8, 0.0];
        let mut dq = [0.0; 7];
        dq[0] = 0.5;
        let m = forward_velocity(&q, &dq, &BasePose::IDENTITY);
        for k in 0..POINTS {
            let [x, y, _] = m.points[k];
            let speed = m.velocities[k].iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((speed - 0.5 * (x * x + y * y).sqrt()).abs() < 1e-12, "p{k}");
            assert!(m.velocities[k][2].abs() < 1e-12);
        }
        let mut dq = [0.0; 7];
        dq[6] = 1.0;
        let m = forward_velocity(&q, &dq, &BasePose::IDENTITY);
        assert_eq!(m.velocities, [[0.0; 3]; POINTS]);
        assert!(
            m.tool_tip(0.2).1.iter().all(|v| v.abs() < 1e-12),
            "the tool lies on the q7 axis"
        );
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
