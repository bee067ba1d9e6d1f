//! Offline conversion of a real session into a recording (docs/recording.md): an NDI Track CSV
//! export (the markers of both bases) plus a joint log of both arms, aligned by host time. The
//! replay backend then plays it through the pipeline like a live session.
//!
//! Joint log format: CSV with header `t_s,r1_q1..r1_q7,r2_q1..r2_q7` and optionally
//! `r1_dq1..r2_dq7`; angles in rad, velocities in rad/s, `t_s` in seconds on the same host clock
//! as the Track export's `Time [sec]` column (both are host epoch time on the cart).
//! Base poses follow the same rules as live: the newest tracker row at or before each joint
//! sample, invalid when a marker is missing or out of volume, or older than `max_age_ms` by its
//! own time (a repeated frame number is not new data); an invalid sample is written with empty
//! base fields (docs/recording.md).

use clearance_hardware::base_pose::{BasePoseHold, Calibration, PoseError};
use clearance_hardware::ndi::csv::{read_track_csv, NdiCsvError, TrackRow};
use clearance_hardware::ndi::ToolPose;
use clearance_messages::{reason, ArmState, RigidTransform, SourceKind, SourceTimes};
use clearance_recording::replay::{RecordingError, RecordingWriter};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ImportError {
    #[error(transparent)]
    Track(#[from] NdiCsvError),
    #[error("{path}: the Track export has no \"Time [sec]\" column, so it cannot be aligned with the joint log")]
    NoTime { path: PathBuf },
    #[error("{path}: {found} tool blocks, need 2 (robot 1's marker, then robot 2's)")]
    Tools { path: PathBuf, found: usize },
    #[error("joint log {path}: {message}")]
    JointHeader { path: PathBuf, message: String },
    #[error("joint log {path}: line {line}, column {column}: {message}")]
    JointField {
        path: PathBuf,
        line: usize,
        column: String,
        message: String,
    },
    #[error("joint log {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    TrackTime {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{track} covers {:.3}..{:.3} s and {joints} covers {:.3}..{:.3} s (host time): they do not overlap, so no tracker row is fresh for any joint sample; are they from the same session?", track_range.0, track_range.1, joint_range.0, joint_range.1)]
    NoOverlap {
        track: PathBuf,
        joints: PathBuf,
        track_range: (f64, f64),
        joint_range: (f64, f64),
    },
    #[error("calibration: {0}")]
    Calibration(#[from] PoseError),
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// Convert; returns the number of samples written and how many had no valid base pose.
///
/// Each joint sample gets the newest tracker row at or before its time, judged by the row's
/// own `Time [sec]`: a row older than `max_age_ms` at the sample's time is stale (the sample
/// is invalid), wherever in the files it falls, the first sample included. A row that repeats
/// the previous row's frame numbers is no new data (the host polled faster than the tracker
/// measured): the pose keeps the age of the row that first carried those frames. A Track
/// export and a joint log whose time ranges do not overlap are refused.
pub fn import(
    track_csv: &Path,
    joint_log: &Path,
    calibration: [Calibration; 2],
    max_age_ms: f64,
    out: &Path,
) -> Result<(u64, u64), ImportError> {
    let (layout, rows) = read_track_csv(track_csv)?;
    if !layout.has_time {
        return Err(ImportError::NoTime {
            path: track_csv.to_owned(),
        });
    }
    if layout.tools.len() != 2 {
        return Err(ImportError::Tools {
            path: track_csv.to_owned(),
            found: layout.tools.len(),
        });
    }
    let rows = timed_rows(track_csv, &rows)?;
    let text = std::fs::read_to_string(joint_log).map_err(|source| ImportError::Io {
        path: joint_log.to_owned(),
        source,
    })?;
    let joints = parse_joint_log(joint_log, &text)?;
    let (Some(first), Some(last)) = (joints.first(), joints.last()) else {
        return Err(ImportError::JointHeader {
            path: joint_log.to_owned(),
            message: "no samples".into(),
        });
    };
    if let (Some(r0), Some(r1)) = (rows.first(), rows.last()) {
        if r0.t_s > last.t_s || r1.t_s + max_age_ms / 1e3 < first.t_s {
            return Err(ImportError::NoOverlap {
                track: track_csv.to_owned(),
                joints: joint_log.to_owned(),
                track_range: (r0.t_s, r1.t_s),
                joint_range: (first.t_s, last.t_s),
            });
        }
    }
    // One time origin for both files, at or before the earliest time in either, so that a row
    // older than the first joint sample keeps its true age.
    let origin = rows.first().map_or(first.t_s, |r| r.t_s.min(first.t_s));
    let ns = |t_s: f64| ((t_s - origin) * 1e9).round().max(0.0) as u64 + 1;
    let mut hold = BasePoseHold::new(&calibration[0], &calibration[1], max_age_ms)?;
    let mut writer = RecordingWriter::create(out)?;
    let mut next_row = 0;
    let mut t_base = 0;
    let mut last_frames = None;
    let mut invalid = 0;
    for (k, j) in joints.iter().enumerate() {
        // Feed every tracker row up to this joint sample's time into the hold; a row with the
        // same frame numbers as the one before is the same measurement again.
        while let Some(r) = rows.get(next_row) {
            if r.t_s > j.t_s {
                break;
            }
            if last_frames != Some(r.frames) {
                last_frames = Some(r.frames);
                t_base = ns(r.t_s);
                hold.update(t_base, r.poses[0], r.poses[1]);
            }
            next_row += 1;
        }
        let t = ns(j.t_s);
        let mut s = ArmState::empty(k as u64 + 1, SourceKind::Kortex);
        s.t_acquired_ns = t;
        s.t_source_ns = t;
        s.q[..14].copy_from_slice(&j.q);
        s.dq[..14].copy_from_slice(&j.dq);
        let base = hold.at(t);
        if let Ok(p) = &base {
            s.bases[1] = RigidTransform::from(*p);
        } else {
            s.reason |= reason::SOURCE_FAULT;
            invalid += 1;
        }
        s.validate(base.is_ok());
        let times = SourceTimes {
            base: if base.is_ok() { t_base } else { 0 },
            ..SourceTimes::all(t)
        };
        writer.write(&s, times)?;
    }
    writer.finish()?;
    Ok((joints.len() as u64, invalid))
}

/// One tracker row as the import uses it: its time (the older of its two tools' times), the
/// frame numbers of both tools and both poses.
struct TimedRow<'a> {
    t_s: f64,
    frames: (u64, u64),
    poses: [&'a ToolPose; 2],
}

fn timed_rows<'a>(path: &Path, rows: &'a [TrackRow]) -> Result<Vec<TimedRow<'a>>, ImportError> {
    let mut out: Vec<TimedRow<'a>> = Vec::with_capacity(rows.len());
    for r in rows {
        let [a, b] = [&r.tools[0], &r.tools[1]];
        let bad = |message: String| ImportError::TrackTime {
            path: path.to_owned(),
            line: r.line,
            message,
        };
        let t_s = match (a.time_s, b.time_s) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => x.min(y),
            _ => return Err(bad("Time [sec] is not a finite number".into())),
        };
        if let Some(prev) = out.last() {
            if t_s < prev.t_s {
                return Err(bad(format!(
                    "Time [sec] goes backwards ({t_s} after {})",
                    prev.t_s
                )));
            }
        }
        out.push(TimedRow {
            t_s,
            frames: (a.frame, b.frame),
            poses: [&a.pose, &b.pose],
        });
    }
    Ok(out)
}

