//! A pipeline file read once and its tables read strictly: an unknown table or key is an error
//! naming the file, the line, the table and the key, with the closest valid name.

use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};

use crate::error::{explain, ConfigError, Invalid};
use crate::suggest;

/// The tables a pipeline file may have. Adding a table is adding its name here (and its check to
/// the supervisor's list, which a test keeps equal to this one).
pub const TABLES: &[&str] = &[
    "isolation",
    "supervisor",
    "acquire",
    "kortex",
    "fk",
    "distance",
    "infer",
    "alert",
    "record",
    "view",
    "ros2_source",
    "ros2",
    "arms",
];

/// A table of the pipeline file with a schema of its own here.
pub trait Table: DeserializeOwned + Default {
    /// Its name in the file (`fk` for `[fk]`).
    const NAME: &'static str;

    /// The values that parse but cannot work (ranges, files that must exist); `doc` resolves
    /// relative paths as the stage does.
    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        Ok(())
    }

    /// Every key, for suggestions where serde lists none (tables with flattened keys).
    fn keys() -> Vec<String> {
        Vec::new()
    }

    /// Defaults that depend on which keys the table wrote (`raw`): a flattened struct's fields
    /// take their own type's default, not this table's (the `health_stage` of a stage).
    fn finish(&mut self, _raw: &toml::Table) {}
}

/// The keys of `T`'s default value serialised (flattened keys and `None` options included).
pub fn keys_of<T: serde::Serialize + Default>() -> Vec<String> {
    match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(map)) => map.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

#[derive(Clone, Debug)]
pub struct Document {
    path: PathBuf,
    text: String,
    root: toml::Table,
}

