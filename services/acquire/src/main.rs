//! clearance-acquire: publishes ArmState on "clearance/arm_state" from a mock scenario or a
//! recorded session, optionally recording what it publishes.
//!
//! `clearance-acquire --config pipeline.toml [--record FILE] [--scenario FILE] [--replay FILE]`
//!
//! Its section of the pipeline TOML (all keys optional):
//! ```toml
//! [acquire]
//! backend = "mock"                 # "mock", "replay" or "kortex" (real arms: [kortex], docs/hardware.md)
//! scenario = "config/scenarios/approach.toml"   # mock: the script (relative: from the CWD, the config's folder or its parent)
//! rate_hz = 1000                   # mock: overrides the scenario's rate
//! replay = "session.csv"           # replay: a recording (docs/recording.md)
//! replay_timing = "original"       # replay: "original" (recorded receive times) or "fast"
//! fast_period_us = 100             # replay fast: minimum period, so subscriber buffers never overflow
//! record = ""                      # record every published sample to this file ("" = off)
//! wait_for_subscribers = 0         # wait for this many ArmState subscribers before the first sample
//!                                  # (under the supervisor: at least every reader it started)
//! subscriber_wait_ms = 10000       # ... at most this long (then start anyway, with a warning)
//! start_delay_ms = 0               # sleep before the first sample
//! at_end = "exit"                  # after the last sample: "exit", "repeat" (seq continues) or "idle"
//! ```
//! Exit codes: 0 done or stopped by SIGINT/SIGTERM, 1 error (config, file, iceoryx2).

use anyhow::{bail, Context, Result};
use clap::Parser;
use clearance_config::stages::acquire::{AcquireConfig, AtEnd, Backend, Timing};
use clearance_hardware::kortex::source::{KortexSection, KortexSource, Sourced};
use clearance_messages::{monotonic_ns, services, ArmState};
use clearance_recording::{read_recording, RecordingWriter};
use clearance_runtime::pacing::{sleep_until_or, Pacer};
use clearance_runtime::{create_node, load_section, logging, Isolation, Output, Shutdown};
use clearance_scenario::Scenario;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(version, about = "clearance acquire stage: mock scenarios and replay")]
struct Args {
    /// The pipeline TOML; this stage reads [acquire] and [isolation].
    #[arg(long)]
    config: PathBuf,
    /// Record every published sample to FILE (overrides [acquire] record).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Mock scenario file (overrides [acquire] scenario and selects the mock backend).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Recording to replay (overrides [acquire] replay and selects the replay backend).
    #[arg(long)]
    replay: Option<PathBuf>,
}

/// Publishes samples and records them.
struct Sink {
    out: Output<ipc::Service, ArmState>,
    record: Option<RecordingWriter>,
    published: u64,
}

impl Sink {
    fn publish(&mut self, s: ArmState) -> Result<()> {
        self.publish_with_sources(s, None)
    }

    /// Publish; with `sourced` (the kortex backend), the sample is dated by its data's time
    /// (the oldest arm reading's request, so that the alert judges the decision's age from its
    /// oldest input: docs/hardware.md) and the recording gets the receive times of arm 1, arm 2
    /// and the base; without, the publish time for all of them.
    fn publish_with_sources(&mut self, mut s: ArmState, sourced: Option<Sourced>) -> Result<()> {
        let now = monotonic_ns();
        s.t_acquired_ns = sourced.map_or(now, |x| x.t_data_ns.clamp(1, now));
        let t_sources = sourced.map(|x| x.t_sources_ns);
        s.stamps = Default::default();
        s.stamps.acquire_ns = monotonic_ns();
        self.out.publish(s)?;
        self.published += 1;
        if let Some(r) = &mut self.record {
            r.write(&s, t_sources.unwrap_or([s.t_acquired_ns; 3]))?;
        }
        Ok(())
    }
}

fn run_mock(
    scenario: &Scenario,
    cfg: &AcquireConfig,
    sink: &mut Sink,
    shutdown: &Shutdown,
) -> Result<()> {
    let period_ns = (1e9 / scenario.rate_hz).round() as u64;
    let mut pacer = Pacer::new(period_ns);
    let stop = || shutdown.requested();
    let mut first_seq = 1;
    loop {
        for mut s in scenario.run(first_seq) {
            if let Some(pause) = scenario.pause_before(s.seq - first_seq + 1) {
                tracing::info!(seq = s.seq, ?pause, "scripted pause");
                pacer.delay(pause.as_nanos() as u64);
            }
            if !pacer.wait(stop) {
                return Ok(());
            }
            s.late_ticks = saturating_u32(pacer.late);
            sink.publish(s)?;
        }
        if pacer.late > 0 {
            tracing::info!(
                late = pacer.late,
                shifted_ticks = pacer.shifted_ticks,
                "ticks published more than one period late (the schedule shifted after each)"
            );
        }
        match cfg.at_end {
            AtEnd::Repeat => first_seq += scenario.len(),
            _ => return Ok(()),
        }
    }
}

