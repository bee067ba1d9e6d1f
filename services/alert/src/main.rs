//! clearance-alert: the alert stage of the clearance pipeline (docs/alert.md).

mod convert;
mod live;
mod pause;

use anyhow::Result;
use clap::Parser;
use clearance_alert::{AlertConfig, SoundKind, StatusMode};
use clearance_runtime::{create_node, logging, Isolation, Shutdown};
use iceoryx2::prelude::ipc;
use std::path::PathBuf;

/// Fuses the analytical and neural clearance into SAFE / WARNING / FAULT and publishes Alert.
#[derive(Parser, Debug)]
#[command(name = "clearance-alert", version)]
struct Args {
    /// The pipeline TOML; this stage reads `[alert]` and `[isolation]` (defaults without it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override `event_log`: where the JSONL transition log goes. Without it, the environment
    /// variable CLEARANCE_RUN_DIR (a folder of this run's own, set by scripts/demo) puts the
    /// configured log file into that folder.
    #[arg(long)]
    event_log: Option<PathBuf>,
    /// Override `sound`: null, wav or device.
    #[arg(long, value_parser = parse_sound)]
    sound: Option<SoundKind>,
    /// Override `sound_dir` (the WAV sink's folder).
    #[arg(long)]
    sound_dir: Option<PathBuf>,
    /// Override `status`: auto, plain or off.
    #[arg(long, value_parser = parse_status)]
    status: Option<StatusMode>,
    /// Play one burst of the medium priority signal (WARNING), then of the high (FAULT,
    /// contact), through the configured sink and exit (non-zero when none could be sounded).
    #[arg(long)]
    sound_test: bool,
    /// Pause the running alert stage's alarm sound for SECONDS (0: `[alert] audio_pause_s`,
    /// 2 minutes by default; at most `audio_pause_max_s`), say what it answered and exit: the
    /// status-line terminal's audio pause. The display keeps showing the alarm; a higher
    /// priority or contact sounds at once. Exit 1 when no alert stage answers.
    #[arg(long, value_name = "SECONDS")]
    pause: Option<u32>,
}

fn parse_sound(s: &str) -> Result<SoundKind, String> {
    match s {
        "null" => Ok(SoundKind::Null),
        "wav" => Ok(SoundKind::Wav),
        "device" => Ok(SoundKind::Device),
        _ => Err(format!("{s:?}: expected null, wav or device")),
    }
}

fn parse_status(s: &str) -> Result<StatusMode, String> {
    match s {
        "auto" => Ok(StatusMode::Auto),
        "plain" => Ok(StatusMode::Plain),
        "off" => Ok(StatusMode::Off),
        _ => Err(format!("{s:?}: expected auto, plain or off")),
    }
}

/// The configured event log's file name inside the run's folder.
fn in_run_dir(dir: &std::ffi::OsStr, log: &std::path::Path) -> PathBuf {
    let name = log
        .file_name()
        .map_or_else(|| "alert-events.jsonl".into(), |n| n.to_owned());
    PathBuf::from(dir).join(name)
}

fn main() -> Result<()> {
    let args = Args::parse();
    logging::init("alert");
    let (mut config, isolation) = match &args.config {
        Some(path) => {
            // Strict, as the supervisor checks it: unknown tables and keys are errors.
            let doc = clearance_config::Document::load(path)?;
            doc.check_tables(clearance_config::TABLES)?;
            let config = clearance_config::check_alert(&doc)?;
            (config, Isolation::load(path)?)
        }
        None => (AlertConfig::default(), Isolation::default().with_env()),
    };
    if let Some(p) = args.event_log {
        config.event_log = Some(p);
    } else if let Some(dir) = std::env::var_os("CLEARANCE_RUN_DIR").filter(|d| !d.is_empty()) {
        config.event_log = config.event_log.map(|log| in_run_dir(&dir, &log));
    }
    if let Some(s) = args.sound {
        config.sound = s;
    }
    if let Some(d) = args.sound_dir {
        config.sound_dir = d;
    }
    if let Some(s) = args.status {
        config.status = s;
    }
    if args.sound_test {
        match clearance_alert::sound::sound_test(config.sound, &config.sound_dir) {
            Ok(lines) => lines.iter().for_each(|line| println!("{line}")),
            Err(e) => {
                eprintln!("clearance-alert --sound-test: {e}");
                std::process::exit(1);
            }
        }
        return Ok(());
    }
    if let Some(seconds) = args.pause {
        match pause::request(&isolation, seconds) {
            Ok(line) => println!("{line}"),
            Err(e) => {
                eprintln!("clearance-alert --pause: {e:#}");
                std::process::exit(1);
            }
        }
        return Ok(());
    }
    let shutdown = Shutdown::on_signals()?;
    let node = create_node::<ipc::Service>("alert", &isolation.iox_config()?)?;
    live::run(&node, config, &shutdown)?;
    Ok(())
}
