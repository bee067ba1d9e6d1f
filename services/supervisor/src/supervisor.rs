//! The supervisor's run: set-up, the event loop, the stop and the clean-up, all IO. What to do
//! about each event is decided by the loop's handlers ([`crate::handlers`], over the pure
//! machine [`crate::machine`]) and the stop's order by [`crate::stopping`]; here the stages are
//! started and signalled, the topics drained, the nodes listed, Health published and the
//! decisions logged.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clearance_messages::{services, Health, RecordStatus};
use clearance_runtime::{Isolation, Output, Watcher};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetGuard};

use crate::children::{self, Exit, Reaper};
use crate::config::{resolve_binary, StageConfig, SupervisorConfig};
use crate::exit_code::ExitCode;
use crate::handlers::{Outcome, RunState, Writing};
use crate::janitor::Janitor;
use crate::machine::{ExitAction, ExitDecision, Machine, Miss, TopicView};
use crate::monitor::{open_topic, Topic};
use crate::stopping::{StopStep, Stopper};
use crate::summary::{StageSummary, Summary};
use crate::waker::{WakeMsg, Waker, WAKE_SERVICE};

/// An error of the run with the exit code it ends the process with.
type Failure = (anyhow::Error, ExitCode);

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
pub fn run(opts: Options) -> Result<(Summary, ExitCode), Failure> {
    let setup = Setup::load(&opts)?;
    // Before any thread exists, so that the reaper and waker threads inherit it.
    apply_own_realtime(&setup.cfg)?;
    let removed = clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&setup.iox_cfg);
    if removed > 0 {
        tracing::info!(
            "removed the stale iceoryx2 resources of {removed} dead node(s) from an earlier run"
        );
    }
    let ports = Ports::open(&setup.cfg, &setup.iox_cfg)?;
    let deadlines = ports
        .topics
        .iter()
        .map(|t| Duration::from_millis(setup.cfg.stages[t.stage_index()].deadline_ms))
        .collect();
    let now = Instant::now();
    let state = RunState::new(
        Machine::new(&setup.cfg.stages, now),
        ports.topics.iter().map(|t| t.stage_index()).collect(),
        deadlines,
        Duration::from_millis(setup.cfg.drain_ms),
        now,
    );
    Supervisor {
        setup,
        opts,
        state,
        ports,
        health_seq: 0,
        started: now,
    }
    .run()
}

/// What the run needs from the config file, checked before anything starts.
struct Setup {
    cfg: SupervisorConfig,
    config_path: PathBuf,
    iox_cfg: iceoryx2::config::Config,
    /// Each stage's binary, found.
    binaries: Vec<PathBuf>,
}

impl Setup {
    fn load(opts: &Options) -> Result<Self, Failure> {
        // Every table, key and the stage graph, before anything starts: a config error is exit
        // 2 here, never a stage that fails at its start and is restarted until the limit (3).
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
        Ok(Setup {
            cfg,
            config_path,
            iox_cfg,
            binaries,
        })
    }
}

/// The supervisor's own `[supervisor] realtime`; a refusal is fatal only where required.
fn apply_own_realtime(cfg: &SupervisorConfig) -> Result<(), Failure> {
    if cfg.realtime.is_off() {
        return Ok(());
    }
    let report = clearance_runtime::realtime::apply(&cfg.realtime);
    for r in &report.refused {
        tracing::warn!("supervisor: {r}");
    }
    if cfg.realtime.required && !report.ok() {
        return Err((
            anyhow!(
                "[supervisor] realtime: required settings refused: {}",
                report.refused.join("; ")
            ),
            ExitCode::RealtimeRefused,
        ));
    }
    Ok(())
}

fn ipc_error(e: anyhow::Error) -> Failure {
    (e, ExitCode::Ipc)
}

fn runtime_error(e: clearance_runtime::RuntimeError) -> Failure {
    (anyhow::Error::from(e), ExitCode::Ipc)
}

/// The supervisor's iceoryx2 ports: its node, Health, the recorders' status and the topics.
struct Ports {
    node: Node<ipc::Service>,
    health: Output<ipc::Service, Health>,
    /// The recorders' status topic (`RecordStatus`), drained with the topics. Whatever the
    /// stages are called: a status is the stage's whose process published it.
    record_status: Watcher<ipc::Service, RecordStatus>,
    /// The watched topics, drained every watch period, not on each sample: a listener would make
    /// every publish wake the supervisor, which then competes with the stages for a core.
    topics: Vec<Box<dyn Topic>>,
    /// Index into `topics` of the topic each stage publishes.
    topic_of: Vec<Option<usize>>,
}

