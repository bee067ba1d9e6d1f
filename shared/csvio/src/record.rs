//! Chunks of whole lines, the lines in them, numeric parsing of the needed columns, and the
//! output rows (the input line unchanged plus appended fields).

use crate::error::{show_text, CsvError};
use crate::fields::scan_field;
use crate::header::{Columns, NOT_NEEDED};
use std::sync::Arc;

/// What every error needs to name its place: the file and the header.
#[derive(Debug)]
pub(crate) struct Context {
    pub file: String,
    pub names: Vec<String>,
}

/// A run of whole lines of the input.
pub struct Chunk<'a> {
    pub(crate) ctx: &'a Arc<Context>,
    pub(crate) text: &'a [u8],
    /// Row number of the chunk's first line (1-based line of the file; the header is row 1).
    pub(crate) first_row: u64,
}

impl<'a> Chunk<'a> {
    /// The data lines, in order; blank lines are skipped (they hold no configuration) but still
    /// counted, so that row numbers stay line numbers of the file.
    pub fn lines(&self) -> impl Iterator<Item = Line<'a>> + 'a {
        let ctx: &'a Context = self.ctx;
        let mut rest = self.text;
        let mut row = self.first_row;
        std::iter::from_fn(move || loop {
            if rest.is_empty() {
                return None;
            }
            let (mut line, after) = match memchr::memchr(b'\n', rest) {
                Some(n) => (&rest[..n], &rest[n + 1..]),
                None => (rest, &rest[rest.len()..]),
            };
            rest = after;
            if let Some(l) = line.strip_suffix(b"\r") {
                line = l;
            }
            let this = row;
            row += 1;
            if !line.iter().all(|b| b.is_ascii_whitespace()) {
                return Some(Line {
                    ctx,
                    row: this,
                    text: line,
                });
            }
        })
    }
}

/// One data line.
#[derive(Clone, Copy)]
pub struct Line<'a> {
    ctx: &'a Context,
    row: u64,
    text: &'a [u8],
}

impl<'a> Line<'a> {
    /// 1-based line of the file (the header is row 1).
    pub fn row(&self) -> u64 {
        self.row
    }

    /// The line as in the file, without its terminator.
    pub fn text(&self) -> &'a [u8] {
        self.text
    }

    /// Parses the fields of `columns` as finite numbers into `out` (`out[i]` gets column `i`).
    /// Errors name the file, row, column and the offending text.
    pub fn numbers(&self, columns: &Columns, out: &mut [f64]) -> Result<(), CsvError> {
        assert_eq!(out.len(), columns.len(), "one value per column");
        let line = self.text;
        let mut pos = 0;
        let last = columns.slot_of_field.len();
        for (field, &slot) in columns.slot_of_field.iter().enumerate() {
            // Fast path: an unquoted number directly followed by a comma or the line end.
            if slot != NOT_NEEDED {
                if let Some((v, n)) = parse_plain_decimal(&line[pos..])
                    .or_else(|| fast_float2::parse_partial::<f64, _>(&line[pos..]).ok())
                {
                    let end = pos + n;
                    let at_end = end == line.len();
                    if (at_end || line[end] == b',') && v.is_finite() && n > 0 {
                        out[slot as usize] = v;
                        if at_end {
                            if field + 1 < last {
                                return Err(self.short_row(columns, field + 1));
                            }
                            return Ok(());
                        }
                        pos = end + 1;
                        continue;
                    }
                }
            }
            let f =
                scan_field(line, pos).map_err(|problem| self.error(self.name(field), problem))?;
            if slot != NOT_NEEDED {
                out[slot as usize] =
                    self.number(columns.name(slot as usize), &line[f.start..f.end])?;
            }
            match f.next {
                Some(next) => pos = next,
                None if field + 1 < last => return Err(self.short_row(columns, field + 1)),
                None => return Ok(()),
            }
        }
        Ok(())
    }

    /// The slow path of a cell: surrounding blanks allowed, every failure explained.
    fn number(&self, column: &str, text: &[u8]) -> Result<f64, CsvError> {
        let trimmed = text.trim_ascii();
        if trimmed.is_empty() {
            return Err(self.error(column, "empty cell, expected a number"));
        }
        match fast_float2::parse::<f64, _>(trimmed) {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.error(
                column,
                format!("{} is not a finite number", show_text(text)),
            )),
            Err(_) => Err(self.error(column, format!("{} is not a number", show_text(text)))),
        }
    }

    fn short_row(&self, columns: &Columns, missing_field: usize) -> CsvError {
        // Name the first needed column the row does not reach.
        let (field, slot) = columns
            .slot_of_field
            .iter()
            .enumerate()
            .skip(missing_field)
            .find(|(_, &s)| s != NOT_NEEDED)
            .expect("a needed field lies beyond the row's end");
        self.error(
            columns.name(*slot as usize),
            format!(
                "the row ends after {missing_field} fields, but this column is field {}",
                field + 1
            ),
        )
    }

    fn name(&self, field: usize) -> &str {
        self.ctx
            .names
            .get(field)
            .map_or("(beyond the header)", |s| s)
    }

    /// An error about one cell of this line.
    pub fn error(&self, column: &str, problem: impl Into<String>) -> CsvError {
        CsvError::Cell {
            file: self.ctx.file.clone(),
            row: self.row,
            column: column.to_string(),
            problem: problem.into(),
        }
    }

    /// An error about this line as a whole.
    pub fn row_error(&self, problem: impl Into<String>) -> CsvError {
        CsvError::Row {
            file: self.ctx.file.clone(),
            row: self.row,
            problem: problem.into(),
        }
    }
}

