//! NDI Track (ToolBox) CSV import, both formats of docs/hardware.md: with Time and marker columns
//! and the older one without. Header names repeat (State, Tx, ...), so every field is found by
//! its position relative to its tool's "Port" column; the per-row marker count shifts the blocks
//! that follow, so each row's blocks are located by their "Port" cells.

use super::{is_bad_float, MarkerPose, PoseProblem, ToolPose};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
#[error("{path}: line {line}{}: {field}: {message}", column.map(|c| format!(", column {c}")).unwrap_or_default())]
pub struct NdiCsvError {
    pub path: PathBuf,
    /// 1-based line of the file.
    pub line: usize,
    /// 1-based column, when one field is at fault.
    pub column: Option<usize>,
    pub field: String,
    pub message: String,
}

/// What the header says about the blocks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrackLayout {
    /// The "Port 0xNN: ..." labels in header order.
    pub tools: Vec<String>,
    /// A "Time [sec]" column follows Frame.
    pub has_time: bool,
    /// Markers count and per-marker columns follow Error.
    pub has_markers: bool,
}

/// One tool of one row.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackTool {
    /// "0x01" from the "Port 0x01: ..." label.
    pub port: String,
    pub frame: u64,
    /// Host time, seconds (new format only).
    pub time_s: Option<f64>,
    pub state: String,
    pub pose: ToolPose,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TrackRow {
    /// 1-based line of the file.
    pub line: usize,
    pub tools: Vec<TrackTool>,
}

fn is_port(cell: &str) -> bool {
    cell.trim_start()
        .get(..4)
        .is_some_and(|p| p.eq_ignore_ascii_case("port"))
}

/// "Port 0x01: tool s/n:123" -> "0x01".
fn port_id(cell: &str) -> String {
    let rest = cell.trim()[4..].trim_start();
    rest.split([':', ' ']).next().unwrap_or("").to_string()
}

fn cells(line: &str) -> Vec<&str> {
    line.trim_end_matches(['\r', '\n'])
        .split(',')
        .map(|c| c.trim().trim_matches('"'))
        .collect()
}

/// Field names after Frame (and Time) that every block has.
const POSE_FIELDS: [&str; 10] = [
    "Face", "State", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error",
];

pub fn parse_header(path: &Path, line: &str) -> Result<TrackLayout, NdiCsvError> {
    let c = cells(line);
    let err = |column: Option<usize>, field: &str, message: String| NdiCsvError {
        path: path.to_owned(),
        line: 1,
        column,
        field: field.into(),
        message,
    };
    let starts: Vec<usize> = (0..c.len()).filter(|&i| is_port(c[i])).collect();
    let Some(&first) = starts.first() else {
        return Err(err(
            None,
            "Port",
            "no \"Port\" column: not an NDI Track export".into(),
        ));
    };
    let at = |i: usize| c.get(i).copied().unwrap_or("");
    if !at(first + 1).eq_ignore_ascii_case("frame") {
        return Err(err(
            Some(first + 2),
            "Frame",
            format!(
                "expected \"Frame\" after the Port column, found {:?}",
                at(first + 1)
            ),
        ));
    }
    let has_time = at(first + 2).to_ascii_lowercase().starts_with("time");
    let base = first + 2 + usize::from(has_time);
    for (k, name) in POSE_FIELDS.iter().enumerate() {
        if !at(base + k).eq_ignore_ascii_case(name) {
            return Err(err(
                Some(base + k + 1),
                name,
                format!("expected {name:?}, found {:?}", at(base + k)),
            ));
        }
    }
    let has_markers = at(base + POSE_FIELDS.len()).eq_ignore_ascii_case("markers");
    Ok(TrackLayout {
        tools: starts.iter().map(|&i| c[i].to_string()).collect(),
        has_time,
        has_markers,
    })
}

