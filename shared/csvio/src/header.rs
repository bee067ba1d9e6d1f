//! The header row: column names, and resolution of the columns a command needs by name.

use crate::error::CsvError;
use crate::fields::{split_fields, unquote};

/// Column names of the input, in file order.
#[derive(Clone, Debug)]
pub struct Header {
    file: String,
    names: Vec<String>,
}

/// A set of columns resolved by name: which field of a row goes to which slot of the caller's
/// value array.
#[derive(Clone, Debug)]
pub struct Columns {
    names: Vec<String>,
    /// For each field index up to the last needed one: the slot it fills, or `NOT_NEEDED`.
    pub(crate) slot_of_field: Vec<u16>,
}

pub(crate) const NOT_NEEDED: u16 = u16::MAX;

impl Header {
    /// Parses the header line (without its line terminator).
    pub fn parse(file: &str, line: &[u8]) -> Result<Header, CsvError> {
        let line = line.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(line); // UTF-8 BOM
        let mut names = Vec::new();
        for field in split_fields(line) {
            let field = field.map_err(|problem| CsvError::Row {
                file: file.to_string(),
                row: 1,
                problem: format!("header: {problem}"),
            })?;
            names.push(String::from_utf8_lossy(&unquote(field)).trim().to_string());
        }
        for (i, name) in names.iter().enumerate() {
            if !name.is_empty() && names[..i].contains(name) {
                return Err(CsvError::DuplicateColumn {
                    file: file.to_string(),
                    column: name.clone(),
                });
            }
        }
        Ok(Header {
            file: file.to_string(),
            names,
        })
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn file(&self) -> &str {
        &self.file
    }

    /// Index of a column, if present.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    pub fn contains(&self, name: &str) -> bool {
        self.index(name).is_some()
    }

    /// Resolves `wanted` (in the caller's order, which is the order of the parsed values) to
    /// field indices. A missing column is an error naming the file, the column, a close match
    /// if the header has one, and the whole header.
    pub fn columns<S: AsRef<str>>(&self, wanted: &[S]) -> Result<Columns, CsvError> {
        let mut fields = Vec::with_capacity(wanted.len());
        for name in wanted {
            let name = name.as_ref();
            match self.index(name) {
                Some(i) => fields.push(i),
                None => return Err(self.missing(name, wanted)),
            }
        }
        assert!(wanted.len() < NOT_NEEDED as usize, "too many columns");
        let last = fields.iter().copied().max().map_or(0, |m| m + 1);
        let mut slot_of_field = vec![NOT_NEEDED; last];
        for (slot, &field) in fields.iter().enumerate() {
            slot_of_field[field] = slot as u16;
        }
        Ok(Columns {
            names: wanted.iter().map(|s| s.as_ref().to_string()).collect(),
            slot_of_field,
        })
    }

    /// The error for the missing column `name` of `wanted`, with a hint: the separator, when
    /// the whole header is one column holding `;`, a tab or `|`; else the closest header name
    /// that is not itself a wanted column, and not the same name for the other arm
    /// ("r1_q7" for "r2_q7").
    fn missing<S: AsRef<str>>(&self, name: &str, wanted: &[S]) -> CsvError {
        let hint = match self.foreign_separator() {
            Some(sep) => {
                format!(" (the file seems to use {sep} as separator; clearance expects ',')")
            }
            None => self
                .close_match(name, wanted)
                .map_or(String::new(), |n| format!(" (did you mean \"{n}\"?)")),
        };
        CsvError::MissingColumn {
            file: self.file.clone(),
            column: name.to_string(),
            hint,
            header: if self.names.is_empty() {
                "no columns".to_string()
            } else {
                self.names.join(",")
            },
        }
    }

