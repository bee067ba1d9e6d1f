//! clearance-infer: ArmState ("clearance/arm_state") -> NeuralClearance
//! ("clearance/neural_clearance"). `clearance-infer --config pipeline.toml [--model FILE]`;
//! reads [infer] (see the crate docs), [isolation] and the prediction horizon of [alert]
//! (`horizon_ms`). Exit codes: 0 stopped by SIGINT/SIGTERM,
//! 1 error (including a model whose signature does not match the config).

use anyhow::{Context, Result};
use clap::Parser;
use clearance_infer::{InferConfig, InferStage};
use clearance_runtime::{create_node, logging, read_table, run_stage, Isolation, Shutdown};
use iceoryx2::prelude::*;
use std::path::PathBuf;

// tract allocates and frees its tensors on every call; with glibc malloc some calls then pay page
// faults and heap trimming (single-sample p99 about 95 us here), with mimalloc they do not (about
// 32 us; bench/onnx/run.sh).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser, Debug)]
#[command(version, about = "clearance neural inference stage")]
struct Args {
    /// The pipeline TOML; this stage reads [infer] and [isolation].
    #[arg(long)]
    config: PathBuf,
    /// The ONNX model (overrides [infer] model).
    #[arg(long)]
    model: Option<PathBuf>,
}

fn run(args: &Args) -> Result<()> {
    let mut cfg: InferConfig = read_table(&args.config)?;
    if let Some(m) = &args.model {
        cfg.model = m.clone();
    }
    let path = clearance_runtime::config::resolve_path(&cfg.model, &args.config);
    // The horizon from its one home, `[alert]`, read and validated as the alert reads it: the
    // network's prediction is for the horizon the alert fuses.
    let alert = clearance_config::load_alert(&args.config)?;
    let mut stage = InferStage::load(&cfg, &path)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("[infer] model = {:?}", cfg.model))?
        .with_horizon_ms(alert.horizon_ms);
    tracing::info!(
        model = %path.display(),
        id = format!("{:016x}", stage.model_id()),
        encoding = stage.model().signature().encoding.name(),
        extrapolated_horizon_ms = stage.horizon_ms(),
        "model loaded"
    );
    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("infer", &iso.iox_config()?)?;
    run_stage(&node, &mut stage, &cfg.stage, &shutdown)?;
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("infer");
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-infer: error: {e:#}");
        std::process::exit(1);
    }
}
