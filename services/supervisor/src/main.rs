use std::path::PathBuf;

use clap::Parser;
use clearance_supervisor::exit_code::ExitCode;
use clearance_supervisor::supervisor::{self, Options};

/// Runs the clearance pipeline from one TOML file and prints a summary at the end.
#[derive(Parser)]
#[command(name = "clearance-supervisor", version)]
struct Args {
    /// The pipeline file ([isolation], [supervisor] with its stages, and each stage's tables).
    #[arg(long, required_unless_present = "check")]
    config: Option<PathBuf>,
    /// Check CONFIG (every table and key, each stage's table, the stage graph) without starting
    /// anything: exit 0 when it is valid, 2 with every error on stderr.
    #[arg(long, value_name = "CONFIG", conflicts_with = "config")]
    check: Option<PathBuf>,
    /// Stop after this many seconds (overrides [supervisor] max_seconds).
    #[arg(long)]
    max_seconds: Option<f64>,
    /// Also write the summary as JSON to this file (overrides [supervisor] summary_json).
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// Write every log (the supervisor's and each stage's stderr) to this file, appending, so
    /// that the terminal shows only the status line and the summary.
    #[arg(long, value_name = "FILE")]
    log_file: Option<PathBuf>,
    /// Start a stage listed with `enabled = false` (repeatable), e.g. `--enable view`.
    #[arg(long, value_name = "STAGE")]
    enable: Vec<String>,
}

fn main() {
    // The supervisor's own real-time settings are `[supervisor] realtime`; a CLEARANCE_REALTIME
    // inherited from the shell must not apply to it (each stage gets its own from the file).
    // Before any thread exists.
    std::env::remove_var(clearance_runtime::realtime::ENV);
    let args = Args::parse();
    if let Some(path) = &args.check {
        check_only(path, &args.enable);
    }
    let Some(config_path) = args.config else {
        unreachable!("clap requires --config without --check");
    };
    let log_file = match &args.log_file {
        Some(path) => match std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
        {
            Ok(f) => Some(f),
            Err(e) => {
                eprintln!(
                    "clearance-supervisor: cannot open the log file {}: {e}",
                    path.display()
                );
                std::process::exit(ExitCode::Config.code());
            }
        },
        None => None,
    };
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    match &log_file {
        Some(f) => {
            let f = f.try_clone().expect("a file handle clones");
            tracing_subscriber::fmt()
                .with_env_filter(filter)
                .with_writer(std::sync::Mutex::new(f))
                .with_ansi(false)
                .init();
        }
        None => tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .init(),
    }
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    let opts = Options {
        config_path,
        enable: args.enable,
        log_file,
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

/// `--check CONFIG`: report and exit, starting nothing.
fn check_only(path: &std::path::Path, enable: &[String]) -> ! {
    match clearance_supervisor::check::check_file(path, enable) {
        Ok(checked) => {
            let s = &checked.supervisor;
            let topics = s.stages.iter().filter(|st| st.publishes.is_some()).count();
            let stages: Vec<&_> = s.stages.iter().collect();
            let controls: Vec<String> = clearance_supervisor::graph::control_edges(&stages)
                .into_iter()
                .map(|(t, p, r)| format!("{} -> {} ({t})", stages[p].name, stages[r].name))
                .collect();
            let controls = match controls.is_empty() {
                true => String::new(),
                false => format!("; operator control {}", controls.join(", ")),
            };
            println!(
                "{}: ok ({} stages, {topics} topics{controls})",
                path.display(),
                s.stages.len()
            );
            std::process::exit(ExitCode::Ok.code());
        }
        Err(errors) => {
            eprint!("{}", clearance_supervisor::check::render(&errors));
            eprintln!("{}: {} config error(s)", path.display(), errors.len());
            std::process::exit(ExitCode::Config.code());
        }
    }
}
