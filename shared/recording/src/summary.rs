//! `clearance recording summary`: per topic the message count, seq range and gaps, log-time range
//! and order, and the alert transitions; whether the file is complete. Several files (the parts
//! of a rotated session, in order) are one session: a gap at a file boundary is a gap. With the
//! supervisor's summary of the run ([`check_published`]), the seqs the pipeline published before
//! the first or after the last recorded one count as missing too: the lossless check.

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
    /// The missing seqs, as inclusive ranges (for the lossless check).
    #[serde(skip)]
    pub gap_ranges: Vec<[u64; 2]>,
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
    /// The file, or the files joined with " + ".
    pub file: String,
    /// Every file is complete (finished with its summary and footer).
    pub complete: bool,
    /// The files cut short (a crash, a failed write): read up to their last complete chunk.
    pub truncated_files: Vec<String>,
    pub messages: u64,
    pub topics: Vec<TopicSummary>,
    pub alert_transitions: Vec<Transition>,
}

pub fn summarize(path: &Path) -> Result<RecordingSummary, ReadError> {
    summarize_files(&[path])
}

/// The summary of a session recorded in `paths`, in order.
pub fn summarize_files<P: AsRef<Path>>(paths: &[P]) -> Result<RecordingSummary, ReadError> {
    let mut topics: Vec<TopicSummary> = Vec::new();
    let mut transitions = Vec::new();
    let mut state: Option<String> = None;
    let mut total = 0u64;
    let mut truncated = Vec::new();
    for path in paths {
        let path = path.as_ref();
        let ending = summarize_one(path, &mut topics, &mut transitions, &mut state, &mut total)?;
        if ending == Ending::Truncated {
            truncated.push(path.display().to_string());
        }
    }
    Ok(RecordingSummary {
        file: paths
            .iter()
            .map(|p| p.as_ref().display().to_string())
            .collect::<Vec<_>>()
            .join(" + "),
        complete: truncated.is_empty(),
        truncated_files: truncated,
        messages: total,
        topics,
        alert_transitions: transitions,
    })
}

