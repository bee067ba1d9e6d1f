//! The two-arm scene: robot 1 at the origin, robot 2 at a base pose, optional instruments,
//! capsule radii; forward kinematics of both arms and the exact distance between them.

use crate::base::BasePose;
use crate::gen3::{
    add, cross, fk_kernel, fk_velocity_kernel, forward, scale, ArmPose, JOINTS, POINTS,
};
use clearance_geometry::{
    arm_distance, arm_distance_rate_points, axis_distance_points, ArmChain, ArmDistance,
    ArmDistanceRate, Closest, LinkRadii, Real,
};
use nalgebra::Point3;

/// An instrument held by the arm: a segment of `length` metres from the flange origin along the
/// flange z axis, link 8 of the arm's chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tool {
    pub length: f64,
}

/// Fixed description of the scene; the base pose of robot 2 and the joint angles vary per sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    pub tools: [Option<Tool>; 2],
    pub radii: [LinkRadii; 2],
}

impl Default for Scene {
    /// No instruments, Gen3 mesh radii: the paper's arm-only model.
    fn default() -> Self {
        Scene {
            tools: [None, None],
            radii: [LinkRadii::GEN3; 2],
        }
    }
}

/// Both arms and their distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneResult {
    pub arms: [ArmPose; 2],
    pub distance: ArmDistance,
}

impl Scene {
    fn chain(&self, arm: usize, pose: &ArmPose) -> ArmChain {
        Self::chain_of(self.tools[arm], pose)
    }

    /// The chain of an arm at `pose` holding `tool`: its 8 model points, then the tool tip.
    pub fn chain_of(tool: Option<Tool>, pose: &ArmPose) -> ArmChain {
        let mut pts = [Point3::origin(); POINTS + 1];
        pts[..POINTS].copy_from_slice(&pose.points);
        match tool {
            Some(tool) => {
                let z = pose.flange.rotation * nalgebra::Vector3::z();
                pts[POINTS] = pose.points[POINTS - 1] + z * tool.length;
                ArmChain::new(&pts)
            }
            None => ArmChain::new(&pts[..POINTS]),
        }
    }

    /// Forward kinematics of both arms and both distances.
    pub fn evaluate(
        &self,
        q1: &[f64; JOINTS],
        q2: &[f64; JOINTS],
        base2: &BasePose,
    ) -> SceneResult {
        let arms = [forward(q1, &BasePose::IDENTITY), forward(q2, base2)];
        let distance = arm_distance(
            &self.chain(0, &arms[0]),
            &self.chain(1, &arms[1]),
            &self.radii[0],
            &self.radii[1],
        );
        SceneResult { arms, distance }
    }

    /// Axis-to-axis distance only, with the closest links and witness points: the fast path,
    /// straight from the kinematics kernel without building poses.
    pub fn axis_distance(
        &self,
        q1: &[f64; JOINTS],
        q2: &[f64; JOINTS],
        base2: &BasePose,
    ) -> Closest {
        let (a, na) = self.chain_points(0, q1, [0.0; 3], BasePose::IDENTITY.axes);
        let (b, nb) = self.chain_points(1, q2, base2.position, base2.axes);
        axis_distance_points(&a[..na], &b[..nb])
    }

    /// Both distances and their rates of change (m/s, negative = closing) for joint velocities
    /// `dq1`, `dq2` (rad/s); the bases do not move.
    pub fn evaluate_rates(
        &self,
        q1: &[f64; JOINTS],
        dq1: &[f64; JOINTS],
        q2: &[f64; JOINTS],
        dq2: &[f64; JOINTS],
        base2: &BasePose,
    ) -> ArmDistanceRate {
        let (a, va, na) = self.chain_motion(0, q1, dq1, [0.0; 3], BasePose::IDENTITY.axes);
        let (b, vb, nb) = self.chain_motion(1, q2, dq2, base2.position, base2.axes);
        arm_distance_rate_points(
            &a[..na],
            &va[..na],
            &b[..nb],
            &vb[..nb],
            &self.radii[0],
            &self.radii[1],
        )
    }

