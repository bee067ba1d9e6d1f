//! The supervisor's decisions as a pure state machine: per-stage state (pid, status, sticky
//! faults, budget bits, silent output, restart due with backoff, restart limit), moved only by
//! the events below, with the time passed in, like the alert policy (shared/alert). No clock, no
//! process, no shared memory: the run loop (`supervisor.rs`) does the IO (spawning, signals,
//! draining the topics, listing the nodes, publishing Health) and hands its observations here;
//! what the machine decides comes back as values (a restart to make, a run to end, a line to
//! log), which is what the unit and property tests below check.
//!
//! The rules (docs/pipeline.md, "What the supervisor does"):
//! - a started stage is `Starting` (`Restarting` after a restart) until its node exists, then
//!   `Alive`;
//! - an exit is a crash (CRASHED | RESTARTING, sticky) restarted after the backoff, which doubles
//!   from `backoff_ms` to `backoff_max_ms` and resets after a healthy window; more than
//!   `max_restarts` within `window_s` gives up (DEAD; the run ends, unless an observer); a clean
//!   exit of a `finishes_run` stage ends the run; a stage whose required real-time settings were
//!   refused (exit 77) is not restarted;
//! - the sticky faults clear only when the restarted stage publishes again (fresh data); its
//!   downstream stages see their input `Closed` while it is down and `Recovered` for 1 s after;
//! - a topic's deadline miss is counted for its stage only while the stage is running and
//!   expected to publish, and not when its input is silent upstream (that is upstream's miss):
//!   OUTPUT_SILENT until it publishes again;
//! - a budget overrun sets HOP_BUDGET / END_TO_END_BUDGET until the next tick (a counted
//!   warning);
//! - while draining (the scenario finished) or stopping nothing is restarted.

use std::time::{Duration, Instant};

use clearance_messages::health::{fault, stage_flag};
use clearance_messages::{
    services, Health, InputStatus, RecordStatus, StageHealth, StageStatus, MAX_STAGES,
};

use crate::children::ExitKind;
use crate::config::StageConfig;
use crate::monitor::Drained;
use crate::restart::{Decision, Restarter};

/// A stage that has published nothing this long after a (re)start counts as silent.
pub const STARTUP_GRACE: Duration = Duration::from_secs(5);
/// After a restart, the input of the stages downstream shows "recovered" this long.
pub const RECOVERED_FOR: Duration = Duration::from_secs(1);
/// While a stage is starting, its node is looked for this often.
pub const NODE_CHECK_PERIOD: Duration = Duration::from_millis(2);

/// Exit status of a stage whose required real-time settings the system refused.
pub const EXIT_REALTIME_REFUSED: i32 = clearance_config::realtime::EXIT_REFUSED;

/// One stage's state. Read it freely; it changes only through [`Machine`]'s events.
#[derive(Debug, Clone)]
pub struct StageState {
    pub cfg: StageConfig,
    pub pid: Option<u32>,
    pub status: StageStatus,
    pub started_at: Instant,
    pub restart_due: Option<Instant>,
    restarter: Restarter,
    pub restarts: u32,
    pub crashes: u32,
    pub last_exit: Option<String>,
    /// Fault bits that persist until the stage publishes again after a (re)start.
    pub sticky: u32,
    /// Budget fault bits seen since the last tick.
    pub budget_bits: u32,
    pub output_silent: bool,
    pub flowing_since_start: bool,
    pub budget_violations: u64,
    pub deadline_misses: u64,
    pub recovered_until: Option<Instant>,
    /// Samples on its output since the last tick, and the rate they gave.
    pub period_samples: u64,
    pub rate_hz: f32,
    /// Indices of the stages whose topics this stage reads.
    pub inputs: Vec<usize>,
    /// Whether it publishes a watched topic.
    pub publishes: bool,
    /// The process it ran last (a status may come after its exit was seen).
    pub last_pid: Option<u32>,
    /// A recorder: its account from its status topic (None until it published one).
    pub record: Option<RecordAccount>,
}

/// A recorder's account (`RecordStatus`), kept over its restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordAccount {
    /// The process of the newest status.
    pub pid: u32,
    /// Samples not recorded by the earlier processes of the stage.
    pub before: u64,
    /// Samples not recorded by the current process (dropped + lost).
    pub current: u64,
    /// It cannot write now, and the OS error why.
    pub write_failed: bool,
    pub write_error: u32,
    /// `current` grew since the last tick.
    pub dropping: bool,
}

impl RecordAccount {
    /// Samples the stage did not record so far, every process of it together.
    pub fn not_recorded(&self) -> u64 {
        self.before + self.current
    }
}

/// What the machine decided about an exit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExitAction {
    /// A clean exit of a `finishes_run` stage: the scenario is over, drain and stop.
    Finished,
    /// Exited while draining or stopping: it stays down.
    Ended,
    /// Start it again after this delay.
    Restart(Duration),
    /// Left stopped by its policy (`never`, or `on-failure` after exit 0).
    Stay,
    /// Its restart limit is reached: the run ends (exit 3).
    GiveUp,
    /// An observer reached its restart limit: it stays down, the pipeline runs on.
    ObserverDown,
    /// Its required real-time settings were refused (exit 77): not restarted; the run ends
    /// (exit 6) unless it is an observer.
    RealtimeRefused,
}

