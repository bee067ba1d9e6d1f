//! Two to four arms on independent carts: arm 1's base is the world frame, every other arm's base
//! a pose in it. Forward kinematics of every arm and, for every pair of arms, the two-arm
//! computation of [`Scene`] (axis and capsule surface distance, closest links, witness points)
//! in the world frame, with the minimum over the pairs. Everything is sized for [`MAX_ARMS`] in
//! fixed arrays: no allocation, so that the pipeline's fixed-size messages can carry it.

use crate::base::BasePose;
use crate::gen3::{forward, ArmPose, JOINTS, POINTS};
use crate::scene::{Scene, Tool};
use clearance_geometry::{
    arm_distance, arm_distance_rate_points, ArmChain, ArmDistance, ArmDistanceRate, Closest,
    LinkRadii,
};
use nalgebra::{Isometry3, Point3};
use thiserror::Error;

/// The arm count and pair table are the messages' (one definition: the pipeline's fixed-size
/// messages carry these arrays).
pub use clearance_messages::{pair_count, pair_index, MAX_ARMS, MAX_PAIRS, PAIRS};

#[derive(Debug, Error, Clone, Copy, PartialEq, Eq)]
pub enum ArmsError {
    #[error("{0} arms: a scene holds 2 to {MAX_ARMS} arms")]
    Count(usize),
}

/// One configuration of 2 to [`MAX_ARMS`] arms: the joint angles of every arm (rad) and every
/// arm's base pose in the world frame, which is arm 1's base (its pose is the identity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmsConfig {
    count: usize,
    joints: [[f64; JOINTS]; MAX_ARMS],
    bases: [BasePose; MAX_ARMS],
}

impl ArmsConfig {
    /// `count` arms, every joint at 0, every base at the world origin (set them after).
    pub fn new(count: usize) -> Result<Self, ArmsError> {
        if !(2..=MAX_ARMS).contains(&count) {
            return Err(ArmsError::Count(count));
        }
        Ok(ArmsConfig {
            count,
            joints: [[0.0; JOINTS]; MAX_ARMS],
            bases: [BasePose::IDENTITY; MAX_ARMS],
        })
    }

    /// The two-arm configuration of [`Scene::evaluate`]'s arguments.
    pub fn two(q1: &[f64; JOINTS], q2: &[f64; JOINTS], base2: &BasePose) -> Self {
        let mut c = ArmsConfig::new(2).expect("two arms");
        c.joints[0] = *q1;
        c.joints[1] = *q2;
        c.bases[1] = *base2;
        c
    }

    pub fn count(&self) -> usize {
        self.count
    }

    /// Joint angles of arm `arm` (0-based).
    pub fn joints(&self, arm: usize) -> &[f64; JOINTS] {
        assert!(arm < self.count, "arm {arm} of {}", self.count);
        &self.joints[arm]
    }

    pub fn set_joints(&mut self, arm: usize, q: &[f64; JOINTS]) {
        assert!(arm < self.count, "arm {arm} of {}", self.count);
        self.joints[arm] = *q;
    }

    /// Base pose of arm `arm` (0-based) in the world frame; arm 0's is the identity.
    pub fn base(&self, arm: usize) -> &BasePose {
        assert!(arm < self.count, "arm {arm} of {}", self.count);
        &self.bases[arm]
    }

    /// Sets the base of arm `arm`, 1 to `count - 1`: arm 0's base is the world frame.
    pub fn set_base(&mut self, arm: usize, base: &BasePose) {
        assert!(
            (1..self.count).contains(&arm),
            "arm {arm} of {}: only arms 1.. have a base pose (arm 0 is the world)",
            self.count
        );
        self.bases[arm] = *base;
    }

    /// Pose of arm `j`'s base in arm `i`'s base frame: what the two-arm models (the neural
    /// estimate) see of a pair. For `i = 0` it is arm `j`'s base itself, unchanged.
    pub fn relative_base(&self, i: usize, j: usize) -> BasePose {
        if i == 0 {
            return *self.base(j);
        }
        let (a, b) = (self.base(i).to_isometry(), self.base(j).to_isometry());
        BasePose::from_isometry(&(a.inverse() * b))
    }
}

