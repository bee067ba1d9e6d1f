use std::path::PathBuf;

use clap::Parser;
use clearance_supervisor::supervisor::{self, Options};

/// Runs the clearance pipeline from one TOML file and prints a summary at the end.
#[derive(Parser)]
#[command(name = "clearance-supervisor", version)]
struct Args {
    /// The pipeline file ([isolation], [supervisor] with its stages, and each stage's tables).
    #[arg(long)]
    config: PathBuf,
    /// Stop after this many seconds (overrides [supervisor] max_seconds).
    #[arg(long)]
    max_seconds: Option<f64>,
    /// Also write the summary as JSON to this file (overrides [supervisor] summary_json).
    #[arg(long)]
    summary_json: Option<PathBuf>,
}

fn main() {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    let opts = Options {
        config_path: args.config,
        max_seconds: args.max_seconds,
        summary_json: args.summary_json,
    };
    match supervisor::run(opts) {
        Ok((summary, code)) => {
            print!("{}", summary.render());
            if let Some(path) = &summary.json_path {
                match serde_json::to_string_pretty(&summary) {
                    Ok(text) => {
                        if let Err(e) = std::fs::write(path, text) {
                            eprintln!("clearance-supervisor: cannot write {}: {e}", path.display());
                        }
                    }
                    Err(e) => eprintln!("clearance-supervisor: summary JSON: {e}"),
                }
            }
            std::process::exit(code.code());
        }
        Err((e, code)) => {
            eprintln!("clearance-supervisor: {e:#}");
            std::process::exit(code.code());
        }
    }
}
