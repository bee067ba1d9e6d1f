//! Errors of the CSV engine. Every error names the file; cell errors also name the row (the
//! 1-based line of the file, the header being row 1), the column and the offending text.

use std::io;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum CsvError {
    /// The I/O error is part of the message (not a `source`), so that error chains print it once.
    #[error("{file}: {error}")]
    Io { file: String, error: io::Error },
    #[error("{file}: the input is empty, expected a header row")]
    NoHeader { file: String },
    #[error("{file}: missing column \"{column}\"{hint}; the header has: {header}")]
    MissingColumn {
        file: String,
        column: String,
        /// ", did you mean \"...\"?" when a header name is close, else empty.
        hint: String,
        header: String,
    },
    #[error("{file}: column \"{column}\" appears more than once in the header")]
    DuplicateColumn { file: String, column: String },
    #[error("{file}: the input already has a column \"{column}\" that this command appends")]
    AppendedColumnExists { file: String, column: String },
    #[error("{file}, row {row}, column \"{column}\": {problem}")]
    Cell {
        file: String,
        row: u64,
        column: String,
        problem: String,
    },
    #[error("{file}, row {row}: {problem}")]
    Row {
        file: String,
        row: u64,
        problem: String,
    },
}

impl CsvError {
    /// The row of a cell or row error.
    pub fn row(&self) -> Option<u64> {
        match self {
            CsvError::Cell { row, .. } | CsvError::Row { row, .. } => Some(*row),
            _ => None,
        }
    }
}

/// The offending text of a cell, quoted and shortened so that a huge cell stays readable.
pub(crate) fn show_text(text: &[u8]) -> String {
    const MAX: usize = 40;
    let s = String::from_utf8_lossy(text);
    if s.chars().count() > MAX {
        let short: String = s.chars().take(MAX).collect();
        format!("{short:?}...")
    } else {
        format!("{s:?}")
    }
}