struct JointRow {
    t_s: f64,
    q: [f64; 14],
    dq: [f64; 14],
}

fn parse_joint_log(path: &Path, text: &str) -> Result<Vec<JointRow>, ImportError> {
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = lines
        .next()
        .map(|(_, l)| l.split(',').map(str::trim).collect())
        .unwrap_or_default();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let need = |name: String| {
        col(&name).ok_or_else(|| ImportError::JointHeader {
            path: path.to_owned(),
            message: format!("missing column {name:?}"),
        })
    };
    let t_col = need("t_s".into())?;
    let mut q_cols = Vec::with_capacity(14);
    let mut dq_cols = Vec::with_capacity(14);
    for arm in 1..=2 {
        for j in 1..=7 {
            q_cols.push(need(format!("r{arm}_q{j}"))?);
            dq_cols.push(col(&format!("r{arm}_dq{j}")));
        }
    }
    let mut out = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |c: usize| -> Result<f64, ImportError> {
            let err = |message: String| ImportError::JointField {
                path: path.to_owned(),
                line: i + 1,
                column: header[c].to_string(),
                message,
            };
            let s = f.get(c).ok_or_else(|| err("row ends early".into()))?;
            let v: f64 = s.parse().map_err(|_| err(format!("not a number: {s:?}")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(err(format!("not finite: {s:?}")))
            }
        };
        let t_s = num(t_col)?;
        if t_s < last_t {
            return Err(ImportError::JointField {
                path: path.to_owned(),
                line: i + 1,
                column: "t_s".into(),
                message: format!("time goes backwards ({t_s} after {last_t})"),
            });
        }
        last_t = t_s;
        let mut q = [0.0; 14];
        let mut dq = [f64::NAN; 14];
        for k in 0..14 {
            q[k] = num(q_cols[k])?;
            if let Some(c) = dq_cols[k] {
                dq[k] = num(c)?;
            }
        }
        out.push(JointRow { t_s, q, dq });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_recording::replay::read_recording;

    const TRACK: &str = "Tools,Port 0x01: b1,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,Port 0x02: b2,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers\n\
2,Port 0x01: b1,1,100.000,0,OK,1,0,0,0,0,0,-1500,0.1,0,Port 0x02: b2,1,100.000,0,OK,1,0,0,0,900,0,-1500,0.1,0\n\
2,Port 0x01: b1,2,100.017,0,OK,1,0,0,0,0,0,-1500,0.1,0,Port 0x02: b2,2,100.017,0,Missing,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,0\n";

    fn joint_log(rows: &[(f64, f64)]) -> String {
        let mut s = String::from("t_s");
        for a in 1..=2 {
            for j in 1..=7 {
                s += &format!(",r{a}_q{j}");
            }
        }
        s += "\n";
        for (t, q) in rows {
            s += &format!("{t}");
            for _ in 0..14 {
                s += &format!(",{q}");
            }
            s += "\n";
        }
        s
    }

    #[test]
    fn track_csv_and_joint_log_become_a_recording_with_invalid_bases_marked() {
        let dir = std::env::temp_dir().join(format!("clearance-import-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (track, joints, out) = (
            dir.join("track.csv"),
            dir.join("joints.csv"),
            dir.join("rec.csv"),
        );
        std::fs::write(&track, TRACK).unwrap();
        // Before the first tracker row, two with the good row, one after the missing marker.
        std::fs::write(
            &joints,
            joint_log(&[
                (99.999, 0.1),
                (100.001, 0.2),
                (100.010, 0.3),
                (100.020, 0.4),
            ]),
        )
        .unwrap();
        let ident = Calibration {
            translation_m: [0.0; 3],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        };
        let (n, invalid) = import(&track, &joints, [ident, ident], 50.0, &out).unwrap();
        assert_eq!((n, invalid), (4, 2));
        let rec = read_recording(&out).unwrap();
        assert_eq!(rec.len(), 4);
        assert!(!rec[0].state.is_valid(), "no tracker row yet");
        assert!(rec[1].state.is_valid() && rec[2].state.is_valid());
        assert!((rec[1].state.bases[1].position[0] - 0.9).abs() < 1e-9);
        assert!((rec[2].state.q[0] - 0.3).abs() < 1e-12);
        assert!(!rec[3].state.is_valid(), "marker 2 missing");
        assert_eq!(rec[2].t_receive_ns - rec[1].t_receive_ns, 9_000_000);
        let bad = joint_log(&[(1.0, 0.1)]).replace(",0.1\n", ",x\n");
        std::fs::write(&joints, bad).unwrap();
        let e = import(&track, &joints, [ident, ident], 50.0, &out).unwrap_err();
        assert!(
            e.to_string().contains("line 2, column r2_q7: not a number"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A Track export with both markers seen in every row: (time, frame number) per row.
    fn track(rows: &[(f64, u64)]) -> String {
        let mut s = TRACK.lines().next().unwrap().to_string() + "\n";
        for (t, f) in rows {
            s += &format!("2,Port 0x01: b1,{f},{t},0,OK,1,0,0,0,0,0,-1500,0.1,0,Port 0x02: b2,{f},{t},0,OK,1,0,0,0,900,0,-1500,0.1,0\n");
        }
        s
    }

    struct Files {
        dir: PathBuf,
    }

    impl Files {
        fn new(tag: &str) -> Files {
            let dir =
                std::env::temp_dir().join(format!("clearance-import-{tag}-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            Files { dir }
        }

        /// Import `track` and `joints`; the output's text and samples.
        fn import(
            &self,
            track: &str,
            joints: &str,
        ) -> Result<(String, Vec<clearance_recording::replay::RecordedSample>), ImportError>
        {
            let (t, j, o) = (
                self.dir.join("track.csv"),
                self.dir.join("joints.csv"),
                self.dir.join("rec.csv"),
            );
            std::fs::write(&t, track).unwrap();
            std::fs::write(&j, joints).unwrap();
            let ident = Calibration {
                translation_m: [0.0; 3],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            };
            import(&t, &j, [ident, ident], 50.0, &o)?;
            Ok((
                std::fs::read_to_string(&o).unwrap(),
                read_recording(&o).unwrap(),
            ))
        }
    }

    impl Drop for Files {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    #[test]
    fn a_row_older_than_the_first_joint_sample_keeps_its_age() {
        let f = Files::new("old-row");
        // The first tracker row is 87 ms and 97 ms older than the first two joint samples;
        // the next one is fresh for the third.
        let (text, rec) = f
            .import(
                &track(&[(99.913, 1), (100.050, 2)]),
                &joint_log(&[(100.000, 0.1), (100.010, 0.2), (100.060, 0.3)]),
            )
            .unwrap();
        assert!(
            rec[..2].iter().all(|r| !r.state.is_valid()),
            "stale, not fresh"
        );
        assert!(rec[..2]
            .iter()
            .all(|r| r.state.reason & reason::SOURCE_FAULT != 0));
        assert!(rec[2].state.is_valid(), "10 ms after the second row");
        // Missing means the empty base fields, not an identity base.
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let bx = header.iter().position(|h| *h == "base_x").unwrap();
        let r00 = header.iter().position(|h| *h == "base_r00").unwrap();
        for line in text.lines().skip(1).take(2) {
            let cells: Vec<&str> = line.split(',').collect();
            assert_eq!((cells[bx], cells[r00]), ("", ""), "{line}");
        }
        // 40 ms old at the first sample is fresh; 50.000 ms is the limit.
        let (_, rec) = f
            .import(
                &track(&[(99.960, 1)]),
                &joint_log(&[(100.000, 0.1), (100.011, 0.2)]),
            )
            .unwrap();
        assert!(rec[0].state.is_valid() && !rec[1].state.is_valid());
    }

    #[test]
    fn a_repeated_frame_number_is_not_fresh_data() {
        let f = Files::new("frozen");
        // The host polled three times while the tracker measured once (frame 5 at 100.000 s).
        let (_, rec) = f
            .import(
                &track(&[(100.000, 5), (100.030, 5), (100.060, 5), (100.080, 6)]),
                &joint_log(&[(100.045, 0.1), (100.070, 0.2), (100.085, 0.3)]),
            )
            .unwrap();
        assert!(rec[0].state.is_valid(), "45 ms after frame 5 was measured");
        assert!(
            !rec[1].state.is_valid(),
            "70 ms after frame 5, however recent the row repeating it"
        );
        assert!(rec[2].state.is_valid(), "frame 6 is new");
    }

    #[test]
    fn mismatched_files_and_bad_times_are_refused() {
        let f = Files::new("mismatch");
        let e = f
            .import(
                &track(&[(100.0, 1), (100.017, 2)]),
                &joint_log(&[(5000.0, 0.1), (5000.001, 0.2)]),
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("do not overlap"), "{e}");
        // Every row older than max_age_ms at the first joint sample: no sample could be fresh.
        let e = f
            .import(&track(&[(99.9, 1)]), &joint_log(&[(100.0, 0.1)]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("do not overlap"), "{e}");
        let e = f
            .import(
                &track(&[(100.0, 1), (99.0, 2)]),
                &joint_log(&[(100.0, 0.1)]),
            )
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3") && e.contains("Time [sec] goes backwards"),
            "{e}"
        );
    }
}