impl Ports {
    fn open(cfg: &SupervisorConfig, iox_cfg: &iceoryx2::config::Config) -> Result<Self, Failure> {
        let node = clearance_runtime::create_node::<ipc::Service>("supervisor", iox_cfg)
            .map_err(runtime_error)?;
        let health =
            Output::<ipc::Service, Health>::open(&node, services::HEALTH).map_err(runtime_error)?;
        let record_status =
            Watcher::<ipc::Service, RecordStatus>::open(&node, services::RECORD_STATUS)
                .map_err(runtime_error)?;
        let mut topics: Vec<Box<dyn Topic>> = Vec::new();
        let mut topic_of = vec![None; cfg.stages.len()];
        for (i, s) in cfg.stages.iter().enumerate() {
            if let Some(topic) = &s.publishes {
                let t = open_topic(&node, i, s, topic, &cfg.budgets).map_err(ipc_error)?;
                topic_of[i] = Some(topics.len());
                topics.push(t);
            }
        }
        Ok(Ports {
            node,
            health,
            record_status,
            topics,
            topic_of,
        })
    }
}

/// The threads below the loop and what they hand it: the reaper's exits, the signal.
struct Threads {
    /// Wakes the loop for the reaper and the signal handler (ports are not Send).
    waker: Waker,
    reaper: Reaper,
    exits: crossbeam::channel::Receiver<Exit>,
    /// Removes dead nodes' resources off the loop (a removal must not delay a death's Health).
    janitor: Janitor,
    /// Set by the Ctrl-C / SIGTERM handler.
    stop_requested: Arc<AtomicBool>,
}

impl Threads {
    fn start(iox_cfg: &iceoryx2::config::Config, tick: Duration) -> Result<Self, Failure> {
        let (wake_tx, wake_rx) = crossbeam::channel::unbounded::<WakeMsg>();
        let waker = Waker::spawn(iox_cfg.clone(), wake_tx.clone(), wake_rx).map_err(ipc_error)?;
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
        let (reaper, exits) = Reaper::start(move || {
            let _ = wake_tx.send(WakeMsg::Wake);
        });
        let janitor = {
            let cfg = iox_cfg.clone();
            Janitor::start(tick, move || {
                clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&cfg)
            })
            .map_err(|e| {
                (
                    anyhow!("cannot start the janitor thread: {e}"),
                    ExitCode::Internal,
                )
            })?
        };
        Ok(Threads {
            waker,
            reaper,
            exits,
            janitor,
            stop_requested,
        })
    }
}

/// What one wait woke for: the Health tick, the watch period (or neither: a notification).
#[derive(Debug, Clone, Copy)]
struct Woke {
    tick: bool,
    watch: bool,
}

/// The loop's WaitSet attachments: the wake-up, the Health tick and the watch period.
struct Waits<'w, 'a> {
    ws: &'w WaitSet<ipc::Service>,
    // Dropped in this order: the watch period, the tick, the wake-up.
    watch: WaitSetGuard<'w, 'static, ipc::Service>,
    tick: WaitSetGuard<'w, 'static, ipc::Service>,
    _wake: WaitSetGuard<'w, 'a, ipc::Service>,
}

impl<'w, 'a> Waits<'w, 'a> {
    fn attach(
        ws: &'w WaitSet<ipc::Service>,
        wake: &'a Listener<ipc::Service>,
        cfg: &SupervisorConfig,
    ) -> Result<Self, Failure> {
        let err = |e: WaitSetAttachmentError| ipc_error(anyhow!("WaitSet: {e:?}"));
        let _wake = ws.attach_notification(wake).map_err(err)?;
        let tick = ws.attach_interval(cfg.tick()).map_err(err)?;
        let watch = ws.attach_interval(cfg.watch()).map_err(err)?;
        Ok(Waits {
            ws,
            watch,
            tick,
            _wake,
        })
    }

