//! `clearance predict`: the neural estimate of every row (tract-onnx), with the warning flag of
//! the model's safety operating threshold (from its model card). The model is two-arm: with three
//! or four arms every pair is evaluated in its lower arm's frame (the relative base pose), all
//! pairs of a chunk's rows in one batch.

use crate::config::{Arms, ArmsColumns, ConfigColumns};
use crate::distance::lex_pairs;
use crate::engine_args::{log_report, IoArgs};
use crate::limits::{warn_about, LimitReport, LimitsMode};
use clearance_csvio::{Chunk, CsvError, Processor, RowOutput};
use clearance_kinematics::{pair_count, pair_index, PAIRS};
use clearance_neural::{Model, RawInput};
use std::path::PathBuf;
use std::time::Instant;

pub const COLUMNS: [&str; 2] = ["predicted_distance_m", "neural_warning"];

/// Appended for three or four arms: the smallest estimate over every pair, its warning flag and
/// arms, then every pair's estimate.
pub fn arms_columns(count: usize) -> Vec<String> {
    let mut names: Vec<String> = [
        "predicted_distance_m",
        "neural_warning",
        "predicted_closest_arm_a",
        "predicted_closest_arm_b",
    ]
    .map(String::from)
    .into();
    names
        .extend(lex_pairs(count).map(|(i, j)| format!("predicted_distance_{}_{}_m", i + 1, j + 1)));
    names
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub io: IoArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Warn below this predicted distance (m) instead of the card's safety operating threshold.
    #[arg(long, value_name = "M")]
    pub threshold: Option<f64>,
    /// Rows with joints outside the Gen3 limits: report (warn), fail (error) or accept (ignore).
    #[arg(long, value_enum, default_value_t)]
    pub limits: LimitsMode,
}

#[derive(clap::Args, Debug)]
pub struct ModelArgs {
    /// ONNX model with its card (same stem, .toml) beside it; default: the shipped model.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
}

impl ModelArgs {
    pub fn load(&self) -> anyhow::Result<Model> {
        let path = self
            .model
            .clone()
            .unwrap_or_else(clearance_neural::default_model_path);
        let model = Model::load(&path)?;
        let s = model.signature();
        tracing::info!(
            "model {} ({}, encoding {}, safety threshold {} m)",
            s.id,
            path.display(),
            s.encoding,
            s.safety_threshold_m
        );
        Ok(model)
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let model = args.model.load()?;
    let threshold = args
        .threshold
        .unwrap_or(model.signature().safety_threshold_m);
    anyhow::ensure!(
        threshold.is_finite() && threshold > 0.0,
        "--threshold must be a positive number of metres, got {threshold}"
    );
    let (reader, output, options) = args.io.open()?;
    let file = reader.header().file().to_string();
    let columns = match Arms::resolve(reader.header())? {
        Arms::Two(columns) => columns,
        Arms::Many(columns) => {
            let names = arms_columns(columns.count());
            let predict = ArmsPredict {
                columns,
                model,
                threshold,
                limits: args.limits,
            };
            let report = reader.transform(output, &names, &predict, &options)?;
            warn_about(&report.summary, &file);
            log_report(&report, started);
            return Ok(());
        }
    };
    let predict = Predict {
        columns,
        model,
        threshold,
        limits: args.limits,
    };
    let report = reader.transform(output, &COLUMNS, &predict, &options)?;
    warn_about(&report.summary, &file);
    log_report(&report, started);
    Ok(())
}

struct Predict {
    columns: ConfigColumns,
    model: Model,
    threshold: f64,
    limits: LimitsMode,
}

#[derive(Default)]
struct Scratch {
    features: Vec<f32>,
    predicted: Vec<f64>,
}

impl Processor for Predict {
    type Scratch = Scratch;
    type Summary = LimitReport;

    fn process(
        &self,
        chunk: &Chunk<'_>,
        scratch: &mut Scratch,
        out: &mut RowOutput,
        limits: &mut LimitReport,
    ) -> Result<(), CsvError> {
        let encoding = self.model.signature().encoding;
        let n = encoding.features();
        scratch.features.clear();
        let mut rows = 0;
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check(&line, &config.row, limits)?;
            let base = config.base_pose();
            let start = scratch.features.len();
            scratch.features.resize(start + n, 0.0);
            let input = RawInput {
                q1: &config.row.q1,
                q2: &config.row.q2,
                base: &base,
            };
            encoding
                .encode(input, &mut scratch.features[start..])
                .map_err(|e| line.row_error(e.to_string()))?;
            rows += 1;
        }
        scratch.predicted.resize(rows, 0.0);
        if let Some(first) = chunk.lines().next() {
            // A model failure is not a row's fault; it is reported at the chunk's first row.
            self.model
                .predict_features(&scratch.features, &mut scratch.predicted)
                .map_err(|e| first.row_error(format!("model failed on the rows from here: {e}")))?;
        }
        for (line, &d) in chunk.lines().zip(&scratch.predicted) {
            out.row(&line, |a| {
                a.f64(d).int(u8::from(d < self.threshold));
            });
        }
        Ok(())
    }
}

