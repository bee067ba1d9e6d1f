//! `[distance]`: the distance stage.
//!
//! ```toml
//! [distance]
//! input_deadline_ms = 100      # StageSettings (also tick_ms, health_stage, ...)
//! health_stage = "fk"
//! radii = "gen3"               # capsule radii: "gen3" (mesh fit) or "paper" (75 mm)
//! # link_radii_m = [0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]  # overrides radii, links 1..7 + tool
//! mesh = false                 # also the mesh clearance (convex hulls of the Gen3 link meshes): opt-in, it costs
//!                              # the analytical path latency (docs/geometry.md, "In the pipeline")
//! bracelet = "vision"          # the mesh of link 7: "vision" (the larger, the default) or "no_vision"
//! ```

use serde::{Deserialize, Serialize};

use crate::{keys_of, Document, Invalid, StageSettings, Table};

/// Links with a radius: 7 links and the instrument (clearance_geometry::MAX_LINKS, which the
/// distance crate asserts equal).
pub const LINKS: usize = 8;

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RadiiPreset {
    #[default]
    Gen3,
    Paper,
}

/// Which bracelet both arms carry, for the mesh clearance.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BraceletKind {
    /// With the vision module (its camera housing reaches 82 mm from the flange axis): the
    /// conservative default.
    #[default]
    Vision,
    NoVision,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct DistanceConfig {
    #[serde(flatten)]
    pub stage: StageSettings,
    pub radii: RadiiPreset,
    pub link_radii_m: Option<[f64; LINKS]>,
    /// Also compute the mesh clearance of every sample (Clearance.mesh, MESH_VALID).
    pub mesh: bool,
    /// The bracelet of both arms' mesh model.
    pub bracelet: BraceletKind,
}

impl Default for DistanceConfig {
    fn default() -> Self {
        DistanceConfig {
            stage: StageSettings::watching("fk"),
            radii: RadiiPreset::Gen3,
            link_radii_m: None,
            mesh: false,
            bracelet: BraceletKind::Vision,
        }
    }
}

impl DistanceConfig {
    /// The radii override, checked (None: the preset applies).
    pub fn radii_override(&self) -> Result<Option<[f64; LINKS]>, String> {
        self.check_radii().map_err(|e| format!("[distance] {e}"))?;
        Ok(self.link_radii_m)
    }

    fn check_radii(&self) -> Result<(), Invalid> {
        if let Some(r) = self.link_radii_m {
            if let Some(i) = r.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(Invalid::new(
                    format!("link_radii_m[{i}]"),
                    format!("{} must be a finite radius >= 0 m", r[i]),
                ));
            }
        }
        Ok(())
    }
}

impl Table for DistanceConfig {
    const NAME: &'static str = "distance";

    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        self.stage.verify()?;
        self.check_radii()
    }

    fn keys() -> Vec<String> {
        keys_of::<Self>()
    }

    fn finish(&mut self, raw: &toml::Table) {
        self.stage.finish(raw, "fk");
    }
}
