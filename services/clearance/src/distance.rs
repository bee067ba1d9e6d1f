//! `clearance distance`: the exact minimum distance between the two arms of every row, on the
//! axis (line-segment) model and the capsule surface model, with the closest link pair; when the
//! input has the joint velocities `r1_dq1..r1_dq7,r2_dq1..r2_dq7` (rad/s), the exact rate of
//! change of both distances; with `--geometry mesh` also the surface clearance of the convex
//! hulls of the Gen3 link meshes. Three or four arms (r3_*, r4_* columns) give the minimum over
//! every pair and every pair's axis distance instead, with every arm's `r{k}_dq*` also their
//! rates, with `--geometry mesh` the mesh minimum, its arms and bodies and every pair's mesh
//! clearance (docs/cli.md).

use crate::config::{Arms, ArmsColumns, ConfigColumns};
use crate::engine_args::{log_report, IoArgs};
use crate::limits::{warn_about, LimitReport, LimitsMode};
use crate::scene_args::SceneArgs;
use clearance_csvio::{Chunk, Columns, CsvError, Header, Line, Processor, RowOutput};
use clearance_kinematics::{
    distance_batch, distance_rate_batch, pair_index, ArmsScene, ConfigRow, DistanceRateRow,
    DistanceRow, MotionRow, Scene, JOINTS, PAIRS,
};
use clearance_mesh::{ArmsMeshScene, Bracelet, MeshClearance, MeshScene};
use std::time::Instant;

pub const COLUMNS: [&str; 4] = [
    "axis_distance_m",
    "surface_distance_m",
    "link_r1",
    "link_r2",
];

/// Appended when the input has the joint velocities: d/dt of each minimum distance for its
/// closest pair (m/s, negative = closing).
pub const RATE_COLUMNS: [&str; 2] = ["axis_distance_rate_m_s", "surface_distance_rate_m_s"];

/// r1_dq1..r1_dq7, r2_dq1..r2_dq7: the joint velocities (rad/s), in the order of the joints.
pub fn velocity_column_names() -> Vec<String> {
    (1..=2)
        .flat_map(|arm| (1..=JOINTS).map(move |j| crate::config::velocity_column(arm, j)))
        .collect()
}

/// The velocity columns when the input has any of them (then all 14 must be there: a missing
/// one is an error naming it).
fn velocity_columns(header: &Header) -> Result<Option<Columns>, CsvError> {
    let names = velocity_column_names();
    if names.iter().any(|n| header.contains(n)) {
        header.columns(&names).map(Some)
    } else {
        Ok(None)
    }
}

fn parse_velocities(columns: &Columns, line: &Line<'_>) -> Result<JointVelocities, CsvError> {
    let mut v = [0.0; 2 * JOINTS];
    line.numbers(columns, &mut v)?;
    let mut out = JointVelocities::default();
    out.0.copy_from_slice(&v[..JOINTS]);
    out.1.copy_from_slice(&v[JOINTS..]);
    Ok(out)
}

#[derive(Clone, Copy, Debug, Default)]
struct JointVelocities([f64; JOINTS], [f64; JOINTS]);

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

/// Appended instead of [`COLUMNS`] for three or four arms: the minimum over every pair (the
/// closest arms and links those of the axis minimum), then every pair's axis distance.
pub fn arms_columns(count: usize) -> Vec<String> {
    let mut names: Vec<String> = [
        "axis_distance_m",
        "surface_distance_m",
        "closest_arm_a",
        "closest_arm_b",
        "link_a",
        "link_b",
    ]
    .map(String::from)
    .into();
    names.extend(lex_pairs(count).map(|(i, j)| format!("axis_distance_{}_{}_m", i + 1, j + 1)));
    names
}

/// Appended to [`arms_columns`] when every arm has its joint velocities (`r{k}_dq1..7`): the
/// rates of the two minima (each for its closest pair, as [`RATE_COLUMNS`] for two arms), then
/// every pair's axis distance rate.
pub fn arms_rate_columns(count: usize) -> Vec<String> {
    let mut names: Vec<String> = RATE_COLUMNS.map(String::from).into();
    names.extend(
        lex_pairs(count).map(|(i, j)| format!("axis_distance_rate_{}_{}_m_s", i + 1, j + 1)),
    );
    names
}

