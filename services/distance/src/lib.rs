//! The distance stage: the exact minimum distance between the arms over all link pairs, axis to
//! axis (the paper's line-segment model) and between capsule surfaces with per-link radii,
//! with the closest links and witness points (ArmGeometry -> Clearance), and, when the geometry
//! carries point velocities, the exact rate of change of both distances (RATES_VALID; see
//! shared/geometry's `rate` module and docs/prediction.md). Invalid in, invalid out (reasons
//! carried); a non-finite distance is COMPUTE_FAILED; non-finite rates only leave RATES_VALID off.
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [distance]
//! input_deadline_ms = 100      # StageSettings (also tick_ms, health_stage)
//! health_stage = "fk"
//! radii = "gen3"               # capsule radii: "gen3" (mesh fit) or "paper" (75 mm)
//! # link_radii_m = [0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]  # overrides radii, links 1..7 + tool
//! ```

use clearance_geometry::{
    arm_distance_points, arm_distance_rate_points, Closest, LinkRadii, MAX_LINKS,
};
use clearance_messages::clearance::RATES_VALID;
use clearance_messages::geometry::VALID;
use clearance_messages::{reason, services, ArmGeometry, Clearance, ClosestPair, Stage as StageId};
use clearance_runtime::Stage;
use nalgebra::Point3;

/// `[distance]`: its schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::distance::{DistanceConfig, RadiiPreset};

const _: () = assert!(clearance_config::stages::distance::LINKS == MAX_LINKS);

/// The capsule radii `cfg` selects: its `link_radii_m` override, else its preset.
pub fn link_radii(cfg: &DistanceConfig) -> Result<LinkRadii, String> {
    Ok(match cfg.radii_override()? {
        Some(r) => LinkRadii(r),
        None => match cfg.radii {
            RadiiPreset::Gen3 => LinkRadii::GEN3,
            RadiiPreset::Paper => LinkRadii::PAPER,
        },
    })
}

pub struct DistanceStage {
    radii: LinkRadii,
}

fn pair(c: &Closest) -> ClosestPair {
    let w = |p: &Point3<f64>| [p.x, p.y, p.z];
    ClosestPair {
        distance_m: c.distance,
        witness: [w(&c.witness_a), w(&c.witness_b)],
        link: [c.link_a, c.link_b],
        _pad: [0; 6],
    }
}

impl DistanceStage {
    pub fn new(radii: LinkRadii) -> Self {
        DistanceStage { radii }
    }

    /// The clearance of valid geometry (also used offline by tests).
    pub fn clearance(&self, g: &ArmGeometry) -> Clearance {
        let mut c = Clearance::invalid(g.seq, g.t_acquired_ns, g.stamps, g.reason);
        if (0..2).any(|arm| g.chain(arm).len() < 2) {
            c.reason |= reason::COMPUTE_FAILED;
            return c;
        }
        let d = if g.has_velocities() {
            let r = arm_distance_rate_points(
                g.chain(0),
                g.chain_velocities(0),
                g.chain(1),
                g.chain_velocities(1),
                &self.radii,
                &self.radii,
            );
            c.axis_rate_m_s = r.axis_rate;
            c.surface_rate_m_s = r.surface_rate;
            r.distance
        } else {
            arm_distance_points(g.chain(0), g.chain(1), &self.radii, &self.radii)
        };
        c.axis = pair(&d.axis);
        c.surface = pair(&d.surface);
        if c.axis.distance_m.is_finite() && c.surface.distance_m.is_finite() {
            c.flags = VALID;
            if c.axis_rate_m_s.is_finite() && c.surface_rate_m_s.is_finite() {
                c.flags |= RATES_VALID;
            } else {
                (c.axis_rate_m_s, c.surface_rate_m_s) = (f64::NAN, f64::NAN);
            }
        } else {
            c.reason |= reason::COMPUTE_FAILED;
        }
        c
    }
}

impl Stage for DistanceStage {
    type In = ArmGeometry;
    type Out = Clearance;
    const STAGE: StageId = StageId::Distance;
    const INPUT: &'static str = services::ARM_GEOMETRY;
    const OUTPUT: &'static str = services::CLEARANCE;

    fn process(&mut self, g: &ArmGeometry) -> Clearance {
        if g.is_valid() {
            self.clearance(g)
        } else {
            Clearance::invalid(g.seq, g.t_acquired_ns, g.stamps, g.reason)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_fk::{FkConfig, FkStage};
    use clearance_kinematics::{BasePose, Scene};
    use clearance_messages::{ArmState, RigidTransform, SourceKind};

    fn state(q: [f64; 14], dq: [f64; 14]) -> ArmState {
        let mut s = ArmState::empty(5, SourceKind::Mock);
        s.q = q;
        s.dq = dq;
        s.base2 = RigidTransform::from_base_pose(&BasePose::from_xyz_yaw(1.2, 0.0, 0.0, 3.1));
        s.t_acquired_ns = 1;
        s.validate(true);
        s
    }

    #[test]
    fn rates_are_the_scene_rates_and_absent_without_velocities() {
        let fk = FkStage::new(&FkConfig::default());
        let mut stage = DistanceStage::new(LinkRadii::GEN3);
        let q: [f64; 14] = std::array::from_fn(|j| if j % 7 == 1 { 0.6 } else { 0.05 * j as f64 });
        let dq: [f64; 14] = std::array::from_fn(|j| if j % 7 == 1 { 0.4 } else { 0.02 * j as f64 });
        let s = state(q, dq);
        let c = stage.process(&fk.geometry(&s));
        assert!(c.is_valid());
        let expected = Scene::default().evaluate_rates(
            &s.q1(),
            s.dq[..7].try_into().unwrap(),
            &s.q2(),
            s.dq[7..].try_into().unwrap(),
            &s.base2.to_base_pose(),
        );
        let (axis_rate, surface_rate) = c.rates().expect("rates");
        assert!((axis_rate - expected.axis_rate).abs() < 1e-12);
        assert!((surface_rate - expected.surface_rate).abs() < 1e-12);
        assert!(axis_rate < 0.0, "leaning in on joint 2 closes: {axis_rate}");
        assert!((c.axis.distance_m - expected.distance.axis.distance).abs() < 1e-12);

        let mut no_velocities = dq;
        no_velocities[9] = f64::INFINITY;
        let c = stage.process(&fk.geometry(&state(q, no_velocities)));
        assert!(
            c.is_valid(),
            "velocities are informational for the distance"
        );
        assert_eq!(c.rates(), None);
        assert!(c.axis_rate_m_s.is_nan() && c.flags & RATES_VALID == 0);
    }
}
