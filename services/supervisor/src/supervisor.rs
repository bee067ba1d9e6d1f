//! The supervisor's run: the IO around the pure state machine ([`crate::machine`]). It starts the
//! stages, and hands the machine what it sees (exits from the reaper, samples and deadlines of the
//! topics, the nodes alive, the ticks); it does what the machine decides (restart a stage, end the
//! run), publishes the machine's Health, stops in order and summarises.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clearance_messages::{services, Health, RecordStatus};
use clearance_runtime::{Isolation, Output, Watcher};
use iceoryx2::prelude::*;

use crate::children::{self, Exit, Reaper};
use crate::config::{resolve_binary, SupervisorConfig};
use crate::deadline::TopicDeadlines;
use crate::exit_code::ExitCode;
use crate::janitor::Janitor;
use crate::machine::{ExitAction, ExitDecision, Machine, Miss, TopicView, NODE_CHECK_PERIOD};
use crate::monitor::{open_topic, Topic};
use crate::summary::{StageSummary, StopReason, Summary};

/// Service the reaper and the signal handler notify to wake the main loop at once.
const WAKE_SERVICE: &str = "clearance/supervisor_wake";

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
    let iso = Isolation::load(&opts.config_path)
        .map_err(|e| (anyhow::Error::from(e), ExitCode::Config))?;
    let iox_cfg = iso
        .iox_config()
        .map_err(|e| (anyhow::Error::from(e), ExitCode::Config))?;
    let config_path = std::fs::canonicalize(&opts.config_path)
        .with_context(|| format!("{}", opts.config_path.display()))
        .map_err(|e| (e, ExitCode::Config))?;
    let own_exe = std::env::current_exe().map_err(|e| {
        (
            anyhow!("cannot find my own executable: {e}"),
            ExitCode::Internal,
        )
    })?;
    let mut binaries = Vec::new();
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
        binaries.push(binary);
    }
    let mut sup = Supervisor {
        machine: Machine::new(&cfg.stages, Instant::now()),
        topic_of: vec![None; cfg.stages.len()],
        cfg,
        opts,
        config_path,
        iox_cfg,
        binaries,
        health_seq: 0,
        started: Instant::now(),
        last_node_check: None,
        record_status: None,
    };
    sup.run()
}

struct Supervisor {
    cfg: SupervisorConfig,
    opts: Options,
    config_path: PathBuf,
    iox_cfg: iceoryx2::config::Config,
    binaries: Vec<PathBuf>,
    /// Every decision about the stages.
    machine: Machine,
    /// Index into the watched topics of the topic each stage publishes.
    topic_of: Vec<Option<usize>>,
    health_seq: u64,
    started: Instant,
    last_node_check: Option<Instant>,
    /// The recorders' status topic (`RecordStatus`), drained with the topics.
    record_status: Option<Watcher<ipc::Service, RecordStatus>>,
}

/// Why the run ends early, from an exit.
enum Ended {
    GaveUp(String),
    Refused(String),
}

impl Supervisor {
    fn run(&mut self) -> Result<(Summary, ExitCode), (anyhow::Error, ExitCode)> {
        let ipc = |e: anyhow::Error| (e, ExitCode::Ipc);
        let rt_err = |e: clearance_runtime::RuntimeError| (anyhow::Error::from(e), ExitCode::Ipc);
        // Before any thread exists, so that the reaper and waker threads inherit it.
        if !self.cfg.realtime.is_off() {
            let report = clearance_runtime::realtime::apply(&self.cfg.realtime);
            for r in &report.refused {
                tracing::warn!("supervisor: {r}");
            }
            if self.cfg.realtime.required && !report.ok() {
                return Err((
                    anyhow!(
                        "[supervisor] realtime: required settings refused: {}",
                        report.refused.join("; ")
                    ),
                    ExitCode::RealtimeRefused,
                ));
            }
        }
        let removed = clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&self.iox_cfg);
        if removed > 0 {
            tracing::info!("removed the stale iceoryx2 resources of {removed} dead node(s) from an earlier run");
        }
        let node = clearance_runtime::create_node::<ipc::Service>("supervisor", &self.iox_cfg)
            .map_err(rt_err)?;
        let health =
            Output::<ipc::Service, Health>::open(&node, services::HEALTH).map_err(rt_err)?;
        // Whatever the stages are called: a status is the stage's whose process published it.
        self.record_status = Some(
            Watcher::<ipc::Service, RecordStatus>::open(&node, services::RECORD_STATUS)
                .map_err(rt_err)?,
        );

