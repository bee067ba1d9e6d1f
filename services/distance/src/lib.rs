//! The distance stage: the exact minimum distance between the arms over all link pairs, axis to
//! axis (the paper's line-segment model) and between capsule surfaces with per-link radii,
//! with the closest links and witness points (ArmGeometry -> Clearance). Invalid in, invalid
//! out (reasons carried); a non-finite result is COMPUTE_FAILED.
//!
//! Its section of the pipeline TOML:
//! ```toml
//! [distance]
//! input_deadline_ms = 100      # StageSettings (also tick_ms, health_stage, realtime_priority, cpu, lock_memory)
//! health_stage = "fk"
//! radii = "gen3"               # capsule radii: "gen3" (mesh fit) or "paper" (75 mm)
//! # link_radii_m = [0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]  # overrides radii, links 1..7 + tool
//! ```

use clearance_geometry::{arm_distance_points, Closest, LinkRadii, MAX_LINKS};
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
        let d = arm_distance_points(g.chain(0), g.chain(1), &self.radii, &self.radii);
        c.axis = pair(&d.axis);
        c.surface = pair(&d.surface);
        if c.axis.distance_m.is_finite() && c.surface.distance_m.is_finite() {
            c.flags = VALID;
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