/// The fixed description of an N-arm scene: per arm an optional instrument and capsule radii.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmsScene {
    pub tools: [Option<Tool>; MAX_ARMS],
    pub radii: [LinkRadii; MAX_ARMS],
}

impl Default for ArmsScene {
    /// No instruments, Gen3 mesh radii, as [`Scene::default`].
    fn default() -> Self {
        ArmsScene {
            tools: [None; MAX_ARMS],
            radii: [LinkRadii::GEN3; MAX_ARMS],
        }
    }
}

impl From<Scene> for ArmsScene {
    /// Arms 1 and 2 as in the two-arm scene; arms 3 and 4 with the defaults.
    fn from(s: Scene) -> Self {
        let mut out = ArmsScene::default();
        out.tools[..2].copy_from_slice(&s.tools);
        out.radii[..2].copy_from_slice(&s.radii);
        out
    }
}

/// Placeholder of the unused entries: never a minimum.
const FAR: Closest = Closest {
    distance: f64::INFINITY,
    link_a: 0,
    link_b: 0,
    witness_a: Point3::new(0.0, 0.0, 0.0),
    witness_b: Point3::new(0.0, 0.0, 0.0),
};
const FAR_PAIR: ArmDistance = ArmDistance {
    axis: FAR,
    surface: FAR,
};

/// Every arm's forward kinematics and every pair's distances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmsResult {
    count: usize,
    /// Model points and flange of every arm in the world frame; the first `count` are set.
    pub arms: [ArmPose; MAX_ARMS],
    /// Per pair of [`PAIRS`] (the first `pair_count(count)` are set): distances in the world
    /// frame, `link_a`/`witness_a` on the pair's lower arm.
    pub pairs: [ArmDistance; MAX_PAIRS],
    /// Index into [`PAIRS`] of the pair with the smallest axis distance (ties: the lower index).
    pub closest_axis: usize,
    /// Index into [`PAIRS`] of the pair with the smallest surface distance.
    pub closest_surface: usize,
}

impl ArmsResult {
    pub fn count(&self) -> usize {
        self.count
    }

    pub fn pair_count(&self) -> usize {
        pair_count(self.count)
    }

    /// The distances of arms `i < j` (0-based).
    pub fn pair(&self, i: usize, j: usize) -> &ArmDistance {
        assert!(j < self.count, "arm {j} of {}", self.count);
        &self.pairs[pair_index(i, j)]
    }

    /// The smallest axis distance over all pairs, with its arms (0-based).
    pub fn min_axis(&self) -> (usize, usize, &Closest) {
        let (i, j) = PAIRS[self.closest_axis];
        (i, j, &self.pairs[self.closest_axis].axis)
    }

    /// The smallest surface distance over all pairs, with its arms (0-based).
    pub fn min_surface(&self) -> (usize, usize, &Closest) {
        let (i, j) = PAIRS[self.closest_surface];
        (i, j, &self.pairs[self.closest_surface].surface)
    }
}

/// Index of the smallest of `values`; the first on ties.
fn argmin(values: impl Iterator<Item = f64>) -> usize {
    let mut best = (0, f64::INFINITY);
    for (k, v) in values.enumerate() {
        if v < best.1 {
            best = (k, v);
        }
    }
    best.0
}

impl ArmsScene {
    /// The two-arm scene of arms `i` and `j` (their instruments and radii).
    pub fn pair_scene(&self, i: usize, j: usize) -> Scene {
        Scene {
            tools: [self.tools[i], self.tools[j]],
            radii: [self.radii[i], self.radii[j]],
        }
    }

