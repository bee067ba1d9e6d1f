//! The run loop's decisions, one handler per event: a child's exit, a topic's samples, a topic's
//! deadline, a recorder's status, the signal, the clock and the Health tick. Each moves the pure
//! machine ([`crate::machine`]) and the run's own state (the drain, the stop, why the run ends)
//! and answers with what the loop must do (publish Health now, start a stage, count a miss, stop).
//! No clock, no process, no shared memory: `supervisor.rs` does the IO around it, which keeps
//! every handler a unit test away.

use std::time::{Duration, Instant};

use clearance_messages::RecordStatus;

use crate::children::Exit;
use crate::deadline::TopicDeadlines;
use crate::exit_code::ExitCode;
use crate::machine::{ExitAction, ExitDecision, Machine, Miss, SampleEvent, NODE_CHECK_PERIOD};
use crate::monitor::Drained;
use crate::summary::StopReason;

/// The exits of one pass, decided.
#[derive(Debug, Default)]
pub struct Exits {
    /// Each exit of a stage's process with the machine's decision, in the order they came.
    pub decided: Vec<(Exit, ExitDecision)>,
    /// Health must be published now, before anything else of the pass (a death is said at once;
    /// while draining the finished source is not a fault and must not look like one).
    pub health_now: bool,
}

/// A recorder's write state that changed with its status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Writing {
    /// It has just failed to write (its samples are dropped and counted).
    Failed,
    /// It writes again.
    Again,
}

/// How the run ended: the stop's reason, the exit code and the stage that made it end early.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    pub reason: StopReason,
    pub code: ExitCode,
    pub gave_up: Option<String>,
}

/// Why the run ends early, from an exit.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Ended {
    GaveUp(String),
    Refused(String),
}

/// The machine and the run's own state, moved by the loop's handlers.
pub struct RunState {
    /// Every decision about the stages.
    pub machine: Machine,
    /// The stage index of each watched topic, and the topics' deadlines (in that order).
    topic_stage: Vec<usize>,
    deadlines: TopicDeadlines,
    /// How long the downstream stages drain after the scenario finished.
    drain: Duration,
    drain_until: Option<Instant>,
    /// max_seconds after the stages were started.
    run_until: Option<Instant>,
    stop: Option<StopReason>,
    ended: Option<Ended>,
    last_node_check: Option<Instant>,
}

impl RunState {
    /// `machine` with the watched topics (`topic_stage`: the stage each topic is published by,
    /// `deadline`: its deadline), their deadlines counted from `now`.
    pub fn new(
        machine: Machine,
        topic_stage: Vec<usize>,
        deadline: Vec<Duration>,
        drain: Duration,
        now: Instant,
    ) -> Self {
        RunState {
            machine,
            topic_stage,
            deadlines: TopicDeadlines::new(deadline, now),
            drain,
            drain_until: None,
            run_until: None,
            stop: None,
            ended: None,
            last_node_check: None,
        }
    }

    /// Every stage was started at `now`: the run lasts `max_seconds` (0: until stopped).
    pub fn begin(&mut self, now: Instant, max_seconds: f64) {
        self.run_until = (max_seconds > 0.0).then(|| now + Duration::from_secs_f64(max_seconds));
    }

    /// How long the loop may wait at `now` at most: the machine's timeout (`tick`, or less while
    /// a stage starts or a restart is due), or less when the drain ends sooner.
    pub fn timeout(&self, now: Instant, tick: Duration) -> Duration {
        let timeout = self.machine.timeout(now, tick);
        match self.drain_until {
            Some(d) => timeout.min(d.saturating_duration_since(now)),
            None => timeout,
        }
    }

