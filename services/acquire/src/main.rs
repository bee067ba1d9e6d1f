//! clearance-acquire: publishes ArmState on "clearance/arm_state" from a mock scenario, a
//! recorded session, the arms over the Kortex API or ROS 2, optionally recording what it
//! publishes.
//!
//! `clearance-acquire --config pipeline.toml [--record FILE] [--scenario FILE] [--replay FILE]`
//!
//! Its section of the pipeline TOML (all keys optional):
//! ```toml
//! [acquire]
//! backend = "mock"                 # "mock", "replay", "kortex" (real arms: [kortex], docs/hardware.md)
//!                                  # or "ros2" (JointState and tf: [ros2_source], docs/ros2.md)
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
use clearance_config::stages::ros2::Ros2SourceConfig;
use clearance_hardware::kortex::source::{KortexSection, KortexSource};
use clearance_messages::{monotonic_ns, services, ArmState, SourceTimes};
use clearance_recording::{read_recording, RecordedSample, RecordingWriter};
use clearance_ros2::Ros2Source;
use clearance_runtime::pacing::Pacer;
use clearance_runtime::{
    create_node, load_section, load_table, logging, run_source, sleep_until_or, Isolation, Output,
    Shutdown, Source, SourceSummary,
};
use clearance_scenario::{ArmMap, Scenario, ScenarioRun};
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "clearance acquire stage: mock scenarios, replay, Kortex and ROS 2"
)]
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

/// Records what a source publishes (to `record`, when set).
struct Recorder {
    record: Option<RecordingWriter>,
}

impl Recorder {
    /// `t_sources`: the receive times of every arm and the base (the kortex and ros2
    /// backends); without, the sample's acquisition time for all of them.
    fn write(&mut self, s: &ArmState, t_sources: Option<SourceTimes>) -> Result<()> {
        if let Some(r) = &mut self.record {
            r.write(s, t_sources.unwrap_or(SourceTimes::all(s.t_acquired_ns)))?;
        }
        Ok(())
    }
}

/// The mock backend: the scenario's samples on its rate's schedule, scripted pauses included.
struct MockSource<'a> {
    scenario: &'a Scenario,
    /// The scenario's arms the pipeline's arms play ([[arms]]).
    map: ArmMap,
    at_end: AtEnd,
    pacer: Pacer,
    run: ScenarioRun,
    first_seq: u64,
    next: Option<ArmState>,
    recorder: Recorder,
}

impl<'a> MockSource<'a> {
    fn new(scenario: &'a Scenario, map: ArmMap, cfg: &AcquireConfig, recorder: Recorder) -> Self {
        let period_ns = (1e9 / scenario.rate_hz).round() as u64;
        MockSource {
            scenario,
            map,
            at_end: cfg.at_end,
            pacer: Pacer::new(period_ns),
            run: scenario.run(1),
            first_seq: 1,
            next: None,
            recorder,
        }
    }

    /// The next sample of the scenario, from the start again after its end with `repeat`.
    fn take_next(&mut self) -> Option<ArmState> {
        if let Some(s) = self.run.next() {
            return Some(s);
        }
        if self.pacer.late > 0 {
            tracing::info!(
                late = self.pacer.late,
                shifted_ticks = self.pacer.shifted_ticks,
                "ticks published more than one period late (the schedule shifted after each)"
            );
        }
        match self.at_end {
            AtEnd::Repeat => {
                self.first_seq += self.scenario.len();
                self.run = self.scenario.run(self.first_seq);
                self.run.next()
            }
            _ => None,
        }
    }
}

impl Source for MockSource<'_> {
    type Out = ArmState;
    type Error = anyhow::Error;

    fn next_due(&mut self, now_ns: u64) -> Option<u64> {
        let s = self.take_next()?;
        if let Some(pause) = self.scenario.pause_before(s.seq - self.first_seq + 1) {
            tracing::info!(seq = s.seq, ?pause, "scripted pause");
            self.pacer.delay(pause.as_nanos() as u64);
        }
        self.next = Some(s);
        Some(self.pacer.next_due(now_ns))
    }

    fn sample(&mut self, now_ns: u64) -> Result<ArmState> {
        let mut s = self
            .next
            .take()
            .context("a mock sample made before it was due")?;
        s.late_ticks = saturating_u32(self.pacer.late);
        s.t_acquired_ns = now_ns;
        Ok(self.map.apply(&s))
    }

    fn published(&mut self, s: &ArmState) -> Result<()> {
        self.recorder.write(s, None)
    }
}

