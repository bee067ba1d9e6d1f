//! Watching the pipeline topics: samples, sequence gaps, per-hop and end-to-end latency from the
//! payload stamps, and the alert states.

use std::time::Instant;

use anyhow::{bail, Result};
use clearance_messages::Topic as Registered;
use clearance_messages::{
    services, Alert, AlertState, ArmGeometry, ArmState, Clearance, NeuralClearance, Payload, Stage,
    Stamps,
};
use iceoryx2::prelude::*;
use serde::Serialize;

use clearance_runtime::Watcher;

use crate::config::{Budgets, StageConfig};
use crate::latency::{Latency, LatencyReport};

/// A measured path: from one stamp (None = t_acquired) to another.
#[derive(Debug, Clone, Copy)]
struct Path {
    from: Option<Stage>,
    to: Stage,
}

impl Path {
    fn ns(self, seq_t_acquired: u64, stamps: &Stamps) -> Option<u64> {
        match self.from {
            None => stamps.since_acquired_ns(seq_t_acquired, self.to),
            Some(from) => stamps.hop_ns(from, self.to),
        }
    }
}

/// The stage that stamps a topic and the hop that leads into it.
fn topic_paths(topic: &str) -> Option<(Stage, Path)> {
    let hop = |from, to| Path { from, to };
    Some(match topic {
        services::ARM_STATE => (Stage::Acquire, hop(None, Stage::Acquire)),
        services::ARM_GEOMETRY => (Stage::Fk, hop(Some(Stage::Acquire), Stage::Fk)),
        services::CLEARANCE => (Stage::Distance, hop(Some(Stage::Fk), Stage::Distance)),
        services::NEURAL_CLEARANCE => (Stage::Infer, hop(Some(Stage::Acquire), Stage::Infer)),
        services::ALERT => (Stage::Alert, hop(Some(Stage::Distance), Stage::Alert)),
        _ => return None,
    })
}

/// What one drain of a topic found.
#[derive(Debug, Default, Clone, Copy)]
pub struct Drained {
    pub samples: u64,
    pub hop_over_budget: u64,
    pub end_to_end_over_budget: u64,
    pub lost: u64,
}

/// How many gap ranges a topic's counters keep (a run that loses more has a worse problem than
/// its exact list; the count `lost` stays exact).
pub const MAX_GAP_RANGES: usize = 4096;

/// Counters of one topic, for Health and the summary.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TopicCounters {
    pub topic: String,
    pub stage: String,
    pub received: u64,
    /// Distinct seqs received (the alert re-decides a seq when its neural estimate arrives and
    /// publishes decisions on deadlines and Health, so it sends more samples than seqs).
    pub seqs: u64,
    /// Samples missing by seq (gaps seen by the supervisor's subscriber).
    pub lost: u64,
    /// The missing seqs themselves, as inclusive ranges, the first [`MAX_GAP_RANGES`] of them:
    /// what the recorder's lossless check subtracts (a seq no subscriber saw was, as a rule,
    /// never published, e.g. a stage's output for an input it lost).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub gaps: Vec<[u64; 2]>,
    /// More gaps than [`MAX_GAP_RANGES`]: `gaps` holds only the first ones.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub gaps_truncated: bool,
    pub first_seq: u64,
    pub last_seq: u64,
    pub deadline_misses: u64,
    /// Samples per second between the first and the last sample (acquisition times).
    pub effective_rate_hz: f64,
    /// Source topic only: ticks published more than one period late (never skipped).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub late_ticks: Option<u64>,
    /// Source topic only: the permanent source errors of the newest sample, and every one seen
    /// during the run (`arm_state::source_error` bits).
    #[serde(skip)]
    pub source_errors: u32,
    #[serde(skip_serializing_if = "is_zero")]
    pub source_errors_seen: u32,
    #[serde(skip)]
    first_t_ns: u64,
    #[serde(skip)]
    last_t_ns: u64,
    /// Alert topic only: samples per state and entries into WARNING / FAULT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alerts: Option<AlertCounters>,
}