impl Document {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::file(path, format!("cannot read: {e}")))?;
        Self::parse(path, text)
    }

    /// `path` only names the file in errors and resolves relative paths.
    pub fn parse(path: &Path, text: impl Into<String>) -> Result<Self, ConfigError> {
        let text = text.into();
        let root: toml::Table = toml::from_str(&text).map_err(|e| ConfigError {
            line: e.span().map(|s| line_of(&text, s.start) as u32),
            ..ConfigError::file(path, format!("not valid TOML: {}", e.message()))
        })?;
        Ok(Document {
            path: path.to_owned(),
            text,
            root,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn has(&self, table: &str) -> bool {
        self.root.contains_key(table)
    }

    pub fn get(&self, table: &str) -> Option<&toml::Value> {
        self.root.get(table)
    }

    /// Every top-level name that is not a known table (a misspelt table would otherwise be
    /// ignored whole and its stage would run on defaults).
    pub fn unknown_tables(&self, known: &[&str]) -> Vec<ConfigError> {
        self.root
            .iter()
            .filter(|(name, _)| !known.contains(&name.as_str()))
            .map(|(name, value)| ConfigError {
                line: self.line_of_table(name).map(|l| l as u32),
                suggestion: suggest::closest(name, known),
                message: if value.is_table() || value.is_array() {
                    format!("unknown table [{name}] (tables: {})", known.join(", "))
                } else {
                    format!("`{name}` outside any table: keys belong in a table")
                },
                ..ConfigError::file(&self.path, "")
            })
            .collect()
    }

    /// [`Document::unknown_tables`] as one result (the first error).
    pub fn check_tables(&self, known: &[&str]) -> Result<(), ConfigError> {
        match self.unknown_tables(known).into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Table `name` read strictly into `T` (T::default() when absent).
    pub fn table<T: DeserializeOwned + Default>(&self, name: &str) -> Result<T, ConfigError> {
        self.table_with_keys(name, &[])
    }

    /// [`Document::table`], suggesting among `keys` too where serde lists no valid keys.
    pub fn table_with_keys<T: DeserializeOwned + Default>(
        &self,
        name: &str,
        keys: &[String],
    ) -> Result<T, ConfigError> {
        Ok(self.table_opt(name, keys)?.unwrap_or_default())
    }

    /// Table `name` read strictly into `T`, None when absent (for tables without defaults).
    pub fn table_opt<T: DeserializeOwned>(
        &self,
        name: &str,
        keys: &[String],
    ) -> Result<Option<T>, ConfigError> {
        if !self.has(name) {
            return Ok(None);
        }
        let pick = PickTable::<T> {
            name,
            _t: PhantomData,
        };
        match pick.deserialize(toml::Deserializer::new(&self.text)) {
            Ok(value) => Ok(value),
            Err(e) => {
                let m = explain(e.message(), keys);
                let mut line = e.span().map(|s| line_of(&self.text, s.start));
                if let Some(key) = &m.key {
                    // The span of an error raised after the whole table was read (flattened
                    // keys) is the table's: point at the key itself.
                    if !line
                        .is_some_and(|l| self.line_text(l).trim_start().starts_with(key.as_str()))
                    {
                        line = self.line_of_key(name, key).or(line);
                    }
                }
                Err(ConfigError {
                    path: self.path.clone().into_boxed_path(),
                    line: line.map(|l| l as u32),
                    table: Some(name.to_owned()),
                    key: m.key.or_else(|| line.and_then(|l| self.key_on_line(l))),
                    message: m.message,
                    suggestion: m.suggestion,
                })
            }
        }
    }

    /// A [`Table`] read strictly and verified.
    pub fn load_table<T: Table>(&self) -> Result<T, ConfigError> {
        let value: T = self.read_table()?;
        value.verify(self).map_err(|e| self.invalid(T::NAME, e))?;
        Ok(value)
    }

    /// A [`Table`] read strictly, not verified (a command line overrides some of its values).
    pub fn read_table<T: Table>(&self) -> Result<T, ConfigError> {
        let mut value: T = self.table_with_keys(T::NAME, &T::keys())?;
        if let Some(raw) = self.get(T::NAME).and_then(toml::Value::as_table) {
            value.finish(raw);
        }
        Ok(value)
    }

    /// An [`Invalid`] of table `table`, located in the file (`stages[2] (fk).inputs`: in the
    /// third `[[supervisor.stages]]`).
    pub fn invalid(&self, table: &str, e: Invalid) -> ConfigError {
        let mut start = self.line_of_table(table);
        let mut rest = e.key.as_str();
        if let Some(tail) = rest.strip_prefix("stages[") {
            if let Some((index, after)) = tail.split_once(']') {
                if let Ok(i) = index.parse::<usize>() {
                    start = self.line_of_header(&format!("{table}.stages"), i).or(start);
                    rest = after.split_once(").").map_or("", |(_, k)| k);
                }
            }
        }
        let bare = rest.split(['[', '.', ' ']).next().unwrap_or_default();
        let line = match start {
            Some(l) if !bare.is_empty() => self.line_of_key_from(l, table, bare).or(start),
            other => other,
        };
        ConfigError {
            path: self.path.clone().into_boxed_path(),
            line: line.map(|l| l as u32),
            table: Some(table.to_owned()),
            key: (!e.key.is_empty()).then_some(e.key),
            message: e.message,
            suggestion: e.suggestion,
        }
    }

    /// An [`Invalid`] of entry `index` (0-based) of the array of tables `[[table]]`, located at
    /// its key in that entry (or at the entry's header).
    pub fn invalid_in_array(&self, table: &str, index: usize, e: Invalid) -> ConfigError {
        let start = self
            .line_of_header(table, index)
            .or_else(|| self.line_of_table(table));
        let key_line = start.and_then(|l| {
            let bare = e.key.split(['[', '.', ' ']).next().unwrap_or_default();
            if bare.is_empty() {
                return None;
            }
            self.text
                .lines()
                .enumerate()
                .skip(l)
                .take_while(|(_, t)| header_name(t).is_none())
                .find(|(_, t)| {
                    let code = t.split('#').next().unwrap_or("").trim_start();
                    code.strip_prefix(bare)
                        .is_some_and(|r| r.trim_start().starts_with('='))
                })
                .map(|(i, _)| i + 1)
        });
        ConfigError {
            path: self.path.clone().into_boxed_path(),
            line: key_line.or(start).map(|l| l as u32),
            table: Some(table.to_owned()),
            key: (!e.key.is_empty()).then_some(e.key),
            message: e.message,
            suggestion: e.suggestion,
        }
    }

    /// A relative path of this file resolved as the stages resolve it.
    pub fn resolve(&self, path: &Path) -> PathBuf {
        crate::resolve_path(path, &self.path)
    }

    fn line_text(&self, line: usize) -> &str {
        self.text.lines().nth(line.saturating_sub(1)).unwrap_or("")
    }

    fn key_on_line(&self, line: usize) -> Option<String> {
        let (key, _) = self.line_text(line).split_once('=')?;
        let key = key.trim();
        (!key.is_empty() && !key.starts_with('[')).then(|| key.to_owned())
    }

    /// The line of the header `[name]` (or of a top-level `name = ` / `name.x = ` key).
    fn line_of_table(&self, name: &str) -> Option<usize> {
        if let Some(l) = self.line_of_header(name, 0) {
            return Some(l);
        }
        self.text
            .lines()
            .take_while(|l| !l.trim_start().starts_with('['))
            .position(|l| {
                l.trim_start().strip_prefix(name).is_some_and(|r| {
                    let r = r.trim_start();
                    r.starts_with('=') || r.starts_with('.')
                })
            })
            .map(|i| i + 1)
    }

    /// The line of the `nth` header `[name]` / `[[name]]` (0 = the first).
    fn line_of_header(&self, name: &str, nth: usize) -> Option<usize> {
        self.text
            .lines()
            .enumerate()
            .filter(|(_, l)| header_name(l) == Some(name))
            .nth(nth)
            .map(|(i, _)| i + 1)
    }

    /// The first line at or after table `table`'s header that sets `key` (also inside an inline
    /// table on that line), before the next table that is not `table`'s own.
    fn line_of_key(&self, table: &str, key: &str) -> Option<usize> {
        self.line_of_key_from(self.line_of_table(table).unwrap_or(1), table, key)
    }

    fn line_of_key_from(&self, start: usize, table: &str, key: &str) -> Option<usize> {
        self.text
            .lines()
            .enumerate()
            .skip(start.saturating_sub(1))
            .take_while(|(i, l)| {
                *i + 1 == start
                    || header_name(l)
                        .is_none_or(|h| h == table || h.starts_with(&format!("{table}.")))
            })
            .find(|(_, l)| {
                let code = l.split('#').next().unwrap_or("");
                code.match_indices(key).any(|(i, _)| {
                    let before = code[..i].chars().next_back();
                    let after = code[i + key.len()..].trim_start();
                    before.is_none_or(|c| !(c.is_alphanumeric() || c == '_'))
                        && (after.starts_with('=') || after.starts_with('.'))
                })
            })
            .map(|(i, _)| i + 1)
    }
}

/// `fk` for a line `[fk]`, `supervisor.stages` for `[[supervisor.stages]]`, None for others.
fn header_name(line: &str) -> Option<&str> {
    let t = line.split('#').next().unwrap_or("").trim();
    if !t.starts_with('[') {
        return None;
    }
    Some(t.trim_start_matches('[').trim_end_matches(']').trim())
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Deserialises one top-level table of a document, skipping the others.
struct PickTable<'a, T> {
    name: &'a str,
    _t: PhantomData<T>,
}

impl<'de, T: DeserializeOwned> DeserializeSeed<'de> for PickTable<'_, T> {
    type Value = Option<T>;

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de, T: DeserializeOwned> Visitor<'de> for PickTable<'_, T> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "a pipeline file")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut out = None;
        while let Some(key) = map.next_key::<String>()? {
            if key == self.name {
                out = Some(map.next_value::<T>()?);
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Fk {
        input_deadline_ms: u64,
        tick_ms: u64,
        mode: Mode,
    }

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(rename_all = "snake_case")]
    enum Mode {
        #[default]
        Mock,
        Replay,
    }

    fn doc(text: &str) -> Document {
        Document::parse(Path::new("p.toml"), text).unwrap()
    }

    #[test]
    fn unknown_tables_are_named_with_the_closest() {
        let d = doc("[isolaton]\nprefix = \"x\"\n\n[alrt]\nwarn_axis_m = 1\n[fk]\n");
        let errs = d.unknown_tables(TABLES);
        assert_eq!(errs.len(), 2);
        let text: Vec<String> = errs.iter().map(ToString::to_string).collect();
        assert!(
            text.iter().any(|e| e.starts_with("p.toml:1:")
                && e.contains("[isolaton]")
                && e.contains("did you mean `isolation`")),
            "{text:?}"
        );
        assert!(
            text.iter()
                .any(|e| e.starts_with("p.toml:4:") && e.contains("did you mean `alert`")),
            "{text:?}"
        );
        assert!(doc("x = 1\n")
            .check_tables(TABLES)
            .unwrap_err()
            .to_string()
            .contains("outside any table"));
    }

    #[test]
    fn unknown_keys_name_file_line_table_key_and_the_closest() {
        let d = doc("[alert]\nx = 1\n\n[fk]\n# comment\ninput_deadlne_ms = 5\n");
        let e = d.table::<Fk>("fk").unwrap_err();
        assert_eq!(e.table.as_deref(), Some("fk"));
        assert_eq!(e.key.as_deref(), Some("input_deadlne_ms"));
        assert_eq!(e.suggestion.as_deref(), Some("input_deadline_ms"));
        assert_eq!(e.line, Some(6), "{e}");
        let e = doc("[fk]\nmode = \"mok\"\n").table::<Fk>("fk").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("mode"), "{e}");
        assert_eq!(e.suggestion.as_deref(), Some("mock"), "{e}");
        assert_eq!(e.line, Some(2), "{e}");
        assert_eq!(doc("[acquire]\n").table::<Fk>("fk").unwrap(), Fk::default());
        let fk: Fk = doc("[fk]\ntick_ms = 3\nmode = \"replay\"\n")
            .table("fk")
            .unwrap();
        assert_eq!((fk.tick_ms, fk.mode), (3, Mode::Replay));
    }

    #[test]
    fn bad_toml_names_the_line() {
        let e = Document::parse(Path::new("p.toml"), "[fk]\ntick_ms = = 3\n").unwrap_err();
        assert_eq!(e.line, Some(2), "{e}");
        assert!(e.to_string().starts_with("p.toml:2:"), "{e}");
    }
}
