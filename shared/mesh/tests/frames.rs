//! The fixed URDF-to-DH transform of every body, tested against the xacro chain: carried by the
//! DH frames, each URDF link frame must land where Kinova's joint origins put it, for any joints.

use clearance_kinematics::JOINT_LIMITS;
use clearance_mesh::frames::{dh_frames, urdf_frames, urdf_origin, urdf_to_dh, BODIES};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn random_q(rng: &mut ChaCha8Rng) -> [f64; 7] {
    std::array::from_fn(|j| {
        let l = JOINT_LIMITS[j].unwrap_or(PI);
        rng.gen_range(-l..l)
    })
}

#[test]
fn urdf_to_dh_holds_along_the_xacro_chain_for_any_joints() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let to_dh = urdf_to_dh();
    let mut worst = [0.0f64; BODIES];
    for _ in 0..2000 {
        let q = random_q(&mut rng);
        let base = Isometry3::new(
            Vector3::new(rng.gen_range(0.4..1.2), rng.gen_range(-0.4..0.4), 0.0),
            Vector3::z() * rng.gen_range(-PI..PI),
        );
        let dh = dh_frames(&q, &base);
        let urdf = urdf_frames(&q, &base);
        for k in 0..BODIES {
            // A URDF link frame placed through the DH frame: DH_k(q) M_k must be URDF_k(q).
            let placed = dh[k] * to_dh[k];
            let offset = (placed.translation.vector - urdf[k].translation.vector).norm();
            let turn = placed.rotation.angle_to(&urdf[k].rotation);
            assert!(turn < 1e-9, "body {k} turns by {turn} rad");
            worst[k] = worst[k].max(offset);
        }
    }
    // gen3.md: the DH table rounds to 0.1 mm and leaves out the 0.175 mm wrist offsets.
    for (k, w) in worst.iter().enumerate() {
        assert!(
            *w < 1e-3,
            "body {k}: the DH placement is {w} m off the URDF chain"
        );
    }
    assert!(worst[0] < 1e-15, "{worst:?}");
    eprintln!(
        "DH placement vs the xacro chain, worst over 2000 configurations per body (mm): {:?}",
        worst.map(|w| (w * 1e4).round() / 10.0)
    );
}

#[test]
#[allow(clippy::approx_constant)] // the xacro's own rounded values are the point
fn the_xacro_literal_angles_round_to_the_exact_right_angles() {
    // gen3_macro.xacro as written: rpy 3.1416 / 1.5708 with tiny residues.
    let literal: [([f64; 3], [f64; 3]); 7] = [
        ([0.0, 0.0, 0.15643], [3.1416, 2.7629e-18, -4.9305e-36]),
        ([0.0, 0.005375, -0.12838], [1.5708, 2.1343e-17, -1.1102e-16]),
        (
            [0.0, -0.21038, -0.006375],
            [-1.5708, 1.2326e-32, -2.9122e-16],
        ),
        (
            [0.0, 0.006375, -0.21038],
            [1.5708, -6.6954e-17, -1.6653e-16],
        ),
        (
            [0.0, -0.20843, -0.006375],
            [-1.5708, 2.2204e-16, -6.373e-17],
        ),
        (
            [0.0, 0.00017505, -0.10593],
            [1.5708, 9.2076e-28, -8.2157e-15],
        ),
        (
            [0.0, -0.10593, -0.00017505],
            [-1.5708, -5.5511e-17, 9.6396e-17],
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for _ in 0..200 {
        let q = random_q(&mut rng);
        let exact = urdf_frames(&q, &Isometry3::identity());
        let mut t = Isometry3::identity();
        for (i, origin) in literal.iter().enumerate() {
            t = t
                * urdf_origin(*origin)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
            let d = (t.translation.vector - exact[i + 1].translation.vector).norm();
            assert!(d < 2e-5, "joint {}: {d} m", i + 1);
        }
    }
}
