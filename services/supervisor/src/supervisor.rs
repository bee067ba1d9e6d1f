//! The supervisor's run: start the stages, react to exits, topic deadlines, budgets and signals,
//! publish Health, restart with backoff, stop in order, summarise.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clearance_messages::health::fault;
use clearance_messages::{services, Health, InputStatus, StageHealth, StageStatus, MAX_STAGES};
use iceoryx2::prelude::*;

use crate::children::{self, Exit, Reaper};
use crate::config::{resolve_binary, StageConfig, SupervisorConfig};
use crate::deadline::TopicDeadlines;
use crate::exit_code::ExitCode;
use crate::iox::{self, Announce, Isolation};
use crate::monitor::{open_topic, Topic};
use crate::restart::{Decision, Restarter};
use crate::summary::{StageSummary, StopReason, Summary};

/// Service the reaper and the signal handler notify to wake the main loop at once.
const WAKE_SERVICE: &str = "clearance/supervisor_wake";
/// A stage that has published nothing this long after a (re)start counts as silent.
const STARTUP_GRACE: Duration = Duration::from_secs(5);
/// After a restart, the input of the stages downstream shows "recovered" this long.
const RECOVERED_FOR: Duration = Duration::from_secs(1);
const NODE_CHECK_PERIOD: Duration = Duration::from_millis(2);

struct StageRun {
    cfg: StageConfig,
    binary: PathBuf,
    pid: Option<u32>,
    status: StageStatus,
    started_at: Instant,
    restart_due: Option<Instant>,
    restarter: Restarter,
    restarts: u32,
    crashes: u32,
    last_exit: Option<String>,
    /// Fault bits that persist until the stage publishes again after a (re)start.
    sticky: u32,
    /// Budget fault bits seen since the last tick.
    budget_bits: u32,
    output_silent: bool,
    flowing_since_start: bool,
    budget_violations: u64,
    deadline_misses: u64,
    recovered_until: Option<Instant>,
    /// Samples on its output since the last tick, and the rate they gave.
    period_samples: u64,
    rate_hz: f32,
    /// Indices of the stages whose topics this stage reads.
    inputs: Vec<usize>,
    topic: Option<usize>,
}

/// What woke the main loop.
enum Wake {
    /// The watch period: drain the topics, check their deadlines.
    Watch,
    Tick,
    Notified,
}

pub struct Options {
    pub config_path: PathBuf,
    /// Stages listed with `enabled = false` to start in this run.
    pub enable: Vec<String>,
    /// Where the stages' logs (their stderr) go; inherited when None. The supervisor's own log
    /// is set up by the caller.
    pub log_file: Option<std::fs::File>,
    pub max_seconds: Option<f64>,
    pub summary_json: Option<PathBuf>,
}

/// Runs the pipeline; returns the summary and the process exit code.
pub fn run(opts: Options) -> Result<(Summary, ExitCode), (anyhow::Error, ExitCode)> {
    // Every table, key and the stage graph, before anything starts: a config error is exit 2
    // here, never a stage that fails at its start and is restarted until the limit (exit 3).
    let cfg = crate::check::check_file(&opts.config_path, &opts.enable)
        .map_err(|errors| {
            (
                anyhow!(
                    "{} config error(s):\n{}",
                    errors.len(),
                    crate::check::render(&errors).trim_end()
                ),
                ExitCode::Config,
            )
        })?
        .supervisor;
    let iso =
        Isolation::from_pipeline_file(&opts.config_path).map_err(|e| (e, ExitCode::Config))?;
    let iox_cfg = iso.iceoryx_config().map_err(|e| (e, ExitCode::Config))?;
    let config_path = std::fs::canonicalize(&opts.config_path)
        .with_context(|| format!("{}", opts.config_path.display()))
        .map_err(|e| (e, ExitCode::Config))?;
    let own_exe = std::env::current_exe().map_err(|e| {
        (
            anyhow!("cannot find my own executable: {e}"),
            ExitCode::Internal,
        )
    })?;
    let mut stages = Vec::new();
    for s in &cfg.stages {
        let binary = resolve_binary(&s.binary, &own_exe);
        if !binary.is_file() {
            return Err((
                anyhow!(
                    "stage {}: binary {} not found (build it: cargo build --release -p <its package>)",
                    s.name,
                    binary.display()
                ),
                ExitCode::SpawnFailed,
            ));
        }
        stages.push(binary);
    }
    let mut sup = Supervisor::new(cfg, opts, config_path, stages, iso, iox_cfg)
        .map_err(|e| (e, ExitCode::Ipc))?;
    sup.run()
}