/// An exit the machine knows the stage of.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExitDecision {
    pub stage: usize,
    pub kind: ExitKind,
    pub action: ExitAction,
}

/// What samples on a stage's topic changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SampleEvent {
    /// The restarted stage published again: its sticky faults are cleared.
    pub publishing_again: bool,
    /// It was silent past its deadline and is not any more.
    pub resumed: bool,
}

/// What a topic's deadline miss changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Miss {
    /// Not this stage's: not running, not yet expected to publish, draining, or its input is
    /// silent upstream.
    NotCounted,
    /// Counted; `first`: the stage has just become silent (OUTPUT_SILENT set).
    Counted { first: bool },
}

/// What [`Machine::health`] needs of a stage's topic, read by the run loop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TopicView {
    pub last_seq: u64,
    pub late_ticks: u32,
    pub source_errors: u32,
}

/// Every stage's state and the run's phase.
#[derive(Debug, Clone)]
pub struct Machine {
    pub stages: Vec<StageState>,
    draining: bool,
    stopping: bool,
    dirty: bool,
    last_tick: Instant,
}

impl Machine {
    /// The stages of `cfgs` (in config order), none started yet.
    pub fn new(cfgs: &[StageConfig], now: Instant) -> Self {
        let stages = cfgs
            .iter()
            .map(|s| StageState {
                inputs: s
                    .inputs
                    .iter()
                    .filter_map(|topic| {
                        cfgs.iter()
                            .position(|p| p.publishes.as_deref() == Some(topic.as_str()))
                    })
                    .collect(),
                publishes: s.publishes.is_some(),
                last_pid: None,
                record: None,
                cfg: s.clone(),
                pid: None,
                status: StageStatus::Starting,
                started_at: now,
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
            })
            .collect();
        Machine {
            stages,
            draining: false,
            stopping: false,
            dirty: true,
            last_tick: now,
        }
    }

    /// Stage `i`'s process `pid` was started at `now`.
    pub fn started(&mut self, i: usize, pid: u32, now: Instant) {
        let s = &mut self.stages[i];
        s.pid = Some(pid);
        s.last_pid = Some(pid);
        s.started_at = now;
        s.restart_due = None;
        s.flowing_since_start = false;
        s.status = if s.restarts > 0 {
            StageStatus::Restarting
        } else {
            StageStatus::Starting
        };
        self.dirty = true;
    }

    /// Stage `i` could not be started again: it stays down with START_FAILED.
    pub fn start_failed(&mut self, i: usize) {
        let s = &mut self.stages[i];
        s.restart_due = None;
        s.sticky |= fault::START_FAILED;
        s.status = StageStatus::Dead;
        self.dirty = true;
    }

    /// The stages whose restart is due at `now` (their due time is taken: start each, then call
    /// [`Machine::started`] or [`Machine::start_failed`]). None while draining or stopping.
    pub fn restarts_due(&mut self, now: Instant) -> Vec<usize> {
        if self.draining || self.stopping {
            return Vec::new();
        }
        let mut due = Vec::new();
        for (i, s) in self.stages.iter_mut().enumerate() {
            if s.restart_due.is_some_and(|t| t <= now) {
                s.restart_due = None;
                due.push(i);
            }
        }
        due
    }

    /// Whether a started stage's node is still awaited.
    pub fn starting(&self) -> bool {
        self.stages
            .iter()
            .any(|s| s.pid.is_some() && s.status != StageStatus::Alive)
    }

    /// The processes whose iceoryx2 node is alive: those stages are up. Returns the stages that
    /// have just come up.
    pub fn nodes_alive(&mut self, pids: &[u32]) -> Vec<usize> {
        let mut up = Vec::new();
        for (i, s) in self.stages.iter_mut().enumerate() {
            if let Some(pid) = s.pid {
                if s.status != StageStatus::Alive && pids.contains(&pid) {
                    s.status = StageStatus::Alive;
                    // Without a topic, being up is all the fresh data it ever gives.
                    if !s.publishes {
                        s.sticky = 0;
                    }
                    up.push(i);
                }
            }
        }
        if !up.is_empty() {
            self.dirty = true;
        }
        up
    }

    /// Samples arrived on stage `i`'s topic (`d`: what one drain found) at `now`.
    pub fn samples(&mut self, i: usize, d: &Drained, now: Instant) -> SampleEvent {
        let mut ev = SampleEvent::default();
        if d.samples == 0 {
            return ev;
        }
        let s = &mut self.stages[i];
        s.period_samples += d.samples;
        if d.hop_over_budget > 0 {
            s.budget_bits |= fault::HOP_BUDGET;
            s.budget_violations += d.hop_over_budget;
        }
        if d.end_to_end_over_budget > 0 {
            s.budget_bits |= fault::END_TO_END_BUDGET;
            s.budget_violations += d.end_to_end_over_budget;
        }
        if s.output_silent {
            s.output_silent = false;
            ev.resumed = true;
            self.dirty = true;
        }
        if !s.flowing_since_start && s.pid.is_some() {
            s.flowing_since_start = true;
            s.status = StageStatus::Alive;
            // Fresh data from the restarted stage: its crash is over.
            if s.sticky != 0 {
                s.sticky = 0;
                s.recovered_until = Some(now + RECOVERED_FOR);
                ev.publishing_again = true;
            }
            self.dirty = true;
        }
        ev
    }

