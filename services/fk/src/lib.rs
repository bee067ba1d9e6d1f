//! The kinematics stage: forward kinematics of both arms into robot 1's base frame
//! (ArmState -> ArmGeometry), with optional instrument tips, and the exact velocity of every
//! point from the joint velocities (the chain's recursion; VELOCITIES_VALID when the joint
//! velocities are valid, the points' velocities NaN otherwise: the geometry stays valid, only
//! the prediction downstream is unavailable). Invalid in, invalid out (the ArmState's reasons
//! carried); a non-finite result is COMPUTE_FAILED.
//! The computation is clearance-kinematics' [`GeometryFk`] (tests and benches compute the same
//! geometry offline without this crate).
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [fk]
//! input_deadline_ms = 100     # StageSettings (also tick_ms, health_stage)
//! health_stage = "acquire"
//! tool_length_m = [0.0, 0.0]  # instrument length per arm along the flange z axis; 0 = none
//! ```

use clearance_kinematics::GeometryFk;
use clearance_messages::{ArmGeometry, ArmState, Stage as StageId};
use clearance_runtime::Stage;

/// `[fk]`: its schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::FkConfig;

pub struct FkStage {
    fk: GeometryFk,
}

impl FkStage {
    pub fn new(cfg: &FkConfig) -> Self {
        FkStage {
            fk: GeometryFk::new(cfg.tool_length_m),
        }
    }

    /// The stage of `[[arms]]`: the instrument length of every arm (0 = none).
    pub fn with_tools(tool_length_m: [f64; clearance_messages::MAX_ARMS]) -> Self {
        FkStage {
            fk: GeometryFk::with_tools(tool_length_m),
        }
    }

    /// The geometry of a valid state (also used offline by tests).
    pub fn geometry(&self, s: &ArmState) -> ArmGeometry {
        self.fk.geometry(s)
    }
}

impl Stage for FkStage {
    type In = ArmState;
    type Out = ArmGeometry;
    const STAGE: StageId = StageId::Fk;
    const INPUT: &'static str = clearance_messages::topics::FK.input().name();
    const OUTPUT: &'static str = clearance_messages::topics::FK.output().name();

    fn process(&mut self, s: &ArmState) -> ArmGeometry {
        // Do not trust the publisher's flags: recheck the data.
        self.fk.checked(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::{BasePose, Scene, Tool};
    use clearance_messages::{reason, RigidTransform, SourceKind};

    fn state(q: [f64; 14]) -> ArmState {
        let mut s = ArmState::empty(7, SourceKind::Mock);
        s.q[..14].copy_from_slice(&q);
        s.dq = [0.0; 28];
        s.bases[1] = RigidTransform::from(BasePose::from_xyz_yaw(1.2, 0.1, 0.0, 3.0));
        s.t_acquired_ns = 11;
        s.stamps.acquire_ns = 12;
        s.validate(true);
        s
    }

    #[test]
    fn matches_the_kinematics_library_with_tools() {
        let cfg = FkConfig {
            tool_length_m: [0.3, 0.0],
            ..FkConfig::default()
        };
        let mut stage = FkStage::new(&cfg);
        let q: [f64; 14] = std::array::from_fn(|j| 0.1 + 0.13 * j as f64);
        let s = state(q);
        let g = stage.process(&s);
        assert!(g.is_valid());
        assert_eq!((g.seq, g.t_acquired_ns, g.stamps.acquire_ns), (7, 11, 12));
        assert_eq!(g.point_count, [9, 8, 0, 0]);
        let scene = Scene {
            tools: [Some(Tool { length: 0.3 }), None],
            ..Scene::default()
        };
        let r = scene.evaluate(&s.q1(), &s.q2(), &BasePose::from(s.bases[1]));
        for arm in 0..2 {
            for (p, e) in g.points[arm].iter().zip(&r.arms[arm].points) {
                assert!((p[0] - e.x).abs() < 1e-12 && (p[2] - e.z).abs() < 1e-12);
            }
            let t = r.arms[arm].flange.translation;
            assert!((g.flange[arm].position[1] - t.y).abs() < 1e-12);
        }
        // The tool tip is the witness of link 8 when that is closest; here just its length.
        let tip = g.points[0][8];
        let p7 = g.points[0][7];
        let len = (0..3).map(|i| (tip[i] - p7[i]).powi(2)).sum::<f64>().sqrt();
        assert!((len - 0.3).abs() < 1e-12);
        // The inputs of the points travel with them (the mesh clearance places bodies by them).
        assert_eq!((&g.joints[..14], g.bases[1]), (&s.q[..14], s.bases[1]));
    }

    #[test]
    fn point_velocities_are_the_derivatives_of_the_points() {
        let cfg = FkConfig {
            tool_length_m: [0.0, 0.25],
            ..FkConfig::default()
        };
        let mut stage = FkStage::new(&cfg);
        let q: [f64; 14] = std::array::from_fn(|j| 0.2 - 0.11 * j as f64);
        let dq: [f64; 14] = std::array::from_fn(|j| 0.9 - 0.13 * j as f64);
        let h = 1e-6;
        let at = |t: f64| {
            let mut s = state(std::array::from_fn(|j| q[j] + dq[j] * t));
            s.dq[..14].copy_from_slice(&dq);
            s.validate(true);
            s
        };
        let g = stage.process(&at(0.0));
        let (plus, minus) = (stage.process(&at(h)), stage.process(&at(-h)));
        assert!(g.has_velocities());
        assert_eq!(g.point_count, [8, 9, 0, 0]);
        for arm in 0..2 {
            for k in 0..g.point_count[arm] as usize {
                for c in 0..3 {
                    let fd = (plus.points[arm][k][c] - minus.points[arm][k][c]) / (2.0 * h);
                    let v = g.point_velocities[arm][k][c];
                    assert!((fd - v).abs() < 1e-7, "arm {arm} point {k}: {v} vs {fd}");
                }
            }
        }
        // Invalid joint velocities: the geometry stays valid, without velocities.
        let mut s = at(0.0);
        s.dq[3] = f64::NAN;
        s.validate(true);
        let g = stage.process(&s);
        assert!(g.is_valid() && !g.has_velocities());
        assert!(g.point_velocities[0][0][0].is_nan());
        assert_eq!(g.reason, reason::VELOCITIES_INVALID);
    }

    #[test]
    fn invalid_in_invalid_out_with_reason() {
        let mut stage = FkStage::new(&FkConfig::default());
        let mut q = [0.0; 14];
        q[10] = f64::NAN;
        let g = stage.process(&state(q));
        assert!(!g.is_valid());
        assert_eq!(g.reason, reason::JOINTS_NOT_FINITE);
        assert_eq!(g.seq, 7);
        // Flags that claim validity for NaN data are not trusted.
        let mut lying = state([0.0; 14]);
        lying.q[3] = f64::NAN;
        assert!(lying.is_valid());
        let g = stage.process(&lying);
        assert!(!g.is_valid());
        assert_eq!(g.reason, reason::JOINTS_NOT_FINITE);
        assert!(FkConfig {
            tool_length_m: [-1.0, 0.0],
            ..FkConfig::default()
        }
        .check()
        .unwrap_err()
        .contains("tool_length_m[0] = -1"));
    }
}
