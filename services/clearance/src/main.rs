//! `clearance`: batch commands over CSV files of two-arm configurations (one per row).
//! Each subcommand lives in its own module; add a command by adding a variant and a module.

mod config;
mod datagen;
mod distance;
mod engine_args;
mod eval;
mod fk;
mod import_track;
mod importance;
mod limits;
mod predict;
mod recording;
mod scene_args;
mod track_import;

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "clearance",
    version,
    about = "Forward kinematics and arm-to-arm distance of two Kinova Gen3 arms, over CSV",
    long_about = "Batch commands over CSV files with a header row and one configuration per row: \
                  base_x,base_y,base_z,base_yaw (robot 2's base in robot 1's frame, m and rad; \
                  optional base_roll,base_pitch) and r1_q1..r1_q7,r2_q1..r2_q7 (rad). Every input \
                  column is passed through unchanged; the command appends its own. A non-zero \
                  exit status means failure: a file output is then left untouched, a stream on \
                  stdout is incomplete."
)]
struct Cli {
    /// More log output on stderr (info level); RUST_LOG overrides.
    #[arg(short, long, global = true)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Append the 8 model points of each arm: r{1,2}_p{0..7}_{x,y,z} (m, robot 1's frame).
    Fk(fk::Args),
    /// Append axis_distance_m, surface_distance_m, link_r1, link_r2 (closest links, 1..7, 8 = tool).
    Distance(distance::Args),
    /// Generate a labelled dataset (.npy + metadata.json) for training and evaluation.
    Datagen(datagen::Args),
    /// Append predicted_distance_m and neural_warning (the neural estimate, tract-onnx).
    Predict(predict::Args),
    /// Metrics of the neural estimate on a held-out dataset (table, JSON).
    Eval(eval::Args),
    /// Permutation importance of each input column (drop in R^2).
    Importance(importance::Args),
    /// Convert an NDI Track CSV export plus a joint log into a recording for the replay backend.
    ImportTrack(import_track::Args),
    /// MCAP recordings: summary, export a topic to CSV, recover a file cut short.
    Recording(recording::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = match cli.command {
        Command::Fk(args) => fk::run(args),
        Command::Distance(args) => distance::run(args),
        Command::Datagen(args) => datagen::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Importance(args) => importance::run(args),
        Command::ImportTrack(args) => import_track::run(args),
        Command::Recording(args) => recording::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_logging(verbose: bool) {
    let default = if verbose { "info" } else { "warn" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .without_time()
        .init();
}
