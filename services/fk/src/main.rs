//! clearance-fk: ArmState ("clearance/arm_state") -> ArmGeometry ("clearance/arm_geometry").
//! `clearance-fk --config pipeline.toml`; reads [fk] (see the crate docs) and [isolation].
//! Exit codes: 0 stopped by SIGINT/SIGTERM, 1 error.

use anyhow::Result;
use clap::Parser;
use clearance_fk::{FkConfig, FkStage};
use clearance_runtime::{create_node, load_table, logging, run_stage, Isolation, Shutdown};
use iceoryx2::prelude::*;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(version, about = "clearance kinematics stage")]
struct Args {
    /// The pipeline TOML; this stage reads [fk] and [isolation].
    #[arg(long)]
    config: PathBuf,
}

fn run(args: &Args) -> Result<()> {
    let cfg: FkConfig = load_table(&args.config)?;
    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("fk", &iso.iox_config()?)?;
    // With [[arms]], every arm's instrument is its tool_length_m there (its one home).
    let arms = clearance_config::load_arms_file(&args.config)?;
    let mut stage = match arms.tool_lengths() {
        Some(tools) => FkStage::with_tools(tools),
        None => FkStage::new(&cfg),
    };
    run_stage(&node, &mut stage, &cfg.stage, &shutdown)?;
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("fk");
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-fk: error: {e:#}");
        std::process::exit(1);
    }
}
