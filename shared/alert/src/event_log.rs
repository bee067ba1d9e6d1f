//! The JSONL event log: one line per transition of the final alert state, and one per event of
//! the annunciator (an audio pause, its end, an escalation: lines with an `event` field), as
//! docs/alert.md gives them. Each line is flushed at once: both are rare and must survive a
//! crash.

use crate::annunciator::AnnunciatorEvent;
use crate::policy::Transition;
use crate::reasons::AlertState;
use serde::Deserialize;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum EventLogError {
    #[error("event log {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("event log {path}: line {line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// One line of an event log read back (e.g. to check that a replay reproduces a recorded run:
/// compare `(seq, from, to)`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct LoggedTransition {
    pub seq: u64,
    pub t_ns: u64,
    pub t_acquired_ns: u64,
    pub from: AlertState,
    pub to: AlertState,
    pub reason_bits: u32,
    pub axis_m: Option<f64>,
    pub surface_m: Option<f64>,
    pub neural_m: Option<f64>,
    /// Absent in logs written before the mesh rule.
    #[serde(default)]
    pub mesh_m: Option<f64>,
    pub source: String,
    /// The pair of arms the decision is about (absent in logs written before the arm count).
    #[serde(default)]
    pub arms: [u8; 2],
    /// That pair in words ("arm 1 and arm 3, links 6 and 7").
    #[serde(default)]
    pub pair: String,
    /// Bit k: arm k + 1 invalid or lost, and in words ("arm 3 invalid").
    #[serde(default)]
    pub bad_arms: u8,
    #[serde(default)]
    pub arms_invalid: String,
}