    /// Waits at most `timeout`. A notification (the reaper, a signal) only ends the wait: its
    /// listener is drained and the exits are read in every pass.
    fn wait(&self, timeout: Duration) -> Result<Woke, Failure> {
        let mut woke = Woke {
            tick: false,
            watch: false,
        };
        self.ws
            .wait_and_process_once_with_timeout(
                |id| {
                    woke.tick |= id.has_event_from(&self.tick);
                    woke.watch |= id.has_event_from(&self.watch);
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| ipc_error(anyhow!("WaitSet wait: {e:?}")))?;
        Ok(woke)
    }
}

struct Supervisor {
    setup: Setup,
    opts: Options,
    /// The machine and the run's state, moved by the loop's handlers.
    state: RunState,
    ports: Ports,
    health_seq: u64,
    started: Instant,
}

impl Supervisor {
    fn run(mut self) -> Result<(Summary, ExitCode), Failure> {
        let cfg = &self.setup.cfg;
        let wake_listener =
            clearance_runtime::ipc::event::<ipc::Service>(&self.ports.node, WAKE_SERVICE)
                .map_err(runtime_error)?
                .listener_builder()
                .create()
                .map_err(|e| ipc_error(anyhow!("cannot listen on {WAKE_SERVICE}: {e:?}")))?;
        let threads = Threads::start(&self.setup.iox_cfg, cfg.tick())?;
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| ipc_error(anyhow!("cannot create the WaitSet: {e:?}")))?;
        let waits = Waits::attach(&ws, &wake_listener, cfg)?;

        for i in 0..self.setup.cfg.stages.len() {
            if let Err(e) = self.start_stage(i, &threads.reaper) {
                self.stop_all(&threads.exits);
                return Err((e, ExitCode::SpawnFailed));
            }
        }
        self.started = Instant::now();
        let max_seconds = self.opts.max_seconds.unwrap_or(self.setup.cfg.max_seconds);
        self.state.begin(self.started, max_seconds);

        let outcome = loop {
            if let Some(outcome) = self.pass(&waits, &wake_listener, &threads)? {
                break outcome;
            }
        };
        let faults_while_running = self.stop(&threads, &outcome);

        let Threads {
            waker,
            reaper,
            exits,
            janitor,
            ..
        } = threads;
        drop(reaper);
        drop(janitor);
        drop(waits);
        drop(ws);
        drop(waker);
        let mut summary = self.summary(&outcome);
        summary.faults_entered_while_running = faults_while_running;
        let Ports {
            node,
            health,
            record_status,
            topics,
            ..
        } = self.ports;
        drop(topics);
        drop(record_status);
        drop(wake_listener);
        drop(health);
        drop(node);
        drop(exits);
        clearance_runtime::watch::remove_stale_nodes::<ipc::Service>(&self.setup.iox_cfg);
        // With a run-specific prefix, what iceoryx2 leaves per prefix once no node is left.
        clearance_runtime::leftovers::remove_if_last::<ipc::Service>(&self.setup.iox_cfg);
        Ok((summary, outcome.code))
    }

    /// One pass of the event loop: a wait, then each event to its handler. Some(outcome) once
    /// the run ends.
    fn pass(
        &mut self,
        waits: &Waits,
        wake_listener: &Listener<ipc::Service>,
        threads: &Threads,
    ) -> Result<Option<Outcome>, Failure> {
        let timeout = self.state.timeout(Instant::now(), self.setup.cfg.tick());
        let woke = waits.wait(timeout)?;
        let now = Instant::now();
        // Every pass, not only when it woke us: iceoryx2 can lose a listener's wake-up for good
        // until it is drained (shared/runtime/tests/lost_wakeup.rs); the exits are read in every
        // pass all the same.
        let _ = wake_listener.try_wait(|_| {});
        // A death first: the machine decides and Health says it before anything else of this
        // pass (a topic drain, a log line, a restart: each may wait on the file system).
        let exits = self.state.on_exits(threads.exits.try_iter(), now);
        let told = exits.health_now.then(|| {
            self.publish_health();
            Instant::now()
        });
        // The watch period drains the topics and checks their deadlines.
        if woke.watch || woke.tick {
            self.watch_topics(now);
        }
        for (exit, d) in &exits.decided {
            let health_after = told.map(|t| t.saturating_duration_since(exit.reaped));
            self.log_exit(exit, d, health_after);
        }
        self.start_due(now, &threads.reaper);
        if threads.stop_requested.load(Ordering::SeqCst) {
            self.state.on_signal();
        }
        self.state.on_clock(now);
        if woke.tick {
            self.state.on_tick(now);
        }
        self.check_started(now);
        if self.state.health_due(woke.tick) {
            self.publish_health();
        }
        if woke.tick {
            self.state.end_tick();
        }
        Ok(self.state.outcome())
    }