struct Supervisor {
    cfg: SupervisorConfig,
    opts: Options,
    config_path: PathBuf,
    iox_cfg: iceoryx2::config::Config,
    iso: Isolation,
    stages: Vec<StageRun>,
    health_seq: u64,
    health_dirty: bool,
    started: Instant,
    last_tick: Instant,
    last_node_check: Option<Instant>,
}

impl Supervisor {
    fn new(
        cfg: SupervisorConfig,
        opts: Options,
        config_path: PathBuf,
        binaries: Vec<PathBuf>,
        iso: Isolation,
        iox_cfg: iceoryx2::config::Config,
    ) -> Result<Self> {
        let publishes: Vec<Option<String>> =
            cfg.stages.iter().map(|s| s.publishes.clone()).collect();
        let stages = cfg
            .stages
            .iter()
            .zip(binaries)
            .map(|(s, binary)| StageRun {
                inputs: s
                    .inputs
                    .iter()
                    .filter_map(|topic| {
                        publishes
                            .iter()
                            .position(|p| p.as_deref() == Some(topic.as_str()))
                    })
                    .collect(),
                cfg: s.clone(),
                binary,
                pid: None,
                status: StageStatus::Starting,
                started_at: Instant::now(),
                restart_due: None,
                restarter: Restarter::new(s.restart.clone()),
                restarts: 0,
                crashes: 0,
                last_exit: None,
                sticky: 0,
                budget_bits: 0,
                output_silent: false,
                flowing_since_start: false,
                budget_violations: 0,
                deadline_misses: 0,
                recovered_until: None,
                period_samples: 0,
                rate_hz: 0.0,
                topic: None,
            })
            .collect();
        Ok(Self {
            cfg,
            opts,
            config_path,
            iox_cfg,
            iso,
            stages,
            health_seq: 0,
            health_dirty: true,
            started: Instant::now(),
            last_tick: Instant::now(),
            last_node_check: None,
        })
    }