/// Three or four arms: every pair of every row of a chunk in one model call.
struct ArmsPredict {
    columns: ArmsColumns,
    model: Model,
    threshold: f64,
    limits: LimitsMode,
}

impl Processor for ArmsPredict {
    type Scratch = Scratch;
    type Summary = LimitReport;

    fn process(
        &self,
        chunk: &Chunk<'_>,
        scratch: &mut Scratch,
        out: &mut RowOutput,
        limits: &mut LimitReport,
    ) -> Result<(), CsvError> {
        let encoding = self.model.signature().encoding;
        let n = encoding.features();
        let pairs = pair_count(self.columns.count());
        scratch.features.clear();
        let mut rows = 0;
        for line in chunk.lines() {
            let config = self.columns.parse(&line)?;
            self.limits.check_config(&line, &config, limits)?;
            for &(i, j) in &PAIRS[..pairs] {
                let base = config.relative_base(i, j);
                let start = scratch.features.len();
                scratch.features.resize(start + n, 0.0);
                let input = RawInput {
                    q1: config.joints(i),
                    q2: config.joints(j),
                    base: &base,
                };
                encoding
                    .encode(input, &mut scratch.features[start..])
                    .map_err(|e| line.row_error(format!("arms {} and {}: {e}", i + 1, j + 1)))?;
            }
            rows += 1;
        }
        scratch.predicted.resize(rows * pairs, 0.0);
        if let Some(first) = chunk.lines().next() {
            self.model
                .predict_features(&scratch.features, &mut scratch.predicted)
                .map_err(|e| first.row_error(format!("model failed on the rows from here: {e}")))?;
        }
        for (line, d) in chunk.lines().zip(scratch.predicted.chunks_exact(pairs)) {
            // The smallest estimate; ties go to the lower pair index, as the distance's minimum.
            let mut best = 0;
            for p in 1..pairs {
                if d[p] < d[best] {
                    best = p;
                }
            }
            let (i, j) = PAIRS[best];
            out.row(&line, |a| {
                a.f64(d[best]).int(u8::from(d[best] < self.threshold));
                a.int(i + 1).int(j + 1);
                for (i, j) in lex_pairs(self.columns.count()) {
                    a.f64(d[pair_index(i, j)]);
                }
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use clearance_kinematics::BasePose;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    const HEADER: &str = "id,base_x,base_y,base_z,base_yaw,r1_q1,r1_q2,r1_q3,r1_q4,r1_q5,r1_q6,r1_q7,r2_q1,r2_q2,r2_q3,r2_q4,r2_q5,r2_q6,r2_q7";

    fn predict(csv: &str) -> anyhow::Result<String> {
        let dir = tempfile::tempdir().unwrap();
        let (input, output) = (dir.path().join("in.csv"), dir.path().join("out.csv"));
        std::fs::write(&input, csv).unwrap();
        let args = [
            "clearance",
            "-i",
            input.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ];
        run(Cli::parse_from(args).args)?;
        Ok(std::fs::read_to_string(output).unwrap())
    }

    #[test]
    fn appends_prediction_and_warning_equal_to_the_library() {
        let rows = [
            "a,0.8,0.1,0,0.5,0.1,0.5,0,1.2,0,0.3,0,3.0,0.4,0,1.0,0,0.2,0",
            "b,0.5,0,0,3.14159,0,1.0,0,1.5,0,0.5,0,0,1.0,0,1.5,0,0.5,0",
        ];
        let out = predict(&format!("{HEADER}\n{}\n{}\n", rows[0], rows[1])).unwrap();
        let mut lines = out.lines();
        assert_eq!(
            lines.next().unwrap(),
            format!("{HEADER},predicted_distance_m,neural_warning")
        );
        let model = Model::load(clearance_neural::default_model_path()).unwrap();
        for (line, row) in lines.zip(rows) {
            assert!(line.starts_with(row));
            let v: Vec<f64> = row.split(',').skip(1).map(|x| x.parse().unwrap()).collect();
            let base = BasePose::from_xyz_yaw(v[0], v[1], v[2], v[3]);
            let expected = model
                .predict(
                    v[4..11].try_into().unwrap(),
                    v[11..18].try_into().unwrap(),
                    &base,
                )
                .unwrap();
            let fields: Vec<&str> = line.rsplitn(3, ',').collect();
            let got: f64 = fields[1].parse().unwrap();
            assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
            let warn = u8::from(expected < model.signature().safety_threshold_m);
            assert_eq!(fields[0], warn.to_string());
        }
    }

    #[test]
    fn bad_cell_is_named() {
        let csv = format!("{HEADER}\na,0.8,0.1,0,0.5,0.1,0.5,0,1.2,0,0.3,0,3.0,x,0,1.0,0,0.2,0\n");
        let err = format!("{:#}", predict(&csv).unwrap_err());
        assert!(err.contains("row") && err.contains("r2_q2"), "{err}");
    }
}