/// Parse one data row (`line_no` 1-based, for errors).
pub fn parse_row(
    layout: &TrackLayout,
    path: &Path,
    line_no: usize,
    line: &str,
) -> Result<TrackRow, NdiCsvError> {
    let c = cells(line);
    let err = |column: usize, field: &str, message: String| NdiCsvError {
        path: path.to_owned(),
        line: line_no,
        column: Some(column + 1),
        field: field.into(),
        message,
    };
    let mut tools = Vec::with_capacity(layout.tools.len());
    let mut i = c.iter().position(|x| is_port(x)).unwrap_or(c.len());
    while i < c.len() {
        if !is_port(c[i]) {
            return Err(err(
                i,
                "Port",
                format!("expected a \"Port\" label, found {:?}", c[i]),
            ));
        }
        let field = |k: usize, name: &str| -> Result<&str, NdiCsvError> {
            c.get(i + k)
                .copied()
                .ok_or_else(|| err(i + k, name, "row ends early".into()))
        };
        let number = |k: usize, name: &str| -> Result<f64, NdiCsvError> {
            let s = field(k, name)?;
            s.parse::<f64>()
                .map_err(|_| err(i + k, name, format!("not a number: {s:?}")))
        };
        let frame_s = field(1, "Frame")?;
        let frame = frame_s
            .parse::<u64>()
            .map_err(|_| err(i + 1, "Frame", format!("not a frame number: {frame_s:?}")))?;
        let time_s = if layout.has_time {
            Some(number(2, "Time [sec]")?)
        } else {
            None
        };
        let b = 2 + usize::from(layout.has_time);
        let state = field(b + 1, "State")?.to_string();
        let pose = match state.to_ascii_lowercase().as_str() {
            "ok" | "enabled" => {
                let mut v = [0.0; 8];
                for (k, slot) in v.iter_mut().enumerate() {
                    *slot = number(b + 2 + k, POSE_FIELDS[2 + k])?;
                }
                if v.iter().any(|x| is_bad_float(*x)) {
                    Err(PoseProblem::Missing)
                } else {
                    Ok(MarkerPose {
                        q: [v[0], v[1], v[2], v[3]],
                        t_mm: [v[4], v[5], v[6]],
                        error_mm: v[7],
                    })
                }
            }
            s if s.contains("out of volume") => Err(PoseProblem::OutOfVolume),
            "disabled" => Err(PoseProblem::Disabled),
            _ => Err(PoseProblem::Missing),
        };
        let mut next = i + b + POSE_FIELDS.len();
        if layout.has_markers {
            let m = field(next - i, "Markers")?;
            let n = m
                .parse::<usize>()
                .ok()
                .filter(|&n| n <= 64)
                .ok_or_else(|| err(next, "Markers", format!("not a marker count: {m:?}")))?;
            next += 1 + 4 * n;
            if next > c.len() {
                return Err(err(
                    c.len(),
                    "Markers",
                    format!("{n} markers announced, row ends early"),
                ));
            }
        }
        tools.push(TrackTool {
            port: port_id(c[i]),
            frame,
            time_s,
            state,
            pose,
        });
        i = next;
        // Trailing empty cells (a trailing comma) end the row.
        if c[i.min(c.len())..].iter().all(|x| x.is_empty()) {
            break;
        }
    }
    if tools.len() != layout.tools.len() {
        return Err(NdiCsvError {
            path: path.to_owned(),
            line: line_no,
            column: None,
            field: "Port".into(),
            message: format!(
                "{} tool blocks, the header has {}",
                tools.len(),
                layout.tools.len()
            ),
        });
    }
    Ok(TrackRow {
        line: line_no,
        tools,
    })
}

/// Read a whole export.
pub fn parse_track_csv(
    path: &Path,
    text: &str,
) -> Result<(TrackLayout, Vec<TrackRow>), NdiCsvError> {
    let mut lines = text.lines().enumerate();
    let (_, header) = lines.next().ok_or_else(|| NdiCsvError {
        path: path.to_owned(),
        line: 1,
        column: None,
        field: "header".into(),
        message: "empty file".into(),
    })?;
    let layout = parse_header(path, header)?;
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        rows.push(parse_row(&layout, path, i + 1, line)?);
    }
    Ok((layout, rows))
}

