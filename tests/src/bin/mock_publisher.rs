//! The design's mock publisher: a stand-in stage that publishes valid ArmState samples (seq 1..=N)
//! at a fixed rate on the pipeline's arm_state topic, then exits 0. It lets the supervision tests
//! run without the real stages; it reads the same pipeline file (`--config`) for its isolation.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Parser;
use clearance_messages::{monotonic_ns, services, ArmState, SourceKind, Stage};
use clearance_supervisor::iox::{self, Isolation};

#[derive(Parser)]
struct Args {
    #[arg(long)]
    config: PathBuf,
    /// Samples per second.
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Samples to publish before exiting 0 (0: until SIGTERM).
    #[arg(long, default_value_t = 0)]
    samples: u64,
    /// Fall silent (alive, publishing nothing) after this many samples...
    #[arg(long, default_value_t = 0)]
    pause_after: u64,
    /// ...for this many milliseconds, then go on.
    #[arg(long, default_value_t = 0)]
    pause_ms: u64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))?;
    let cfg = Isolation::from_pipeline_file(&args.config)?.iceoryx_config()?;
    let node = iox::create_node("mock-publisher", &cfg)?;
    let out = iox::announce::<ArmState>(&node, services::ARM_STATE)?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let mut start = Instant::now();
    let mut seq = 0u64;
    while !stop.load(Ordering::SeqCst) && (args.samples == 0 || seq < args.samples) {
        if args.pause_ms > 0 && seq == args.pause_after && seq > 0 {
            std::thread::sleep(Duration::from_millis(args.pause_ms));
            start += Duration::from_millis(args.pause_ms);
        }
        seq += 1;
        let next = start + period.mul_f64(seq as f64);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.q = [0.0; 28];
        s.dq = [0.0; 28];
        s.bases[1].position = [0.8, 0.0, 0.0];
        s.validate(true);
        s.t_acquired_ns = monotonic_ns();
        s.stamps.set(Stage::Acquire, monotonic_ns());
        out.send(s)?;
    }
    Ok(())
}