    /// Stops the pipeline; returns the alert's entries into FAULT while it ran.
    fn stop(&mut self, threads: &Threads, outcome: &Outcome) -> Option<u64> {
        tracing::info!("stopping the pipeline ({:?})", outcome.reason);
        self.state.machine.stop();
        // What the alert decided while the pipeline ran (stopping it makes its input go silent,
        // which is rightly a FAULT but no fault of the run).
        self.drain_topics(Instant::now());
        let faults_while_running = self
            .ports
            .topics
            .iter()
            .find_map(|t| t.counters().alerts.as_ref().map(|a| a.faults_entered));
        self.stop_all(&threads.exits);
        // Take the last samples in flight into the counts.
        self.drain_topics(Instant::now());
        faults_while_running
    }

    fn start_stage(&mut self, i: usize, reaper: &Reaper) -> Result<()> {
        let cfg = &self.setup.cfg.stages[i];
        let binary = &self.setup.binaries[i];
        let log = self.opts.log_file.as_ref();
        let pid = children::spawn(cfg, binary, &self.setup.config_path, log)
            .with_context(|| format!("stage {}: cannot start {}", cfg.name, binary.display()))?;
        reaper.child_started();
        tracing::info!(stage = cfg.name, pid, "started");
        self.state.machine.started(i, pid, Instant::now());
        Ok(())
    }

    /// The restarts due at `now`; a stage that cannot be started stays down.
    fn start_due(&mut self, now: Instant, reaper: &Reaper) {
        for i in self.state.machine.restarts_due(now) {
            if let Err(e) = self.start_stage(i, reaper) {
                tracing::error!("{e:#}");
                self.state.machine.start_failed(i);
            }
        }
    }

    /// The watch period at `now`: each topic's samples, then its deadline; the recorders' status.
    fn watch_topics(&mut self, now: Instant) {
        for ti in 0..self.ports.topics.len() {
            let fresh = self.take_samples(ti, now);
            if let Miss::Counted { first } = self.state.on_deadline(ti, fresh, now) {
                let topic = &mut self.ports.topics[ti];
                topic.counters_mut().deadline_misses += 1;
                if first {
                    let stage = &self.setup.cfg.stages[topic.stage_index()];
                    tracing::warn!(
                        stage = stage.name,
                        topic = topic.counters().topic,
                        deadline_ms = stage.deadline_ms,
                        "topic missed its deadline"
                    );
                }
            }
        }
        self.take_record_status();
    }

    /// Every topic's waiting samples and the recorders' status, without deadlines (the stop).
    fn drain_topics(&mut self, now: Instant) {
        for ti in 0..self.ports.topics.len() {
            self.take_samples(ti, now);
        }
        self.take_record_status();
    }

    /// Takes topic `ti`'s waiting samples into its counters and the machine; returns whether
    /// there were any.
    fn take_samples(&mut self, ti: usize, now: Instant) -> bool {
        let topic = &mut self.ports.topics[ti];
        let d = topic.drain(now);
        if d.samples > 0 && d.lost > 0 {
            tracing::warn!(
                topic = topic.counters().topic,
                lost = d.lost,
                "sequence gap"
            );
        }
        let stage = topic.stage_index();
        match self.state.on_samples(ti, &d, now) {
            None => false,
            Some(ev) => {
                if ev.publishing_again {
                    tracing::info!(
                        stage = self.setup.cfg.stages[stage].name,
                        "publishing again"
                    );
                }
                true
            }
        }
    }

