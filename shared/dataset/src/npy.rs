//! A minimal writer of NumPy .npy files (format 1.0, C order, little endian).

use std::io::{self, Write};

/// Element types written by this crate.
pub trait Element: Copy {
    const DESCR: &'static str;
    fn write_le(values: &[Self], out: &mut impl Write) -> io::Result<()>;
}

macro_rules! element {
    ($t:ty, $d:expr) => {
        impl Element for $t {
            const DESCR: &'static str = $d;
            fn write_le(values: &[Self], out: &mut impl Write) -> io::Result<()> {
                let mut buf = Vec::with_capacity(values.len().min(1 << 16) * size_of::<$t>());
                for chunk in values.chunks(1 << 16) {
                    buf.clear();
                    for v in chunk {
                        buf.extend_from_slice(&v.to_le_bytes());
                    }
                    out.write_all(&buf)?;
                }
                Ok(())
            }
        }
    };
}
element!(f64, "<f8");
element!(f32, "<f4");
element!(u8, "|u1");

/// Writes `values` with the given shape (its product must be `values.len()`).
pub fn write<T: Element>(out: &mut impl Write, shape: &[usize], values: &[T]) -> io::Result<()> {
    assert_eq!(
        shape.iter().product::<usize>(),
        values.len(),
        "shape and length agree"
    );
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
        T::DESCR
    );
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    out.write_all(b"\x93NUMPY\x01\x00")?;
    out.write_all(&(header.len() as u16).to_le_bytes())?;
    out.write_all(header.as_bytes())?;
    T::write_le(values, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_data_follows() {
        let mut out = Vec::new();
        write(&mut out, &[2, 3], &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(&out[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([out[8], out[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&out[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(header.ends_with('\n'));
        assert_eq!(out.len(), 10 + len + 24);
        assert_eq!(&out[10 + len + 4..10 + len + 8], &2.0f32.to_le_bytes());
        let mut out = Vec::new();
        write(&mut out, &[1], &[7u8]).unwrap();
        let len = u16::from_le_bytes([out[8], out[9]]) as usize;
        let header = std::str::from_utf8(&out[10..10 + len]).unwrap();
        assert!(header.contains("'descr': '|u1'") && header.contains("'shape': (1,)"));
        assert_eq!(out[10 + len..], [7]);
    }
}

/// Reads a little-endian float64 .npy file (C order): its shape and values.
pub fn read_f64(path: &std::path::Path) -> Result<(Vec<usize>, Vec<f64>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let bad = |why: &str| {
        format!(
            "{}: not a float64 .npy file this reader accepts ({why})",
            path.display()
        )
    };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("no .npy magic"));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Err(bad("unknown version")),
    };
    let header = bytes
        .get(start..start + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("truncated header"))?;
    if !header.contains("'descr': '<f8'") {
        return Err(bad("dtype is not <f8"));
    }
    if header.contains("'fortran_order': True") {
        return Err(bad("Fortran order"));
    }
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("shape is not integers")))
        .collect::<Result<_, _>>()?;
    let data = &bytes[start + header_len..];
    let count: usize = shape.iter().product();
    if data.len() != count * 8 {
        return Err(bad(&format!(
            "{} data bytes for shape {shape:?}",
            data.len()
        )));
    }
    let values = data
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    Ok((shape, values))
}

#[cfg(test)]
mod read_tests {
    use super::*;

    #[test]
    fn round_trip_and_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let mut out = Vec::new();
        write(&mut out, &[2, 2], &[1.0f64, -2.0, 3.5, 4.0]).unwrap();
        std::fs::write(&path, &out).unwrap();
        assert_eq!(
            read_f64(&path).unwrap(),
            (vec![2, 2], vec![1.0, -2.0, 3.5, 4.0])
        );
        let mut out = Vec::new();
        write(&mut out, &[2], &[1.0f32, 2.0]).unwrap();
        std::fs::write(&path, &out).unwrap();
        assert!(read_f64(&path).unwrap_err().contains("dtype"));
        std::fs::write(&path, b"hello").unwrap();
        assert!(read_f64(&path).unwrap_err().contains("magic"));
    }
}
