//! The replay recording format (docs/recording.md): one CSV row per acquired sample with its receive
//! time, both arms' joint feedback, robot 2's base pose and the per-source receive times.
//! acquire writes it (`--record FILE`), the replay backend reads it, and the hardware backends
//! record real sessions into it. A file named `*.mcap` is written as an MCAP recording of the
//! ArmState channel instead ([`crate::file`]), and any MCAP file (recognised by its magic
//! bytes, e.g. a whole session written by clearance-record) is read from its ArmState channel.

use clearance_messages::arm_state::flags;
use clearance_messages::{reason, ArmState, RigidTransform, SourceKind};
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Column names in the order acquire writes them.
pub fn columns() -> Vec<String> {
    let mut c = vec!["seq".to_string(), "t_receive_ns".into(), "source".into()];
    for arm in 1..=2 {
        c.extend((1..=7).map(|j| format!("r{arm}_q{j}")));
    }
    for arm in 1..=2 {
        c.extend((1..=7).map(|j| format!("r{arm}_dq{j}")));
    }
    c.extend(["base_x", "base_y", "base_z"].map(String::from));
    for i in 0..3 {
        c.extend((0..3).map(|j| format!("base_r{i}{j}")));
    }
    c.extend(["t_arm1_ns", "t_arm2_ns", "t_base_ns", "source_fault"].map(String::from));
    c
}

/// Columns a reader may go without.
const OPTIONAL: [&str; 4] = ["t_arm1_ns", "t_arm2_ns", "t_base_ns", "source_fault"];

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
    /// Receive time of each source's newest data in the row (arm 1, arm 2, base); 0 = unknown.
    pub t_sources_ns: [u64; 3],
}

/// Streams samples into a recording file: CSV, or MCAP when the name ends in `.mcap`.
pub struct RecordingWriter {
    path: PathBuf,
    format: Format,
    line: String,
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
            let mut out = std::io::BufWriter::with_capacity(1 << 16, file);
            writeln!(out, "{}", columns().join(",")).map_err(io)?;
            Format::Csv(out)
        };
        Ok(RecordingWriter {
            path: path.to_owned(),
            format,
            line: String::with_capacity(1024),
        })
    }

    /// Append one sample. `t_sources_ns` = receive time of each source (0 = unknown; CSV only).
    /// Reuses its buffers: no allocation per sample.
    pub fn write(&mut self, s: &ArmState, t_sources_ns: [u64; 3]) -> Result<(), RecordingError> {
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
            Format::Csv(_) if s.arms() > 2 => {
                return Err(RecordingError::Mcap(format!(
                    "{}: a CSV recording carries two arms, this sample {}: record to .mcap",
                    self.path.display(),
                    s.arms()
                )));
            }
            Format::Csv(out) => out,
        };
        let l = &mut self.line;
        l.clear();
        let _ = write!(
            l,
            "{},{},{}",
            s.seq,
            s.t_acquired_ns,
            SourceKind::name_of(s.source)
        );
        for v in s.q[..14].iter().chain(&s.dq[..14]) {
            let _ = write!(l, ",{v}");
        }
        // A sample without a valid base pose has empty base fields (the format's "missing"):
        // never the placeholder values a reader skipping `source_fault` would take for a pose.
        if s.flags & flags::BASE_VALID != 0 {
            for v in &s.bases[1].position {
                let _ = write!(l, ",{v}");
            }
            for i in 0..3 {
                for j in 0..3 {
                    let _ = write!(l, ",{}", s.bases[1].axes[j][i]);
                }
            }
        } else {
            l.push_str(",,,,,,,,,,,,");
        }
        let fault = u8::from(s.reason & reason::SOURCE_FAULT != 0);
        let [a, b, c] = t_sources_ns;
        let _ = writeln!(l, ",{a},{b},{c},{fault}");
        out.write_all(l.as_bytes())
            .map_err(|source| RecordingError::Io {
                path: self.path.clone(),
                source,
            })
    }

    pub fn finish(self) -> Result<(), RecordingError> {
        match self.format {
            Format::Mcap(w) => w.finish().map_err(|e| RecordingError::Mcap(e.to_string())),
            Format::Csv(mut out) => out.flush().map_err(|source| RecordingError::Io {
                path: self.path.clone(),
                source,
            }),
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
                t_sources_ns: [0; 3],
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
    let wanted = columns();
    let mut index = Vec::with_capacity(wanted.len());
    for w in &wanted {
        match names.iter().position(|n| n == w) {
            Some(i) => index.push(Some(i)),
            None if OPTIONAL.contains(&w.as_str()) => index.push(None),
            None => {
                return Err(RecordingError::Header {
                    path: path.to_owned(),
                    message: format!("missing column {w:?}"),
                })
            }
        }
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
        let mut s = ArmState::empty(seq, SourceKind::Replay);
        s.t_source_ns = t_receive_ns;
        for j in 0..14 {
            s.q[j] = real(3 + j)?;
            s.dq[j] = real(17 + j)?;
        }
        let mut base_present = true;
        for j in 0..3 {
            s.bases[1].position[j] = real(31 + j)?;
            base_present &= field(31 + j) != Some("");
        }
        for i in 0..3 {
            for j in 0..3 {
                let k = 34 + 3 * i + j;
                s.bases[1].axes[j][i] = real(k)?;
                base_present &= field(k) != Some("");
            }
        }
        let t_sources_ns = [int(43)?, int(44)?, int(45)?];
        s.reason = match int(46)? {
            0 => 0,
            1 => reason::SOURCE_FAULT,
            v => return Err(err(46, format!("{v} is not 0 or 1"))),
        };
        s.validate(base_present);
        out.push(RecordedSample {
            state: s,
            t_receive_ns,
            t_sources_ns,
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
            w.write(s, [s.t_acquired_ns, s.t_acquired_ns + 1, 0])
                .unwrap();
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
            assert_eq!(r.t_sources_ns[1], orig.t_acquired_ns + 1);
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
        w.write(&good, [0; 3]).unwrap();
        w.write(&missing, [0; 3]).unwrap();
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
            w.write(s, [0; 3]).unwrap();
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
}