/// Powers of ten that are exact doubles.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The common case of a CSV number, `[-+]digits[.digits]` followed by a comma or the end,
/// with at most 2^53 as its digits read as an integer: then `digits / 10^fraction` is one
/// correctly rounded division of two exact doubles, the same value a full parser gives, at a
/// fraction of the cost. `None` for anything else (the caller falls back to the full parser).
#[inline]
fn parse_plain_decimal(s: &[u8]) -> Option<(f64, usize)> {
    let (negative, mut i) = match s.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let mut mantissa: u64 = 0;
    let mut digits = read_digits(s, &mut i, &mut mantissa);
    let mut fraction = 0;
    if s.get(i) == Some(&b'.') {
        i += 1;
        fraction = read_digits(s, &mut i, &mut mantissa);
        digits += fraction;
    }
    let ends = i == s.len() || s[i] == b',';
    if digits == 0 || digits > 19 || fraction >= POW10.len() || mantissa > 1 << 53 || !ends {
        return None;
    }
    let v = mantissa as f64 / POW10[fraction];
    Some((if negative { -v } else { v }, i))
}

/// Appends the run of decimal digits at `s[*i..]` to `mantissa` (wrapping: the caller rejects
/// more than 19 digits) and returns how many there were. (An eight-bytes-at-a-time SWAR
/// version measured slower on the short numbers of typical files.)
#[inline]
fn read_digits(s: &[u8], i: &mut usize, mantissa: &mut u64) -> usize {
    let start = *i;
    while let Some(d) = s.get(*i).map(|b| b.wrapping_sub(b'0')).filter(|d| *d < 10) {
        *mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(d));
        *i += 1;
    }
    *i - start
}

/// Output text of one chunk.
#[derive(Default)]
pub struct RowOutput {
    pub(crate) buf: Vec<u8>,
}

impl RowOutput {
    /// Writes `line` unchanged followed by the fields `append` adds, and a line end.
    pub fn row(&mut self, line: &Line<'_>, append: impl FnOnce(&mut Appender<'_>)) {
        self.buf.extend_from_slice(line.text);
        append(&mut Appender { buf: &mut self.buf });
        self.buf.push(b'\n');
    }
}

/// Appends fields to an output row; each call writes a comma and one field.
pub struct Appender<'a> {
    buf: &'a mut Vec<u8>,
}