impl TopicCounters {
    /// The seq bookkeeping of one received sample; returns the samples missing before it.
    /// Seq 0 is no sample: the start-up FAULT an alert stage publishes before its first decision
    /// (also when it restarted mid-run). It neither counts nor moves the gap counter, so that the
    /// samples no alert decided while the stage was down are counted as lost, not the jump from
    /// 0 to the current seq (which made one restart of the alert look like 120000 lost
    /// samples). A seq that steps back (a restarted acquire starts again at 1) is a new stream,
    /// a repeated one a re-decision: neither is a loss.
    fn account_seq(&mut self, seq: u64) -> u64 {
        if seq == 0 {
            return 0;
        }
        let first = self.seqs == 0;
        let lost = if first {
            self.first_seq = seq;
            0
        } else {
            seq.saturating_sub(self.last_seq + 1)
        };
        if lost > 0 {
            if self.gaps.len() < MAX_GAP_RANGES {
                self.gaps.push([self.last_seq + 1, seq - 1]);
            } else {
                self.gaps_truncated = true;
            }
        }
        if first || seq != self.last_seq {
            self.seqs += 1;
        }
        self.last_seq = seq;
        lost
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct AlertCounters {
    pub safe: u64,
    pub warning: u64,
    pub fault: u64,
    pub warnings_entered: u64,
    /// Entries into FAULT, the start-up one (the first Alert, before data flows) included.
    pub faults_entered: u64,
    /// The first Alert was the start-up FAULT: [`AlertCounters::faults_after_start`] leaves it
    /// out, as the alert stage's own count (its status line's `F`) does.
    pub start_up_fault: bool,
    /// Entries into FAULT after the start-up one by the reasons that raised them (a reason
    /// name each).
    pub fault_reasons: std::collections::BTreeMap<String, u64>,
    #[serde(skip)]
    last: Option<u8>,
}

impl AlertCounters {
    /// Entries into FAULT after the start-up FAULT: the alert stage's own count.
    pub fn faults_after_start(&self) -> u64 {
        self.faults_entered - u64::from(self.start_up_fault)
    }

    fn record(&mut self, state: AlertState, reason: u32) {
        if self.last.is_none() && state == AlertState::Fault {
            self.start_up_fault = true;
        } else if state == AlertState::Fault && self.last != Some(state as u8) {
            for name in clearance_messages::alert::reason::names(reason) {
                // Notices of the alert stage itself, no reason for a FAULT.
                if name != "held" && name != "no_sound" {
                    *self.fault_reasons.entry(name.to_owned()).or_default() += 1;
                }
            }
        }
        match state {
            AlertState::Safe => self.safe += 1,
            AlertState::Warning => self.warning += 1,
            AlertState::Fault => self.fault += 1,
        }
        if self.last != Some(state as u8) {
            match state {
                AlertState::Warning => self.warnings_entered += 1,
                AlertState::Fault => self.faults_entered += 1,
                AlertState::Safe => {}
            }
            self.last = Some(state as u8);
        }
    }
}

/// A watched topic of any payload type.
pub trait Topic {
    /// Takes every waiting sample.
    fn drain(&mut self, now: Instant) -> Drained;
    fn counters(&self) -> &TopicCounters;
    fn counters_mut(&mut self) -> &mut TopicCounters;
    fn latencies(&self) -> Vec<LatencyReport>;
    fn last_sample(&self) -> Option<Instant>;
    /// Index of the stage (in config order) that publishes this topic.
    fn stage_index(&self) -> usize;
}

struct Watched<T: Payload> {
    /// Drained every watch period, no listener (it holds the topic's event service too).
    watcher: Watcher<ipc::Service, T>,
    stage_index: usize,
    counters: TopicCounters,
    hop: Latency,
    hop_path: Path,
    end_to_end: Option<(Latency, Path)>,
    last_sample: Option<Instant>,
}

impl<T: Payload> Topic for Watched<T> {
    fn drain(&mut self, now: Instant) -> Drained {
        let mut d = Drained::default();
        loop {
            let sample = match self.watcher.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = self.counters.topic, "{e}");
                    break;
                }
            };
            d.samples += 1;
            let c = &mut self.counters;
            d.lost += c.account_seq(sample.seq());
            c.received += 1;
            let (t_acq, stamps) = (sample.t_acquired_ns(), *sample.stamps());
            if let Some(ns) = self.hop_path.ns(t_acq, &stamps) {
                if self.hop.record(ns) {
                    d.hop_over_budget += 1;
                }
            }
            if let Some((lat, path)) = &mut self.end_to_end {
                if let Some(ns) = path.ns(t_acq, &stamps) {
                    if lat.record(ns) {
                        d.end_to_end_over_budget += 1;
                    }
                }
            }
            if let (Some(state), Some(a)) = (sample.alert_state(), c.alerts.as_mut()) {
                a.record(state, sample.reason());
            }
            if let Some(late) = sample.late_ticks() {
                c.late_ticks = Some(u64::from(late));
            }
            if let Some(errors) = sample.source_errors() {
                c.source_errors = errors;
                c.source_errors_seen |= errors;
            }
            if t_acq != 0 {
                if c.first_t_ns == 0 {
                    c.first_t_ns = t_acq;
                }
                c.last_t_ns = c.last_t_ns.max(t_acq);
                if c.seqs > 1 && c.last_t_ns > c.first_t_ns {
                    c.effective_rate_hz =
                        (c.seqs - 1) as f64 * 1e9 / (c.last_t_ns - c.first_t_ns) as f64;
                }
            }
        }
        self.counters.lost += d.lost;
        if d.samples > 0 {
            self.last_sample = Some(now);
        }
        d
    }

    fn counters(&self) -> &TopicCounters {
        &self.counters
    }

    fn counters_mut(&mut self) -> &mut TopicCounters {
        &mut self.counters
    }

    fn latencies(&self) -> Vec<LatencyReport> {
        let mut v = vec![self.hop.report()];
        if let Some((lat, _)) = &self.end_to_end {
            v.push(lat.report());
        }
        v
    }

    fn last_sample(&self) -> Option<Instant> {
        self.last_sample
    }

    fn stage_index(&self) -> usize {
        self.stage_index
    }
}