    fn run(&mut self) -> Result<(Summary, ExitCode), (anyhow::Error, ExitCode)> {
        let ipc = |e: anyhow::Error| (e, ExitCode::Ipc);
        // Before any thread exists, so that the reaper and waker threads inherit it.
        for w in children::apply_realtime(std::process::id(), &self.cfg.realtime) {
            tracing::warn!("supervisor: {w}; running with normal scheduling");
        }
        let removed = iox::remove_stale_nodes(&self.iox_cfg);
        if removed > 0 {
            tracing::info!("removed the stale iceoryx2 resources of {removed} dead node(s) from an earlier run");
        }
        let node = iox::create_node("supervisor", &self.iox_cfg).map_err(ipc)?;
        let health: Announce<Health> = iox::announce(&node, services::HEALTH).map_err(ipc)?;

        // The topics are drained every watch period, not on each sample: a listener would make
        // every publish wake the supervisor, which then competes with the stages for a core.
        let mut topics: Vec<Box<dyn Topic>> = Vec::new();
        for (i, s) in self.cfg.stages.iter().enumerate() {
            if let Some(topic) = &s.publishes {
                let t = open_topic(&node, i, s, topic, &self.cfg.budgets).map_err(ipc)?;
                self.stages[i].topic = Some(topics.len());
                topics.push(t);
            }
        }

        // The wake path: the reaper thread and the signal handler ask a waker thread to notify.
        let wake_listener = node
            .service_builder(&WAKE_SERVICE.try_into().map_err(|e| ipc(anyhow!("{e:?}")))?)
            .event()
            .open_or_create()
            .map_err(|e| ipc(anyhow!("cannot create {WAKE_SERVICE}: {e:?}")))?
            .listener_builder()
            .create()
            .map_err(|e| ipc(anyhow!("cannot listen on {WAKE_SERVICE}: {e:?}")))?;
        let (wake_tx, wake_rx) = crossbeam::channel::unbounded::<WakeMsg>();
        let waker = Waker::spawn(self.iox_cfg.clone(), wake_tx.clone(), wake_rx).map_err(ipc)?;
        let stop_requested = Arc::new(AtomicBool::new(false));
        {
            let stop = stop_requested.clone();
            let tx = wake_tx.clone();
            ctrlc::set_handler(move || {
                stop.store(true, Ordering::SeqCst);
                let _ = tx.send(WakeMsg::Wake);
            })
            .map_err(|e| {
                (
                    anyhow!("cannot install the Ctrl-C/SIGTERM handler: {e}"),
                    ExitCode::Internal,
                )
            })?;
        }
        let reaper_tx = wake_tx.clone();
        let (reaper, exits) = Reaper::start(move || {
            let _ = reaper_tx.send(WakeMsg::Wake);
        });

        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| ipc(anyhow!("cannot create the WaitSet: {e:?}")))?;
        let wake_guard = ws
            .attach_notification(&wake_listener)
            .map_err(|e| ipc(anyhow!("WaitSet: {e:?}")))?;
        let tick_guard = ws
            .attach_interval(self.cfg.tick())
            .map_err(|e| ipc(anyhow!("WaitSet: {e:?}")))?;
        let watch_guard = ws
            .attach_interval(self.cfg.watch())
            .map_err(|e| ipc(anyhow!("WaitSet: {e:?}")))?;
        let mut deadlines = TopicDeadlines::new(
            topics
                .iter()
                .map(|t| Duration::from_millis(self.stages[t.stage_index()].cfg.deadline_ms))
                .collect(),
            Instant::now(),
        );

        for i in 0..self.stages.len() {
            if let Err(e) = self.start_stage(i, &reaper) {
                self.stop_all(&exits, &mut topics);
                return Err((e, ExitCode::SpawnFailed));
            }
        }
        self.started = Instant::now();
        let max_seconds = self.opts.max_seconds.unwrap_or(self.cfg.max_seconds);
        let run_until =
            (max_seconds > 0.0).then(|| self.started + Duration::from_secs_f64(max_seconds));

        let mut stop_reason = None;
        let mut drain_until: Option<Instant> = None;
        let mut gave_up = None;
        let mut wakes = Vec::new();
        while stop_reason.is_none() {
            let now = Instant::now();
            let mut timeout = self.cfg.tick();
            if self
                .stages
                .iter()
                .any(|s| s.pid.is_some() && s.status != StageStatus::Alive)
            {
                timeout = timeout.min(NODE_CHECK_PERIOD);
            }
            for s in &self.stages {
                if let Some(due) = s.restart_due {
                    timeout = timeout.min(due.saturating_duration_since(now));
                }
            }
            if let Some(d) = drain_until {
                timeout = timeout.min(d.saturating_duration_since(now));
            }
            wakes.clear();
            ws.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&wake_guard) {
                        wakes.push(Wake::Notified);
                    } else if id.has_event_from(&tick_guard) {
                        wakes.push(Wake::Tick);
                    } else if id.has_event_from(&watch_guard) {
                        wakes.push(Wake::Watch);
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| ipc(anyhow!("WaitSet wait: {e:?}")))?;

