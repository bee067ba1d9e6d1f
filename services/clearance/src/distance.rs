//! `clearance distance`: the exact minimum distance between the two arms of every row, on the
//! axis (line-segment) model and the capsule surface model, with the closest link pair.

use crate::config::ConfigColumns;
use crate::engine_args::{log_report, IoArgs};
use crate::limits::{warn_about, LimitReport, LimitsMode};
use crate::scene_args::SceneArgs;
use clearance_csvio::{Chunk, CsvError, Processor, RowOutput};
use clearance_kinematics::{distance_batch, ConfigRow, DistanceRow, Scene};
use std::time::Instant;

pub const COLUMNS: [&str; 4] = [
    "axis_distance_m",
    "surface_distance_m",
    "link_r1",
    "link_r2",
];

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub io: IoArgs,
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Rows with joints outside the Gen3 limits: report (warn), fail (error) or accept (ignore).
    #[arg(long, value_enum, default_value_t)]
    pub limits: LimitsMode,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let scene = args.scene.scene()?;
    let (reader, output, options) = args.io.open()?;
    let file = reader.header().file().to_string();
    let distance = Distance {
        columns: ConfigColumns::resolve(reader.header())?,
        scene,
        limits: args.limits,
    };
    let report = reader.transform(output, &COLUMNS, &distance, &options)?;
    warn_about(&report.summary, &file);
    log_report(&report, started);
    Ok(())
}

struct Distance {
    columns: ConfigColumns,
    scene: Scene,
    limits: LimitsMode,
}

#[derive(Default)]
struct Scratch {
    rows: Vec<ConfigRow>,
    out: Vec<DistanceRow>,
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
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check(&line, &config.row, limits)?;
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
        for (line, d) in chunk.lines().zip(&scratch.out) {
            out.row(&line, |a| {
                a.f64(d.axis).f64(d.surface).int(d.link_r1).int(d.link_r2);
            });
        }
        Ok(())
    }
}
