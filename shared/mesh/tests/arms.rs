//! The mesh clearance of two to four arms against the two-arm function, pair by pair: two arms
//! bit for bit the two-arm scene, every pair of N the two-arm computation of its two arms (in
//! the world frame exactly; seen from its lower arm to GJK's tolerance), the minimum over all
//! pairs, and the culled minimum-only path equal to the full one.

use clearance_geometry::LinkRadii;
use clearance_kinematics::{
    pair_count, ArmsConfig, ArmsError, ArmsScene, BasePose, Tool, JOINT_LIMITS, MAX_ARMS, PAIRS,
};
use clearance_mesh::frames::dh_frames;
use clearance_mesh::{
    ArmShapes, ArmsMeshError, ArmsMeshScene, Bracelet, MeshClearance, MeshScene, PairMesh,
    ToolShape,
};
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

fn joints(rng: &mut ChaCha8Rng) -> [f64; 7] {
    std::array::from_fn(|j| {
        let l = JOINT_LIMITS[j].unwrap_or(PI);
        rng.gen_range(-l..l)
    })
}

/// The uniform protocol's base of arm 2 (docs/gen3.md), turned about arm 1's base by 0, +90 or
/// -90 degrees for arms 2, 3 and 4: carts around one table, every pair within reach sometimes.
fn base(rng: &mut ChaCha8Rng, arm: usize) -> BasePose {
    let turn = [0.0, 0.0, FRAC_PI_2, -FRAC_PI_2][arm];
    let (x, y) = (rng.gen_range(0.4..1.2), rng.gen_range(-0.4..0.4));
    let (s, c) = f64::sin_cos(turn);
    BasePose::from_xyz_yaw(
        c * x - s * y,
        s * x + c * y,
        rng.gen_range(-0.05..0.05),
        rng.gen_range(-PI..PI),
    )
}

fn config(rng: &mut ChaCha8Rng, count: usize) -> ArmsConfig {
    let mut c = ArmsConfig::new(count).unwrap();
    for k in 0..count {
        c.set_joints(k, &joints(rng));
        if k > 0 {
            c.set_base(k, &base(rng, k));
        }
    }
    c
}

/// Arms with and without instruments, both bracelets.
fn mixed() -> ArmsMeshScene {
    let kin = ArmsScene {
        tools: [
            None,
            Some(Tool { length: 0.25 }),
            Some(Tool { length: 0.1 }),
            None,
        ],
        radii: [LinkRadii::GEN3; MAX_ARMS],
    };
    ArmsMeshScene::from_scene(
        &kin,
        [
            Bracelet::Vision,
            Bracelet::NoVision,
            Bracelet::Vision,
            Bracelet::NoVision,
        ],
    )
}

fn computed(p: &PairMesh) -> &MeshClearance {
    p.computed().expect("the full path computes every pair")
}

#[test]
fn two_arms_are_bit_identical_to_the_two_arm_scene() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let tool = Some(ToolShape {
        length: 0.2,
        radius: 0.005,
    });
    for two in [
        MeshScene::default(),
        MeshScene {
            arms: [
                ArmShapes::new(Bracelet::NoVision, tool),
                ArmShapes::new(Bracelet::Vision, None),
            ],
        },
    ] {
        let arms = ArmsMeshScene::from_two(&two);
        let mut overlapping = 0;
        for _ in 0..2000 {
            let c = config(&mut rng, 2);
            let want = two.clearance(c.joints(0), c.joints(1), c.base(1));
            overlapping += usize::from(want.distance < 0.0);
            for got in [arms.clearance(&c).unwrap(), arms.min_clearance(&c).unwrap()] {
                // exact_queries included: the same scan, query for query.
                assert_eq!(got.pairs[0], PairMesh::Computed(want));
                assert_eq!(got.min(), (0, 1, &want));
                assert_eq!(got.pair_count(), 1);
            }
        }
        assert!(overlapping > 10, "{overlapping} overlapping");
    }
}