/// Appended last by `--geometry mesh` for three or four arms: the mesh minimum over every pair,
/// its arms (1..N) and closest bodies (0 = base .. 7 = bracelet, 8 = tool), then every pair's
/// mesh clearance.
pub fn arms_mesh_columns(count: usize) -> Vec<String> {
    let mut names: Vec<String> = [
        "mesh_distance_m",
        "mesh_closest_arm_a",
        "mesh_closest_arm_b",
        "mesh_link_a",
        "mesh_link_b",
    ]
    .map(String::from)
    .into();
    names.extend(lex_pairs(count).map(|(i, j)| format!("mesh_distance_{}_{}_m", i + 1, j + 1)));
    names
}

/// The pairs `i < j` of `count` arms (0-based) in reading order: 1-2, 1-3, .., 2-3, ..
pub use clearance_dataset::lex_pairs;

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    // The scene's options are checked before the input is opened.
    let arms_scene = args.scene.arms_scene()?;
    let (reader, output, options) = args.io.open()?;
    let file = reader.header().file().to_string();
    let config_columns = match Arms::resolve(reader.header())? {
        Arms::Two(columns) => columns,
        Arms::Many(columns) => {
            let mut names = arms_columns(columns.count());
            if columns.has_velocities() {
                names.extend(arms_rate_columns(columns.count()));
            }
            // Every pair computed (no culling): the per-pair columns need each.
            let mesh = (args.geometry == Geometry::Mesh).then(|| {
                ArmsMeshScene::from_scene(
                    &arms_scene,
                    [args.bracelet.bracelet(); clearance_kinematics::MAX_ARMS],
                )
            });
            if mesh.is_some() {
                names.extend(arms_mesh_columns(columns.count()));
            }
            let distance = ArmsDistance {
                columns,
                scene: arms_scene,
                limits: args.limits,
                mesh,
            };
            let report = reader.transform(output, &names, &distance, &options)?;
            warn_about(&report.summary, &file);
            log_report(&report, started);
            return Ok(());
        }
    };
    let scene = arms_scene.pair_scene(0, 1);
    let mesh = (args.geometry == Geometry::Mesh)
        .then(|| MeshScene::from_scene(&scene, [args.bracelet.bracelet(); 2]));
    let velocities = velocity_columns(reader.header())?;
    let mut columns = COLUMNS.to_vec();
    if velocities.is_some() {
        columns.extend(RATE_COLUMNS);
    }
    if mesh.is_some() {
        columns.extend(MESH_COLUMNS);
    }
    let distance = Distance {
        columns: config_columns,
        velocities,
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
    velocities: Option<Columns>,
    scene: Scene,
    limits: LimitsMode,
    mesh: Option<MeshScene>,
}

#[derive(Default)]
struct Scratch {
    rows: Vec<ConfigRow>,
    out: Vec<DistanceRow>,
    motion: Vec<MotionRow>,
    rates: Vec<DistanceRateRow>,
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
        scratch.motion.clear();
        scratch.rates.clear();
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
            let velocities = match &self.velocities {
                Some(columns) => Some(parse_velocities(columns, &line)?),
                None => None,
            };
            match (self.columns.full_rotation(), velocities) {
                // Roll and pitch: the scalar path takes any base rotation.
                (true, Some(JointVelocities(dq1, dq2))) => {
                    let r = self.scene.evaluate_rates(
                        &config.row.q1,
                        &dq1,
                        &config.row.q2,
                        &dq2,
                        &config.base_pose(),
                    );
                    scratch.rates.push(DistanceRateRow {
                        distance: row_of(&r.distance),
                        axis_rate: r.axis_rate,
                        surface_rate: r.surface_rate,
                    });
                }
                (true, None) => {
                    let d = self
                        .scene
                        .evaluate(&config.row.q1, &config.row.q2, &config.base_pose())
                        .distance;
                    scratch.out.push(row_of(&d));
                }
                (false, Some(JointVelocities(dq1, dq2))) => scratch.motion.push(MotionRow {
                    config: config.row,
                    dq1,
                    dq2,
                }),
                (false, None) => scratch.rows.push(config.row),
            }
        }
        if !self.columns.full_rotation() {
            if self.velocities.is_some() {
                scratch
                    .rates
                    .resize(scratch.motion.len(), DistanceRateRow::default());
                distance_rate_batch(&self.scene, &scratch.motion, &mut scratch.rates);
            } else {
                scratch
                    .out
                    .resize(scratch.rows.len(), DistanceRow::default());
                distance_batch(&self.scene, &scratch.rows, &mut scratch.out);
            }
        }
        if self.velocities.is_some() {
            scratch.out.extend(scratch.rates.iter().map(|r| r.distance));
        }
        for (i, (line, d)) in chunk.lines().zip(&scratch.out).enumerate() {
            out.row(&line, |a| {
                a.f64(d.axis).f64(d.surface).int(d.link_r1).int(d.link_r2);
                if let Some(r) = scratch.rates.get(i) {
                    a.f64(r.axis_rate).f64(r.surface_rate);
                }
                if let Some(m) = scratch.mesh.get(i) {
                    a.f64(m.distance).int(m.body_a).int(m.body_b);
                }
            });
        }
        Ok(())
    }
}