    /// Forward kinematics of every arm, then every pair's distances. Each pair is
    /// [`Scene::evaluate`]'s computation on the world-frame chains, so two arms give exactly
    /// (bit for bit) what [`Scene::evaluate`] gives.
    pub fn evaluate(&self, config: &ArmsConfig) -> ArmsResult {
        let n = config.count;
        let identity = ArmPose {
            points: [Point3::origin(); POINTS],
            flange: Isometry3::identity(),
        };
        let mut arms = [identity; MAX_ARMS];
        let mut chains = [ArmChain::new(&[Point3::origin(); 2]); MAX_ARMS];
        for k in 0..n {
            arms[k] = forward(&config.joints[k], &config.bases[k]);
            chains[k] = Scene::chain_of(self.tools[k], &arms[k]);
        }
        let mut pairs = [FAR_PAIR; MAX_PAIRS];
        for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
            pairs[p] = arm_distance(&chains[i], &chains[j], &self.radii[i], &self.radii[j]);
        }
        let used = &pairs[..pair_count(n)];
        ArmsResult {
            count: n,
            arms,
            pairs,
            closest_axis: argmin(used.iter().map(|d| d.axis.distance)),
            closest_surface: argmin(used.iter().map(|d| d.surface.distance)),
        }
    }
}

/// Every pair's distances with their rates of change (m/s, negative = closing).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmsRates {
    count: usize,
    /// Per pair of [`PAIRS`], the first `pair_count(count)` set.
    pub pairs: [ArmDistanceRate; MAX_PAIRS],
    /// Index into [`PAIRS`] of the smallest axis distance (ties: the lower index).
    pub closest_axis: usize,
    /// Index into [`PAIRS`] of the smallest surface distance.
    pub closest_surface: usize,
}

impl ArmsRates {
    pub fn count(&self) -> usize {
        self.count
    }

    /// The distances and rates of arms `i < j` (0-based).
    pub fn pair(&self, i: usize, j: usize) -> &ArmDistanceRate {
        assert!(j < self.count, "arm {j} of {}", self.count);
        &self.pairs[pair_index(i, j)]
    }
}

