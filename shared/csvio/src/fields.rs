//! Splitting one line into fields (RFC 4180 quoting; a quoted field must close on its line).

use std::borrow::Cow;

/// One field found at a position of a line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Field {
    /// The field's text without its quotes (escaped `""` still doubled).
    pub start: usize,
    pub end: usize,
    /// Where the next field starts, or `None` when this was the last field of the line.
    pub next: Option<usize>,
}

/// Scans the field starting at `pos` (which may equal `line.len()`: an empty last field).
pub(crate) fn scan_field(line: &[u8], pos: usize) -> Result<Field, String> {
    if line.get(pos) == Some(&b'"') {
        let mut i = pos + 1;
        loop {
            match memchr::memchr(b'"', &line[i..]) {
                None => {
                    return Err("quoted field is not closed on its line (quoted fields \
                                spanning lines are not supported)"
                        .to_string())
                }
                Some(q) if line.get(i + q + 1) == Some(&b'"') => i += q + 2, // escaped ""
                Some(q) => {
                    let close = i + q;
                    return match line.get(close + 1) {
                        None => Ok(Field {
                            start: pos + 1,
                            end: close,
                            next: None,
                        }),
                        Some(b',') => Ok(Field {
                            start: pos + 1,
                            end: close,
                            next: Some(close + 2),
                        }),
                        Some(_) => Err("text after the closing quote of a quoted field".into()),
                    };
                }
            }
        }
    }
    Ok(match memchr::memchr(b',', &line[pos..]) {
        Some(c) => Field {
            start: pos,
            end: pos + c,
            next: Some(pos + c + 1),
        },
        None => Field {
            start: pos,
            end: line.len(),
            next: None,
        },
    })
}

/// Raw field texts of a line (quotes removed, `""` still doubled: see [`unquote`]).
pub(crate) fn split_fields(line: &[u8]) -> impl Iterator<Item = Result<&[u8], String>> {
    let mut pos = Some(0);
    std::iter::from_fn(move || {
        let p = pos?;
        match scan_field(line, p) {
            Ok(f) => {
                pos = f.next;
                Some(Ok(&line[f.start..f.end]))
            }
            Err(e) => {
                pos = None;
                Some(Err(e))
            }
        }
    })
}

/// Collapses the escaped quotes of a quoted field's text.
pub(crate) fn unquote(text: &[u8]) -> Cow<'_, [u8]> {
    if memchr::memmem::find(text, b"\"\"").is_none() {
        return Cow::Borrowed(text);
    }
    let mut out = Vec::with_capacity(text.len());
    let mut i = 0;
    while i < text.len() {
        out.push(text[i]);
        i += if text[i] == b'"' { 2 } else { 1 };
    }
    Cow::Owned(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(line: &str) -> Vec<String> {
        split_fields(line.as_bytes())
            .map(|f| String::from_utf8(unquote(f.unwrap()).into_owned()).unwrap())
            .collect()
    }

    #[test]
    fn splits_plain_and_quoted_fields() {
        assert_eq!(fields("a,b,,c"), ["a", "b", "", "c"]);
        assert_eq!(
            fields("\"x, y\",\"say \"\"hi\"\"\",3"),
            ["x, y", "say \"hi\"", "3"]
        );
        assert_eq!(fields("1,"), ["1", ""]);
        assert_eq!(fields(""), [""]);
        assert_eq!(fields("\"\""), [""]);
    }

    #[test]
    fn rejects_unclosed_and_trailing_text() {
        let e: Vec<_> = split_fields(b"1,\"open").collect();
        assert!(e[1].as_ref().unwrap_err().contains("not closed"));
        let e: Vec<_> = split_fields(b"\"a\"b,1").collect();
        assert!(e[0]
            .as_ref()
            .unwrap_err()
            .contains("after the closing quote"));
    }
}