            let now = Instant::now();
            let mut tick = false;
            let mut watch = false;
            for w in wakes.drain(..) {
                match w {
                    Wake::Notified => {
                        let _ = wake_listener.try_wait(|_| {});
                    }
                    Wake::Tick => tick = true,
                    Wake::Watch => watch = true,
                }
            }
            if watch || tick {
                for (ti, topic) in topics.iter_mut().enumerate() {
                    let fresh = self.on_samples(topic.as_mut(), now);
                    if deadlines.missed(ti, fresh, now) {
                        self.on_deadline(topic.as_mut(), now, drain_until.is_some());
                    }
                }
            }
            while let Ok(exit) = exits.try_recv() {
                if let Some(r) = self.on_exit(exit, now, drain_until.is_some()) {
                    match r {
                        ExitOutcome::Finished => {
                            tracing::info!(
                                "scenario finished; draining for {} ms",
                                self.cfg.drain_ms
                            );
                            drain_until
                                .get_or_insert(now + Duration::from_millis(self.cfg.drain_ms));
                        }
                        ExitOutcome::GaveUp(name) => {
                            gave_up = Some(name);
                            stop_reason = Some(StopReason::GaveUp);
                        }
                    }
                }
            }
            for i in 0..self.stages.len() {
                if self.stages[i].restart_due.is_some_and(|due| due <= now) && drain_until.is_none()
                {
                    self.stages[i].restart_due = None;
                    if let Err(e) = self.start_stage(i, &reaper) {
                        tracing::error!("{e:#}");
                        self.stages[i].sticky |= fault::START_FAILED;
                        self.stages[i].status = StageStatus::Dead;
                        self.health_dirty = true;
                    }
                }
            }
            if stop_requested.load(Ordering::SeqCst) {
                stop_reason = Some(StopReason::Signal);
            }
            if run_until.is_some_and(|t| now >= t) {
                stop_reason.get_or_insert(StopReason::MaxSeconds);
            }
            if drain_until.is_some_and(|t| now >= t) {
                stop_reason.get_or_insert(StopReason::Finished);
            }
            if tick {
                self.on_tick(&topics, now);
            }
            self.check_started(now);
            // No Health while draining: the finished source is not a fault and must not look like one.
            if drain_until.is_none() && (tick || self.health_dirty) {
                self.publish_health(&health, &topics);
            }
            if tick {
                for s in &mut self.stages {
                    s.budget_bits = 0;
                }
            }
        }
        let reason = stop_reason.expect("loop ends with a reason");
        tracing::info!("stopping the pipeline ({reason:?})");
        // What the alert decided while the pipeline ran (stopping it makes its input go silent,
        // which is rightly a FAULT but no fault of the run).
        let now = Instant::now();
        for t in topics.iter_mut() {
            let _ = self.on_samples(t.as_mut(), now);
        }
        let faults_while_running = topics
            .iter()
            .find_map(|t| t.counters().alerts.as_ref().map(|a| a.faults_entered));
        self.stop_all(&exits, &mut topics);
        // Take the last samples in flight into the counts.
        let now = Instant::now();
        for t in topics.iter_mut() {
            let _ = self.on_samples(t.as_mut(), now);
        }
        drop(reaper);
        drop(watch_guard);
        drop(tick_guard);
        drop(wake_guard);
        drop(ws);
        drop(waker);
        let mut summary = self.summary(&topics, reason, gave_up.clone());
        summary.faults_entered_while_running = faults_while_running;
        drop(topics);
        drop(wake_listener);
        drop(health);
        drop(node);
        iox::remove_stale_nodes(&self.iox_cfg);
        iox::remove_prefix_leftovers(&self.iso, &self.iox_cfg);
        let code = if gave_up.is_some() {
            ExitCode::GaveUp
        } else {
            ExitCode::Ok
        };
        Ok((summary, code))
    }

    fn start_stage(&mut self, i: usize, reaper: &Reaper) -> Result<()> {
        let s = &mut self.stages[i];
        let log = self.opts.log_file.as_ref();
        let pid =
            children::spawn(&s.cfg, &s.binary, &self.config_path, log).with_context(|| {
                format!("stage {}: cannot start {}", s.cfg.name, s.binary.display())
            })?;
        reaper.child_started();
        for w in children::apply_realtime(pid, &s.cfg.realtime) {
            tracing::warn!(stage = s.cfg.name, "{w}; running with normal scheduling");
        }
        tracing::info!(stage = s.cfg.name, pid, "started");
        s.pid = Some(pid);
        s.started_at = Instant::now();
        s.flowing_since_start = false;
        s.status = if s.restarts > 0 {
            StageStatus::Restarting
        } else {
            StageStatus::Starting
        };
        self.health_dirty = true;
        Ok(())
    }

    /// Takes a topic's waiting samples; returns whether there were any.
    fn on_samples(&mut self, topic: &mut dyn Topic, now: Instant) -> bool {
        let d = topic.drain(now);
        if d.samples == 0 {
            return false;
        }
        let s = &mut self.stages[topic.stage_index()];
        s.period_samples += d.samples;
        if d.hop_over_budget > 0 {
            s.budget_bits |= fault::HOP_BUDGET;
            s.budget_violations += d.hop_over_budget;
        }
        if d.end_to_end_over_budget > 0 {
            s.budget_bits |= fault::END_TO_END_BUDGET;
            s.budget_violations += d.end_to_end_over_budget;
        }
        if d.lost > 0 {
            tracing::warn!(
                topic = topic.counters().topic,
                lost = d.lost,
                "sequence gap"
            );
        }
        if s.output_silent {
            s.output_silent = false;
            self.health_dirty = true;
        }
        if !s.flowing_since_start && s.pid.is_some() {
            s.flowing_since_start = true;
            s.status = StageStatus::Alive;
            // Fresh data from the restarted stage: its crash is over.
            if s.sticky != 0 {
                tracing::info!(stage = s.cfg.name, "publishing again");
                s.sticky = 0;
                s.recovered_until = Some(now + RECOVERED_FOR);
            }
            self.health_dirty = true;
        }
        true
    }

    fn on_deadline(&mut self, topic: &mut dyn Topic, now: Instant, draining: bool) {
        let i = topic.stage_index();
        // Silence caused upstream is the upstream stage's miss, not this one's.
        let input_silent = self.stages[i].inputs.iter().any(|&u| {
            let up = &self.stages[u];
            up.output_silent || !up.flowing_since_start || up.pid.is_none()
        });
        let s = &mut self.stages[i];
        let expected = s.pid.is_some()
            && (s.flowing_since_start || now.duration_since(s.started_at) > STARTUP_GRACE);
        if draining || !expected || input_silent {
            return;
        }
        s.deadline_misses += 1;
        topic.counters_mut().deadline_misses += 1;
        if !s.output_silent {
            tracing::warn!(
                stage = s.cfg.name,
                topic = topic.counters().topic,
                deadline_ms = s.cfg.deadline_ms,
                "topic missed its deadline"
            );
            s.output_silent = true;
            self.health_dirty = true;
        }
    }

    fn on_exit(&mut self, exit: Exit, now: Instant, draining: bool) -> Option<ExitOutcome> {
        let i = self.stages.iter().position(|s| s.pid == Some(exit.pid))?;
        let s = &mut self.stages[i];
        s.pid = None;
        s.last_exit = Some(exit.kind.to_string());
        self.health_dirty = true;
        if exit.kind.clean() && s.cfg.finishes_run {
            tracing::info!(stage = s.cfg.name, "finished");
            s.status = StageStatus::Dead;
            return Some(ExitOutcome::Finished);
        }
        if draining {
            s.status = StageStatus::Dead;
            return None;
        }
        s.crashes += u32::from(!exit.kind.clean());
        s.restarter.on_healthy_for(now.duration_since(s.started_at));
        match s.restarter.on_exit(exit.kind.clean(), now) {
            Decision::RestartAfter(delay) => {
                tracing::error!(
                    stage = s.cfg.name,
                    pid = exit.pid,
                    "{}; restarting in {delay:?}",
                    exit.kind
                );
                s.status = StageStatus::Restarting;
                s.sticky |= fault::CRASHED | fault::RESTARTING;
                s.restarts += 1;
                s.restart_due = Some(now + delay);
                None
            }
            Decision::Stay => {
                tracing::warn!(stage = s.cfg.name, "{}; not restarted (policy)", exit.kind);
                s.status = StageStatus::Dead;
                s.sticky |= fault::DEAD;
                None
            }
            Decision::GiveUp if s.cfg.observer => {
                // Off the safety path: a crash-looping view or recorder must not stop the
                // pipeline; it stays Dead in Health.
                tracing::error!(
                    stage = s.cfg.name,
                    "{}; restart limit reached: the observer stays down, the pipeline runs on",
                    exit.kind
                );
                s.status = StageStatus::Dead;
                s.sticky |= fault::CRASHED | fault::DEAD;
                None
            }
            Decision::GiveUp => {
                tracing::error!(
                    stage = s.cfg.name,
                    "{}; restart limit reached, giving up",
                    exit.kind
                );
                s.status = StageStatus::Dead;
                s.sticky |= fault::CRASHED | fault::DEAD;
                Some(ExitOutcome::GaveUp(s.cfg.name.clone()))
            }
        }
    }

    fn on_tick(&mut self, _topics: &[Box<dyn Topic>], now: Instant) {
        let period = now.duration_since(self.last_tick).as_secs_f64();
        if period > 0.0 {
            for s in &mut self.stages {
                s.rate_hz = (s.period_samples as f64 / period) as f32;
                s.period_samples = 0;
            }
        }
        self.last_tick = now;
        let removed = iox::remove_stale_nodes(&self.iox_cfg);
        if removed > 0 {
            tracing::info!("removed the stale iceoryx2 resources of {removed} dead node(s)");
        }
        for s in &mut self.stages {
            if s.recovered_until.is_some_and(|t| now >= t) {
                s.recovered_until = None;
                self.health_dirty = true;
            }
        }
    }

    /// A started stage is Alive once its iceoryx2 node exists (checked at most every 2 ms while a
    /// stage is starting: Node::list costs about 0.1 ms).
    fn check_started(&mut self, now: Instant) {
        let starting = self
            .stages
            .iter()
            .any(|s| s.pid.is_some() && s.status != StageStatus::Alive);
        if !starting
            || self
                .last_node_check
                .is_some_and(|t| now.duration_since(t) < NODE_CHECK_PERIOD)
        {
            return;
        }
        self.last_node_check = Some(now);
        let pids = iox::alive_node_pids(&self.iox_cfg);
        for s in &mut self.stages {
            if let Some(pid) = s.pid {
                if s.status != StageStatus::Alive && pids.contains(&pid) {
                    tracing::info!(stage = s.cfg.name, pid, "up");
                    s.status = StageStatus::Alive;
                    if s.topic.is_none() {
                        s.sticky = 0;
                    }
                    self.health_dirty = true;
                }
            }
        }
    }

    fn stage_faults(&self, i: usize) -> u32 {
        let s = &self.stages[i];
        let mut f = s.sticky | s.budget_bits;
        if s.output_silent {
            f |= fault::OUTPUT_SILENT;
        }
        if s.restart_due.is_some() {
            f |= fault::RESTARTING;
        }
        if self.input_closed(i) {
            f |= fault::INPUT_CLOSED;
        }
        f
    }

    fn input_closed(&self, i: usize) -> bool {
        self.stages[i].inputs.iter().any(|&u| {
            let up = &self.stages[u];
            up.pid.is_none() || up.sticky != 0 || up.output_silent
        })
    }

    fn publish_health(&mut self, health: &Announce<Health>, topics: &[Box<dyn Topic>]) {
        self.health_seq += 1;
        let mut h = Health::EMPTY;
        h.seq = self.health_seq;
        h.t_acquired_ns = clearance_messages::monotonic_ns();
        h.stage_count = self.stages.len().min(MAX_STAGES) as u32;
        for i in 0..(h.stage_count as usize) {
            let s = &self.stages[i];
            let mut sh = StageHealth::new(&s.cfg.name);
            sh.pid = s.pid.unwrap_or(0);
            sh.restarts = s.restarts;
            sh.budget_violations = s.budget_violations;
            sh.deadline_misses = s.deadline_misses;
            sh.last_seq = s.topic.map(|t| topics[t].counters().last_seq).unwrap_or(0);
            sh.rate_hz = s.rate_hz;
            sh.late_outputs = s
                .topic
                .and_then(|t| topics[t].counters().late_ticks)
                .map_or(0, |l| l.min(u64::from(u32::MAX)) as u32);
            // The source's permanent errors (login refused, unknown host, wrong firmware): a
            // state of their own in Health, said in words by the status line.
            sh.source_errors = s.topic.map_or(0, |t| topics[t].counters().source_errors);
            sh.status = s.status as u8;
            sh.input = if self.input_closed(i) {
                InputStatus::Closed
            } else if s
                .inputs
                .iter()
                .any(|&u| self.stages[u].recovered_until.is_some())
            {
                InputStatus::Recovered
            } else {
                InputStatus::Flowing
            } as u8;
            sh.faults = self.stage_faults(i);
            if sh.source_errors != 0 {
                sh.faults |= clearance_messages::health::fault::SOURCE_REFUSED;
            }
            if s.cfg.publishes.as_deref() == Some(services::NEURAL_CLEARANCE) {
                sh.flags |= clearance_messages::health::stage_flag::NEURAL;
            }
            if s.cfg.observer {
                sh.flags |= clearance_messages::health::stage_flag::OBSERVER;
            } else {
                h.faults |= sh.faults;
            }
            h.stages[i] = sh;
        }
        if let Err(e) = health.send(h) {
            tracing::warn!("cannot publish Health: {e:#}");
        }
        self.health_dirty = false;
    }

    /// SIGTERM to each stage in config order (upstream first), SIGKILL after the grace time.
    /// The topics are drained meanwhile, so that the stages still running while the others stop
    /// cannot overflow the watchers' buffers (which would count as lost samples).
    fn stop_all(
        &mut self,
        exits: &crossbeam::channel::Receiver<Exit>,
        topics: &mut [Box<dyn Topic>],
    ) {
        let grace = Duration::from_millis(self.cfg.grace_ms);
        for i in 0..self.stages.len() {
            self.stages[i].restart_due = None;
            let Some(pid) = self.stages[i].pid else {
                continue;
            };
            children::signal(pid, libc::SIGTERM);
            let deadline = Instant::now() + grace;
            let mut killed = false;
            while self.stages.iter().any(|s| s.pid == Some(pid)) {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() && !killed {
                    tracing::warn!(
                        stage = self.stages[i].cfg.name,
                        "did not stop within {grace:?}; killing it"
                    );
                    children::signal(pid, libc::SIGKILL);
                    killed = true;
                }
                let now = Instant::now();
                for t in topics.iter_mut() {
                    let _ = self.on_samples(t.as_mut(), now);
                }
                let wait = if killed {
                    Duration::from_secs(5)
                } else {
                    left.max(Duration::from_millis(1))
                };
                match exits.recv_timeout(wait.min(self.cfg.watch())) {
                    Ok(exit) => self.record_stop(exit),
                    Err(crossbeam::channel::RecvTimeoutError::Timeout)
                        if killed && Instant::now() >= deadline + Duration::from_secs(5) =>
                    {
                        break
                    }
                    Err(crossbeam::channel::RecvTimeoutError::Timeout) => {}
                    Err(crossbeam::channel::RecvTimeoutError::Disconnected) => break,
                }
            }
        }
        while let Ok(exit) = exits.try_recv() {
            self.record_stop(exit);
        }
    }

    fn record_stop(&mut self, exit: Exit) {
        if let Some(s) = self.stages.iter_mut().find(|s| s.pid == Some(exit.pid)) {
            s.pid = None;
            s.status = StageStatus::Dead;
            s.last_exit = Some(exit.kind.to_string());
        }
    }

    fn summary(
        &self,
        topics: &[Box<dyn Topic>],
        reason: StopReason,
        gave_up: Option<String>,
    ) -> Summary {
        let mut latencies = Vec::new();
        for t in topics {
            latencies.extend(t.latencies());
        }
        Summary {
            config: self.opts.config_path.display().to_string(),
            seconds: self.started.elapsed().as_secs_f64(),
            stop_reason: reason,
            gave_up,
            stages: self
                .stages
                .iter()
                .map(|s| StageSummary {
                    name: s.cfg.name.clone(),
                    restarts: s.restarts,
                    crashes: s.crashes,
                    deadline_misses: s.deadline_misses,
                    budget_violations: s.budget_violations,
                    last_exit: s.last_exit.clone(),
                })
                .collect(),
            topics: topics.iter().map(|t| t.counters().clone()).collect(),
            latencies,
            health_published: self.health_seq,
            faults_entered_while_running: None,
            json_path: self
                .opts
                .summary_json
                .clone()
                .or_else(|| self.cfg.summary_json.clone()),
        }
    }
}

