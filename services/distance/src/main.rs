//! clearance-distance: ArmGeometry ("clearance/arm_geometry") -> Clearance
//! ("clearance/clearance"). `clearance-distance --config pipeline.toml`; reads [distance] (see
//! the crate docs), [fk]'s instruments (for the mesh model) and [isolation]. Exit codes: 0
//! stopped by SIGINT/SIGTERM, 1 error.

use anyhow::Result;
use clap::Parser;
use clearance_config::stages::FkConfig;
use clearance_distance::{DistanceConfig, DistanceStage};
use clearance_runtime::{create_node, load_table, logging, run_stage, Isolation, Shutdown};
use iceoryx2::prelude::*;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(version, about = "clearance distance stage")]
struct Args {
    /// The pipeline TOML; this stage reads [distance] and [isolation].
    #[arg(long)]
    config: PathBuf,
}

fn run(args: &Args) -> Result<()> {
    let cfg: DistanceConfig = load_table(&args.config)?;
    // The mesh model is built before the first sample, with fk's instruments (with [[arms]],
    // every arm's tool_length_m there: its one home).
    let tools: Vec<f64> = if cfg.mesh {
        match clearance_config::load_arms_file(&args.config)?.tool_lengths() {
            Some(tools) => tools.to_vec(),
            None => load_table::<FkConfig>(&args.config)?.tool_length_m.to_vec(),
        }
    } else {
        vec![0.0; 2]
    };
    let mut stage = DistanceStage::from_config(&cfg, &tools).map_err(anyhow::Error::msg)?;
    if stage.computes_mesh() {
        tracing::info!(bracelet = ?cfg.bracelet, ?tools, "mesh clearance on");
    }
    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("distance", &iso.iox_config()?)?;
    run_stage(&node, &mut stage, &cfg.stage, &shutdown)?;
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("distance");
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-distance: error: {e:#}");
        std::process::exit(1);
    }
}
