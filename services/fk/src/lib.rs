//! The kinematics stage: forward kinematics of both arms into robot 1's base frame
//! (ArmState -> ArmGeometry), with optional instrument tips. Invalid in, invalid out (the
//! ArmState's reasons carried); a non-finite result is COMPUTE_FAILED.
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [fk]
//! input_deadline_ms = 100     # StageSettings (also tick_ms, health_stage, realtime_priority, cpu, lock_memory)
//! health_stage = "acquire"
//! tool_length_m = [0.0, 0.0]  # instrument length per arm along the flange z axis; 0 = none
//! ```

use clearance_kinematics::{forward, BasePose, POINTS};
use clearance_messages::geometry::VALID;
use clearance_messages::{
    reason, services, ArmGeometry, ArmState, RigidTransform, Stage as StageId, MODEL_POINTS,
};
use clearance_runtime::Stage;

/// `[fk]`: its schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::FkConfig;

pub struct FkStage {
    tool_length_m: [f64; 2],
}

impl FkStage {
    pub fn new(cfg: &FkConfig) -> Self {
        FkStage {
            tool_length_m: cfg.tool_length_m,
        }
    }

    /// The geometry of a valid state (also used offline by tests).
    pub fn geometry(&self, s: &ArmState) -> ArmGeometry {
        let mut g = ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason);
        let bases = [BasePose::IDENTITY, s.base2.to_base_pose()];
        let qs = [s.q1(), s.q2()];
        for arm in 0..2 {
            let pose = forward(&qs[arm], &bases[arm]);
            for (dst, p) in g.points[arm].iter_mut().zip(&pose.points) {
                *dst = [p.x, p.y, p.z];
            }
            g.flange[arm] = RigidTransform::from_base_pose(&BasePose::from_isometry(&pose.flange));
            let length = self.tool_length_m[arm];
            if length > 0.0 {
                let z = g.flange[arm].axes[2];
                let p7 = g.points[arm][POINTS - 1];
                g.points[arm][POINTS] = std::array::from_fn(|i| p7[i] + z[i] * length);
                g.point_count[arm] = MODEL_POINTS as u8;
            } else {
                g.point_count[arm] = POINTS as u8;
            }
        }
        let finite = (0..2).all(|arm| g.chain(arm).iter().flatten().all(|v| v.is_finite()));
        if finite {
            g.flags = VALID;
        } else {
            g.reason |= reason::COMPUTE_FAILED;
        }
        g
    }
}

impl Stage for FkStage {
    type In = ArmState;
    type Out = ArmGeometry;
    const STAGE: StageId = StageId::Fk;
    const INPUT: &'static str = services::ARM_STATE;
    const OUTPUT: &'static str = services::ARM_GEOMETRY;

    fn process(&mut self, s: &ArmState) -> ArmGeometry {
        // Do not trust the publisher's flags: recheck the data.
        let s = &s.revalidated();
        if s.is_valid() {
            self.geometry(s)
        } else {
            ArmGeometry::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::{Scene, Tool};
    use clearance_messages::SourceKind;

    fn state(q: [f64; 14]) -> ArmState {
        let mut s = ArmState::empty(7, SourceKind::Mock);
        s.q = q;
        s.dq = [0.0; 14];
        s.base2 = RigidTransform::from_base_pose(&BasePose::from_xyz_yaw(1.2, 0.1, 0.0, 3.0));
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
        assert_eq!(g.point_count, [9, 8]);
        let scene = Scene {
            tools: [Some(Tool { length: 0.3 }), None],
            ..Scene::default()
        };
        let r = scene.evaluate(&s.q1(), &s.q2(), &s.base2.to_base_pose());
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
