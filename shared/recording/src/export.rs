//! `clearance recording export FILE --topic T -o out.csv`: one topic as CSV, one row per message,
//! `log_time_ns` then the message's fields flattened (`stamps.acquire_ns`, `q.3`,
//! `points.1.7.2`); lists of names joined with `|`; a missing number (JSON null) is `NaN`.

use crate::read::{for_each_message, Ending, ReadError};
use serde_json::Value;
use std::io::Write;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("recording {path}: no topic {topic:?} (topics: {topics})")]
    NoTopic {
        path: String,
        topic: String,
        topics: String,
    },
    #[error("{path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
}

/// `wanted` matches a channel's full topic or its last part (`alert` for `clearance/alert`).
pub fn topic_matches(topic: &str, wanted: &str) -> bool {
    topic == wanted || topic.rsplit('/').next() == Some(wanted)
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_owned()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                flatten(&key(k), v, out);
            }
        }
        Value::Array(a) if a.iter().all(Value::is_string) && !a.is_empty() || a.is_empty() => {
            let s: Vec<&str> = a.iter().filter_map(Value::as_str).collect();
            out.push((prefix.to_owned(), s.join("|")));
        }
        Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&key(&i.to_string()), v, out);
            }
        }
        Value::Null => out.push((prefix.to_owned(), "NaN".into())),
        Value::String(s) => out.push((prefix.to_owned(), s.clone())),
        other => out.push((prefix.to_owned(), other.to_string())),
    }
}

fn csv_field(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

/// Write topic `wanted` of `path` as CSV to `out_path`; the number of rows and how the file ended.
/// Two passes: the first collects every column (Health's stage list may grow), the second writes.
pub fn export(path: &Path, wanted: &str, out_path: &Path) -> Result<(u64, Ending), ExportError> {
    let mut columns: Vec<String> = Vec::new();
    let mut topics: Vec<String> = Vec::new();
    let mut rows = 0u64;
    let mut fields = Vec::new();
    for_each_message(path, |m| {
        if !topics.iter().any(|t| t == m.topic) {
            topics.push(m.topic.to_owned());
        }
        if !topic_matches(m.topic, wanted) {
            return Ok(());
        }
        let v: Value = serde_json::from_slice(m.data).map_err(|e| format!("not JSON: {e}"))?;
        fields.clear();
        flatten("", &v, &mut fields);
        for (k, _) in &fields {
            if !columns.contains(k) {
                columns.push(k.clone());
            }
        }
        rows += 1;
        Ok(())
    })?;
    if rows == 0 {
        return Err(ExportError::NoTopic {
            path: path.display().to_string(),
            topic: wanted.to_owned(),
            topics: topics.join(", "),
        });
    }
    let werr = |source| ExportError::Write {
        path: out_path.display().to_string(),
        source,
    };
    let tmp = out_path.with_extension("csv.partial");
    let file = std::fs::File::create(&tmp).map_err(werr)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
    let mut header = vec!["log_time_ns".to_string()];
    header.extend(columns.iter().cloned());
    writeln!(
        w,
        "{}",
        header
            .iter()
            .map(|h| csv_field(h))
            .collect::<Vec<_>>()
            .join(",")
    )
    .map_err(werr)?;
    let mut write_error = None;
    let mut line = String::new();
    let ending = for_each_message(path, |m| {
        if !topic_matches(m.topic, wanted) {
            return Ok(());
        }
        let v: Value = serde_json::from_slice(m.data).map_err(|e| format!("not JSON: {e}"))?;
        fields.clear();
        flatten("", &v, &mut fields);
        line.clear();
        line.push_str(&m.log_time.to_string());
        for c in &columns {
            line.push(',');
            if let Some((_, val)) = fields.iter().find(|(k, _)| k == c) {
                line.push_str(&csv_field(val));
            }
        }
        line.push('\n');
        if let Err(e) = w.write_all(line.as_bytes()) {
            write_error.get_or_insert(e);
        }
        Ok(())
    })?;
    if let Some(e) = write_error {
        let _ = std::fs::remove_file(&tmp);
        return Err(werr(e));
    }
    w.flush().map_err(werr)?;
    drop(w);
    std::fs::rename(&tmp, out_path).map_err(werr)?;
    Ok((rows, ending))
}