pub fn read_track_csv(path: &Path) -> Result<(TrackLayout, Vec<TrackRow>), NdiCsvError> {
    let text = std::fs::read_to_string(path).map_err(|e| NdiCsvError {
        path: path.to_owned(),
        line: 0,
        column: None,
        field: "file".into(),
        message: e.to_string(),
    })?;
    parse_track_csv(path, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    const NEW: &str = "Tools,Port 0x01: base1  s/n:111,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,State,Tx,Ty,Tz,State,Tx,Ty,Tz,Port 0x02: base2  s/n:222,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,State,Tx,Ty,Tz\n\
2,Port 0x01: base1  s/n:111,100,1700000000.016,0,OK,1,0,0,0,10,20,-1500,0.12,2,OK,1,2,3,OK,4,5,6,Port 0x02: base2  s/n:222,100,1700000000.016,0,OK,0.7071068,0,0,0.7071068,800,0,-1500,0.2,1,OK,7,8,9\n\
2,Port 0x01: base1  s/n:111,101,1700000000.033,0,OK,1,0,0,0,10,20,-1500,0.12,0,Port 0x02: base2  s/n:222,101,1700000000.033,0,Missing,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,0\n\
2,Port 0x01: base1  s/n:111,102,1700000000.050,0,Partially Out of Volume,1,0,0,0,10,20,-1500,0.12,0,Port 0x02: base2  s/n:222,102,1700000000.050,0,OK,-3.697314E28,0,0,0,800,0,-1500,0.2,0\n";

    const OLD: &str = "Tools,Port 0x0A: tool,Frame,Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error\n\
1,Port 0x0A: tool,7,0,OK,1,0,0,0,1.5,2.5,3.5,0.3\n\
1,Port 0x0A: tool,8,0,Too Few Markers,,,,,,,,\n";

    #[test]
    fn new_format_parses_by_position_with_varying_marker_counts() {
        let (layout, rows) = parse_track_csv(Path::new("new.csv"), NEW).unwrap();
        assert_eq!(layout.tools.len(), 2);
        assert!(layout.has_time && layout.has_markers);
        assert_eq!(rows.len(), 3);
        let t = &rows[0].tools[1];
        assert_eq!(t.port, "0x02");
        assert_eq!(t.frame, 100);
        let p = t.pose.unwrap();
        assert_eq!(p.t_mm, [800.0, 0.0, -1500.0]);
        assert!((p.q[3] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-7);
        assert_eq!(rows[1].tools[1].pose, Err(PoseProblem::Missing));
        assert!(rows[1].tools[0].pose.is_ok());
        assert_eq!(rows[2].tools[0].pose, Err(PoseProblem::OutOfVolume));
        // State OK but a BAD_FLOAT value: missing, not garbage.
        assert_eq!(rows[2].tools[1].pose, Err(PoseProblem::Missing));
        assert_eq!(rows[2].tools[1].time_s, Some(1700000000.050));
    }

    #[test]
    fn old_format_without_time_and_markers() {
        let (layout, rows) = parse_track_csv(Path::new("old.csv"), OLD).unwrap();
        assert!(!layout.has_time && !layout.has_markers);
        assert_eq!(rows[0].tools[0].pose.unwrap().t_mm, [1.5, 2.5, 3.5]);
        assert_eq!(rows[0].tools[0].time_s, None);
        assert_eq!(rows[1].tools[0].pose, Err(PoseProblem::Missing));
    }

    #[test]
    fn errors_name_file_line_column_and_field() {
        let bad = OLD.replace("1.5,2.5", "1.5,abc");
        let e = parse_track_csv(Path::new("x.csv"), &bad).unwrap_err();
        assert_eq!((e.line, e.column, e.field.as_str()), (2, Some(11), "Ty"));
        assert!(
            e.to_string().contains("x.csv: line 2, column 11: Ty"),
            "{e}"
        );
        let short = "Tools,Port 0x0A: tool,Frame,Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error\n1,Port 0x0A: tool,7,0,OK,1,0\n";
        let e = parse_track_csv(Path::new("s.csv"), short).unwrap_err();
        assert!(e.message.contains("ends early"), "{e}");
        let e = parse_header(Path::new("h.csv"), "a,b,c").unwrap_err();
        assert!(e.message.contains("Port"));
        let too_many = NEW
            .lines()
            .take(2)
            .collect::<Vec<_>>()
            .join("\n")
            .replace("OK,1,2,3,OK,4,5,6", "OK,1,2,3");
        assert!(parse_track_csv(Path::new("m.csv"), &too_many).is_err());
    }
}
