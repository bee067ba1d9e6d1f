//! `clearance distance`: the exact minimum distance between the two arms of every row, on the
//! axis (line-segment) model and the capsule surface model, with the closest link pair; with
//! `--geometry mesh` also the surface clearance of the convex hulls of the Gen3 link meshes.

use crate::config::ConfigColumns;
use crate::engine_args::{log_report, IoArgs};
use crate::limits::{warn_about, LimitReport, LimitsMode};
use crate::scene_args::SceneArgs;
use clearance_csvio::{Chunk, CsvError, Processor, RowOutput};
use clearance_kinematics::{distance_batch, ConfigRow, DistanceRow, Scene};
use clearance_mesh::{Bracelet, MeshClearance, MeshScene};
use std::time::Instant;

pub const COLUMNS: [&str; 4] = [
    "axis_distance_m",
    "surface_distance_m",
    "link_r1",
    "link_r2",
];

/// Appended by `--geometry mesh`; the bodies are 0 = base .. 7 = bracelet, 8 = tool.
pub const MESH_COLUMNS: [&str; 3] = ["mesh_distance_m", "mesh_link_r1", "mesh_link_r2"];

/// The geometry levels computed beyond the axis model.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Geometry {
    /// Capsules around the segments (per-link radii).
    #[default]
    Capsule,
    /// Capsules and the convex hulls of the Gen3 link meshes (GJK/EPA).
    Mesh,
}

/// The bracelet both arms carry, for the mesh geometry.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BraceletArg {
    /// With the vision module (the larger shape).
    #[default]
    Vision,
    NoVision,
}

impl BraceletArg {
    pub fn bracelet(self) -> Bracelet {
        match self {
            BraceletArg::Vision => Bracelet::Vision,
            BraceletArg::NoVision => Bracelet::NoVision,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub io: IoArgs,
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Rows with joints outside the Gen3 limits: report (warn), fail (error) or accept (ignore).
    #[arg(long, value_enum, default_value_t)]
    pub limits: LimitsMode,
    /// `mesh` adds mesh_distance_m, mesh_link_r1, mesh_link_r2: the surface clearance of the link
    /// meshes' convex hulls, negative when they overlap.
    #[arg(long, value_enum, default_value_t)]
    pub geometry: Geometry,
    /// Bracelet of both arms for `--geometry mesh`.
    #[arg(long, value_enum, default_value_t)]
    pub bracelet: BraceletArg,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let scene = args.scene.scene()?;
    let (reader, output, options) = args.io.open()?;
    let file = reader.header().file().to_string();
    let mesh = (args.geometry == Geometry::Mesh)
        .then(|| MeshScene::from_scene(&scene, [args.bracelet.bracelet(); 2]));
    let mut columns = COLUMNS.to_vec();
    if mesh.is_some() {
        columns.extend(MESH_COLUMNS);
    }
    let distance = Distance {
        columns: ConfigColumns::resolve(reader.header())?,
        scene,
        limits: args.limits,
        mesh,
    };
    let report = reader.transform(output, &columns, &distance, &options)?;
    warn_about(&report.summary, &file);
    log_report(&report, started);
    Ok(())
}

struct Distance {
    columns: ConfigColumns,
    scene: Scene,
    limits: LimitsMode,
    mesh: Option<MeshScene>,
}

#[derive(Default)]
struct Scratch {
    rows: Vec<ConfigRow>,
    out: Vec<DistanceRow>,
    mesh: Vec<MeshClearance>,
}

impl Processor for Distance {
    type Scratch = Scratch;
    type Summary = LimitReport;

    fn process(
        &self,
        chunk: &Chunk<'_>,
        scratch: &mut Scratch,
        out: &mut RowOutput,
        limits: &mut LimitReport,
    ) -> Result<(), CsvError> {
        scratch.rows.clear();
        scratch.out.clear();
        scratch.mesh.clear();
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check(&line, &config.row, limits)?;
            if let Some(mesh) = &self.mesh {
                scratch.mesh.push(mesh.clearance(
                    &config.row.q1,
                    &config.row.q2,
                    &config.base_pose(),
                ));
            }
            if self.columns.full_rotation() {
                // Roll and pitch: the scalar path takes any base rotation.
                let d = self
                    .scene
                    .evaluate(&config.row.q1, &config.row.q2, &config.base_pose())
                    .distance;
                scratch.out.push(DistanceRow {
                    axis: d.axis.distance,
                    surface: d.surface.distance,
                    link_r1: d.axis.link_a,
                    link_r2: d.axis.link_b,
                });
            } else {
                scratch.rows.push(config.row);
            }
        }
        if !self.columns.full_rotation() {
            scratch
                .out
                .resize(scratch.rows.len(), DistanceRow::default());
            distance_batch(&self.scene, &scratch.rows, &mut scratch.out);
        }
        for (i, (line, d)) in chunk.lines().zip(&scratch.out).enumerate() {
            out.row(&line, |a| {
                a.f64(d.axis).f64(d.surface).int(d.link_r1).int(d.link_r2);
                if let Some(m) = scratch.mesh.get(i) {
                    a.f64(m.distance).int(m.body_a).int(m.body_b);
                }
            });
        }
        Ok(())
    }
}
