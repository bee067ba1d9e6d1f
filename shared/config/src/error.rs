//! One thing wrong with a pipeline file, named so that it can be fixed: the file, the line, the
//! table, the key, what is wrong and, for a misspelt name, the closest valid one.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::suggest;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigError {
    pub path: Box<Path>,
    /// 1-based line of the offending key or table, where known.
    pub line: Option<u32>,
    /// The table (`fk`, `supervisor.stages`, ...), None for the file as a whole.
    pub table: Option<String>,
    pub key: Option<String>,
    pub message: String,
    /// The closest valid name to a misspelt table, key or value.
    pub suggestion: Option<String>,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        write!(f, ":")?;
        if let Some(table) = &self.table {
            write!(f, " [{table}]")?;
        }
        if let Some(key) = &self.key {
            write!(f, " {key}:")?;
        } else if self.table.is_some() {
            write!(f, ":")?;
        }
        write!(f, " {}", self.message)?;
        if let Some(s) = &self.suggestion {
            write!(f, " (did you mean `{s}`?)")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

impl ConfigError {
    pub fn file(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        ConfigError {
            path: path.into().into_boxed_path(),
            line: None,
            table: None,
            key: None,
            message: message.into(),
            suggestion: None,
        }
    }
}

/// A value that cannot work, found by a table's own check: the key (a path inside the table such
/// as `tool_length_m[1]` or `stages[2] (fk).inputs`) and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Invalid {
    pub key: String,
    pub message: String,
    pub suggestion: Option<String>,
}

impl Invalid {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Invalid {
            key: key.into(),
            message: message.into(),
            suggestion: None,
        }
    }

    /// `value` is not one of `valid`: the message lists them and suggests the closest.
    pub fn not_one_of<S: AsRef<str>>(
        key: impl Into<String>,
        what: &str,
        value: &str,
        valid: &[S],
    ) -> Self {
        let names: Vec<&str> = valid.iter().map(AsRef::as_ref).collect();
        Invalid {
            key: key.into(),
            message: format!("unknown {what} {value:?} (valid: {})", names.join(", ")),
            suggestion: suggest::closest(value, &names),
        }
    }
}

impl std::error::Error for Invalid {}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)?;
        if let Some(s) = &self.suggestion {
            write!(f, " (did you mean `{s}`?)")?;
        }
        Ok(())
    }
}

/// What serde said about a value, turned into a key and a suggestion where it named an unknown
/// field or variant: `unknown field `x`, expected one of `a`, `b`` and its variants.
pub(crate) struct SerdeMessage {
    pub key: Option<String>,
    pub message: String,
    pub suggestion: Option<String>,
}

pub(crate) fn explain(raw: &str, extra_keys: &[String]) -> SerdeMessage {
    let raw = raw.trim();
    for (prefix, what) in [("unknown field `", "key"), ("unknown variant `", "value")] {
        let Some(rest) = raw.strip_prefix(prefix) else {
            continue;
        };
        let Some((name, tail)) = rest.split_once('`') else {
            continue;
        };
        let mut valid: Vec<String> = tail
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_owned)
            .collect();
        if what == "key" {
            for k in extra_keys {
                if !valid.contains(k) {
                    valid.push(k.clone());
                }
            }
        }
        if what == "key" {
            if let Some(replacement) = crate::realtime::retired(name) {
                return SerdeMessage {
                    key: Some(name.to_owned()),
                    message: crate::realtime::RETIRED_MESSAGE.to_owned(),
                    suggestion: Some(replacement.to_owned()),
                };
            }
        }
        let suggestion = suggest::closest(name, &valid);
        let mut message = if what == "key" {
            "unknown key".to_owned()
        } else {
            format!("unknown value `{name}`")
        };
        if !valid.is_empty() {
            message.push_str(&format!(" (valid: {})", valid.join(", ")));
        }
        return SerdeMessage {
            key: (what == "key").then(|| name.to_owned()),
            message,
            suggestion,
        };
    }
    SerdeMessage {
        key: None,
        message: raw.to_owned(),
        suggestion: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_messages_become_keys_and_suggestions() {
        let m = explain(
            "unknown field `input_deadlne_ms`, expected one of `input_deadline_ms`, `tick_ms`",
            &[],
        );
        assert_eq!(m.key.as_deref(), Some("input_deadlne_ms"));
        assert_eq!(m.suggestion.as_deref(), Some("input_deadline_ms"));
        assert!(m.message.contains("tick_ms"), "{}", m.message);
        let m = explain("unknown field `tool_lenght_m`", &["tool_length_m".into()]);
        assert_eq!(m.suggestion.as_deref(), Some("tool_length_m"));
        let m = explain(
            "unknown variant `mok`, expected one of `mock`, `replay`, `kortex`",
            &[],
        );
        assert_eq!(m.key, None);
        assert_eq!(m.suggestion.as_deref(), Some("mock"));
        let m = explain("unknown variant `nevr`, expected `always` or `never`", &[]);
        assert_eq!(m.suggestion.as_deref(), Some("never"));
        let m = explain("invalid type: string \"x\", expected u64", &[]);
        assert_eq!(m.message, "invalid type: string \"x\", expected u64");
    }

    #[test]
    fn display_names_everything() {
        let e = ConfigError {
            path: Path::new("config/demo.toml").into(),
            line: Some(12),
            table: Some("fk".into()),
            key: Some("input_deadlne_ms".into()),
            message: "unknown key".into(),
            suggestion: Some("input_deadline_ms".into()),
        };
        assert_eq!(
            e.to_string(),
            "config/demo.toml:12: [fk] input_deadlne_ms: unknown key (did you mean `input_deadline_ms`?)"
        );
        assert_eq!(
            ConfigError::file("a.toml", "cannot read").to_string(),
            "a.toml: cannot read"
        );
    }
}
