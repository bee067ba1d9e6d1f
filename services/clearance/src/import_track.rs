//! `clearance import-track`: an NDI Track CSV export plus a joint log of both arms into a
//! recording (docs/recording.md) that the replay backend plays through the pipeline like a live
//! session. The conversion itself, with the live rules for missing, out-of-volume and stale base
//! poses, is [`crate::track_import`]; this module only finds its inputs.

use crate::track_import::import;
use anyhow::{anyhow, Context, Result};
use clap::Args as ClapArgs;
use clearance_hardware::ndi::tracked_base::TrackerConfig;
use std::path::PathBuf;

#[derive(ClapArgs, Debug)]
pub struct Args {
    /// NDI Track CSV export (with "Time [sec]"): robot 1's base marker first, robot 2's second.
    #[arg(long)]
    pub track: PathBuf,
    /// Joint log: t_s,r1_q1..r1_q7,r2_q1..r2_q7 (rad; optional r1_dq1..r2_dq7, rad/s), same host clock.
    #[arg(long)]
    pub joints: PathBuf,
    /// Pipeline TOML whose [kortex.tracker] table holds the two marker calibrations and max_age_ms
    /// (e.g. config/cart.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// The recording to write.
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let path = args.config.display();
    let text = std::fs::read_to_string(&args.config).with_context(|| format!("reading {path}"))?;
    let value: toml::Value =
        toml::from_str(&text).with_context(|| format!("{path}: not valid TOML"))?;
    let tracker = value
        .get("kortex")
        .and_then(|k| k.get("tracker"))
        .cloned()
        .ok_or_else(|| anyhow!("{path}: no [kortex.tracker] table (the marker calibrations)"))?;
    let tracker: TrackerConfig = tracker
        .try_into()
        .with_context(|| format!("{path}: [kortex.tracker]"))?;
    let calibration: [_; 2] = tracker
        .calibration
        .clone()
        .try_into()
        .map_err(|c: Vec<_>| {
            anyhow!(
                "{path}: [kortex.tracker] calibration needs 2 entries (robot 1, robot 2), found {}",
                c.len()
            )
        })?;
    let (samples, without_base) = import(
        &args.track,
        &args.joints,
        calibration,
        tracker.max_age_ms,
        &args.output,
    )?;
    eprintln!(
        "{}: {samples} samples, {without_base} of them without a valid base pose (invalid, FAULT when replayed)",
        args.output.display()
    );
    Ok(())
}
