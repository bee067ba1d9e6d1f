//! The pipeline's side of the mesh model: the capsule radii and the link 7 bracelet that
//! `[distance]` selects, and what places the meshes of an ArmGeometry. The distance stage
//! computes with them; the recorder's 3D scene and the viewer draw the same bodies.

use crate::Bracelet;
use clearance_config::stages::distance::{BraceletKind, DistanceConfig, RadiiPreset};
use clearance_geometry::{LinkRadii, MAX_LINKS};
use clearance_kinematics::{BasePose, JOINTS};
use clearance_messages::ArmGeometry;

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

/// The mesh bracelet a config names.
pub fn bracelet(kind: BraceletKind) -> Bracelet {
    match kind {
        BraceletKind::Vision => Bracelet::Vision,
        BraceletKind::NoVision => Bracelet::NoVision,
    }
}

/// What places the meshes of a geometry: the joint angles of both arms and robot 2's base pose
/// (ArmGeometry.joints and .bases[1]); None when any of them is not finite.
pub fn mesh_configuration(g: &ArmGeometry) -> Option<([[f64; JOINTS]; 2], BasePose)> {
    let q: [[f64; JOINTS]; 2] =
        std::array::from_fn(|a| std::array::from_fn(|j| g.joints[JOINTS * a + j]));
    let finite = q.iter().flatten().all(|v| v.is_finite())
        && g.bases[1]
            .position
            .iter()
            .chain(g.bases[1].axes.iter().flatten())
            .all(|v| v.is_finite());
    finite.then(|| (q, BasePose::from(g.bases[1])))
}
