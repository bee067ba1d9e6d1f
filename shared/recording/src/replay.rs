//! The replay recording format (docs/recording.md): one CSV row per acquired sample with its receive
//! time, both arms' joint feedback, robot 2's base pose and the per-source receive times.
//! acquire writes it (`--record FILE`), the replay backend reads it, and the hardware backends
//! record real sessions into it. A file named `*.mcap` is written as an MCAP recording of the
//! ArmState channel instead ([`crate::file`]), and any MCAP file (recognised by its magic
//! bytes, e.g. a whole session written by clearance-record) is read from its ArmState channel.

use clearance_messages::arm_state::flags;
use clearance_messages::{
    reason, ArmState, RigidTransform, SourceKind, SourceTimes, JOINTS, MAX_ARMS,
};
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Column names of a two-arm recording, in the order acquire writes them.
pub fn columns() -> Vec<String> {
    columns_for(2)
}

/// Column names of a recording of `arms` arms (2 to [`MAX_ARMS`]): every arm's joints, then
/// every arm's velocities, arm 2's base as `base_*` (the two-arm format) and arm k's from 3 on
/// as `r{k}_base_*`, then the per-source receive times. Two arms: exactly [`columns`].
pub fn columns_for(arms: usize) -> Vec<String> {
    let mut c = vec!["seq".to_string(), "t_receive_ns".into(), "source".into()];
    for arm in 1..=arms {
        c.extend((1..=7).map(|j| format!("r{arm}_q{j}")));
    }
    for arm in 1..=arms {
        c.extend((1..=7).map(|j| format!("r{arm}_dq{j}")));
    }
    for arm in 2..=arms {
        c.extend(base_columns(arm));
    }
    c.extend((1..=arms).map(|k| format!("t_arm{k}_ns")));
    c.extend(["t_base_ns", "source_fault"].map(String::from));
    c
}

/// Whether a reader may go without column `name` (the receive times and the fault flag).
fn optional(name: &str) -> bool {
    matches!(name, "source_fault" | "t_base_ns")
        || (name.starts_with("t_arm") && name.ends_with("_ns"))
}

/// Arm `arm`'s base columns (2..): position, then the rotation's rows.
fn base_columns(arm: usize) -> Vec<String> {
    let p = if arm == 2 {
        "base_".to_string()
    } else {
        format!("r{arm}_base_")
    };
    let mut c: Vec<String> = ["x", "y", "z"].iter().map(|a| format!("{p}{a}")).collect();
    for i in 0..3 {
        c.extend((0..3).map(|j| format!("{p}r{i}{j}")));
    }
    c
}

/// The arm count of a header: the last arm k whose `r{k}_q1` is there (2 when none past it).
fn arms_of(names: &[&str]) -> usize {
    (3..=MAX_ARMS)
        .take_while(|k| names.contains(&format!("r{k}_q1").as_str()))
        .last()
        .unwrap_or(2)
}

#[derive(Debug, Error)]
pub enum RecordingError {
    #[error("recording {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("recording {path}: header: {message}")]
    Header { path: PathBuf, message: String },
    #[error("recording {path}: line {line}, column {column}: {message}")]
    Field {
        path: PathBuf,
        line: usize,
        column: String,
        message: String,
    },
    #[error("recording {path}: line {line}: {message}")]
    Row {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("recording {path}: sample {seq} has {found} arms, the recording {expected}: one recording, one arm count")]
    ArmCount {
        path: PathBuf,
        seq: u64,
        found: usize,
        expected: usize,
    },
    /// An MCAP recording's error (it names the file).
    #[error("{0}")]
    Mcap(String),
}

/// One row of a recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecordedSample {
    /// The sample as acquired (flags and reasons recomputed from the data; SOURCE_FAULT kept).
    pub state: ArmState,
    /// The recorder's CLOCK_MONOTONIC receive time, ns.
    pub t_receive_ns: u64,
    /// Receive time of each source's newest data in the row (every arm, the base); 0 = unknown.
    pub t_sources: SourceTimes,
}