    /// Stage `i`'s topic has just missed its deadline at `now`.
    pub fn deadline_missed(&mut self, i: usize, now: Instant) -> Miss {
        // Silence caused upstream is the upstream stage's miss, not this one's.
        let input_silent = self.stages[i].inputs.iter().any(|&u| {
            let up = &self.stages[u];
            up.output_silent || !up.flowing_since_start || up.pid.is_none()
        });
        let s = &mut self.stages[i];
        let expected = s.pid.is_some()
            && (s.flowing_since_start || now.duration_since(s.started_at) > STARTUP_GRACE);
        if self.draining || self.stopping || !expected || input_silent {
            return Miss::NotCounted;
        }
        s.deadline_misses += 1;
        let first = !s.output_silent;
        if first {
            s.output_silent = true;
            self.dirty = true;
        }
        Miss::Counted { first }
    }

    /// A recorder's status: the stage whose process published it (its running one, or the one
    /// that just exited) takes its counts. Returns the stage, None when it is no stage's.
    pub fn record_status(&mut self, status: &RecordStatus) -> Option<usize> {
        let i = self
            .stages
            .iter()
            .position(|s| s.pid == Some(status.pid))
            .or_else(|| {
                self.stages
                    .iter()
                    .position(|s| s.last_pid == Some(status.pid))
            })?;
        let s = &mut self.stages[i];
        let running = s.pid == Some(status.pid);
        let r = s.record.get_or_insert_with(RecordAccount::default);
        if r.pid != status.pid {
            // A new process of the stage: the old one's count is final.
            r.before += r.current;
            r.current = 0;
            r.pid = status.pid;
        }
        let not_recorded = status.not_recorded();
        let before = *r;
        if not_recorded > r.current {
            r.dropping = true;
        }
        r.current = r.current.max(not_recorded);
        r.write_failed = running && status.write_failed();
        r.write_error = if r.write_failed {
            status.write_error
        } else {
            0
        };
        let changed = r.write_failed != before.write_failed || r.dropping != before.dropping;
        if changed {
            self.dirty = true;
        }
        Some(i)
    }

    /// Process `pid` exited (`kind`) at `now`; None when it is no stage's (any more).
    pub fn exited(&mut self, pid: u32, kind: ExitKind, now: Instant) -> Option<ExitDecision> {
        let i = self.stages.iter().position(|s| s.pid == Some(pid))?;
        let (draining, stopping) = (self.draining, self.stopping);
        self.dirty = true;
        let s = &mut self.stages[i];
        s.pid = None;
        s.last_exit = Some(kind.to_string());
        // A recorder that is gone writes nothing: its crash says so, not a stale write error.
        if let Some(r) = &mut s.record {
            r.write_failed = false;
            r.write_error = 0;
        }
        let decided = |action| {
            Some(ExitDecision {
                stage: i,
                kind,
                action,
            })
        };
        if kind.clean() && s.cfg.finishes_run && !stopping {
            s.status = StageStatus::Dead;
            return decided(ExitAction::Finished);
        }
        if draining || stopping {
            s.status = StageStatus::Dead;
            return decided(ExitAction::Ended);
        }
        s.crashes += u32::from(!kind.clean());
        if kind == ExitKind::Code(EXIT_REALTIME_REFUSED) {
            s.status = StageStatus::Dead;
            s.sticky |= fault::START_FAILED | fault::DEAD;
            return decided(ExitAction::RealtimeRefused);
        }
        s.restarter.on_healthy_for(now.duration_since(s.started_at));
        let action = match s.restarter.on_exit(kind.clean(), now) {
            Decision::RestartAfter(delay) => {
                s.status = StageStatus::Restarting;
                s.sticky |= fault::CRASHED | fault::RESTARTING;
                s.restarts += 1;
                s.restart_due = Some(now + delay);
                ExitAction::Restart(delay)
            }
            Decision::Stay => {
                s.status = StageStatus::Dead;
                s.sticky |= fault::DEAD;
                ExitAction::Stay
            }
            Decision::GiveUp => {
                s.status = StageStatus::Dead;
                s.sticky |= fault::CRASHED | fault::DEAD;
                if s.cfg.observer {
                    ExitAction::ObserverDown
                } else {
                    ExitAction::GiveUp
                }
            }
        };
        decided(action)
    }

    /// The scenario finished: the downstream stages drain; nothing is restarted any more.
    pub fn begin_drain(&mut self) {
        self.draining = true;
        self.cancel_restarts();
    }

    pub fn draining(&self) -> bool {
        self.draining
    }

    /// The run is stopping (a signal, max_seconds, the end of the drain, a restart limit):
    /// nothing is restarted, an exit is the end of the stage.
    pub fn stop(&mut self) {
        self.stopping = true;
        self.cancel_restarts();
    }

    /// A stage waiting for its restart stays down: Dead.
    fn cancel_restarts(&mut self) {
        for s in &mut self.stages {
            if s.restart_due.take().is_some() {
                s.status = StageStatus::Dead;
                self.dirty = true;
            }
        }
    }