fn summarize_one(
    path: &Path,
    topics: &mut Vec<TopicSummary>,
    transitions: &mut Vec<Transition>,
    state: &mut Option<String>,
    total: &mut u64,
) -> Result<Ending, ReadError> {
    for_each_message(path, |m| {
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
        *total += 1;
        if let Some(seq) = seq_of(m.data) {
            match t.last_seq {
                None if seq == 0 => t.seq_repeats += 1,
                None => t.first_seq = Some(seq),
                Some(last) if seq > last + 1 => {
                    t.missing_seqs += seq - last - 1;
                    t.gaps += 1;
                    t.gap_ranges.push([last + 1, seq - 1]);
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
                *state = Some(to);
            }
        }
        Ok(())
    })
}

impl RecordingSummary {
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "recording {}", self.file);
        if self.complete {
            let _ = writeln!(s, "  {}", Ending::Complete.describe());
        } else if self.truncated_files.len() == 1 && !self.file.contains(" + ") {
            let _ = writeln!(s, "  {}", Ending::Truncated.describe());
        } else {
            for f in &self.truncated_files {
                let _ = writeln!(s, "  {f}: {}", Ending::Truncated.describe());
            }
        }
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

/// One topic of the lossless check: what the pipeline published (the supervisor's count of the
/// run) against what the recording holds.
#[derive(Clone, Debug, Serialize)]
pub struct PublishedCheck {
    pub topic: String,
    /// The seqs the supervisor saw published: first..=last, and how many distinct.
    pub published_first: u64,
    pub published_last: u64,
    pub published_seqs: u64,
    /// Seqs the supervisor's own subscriber missed (a gap there too means the pipeline did not
    /// publish them, or the supervisor fell behind).
    pub published_lost: u64,
    /// In the recording: messages, and seqs missing inside it, before its first or after its
    /// last recorded seq (against the published range). `missing_inside` leaves out the seqs
    /// the supervisor's subscriber did not see either (`unpublished`): as a rule never published,
    /// e.g. infer's estimate for an ArmState it lost in a stall (its next output says SEQ_GAP).
    /// When the supervisor's gap list was cut (`gaps_truncated`) nothing is left out.
    pub messages: u64,
    pub missing_inside: u64,
    pub unpublished: u64,
    pub missing_before: u64,
    pub missing_after: u64,
}

impl PublishedCheck {
    pub fn missing(&self) -> u64 {
        self.missing_inside + self.missing_before + self.missing_after
    }
}

/// The recording against the supervisor's summary of the same run (`--summary-json`: its
/// `topics`, each with `topic`, `first_seq`, `last_seq`, `seqs`): per published topic, every seq
/// missing from the recording. The supervisor's own Health is not among them (the recorder
/// starts after its first publications): its gaps are in the summary's topics.
pub fn check_published(
    rec: &RecordingSummary,
    supervisor_summary: &serde_json::Value,
) -> Result<Vec<PublishedCheck>, String> {
    let topics = supervisor_summary["topics"]
        .as_array()
        .ok_or("the supervisor's summary has no topics (is it its --summary-json?)")?;
    let mut out = Vec::new();
    for t in topics {
        let name = t["topic"].as_str().ok_or("a topic without a name")?;
        let n = |k: &str| t[k].as_u64().ok_or(format!("{name}: no {k}"));
        let (first, last, seqs) = (n("first_seq")?, n("last_seq")?, n("seqs")?);
        if seqs == 0 {
            continue;
        }
        let ours = rec.topics.iter().find(|r| r.topic == name);
        let (messages, inside, unpublished, before, after) = match ours {
            Some(r) if r.first_seq.is_some() => {
                let unseen = supervisor_gaps(t, name)?.map_or(0, |g| overlap(&r.gap_ranges, &g));
                (
                    r.messages,
                    r.missing_seqs - unseen,
                    unseen,
                    r.first_seq.unwrap_or(0).saturating_sub(first),
                    last.saturating_sub(r.last_seq.unwrap_or(0)),
                )
            }
            _ => (0, 0, 0, last - first + 1, 0),
        };
        out.push(PublishedCheck {
            topic: name.to_owned(),
            published_first: first,
            published_last: last,
            published_seqs: seqs,
            published_lost: t["lost"].as_u64().unwrap_or(0),
            messages,
            missing_inside: inside,
            unpublished,
            missing_before: before,
            missing_after: after,
        });
    }
    Ok(out)
}

/// A topic's gap ranges in the supervisor's summary, sorted by their first seq; None when the
/// list was cut (then no seq may be taken for unpublished).
fn supervisor_gaps(t: &serde_json::Value, name: &str) -> Result<Option<Vec<[u64; 2]>>, String> {
    if t["gaps_truncated"].as_bool() == Some(true) {
        return Ok(None);
    }
    let mut gaps = Vec::new();
    for g in t["gaps"].as_array().map(Vec::as_slice).unwrap_or_default() {
        match (g[0].as_u64(), g[1].as_u64()) {
            (Some(a), Some(b)) if a <= b => gaps.push([a, b]),
            _ => {
                return Err(format!(
                    "{name}: a gap that is no [first, last] seq range: {g}"
                ))
            }
        }
    }
    gaps.sort_unstable();
    Ok(Some(gaps))
}

/// How many seqs of the ranges `ours` lie in the sorted ranges `theirs` (each of ours counted
/// at most once per seq when theirs overlap, as after a restarted stream).
fn overlap(ours: &[[u64; 2]], theirs: &[[u64; 2]]) -> u64 {
    let mut n = 0;
    for &[a, b] in ours {
        let start = theirs.partition_point(|g| g[1] < a);
        let mut covered_to = a; // the first seq of [a, b] not yet counted
        for &[c, d] in theirs[start..].iter().take_while(|g| g[0] <= b) {
            let (lo, hi) = (c.max(covered_to), d.min(b));
            if lo <= hi {
                n += hi - lo + 1;
                covered_to = hi + 1;
            }
        }
    }
    n
}

/// The lossless check in words: a row per topic, then the verdict.
pub fn published_text(checks: &[PublishedCheck]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  against the run's supervisor summary (seqs published; missing from the recording inside its\n  range, before its first and after its last seq; unpubl.: missing here and at the supervisor,\n  never published):\n  {:<28} {:>19} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8}",
        "topic", "published", "seqs", "sup.lost", "messages", "inside", "before", "after", "unpubl."
    );
    for c in checks {
        let _ = writeln!(
            s,
            "  {:<28} {:>19} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8}",
            c.topic,
            format!("{}..{}", c.published_first, c.published_last),
            c.published_seqs,
            c.published_lost,
            c.messages,
            c.missing_inside,
            c.missing_before,
            c.missing_after,
            c.unpublished
        );
    }
    let missing: u64 = checks.iter().map(PublishedCheck::missing).sum();
    let unpublished: u64 = checks.iter().map(|c| c.unpublished).sum();
    if unpublished > 0 {
        let _ = writeln!(
            s,
            "  {unpublished} seqs are missing here and at the supervisor alike (never published: a stage's\n  output for an input it lost; counted in the stage's seq gaps), not counted as missing"
        );
    }
    if missing == 0 {
        let _ = writeln!(
            s,
            "  lossless: every seq of every published topic is in the recording"
        );
    } else {
        let _ = writeln!(
            s,
            "  NOT LOSSLESS: {missing} published seqs are missing from the recording"
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recorded(topic: &str, first: u64, last: u64, gaps: &[[u64; 2]]) -> RecordingSummary {
        let missing: u64 = gaps.iter().map(|g| g[1] - g[0] + 1).sum();
        RecordingSummary {
            file: "run.mcap".into(),
            complete: true,
            truncated_files: Vec::new(),
            messages: last - first + 1 - missing,
            topics: vec![TopicSummary {
                topic: topic.into(),
                messages: last - first + 1 - missing,
                first_seq: Some(first),
                last_seq: Some(last),
                missing_seqs: missing,
                gaps: gaps.len() as u64,
                gap_ranges: gaps.to_vec(),
                ..TopicSummary::default()
            }],
            alert_transitions: Vec::new(),
        }
    }

    fn supervisor(
        topic: &str,
        first: u64,
        last: u64,
        gaps: serde_json::Value,
    ) -> serde_json::Value {
        let mut t = serde_json::json!({
            "topic": topic, "first_seq": first, "last_seq": last, "seqs": last - first + 1, "lost": 0,
        });
        if !gaps.is_null() {
            t["gaps"] = gaps;
        }
        serde_json::json!({ "topics": [t] })
    }

    #[test]
    fn seqs_no_subscriber_saw_are_unpublished_not_missing() {
        // infer lost ArmState 101..=105 and 300 in stalls: its estimates for them never existed,
        // and the supervisor saw the same gaps. The recorder alone missed 200..=201.
        let rec = recorded("n", 1, 1000, &[[101, 105], [200, 201], [300, 300]]);
        let sup = supervisor("n", 1, 1000, serde_json::json!([[101, 105], [300, 300]]));
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing_inside, c.unpublished, c.missing()), (2, 6, 2));
        let text = published_text(std::slice::from_ref(c));
        assert!(text.contains("NOT LOSSLESS: 2 published seqs"), "{text}");
        assert!(
            text.contains("6 seqs are missing here and at the supervisor"),
            "{text}"
        );

        let sup = supervisor(
            "n",
            1,
            1000,
            serde_json::json!([[101, 105], [200, 201], [300, 300]]),
        );
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing(), c.unpublished), (0, 8));
        assert!(published_text(std::slice::from_ref(c)).contains("lossless: every seq"));
    }

    #[test]
    fn a_partial_overlap_counts_only_the_shared_seqs() {
        // The supervisor missed 95..=102 and 104..=110, the recorder 100..=107: 100-102 and
        // 104-107 no one saw, 103 only the recorder missed.
        let rec = recorded("n", 1, 500, &[[100, 107]]);
        let sup = supervisor("n", 1, 500, serde_json::json!([[104, 110], [95, 102]]));
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing_inside, c.unpublished), (1, 7));
        // Overlapping ranges of theirs (two streams) count a seq once.
        assert_eq!(overlap(&[[10, 20]], &[[5, 15], [12, 30]]), 11);
        assert_eq!(overlap(&[[10, 20], [40, 41]], &[[21, 39]]), 0);
    }

    #[test]
    fn without_the_supervisors_whole_gap_list_every_missing_seq_counts() {
        let rec = recorded("n", 1, 1000, &[[101, 105]]);
        let mut sup = supervisor("n", 1, 1000, serde_json::json!([[101, 105]]));
        sup["topics"][0]["gaps_truncated"] = true.into();
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing_inside, c.unpublished), (5, 0));
        // An older summary without gaps: the same.
        let sup = supervisor("n", 1, 1000, serde_json::Value::Null);
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing_inside, c.unpublished), (5, 0));
        // The ends are still judged against the published range.
        let sup = supervisor("n", 1, 1003, serde_json::json!([[101, 105]]));
        let c = &check_published(&rec, &sup).unwrap()[0];
        assert_eq!((c.missing_inside, c.missing_after, c.missing()), (0, 3, 3));
    }

    #[test]
    fn a_malformed_gap_is_an_error_naming_the_topic() {
        let rec = recorded("n", 1, 10, &[]);
        let sup = supervisor("n", 1, 10, serde_json::json!([[7, 3]]));
        let e = check_published(&rec, &sup).unwrap_err();
        assert!(
            e.contains("n: a gap that is no [first, last] seq range: [7,3]"),
            "{e}"
        );
    }
}