/// The arms a mock scenario plays for the pipeline file `config`: its `[[arms]]` (the scenario
/// arm of each, fixed bases), or the scenario's own two arms without that table.
fn mock_arms(scenario: &Scenario, config: &Path) -> Result<ArmMap> {
    let arms = clearance_config::load_arms_file(config)?;
    if !arms.declared {
        if scenario.arms != 2 {
            bail!(
                "scenario {:?} has {} arms: declare them in [[arms]] (a file without it has two)",
                scenario.name,
                scenario.arms
            );
        }
        return Ok(ArmMap::all(scenario));
    }
    let fixed: Vec<_> = arms
        .arms
        .iter()
        .map(|a| {
            a.base_xyz.map(|xyz| {
                clearance_scenario::BaseSpec {
                    xyz,
                    rpy: a.base_rpy.unwrap_or_default(),
                }
                .pose()
            })
        })
        .collect();
    ArmMap::new(scenario, &arms.mock_arms(), &fixed)
        .map_err(|e| anyhow::anyhow!("[[arms]] mock_arm: {e}"))
}

/// The replay backend: a recording's samples at their recorded receive times, or fast.
struct ReplaySource {
    samples: Vec<RecordedSample>,
    timing: Timing,
    fast_ns: u64,
    t0: u64,
    i: usize,
    recorder: Recorder,
}

impl Source for ReplaySource {
    type Out = ArmState;
    type Error = anyhow::Error;

    fn next_due(&mut self, _now_ns: u64) -> Option<u64> {
        let r = self.samples.get(self.i)?;
        let first = self.samples[0].t_receive_ns;
        Some(match self.timing {
            Timing::Original => self.t0 + r.t_receive_ns.saturating_sub(first),
            Timing::Fast => self.t0 + self.i as u64 * self.fast_ns,
        })
    }

    fn sample(&mut self, now_ns: u64) -> Result<ArmState> {
        let mut s = self.samples[self.i].state;
        self.i += 1;
        s.t_acquired_ns = now_ns;
        Ok(s)
    }

    fn published(&mut self, s: &ArmState) -> Result<()> {
        self.recorder.write(s, None)
    }
}

fn replay_source(path: &Path, cfg: &AcquireConfig, recorder: Recorder) -> Result<ReplaySource> {
    let samples = read_recording(path)?;
    tracing::info!(file = %path.display(), samples = samples.len(), timing = ?cfg.replay_timing, "replaying");
    if samples.is_empty() {
        bail!("recording {} has no samples", path.display());
    }
    Ok(ReplaySource {
        samples,
        timing: cfg.replay_timing,
        fast_ns: cfg.fast_period_us.max(1) * 1000,
        t0: monotonic_ns(),
        i: 0,
        recorder,
    })
}

/// The kortex backend: the arms' latest readings on the configured rate's schedule.
struct KortexBackend {
    source: KortexSource,
    pacer: Pacer,
    seq: u64,
    /// The receive times of the sample being published, for the recording.
    t_sources: SourceTimes,
    recorder: Recorder,
}

impl Source for KortexBackend {
    type Out = ArmState;
    type Error = anyhow::Error;

    fn next_due(&mut self, now_ns: u64) -> Option<u64> {
        Some(self.pacer.next_due(now_ns))
    }

    /// Dated by its data's time (the oldest arm reading's request, so that the alert judges the
    /// decision's age from its oldest input: docs/hardware.md).
    fn sample(&mut self, now_ns: u64) -> Result<ArmState> {
        let (mut s, sourced) = self.source.sample(self.seq, now_ns);
        self.seq += 1;
        s.late_ticks = saturating_u32(self.pacer.late);
        let now = monotonic_ns();
        s.t_acquired_ns = sourced.t_data_ns.clamp(1, now);
        self.t_sources = sourced.t_sources;
        Ok(s)
    }

    fn published(&mut self, s: &ArmState) -> Result<()> {
        self.recorder.write(s, Some(self.t_sources))
    }
}

fn run_kortex(
    config: &Path,
    out: &Output<ipc::Service, ArmState>,
    recorder: Recorder,
    shutdown: &Shutdown,
) -> Result<(SourceSummary, Recorder)> {
    // The age limit of an arm reading is the staleness limit, read from its one home.
    let staleness_limit_ms = clearance_config::load_alert(config)?.staleness_limit_ms;
    // With [[arms]], each arm's address and base from there (one home).
    let doc = clearance_config::Document::load(config)?;
    let arms = clearance_config::load_arms(&doc)?;
    let section = load_section::<KortexSection>(config, "kortex")?
        .with_staleness_limit(staleness_limit_ms)?
        .with_arms(&arms, &doc)?;
    let source = KortexSource::start(&section)?;
    tracing::info!(rate_hz = section.rate_hz, arms = section.arm_count(), tracker = ?section.tracker.mode, "kortex backend");
    let mut backend = KortexBackend {
        pacer: Pacer::new(source.period.as_nanos() as u64),
        source,
        seq: 1,
        t_sources: SourceTimes::default(),
        recorder,
    };
    let summary = run_source(out, &mut backend, shutdown)?;
    for (i, st) in backend.source.stats().iter().enumerate() {
        tracing::info!(arm = i + 1, ?st, "kortex arm statistics");
    }
    Ok((summary, backend.recorder))
}