#[test]
fn every_pair_is_the_two_arm_computation_of_its_arms_and_the_minimum_is_over_all() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let scene = mixed();
    let mut bodies_differ = 0;
    for n in 3..=MAX_ARMS {
        let mut closest_seen = [false; 6];
        for _ in 0..600 {
            let c = config(&mut rng, n);
            let r = scene.clearance(&c).unwrap();
            assert_eq!(r.count(), n);
            let frames = ArmsMeshScene::frames(&c);
            let mut min = f64::INFINITY;
            for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
                let two = scene.pair_scene(i, j);
                let got = computed(&r.pairs[p]);
                assert_eq!(r.pair(i, j), &r.pairs[p]);
                // In the world frame: the two-arm function itself, bit for bit.
                assert_eq!(*got, two.clearance_in_frames(&frames[i], &frames[j]));
                // Seen from arm i: the same distance to GJK's tolerance (the frames differ
                // by rounding), the witnesses there carried back into the world.
                let local = two.clearance(c.joints(i), c.joints(j), &c.relative_base(i, j));
                assert!(
                    (got.distance - local.distance).abs() < 2e-6,
                    "pair {i}-{j}: {} vs {}",
                    got.distance,
                    local.distance
                );
                if (got.body_a, got.body_b) == (local.body_a, local.body_b) {
                    let to_world = c.base(i).to_isometry();
                    if got.distance > 1e-3 {
                        assert!((to_world * local.witness_a - got.witness_a).norm() < 1e-3);
                        assert!((to_world * local.witness_b - got.witness_b).norm() < 1e-3);
                    }
                } else {
                    bodies_differ += 1;
                }
                // Arm i's witness on arm i: within its placed bodies' reach.
                let (fi, wa) = (&frames[i], got.witness_a);
                assert!(fi
                    .iter()
                    .any(|f| (f.translation.vector - wa.coords).norm() < 0.3));
                min = min.min(got.distance);
            }
            assert_eq!(r.min.distance, min);
            assert_eq!(r.pairs[r.closest], PairMesh::Computed(r.min));
            let (i, j, m) = r.min();
            assert_eq!((i, j), PAIRS[r.closest]);
            assert_eq!(m, &r.min);
            closest_seen[r.closest] = true;
            assert!(r.pairs[pair_count(n)..]
                .iter()
                .all(|p| computed(p).distance == f64::INFINITY));
        }
        assert!(
            closest_seen[..pair_count(n)].iter().all(|s| *s),
            "{n} arms: every pair is the closest sometimes: {closest_seen:?}"
        );
    }
    // Rounding may pick another of two bodies at one distance, but rarely.
    assert!(bodies_differ < 20, "{bodies_differ}");
}

#[test]
fn the_culled_minimum_is_the_full_minimum() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for scene in [ArmsMeshScene::from_two(&MeshScene::default()), mixed()] {
        for n in 2..=MAX_ARMS {
            let (mut culled, mut total, mut overlapping) = (0, 0, 0);
            for k in 0..3000 {
                let c = config(&mut rng, n);
                let full = scene.clearance(&c).unwrap();
                let fast = scene.min_clearance(&c).unwrap();
                let q = fast.min.exact_queries;
                assert_eq!(
                    (fast.closest, fast.min),
                    (full.closest, full.min.with_queries(q)),
                    "{n} arms, configuration {k}"
                );
                overlapping += usize::from(full.min.distance < 0.0);
                for p in 0..pair_count(n) {
                    let exact = computed(&full.pairs[p]);
                    total += 1;
                    match fast.pairs[p] {
                        PairMesh::Computed(m) => {
                            assert_eq!(m, exact.with_queries(m.exact_queries))
                        }
                        PairMesh::Culled { lower_bound } => {
                            culled += 1;
                            assert!(p != fast.closest);
                            // A true bound, and not below the minimum (else it would have been
                            // scanned).
                            assert!(lower_bound <= exact.distance, "{lower_bound} {exact:?}");
                            assert!(lower_bound >= fast.min.distance);
                        }
                    }
                }
            }
            assert!(overlapping > 0, "{n} arms: overlaps happen");
            if n == 2 {
                assert_eq!(culled, 0, "one pair is never culled");
            } else {
                // Most pairs of carts around a table are far apart.
                assert!(
                    2 * culled > total,
                    "{n} arms: {culled} of {total} pairs culled"
                );
            }
        }
    }
}

#[test]
fn an_arm_that_is_not_finite_or_a_wrong_count_is_an_error() {
    let scene = mixed();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut c = config(&mut rng, 4);
    let mut q = *c.joints(2);
    q[4] = f64::NAN;
    c.set_joints(2, &q);
    let err = scene.clearance(&c).unwrap_err();
    assert_eq!(err, ArmsMeshError::NotFinite { arm: 2 });
    assert_eq!(err.to_string(), "the body frames of arm 3 are not finite");
    assert_eq!(scene.min_clearance(&c).unwrap_err(), err);
    let mut c = config(&mut rng, 3);
    c.set_base(1, &BasePose::from_xyz_yaw(f64::INFINITY, 0.0, 0.0, 0.0));
    assert_eq!(
        scene.min_clearance(&c).unwrap_err(),
        ArmsMeshError::NotFinite { arm: 1 }
    );
    let one = [dh_frames(&[0.0; 7], &Isometry3::identity())];
    assert_eq!(
        scene.clearance_in_frames(&one).unwrap_err(),
        ArmsMeshError::Count(ArmsError::Count(1))
    );
    let five = [one[0]; 5];
    assert_eq!(
        scene.min_clearance_in_frames(&five).unwrap_err(),
        ArmsMeshError::Count(ArmsError::Count(5))
    );
}