/// Streams samples into a recording file: CSV, or MCAP when the name ends in `.mcap`.
pub struct RecordingWriter {
    path: PathBuf,
    format: Format,
    line: String,
    /// The CSV's arm count, fixed by its first sample (the header is written then).
    arms: Option<usize>,
}

enum Format {
    Csv(std::io::BufWriter<std::fs::File>),
    Mcap(Box<crate::file::ArmStateWriter>),
}

/// Whether `path` names an MCAP file (by its extension).
pub fn is_mcap_name(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

impl RecordingWriter {
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            path: path.to_owned(),
            source,
        };
        let format = if is_mcap_name(path) {
            Format::Mcap(Box::new(
                crate::file::ArmStateWriter::create(path)
                    .map_err(|e| RecordingError::Mcap(e.to_string()))?,
            ))
        } else {
            let file = std::fs::File::create(path).map_err(io)?;
            Format::Csv(std::io::BufWriter::with_capacity(1 << 16, file))
        };
        Ok(RecordingWriter {
            path: path.to_owned(),
            format,
            line: String::with_capacity(1024),
            arms: None,
        })
    }

    /// Append one sample. `t_sources` = receive time of each source (0 = unknown; CSV only).
    /// Reuses its buffers: no allocation per sample.
    pub fn write(&mut self, s: &ArmState, t_sources: SourceTimes) -> Result<(), RecordingError> {
        let out = match &mut self.format {
            Format::Mcap(w) => {
                // Missing in MCAP is null (NaN): never the placeholder base of an invalid one.
                let mut s = *s;
                if s.flags & flags::BASE_VALID == 0 {
                    s.bases[1..].fill(RigidTransform {
                        position: [f64::NAN; 3],
                        axes: [[f64::NAN; 3]; 3],
                    });
                }
                return w.write(&s).map_err(|e| RecordingError::Mcap(e.to_string()));
            }
            Format::Csv(out) => out,
        };
        let n = s.arms();
        let l = &mut self.line;
        l.clear();
        match self.arms {
            // The header, with the arm count of the first sample.
            None => {
                l.push_str(&columns_for(n).join(","));
                l.push('\n');
                self.arms = Some(n);
            }
            Some(arms) if arms != n => {
                return Err(RecordingError::ArmCount {
                    path: self.path.clone(),
                    seq: s.seq,
                    found: n,
                    expected: arms,
                })
            }
            Some(_) => {}
        }
        let _ = write!(
            l,
            "{},{},{}",
            s.seq,
            s.t_acquired_ns,
            SourceKind::name_of(s.source)
        );
        for v in s.q[..n * JOINTS].iter().chain(&s.dq[..n * JOINTS]) {
            let _ = write!(l, ",{v}");
        }
        // A sample without a valid base pose has empty base fields (the format's "missing"):
        // never the placeholder values a reader skipping `source_fault` would take for a pose.
        for base in &s.bases[1..n] {
            if s.flags & flags::BASE_VALID != 0 {
                for v in &base.position {
                    let _ = write!(l, ",{v}");
                }
                for i in 0..3 {
                    for j in 0..3 {
                        let _ = write!(l, ",{}", base.axes[j][i]);
                    }
                }
            } else {
                l.push_str(",,,,,,,,,,,,");
            }
        }
        for t in &t_sources.arms[..n] {
            let _ = write!(l, ",{t}");
        }
        let fault = u8::from(s.reason & reason::SOURCE_FAULT != 0);
        let _ = writeln!(l, ",{},{fault}", t_sources.base);
        out.write_all(l.as_bytes())
            .map_err(|source| RecordingError::Io {
                path: self.path.clone(),
                source,
            })
    }

    pub fn finish(self) -> Result<(), RecordingError> {
        let io = |source| RecordingError::Io {
            path: self.path.clone(),
            source,
        };
        match self.format {
            Format::Mcap(w) => w.finish().map_err(|e| RecordingError::Mcap(e.to_string())),
            Format::Csv(mut out) => {
                // No sample: the two-arm header alone, a readable empty recording.
                if self.arms.is_none() {
                    writeln!(out, "{}", columns().join(",")).map_err(io)?;
                }
                out.flush().map_err(io)
            }
        }
    }
}

