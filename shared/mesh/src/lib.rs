//! Mesh-level surface clearance between two Kinova Gen3 arms: the convex hull of every link mesh
//! (Kinova's, BSD-3), carried into the DH body frames of the kinematics model and embedded, both
//! bracelets and the instrument of the tool option, and the minimum signed distance between the
//! arms by parry's GJK/EPA with enclosing capsules as lower bounds; for two to four arms, every
//! pair's ([`arms`]).

pub mod arms;
pub mod clearance;
pub mod data;
pub mod display;
pub mod epa;
pub mod frames;
pub mod gjk;
pub mod hull;
pub mod model;
pub mod pipeline;
pub mod stl;
pub mod triangle;

pub use arms::{ArmsFrames, ArmsMeshClearance, ArmsMeshError, ArmsMeshScene, PairMesh};
pub use clearance::{part_distance, MeshClearance};
pub use display::{ArmDisplay, DisplayPart};
pub use frames::{dh_frames, urdf_frames, urdf_to_dh, BodyFrames, BODIES};
pub use model::{gen3_hulls, ArmShapes, Bracelet, MeshScene, ToolShape, TOOL_BODY};