impl Appender<'_> {
    /// Shortest text that reads back as exactly `v`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.buf.push(b',');
        self.buf
            .extend_from_slice(ryu::Buffer::new().format(v).as_bytes());
        self
    }

    pub fn int<I: itoa::Integer>(&mut self, v: I) -> &mut Self {
        self.buf.push(b',');
        self.buf
            .extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
        self
    }

    /// A text field, quoted when it holds a comma, quote or line break.
    pub fn text(&mut self, s: &str) -> &mut Self {
        self.buf.push(b',');
        if s.bytes().any(|b| matches!(b, b',' | b'"' | b'\n' | b'\r')) {
            self.buf.push(b'"');
            self.buf
                .extend_from_slice(s.replace('"', "\"\"").as_bytes());
            self.buf.push(b'"');
        } else {
            self.buf.extend_from_slice(s.as_bytes());
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::header::Header;

    fn parse(header: &str, line: &str, cols: &[&str]) -> Result<Vec<f64>, String> {
        let h = Header::parse("t.csv", header.as_bytes()).unwrap();
        let c = h.columns(cols).unwrap();
        let ctx = Arc::new(Context {
            file: "t.csv".into(),
            names: h.names().to_vec(),
        });
        let text = format!("{line}\n");
        let chunk = Chunk {
            ctx: &ctx,
            text: text.as_bytes(),
            first_row: 7,
        };
        let l = chunk.lines().next().unwrap();
        let mut out = vec![0.0; cols.len()];
        l.numbers(&c, &mut out).map_err(|e| e.to_string())?;
        Ok(out)
    }

    #[test]
    fn parses_needed_columns_in_caller_order() {
        assert_eq!(
            parse("a,b,c,d", "1,2.5,\"3\",x", &["c", "a", "b"]),
            Ok(vec![3.0, 1.0, 2.5])
        );
        assert_eq!(
            parse("a,b", " 1 ,-2e-3", &["a", "b"]),
            Ok(vec![1.0, -0.002])
        );
        // Fields beyond the needed ones are passed through, whatever they hold.
        assert_eq!(parse("a,b", "1,\"x,y\",,", &["a"]), Ok(vec![1.0]));
    }

    #[test]
    fn errors_name_row_column_and_text() {
        assert_eq!(
            parse("a,b", "1,abc", &["a", "b"]),
            Err("t.csv, row 7, column \"b\": \"abc\" is not a number".into())
        );
        assert_eq!(
            parse("a,b", "1,1.5x", &["a", "b"]),
            Err("t.csv, row 7, column \"b\": \"1.5x\" is not a number".into())
        );
        assert_eq!(
            parse("a,b", "NaN,1", &["a", "b"]),
            Err("t.csv, row 7, column \"a\": \"NaN\" is not a finite number".into())
        );
        assert_eq!(
            parse("a,b", "1,-inf", &["a", "b"]),
            Err("t.csv, row 7, column \"b\": \"-inf\" is not a finite number".into())
        );
        assert_eq!(
            parse("a,b", "1,", &["a", "b"]),
            Err("t.csv, row 7, column \"b\": empty cell, expected a number".into())
        );
        assert_eq!(
            parse("a,b,c", "1", &["c", "b"]),
            Err(
                "t.csv, row 7, column \"b\": the row ends after 1 fields, but this column is field 2"
                    .into()
            )
        );
        assert!(parse("a,b", "\"1,2", &["b"])
            .unwrap_err()
            .contains("not closed"));
    }

    #[test]
    fn plain_decimals_parse_exactly_like_the_full_parser() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut texts: Vec<String> = ["0", "-0", "+1.5", ".5", "5.", "007.250", "9007199254740992"]
            .map(String::from)
            .into();
        for _ in 0..200_000 {
            let v: f64 = rng.gen_range(-10.0..10.0) * 10f64.powi(rng.gen_range(-3..4));
            let decimals = rng.gen_range(0..18);
            texts.push(format!("{v:.decimals$}"));
            texts.push(format!("{v}"));
            // Followed by more fields, so that the eight-byte path runs to the number's end.
            let t = format!("{v:.decimals$}");
            let line = format!("{t},1.25,-3");
            let (got, n) = parse_plain_decimal(line.as_bytes()).unwrap_or((f64::NAN, 0));
            if n > 0 {
                assert_eq!(
                    got.to_bits(),
                    fast_float2::parse::<f64, _>(&t).unwrap().to_bits(),
                    "{line}"
                );
                assert_eq!(n, t.len());
            }
        }
        for t in &texts {
            let full: f64 = fast_float2::parse(t).unwrap();
            match parse_plain_decimal(t.as_bytes()) {
                Some((v, n)) => {
                    assert_eq!(v.to_bits(), full.to_bits(), "{t}");
                    assert_eq!(n, t.len());
                }
                None => assert!(
                    t.bytes().filter(u8::is_ascii_digit).count() > 15,
                    "{t} should take the fast path"
                ),
            }
        }
        for t in [
            "",
            "-",
            ".",
            "1e5",
            "1.5x",
            "nan",
            "12345678901234567890",
            "1.5 ",
        ] {
            assert_eq!(parse_plain_decimal(t.as_bytes()), None, "{t}");
        }
        assert_eq!(parse_plain_decimal(b"2.5,x"), Some((2.5, 3)));
        assert_eq!(
            parse_plain_decimal(b"12345678.87654321,9"),
            Some((12345678.87654321, 17))
        );
        assert_eq!(
            parse_plain_decimal(b"-0.000001,-0.100000,1"),
            Some((-1e-6, 9))
        );
    }

    #[test]
    fn blank_lines_are_skipped_but_counted() {
        let ctx = Arc::new(Context {
            file: "t".into(),
            names: vec![],
        });
        let chunk = Chunk {
            ctx: &ctx,
            text: b"a\r\n\n  \nb",
            first_row: 2,
        };
        let rows: Vec<_> = chunk
            .lines()
            .map(|l| (l.row(), l.text().to_vec()))
            .collect();
        assert_eq!(rows, [(2, b"a".to_vec()), (5, b"b".to_vec())]);
    }

    #[test]
    fn appender_writes_fields() {
        let ctx = Arc::new(Context {
            file: "t".into(),
            names: vec![],
        });
        let chunk = Chunk {
            ctx: &ctx,
            text: b"x,y\n",
            first_row: 2,
        };
        let mut out = RowOutput::default();
        for l in chunk.lines() {
            out.row(&l, |a| {
                a.f64(0.1).int(7u8).text("a,\"b\"");
            });
        }
        assert_eq!(out.buf, b"x,y,0.1,7,\"a,\"\"b\"\"\"\n");
    }
}