/// Read a whole recording. Every sample gets source `replay` (its original source is dropped)
/// and `t_source_ns` = its recorded receive time. An MCAP file gives its ArmState channel (a file
/// cut short by a crash: up to its last complete chunk, with a warning).
pub fn read_recording(path: &Path) -> Result<Vec<RecordedSample>, RecordingError> {
    if crate::file::is_mcap(path) {
        let (samples, ending) =
            crate::read::read_arm_states(path).map_err(|e| RecordingError::Mcap(e.to_string()))?;
        if ending == crate::read::Ending::Truncated {
            tracing::warn!(file = %path.display(), samples = samples.len(), "{}", ending.describe());
        }
        return Ok(samples
            .into_iter()
            .map(|r| RecordedSample {
                state: r.state,
                t_receive_ns: r.t_receive_ns,
                t_sources: SourceTimes::default(),
            })
            .collect());
    }
    let text = std::fs::read_to_string(path).map_err(|source| RecordingError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_recording(&text, path)
}

/// [`read_recording`] on text already read; `path` only names the source in errors.
pub fn parse_recording(text: &str, path: &Path) -> Result<Vec<RecordedSample>, RecordingError> {
    let mut lines = text.lines().enumerate();
    let header = lines
        .next()
        .map(|(_, l)| l)
        .ok_or_else(|| RecordingError::Header {
            path: path.to_owned(),
            message: "the file is empty".into(),
        })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let arms = arms_of(&names);
    let wanted = columns_for(arms);
    let mut index = Vec::with_capacity(wanted.len());
    for w in &wanted {
        match names.iter().position(|n| n == w) {
            Some(i) => index.push(Some(i)),
            None if optional(w) => index.push(None),
            None => {
                return Err(RecordingError::Header {
                    path: path.to_owned(),
                    message: format!("missing column {w:?} (a recording of {arms} arms)"),
                })
            }
        }
    }
    // Columns of an arm past the last complete one: a base or velocities without its joints.
    if let Some(stray) = names
        .iter()
        .find(|n| (arms + 1..=MAX_ARMS + 1).any(|k| n.starts_with(&format!("r{k}_"))))
    {
        return Err(RecordingError::Header {
            path: path.to_owned(),
            message: format!(
                "column {stray:?} belongs to an arm past arm {arms}, whose joints (r{}_q1..) are missing",
                arms + 1
            ),
        });
    }
    let mut out = Vec::new();
    let mut last_seq = 0u64;
    for (i, line) in lines {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(RecordingError::Row {
                path: path.to_owned(),
                line: line_no,
                message: format!("{} fields, the header has {}", fields.len(), names.len()),
            });
        }
        let field = |k: usize| index[k].map(|i| fields[i]);
        let err = |k: usize, message: String| RecordingError::Field {
            path: path.to_owned(),
            line: line_no,
            column: wanted[k].clone(),
            message,
        };
        let int = |k: usize| -> Result<u64, RecordingError> {
            match field(k) {
                None | Some("") => Ok(0),
                Some(v) => v
                    .parse::<u64>()
                    .map_err(|_| err(k, format!("{v:?} is not a non-negative integer"))),
            }
        };
        // Empty = missing (NaN, so the sample is invalid); "NaN" is kept as recorded.
        let real = |k: usize| -> Result<f64, RecordingError> {
            match field(k) {
                None | Some("") => Ok(f64::NAN),
                Some(v) => v
                    .parse::<f64>()
                    .map_err(|_| err(k, format!("{v:?} is not a number"))),
            }
        };
        let seq = int(0)?;
        if seq == 0 {
            return Err(err(0, "seq must be >= 1".into()));
        }
        if seq <= last_seq {
            return Err(err(0, format!("seq {seq} does not follow {last_seq}")));
        }
        last_seq = seq;
        let t_receive_ns = int(1)?;
        let source = field(2).unwrap_or("");
        if SourceKind::from_name(source).is_none() {
            return Err(err(2, format!("{source:?} is not mock, replay or kortex")));
        }
        let mut s = ArmState::empty_of(seq, SourceKind::Replay, arms);
        s.t_source_ns = t_receive_ns;
        let joints = arms * JOINTS;
        for j in 0..joints {
            s.q[j] = real(3 + j)?;
            s.dq[j] = real(3 + joints + j)?;
        }
        let mut base_present = true;
        for arm in 1..arms {
            let at = 3 + 2 * joints + 12 * (arm - 1);
            for j in 0..3 {
                s.bases[arm].position[j] = real(at + j)?;
                base_present &= field(at + j) != Some("");
            }
            for i in 0..3 {
                for j in 0..3 {
                    let k = at + 3 + 3 * i + j;
                    s.bases[arm].axes[j][i] = real(k)?;
                    base_present &= field(k) != Some("");
                }
            }
        }
        let t = 3 + 2 * joints + 12 * (arms - 1);
        let mut t_sources = SourceTimes {
            base: int(t + arms)?,
            ..SourceTimes::default()
        };
        for k in 0..arms {
            t_sources.arms[k] = int(t + k)?;
        }
        let fault = t + arms + 1;
        s.reason = match int(fault)? {
            0 => 0,
            1 => reason::SOURCE_FAULT,
            v => return Err(err(fault, format!("{v} is not 0 or 1"))),
        };
        s.validate(base_present);
        out.push(RecordedSample {
            state: s,
            t_receive_ns,
            t_sources,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::BasePose;
    use clearance_messages::RigidTransform;

    fn sample(seq: u64) -> ArmState {
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.q[..14].copy_from_slice(&std::array::from_fn::<f64, 14, _>(|j| {
            0.1 * j as f64 + 1.0 / 3.0
        }));
        s.dq[..14].copy_from_slice(&std::array::from_fn::<f64, 14, _>(|j| -0.01 * j as f64));
        s.bases[1] = RigidTransform::from(BasePose::from_xyz_rpy(1.2, 0.1, 0.0, 0.1, 0.2, 3.0));
        s.t_acquired_ns = 1_000_000 * seq;
        s.validate(true);
        s
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = std::env::temp_dir().join(format!("clr-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.csv");
        let mut w = RecordingWriter::create(&path).unwrap();
        let mut samples: Vec<ArmState> = (1..=5).map(sample).collect();
        samples[2].q[4] = f64::NAN;
        samples[2].validate(true);
        samples[3].reason |= reason::SOURCE_FAULT;
        for s in &samples {
            let mut t = SourceTimes::default();
            t.arms[..2].copy_from_slice(&[s.t_acquired_ns, s.t_acquired_ns + 1]);
            w.write(s, t).unwrap();
        }
        w.finish().unwrap();
        let back = read_recording(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(back.len(), 5);
        for (orig, r) in samples.iter().zip(&back) {
            assert_eq!(r.state.seq, orig.seq);
            assert_eq!(r.t_receive_ns, orig.t_acquired_ns);
            assert_eq!(r.state.q.map(f64::to_bits), orig.q.map(f64::to_bits));
            assert_eq!(r.state.dq[..14], orig.dq[..14]);
            assert_eq!(r.state.bases[1], orig.bases[1]);
            assert_eq!(r.state.flags, orig.flags);
            assert_eq!(r.state.reason, orig.reason);
            assert_eq!(r.state.source_kind(), Some(SourceKind::Replay));
            assert_eq!(r.t_sources.arms[1], orig.t_acquired_ns + 1);
        }
        assert!(!back[2].state.is_valid() && !back[3].state.is_valid());
    }

    #[test]
    fn a_sample_without_a_valid_base_has_empty_base_fields() {
        let dir = std::env::temp_dir().join(format!("clr-rec-nobase-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.csv");
        let mut w = RecordingWriter::create(&path).unwrap();
        let good = sample(1);
        // The tracker gave nothing: the base is the empty sample's placeholder (identity).
        let mut missing = sample(2);
        missing.bases[1] = RigidTransform::IDENTITY;
        missing.reason |= reason::SOURCE_FAULT;
        missing.validate(false);
        w.write(&good, SourceTimes::default()).unwrap();
        w.write(&missing, SourceTimes::default()).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let back = read_recording(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
        let base_cols: Vec<usize> = (0..rows[0].len())
            .filter(|&i| rows[0][i].starts_with("base_"))
            .collect();
        assert_eq!(base_cols.len(), 12);
        assert!(base_cols.iter().all(|&i| !rows[1][i].is_empty()));
        assert!(
            base_cols.iter().all(|&i| rows[2][i].is_empty()),
            "no identity written for a missing base: {}",
            text.lines().nth(2).unwrap()
        );
        assert!(back[0].state.is_valid());
        assert!(!back[1].state.is_valid());
        assert_ne!(back[1].state.reason & reason::BASE_INVALID, 0);
        assert_ne!(back[1].state.reason & reason::SOURCE_FAULT, 0);
    }

    #[test]
    fn mcap_round_trip_is_exact() {
        let dir = std::env::temp_dir().join(format!("clr-rec-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mut w = RecordingWriter::create(&path).unwrap();
        let mut samples: Vec<ArmState> = (1..=5).map(sample).collect();
        samples[2].q[4] = f64::NAN;
        samples[2].validate(true);
        samples[3].reason |= reason::SOURCE_FAULT;
        for s in &samples {
            w.write(s, SourceTimes::default()).unwrap();
        }
        w.finish().unwrap();
        let back = read_recording(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(back.len(), 5);
        for (orig, r) in samples.iter().zip(&back) {
            assert_eq!(r.state.seq, orig.seq);
            assert_eq!(r.t_receive_ns, orig.t_acquired_ns);
            assert_eq!(r.state.q.map(f64::to_bits), orig.q.map(f64::to_bits));
            assert_eq!(r.state.dq[..14], orig.dq[..14]);
            assert_eq!(r.state.bases[1], orig.bases[1]);
            assert_eq!(r.state.flags, orig.flags);
            assert_eq!(r.state.reason, orig.reason);
            assert_eq!(r.state.source_kind(), Some(SourceKind::Replay));
        }
        assert!(!back[2].state.is_valid() && !back[3].state.is_valid());
    }

    #[test]
    fn errors_name_line_and_column() {
        let header = columns().join(",");
        let mut row: Vec<String> = vec!["1".into(), "5".into(), "mock".into()];
        row.extend((0..40).map(|_| "0".to_string()));
        row.extend(["0", "0", "0", "0"].map(String::from));
        let good = row.join(",");
        let p = Path::new("rec.csv");
        assert_eq!(
            parse_recording(&format!("{header}\n{good}\n"), p)
                .unwrap()
                .len(),
            1
        );

        let bad = good.replacen(",0,", ",abc,", 1);
        let e = parse_recording(&format!("{header}\n{bad}\n"), p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("r1_q1") && e.contains("abc"),
            "{e}"
        );

        let e = parse_recording(&format!("{header}\n{good}\n{good}\n"), p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3") && e.contains("seq 1 does not follow 1"),
            "{e}"
        );

        let e = parse_recording("seq,t_receive_ns\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing column \"source\""), "{e}");

        // Empty base fields: the base is missing, the sample invalid.
        let mut r2 = row.clone();
        r2[31] = String::new();
        let s = parse_recording(&format!("{header}\n{}\n", r2.join(",")), p).unwrap();
        assert_eq!(
            s[0].state.reason & reason::BASE_INVALID,
            reason::BASE_INVALID
        );
    }

    fn three_arm_sample(seq: u64) -> ArmState {
        let mut s = ArmState::empty_of(seq, SourceKind::Mock, 3);
        for j in 0..21 {
            s.q[j] = 0.05 * j as f64 - 0.4;
            s.dq[j] = 0.01 * j as f64;
        }
        s.bases[1] = RigidTransform::from(BasePose::from_xyz_rpy(1.2, 0.1, 0.0, 0.0, 0.0, 3.0));
        s.bases[2] = RigidTransform::from(BasePose::from_xyz_rpy(0.6, 0.9, 0.0, 0.0, 0.1, -1.5));
        s.t_acquired_ns = 1_000_000 * seq;
        s.validate(true);
        s
    }

    #[test]
    fn a_three_arm_csv_round_trips_and_two_arm_files_keep_their_columns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r3.csv");
        let mut w = RecordingWriter::create(&path).unwrap();
        let samples: Vec<ArmState> = (1..=3).map(three_arm_sample).collect();
        let times = SourceTimes {
            arms: [1, 2, 3, 0],
            base: 4,
        };
        for s in &samples {
            w.write(s, times).unwrap();
        }
        // One recording, one arm count: a two-arm sample after three-arm ones is refused.
        let e = w
            .write(&sample(9), SourceTimes::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("sample 9 has 2 arms, the recording 3"), "{e}");
        w.finish().unwrap();
        let header = std::fs::read_to_string(&path).unwrap();
        let header = header.lines().next().unwrap();
        assert_eq!(header, columns_for(3).join(","));
        assert!(header.contains(",r3_q7,") && header.contains(",r3_base_r22,"));
        assert!(header.ends_with(",t_arm1_ns,t_arm2_ns,t_arm3_ns,t_base_ns,source_fault"));
        let back = read_recording(&path).unwrap();
        assert_eq!(back.len(), 3);
        for (orig, r) in samples.iter().zip(&back) {
            assert_eq!(r.state.arms(), 3);
            assert_eq!(r.state.q[..21], orig.q[..21]);
            assert_eq!(r.state.dq[..21], orig.dq[..21]);
            assert_eq!(r.state.bases[1], orig.bases[1]);
            assert_eq!(r.state.bases[2], orig.bases[2]);
            assert_eq!(r.state.flags, orig.flags);
            assert_eq!(r.t_sources, times, "every arm's receive time, arm 3's too");
            assert!(r.state.is_valid());
        }
        // The two-arm header is today's, column for column.
        assert_eq!(columns_for(2), columns());
        assert_eq!(columns().len(), 47);
        assert!(!columns().iter().any(|c| c.starts_with("r3_")));
    }

    #[test]
    fn an_n_arm_csv_with_a_missing_or_stray_column_is_refused_by_name() {
        let p = Path::new("r3.csv");
        let full = columns_for(3);
        let row = |n: usize| {
            let mut r = vec!["1".to_string(), "5".into(), "mock".into()];
            r.extend((3..n).map(|_| "0".to_string()));
            r.join(",")
        };
        let without = |gone: &str| {
            full.iter()
                .filter(|c| c.as_str() != gone)
                .cloned()
                .collect::<Vec<_>>()
                .join(",")
        };
        let e = parse_recording(
            &format!("{}\n{}\n", without("r3_q5"), row(full.len() - 1)),
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("r3.csv") && e.contains("missing column \"r3_q5\""),
            "{e}"
        );
        let e = parse_recording(
            &format!("{}\n{}\n", without("r3_base_y"), row(full.len() - 1)),
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("missing column \"r3_base_y\""), "{e}");
        // A fourth arm's base without its joints.
        let mut stray = columns_for(3);
        stray.push("r4_base_x".into());
        let e = parse_recording(&format!("{}\n{}\n", stray.join(","), row(stray.len())), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"r4_base_x\"") && e.contains("r4_q1"), "{e}");
        // A bad value names its N-arm column.
        let mut fields: Vec<String> = row(full.len()).split(',').map(String::from).collect();
        let k = full.iter().position(|c| c == "r3_dq2").unwrap();
        fields[k] = "x".into();
        let e = parse_recording(&format!("{}\n{}\n", full.join(","), fields.join(",")), p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2, column r3_dq2") && e.contains("\"x\""),
            "{e}"
        );
    }
}
