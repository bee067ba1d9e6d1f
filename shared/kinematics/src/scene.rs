//! The two-arm scene: robot 1 at the origin, robot 2 at a base pose, optional instruments,
//! capsule radii; forward kinematics of both arms and the exact distance between them.

use crate::base::BasePose;
use crate::gen3::{add, fk_kernel, forward, scale, ArmPose, JOINTS, POINTS};
use clearance_geometry::{
    arm_distance, axis_distance_points, ArmChain, ArmDistance, Closest, LinkRadii, Real,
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
        let mut pts = [Point3::origin(); POINTS + 1];
        pts[..POINTS].copy_from_slice(&pose.points);
        match self.tools[arm] {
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
