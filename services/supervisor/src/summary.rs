//! The end-of-run summary: printed as a table and optionally written as JSON.

use serde::Serialize;

use crate::latency::LatencyReport;
use crate::monitor::TopicCounters;

#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The `finishes_run` stage ended its scenario.
    Finished,
    /// SIGINT or SIGTERM.
    Signal,
    /// max_seconds passed.
    MaxSeconds,
    /// A stage reached its restart limit.
    GaveUp,
    /// A stage's required real-time settings were refused by the system.
    RealtimeRefused,
}

#[derive(Debug, Clone, Serialize)]
pub struct StageSummary {
    pub name: String,
    pub restarts: u32,
    pub crashes: u32,
    pub deadline_misses: u64,
    pub budget_violations: u64,
    pub last_exit: Option<String>,
    /// A recorder: the samples it did not record (dropped: queue full or a write failed; lost:
    /// overwritten before it read them), from its status topic; absent for other stages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_recorded: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub config: String,
    pub seconds: f64,
    pub stop_reason: StopReason,
    pub gave_up: Option<String>,
    pub stages: Vec<StageSummary>,
    pub topics: Vec<TopicCounters>,
    pub latencies: Vec<LatencyReport>,
    pub health_published: u64,
    /// Entries into FAULT seen on the alert topic before the stop began (the first is the
    /// start-up FAULT, before data flows), for the false-FAULT rate.
    pub faults_entered_while_running: Option<u64>,
    #[serde(skip)]
    pub json_path: Option<std::path::PathBuf>,
}

impl Summary {
    pub fn budget_violations(&self) -> u64 {
        self.latencies.iter().map(|l| l.over_budget).sum::<u64>()
            + self.stages.iter().map(|s| s.deadline_misses).sum::<u64>()
    }

    /// The human-readable summary.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let w = &mut out;
        use std::fmt::Write;
        let _ = writeln!(w, "== clearance supervisor summary: {} ==", self.config);
        let _ = writeln!(
            w,
            "ran {:.1} s, stopped: {:?}",
            self.seconds, self.stop_reason
        );
        for t in &self.topics {
            if let Some(words) =
                clearance_messages::arm_state::source_error::describe(t.source_errors_seen)
            {
                let _ = writeln!(
                    w,
                    "{}: PERMANENT SOURCE ERROR during the run: {words}",
                    t.stage
                );
            }
        }
        if let Some(a) = self.topics.iter().find_map(|t| t.alerts.as_ref()) {
            // The same count as the alert's status line (W, F): the start-up FAULT, before
            // data flows, is no entry; the FAULT when the source stops at the end is one.
            let _ = writeln!(
                w,
                "alert samples: {} SAFE, {} WARNING, {} FAULT; entered WARNING {} times, FAULT {} times after the start-up FAULT (the status line's W and F)",
                a.safe,
                a.warning,
                a.fault,
                a.warnings_entered,
                a.faults_after_start()
            );
            for (name, n) in &a.fault_reasons {
                let _ = writeln!(
                    w,
                    "  FAULT entered {n} times with {name}: {}",
                    clearance_messages::alert::reason::words(name)
                );
            }
        }
        let _ = writeln!(
            w,
            "{:<28} {:>9} {:>9} {:>7} {:>13} {:>9} {:>8} {:>6}",
            "topic", "samples", "seqs", "lost", "first..last", "deadline", "rate Hz", "late"
        );
        for t in &self.topics {
            let _ = writeln!(
                w,
                "{:<28} {:>9} {:>9} {:>7} {:>13} {:>9} {:>8.1} {:>6}",
                t.topic,
                t.received,
                t.seqs,
                t.lost,
                format!("{}..{}", t.first_seq, t.last_seq),
                t.deadline_misses,
                t.effective_rate_hz,
                t.late_ticks.map_or("-".to_string(), |l| l.to_string())
            );
        }
        let _ = writeln!(w, "{}", LatencyReport::header());
        for l in &self.latencies {
            let _ = writeln!(w, "{}", l.row());
        }
        let _ = writeln!(
            w,
            "{:<12} {:>8} {:>7} {:>9} {:>8}  last exit",
            "stage", "restarts", "crashes", "deadline", "budget"
        );
        for s in &self.stages {
            let _ = writeln!(
                w,
                "{:<12} {:>8} {:>7} {:>9} {:>8}  {}",
                s.name,
                s.restarts,
                s.crashes,
                s.deadline_misses,
                s.budget_violations,
                s.last_exit.as_deref().unwrap_or("-")
            );
        }
        let _ = writeln!(
            w,
            "budget violations: {} (counted warnings: a FAULT only when the decision grew older than the staleness limit)",
            self.budget_violations()
        );
        for s in &self.stages {
            match s.not_recorded {
                Some(0) => {
                    let _ = writeln!(w, "{}: nothing dropped or lost", s.name);
                }
                Some(n) => {
                    let _ = writeln!(
                        w,
                        "{}: {n} samples NOT recorded (dropped or lost; its own summary says which)",
                        s.name
                    );
                }
                None => {}
            }
        }
        if let Some(g) = &self.gave_up {
            let _ = writeln!(w, "gave up on stage {g}: restart limit reached");
        }
        out
    }
}
