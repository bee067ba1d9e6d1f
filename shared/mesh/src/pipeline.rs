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

/// What places the meshes of a geometry of any arm count: every arm's joint angles and base
/// pose (ArmGeometry.joints and .bases), for [`crate::ArmsMeshScene::clearance`]; None when any
/// of them is not finite or the count is outside 2..=4.
pub fn mesh_arms_configuration(g: &ArmGeometry) -> Option<clearance_kinematics::ArmsConfig> {
    let n = g.arms();
    let mut c = clearance_kinematics::ArmsConfig::new(n).ok()?;
    for k in 0..n {
        let q: [f64; JOINTS] = std::array::from_fn(|j| g.joints[JOINTS * k + j]);
        let base = &g.bases[k];
        let finite = q.iter().all(|v| v.is_finite())
            && base
                .position
                .iter()
                .chain(base.axes.iter().flatten())
                .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        c.set_joints(k, &q);
        if k > 0 {
            c.set_base(k, &BasePose::from(*base));
        }
    }
    Some(c)
}