    /// Child exits, reaped by `now`: the machine decides each. A clean exit of the source begins
    /// the drain; a restart limit or a refused safety-path stage ends the run.
    pub fn on_exits(&mut self, exits: impl IntoIterator<Item = Exit>, now: Instant) -> Exits {
        let mut decided = Vec::new();
        for exit in exits {
            let Some(d) = self.machine.exited(exit.pid, exit.kind, now) else {
                continue; // no stage's process (any more)
            };
            let stage = &self.machine.stages[d.stage].cfg;
            let end = match d.action {
                ExitAction::Finished => {
                    self.machine.begin_drain();
                    self.drain_until.get_or_insert(now + self.drain);
                    None
                }
                ExitAction::GiveUp => Some((StopReason::GaveUp, Ended::GaveUp(stage.name.clone()))),
                ExitAction::RealtimeRefused if !stage.observer => Some((
                    StopReason::RealtimeRefused,
                    Ended::Refused(stage.name.clone()),
                )),
                _ => None,
            };
            if let Some((reason, ended)) = end {
                self.stop = Some(reason);
                self.ended.get_or_insert(ended);
            }
            decided.push((exit, d));
        }
        let health_now = !decided.is_empty() && !self.machine.draining() && self.machine.dirty();
        Exits {
            decided,
            health_now,
        }
    }

    /// One drain of watched topic `topic` at `now` (`d`: what it found). Returns None when it
    /// found nothing, else what the samples changed.
    pub fn on_samples(&mut self, topic: usize, d: &Drained, now: Instant) -> Option<SampleEvent> {
        (d.samples > 0).then(|| self.machine.samples(self.topic_stage[topic], d, now))
    }

    /// The watch of topic `topic` at `now` (`fresh`: it delivered samples since the last watch):
    /// whether it missed its deadline, and whether that miss is its stage's.
    pub fn on_deadline(&mut self, topic: usize, fresh: bool, now: Instant) -> Miss {
        if self.deadlines.missed(topic, fresh, now) {
            self.machine.deadline_missed(self.topic_stage[topic], now)
        } else {
            Miss::NotCounted
        }
    }

    /// A recorder's status: the stage it is of, and its write state when that changed.
    pub fn on_record_status(&mut self, status: &RecordStatus) -> Option<(usize, Option<Writing>)> {
        let failed = |m: &Machine, i: usize| m.stages[i].record.is_some_and(|r| r.write_failed);
        let before = self
            .machine
            .stages
            .iter()
            .position(|s| s.record.is_some_and(|r| r.pid == status.pid))
            .map(|i| failed(&self.machine, i));
        let i = self.machine.record_status(status)?;
        let now_failed = failed(&self.machine, i);
        let change = if now_failed && before != Some(true) {
            Some(Writing::Failed)
        } else if !now_failed && before == Some(true) {
            Some(Writing::Again)
        } else {
            None
        };
        Some((i, change))
    }

    /// Whether to look for the starting stages' nodes at `now` (at most every
    /// [`NODE_CHECK_PERIOD`]: listing the nodes costs about 0.1 ms); taken when it says so.
    pub fn node_check_due(&mut self, now: Instant) -> bool {
        let due = self.machine.starting()
            && self
                .last_node_check
                .is_none_or(|t| now.duration_since(t) >= NODE_CHECK_PERIOD);
        if due {
            self.last_node_check = Some(now);
        }
        due
    }

    /// SIGINT or SIGTERM: the run stops (unless it already ends for another reason).
    pub fn on_signal(&mut self) {
        self.stop.get_or_insert(StopReason::Signal);
    }

    /// The clock at `now`: max_seconds passed, or the drain is over.
    pub fn on_clock(&mut self, now: Instant) {
        if self.run_until.is_some_and(|t| now >= t) {
            self.stop.get_or_insert(StopReason::MaxSeconds);
        }
        if self.drain_until.is_some_and(|t| now >= t) {
            self.stop.get_or_insert(StopReason::Finished);
        }
    }

    /// The Health tick at `now` (call [`RunState::end_tick`] after its Health).
    pub fn on_tick(&mut self, now: Instant) {
        self.machine.tick(now);
    }

    pub fn end_tick(&mut self) {
        self.machine.end_tick();
    }

    /// Whether Health is due at the end of a pass (`tick`: the pass had the tick): on the tick
    /// and on every change, never while draining.
    pub fn health_due(&self, tick: bool) -> bool {
        !self.machine.draining() && (tick || self.machine.dirty())
    }

    /// Why the run stops, once it does.
    pub fn stopping(&self) -> Option<StopReason> {
        self.stop
    }

