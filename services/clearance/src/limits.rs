//! What to do with joint angles outside the Gen3's limits (joints 2, 4 and 6).

use crate::config::joint_column;
use clearance_csvio::{CsvError, Line, Summary};
use clearance_kinematics::{check_limits, ArmsConfig, ConfigRow, LimitViolation, JOINTS, MAX_ARMS};

#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq)]
pub enum LimitsMode {
    /// Process such rows, and report how many there were and the first few on stderr.
    #[default]
    Warn,
    /// Fail at the first such row, naming row, column and excess.
    Error,
    /// Process such rows silently.
    Ignore,
}

/// Rows found outside the limits, in input order.
#[derive(Default, Debug)]
pub struct LimitReport {
    pub rows: u64,
    pub first: Vec<String>,
}

const SHOWN: usize = 5;

impl Summary for LimitReport {
    fn merge(&mut self, later: LimitReport) {
        self.rows += later.rows;
        let room = SHOWN.saturating_sub(self.first.len());
        self.first.extend(later.first.into_iter().take(room));
    }
}

impl LimitsMode {
    /// Checks both arms of a two-arm row.
    pub fn check(
        self,
        line: &Line<'_>,
        row: &ConfigRow,
        report: &mut LimitReport,
    ) -> Result<(), CsvError> {
        self.check_arms(line, &[&row.q1, &row.q2], report)
    }

    /// Checks every arm of an N-arm row.
    pub fn check_config(
        self,
        line: &Line<'_>,
        config: &ArmsConfig,
        report: &mut LimitReport,
    ) -> Result<(), CsvError> {
        let mut qs = [&[0.0; JOINTS]; MAX_ARMS];
        for (arm, q) in qs.iter_mut().enumerate().take(config.count()) {
            *q = config.joints(arm);
        }
        self.check_arms(line, &qs[..config.count()], report)
    }

    /// Checks the arms' joints, arm 1 first.
    fn check_arms(
        self,
        line: &Line<'_>,
        arms: &[&[f64; JOINTS]],
        report: &mut LimitReport,
    ) -> Result<(), CsvError> {
        if self == LimitsMode::Ignore {
            return Ok(());
        }
        let mut outside = false;
        for (arm, q) in (1..).zip(arms) {
            if let Err(v) = check_limits(q) {
                let joint = match v {
                    LimitViolation::NotFinite { joint, .. }
                    | LimitViolation::OutOfRange { joint, .. } => joint,
                };
                let column = joint_column(arm, joint);
                if self == LimitsMode::Error {
                    return Err(line.error(
                        &column,
                        format!("{v} (--limits warn or ignore accepts such rows)"),
                    ));
                }
                if report.first.len() < SHOWN {
                    report
                        .first
                        .push(format!("row {}, column {column}: {v}", line.row()));
                }
                outside = true;
            }
        }
        report.rows += u64::from(outside);
        Ok(())
    }
}

/// Reports the rows outside the limits on stderr (warn mode).
pub fn warn_about(report: &LimitReport, file: &str) {
    if report.rows > 0 {
        tracing::warn!(
            "{file}: {} rows have joints outside their limits (processed anyway; --limits \
             error rejects them); first: {}",
            report.rows,
            report.first.join("; ")
        );
    }
}
