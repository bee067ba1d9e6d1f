//! Independent cross-check of the DH forward kinematics against the URDF chain of the Gen3
//! (ros_kortex gen3_macro.xacro, docs/gen3.md): origin xyz + rpy per joint, rotation about local z.

use clearance_kinematics::{forward, BasePose, JOINT_LIMITS};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

const URDF_JOINTS: [([f64; 3], [f64; 3]); 7] = [
    ([0.0, 0.0, 0.15643], [PI, 0.0, 0.0]),
    ([0.0, 0.005375, -0.12838], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.21038, -0.006375], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.006375, -0.21038], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.20843, -0.006375], [-FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.00017505, -0.10593], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, -0.10593, -0.00017505], [-FRAC_PI_2, 0.0, 0.0]),
];
const END_EFFECTOR: ([f64; 3], [f64; 3]) = ([0.0, 0.0, -0.061525], [PI, 0.0, 0.0]);

fn origin((xyz, rpy): ([f64; 3], [f64; 3])) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

fn urdf_flange(q: &[f64; 7]) -> Isometry3<f64> {
    let mut t = Isometry3::identity();
    for (joint, &angle) in URDF_JOINTS.iter().zip(q) {
        t = t * origin(*joint) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    }
    t * origin(END_EFFECTOR)
}

fn random_q(rng: &mut ChaCha8Rng) -> [f64; 7] {
    std::array::from_fn(|j| match JOINT_LIMITS[j] {
        Some(limit) => rng.gen_range(-limit..limit),
        None => rng.gen_range(-PI..PI),
    })
}

#[test]
fn dh_flange_agrees_with_urdf_chain() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut worst_position: f64 = 0.0;
    let mut worst_angle: f64 = 0.0;
    for _ in 0..2000 {
        let q = random_q(&mut rng);
        let dh = forward(&q, &BasePose::IDENTITY).flange;
        let urdf = urdf_flange(&q);
        worst_position =
            worst_position.max((dh.translation.vector - urdf.translation.vector).norm());
        worst_angle = worst_angle.max(dh.rotation.angle_to(&urdf.rotation));
    }
    // docs/gen3.md: the DH table leaves out 0.175 mm wrist offsets and rounds to 0.1 mm (0.48 mm seen).
    assert!(
        worst_position < 1e-3,
        "worst flange position difference {worst_position} m"
    );
    assert!(
        worst_angle < 1e-9,
        "worst flange orientation difference {worst_angle} rad"
    );
}

#[test]
fn urdf_chain_reproduces_reference_poses() {
    // Guards the reference implementation itself against the docs/gen3.md values.
    let zero = urdf_flange(&[0.0; 7]).translation.vector;
    assert!(
        (zero - Vector3::new(0.0, -0.0246, 1.1873)).norm() < 1e-3,
        "{zero:?}"
    );
    let home = [0.0f64, 15.0, 180.0, 230.0, 0.0, 55.0, 90.0].map(f64::to_radians);
    let home = urdf_flange(&home).translation.vector;
    assert!(
        (home - Vector3::new(0.4566, 0.0010, 0.4338)).norm() < 1e-3,
        "{home:?}"
    );
}