fn run_replay(
    path: &Path,
    cfg: &AcquireConfig,
    sink: &mut Sink,
    shutdown: &Shutdown,
) -> Result<()> {
    let samples = read_recording(path)?;
    tracing::info!(file = %path.display(), samples = samples.len(), timing = ?cfg.replay_timing, "replaying");
    let Some(first) = samples.first() else {
        bail!("recording {} has no samples", path.display());
    };
    let stop = || shutdown.requested();
    let t0 = monotonic_ns();
    let fast_ns = cfg.fast_period_us.max(1) * 1000;
    for (i, r) in samples.iter().enumerate() {
        let due = match cfg.replay_timing {
            Timing::Original => t0 + r.t_receive_ns.saturating_sub(first.t_receive_ns),
            Timing::Fast => t0 + i as u64 * fast_ns,
        };
        if !sleep_until_or(due, stop) {
            return Ok(());
        }
        sink.publish(r.state)?;
    }
    Ok(())
}

fn run_kortex(config: &Path, sink: &mut Sink, shutdown: &Shutdown) -> Result<()> {
    let section: KortexSection = load_section(config, "kortex")?;
    let source = KortexSource::start(&section)?;
    tracing::info!(rate_hz = section.rate_hz, tracker = ?section.tracker.mode, "kortex backend");
    let mut pacer = Pacer::new(source.period.as_nanos() as u64);
    let stop = || shutdown.requested();
    let mut seq = 1;
    while pacer.wait(stop) {
        let (mut s, sourced) = source.sample(seq, monotonic_ns());
        s.late_ticks = saturating_u32(pacer.late);
        sink.publish_with_sources(s, Some(sourced))?;
        seq += 1;
    }
    for (i, st) in source.stats().iter().enumerate() {
        tracing::info!(arm = i + 1, ?st, "kortex arm statistics");
    }
    Ok(())
}

fn saturating_u32(v: u64) -> u32 {
    v.min(u64::from(u32::MAX)) as u32
}

fn main() {
    let args = Args::parse();
    logging::init("acquire");
    match run(&args) {
        Ok(()) => {}
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("clearance-acquire: error: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let mut cfg: AcquireConfig = load_section(&args.config, "acquire")?;
    if let Some(r) = &args.record {
        cfg.record = Some(r.clone());
    }
    if let Some(s) = &args.scenario {
        cfg.scenario = Some(s.clone());
        cfg.backend = Backend::Mock;
    }
    if let Some(r) = &args.replay {
        cfg.replay = Some(r.clone());
        cfg.backend = Backend::Replay;
    }
    let scenario = match cfg.backend {
        Backend::Mock => {
            let path = cfg.scenario.as_ref().context(
                "[acquire] backend = \"mock\" needs scenario = \"<file>\" or --scenario",
            )?;
            let mut s =
                Scenario::load(&clearance_runtime::config::resolve_path(path, &args.config))?;
            if let Err(e) = cfg.check_rate() {
                bail!("[acquire] {e}");
            }
            if let Some(rate) = cfg.rate_hz {
                s.rate_hz = rate;
            }
            Some(s)
        }
        Backend::Replay | Backend::Kortex => None,
    };

    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("acquire", &iso.iox_config()?)?;
    let out = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE)?;
    let record = match &cfg.record {
        Some(p) if !p.as_os_str().is_empty() => Some(RecordingWriter::create(p)?),
        _ => None,
    };
    // The start gate: every reader of ArmState listens before the first sample (the recorder
    // too, when the run has one: the supervisor announces how many it started).
    let announced = std::env::var(clearance_config::stages::acquire::READERS_ENV).ok();
    let wanted = cfg.subscribers_to_wait_for(announced.as_deref());
    if wanted > 0
        && !out.wait_for_subscribers(wanted, Duration::from_millis(cfg.subscriber_wait_ms))
    {
        tracing::warn!(
            wanted,
            have = out.subscribers(),
            "starting without all subscribers"
        );
    }
    if cfg.start_delay_ms > 0 {
        let due = monotonic_ns() + cfg.start_delay_ms * 1_000_000;
        sleep_until_or(due, || shutdown.requested());
    }
    let mut sink = Sink {
        out,
        record,
        published: 0,
    };
    match (&scenario, cfg.backend) {
        (Some(s), _) => {
            tracing::info!(scenario = %s.name, rate_hz = s.rate_hz, samples = s.len(), "mock backend");
            run_mock(s, &cfg, &mut sink, &shutdown)?
        }
        (None, Backend::Kortex) => run_kortex(&args.config, &mut sink, &shutdown)?,
        (None, _) => {
            let path = cfg
                .replay
                .as_ref()
                .context("[acquire] backend = \"replay\" needs replay = \"<file>\" or --replay")?;
            run_replay(
                &clearance_runtime::config::resolve_path(path, &args.config),
                &cfg,
                &mut sink,
                &shutdown,
            )?
        }
    }
    if let Some(r) = sink.record.take() {
        r.finish()?;
    }
    tracing::info!(published = sink.published, "acquire done");
    if cfg.at_end == AtEnd::Idle {
        while !shutdown.requested() {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    Ok(())
}
