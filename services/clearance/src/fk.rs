//! `clearance fk`: the 8 model points of every arm (Gen3 DH table; two to four arms), in robot
//! 1's base frame.

use crate::config::{Arms, ArmsColumns, ConfigColumns};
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
    arms_columns(2)
}

/// The points of `count` arms: r1_p0_x .. r{count}_p7_z.
pub fn arms_columns(count: usize) -> Vec<String> {
    let mut names = Vec::with_capacity(count * POINTS * 3);
    for arm in 1..=count {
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
    let config_columns = match Arms::resolve(reader.header())? {
        Arms::Two(columns) => columns,
        Arms::Many(columns) => {
            let names = arms_columns(columns.count());
            let fk = ArmsFk {
                columns,
                limits: args.limits,
            };
            let report = reader.transform(output, &names, &fk, &options)?;
            warn_about(&report.summary, &file);
            log_report(&report, started);
            return Ok(());
        }
    };
    let fk = Fk {
        columns: config_columns,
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

/// Three or four arms: every arm's points, arm 1 first.
struct ArmsFk {
    columns: ArmsColumns,
    limits: LimitsMode,
}

impl Processor for ArmsFk {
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
            self.limits.check_config(&line, &config, limits)?;
            out.row(&line, |a| {
                for arm in 0..config.count() {
                    for p in &forward(config.joints(arm), config.base(arm)).points {
                        a.f64(p.x).f64(p.y).f64(p.z);
                    }
                }
            });
        }
        Ok(())
    }
}