    /// Chain points of one arm and their velocities, the tool tip included when the arm holds
    /// a tool. Returns the number of points used.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    pub(crate) fn chain_motion<R: Real>(
        &self,
        arm: usize,
        q: &[R; JOINTS],
        dq: &[R; JOINTS],
        pos: [R; 3],
        axes: [[R; 3]; 3],
    ) -> ([[R; 3]; POINTS + 1], [[R; 3]; POINTS + 1], usize) {
        let (pts, vel, flange, w) = fk_velocity_kernel(q, dq, pos, axes);
        let mut out = [pts[0]; POINTS + 1];
        let mut out_v = [vel[0]; POINTS + 1];
        out[..POINTS].copy_from_slice(&pts);
        out_v[..POINTS].copy_from_slice(&vel);
        match self.tools[arm] {
            Some(tool) => {
                let z = scale(flange[2], R::splat(tool.length));
                out[POINTS] = add(pts[POINTS - 1], z);
                out_v[POINTS] = add(vel[POINTS - 1], cross(w, z));
                (out, out_v, POINTS + 1)
            }
            None => (out, out_v, POINTS),
        }
    }

    /// Chain points of one arm for the generic kernels: 8 model points, plus the tool tip when
    /// the arm holds a tool. Returns the number of points used.
    #[inline(always)]
    pub(crate) fn chain_points<R: Real>(
        &self,
        arm: usize,
        q: &[R; JOINTS],
        pos: [R; 3],
        axes: [[R; 3]; 3],
    ) -> ([[R; 3]; POINTS + 1], usize) {
        let (pts, flange) = fk_kernel(q, pos, axes);
        let mut out = [pts[0]; POINTS + 1];
        out[..POINTS].copy_from_slice(&pts);
        match self.tools[arm] {
            Some(tool) => {
                out[POINTS] = add(pts[POINTS - 1], scale(flange[2], R::splat(tool.length)));
                (out, POINTS + 1)
            }
            None => (out, POINTS),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn rates_match_central_differences_of_the_exact_distance() {
        // The uniform protocol (docs/gen3.md) with joint velocities up to the MoveIt hard limits,
        // with and without instruments.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let h = 1e-6;
        for scene in [
            Scene::default(),
            Scene {
                tools: [Some(Tool { length: 0.25 }), Some(Tool { length: 0.15 })],
                ..Scene::default()
            },
        ] {
            let mut checked = 0;
            let total = 3000;
            for _ in 0..total {
                let q1: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-2.2..2.2));
                let q2: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-2.2..2.2));
                let dq1: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-1.33..1.33));
                let dq2: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-1.33..1.33));
                let base = BasePose::from_xyz_yaw(
                    rng.gen_range(0.4..1.2),
                    rng.gen_range(-0.4..0.4),
                    rng.gen_range(-0.05..0.05),
                    rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
                );
                let r = scene.evaluate_rates(&q1, &dq1, &q2, &dq2, &base);
                let plain = scene.evaluate(&q1, &q2, &base).distance;
                assert!((r.distance.axis.distance - plain.axis.distance).abs() < 1e-12);
                assert!((r.distance.surface.distance - plain.surface.distance).abs() < 1e-12);
                let at = |t: f64| {
                    let a: [f64; 7] = std::array::from_fn(|j| q1[j] + dq1[j] * t);
                    let b: [f64; 7] = std::array::from_fn(|j| q2[j] + dq2[j] * t);
                    scene.evaluate(&a, &b, &base).distance
                };
                let (plus, minus) = (at(h), at(-h));
                // Skip where the closest pair switches within +-h to other closest points (a
                // kink: the central difference averages two one-sided rates) or the axes touch.
                let stable = |x: &Closest, y: &Closest| {
                    (x.witness_a - y.witness_a).norm() < 1e-4
                        && (x.witness_b - y.witness_b).norm() < 1e-4
                };
                let d = &r.distance;
                if d.axis.distance > 1e-3
                    && stable(&plus.axis, &d.axis)
                    && stable(&minus.axis, &d.axis)
                {
                    let fd = (plus.axis.distance - minus.axis.distance) / (2.0 * h);
                    assert!(
                        (fd - r.axis_rate).abs() < 1e-6,
                        "axis {} vs {fd}",
                        r.axis_rate
                    );
                    checked += 1;
                }
                if d.axis.distance > 1e-3
                    && stable(&plus.surface, &d.surface)
                    && stable(&minus.surface, &d.surface)
                {
                    let fd = (plus.surface.distance - minus.surface.distance) / (2.0 * h);
                    assert!(
                        (fd - r.surface_rate).abs() < 1e-6,
                        "surface {} vs {fd}",
                        r.surface_rate
                    );
                }
            }
            assert!(checked > total * 9 / 10, "{checked} of {total}");
        }
    }

    #[test]
    fn arms_at_rest_have_zero_rates() {
        let q = [0.1, 0.7, -0.2, 1.1, 0.3, -0.4, 0.0];
        let base2 = BasePose::from_xyz_yaw(1.0, 0.1, 0.0, 3.0);
        let r = Scene::default().evaluate_rates(&q, &[0.0; 7], &q, &[0.0; 7], &base2);
        assert_eq!((r.axis_rate, r.surface_rate), (0.0, 0.0));
        // Two arms leaning towards each other on joint 2: closing.
        let q = [0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0];
        let dq = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        let base2 = BasePose::from_xyz_yaw(1.2, 0.0, 0.0, std::f64::consts::PI);
        let r = Scene::default().evaluate_rates(&q, &dq, &q, &dq, &base2);
        assert!(r.axis_rate < -0.3, "{}", r.axis_rate);
        let back = dq.map(|v| -v);
        let r2 = Scene::default().evaluate_rates(&q, &back, &q, &back, &base2);
        assert!(
            (r2.axis_rate + r.axis_rate).abs() < 1e-12,
            "reversing the motion reverses the rate"
        );
    }

    #[test]
    fn tool_segments_are_included_when_configured() {
        // Both arms stretched horizontally towards each other (flanges 0.9025 m out), bases
        // 2.4 m apart: the arms are 0.6 m apart, 0.3 m instruments nearly touch.
        let q1 = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0];
        let base2 = BasePose::from_xyz_yaw(2.4, 0.0, 0.0, std::f64::consts::PI);
        let plain = Scene::default().evaluate(&q1, &q1, &base2).distance.axis;
        let with_tools = Scene {
            tools: [Some(Tool { length: 0.3 }); 2],
            ..Scene::default()
        };
        let tooled = with_tools.evaluate(&q1, &q1, &base2).distance.axis;
        assert!(plain.distance > 0.59, "{}", plain.distance);
        // Tips at 1.2025 m from each base overlap by 5 mm along x; the 0.0492 m is the two
        // mirrored -0.0246 m wrist offsets in y.
        assert!(
            (tooled.distance - 0.0492).abs() < 1e-9,
            "{}",
            tooled.distance
        );
        assert_eq!((tooled.link_a, tooled.link_b), (8, 8));
        assert_eq!(
            with_tools.axis_distance(&q1, &q1, &base2).distance,
            tooled.distance
        );
    }
}