/// Read the transitions of an event log written by [`EventLog`] (the annunciator's event lines
/// are skipped); an error names the line.
pub fn read(path: &Path) -> Result<Vec<LoggedTransition>, EventLogError> {
    let text = std::fs::read_to_string(path).map_err(|source| EventLogError::Io {
        path: path.to_owned(),
        source,
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .filter_map(|(i, l)| {
            let parse_error = |e: serde_json::Error| EventLogError::Parse {
                path: path.to_owned(),
                line: i + 1,
                message: e.to_string(),
            };
            match serde_json::from_str::<serde_json::Value>(l) {
                Err(e) => Some(Err(parse_error(e))),
                Ok(v) if v.get("event").is_some() => None,
                Ok(v) => Some(serde_json::from_value(v).map_err(parse_error)),
            }
        })
        .collect()
}

pub struct EventLog {
    path: PathBuf,
    out: BufWriter<File>,
    lines: u64,
}

impl EventLog {
    /// Open the log at `path` for appending, creating it and its folder if needed: a restarted
    /// alert stage must not erase what the one before it wrote (scripts/demo gives each run its
    /// own folder; a fixed path keeps every run's transitions, each with its time).
    pub fn create(path: &Path) -> Result<Self, EventLogError> {
        let io = |source| EventLogError::Io {
            path: path.to_owned(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        Ok(EventLog {
            path: path.to_owned(),
            out: BufWriter::new(file),
            lines: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Lines written so far.
    pub fn lines(&self) -> u64 {
        self.lines
    }

    pub fn write(&mut self, t: &Transition) -> Result<(), EventLogError> {
        let line = serde_json::to_string(t).expect("a Transition always serializes");
        self.write_line(&line)
    }

    /// Append one event of the annunciator (audio pause, its end, escalation).
    pub fn write_event(&mut self, event: &AnnunciatorEvent) -> Result<(), EventLogError> {
        let line = serde_json::to_string(event).expect("an event always serializes");
        self.write_line(&line)
    }

    /// Append one event of the annunciator with who caused it (an audio pause's requester).
    pub fn write_event_by(
        &mut self,
        event: &AnnunciatorEvent,
        requester: &str,
    ) -> Result<(), EventLogError> {
        let mut v = serde_json::to_value(event).expect("an event always serializes");
        if let Some(o) = v.as_object_mut() {
            o.insert("requester".into(), requester.into());
        }
        self.write_line(&v.to_string())
    }

    fn write_line(&mut self, line: &str) -> Result<(), EventLogError> {
        let io = |source| EventLogError::Io {
            path: self.path.clone(),
            source,
        };
        self.out.write_all(line.as_bytes()).map_err(io)?;
        self.out.write_all(b"\n").map_err(io)?;
        self.out.flush().map_err(io)?;
        self.lines += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::DecisionSource;
    use crate::reasons::Reasons;

    #[test]
    fn writes_one_json_object_per_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/events.jsonl");
        let mut log = EventLog::create(&path).unwrap();
        let reasons = Reasons::AXIS_BELOW | Reasons::NEURAL_BELOW;
        let t = Transition {
            seq: 42,
            t_ns: 1_000,
            t_acquired_ns: 900,
            from: AlertState::Safe,
            to: AlertState::Warning,
            priority: crate::AlarmPriority::Medium,
            reasons: reasons.names(),
            reason_bits: reasons.bits(),
            axis_m: Some(0.19),
            surface_m: None,
            neural_m: Some(0.18),
            mesh_m: Some(0.031),
            link_r1: 4,
            link_r2: 8,
            arms: [1, 3],
            pair: "arm 1 and arm 3, links 4 and tool".into(),
            bad_arms: 0,
            arms_invalid: String::new(),
            source: DecisionSource::Analytical,
            axis_rate_m_s: Some(-0.5),
            predicted_axis_m: Some(0.11),
            time_to_threshold_s: None,
            neural_predicted_m: Some(0.12),
        };
        log.write(&t).unwrap();
        log.write(&Transition {
            seq: 43,
            ..t.clone()
        })
        .unwrap();
        assert_eq!(log.lines(), 2);
        // A restarted alert stage opens the same log: it appends, never erases.
        drop(log);
        let mut again = EventLog::create(&path).unwrap();
        again
            .write(&Transition {
                seq: 44,
                ..t.clone()
            })
            .unwrap();
        again
            .write_event(&AnnunciatorEvent::AudioPaused {
                t_ns: 2_000,
                until_ns: 120_000_002_000,
                priority: crate::AlarmPriority::Medium,
            })
            .unwrap();
        again
            .write_event_by(
                &AnnunciatorEvent::PauseIgnored { t_ns: 3_000 },
                "terminal pid 7",
            )
            .unwrap();
        let all = std::fs::read_to_string(&path).unwrap();
        let by: serde_json::Value = serde_json::from_str(all.lines().last().unwrap()).unwrap();
        assert_eq!(by["event"], "pause_ignored");
        assert_eq!(by["requester"], "terminal pid 7");
        let reopened: String = all.lines().take(4).map(|l| format!("{l}\n")).collect();
        assert_eq!(reopened.lines().count(), 4, "{reopened}");
        let event: serde_json::Value =
            serde_json::from_str(reopened.lines().last().unwrap()).unwrap();
        assert_eq!(event["event"], "audio_paused");
        assert_eq!(event["priority"], "medium");
        assert_eq!(event["until_ns"], 120_000_002_000u64);
        assert_eq!(
            read(&path).unwrap().len(),
            3,
            "event lines are not transitions"
        );
        assert_eq!(again.lines(), 3);
        let reopened: String = reopened.lines().take(3).map(|l| format!("{l}\n")).collect();
        assert!(reopened.lines().last().unwrap().contains("\"seq\":44"));
        let text: String = reopened.lines().take(2).map(|l| format!("{l}\n")).collect();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0]["seq"], 42);
        assert_eq!(lines[0]["from"], "SAFE");
        assert_eq!(lines[0]["to"], "WARNING");
        assert_eq!(lines[0]["priority"], "medium");
        assert_eq!(lines[0]["reasons"][1], "neural_below");
        assert_eq!(lines[0]["surface_m"], serde_json::Value::Null);
        assert_eq!(lines[0]["mesh_m"], 0.031);
        assert_eq!(lines[0]["source"], "analytical");
        assert_eq!(lines[1]["seq"], 43);
        let back = read(&path).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(
            (back[0].seq, back[0].from, back[0].to),
            (42, AlertState::Safe, AlertState::Warning)
        );
        assert_eq!(back[0].reason_bits, reasons.bits());
        assert_eq!(back[1].neural_m, Some(0.18));
        std::fs::write(
            &path,
            format!("{}\n{{\"seq\": 1}}\n", text.lines().next().unwrap()),
        )
        .unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("events.jsonl"), "{e}");
    }

    #[test]
    fn unwritable_path_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("plain");
        std::fs::write(&file, "x").unwrap();
        let e = EventLog::create(&file.join("events.jsonl"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("plain/events.jsonl"), "{e}");
    }
}