/// The ros2 backend: a sample as soon as every arm's topic brought a new JointState, or the
/// held, ageing data after `idle_publish_ms` of silence ([ros2_source] and [[arms]],
/// docs/ros2.md).
struct Ros2Backend {
    source: Ros2Source,
    seq: u64,
    t_sources: SourceTimes,
    recorder: Recorder,
}

impl Source for Ros2Backend {
    type Out = ArmState;
    type Error = anyhow::Error;

    /// Event-driven: due now, and [`Source::sample`] waits for the data.
    fn next_due(&mut self, now_ns: u64) -> Option<u64> {
        Some(now_ns)
    }

    /// Dated by its oldest arm reading's time (header stamp or arrival), as the kortex backend.
    fn sample(&mut self, _now_ns: u64) -> Result<ArmState> {
        let (mut s, sourced) = self.source.next_sample(self.seq)?;
        self.seq += 1;
        s.t_acquired_ns = sourced.t_data_ns.clamp(1, monotonic_ns());
        self.t_sources = sourced.t_sources;
        Ok(s)
    }

    fn published(&mut self, s: &ArmState) -> Result<()> {
        self.recorder.write(s, Some(self.t_sources))
    }
}

fn run_ros2(
    config: &Path,
    out: &Output<ipc::Service, ArmState>,
    recorder: Recorder,
    shutdown: &Shutdown,
) -> Result<(SourceSummary, Recorder)> {
    // The age limit of a reading is the staleness limit, read from its one home (a file that
    // writes another max_age_ms is refused by the table's check, naming both).
    let staleness_limit_ms = clearance_config::load_alert(config)?.staleness_limit_ms;
    let section = load_table::<Ros2SourceConfig>(config)?
        .with_staleness_limit(staleness_limit_ms)
        .map_err(|e| anyhow::anyhow!("[ros2_source] {e}"))?;
    // The arms: [ros2_source]'s two in a file without [[arms]], else each [[arms]] entry's.
    let doc = clearance_config::Document::load(config)?;
    let plan =
        clearance_config::stages::ros2::ros2_arms(&doc, &clearance_config::load_arms(&doc)?)?;
    let source = Ros2Source::start(&section, &plan)?;
    tracing::info!(domain_id = source.domain_id(), "ros2 backend");
    let mut backend = Ros2Backend {
        source,
        seq: 1,
        t_sources: SourceTimes::default(),
        recorder,
    };
    let summary = run_source(out, &mut backend, shutdown)?;
    tracing::info!(stats = ?backend.source.stats, "ros2 input statistics");
    Ok((summary, backend.recorder))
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
        Backend::Replay | Backend::Kortex | Backend::Ros2 => None,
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
    let recorder = Recorder { record };
    let (summary, recorder) = match (&scenario, cfg.backend) {
        (Some(s), _) => {
            tracing::info!(scenario = %s.name, rate_hz = s.rate_hz, samples = s.len(), "mock backend");
            let map = mock_arms(s, &args.config)?;
            tracing::info!(arms = map.count(), "mock arms");
            let mut source = MockSource::new(s, map, &cfg, recorder);
            (run_source(&out, &mut source, &shutdown)?, source.recorder)
        }
        (None, Backend::Kortex) => run_kortex(&args.config, &out, recorder, &shutdown)?,
        (None, Backend::Ros2) => run_ros2(&args.config, &out, recorder, &shutdown)?,
        (None, _) => {
            let path = cfg
                .replay
                .as_ref()
                .context("[acquire] backend = \"replay\" needs replay = \"<file>\" or --replay")?;
            let path = clearance_runtime::config::resolve_path(path, &args.config);
            let mut source = replay_source(&path, &cfg, recorder)?;
            (run_source(&out, &mut source, &shutdown)?, source.recorder)
        }
    };
    if let Some(r) = recorder.record {
        r.finish()?;
    }
    tracing::info!(published = summary.published, "acquire done");
    if cfg.at_end == AtEnd::Idle {
        while !shutdown.requested() {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    Ok(())
}