    /// `';'`, `tab` or `'|'` when the header is a single column that contains it.
    fn foreign_separator(&self) -> Option<&'static str> {
        let [only] = self.names.as_slice() else {
            return None;
        };
        [(';', "';'"), ('\t', "tabs"), ('|', "'|'")]
            .into_iter()
            .find(|(c, _)| only.contains(*c))
            .map(|(_, shown)| shown)
    }

    fn close_match<S: AsRef<str>>(&self, name: &str, wanted: &[S]) -> Option<&str> {
        let is_wanted = |n: &str| wanted.iter().any(|w| w.as_ref() == n);
        self.names
            .iter()
            .filter(|n| !n.is_empty() && !is_wanted(n))
            .filter(|n| match (arm_of(n), arm_of(name)) {
                (Some(a), Some(b)) => a == b,
                _ => true,
            })
            .map(|n| {
                // Same letters and digits (case, separators aside) first, then small typos.
                let d = if normalized(n) == normalized(name) {
                    0
                } else {
                    1 + edit_distance(&n.to_lowercase(), &name.to_lowercase())
                };
                (d, n)
            })
            .filter(|(d, _)| *d <= 3)
            .min_by_key(|(d, _)| *d)
            .map(|(_, n)| n.as_str())
    }
}

/// The arm of a per-arm column name (`r1_q3`, `R2-dq1` → 1, 2), None for others.
fn arm_of(name: &str) -> Option<char> {
    let n = normalized(name);
    let mut chars = n.chars();
    match (chars.next(), chars.next(), chars.next()) {
        (Some('r'), Some(d), Some(c)) if d.is_ascii_digit() && c.is_alphabetic() => Some(d),
        _ => None,
    }
}

impl Columns {
    /// Number of values a row yields.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Name of the column that fills `slot`.
    pub fn name(&self, slot: usize) -> &str {
        &self.names[slot]
    }
}

fn normalized(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(char::to_lowercase)
        .collect()
}

/// Levenshtein distance, for "did you mean" hints on short column names.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolves_columns_in_caller_order() {
        let h = Header::parse("f.csv", b"id,\"b\",a,c").unwrap();
        let c = h.columns(&["a", "b"]).unwrap();
        assert_eq!(c.slot_of_field, vec![NOT_NEEDED, 1, 0]);
        assert_eq!(c.name(0), "a");
    }

    #[test]
    fn missing_column_names_file_column_and_header() {
        let h = Header::parse("f.csv", b"base_x,R1_Q1").unwrap();
        let msg = h.columns(&["r1_q1"]).unwrap_err().to_string();
        assert_eq!(
            msg,
            "f.csv: missing column \"r1_q1\" (did you mean \"R1_Q1\"?); the header has: base_x,R1_Q1"
        );
        let msg = h.columns(&["base_yaw"]).unwrap_err().to_string();
        assert!(!msg.contains("did you mean"), "{msg}");
    }

    #[test]
    fn a_semicolon_or_tab_separated_file_is_named_as_such() {
        let h = Header::parse("f.csv", b"base_x;base_y;base_z").unwrap();
        let msg = h.columns(&["base_x"]).unwrap_err().to_string();
        assert_eq!(
            msg,
            "f.csv: missing column \"base_x\" (the file seems to use ';' as separator; \
             clearance expects ','); the header has: base_x;base_y;base_z"
        );
        let h = Header::parse("f.csv", b"base_x\tbase_y").unwrap();
        let msg = h.columns(&["base_x"]).unwrap_err().to_string();
        assert!(msg.contains("seems to use tabs as separator"), "{msg}");
    }

    #[test]
    fn the_suggestion_is_never_another_wanted_column_nor_the_other_arm() {
        let h = Header::parse("f.csv", b"r1_q6,r1_q7,r2_q6").unwrap();
        let wanted = ["r1_q6", "r1_q7", "r2_q6", "r2_q7"];
        let msg = h.columns(&wanted).unwrap_err().to_string();
        assert!(msg.contains("missing column \"r2_q7\";"), "{msg}");
        assert!(!msg.contains("did you mean"), "{msg}");
        // A misspelling of the same arm's column is still suggested.
        let h = Header::parse("f.csv", b"r1_q6,r1_q7,r2_q6,r2_q_7").unwrap();
        let msg = h.columns(&wanted).unwrap_err().to_string();
        assert!(msg.contains("(did you mean \"r2_q_7\"?)"), "{msg}");
        assert_eq!(arm_of("R2-dq1"), Some('2'));
        assert_eq!(arm_of("base_x"), None);
    }

    #[test]
    fn duplicate_and_bom() {
        let h = Header::parse("f.csv", b"\xEF\xBB\xBFa,b").unwrap();
        assert_eq!(h.names(), ["a", "b"]);
        assert!(matches!(
            Header::parse("f.csv", b"a,b,a"),
            Err(CsvError::DuplicateColumn { .. })
        ));
    }
}
