//! `clearance fk`: the 8 model points of both arms (Gen3 DH table), in robot 1's base frame.

use crate::config::ConfigColumns;
use crate::engine_args::{log_report, IoArgs};
use crate::limits::{warn_about, LimitReport, LimitsMode};
use clearance_csvio::{Chunk, CsvError, Processor, RowOutput};
use clearance_kinematics::{forward, BasePose, POINTS};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub io: IoArgs,
    /// Rows with joints outside the Gen3 limits: report (warn), fail (error) or accept (ignore).
    #[arg(long, value_enum, default_value_t)]
    pub limits: LimitsMode,
}

/// r1_p0_x, r1_p0_y, r1_p0_z, ..., r2_p7_z.
pub fn columns() -> Vec<String> {
    let mut names = Vec::with_capacity(2 * POINTS * 3);
    for arm in 1..=2 {
        for p in 0..POINTS {
            for axis in ["x", "y", "z"] {
                names.push(format!("r{arm}_p{p}_{axis}"));
            }
        }
    }
    names
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let (reader, output, options) = args.io.open()?;
    let file = reader.header().file().to_string();
    let fk = Fk {
        columns: ConfigColumns::resolve(reader.header())?,
        limits: args.limits,
    };
    let report = reader.transform(output, &columns(), &fk, &options)?;
    warn_about(&report.summary, &file);
    log_report(&report, started);
    Ok(())
}

struct Fk {
    columns: ConfigColumns,
    limits: LimitsMode,
}

impl Processor for Fk {
    type Scratch = ();
    type Summary = LimitReport;

    fn process(
        &self,
        chunk: &Chunk<'_>,
        _: &mut (),
        out: &mut RowOutput,
        limits: &mut LimitReport,
    ) -> Result<(), CsvError> {
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check(&line, &config.row, limits)?;
            let arms = [
                forward(&config.row.q1, &BasePose::IDENTITY),
                forward(&config.row.q2, &config.base_pose()),
            ];
            out.row(&line, |a| {
                for p in arms.iter().flat_map(|arm| &arm.points) {
                    a.f64(p.x).f64(p.y).f64(p.z);
                }
            });
        }
        Ok(())
    }
}