    /// The recorders' statuses into the machine (their drops and write failures in Health).
    fn take_record_status(&mut self) {
        loop {
            let status = match self.ports.record_status.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = services::RECORD_STATUS, "{e}");
                    break;
                }
            };
            let Some((i, Some(change))) = self.state.on_record_status(&status) else {
                continue;
            };
            let stage = self.setup.cfg.stages[i].name.as_str();
            match change {
                Writing::Failed => tracing::warn!(
                    stage,
                    error = %std::io::Error::from_raw_os_error(status.write_error as i32),
                    not_recorded = status.not_recorded(),
                    "the recorder cannot write: samples are dropped and counted"
                ),
                Writing::Again => tracing::info!(stage, "the recorder writes again"),
            }
        }
    }

    /// A started stage is Alive once its iceoryx2 node exists.
    fn check_started(&mut self, now: Instant) {
        if !self.state.node_check_due(now) {
            return;
        }
        let pids = clearance_runtime::watch::alive_node_pids::<ipc::Service>(&self.setup.iox_cfg);
        for i in self.state.machine.nodes_alive(&pids) {
            let s = &self.state.machine.stages[i];
            tracing::info!(stage = s.cfg.name, pid = s.pid.unwrap_or(0), "up");
        }
    }

    /// The log lines of an exit the machine decided (`health_after`: from the reap to the
    /// Health that told it).
    fn log_exit(&self, exit: &Exit, d: &ExitDecision, health_after: Option<Duration>) {
        let cfg: &StageConfig = &self.setup.cfg.stages[d.stage];
        let stage = cfg.name.as_str();
        let kind = exit.kind;
        match d.action {
            ExitAction::Finished => {
                tracing::info!(stage, "finished");
                tracing::info!(
                    "scenario finished; draining for {} ms",
                    self.setup.cfg.drain_ms
                );
            }
            ExitAction::Ended => {}
            ExitAction::Restart(delay) => {
                let health_us = health_after.map_or(0, |d| d.as_micros() as u64);
                tracing::error!(
                    stage,
                    pid = exit.pid,
                    health_us,
                    "{kind}; restarting in {delay:?}"
                );
            }
            ExitAction::Stay => tracing::warn!(stage, "{kind}; not restarted (policy)"),
            // Off the safety path: a crash-looping view or recorder must not stop the pipeline;
            // it stays Dead in Health.
            ExitAction::ObserverDown => tracing::error!(
                stage,
                "{kind}; restart limit reached: the observer stays down, the pipeline runs on"
            ),
            ExitAction::GiveUp => {
                tracing::error!(stage, "{kind}; restart limit reached, giving up")
            }
            ExitAction::RealtimeRefused if cfg.observer => tracing::error!(
                stage,
                "its required real-time settings were refused (exit {kind}); the observer \
                 stays down, the pipeline runs on"
            ),
            ExitAction::RealtimeRefused => tracing::error!(
                stage,
                "its required real-time settings were refused ({kind}): not restarted; \
                 grant them (deploy/realtime.conf) or set required = false"
            ),
        }
    }

    fn publish_health(&mut self) {
        self.health_seq += 1;
        let Ports {
            topics, topic_of, ..
        } = &self.ports;
        let h =
            self.state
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
        if let Err(e) = self.ports.health.publish(h) {
            tracing::warn!("cannot publish Health: {e}");
        }
        self.state.machine.published();
    }

    /// Every running stage stopped in the order of [`Stopper`], the topics drained meanwhile.
    fn stop_all(&mut self, exits: &crossbeam::channel::Receiver<Exit>) {
        self.state.machine.stop();
        let grace = Duration::from_millis(self.setup.cfg.grace_ms);
        let mut stopper = Stopper::new(grace, self.setup.cfg.watch());
        loop {
            match stopper.next(&self.state.machine, Instant::now()) {
                StopStep::Term { pid, .. } => children::signal(pid, libc::SIGTERM),
                StopStep::Kill { stage, pid } => {
                    tracing::warn!(
                        stage = self.setup.cfg.stages[stage].name,
                        "did not stop within {grace:?}; killing it"
                    );
                    children::signal(pid, libc::SIGKILL);
                }
                StopStep::Wait(wait) => {
                    self.drain_topics(Instant::now());
                    match exits.recv_timeout(wait) {
                        Ok(exit) => {
                            self.state
                                .machine
                                .exited(exit.pid, exit.kind, Instant::now());
                        }
                        Err(crossbeam::channel::RecvTimeoutError::Timeout) => {}
                        Err(crossbeam::channel::RecvTimeoutError::Disconnected) => {
                            stopper.stop_waiting()
                        }
                    }
                }
                StopStep::Done => break,
            }
        }
        while let Ok(exit) = exits.try_recv() {
            self.state
                .machine
                .exited(exit.pid, exit.kind, Instant::now());
        }
    }

    fn summary(&self, outcome: &Outcome) -> Summary {
        let topics = &self.ports.topics;
        let mut latencies = Vec::new();
        for t in topics {
            latencies.extend(t.latencies());
        }
        Summary {
            config: self.opts.config_path.display().to_string(),
            seconds: self.started.elapsed().as_secs_f64(),
            stop_reason: outcome.reason,
            gave_up: outcome.gave_up.clone(),
            stages: self
                .state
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
                .or_else(|| self.setup.cfg.summary_json.clone()),
        }
    }
}