    /// The run is over: the reason it stopped, its exit code and the stage that ended it.
    pub fn outcome(&self) -> Option<Outcome> {
        let reason = self.stop?;
        let (code, gave_up) = match &self.ended {
            Some(Ended::GaveUp(name)) => (ExitCode::GaveUp, Some(name.clone())),
            Some(Ended::Refused(name)) => (ExitCode::RealtimeRefused, Some(name.clone())),
            None => (ExitCode::Ok, None),
        };
        Some(Outcome {
            reason,
            code,
            gave_up,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_messages::health::fault;
    use clearance_messages::record::record_flag;
    use clearance_messages::StageStatus;

    use crate::children::ExitKind;
    use crate::fixtures::{flowing, killed, pipeline, running};
    use crate::machine::TopicView;

    const MS: Duration = Duration::from_millis(1);
    const DEADLINE: Duration = Duration::from_millis(20);
    const DRAIN: Duration = Duration::from_millis(100);

    /// The fixture pipeline running at `t` (acquire 100, fk 101, alert 102, view 103), its
    /// three topics watched (topic i is stage i's), Health published.
    fn state(t: Instant) -> RunState {
        let mut st = RunState::new(running(t), vec![0, 1, 2], vec![DEADLINE; 3], DRAIN, t);
        st.begin(t, 0.0);
        st.machine.published();
        st
    }

    fn exit(pid: u32, kind: ExitKind, t: Instant) -> Exit {
        Exit {
            pid,
            kind,
            reaped: t,
        }
    }

    fn action(exits: &Exits) -> Vec<(usize, ExitAction)> {
        exits
            .decided
            .iter()
            .map(|(_, d)| (d.stage, d.action.clone()))
            .collect()
    }

    #[test]
    fn a_crash_is_decided_and_said_at_once_and_a_strangers_exit_is_ignored() {
        let t = Instant::now();
        let mut st = state(t);
        let exits = st.on_exits([exit(999, killed(), t)], t);
        assert!(exits.decided.is_empty() && !exits.health_now);

        let exits = st.on_exits([exit(101, killed(), t)], t);
        assert_eq!(action(&exits), vec![(1, ExitAction::Restart(50 * MS))]);
        assert!(
            exits.health_now,
            "the death's Health goes out before the topics"
        );
        let fk = &st.machine.stages[1];
        assert_eq!(fk.status, StageStatus::Restarting);
        assert_eq!(fk.restart_due, Some(t + 50 * MS));
        assert!(st.machine.faults(1) & fault::CRASHED != 0);
        assert_eq!(st.timeout(t, 100 * MS), 50 * MS, "woken for the restart");
        assert_eq!(st.stopping(), None);
        st.on_clock(t + 50 * MS);
        assert_eq!(st.outcome(), None, "a crash does not end the run");
    }

    #[test]
    fn the_sources_clean_exit_drains_without_health_then_the_run_finishes() {
        let t = Instant::now();
        let mut st = state(t);
        let exits = st.on_exits([exit(100, ExitKind::Code(0), t)], t);
        assert_eq!(action(&exits), vec![(0, ExitAction::Finished)]);
        assert!(!exits.health_now, "the finished source is no fault");
        assert!(st.machine.draining());
        assert!(!st.health_due(true), "no Health while draining");
        assert_eq!(
            st.timeout(t + 60 * MS, 100 * MS),
            40 * MS,
            "woken at the drain's end"
        );
        // Downstream exits while draining end their stage; nothing restarts.
        let exits = st.on_exits([exit(101, killed(), t + 10 * MS)], t + 10 * MS);
        assert_eq!(action(&exits), vec![(1, ExitAction::Ended)]);
        assert!(st.machine.restarts_due(t + DRAIN).is_empty());
        st.on_clock(t + DRAIN - MS);
        assert_eq!(st.stopping(), None);
        st.on_clock(t + DRAIN);
        let outcome = st.outcome().unwrap();
        assert_eq!(outcome.reason, StopReason::Finished);
        assert_eq!((outcome.code, outcome.gave_up), (ExitCode::Ok, None));
    }

    #[test]
    fn a_safety_stage_at_its_restart_limit_ends_the_run_with_exit_3() {
        let t = Instant::now();
        let mut st = state(t);
        let mut pid = 101;
        for k in 0..3 {
            let now = t + k * 300 * MS;
            let exits = st.on_exits([exit(pid, killed(), now)], now);
            assert!(matches!(action(&exits)[0], (1, ExitAction::Restart(_))));
            pid += 10;
            st.machine.started(1, pid, now + 250 * MS);
        }
        let exits = st.on_exits([exit(pid, killed(), t + MS * 900)], t + MS * 900);
        assert_eq!(action(&exits), vec![(1, ExitAction::GiveUp)]);
        assert_eq!(st.stopping(), Some(StopReason::GaveUp));
        st.on_signal();
        let outcome = st.outcome().unwrap();
        assert_eq!(outcome.reason, StopReason::GaveUp, "the first reason stays");
        assert_eq!(outcome.code, ExitCode::GaveUp);
        assert_eq!(outcome.gave_up.as_deref(), Some("fk"));
    }

    #[test]
    fn a_refused_real_time_stage_ends_the_run_with_exit_6_unless_an_observer() {
        let t = Instant::now();
        let mut st = state(t);
        let refused = ExitKind::Code(crate::machine::EXIT_REALTIME_REFUSED);
        let exits = st.on_exits([exit(103, refused, t)], t);
        assert_eq!(action(&exits), vec![(3, ExitAction::RealtimeRefused)]);
        assert_eq!(
            st.stopping(),
            None,
            "the observer stays down, the run goes on"
        );

        let exits = st.on_exits([exit(102, refused, t)], t);
        assert_eq!(action(&exits), vec![(2, ExitAction::RealtimeRefused)]);
        let outcome = st.outcome().unwrap();
        assert_eq!(outcome.reason, StopReason::RealtimeRefused);
        assert_eq!(outcome.code, ExitCode::RealtimeRefused);
        assert_eq!(outcome.gave_up.as_deref(), Some("alert"));
    }

    #[test]
    fn a_topics_samples_reach_its_stage_and_clear_its_crash() {
        let t = Instant::now();
        let mut st = state(t);
        st.on_exits([exit(101, killed(), t)], t);
        st.machine.started(1, 201, t + 50 * MS);
        assert_eq!(st.on_samples(1, &Drained::default(), t + 60 * MS), None);
        assert!(st.machine.faults(1) & fault::CRASHED != 0);
        let ev = st.on_samples(1, &flowing(3), t + 60 * MS).unwrap();
        assert!(ev.publishing_again);
        assert_eq!(st.machine.stages[1].status, StageStatus::Alive);
        assert_eq!(st.machine.faults(1), 0);
        // Budget overruns on the alert's topic are the alert stage's.
        let late = Drained {
            samples: 2,
            hop_over_budget: 2,
            ..Drained::default()
        };
        st.on_samples(2, &late, t + 70 * MS).unwrap();
        assert_eq!(st.machine.stages[2].budget_violations, 2);
        assert_eq!(st.machine.stages[1].budget_violations, 0);
    }

    #[test]
    fn a_silent_topic_misses_once_per_deadline_and_its_readers_are_not_blamed() {
        let t = Instant::now();
        let mut st = state(t);
        assert_eq!(
            st.on_deadline(1, false, t + DEADLINE - MS),
            Miss::NotCounted
        );
        assert_eq!(
            st.on_deadline(1, false, t + DEADLINE),
            Miss::Counted { first: true }
        );
        assert!(st.machine.faults(1) & fault::OUTPUT_SILENT != 0);
        assert!(st.machine.dirty(), "said in the pass's Health");
        // fk's silence is upstream of the alert: not the alert's miss.
        assert_eq!(st.on_deadline(2, false, t + DEADLINE), Miss::NotCounted);
        assert_eq!(st.machine.stages[2].deadline_misses, 0);
        assert_eq!(
            st.on_deadline(1, false, t + DEADLINE + MS),
            Miss::NotCounted
        );
        assert_eq!(
            st.on_deadline(1, false, t + 2 * DEADLINE),
            Miss::Counted { first: false }
        );
        assert_eq!(st.machine.stages[1].deadline_misses, 2);
        // Fresh samples end the silence and restart the deadline.
        st.on_samples(1, &flowing(1), t + 45 * MS).unwrap();
        assert_eq!(st.on_deadline(1, true, t + 45 * MS), Miss::NotCounted);
        assert_eq!(st.machine.faults(1) & fault::OUTPUT_SILENT, 0);
        assert_eq!(st.on_deadline(1, false, t + 60 * MS), Miss::NotCounted);
    }

    fn record_status(pid: u32, dropped: u64, failed: bool) -> RecordStatus {
        let mut s = RecordStatus::EMPTY;
        s.pid = pid;
        s.dropped[0] = dropped;
        if failed {
            s.flags = record_flag::WRITE_FAILED;
            s.write_error = 28;
        }
        s
    }

    #[test]
    fn a_recorders_write_failure_and_its_end_are_each_said_once() {
        let t = Instant::now();
        let mut st = state(t);
        assert_eq!(
            st.on_record_status(&record_status(103, 0, false)),
            Some((3, None))
        );
        assert_eq!(
            st.on_record_status(&record_status(103, 4, true)),
            Some((3, Some(Writing::Failed)))
        );
        assert!(st.machine.faults(3) & fault::NOT_RECORDING != 0);
        assert_eq!(
            st.on_record_status(&record_status(103, 9, true)),
            Some((3, None))
        );
        assert_eq!(
            st.on_record_status(&record_status(103, 9, false)),
            Some((3, Some(Writing::Again)))
        );
        assert_eq!(st.on_record_status(&record_status(999, 1, true)), None);
    }

    #[test]
    fn a_signal_stops_the_run_cleanly() {
        let t = Instant::now();
        let mut st = state(t);
        assert_eq!(st.outcome(), None);
        st.on_signal();
        let outcome = st.outcome().unwrap();
        assert_eq!(outcome.reason, StopReason::Signal);
        assert_eq!((outcome.code, outcome.gave_up), (ExitCode::Ok, None));
        // The drain ending meanwhile does not change why it stopped.
        st.on_exits([exit(100, ExitKind::Code(0), t)], t);
        st.on_clock(t + DRAIN);
        assert_eq!(st.stopping(), Some(StopReason::Signal));
    }

    #[test]
    fn max_seconds_stops_the_run_when_it_passed_and_zero_never() {
        let t = Instant::now();
        let mut st = state(t);
        st.begin(t, 2.0);
        st.on_clock(t + Duration::from_millis(1999));
        assert_eq!(st.stopping(), None);
        st.on_clock(t + Duration::from_secs(2));
        assert_eq!(st.stopping(), Some(StopReason::MaxSeconds));

        let mut st = state(t);
        st.on_clock(t + Duration::from_secs(3600));
        assert_eq!(st.stopping(), None);
    }

    #[test]
    fn the_tick_publishes_health_with_its_budget_overruns_once() {
        let t = Instant::now();
        let mut st = state(t);
        assert!(!st.health_due(false), "nothing changed");
        assert!(st.health_due(true), "Health on every tick");
        let late = Drained {
            samples: 10,
            end_to_end_over_budget: 1,
            ..Drained::default()
        };
        st.on_samples(2, &late, t + 5 * MS);
        st.on_tick(t + Duration::from_secs(1));
        let health = |st: &RunState| st.machine.health(1, 1, |_| TopicView::default());
        assert!(health(&st).stages[2].faults & fault::END_TO_END_BUDGET != 0);
        assert_eq!(
            st.machine.stages[2].rate_hz, 15.0,
            "the 5 samples at the start too"
        );
        st.end_tick();
        assert_eq!(health(&st).stages[2].faults, 0, "shown for one tick");
    }

    #[test]
    fn starting_stages_nodes_are_looked_for_every_2_ms_and_only_while_one_starts() {
        let t = Instant::now();
        let mut st = RunState::new(
            crate::machine::Machine::new(&pipeline(), t),
            vec![0, 1, 2],
            vec![DEADLINE; 3],
            DRAIN,
            t,
        );
        assert!(!st.node_check_due(t), "nothing started");
        st.machine.started(0, 100, t);
        assert!(st.node_check_due(t));
        assert!(!st.node_check_due(t + MS));
        assert!(st.node_check_due(t + NODE_CHECK_PERIOD));
        st.machine.nodes_alive(&[100]);
        assert!(!st.node_check_due(t + 10 * MS), "every started stage is up");
    }
}