fn row_of(d: &clearance_geometry::ArmDistance) -> DistanceRow {
    DistanceRow {
        axis: d.axis.distance,
        surface: d.surface.distance,
        link_r1: d.axis.link_a,
        link_r2: d.axis.link_b,
    }
}

/// Three or four arms: every pair through the library's N-arm scene, one row at a time.
struct ArmsDistance {
    columns: ArmsColumns,
    scene: ArmsScene,
    limits: LimitsMode,
    /// `--geometry mesh`: every pair's mesh clearance.
    mesh: Option<ArmsMeshScene>,
}

impl Processor for ArmsDistance {
    type Scratch = ();
    type Summary = LimitReport;

    fn process(
        &self,
        chunk: &Chunk<'_>,
        _: &mut (),
        out: &mut RowOutput,
        limits: &mut LimitReport,
    ) -> Result<(), CsvError> {
        let n = self.columns.count();
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check_config(&line, &config, limits)?;
            let mesh = match &self.mesh {
                Some(scene) => Some(
                    scene
                        .clearance(&config)
                        .map_err(|e| line.row_error(format!("mesh clearance: {e}")))?,
                ),
                None => None,
            };
            // The mesh columns, last (after the rates, as for two arms).
            let mesh_columns = |a: &mut clearance_csvio::Appender<'_>| {
                if let Some(m) = &mesh {
                    let (i, j, min) = m.min();
                    a.f64(min.distance).int(i + 1).int(j + 1);
                    a.int(min.body_a).int(min.body_b);
                    for (i, j) in lex_pairs(n) {
                        a.f64(m.pair(i, j).lower_bound());
                    }
                }
            };
            if let Some(dq) = self.columns.parse_velocities(&line)? {
                // With velocities every distance comes from the rate computation, as for two
                // arms (the same distances to 1e-12).
                let r = self.scene.evaluate_rates(&config, &dq);
                let (ca, cs) = (&r.pairs[r.closest_axis], &r.pairs[r.closest_surface]);
                let (i, j) = PAIRS[r.closest_axis];
                let axis = &ca.distance.axis;
                out.row(&line, |a| {
                    a.f64(axis.distance).f64(cs.distance.surface.distance);
                    a.int(i + 1).int(j + 1).int(axis.link_a).int(axis.link_b);
                    for (i, j) in lex_pairs(n) {
                        a.f64(r.pairs[pair_index(i, j)].distance.axis.distance);
                    }
                    a.f64(ca.axis_rate).f64(cs.surface_rate);
                    for (i, j) in lex_pairs(n) {
                        a.f64(r.pairs[pair_index(i, j)].axis_rate);
                    }
                    mesh_columns(a);
                });
                continue;
            }
            let r = self.scene.evaluate(&config);
            let (i, j, axis) = r.min_axis();
            out.row(&line, |a| {
                a.f64(axis.distance).f64(r.min_surface().2.distance);
                a.int(i + 1).int(j + 1).int(axis.link_a).int(axis.link_b);
                for (i, j) in lex_pairs(n) {
                    a.f64(r.pairs[pair_index(i, j)].axis.distance);
                }
                mesh_columns(a);
            });
        }
        Ok(())
    }
}