    /// The Health tick at `now`: output rates over the period; the `Recovered` input status
    /// ends after its second. Call [`Machine::end_tick`] after Health was published.
    pub fn tick(&mut self, now: Instant) {
        let period = now.duration_since(self.last_tick).as_secs_f64();
        if period > 0.0 {
            for s in &mut self.stages {
                s.rate_hz = (s.period_samples as f64 / period) as f32;
                s.period_samples = 0;
            }
        }
        self.last_tick = now;
        for s in &mut self.stages {
            if s.recovered_until.is_some_and(|t| now >= t) {
                s.recovered_until = None;
                self.dirty = true;
            }
        }
    }

    /// After the tick's Health: the budget bits were shown for one tick.
    pub fn end_tick(&mut self) {
        for s in &mut self.stages {
            s.budget_bits = 0;
            if let Some(r) = &mut s.record {
                r.dropping = false;
            }
        }
    }

    /// Whether Health changed since [`Machine::published`].
    pub fn dirty(&self) -> bool {
        self.dirty
    }

    /// Health was published.
    pub fn published(&mut self) {
        self.dirty = false;
    }

    /// How long the run loop may wait at `now` at most: the tick, or less while a stage starts
    /// (its node is looked for) or a restart is due.
    pub fn timeout(&self, now: Instant, tick: Duration) -> Duration {
        let mut timeout = tick;
        if self.starting() {
            timeout = timeout.min(NODE_CHECK_PERIOD);
        }
        for s in &self.stages {
            if let Some(due) = s.restart_due {
                timeout = timeout.min(due.saturating_duration_since(now));
            }
        }
        timeout
    }

    /// Stage `i`'s fault bits now.
    pub fn faults(&self, i: usize) -> u32 {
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
        if let Some(r) = &s.record {
            if r.write_failed {
                f |= fault::NOT_RECORDING;
            }
            if r.dropping {
                f |= fault::DROPPING;
            }
        }
        f
    }

    /// An input of stage `i` is closed: its publisher is down, faulted or silent.
    pub fn input_closed(&self, i: usize) -> bool {
        self.stages[i].inputs.iter().any(|&u| {
            let up = &self.stages[u];
            up.pid.is_none() || up.sticky != 0 || up.output_silent
        })
    }

    pub fn input_status(&self, i: usize) -> InputStatus {
        if self.input_closed(i) {
            InputStatus::Closed
        } else if self.stages[i]
            .inputs
            .iter()
            .any(|&u| self.stages[u].recovered_until.is_some())
        {
            InputStatus::Recovered
        } else {
            InputStatus::Flowing
        }
    }