fn watched<T: Payload>(
    node: &Node<ipc::Service>,
    topic: &str,
    stage_index: usize,
    stage: &StageConfig,
    end_to_end: Option<(&str, u64, Path)>,
) -> Result<Box<dyn Topic>> {
    let Some((stamp_stage, hop_path)) = topic_paths(topic) else {
        bail!(
            "stage {}: publishes = {topic:?} is not a pipeline topic",
            stage.name
        );
    };
    let hop_name = match hop_path.from {
        None => format!("{} (sampling)", stamp_stage.name()),
        Some(from) => format!("{} -> {}", from.name(), stamp_stage.name()),
    };
    let watcher = Watcher::<ipc::Service, T>::open(node, topic)?;
    let topic_box: Box<dyn Topic> = Box::new(Watched::<T> {
        watcher,
        stage_index,
        counters: TopicCounters {
            topic: topic.to_owned(),
            stage: stage.name.clone(),
            alerts: (T::TOPIC == Registered::Alert).then(AlertCounters::default),
            ..TopicCounters::default()
        },
        hop: Latency::new(hop_name, stage.hop_budget_us * 1000),
        hop_path,
        end_to_end: end_to_end
            .map(|(name, budget_us, path)| (Latency::new(name, budget_us * 1000), path)),
        last_sample: None,
    });
    Ok(topic_box)
}

