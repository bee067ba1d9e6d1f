//! `clearance importance`: the paper's permutation importance. Each input column (a joint of
//! either arm, or a base coordinate) is shuffled across rows and the drop in R^2 recorded.

use crate::eval::{threads, truth};
use crate::predict::ModelArgs;
use anyhow::Context;
use clearance_dataset::write::input_columns;
use clearance_dataset::Labelled;
use clearance_neural::encoding::RAW_COLUMNS;
use clearance_neural::metrics::r2;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset directory written by `clearance datagen`.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Rows used (the first N).
    #[arg(long, value_name = "N", default_value_t = 50_000)]
    pub rows: usize,
    /// Seed of the shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the importances as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

#[derive(Serialize)]
struct Importance {
    column: String,
    r2: f64,
    drop_in_r2: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = threads(args.threads)?;
    let model = args.model.load()?;
    let data = Labelled::read(&args.data, Some(args.rows)).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        data.rows > 1,
        "{}: need at least 2 rows",
        args.data.display()
    );
    let truth = truth(&model, &data)?;
    let mut pred = vec![0.0; data.rows];
    model.predict_raw_rows(&data.inputs, &mut pred, threads)?;
    let baseline = r2(&pred, truth);
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut results = Vec::new();
    let mut shuffled = data.inputs.clone();
    for (c, column) in input_columns(2).into_iter().enumerate() {
        let mut values: Vec<f64> = (0..data.rows)
            .map(|i| data.inputs[i * RAW_COLUMNS + c])
            .collect();
        values.shuffle(&mut rng);
        for (i, v) in values.iter().enumerate() {
            shuffled[i * RAW_COLUMNS + c] = *v;
        }
        model.predict_raw_rows(&shuffled, &mut pred, threads)?;
        let r = r2(&pred, truth);
        results.push(Importance {
            column,
            r2: r,
            drop_in_r2: baseline - r,
        });
        // Restore the column for the next one.
        for i in 0..data.rows {
            shuffled[i * RAW_COLUMNS + c] = data.inputs[i * RAW_COLUMNS + c];
        }
    }
    println!(
        "model {}: R^2 {baseline:.5} on {} rows; drop in R^2 when a column is shuffled:",
        model.signature().id,
        data.rows
    );
    let mut order: Vec<&Importance> = results.iter().collect();
    order.sort_by(|a, b| b.drop_in_r2.total_cmp(&a.drop_in_r2));
    for imp in order {
        println!("{:<10} {:>9.5}", imp.column, imp.drop_in_r2);
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "model": model.signature().id, "rows": data.rows, "baseline_r2": baseline,
            "seed": args.seed, "columns": results,
        }))?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