enum ExitOutcome {
    Finished,
    GaveUp(String),
}

enum WakeMsg {
    Wake,
    Stop,
}

/// A thread with its own node whose notifier wakes the main WaitSet when asked (ports are not
/// Send, so the reaper and the signal handler cannot notify themselves). Dropping it removes its
/// node, so that no resource of the run is left behind.
struct Waker {
    tx: crossbeam::channel::Sender<WakeMsg>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Waker {
    fn spawn(
        cfg: iceoryx2::config::Config,
        tx: crossbeam::channel::Sender<WakeMsg>,
        rx: crossbeam::channel::Receiver<WakeMsg>,
    ) -> Result<Self> {
        let (ready_tx, ready_rx) = crossbeam::channel::bounded::<Result<(), String>>(1);
        let handle = std::thread::Builder::new()
            .name("waker".into())
            .spawn(move || {
                let setup = || -> Result<_> {
                    let node = iox::create_node("supervisor-waker", &cfg)?;
                    let notifier = node
                        .service_builder(&WAKE_SERVICE.try_into().map_err(|e| anyhow!("{e:?}"))?)
                        .event()
                        .open_or_create()
                        .map_err(|e| anyhow!("cannot open {WAKE_SERVICE}: {e:?}"))?
                        .notifier_builder()
                        .create()
                        .map_err(|e| anyhow!("cannot notify on {WAKE_SERVICE}: {e:?}"))?;
                    Ok((node, notifier))
                };
                match setup() {
                    Ok((_node, notifier)) => {
                        let _ = ready_tx.send(Ok(()));
                        while let Ok(WakeMsg::Wake) = rx.recv() {
                            if let Err(e) = notifier.notify() {
                                tracing::warn!("wake notify: {e:?}");
                            }
                        }
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("{e:#}")));
                    }
                }
            })?;
        ready_rx
            .recv()
            .map_err(|_| anyhow!("waker thread died"))?
            .map_err(|e| anyhow!(e))?;
        Ok(Self {
            tx,
            handle: Some(handle),
        })
    }
}

impl Drop for Waker {
    fn drop(&mut self) {
        let _ = self.tx.send(WakeMsg::Stop);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