impl ArmsScene {
    /// Every pair's distances and their rates from every arm's joint velocities `dq` (rad/s;
    /// the first `count` used); the bases do not move. Each pair is
    /// [`Scene::evaluate_rates`]'s computation on the world-frame chains, so two arms give
    /// exactly what it gives.
    pub fn evaluate_rates(&self, config: &ArmsConfig, dq: &[[f64; JOINTS]; MAX_ARMS]) -> ArmsRates {
        let n = config.count;
        let zero = [[0.0; 3]; POINTS + 1];
        let mut chains = [(zero, zero, 0); MAX_ARMS];
        for (k, chain) in chains.iter_mut().enumerate().take(n) {
            // The one-arm scene of arm k as Scene's arm 0 (its tool), at arm k's base.
            let one = Scene {
                tools: [self.tools[k], None],
                radii: [self.radii[k]; 2],
            };
            let b = &config.bases[k];
            *chain = one.chain_motion(0, &config.joints[k], &dq[k], b.position, b.axes);
        }
        let far = ArmDistanceRate {
            distance: FAR_PAIR,
            axis_rate: 0.0,
            surface_rate: 0.0,
        };
        let mut pairs = [far; MAX_PAIRS];
        for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
            let ((a, va, na), (b, vb, nb)) = (&chains[i], &chains[j]);
            pairs[p] = arm_distance_rate_points(
                &a[..*na],
                &va[..*na],
                &b[..*nb],
                &vb[..*nb],
                &self.radii[i],
                &self.radii[j],
            );
        }
        let used = &pairs[..pair_count(n)];
        ArmsRates {
            count: n,
            pairs,
            closest_axis: argmin(used.iter().map(|d| d.distance.axis.distance)),
            closest_surface: argmin(used.iter().map(|d| d.distance.surface.distance)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_q(rng: &mut ChaCha8Rng) -> [f64; JOINTS] {
        std::array::from_fn(|_| rng.gen_range(-2.5..2.5))
    }

    fn random_base(rng: &mut ChaCha8Rng) -> BasePose {
        BasePose::from_xyz_rpy(
            rng.gen_range(-1.2..1.2),
            rng.gen_range(-1.2..1.2),
            rng.gen_range(-0.05..0.05),
            rng.gen_range(-0.1..0.1),
            rng.gen_range(-0.1..0.1),
            rng.gen_range(-3.2..3.2),
        )
    }

    #[test]
    fn pair_table_is_consistent() {
        for (p, &(i, j)) in PAIRS.iter().enumerate() {
            assert_eq!(pair_index(i, j), p);
        }
        assert_eq!([2, 3, 4].map(pair_count), [1, 3, 6]);
        // The pairs of n arms are exactly the first pair_count(n) entries.
        for n in 2..=MAX_ARMS {
            assert!(PAIRS[..pair_count(n)].iter().all(|&(_, j)| j < n));
        }
        assert_eq!(ArmsConfig::new(1), Err(ArmsError::Count(1)));
        assert_eq!(ArmsConfig::new(5), Err(ArmsError::Count(5)));
    }

    #[test]
    fn two_arms_are_bit_identical_to_the_scene() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        for scene in [
            Scene::default(),
            Scene {
                tools: [Some(Tool { length: 0.25 }), Some(Tool { length: 0.1 })],
                radii: [LinkRadii::PAPER, LinkRadii::GEN3],
            },
        ] {
            let arms = ArmsScene::from(scene);
            for _ in 0..2000 {
                let (q1, q2, base) = (
                    random_q(&mut rng),
                    random_q(&mut rng),
                    random_base(&mut rng),
                );
                let two = scene.evaluate(&q1, &q2, &base);
                let n = arms.evaluate(&ArmsConfig::two(&q1, &q2, &base));
                assert_eq!(n.pairs[0], two.distance);
                assert_eq!(n.arms[..2], two.arms);
                assert_eq!((n.closest_axis, n.closest_surface), (0, 0));
            }
        }
    }

    #[test]
    fn every_pair_is_the_two_arm_computation_and_the_minimum_is_over_all() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let scene = ArmsScene {
            tools: [
                None,
                Some(Tool { length: 0.3 }),
                None,
                Some(Tool { length: 0.2 }),
            ],
            radii: [
                LinkRadii::GEN3,
                LinkRadii::PAPER,
                LinkRadii::GEN3,
                LinkRadii::PAPER,
            ],
        };
        for n in 2..=MAX_ARMS {
            let mut seen = [false; MAX_PAIRS];
            for _ in 0..500 {
                let mut c = ArmsConfig::new(n).unwrap();
                for k in 0..n {
                    c.set_joints(k, &random_q(&mut rng));
                    if k > 0 {
                        c.set_base(k, &random_base(&mut rng));
                    }
                }
                let r = scene.evaluate(&c);
                for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
                    // The pair seen from its lower arm: the two-arm scene with the relative
                    // base gives the same distances (frames differ, so to rounding).
                    let local = scene.pair_scene(i, j).evaluate(
                        c.joints(i),
                        c.joints(j),
                        &c.relative_base(i, j),
                    );
                    let d = &r.pairs[p];
                    assert!((d.axis.distance - local.distance.axis.distance).abs() < 1e-9);
                    assert!((d.surface.distance - local.distance.surface.distance).abs() < 1e-9);
                    assert!(
                        ((d.axis.witness_a - d.axis.witness_b).norm() - d.axis.distance).abs()
                            < 1e-9
                    );
                    // The world-frame pair is the chains' distance from arm i to arm j.
                    let world = arm_distance(
                        &Scene::chain_of(scene.tools[i], &r.arms[i]),
                        &Scene::chain_of(scene.tools[j], &r.arms[j]),
                        &scene.radii[i],
                        &scene.radii[j],
                    );
                    assert_eq!(*d, world);
                    assert_eq!(r.pair(i, j), d);
                }
                let used = &r.pairs[..pair_count(n)];
                let min_axis = used
                    .iter()
                    .map(|d| d.axis.distance)
                    .fold(f64::MAX, f64::min);
                let min_surface = used
                    .iter()
                    .map(|d| d.surface.distance)
                    .fold(f64::MAX, f64::min);
                assert_eq!(r.min_axis().2.distance, min_axis);
                assert_eq!(r.min_surface().2.distance, min_surface);
                seen[r.closest_axis] = true;
                assert!(r.pairs[pair_count(n)..]
                    .iter()
                    .all(|d| d.axis.distance == f64::INFINITY));
            }
            // Random layouts make every pair the closest sometimes.
            assert!(
                seen[..pair_count(n)].iter().all(|s| *s),
                "{n} arms: {seen:?}"
            );
        }
    }

    #[test]
    fn rates_of_two_arms_are_bit_identical_and_every_pair_is_its_two_arm_pair() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let scene = ArmsScene {
            tools: [
                Some(Tool { length: 0.2 }),
                None,
                Some(Tool { length: 0.3 }),
                None,
            ],
            ..ArmsScene::default()
        };
        let dq = |rng: &mut ChaCha8Rng| -> [[f64; JOINTS]; MAX_ARMS] {
            std::array::from_fn(|_| std::array::from_fn(|_| rng.gen_range(-1.3..1.3)))
        };
        for _ in 0..500 {
            let (q1, q2, base) = (
                random_q(&mut rng),
                random_q(&mut rng),
                random_base(&mut rng),
            );
            let v = dq(&mut rng);
            let two = scene
                .pair_scene(0, 1)
                .evaluate_rates(&q1, &v[0], &q2, &v[1], &base);
            let n = scene.evaluate_rates(&ArmsConfig::two(&q1, &q2, &base), &v);
            assert_eq!(n.pairs[0], two);
            // The distances are evaluate's (to rounding, as Scene's: the tool tip there comes
            // from the flange quaternion, here from the kernel's axes).
            let plain = scene.evaluate(&ArmsConfig::two(&q1, &q2, &base));
            let gap = n.pairs[0].distance.axis.distance - plain.pairs[0].axis.distance;
            assert!(gap.abs() < 1e-12, "{gap}");
        }
        for count in 3..=MAX_ARMS {
            for _ in 0..300 {
                let mut c = ArmsConfig::new(count).unwrap();
                for k in 0..count {
                    c.set_joints(k, &random_q(&mut rng));
                    if k > 0 {
                        c.set_base(k, &random_base(&mut rng));
                    }
                }
                let v = dq(&mut rng);
                let r = scene.evaluate_rates(&c, &v);
                let plain = scene.evaluate(&c);
                for (p, &(i, j)) in PAIRS[..pair_count(count)].iter().enumerate() {
                    // Seen from arm i: the same distance and, the bases being fixed, the same
                    // rate (a rate does not depend on the frame).
                    let local = scene.pair_scene(i, j).evaluate_rates(
                        c.joints(i),
                        &v[i],
                        c.joints(j),
                        &v[j],
                        &c.relative_base(i, j),
                    );
                    let d = &r.pairs[p];
                    assert!(
                        (d.distance.axis.distance - plain.pairs[p].axis.distance).abs() < 1e-12
                    );
                    assert!((d.distance.axis.distance - local.distance.axis.distance).abs() < 1e-9);
                    // Where the closest links tie the one-sided rates may differ: compare
                    // where both frames found the same links.
                    if (d.distance.axis.link_a, d.distance.axis.link_b)
                        == (local.distance.axis.link_a, local.distance.axis.link_b)
                        && d.distance.axis.distance > 1e-3
                    {
                        assert!(
                            (d.axis_rate - local.axis_rate).abs() < 1e-6,
                            "{d:?} {local:?}"
                        );
                    }
                }
                let best = r.pairs[r.closest_axis].distance.axis.distance;
                assert!((best - plain.min_axis().2.distance).abs() < 1e-12);
                assert_eq!(r.pair(0, 1), &r.pairs[0]);
            }
        }
    }

    #[test]
    fn relative_base_composes_back_to_the_world() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut c = ArmsConfig::new(4).unwrap();
        for k in 1..4 {
            c.set_base(k, &random_base(&mut rng));
        }
        let world = |k: usize| c.base(k).to_isometry();
        for (i, j) in PAIRS {
            let back = world(i) * c.relative_base(i, j).to_isometry();
            assert!((back.translation.vector - world(j).translation.vector).norm() < 1e-12);
            assert!(back.rotation.angle_to(&world(j).rotation) < 1e-9);
        }
    }
}