    /// The Health publication `seq` stamped `t_ns`, with each stage's topic as `topic` reads it.
    pub fn health(&self, seq: u64, t_ns: u64, topic: impl Fn(usize) -> TopicView) -> Health {
        let mut h = Health::EMPTY;
        h.seq = seq;
        h.t_acquired_ns = t_ns;
        h.stage_count = self.stages.len().min(MAX_STAGES) as u32;
        for i in 0..(h.stage_count as usize) {
            let s = &self.stages[i];
            let t = if s.publishes {
                topic(i)
            } else {
                TopicView::default()
            };
            let mut sh = StageHealth::new(&s.cfg.name);
            sh.pid = s.pid.unwrap_or(0);
            sh.restarts = s.restarts;
            sh.budget_violations = s.budget_violations;
            sh.deadline_misses = s.deadline_misses;
            sh.last_seq = t.last_seq;
            sh.rate_hz = s.rate_hz;
            sh.late_outputs = t.late_ticks;
            // The source's permanent errors (login refused, unknown host, wrong firmware): a
            // state of their own in Health, said in words by the status line.
            sh.source_errors = t.source_errors;
            if let Some(r) = &s.record {
                sh.dropped = r.not_recorded();
                sh.write_error = r.write_error;
            }
            sh.status = s.status as u8;
            sh.input = self.input_status(i) as u8;
            sh.faults = self.faults(i);
            if sh.source_errors != 0 {
                sh.faults |= fault::SOURCE_REFUSED;
            }
            if s.cfg.publishes.as_deref() == Some(services::NEURAL_CLEARANCE) {
                sh.flags |= stage_flag::NEURAL;
            }
            if s.cfg.observer {
                sh.flags |= stage_flag::OBSERVER;
            } else {
                h.faults |= sh.faults;
            }
            h.stages[i] = sh;
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{flowing, killed, pipeline, running};

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_started_stage_is_alive_once_its_node_exists() {
        let t = Instant::now();
        let mut m = Machine::new(&pipeline(), t);
        m.started(1, 7, t);
        assert_eq!(m.stages[1].status, StageStatus::Starting);
        assert!(m.starting());
        assert_eq!(m.timeout(t, 100 * MS), NODE_CHECK_PERIOD);
        assert!(m.nodes_alive(&[8]).is_empty());
        assert_eq!(m.nodes_alive(&[7, 8]), vec![1]);
        assert_eq!(m.stages[1].status, StageStatus::Alive);
        assert!(!m.starting());
        assert_eq!(m.timeout(t, 100 * MS), 100 * MS);
    }

    #[test]
    fn a_crash_is_crashed_and_restarting_then_restarted_after_the_backoff() {
        let t = Instant::now();
        let mut m = running(t);
        let d = m.exited(101, killed(), t + 10 * MS).unwrap();
        assert_eq!(d.stage, 1);
        assert_eq!(d.action, ExitAction::Restart(50 * MS));
        assert_eq!(m.stages[1].status, StageStatus::Restarting);
        let f = m.faults(1);
        assert!(
            f & fault::CRASHED != 0 && f & fault::RESTARTING != 0,
            "{f:#x}"
        );
        // Downstream sees its input closed; the Health of the pipeline is faulted.
        assert!(m.faults(2) & fault::INPUT_CLOSED != 0);
        assert_eq!(m.input_status(2), InputStatus::Closed);
        let h = m.health(1, 0, |_| TopicView::default());
        assert!(h.faults & fault::CRASHED != 0);
        // The restart is due after the backoff, not before; the loop wakes for it.
        assert_eq!(m.timeout(t + 20 * MS, 100 * MS), 40 * MS);
        assert!(m.restarts_due(t + 59 * MS).is_empty());
        assert_eq!(m.restarts_due(t + 60 * MS), vec![1]);
        assert!(m.restarts_due(t + 61 * MS).is_empty(), "taken once");
        m.started(1, 201, t + 60 * MS);
        assert_eq!(m.stages[1].status, StageStatus::Restarting);
        assert_eq!(m.stages[1].restarts, 1);
        assert_eq!(m.stages[1].crashes, 1);
    }

    #[test]
    fn the_crash_clears_only_on_fresh_data_and_downstream_shows_recovered_for_a_second() {
        let t = Instant::now();
        let mut m = running(t);
        m.exited(101, killed(), t).unwrap();
        m.restarts_due(t + 50 * MS);
        m.started(1, 201, t + 50 * MS);
        m.nodes_alive(&[201]);
        // Up, but not publishing yet: still faulted.
        assert_eq!(m.stages[1].status, StageStatus::Alive);
        assert!(m.faults(1) & fault::CRASHED != 0);
        m.tick(t + 2000 * MS);
        assert!(
            m.faults(1) & fault::CRASHED != 0,
            "time alone clears nothing"
        );
        let now = t + 2100 * MS;
        let ev = m.samples(1, &flowing(3), now);
        assert!(ev.publishing_again);
        assert_eq!(m.faults(1), 0);
        assert_eq!(m.input_status(2), InputStatus::Recovered);
        m.tick(now + RECOVERED_FOR - MS);
        assert_eq!(m.input_status(2), InputStatus::Recovered);
        m.tick(now + RECOVERED_FOR);
        assert_eq!(m.input_status(2), InputStatus::Flowing);
    }

    #[test]
    fn the_backoff_doubles_to_its_cap_and_the_limit_ends_the_run() {
        let t = Instant::now();
        let mut m = running(t);
        let mut pid = 101;
        let mut delays = Vec::new();
        let mut now = t;
        loop {
            let d = m.exited(pid, killed(), now).unwrap();
            match d.action {
                ExitAction::Restart(delay) => {
                    delays.push(delay);
                    now += delay;
                    assert_eq!(m.restarts_due(now), vec![1]);
                    pid += 100;
                    m.started(1, pid, now);
                }
                ExitAction::GiveUp => break,
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(delays, [50 * MS, 100 * MS, 200 * MS]);
        assert_eq!(m.stages[1].status, StageStatus::Dead);
        assert!(m.faults(1) & fault::DEAD != 0);
        assert!(m.restarts_due(now + Duration::from_secs(60)).is_empty());
    }

    #[test]
    fn an_observer_at_its_limit_stays_down_and_the_pipeline_runs_on() {
        let t = Instant::now();
        let mut m = running(t);
        let mut pid = 103;
        let mut now = t;
        let last = loop {
            let d = m.exited(pid, ExitKind::Code(1), now).unwrap();
            if let ExitAction::Restart(delay) = d.action {
                now += delay;
                m.restarts_due(now);
                pid += 100;
                m.started(3, pid, now);
            } else {
                break d.action;
            }
        };
        assert_eq!(last, ExitAction::ObserverDown);
        assert!(m.faults(3) & fault::DEAD != 0);
        let h = m.health(1, 0, |_| TopicView::default());
        assert_eq!(
            h.faults, 0,
            "an observer's faults never reach the pipeline's"
        );
        assert!(h.stages[3].faults & fault::DEAD != 0);
        assert!(h.stages[3].flags & stage_flag::OBSERVER != 0);
    }

    #[test]
    fn a_refused_real_time_stage_is_not_restarted() {
        let t = Instant::now();
        let mut m = running(t);
        let d = m
            .exited(101, ExitKind::Code(EXIT_REALTIME_REFUSED), t)
            .unwrap();
        assert_eq!(d.action, ExitAction::RealtimeRefused);
        assert_eq!(m.stages[1].status, StageStatus::Dead);
        assert!(m.faults(1) & fault::START_FAILED != 0);
        assert!(m.restarts_due(t + Duration::from_secs(10)).is_empty());
    }

    #[test]
    fn a_clean_exit_of_the_source_finishes_the_run_and_nothing_restarts_while_draining() {
        let t = Instant::now();
        let mut m = running(t);
        let d = m.exited(100, ExitKind::Code(0), t).unwrap();
        assert_eq!(d.action, ExitAction::Finished);
        m.begin_drain();
        // A downstream stage that dies now is not restarted, and silence is not counted.
        assert_eq!(
            m.exited(101, killed(), t + MS).unwrap().action,
            ExitAction::Ended
        );
        assert!(m.restarts_due(t + Duration::from_secs(5)).is_empty());
        assert_eq!(
            m.deadline_missed(2, t + Duration::from_secs(6)),
            Miss::NotCounted
        );
        // An exit 0 of a stage that does not finish the run stays down under on-failure.
        let mut m = running(t);
        assert_eq!(
            m.exited(101, ExitKind::Code(0), t).unwrap().action,
            ExitAction::Stay
        );
        assert!(m.faults(1) & fault::DEAD != 0);
        // An unknown pid is nobody's.
        assert_eq!(m.exited(999, killed(), t), None);
    }

    #[test]
    fn a_silent_output_misses_once_and_is_cleared_by_fresh_samples() {
        let t = Instant::now();
        let mut m = running(t);
        assert_eq!(
            m.deadline_missed(1, t + 20 * MS),
            Miss::Counted { first: true }
        );
        assert!(m.faults(1) & fault::OUTPUT_SILENT != 0);
        assert!(m.faults(2) & fault::INPUT_CLOSED != 0);
        assert_eq!(
            m.deadline_missed(1, t + 40 * MS),
            Miss::Counted { first: false }
        );
        // The downstream stage's own silence is upstream's miss, not its own.
        assert_eq!(m.deadline_missed(2, t + 40 * MS), Miss::NotCounted);
        assert_eq!(m.stages[1].deadline_misses, 2);
        assert_eq!(m.stages[2].deadline_misses, 0);
        let ev = m.samples(1, &flowing(1), t + 50 * MS);
        assert!(ev.resumed && !ev.publishing_again);
        assert_eq!(m.faults(1), 0);
        assert_eq!(m.faults(2), 0);
    }

    #[test]
    fn a_stage_that_never_published_is_silent_only_after_its_start_up_grace() {
        let t = Instant::now();
        let mut m = Machine::new(&pipeline(), t);
        m.started(0, 100, t);
        m.nodes_alive(&[100]);
        assert_eq!(m.deadline_missed(0, t + STARTUP_GRACE), Miss::NotCounted);
        assert_eq!(
            m.deadline_missed(0, t + STARTUP_GRACE + MS),
            Miss::Counted { first: true }
        );
        // Not started at all: never its miss.
        assert_eq!(
            m.deadline_missed(1, t + STARTUP_GRACE * 2),
            Miss::NotCounted
        );
    }

    #[test]
    fn a_budget_overrun_is_shown_for_one_tick_and_counted() {
        let t = Instant::now();
        let mut m = running(t);
        let d = Drained {
            samples: 10,
            hop_over_budget: 2,
            end_to_end_over_budget: 1,
            lost: 0,
        };
        m.samples(2, &d, t + MS);
        let f = m.faults(2);
        assert!(f & fault::HOP_BUDGET != 0 && f & fault::END_TO_END_BUDGET != 0);
        assert_eq!(m.stages[2].budget_violations, 3);
        m.tick(t + 100 * MS);
        assert!(
            m.faults(2) & fault::HOP_BUDGET != 0,
            "shown in the tick's Health"
        );
        m.end_tick();
        assert_eq!(m.faults(2), 0);
        assert_eq!(m.stages[2].budget_violations, 3);
        assert!(
            (m.stages[2].rate_hz - 150.0).abs() < 1.0,
            "{}",
            m.stages[2].rate_hz
        );
    }

    #[test]
    fn stopping_restarts_nothing_and_every_exit_ends_its_stage() {
        let t = Instant::now();
        let mut m = running(t);
        m.exited(101, killed(), t).unwrap();
        assert!(m.stages[1].restart_due.is_some());
        m.stop();
        assert!(m.stages[1].restart_due.is_none());
        assert!(m.restarts_due(t + Duration::from_secs(1)).is_empty());
        for pid in [100, 102, 103] {
            assert_eq!(
                m.exited(pid, ExitKind::Signal(libc::SIGTERM), t)
                    .unwrap()
                    .action,
                ExitAction::Ended
            );
        }
        assert!(m.stages.iter().all(|s| s.pid.is_none()));
        assert!(m.stages.iter().all(|s| s.status == StageStatus::Dead));
    }

    #[test]
    fn health_carries_the_topics_and_the_flags() {
        let t = Instant::now();
        let mut cfgs = pipeline();
        cfgs[2].publishes = Some(services::NEURAL_CLEARANCE.into());
        let mut m = Machine::new(&cfgs, t);
        m.started(0, 100, t);
        let h = m.health(9, 5, |i| TopicView {
            last_seq: 40 + i as u64,
            late_ticks: 2,
            source_errors: u32::from(i == 0),
        });
        assert_eq!((h.seq, h.t_acquired_ns, h.stage_count), (9, 5, 4));
        assert_eq!(h.stages[0].last_seq, 40);
        assert_eq!(h.stages[0].late_outputs, 2);
        assert!(h.stages[0].faults & fault::SOURCE_REFUSED != 0);
        assert_eq!(h.stages[0].pid, 100);
        assert!(h.stages[2].flags & stage_flag::NEURAL != 0);
        assert_eq!(h.stages[3].last_seq, 0, "no topic, no topic view");
        assert!(m.dirty());
        m.published();
        assert!(!m.dirty());
    }

    /// A recorder's status (stage 3, the observer, pid 103).
    fn record_status(pid: u32, dropped: u64, lost: u64, failed: bool) -> RecordStatus {
        let mut st = RecordStatus::EMPTY;
        st.pid = pid;
        st.dropped[0] = dropped;
        st.lost[4] = lost;
        if failed {
            st.flags = clearance_messages::record::record_flag::WRITE_FAILED;
            st.write_error = 28;
        }
        st
    }

    #[test]
    fn a_recorders_drops_show_in_health_and_never_reach_the_pipelines_faults() {
        let t = Instant::now();
        let mut m = running(t);
        let health = |m: &Machine| m.health(1, 1, |_| TopicView::default());
        assert_eq!(m.record_status(&record_status(103, 0, 0, false)), Some(3));
        let h = health(&m);
        assert_eq!((h.stages[3].dropped, h.stages[3].faults), (0, 0));
        m.published();

        // The disk fills up: dropped and not writing, said at once (Health is due).
        assert_eq!(m.record_status(&record_status(103, 40, 2, true)), Some(3));
        assert!(m.dirty());
        let h = health(&m);
        assert_eq!(h.stages[3].dropped, 42);
        assert_eq!(h.stages[3].write_error, 28);
        assert_eq!(h.stages[3].faults, fault::NOT_RECORDING | fault::DROPPING);
        assert_eq!(
            h.faults, 0,
            "an observer's trouble never reaches the pipeline's faults"
        );
        // DROPPING lasts until the end of the tick; NOT_RECORDING while it cannot write.
        m.end_tick();
        m.record_status(&record_status(103, 40, 2, true));
        assert_eq!(health(&m).stages[3].faults, fault::NOT_RECORDING);
        // Writing again: the count stays, the faults go.
        m.record_status(&record_status(103, 45, 2, false));
        m.end_tick();
        let h = health(&m);
        assert_eq!((h.stages[3].dropped, h.stages[3].faults), (47, 0));
        assert_eq!(h.stages[3].write_error, 0);

        // Killed while failing: no stale write error; its last status after the exit still
        // counts; the restarted process's counts add to the old one's.
        m.record_status(&record_status(103, 50, 2, true));
        let d = m.exited(103, killed(), t + 10 * MS).unwrap();
        assert_eq!(d.stage, 3);
        assert_eq!(m.record_status(&record_status(103, 60, 2, true)), Some(3));
        let h = health(&m);
        assert_eq!(h.stages[3].dropped, 62);
        assert_eq!(h.stages[3].faults & fault::NOT_RECORDING, 0);
        m.started(3, 203, t + 100 * MS);
        m.record_status(&record_status(203, 3, 0, false));
        assert_eq!(health(&m).stages[3].dropped, 65);
        // A status of no stage's process is ignored.
        assert_eq!(m.record_status(&record_status(999, 1, 0, true)), None);
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        /// One thing that happens to the pipeline of [`pipeline`], `dt_ms` after the last.
        #[derive(Debug, Clone)]
        enum Event {
            /// The process of stage `i` exits (killed, or with the status).
            Exit {
                i: usize,
                code: Option<i32>,
            },
            /// Samples on stage `i`'s topic, some over budget.
            Samples {
                i: usize,
                n: u64,
                over: u64,
            },
            /// Stage `i`'s topic misses its deadline.
            Miss {
                i: usize,
            },
            /// The nodes of every running stage are seen alive.
            NodesUp,
            Tick,
        }

        fn event() -> impl Strategy<Value = Event> {
            prop_oneof![
                3 => (0..4usize, prop::option::of(prop_oneof![Just(0), Just(1), Just(77)]))
                    .prop_map(|(i, code)| Event::Exit { i, code }),
                4 => (0..3usize, 1..20u64, 0..3u64)
                    .prop_map(|(i, n, over)| Event::Samples { i, n, over }),
                2 => (0..3usize).prop_map(|i| Event::Miss { i }),
                2 => Just(Event::NodesUp),
                1 => Just(Event::Tick),
            ]
        }

        /// Drives the machine as the run loop does: restarts that are due are made before each
        /// event. Checks the invariants after every step.
        fn run(events: &[(u64, Event)]) -> Result<(), TestCaseError> {
            let cfgs = pipeline();
            let policy = cfgs[0].restart.clone();
            let t0 = Instant::now();
            let mut m = running(t0);
            let mut now = t0;
            let mut next_pid = 1000;
            let mut restarts_at: Vec<Vec<Instant>> = vec![Vec::new(); 4];
            let mut last_delay: Vec<Option<Duration>> = vec![None; 4];
            let mut ended = false;
            for (dt, ev) in events {
                now += Duration::from_millis(*dt);
                if !ended {
                    for i in m.restarts_due(now) {
                        prop_assert!(m.stages[i].pid.is_none());
                        next_pid += 1;
                        m.started(i, next_pid, now);
                    }
                }
                let crashed_before: Vec<bool> = m
                    .stages
                    .iter()
                    .map(|s| s.sticky & fault::CRASHED != 0)
                    .collect();
                let mut fresh = [false; 4];
                match ev {
                    Event::Exit { i, code } => {
                        let Some(pid) = m.stages[*i].pid else {
                            continue;
                        };
                        let kind = code.map_or(ExitKind::Signal(9), ExitKind::Code);
                        let d = m.exited(pid, kind, now).unwrap();
                        prop_assert_eq!(d.stage, *i);
                        match d.action {
                            ExitAction::Restart(delay) => {
                                prop_assert!(!ended);
                                prop_assert!(delay >= Duration::from_millis(policy.backoff_ms));
                                prop_assert!(delay <= Duration::from_millis(policy.backoff_max_ms));
                                // Doubling, unless the stage ran a whole healthy window.
                                if let Some(last) = last_delay[*i] {
                                    prop_assert!(
                                        delay
                                            == (last * 2)
                                                .min(Duration::from_millis(policy.backoff_max_ms))
                                            || delay == Duration::from_millis(policy.backoff_ms)
                                    );
                                }
                                last_delay[*i] = Some(delay);
                                restarts_at[*i].push(now);
                                prop_assert!(m.faults(*i) & fault::CRASHED != 0);
                            }
                            ExitAction::Finished => {
                                prop_assert!(kind.clean() && m.stages[*i].cfg.finishes_run);
                                m.begin_drain();
                                ended = true;
                            }
                            ExitAction::GiveUp => {
                                // Only after max_restarts restarts within the window.
                                let window = Duration::from_secs(policy.window_s);
                                let recent = restarts_at[*i]
                                    .iter()
                                    .filter(|t| now.duration_since(**t) < window)
                                    .count();
                                prop_assert!(recent >= policy.max_restarts as usize);
                                m.stop();
                                ended = true;
                            }
                            ExitAction::RealtimeRefused => {
                                prop_assert_eq!(kind, ExitKind::Code(EXIT_REALTIME_REFUSED));
                                prop_assert!(m.stages[*i].restart_due.is_none());
                            }
                            ExitAction::Stay | ExitAction::ObserverDown | ExitAction::Ended => {}
                        }
                    }
                    Event::Samples { i, n, over } => {
                        if m.stages[*i].pid.is_none() {
                            continue; // a dead process publishes nothing
                        }
                        let d = Drained {
                            samples: *n,
                            hop_over_budget: *over,
                            end_to_end_over_budget: 0,
                            lost: 0,
                        };
                        m.samples(*i, &d, now);
                        fresh[*i] = true;
                        if *over > 0 {
                            prop_assert!(m.faults(*i) & fault::HOP_BUDGET != 0);
                        }
                        prop_assert!(!m.stages[*i].output_silent);
                    }
                    Event::Miss { i } => {
                        let before = m.stages[*i].deadline_misses;
                        let counted = m.deadline_missed(*i, now);
                        let s = &m.stages[*i];
                        match counted {
                            Miss::Counted { .. } => {
                                prop_assert!(s.pid.is_some() && !ended);
                                prop_assert_eq!(s.deadline_misses, before + 1);
                                prop_assert!(m.faults(*i) & fault::OUTPUT_SILENT != 0);
                            }
                            Miss::NotCounted => prop_assert_eq!(s.deadline_misses, before),
                        }
                    }
                    Event::NodesUp => {
                        let pids: Vec<u32> = m.stages.iter().filter_map(|s| s.pid).collect();
                        m.nodes_alive(&pids);
                    }
                    Event::Tick => {
                        m.tick(now);
                        m.end_tick();
                    }
                }
                // Invariants, after every event:
                for i in 0..4 {
                    let s = &m.stages[i];
                    // A crash clears only on the stage's own fresh data (for a stage without a
                    // topic: on its node being up).
                    let cleared_by = fresh[i] || (!s.publishes && matches!(ev, Event::NodesUp));
                    if crashed_before[i] && !cleared_by {
                        prop_assert!(s.sticky & fault::CRASHED != 0);
                    }
                    // A stage that is not running is never fault-free, unless the run is over
                    // and it ended with it.
                    if s.pid.is_none() && !ended {
                        prop_assert!(m.faults(i) != 0, "stage {} down without a fault", i);
                        // ... and it is either waiting for its restart or dead.
                        prop_assert!(
                            s.restart_due.is_some() || s.status == StageStatus::Dead,
                            "stage {} forgotten: {:?}",
                            i,
                            s.status
                        );
                    }
                    // A running stage never waits for a restart.
                    if s.pid.is_some() {
                        prop_assert!(s.restart_due.is_none());
                    }
                    // A safety-path stage with a fault makes the pipeline's Health faulted.
                    let h = m.health(1, 0, |_| TopicView::default());
                    if !s.cfg.observer && m.faults(i) != 0 {
                        prop_assert!(h.faults & m.faults(i) != 0);
                    }
                    // Its readers' input is closed while it is down.
                    if s.pid.is_none() {
                        for (j, r) in m.stages.iter().enumerate() {
                            if r.inputs.contains(&i) {
                                prop_assert_eq!(m.input_status(j), InputStatus::Closed);
                            }
                        }
                    }
                    // Restarts within any window never exceed the limit.
                    let window = Duration::from_secs(policy.window_s);
                    for (k, t) in restarts_at[i].iter().enumerate() {
                        let in_window = restarts_at[i][k..]
                            .iter()
                            .filter(|u| u.duration_since(*t) < window)
                            .count();
                        prop_assert!(in_window <= policy.max_restarts as usize);
                    }
                }
                if ended {
                    prop_assert!(m.restarts_due(now + Duration::from_secs(3600)).is_empty());
                }
            }
            Ok(())
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(400))]

            #[test]
            fn the_machine_keeps_its_invariants(
                events in prop::collection::vec((0..300u64, event()), 1..120)
            ) {
                run(&events)?;
            }
        }
    }
}
