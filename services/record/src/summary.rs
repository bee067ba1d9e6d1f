//! `clearance recording summary`: per topic the message count, seq range and gaps, log-time range
//! and order, and the alert transitions; whether the file is complete.

use crate::read::{for_each_message, seq_of, Ending, ReadError};
use clearance_messages::services;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

#[derive(Clone, Debug, Default, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub schema: String,
    pub messages: u64,
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
    /// Seqs missing between consecutive messages (a restart is not a gap).
    pub missing_seqs: u64,
    /// Places where seqs are missing.
    pub gaps: u64,
    /// Times the seq went backwards (its publisher restarted).
    pub seq_restarts: u64,
    /// Messages with seq 0 or the previous seq again (the alert's decisions on silence).
    pub seq_repeats: u64,
    pub first_log_ns: u64,
    pub last_log_ns: u64,
    /// Messages whose log time is earlier than the previous one's on the same channel.
    pub log_time_reversals: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Transition {
    pub seq: u64,
    pub log_ns: u64,
    pub from: String,
    pub to: String,
    pub reasons: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct RecordingSummary {
    pub file: String,
    pub complete: bool,
    pub messages: u64,
    pub topics: Vec<TopicSummary>,
    pub alert_transitions: Vec<Transition>,
}

pub fn summarize(path: &Path) -> Result<RecordingSummary, ReadError> {
    let mut topics: Vec<TopicSummary> = Vec::new();
    let mut transitions = Vec::new();
    let mut state: Option<String> = None;
    let mut total = 0u64;
    let ending = for_each_message(path, |m| {
        total += 1;
        let i = match topics.iter().position(|t| t.topic == m.topic) {
            Some(i) => i,
            None => {
                topics.push(TopicSummary {
                    topic: m.topic.to_owned(),
                    schema: m.schema_name.to_owned(),
                    ..TopicSummary::default()
                });
                topics.len() - 1
            }
        };
        let t = &mut topics[i];
        if t.messages == 0 {
            t.first_log_ns = m.log_time;
        } else if m.log_time < t.last_log_ns {
            t.log_time_reversals += 1;
        }
        t.last_log_ns = m.log_time;
        t.messages += 1;
        if let Some(seq) = seq_of(m.data) {
            match t.last_seq {
                None if seq == 0 => t.seq_repeats += 1,
                None => t.first_seq = Some(seq),
                Some(last) if seq > last + 1 => {
                    t.missing_seqs += seq - last - 1;
                    t.gaps += 1;
                }
                Some(last) if seq == last || seq == 0 => t.seq_repeats += 1,
                Some(last) if seq < last => t.seq_restarts += 1,
                _ => {}
            }
            if seq != 0 {
                t.last_seq = Some(seq);
            }
        }
        if m.topic == services::ALERT {
            let v: serde_json::Value =
                serde_json::from_slice(m.data).map_err(|e| format!("not JSON: {e}"))?;
            let to = v["state_name"].as_str().unwrap_or("FAULT").to_owned();
            if state.as_deref() != Some(to.as_str()) {
                transitions.push(Transition {
                    seq: v["seq"].as_u64().unwrap_or(0),
                    log_ns: m.log_time,
                    from: state.clone().unwrap_or_else(|| "-".into()),
                    to: to.clone(),
                    reasons: v["reason_names"]
                        .as_array()
                        .map(|a| {
                            a.iter()
                                .filter_map(|r| r.as_str().map(String::from))
                                .collect()
                        })
                        .unwrap_or_default(),
                });
                state = Some(to);
            }
        }
        Ok(())
    })?;
    Ok(RecordingSummary {
        file: path.display().to_string(),
        complete: ending == Ending::Complete,
        messages: total,
        topics,
        alert_transitions: transitions,
    })
}

impl RecordingSummary {
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "recording {}", self.file);
        let _ = writeln!(
            s,
            "  {}",
            if self.complete {
                Ending::Complete.describe()
            } else {
                Ending::Truncated.describe()
            }
        );
        let t0 = self
            .topics
            .iter()
            .map(|t| t.first_log_ns)
            .min()
            .unwrap_or(0);
        let t1 = self.topics.iter().map(|t| t.last_log_ns).max().unwrap_or(0);
        let _ = writeln!(
            s,
            "  {} messages, log time {t0}..{t1} ns (CLOCK_MONOTONIC), {:.3} s",
            self.messages,
            t1.saturating_sub(t0) as f64 / 1e9
        );
        let _ = writeln!(
            s,
            "  {:<28} {:<26} {:>9} {:>19} {:>8} {:>5} {:>8} {:>8} {:>9}",
            "topic",
            "schema",
            "messages",
            "seqs",
            "missing",
            "gaps",
            "repeats",
            "restarts",
            "time rev"
        );
        for t in &self.topics {
            let seqs = match (t.first_seq, t.last_seq) {
                (Some(a), Some(b)) => format!("{a}..{b}"),
                _ => "-".into(),
            };
            let _ = writeln!(
                s,
                "  {:<28} {:<26} {:>9} {:>19} {:>8} {:>5} {:>8} {:>8} {:>9}",
                t.topic,
                t.schema,
                t.messages,
                seqs,
                t.missing_seqs,
                t.gaps,
                t.seq_repeats,
                t.seq_restarts,
                t.log_time_reversals
            );
        }
        let _ = writeln!(s, "  alert transitions: {}", self.alert_transitions.len());
        for tr in &self.alert_transitions {
            let _ = writeln!(
                s,
                "    seq {:>8}  t {:>10.3} s  {:>7} -> {:<7}  {}",
                tr.seq,
                tr.log_ns.saturating_sub(t0) as f64 / 1e9,
                tr.from,
                tr.to,
                if tr.reasons.is_empty() {
                    "none".to_string()
                } else {
                    tr.reasons.join("|")
                }
            );
        }
        s
    }
}
