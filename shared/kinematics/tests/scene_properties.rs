//! Property tests of the two-arm scene over random configurations.

use clearance_geometry::{closest_points, LinkRadii};
use clearance_kinematics::{forward, BasePose, Scene, Tool};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use proptest::prelude::*;
use std::f64::consts::PI;

fn angles() -> impl Strategy<Value = [f64; 7]> {
    proptest::array::uniform7(-PI..PI)
}

fn base() -> impl Strategy<Value = BasePose> {
    (0.4f64..1.2, -0.4f64..0.4, -0.05f64..0.05, -PI..PI)
        .prop_map(|(x, y, z, yaw)| BasePose::from_xyz_yaw(x, y, z, yaw))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Moving both arms by one rigid motion (robot 1's base included) leaves every distance unchanged.
    #[test]
    fn distance_is_invariant_under_a_rigid_motion_of_both_arms(
        q1 in angles(), q2 in angles(), b2 in base(),
        t in proptest::array::uniform3(-2.0f64..2.0), r in proptest::array::uniform3(-PI..PI),
    ) {
        let motion = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_euler_angles(r[0], r[1], r[2]));
        let scene = Scene::default();
        let here = scene.evaluate(&q1, &q2, &b2).distance;
        let a = forward(&q1, &BasePose::from_isometry(&motion));
        let b = forward(&q2, &BasePose::from_isometry(&(motion * b2.to_isometry())));
        let moved = clearance_geometry::arm_distance(
            &clearance_geometry::ArmChain::new(&a.points),
            &clearance_geometry::ArmChain::new(&b.points),
            &LinkRadii::GEN3,
            &LinkRadii::GEN3,
        );
        prop_assert!((moved.axis.distance - here.axis.distance).abs() < 1e-9);
        prop_assert!((moved.surface.distance - here.surface.distance).abs() < 1e-9);
    }

    /// Swapping the arms (robot 2 seen from its own base) gives the same distance.
    #[test]
    fn distance_is_symmetric_in_the_arms(q1 in angles(), q2 in angles(), b2 in base()) {
        let scene = Scene { radii: [LinkRadii::PAPER; 2], ..Scene::default() };
        let ab = scene.evaluate(&q1, &q2, &b2).distance;
        let inverse = BasePose::from_isometry(&b2.to_isometry().inverse());
        let ba = scene.evaluate(&q2, &q1, &inverse).distance;
        prop_assert!((ab.axis.distance - ba.axis.distance).abs() < 1e-9);
        prop_assert!((ab.surface.distance - ba.surface.distance).abs() < 1e-9);
    }

    /// The reported distance is the minimum over all 49 link pairs, and the reported pair attains it.
    #[test]
    fn reported_pair_attains_the_minimum(q1 in angles(), q2 in angles(), b2 in base()) {
        let r = Scene::default().evaluate(&q1, &q2, &b2);
        let (a, b) = (&r.arms[0].points, &r.arms[1].points);
        let mut min = f64::INFINITY;
        for i in 0..7 {
            for j in 0..7 {
                min = min.min(closest_points(&a[i], &a[i + 1], &b[j], &b[j + 1]).distance);
            }
        }
        let c = r.distance.axis;
        prop_assert!((c.distance - min).abs() < 1e-12);
        let (i, j) = (c.link_a as usize, c.link_b as usize);
        let pair = closest_points(&a[i - 1], &a[i], &b[j - 1], &b[j]).distance;
        prop_assert!((pair - min).abs() < 1e-12);
        // GEN3 arm radii lie in [0.054, 0.063] m: the surface distance sits that far inside the axis distance.
        let s = r.distance.surface.distance;
        prop_assert!(s <= c.distance - 2.0 * 0.054 + 1e-12 && s >= c.distance - 2.0 * 0.063 - 1e-12);
    }

    /// An instrument can only bring the arms closer.
    #[test]
    fn a_tool_never_increases_the_axis_distance(q1 in angles(), q2 in angles(), b2 in base(), len in 0.0f64..0.4) {
        let plain = Scene::default().axis_distance(&q1, &q2, &b2).distance;
        let tooled = Scene { tools: [Some(Tool { length: len }), Some(Tool { length: len })], ..Scene::default() }
            .axis_distance(&q1, &q2, &b2).distance;
        prop_assert!(tooled <= plain + 1e-12);
    }
}