/// Opens a watcher for the topic a stage publishes.
pub fn open_topic(
    node: &Node<ipc::Service>,
    stage_index: usize,
    stage: &StageConfig,
    topic: &str,
    budgets: &Budgets,
) -> Result<Box<dyn Topic>> {
    let acquired_to = |to| Path { from: None, to };
    // The topic's payload type comes from the registry (checked at load: only known topics reach here).
    let Some(known) = Registered::from_name(topic) else {
        bail!(
            "stage {}: publishes = {topic:?} is not a pipeline topic",
            stage.name
        );
    };
    match known {
        Registered::ArmState => watched::<ArmState>(node, topic, stage_index, stage, None),
        Registered::ArmGeometry => watched::<ArmGeometry>(node, topic, stage_index, stage, None),
        Registered::Clearance => watched::<Clearance>(node, topic, stage_index, stage, None),
        Registered::NeuralClearance => watched::<NeuralClearance>(
            node,
            topic,
            stage_index,
            stage,
            Some((
                "neural end to end",
                budgets.neural_us,
                acquired_to(Stage::Infer),
            )),
        ),
        Registered::Alert => watched::<Alert>(
            node,
            topic,
            stage_index,
            stage,
            Some((
                "end to end",
                budgets.end_to_end_us,
                acquired_to(Stage::Alert),
            )),
        ),
        Registered::Health => bail!(
            "stage {}: publishes = {topic:?}: Health is the supervisor's own topic",
            stage.name
        ),
        // Refused at load (graph::check): a control has no deadline to watch.
        Registered::AlarmPause => bail!(
            "stage {}: publishes = {topic:?}: an operator control is not watched",
            stage.name
        ),
    }
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

#[cfg(test)]
mod tests {
    use super::{AlertCounters, TopicCounters};
    use clearance_messages::alert::reason;
    use clearance_messages::AlertState::{Fault, Safe, Warning};

    /// The summary's FAULT count is the alert stage's own (its status line's F): the start-up
    /// FAULT is no entry, a FAULT at the end of the run is one; notices are no FAULT reason.
    #[test]
    fn faults_are_counted_after_the_start_up_fault_as_the_alert_counts_them() {
        let mut a = AlertCounters::default();
        let stale = reason::STALE_INPUT | reason::NO_SOUND;
        for (state, why) in [
            (Fault, stale),
            (Fault, stale),
            (Safe, 0),
            (Warning, reason::AXIS_BELOW_THRESHOLD),
            (Fault, reason::STAGE_DOWN | reason::HELD),
            (Safe, 0),
            (Fault, stale),
        ] {
            a.record(state, why);
        }
        assert_eq!((a.faults_entered, a.faults_after_start()), (3, 2));
        assert!(a.start_up_fault);
        assert_eq!(a.warnings_entered, 1);
        let reasons: Vec<(&str, u64)> = a
            .fault_reasons
            .iter()
            .map(|(n, c)| (n.as_str(), *c))
            .collect();
        assert_eq!(reasons, [("stage_down", 1), ("stale_input", 1)]);
    }

    #[test]
    fn a_restarted_alert_stage_counts_its_down_time_not_the_jump_from_seq_0() {
        let mut c = TopicCounters::default();
        let mut lost = 0;
        // Start-up FAULT (seq 0), then samples 1..=100, decided twice each now and then.
        for seq in [0, 1, 2, 2, 3].into_iter().chain(4..=100) {
            lost += c.account_seq(seq);
        }
        assert_eq!((lost, c.seqs, c.first_seq, c.last_seq), (0, 100, 1, 100));
        // The alert stage is killed; its successor publishes its start-up FAULT (seq 0) and
        // decides from seq 131 on: 101..=130 were decided by no one.
        lost += c.account_seq(0);
        lost += c.account_seq(131);
        assert_eq!(lost, 30);
        // A restarted source starts again at 1: a new stream, no loss.
        lost += c.account_seq(1);
        lost += c.account_seq(2);
        assert_eq!((lost, c.last_seq), (30, 2));
        // A real gap.
        lost += c.account_seq(5);
        assert_eq!(lost, 32);
        // Every gap as a range of the missing seqs, for the recorder's lossless check.
        assert_eq!(c.gaps, vec![[101, 130], [3, 4]]);
        assert!(!c.gaps_truncated);
    }

    #[test]
    fn the_gap_list_is_bounded_and_says_when_it_is_cut() {
        let mut c = TopicCounters::default();
        let mut lost = 0;
        for k in 0..(super::MAX_GAP_RANGES as u64 + 10) {
            lost += c.account_seq(1 + 2 * k);
        }
        assert_eq!(c.gaps.len(), super::MAX_GAP_RANGES);
        assert_eq!(c.gaps[0], [2, 2]);
        assert!(c.gaps_truncated);
        assert_eq!(
            lost,
            super::MAX_GAP_RANGES as u64 + 9,
            "the count stays exact"
        );
    }
}