        // The topics are drained every watch period, not on each sample: a listener would make
        // every publish wake the supervisor, which then competes with the stages for a core.
        let mut topics: Vec<Box<dyn Topic>> = Vec::new();
        for (i, s) in self.cfg.stages.iter().enumerate() {
            if let Some(topic) = &s.publishes {
                let t = open_topic(&node, i, s, topic, &self.cfg.budgets).map_err(ipc)?;
                self.topic_of[i] = Some(topics.len());
                topics.push(t);
            }
        }

        // The wake path: the reaper thread and the signal handler ask a waker thread to notify.
        let wake_listener = clearance_runtime::ipc::event::<ipc::Service>(&node, WAKE_SERVICE)
            .map_err(rt_err)?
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
        // Dead nodes' resources are removed off the loop (a removal must not delay a death's
        // Health, crate::janitor).
        let janitor = {
            let cfg = self.iox_cfg.clone();
            Janitor::start(self.cfg.tick(), move || {
                clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&cfg)
            })
            .map_err(|e| {
                (
                    anyhow!("cannot start the janitor thread: {e}"),
                    ExitCode::Internal,
                )
            })?
        };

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
                .map(|t| Duration::from_millis(self.cfg.stages[t.stage_index()].deadline_ms))
                .collect(),
            Instant::now(),
        );

        for i in 0..self.cfg.stages.len() {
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
        let mut ended = None;
        while stop_reason.is_none() {
            let now = Instant::now();
            let mut timeout = self.machine.timeout(now, self.cfg.tick());
            if let Some(d) = drain_until {
                timeout = timeout.min(d.saturating_duration_since(now));
            }
            // A notification (the reaper, a signal) only ends the wait: its listener is drained
            // below and the exits are read in every pass. The watch period drains the topics and
            // checks their deadlines.
            let (mut tick, mut watch) = (false, false);
            ws.wait_and_process_once_with_timeout(
                |id| {
                    tick |= id.has_event_from(&tick_guard);
                    watch |= id.has_event_from(&watch_guard);
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| ipc(anyhow!("WaitSet wait: {e:?}")))?;

            let now = Instant::now();
            // Every pass, not only when it woke us: iceoryx2 can lose a listener's wake-up for
            // good until it is drained (shared/runtime/tests/lost_wakeup.rs); the exits are
            // read below in every pass all the same.
            let _ = wake_listener.try_wait(|_| {});
            // A death first: the machine decides and Health says it before anything else of this
            // pass (a topic drain, a log line, a restart: each may wait on the file system).
            let mut exited = Vec::new();
            while let Ok(exit) = exits.try_recv() {
                if let Some(d) = self.machine.exited(exit.pid, exit.kind, now) {
                    if matches!(d.action, ExitAction::Finished) {
                        self.machine.begin_drain();
                    }
                    exited.push((exit, d));
                }
            }
            let mut told = None;
            if !exited.is_empty() && !self.machine.draining() && self.machine.dirty() {
                self.publish_health(&health, &topics);
                told = Some(Instant::now());
            }
            if watch || tick {
                for (ti, topic) in topics.iter_mut().enumerate() {
                    let fresh = self.on_samples(topic.as_mut(), now);
                    if deadlines.missed(ti, fresh, now) {
                        self.on_deadline(topic.as_mut(), now);
                    }
                }
                self.on_record_status();
            }
            for (exit, d) in exited {
                let health_after = told.map(|t| t.saturating_duration_since(exit.reaped));
                match self.on_exit(exit, d, health_after) {
                    Some(Ok(())) => {
                        tracing::info!("scenario finished; draining for {} ms", self.cfg.drain_ms);
                        drain_until.get_or_insert(now + Duration::from_millis(self.cfg.drain_ms));
                    }
                    Some(Err(end)) => {
                        stop_reason = Some(match end {
                            Ended::GaveUp(_) => StopReason::GaveUp,
                            Ended::Refused(_) => StopReason::RealtimeRefused,
                        });
                        ended.get_or_insert(end);
                    }
                    None => {}
                }
            }
            for i in self.machine.restarts_due(now) {
                if let Err(e) = self.start_stage(i, &reaper) {
                    tracing::error!("{e:#}");
                    self.machine.start_failed(i);
                }
            }
            if stop_requested.load(Ordering::SeqCst) {
                stop_reason.get_or_insert(StopReason::Signal);
            }
            if run_until.is_some_and(|t| now >= t) {
                stop_reason.get_or_insert(StopReason::MaxSeconds);
            }
            if drain_until.is_some_and(|t| now >= t) {
                stop_reason.get_or_insert(StopReason::Finished);
            }
            if tick {
                self.machine.tick(now);
            }
            self.check_started(now);
            // No Health while draining: the finished source is not a fault and must not look like one.
            if !self.machine.draining() && (tick || self.machine.dirty()) {
                self.publish_health(&health, &topics);
            }
            if tick {
                self.machine.end_tick();
            }
        }
        let reason = stop_reason.expect("loop ends with a reason");
        tracing::info!("stopping the pipeline ({reason:?})");
        self.machine.stop();
        // What the alert decided while the pipeline ran (stopping it makes its input go silent,
        // which is rightly a FAULT but no fault of the run).
        let now = Instant::now();
        for t in topics.iter_mut() {
            let _ = self.on_samples(t.as_mut(), now);
        }
        self.on_record_status();
        let faults_while_running = topics
            .iter()
            .find_map(|t| t.counters().alerts.as_ref().map(|a| a.faults_entered));
        self.stop_all(&exits, &mut topics);
        // Take the last samples in flight into the counts.
        let now = Instant::now();
        for t in topics.iter_mut() {
            let _ = self.on_samples(t.as_mut(), now);
        }
        self.on_record_status();
        drop(reaper);
        drop(janitor);
        drop(watch_guard);
        drop(tick_guard);
        drop(wake_guard);
        drop(ws);
        drop(waker);
        let (code, gave_up) = match ended {
            Some(Ended::GaveUp(name)) => (ExitCode::GaveUp, Some(name)),
            Some(Ended::Refused(name)) => (ExitCode::RealtimeRefused, Some(name)),
            None => (ExitCode::Ok, None),
        };
        let mut summary = self.summary(&topics, reason, gave_up);
        summary.faults_entered_while_running = faults_while_running;
        drop(topics);
        self.record_status = None;
        drop(wake_listener);
        drop(health);
        drop(node);
        clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&self.iox_cfg);
        // With a run-specific prefix, what iceoryx2 leaves per prefix once no node is left.
        clearance_runtime::leftovers::remove_if_last::<ipc::Service>(&self.iox_cfg);
        Ok((summary, code))
    }

    fn start_stage(&mut self, i: usize, reaper: &Reaper) -> Result<()> {
        let cfg = &self.cfg.stages[i];
        let binary = &self.binaries[i];
        let log = self.opts.log_file.as_ref();
        let pid = children::spawn(cfg, binary, &self.config_path, log)
            .with_context(|| format!("stage {}: cannot start {}", cfg.name, binary.display()))?;
        reaper.child_started();
        tracing::info!(stage = cfg.name, pid, "started");
        self.machine.started(i, pid, Instant::now());
        Ok(())
    }

    /// Takes a topic's waiting samples into its counters and the machine; returns whether there
    /// were any.
    fn on_samples(&mut self, topic: &mut dyn Topic, now: Instant) -> bool {
        let d = topic.drain(now);
        if d.samples == 0 {
            return false;
        }
        if d.lost > 0 {
            tracing::warn!(
                topic = topic.counters().topic,
                lost = d.lost,
                "sequence gap"
            );
        }
        let i = topic.stage_index();
        if self.machine.samples(i, &d, now).publishing_again {
            tracing::info!(stage = self.cfg.stages[i].name, "publishing again");
        }
        true
    }

    /// The recorders' statuses into the machine (their drops and write failures in Health).
    fn on_record_status(&mut self) {
        let Some(w) = &self.record_status else {
            return;
        };
        loop {
            let status = match w.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = services::RECORD_STATUS, "{e}");
                    break;
                }
            };
            let before = self.machine.stages.iter().find_map(|s| {
                s.record
                    .filter(|r| r.pid == status.pid)
                    .map(|r| r.write_failed)
            });
            let Some(i) = self.machine.record_status(&status) else {
                continue;
            };
            let s = &self.machine.stages[i];
            let now_failed = s.record.is_some_and(|r| r.write_failed);
            if now_failed && before != Some(true) {
                tracing::warn!(
                    stage = s.cfg.name,
                    error = %std::io::Error::from_raw_os_error(status.write_error as i32),
                    not_recorded = status.not_recorded(),
                    "the recorder cannot write: samples are dropped and counted"
                );
            } else if !now_failed && before == Some(true) {
                tracing::info!(stage = s.cfg.name, "the recorder writes again");
            }
        }
    }

    fn on_deadline(&mut self, topic: &mut dyn Topic, now: Instant) {
        let i = topic.stage_index();
        if let Miss::Counted { first } = self.machine.deadline_missed(i, now) {
            topic.counters_mut().deadline_misses += 1;
            if first {
                tracing::warn!(
                    stage = self.cfg.stages[i].name,
                    topic = topic.counters().topic,
                    deadline_ms = self.cfg.stages[i].deadline_ms,
                    "topic missed its deadline"
                );
            }
        }
    }

    /// An exit the machine decided (`d`), logged (`health_after`: from the reap to the Health that
    /// told it): Some(Ok) the scenario finished, Some(Err) the run must end.
    fn on_exit(
        &mut self,
        exit: Exit,
        d: ExitDecision,
        health_after: Option<Duration>,
    ) -> Option<Result<(), Ended>> {
        let name = self.cfg.stages[d.stage].name.clone();
        let stage = name.as_str();
        let kind = exit.kind;
        match d.action {
            ExitAction::Finished => {
                tracing::info!(stage, "finished");
                Some(Ok(()))
            }
            ExitAction::Ended => None,
            ExitAction::Restart(delay) => {
                let health_us = health_after.map_or(0, |d| d.as_micros() as u64);
                tracing::error!(
                    stage,
                    pid = exit.pid,
                    health_us,
                    "{kind}; restarting in {delay:?}"
                );
                None
            }
            ExitAction::Stay => {
                tracing::warn!(stage, "{kind}; not restarted (policy)");
                None
            }
            ExitAction::ObserverDown => {
                // Off the safety path: a crash-looping view or recorder must not stop the
                // pipeline; it stays Dead in Health.
                tracing::error!(
                    stage,
                    "{kind}; restart limit reached: the observer stays down, the pipeline runs on"
                );
                None
            }
            ExitAction::GiveUp => {
                tracing::error!(stage, "{kind}; restart limit reached, giving up");
                Some(Err(Ended::GaveUp(name)))
            }
            ExitAction::RealtimeRefused if self.cfg.stages[d.stage].observer => {
                tracing::error!(
                    stage,
                    "its required real-time settings were refused (exit {kind}); the observer \
                     stays down, the pipeline runs on"
                );
                None
            }
            ExitAction::RealtimeRefused => {
                tracing::error!(
                    stage,
                    "its required real-time settings were refused ({kind}): not restarted; \
                     grant them (deploy/realtime.conf) or set required = false"
                );
                Some(Err(Ended::Refused(name)))
            }
        }
    }

    /// A started stage is Alive once its iceoryx2 node exists (checked at most every 2 ms while a
    /// stage is starting: Node::list costs about 0.1 ms).
    fn check_started(&mut self, now: Instant) {
        if !self.machine.starting()
            || self
                .last_node_check
                .is_some_and(|t| now.duration_since(t) < NODE_CHECK_PERIOD)
        {
            return;
        }
        self.last_node_check = Some(now);
        let pids = clearance_runtime::watch::alive_node_pids::<ipc::Service>(&self.iox_cfg);
        for i in self.machine.nodes_alive(&pids) {
            let s = &self.machine.stages[i];
            tracing::info!(stage = s.cfg.name, pid = s.pid.unwrap_or(0), "up");
        }
    }

    fn publish_health(&mut self, health: &Output<ipc::Service, Health>, topics: &[Box<dyn Topic>]) {
        self.health_seq += 1;
        let topic_of = &self.topic_of;
        let h = self
            .machine
            .health(
                self.health_seq,
                clearance_messages::monotonic_ns(),
                |i| match topic_of[i] {
                    Some(t) => {
                        let c = topics[t].counters();
                        TopicView {
                            last_seq: c.last_seq,
                            late_ticks: c
                                .late_ticks
                                .map_or(0, |l| l.min(u64::from(u32::MAX)) as u32),
                            source_errors: c.source_errors,
                        }
                    }
                    None => TopicView::default(),
                },
            );
        if let Err(e) = health.publish(h) {
            tracing::warn!("cannot publish Health: {e}");
        }
        self.machine.published();
    }

    /// SIGTERM to each stage in config order (upstream first), SIGKILL after the grace time.
    /// The topics are drained meanwhile, so that the stages still running while the others stop
    /// cannot overflow the watchers' buffers (which would count as lost samples).
    fn stop_all(
        &mut self,
        exits: &crossbeam::channel::Receiver<Exit>,
        topics: &mut [Box<dyn Topic>],
    ) {
        self.machine.stop();
        let grace = Duration::from_millis(self.cfg.grace_ms);
        for i in 0..self.machine.stages.len() {
            let Some(pid) = self.machine.stages[i].pid else {
                continue;
            };
            children::signal(pid, libc::SIGTERM);
            let deadline = Instant::now() + grace;
            let mut killed = false;
            while self.machine.stages[i].pid == Some(pid) {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() && !killed {
                    tracing::warn!(
                        stage = self.cfg.stages[i].name,
                        "did not stop within {grace:?}; killing it"
                    );
                    children::signal(pid, libc::SIGKILL);
                    killed = true;
                }
                let now = Instant::now();
                for t in topics.iter_mut() {
                    let _ = self.on_samples(t.as_mut(), now);
                }
                self.on_record_status();
                let wait = if killed {
                    Duration::from_secs(5)
                } else {
                    left.max(Duration::from_millis(1))
                };
                match exits.recv_timeout(wait.min(self.cfg.watch())) {
                    Ok(exit) => {
                        self.machine.exited(exit.pid, exit.kind, Instant::now());
                    }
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
            self.machine.exited(exit.pid, exit.kind, Instant::now());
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
                .machine
                .stages
                .iter()
                .map(|s| StageSummary {
                    name: s.cfg.name.clone(),
                    restarts: s.restarts,
                    crashes: s.crashes,
                    deadline_misses: s.deadline_misses,
                    budget_violations: s.budget_violations,
                    last_exit: s.last_exit.clone(),
                    not_recorded: s.record.map(|r| r.not_recorded()),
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
                    let node =
                        clearance_runtime::create_node::<ipc::Service>("supervisor-waker", &cfg)?;
                    let notifier =
                        clearance_runtime::ipc::event::<ipc::Service>(&node, WAKE_SERVICE)?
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
