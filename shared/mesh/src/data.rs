//! The derived shape data: a small little-endian binary format written by `clearance-mesh-derive`
//! and embedded in the library. Hull records hold f64 vertices in a DH body frame; mesh records
//! (the test fixture) hold the STL's f32 vertices and triangles in the URDF link frame.
//!
//! Layout: 8-byte magic, u32 record count, then per record a u8 name length, the name (UTF-8),
//! u32 vertex count, the vertices, and for meshes a u32 triangle count and u32 indices.

use nalgebra::Point3;
use thiserror::Error;

const HULL_MAGIC: &[u8; 8] = b"CLRHULL1";
const MESH_MAGIC: &[u8; 8] = b"CLRMESH1";

#[derive(Debug, Error, PartialEq)]
pub enum DataError {
    #[error("shape data: {0}")]
    Malformed(String),
}

/// A named convex part: its vertices.
#[derive(Clone, Debug, PartialEq)]
pub struct HullRecord {
    pub name: String,
    pub points: Vec<Point3<f64>>,
}

/// A named triangle mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshRecord {
    pub name: String,
    pub mesh: crate::stl::Mesh,
}

pub fn encode_hulls(records: &[HullRecord]) -> Vec<u8> {
    let mut out = HULL_MAGIC.to_vec();
    out.extend((records.len() as u32).to_le_bytes());
    for r in records {
        put_name(&mut out, &r.name);
        out.extend((r.points.len() as u32).to_le_bytes());
        for p in &r.points {
            for c in [p.x, p.y, p.z] {
                out.extend(c.to_le_bytes());
            }
        }
    }
    out
}

pub fn decode_hulls(bytes: &[u8]) -> Result<Vec<HullRecord>, DataError> {
    let mut r = Reader::new(bytes, HULL_MAGIC)?;
    let count = r.u32()?;
    (0..count)
        .map(|_| {
            let name = r.name()?;
            let n = r.u32()?;
            let points = (0..n)
                .map(|_| Ok(Point3::new(r.f64()?, r.f64()?, r.f64()?)))
                .collect::<Result<_, DataError>>()?;
            Ok(HullRecord { name, points })
        })
        .collect()
}

pub fn encode_meshes(records: &[MeshRecord]) -> Vec<u8> {
    let mut out = MESH_MAGIC.to_vec();
    out.extend((records.len() as u32).to_le_bytes());
    for r in records {
        put_name(&mut out, &r.name);
        out.extend((r.mesh.vertices.len() as u32).to_le_bytes());
        for v in &r.mesh.vertices {
            for c in v {
                out.extend(c.to_le_bytes());
            }
        }
        out.extend((r.mesh.triangles.len() as u32).to_le_bytes());
        for t in &r.mesh.triangles {
            for i in t {
                out.extend(i.to_le_bytes());
            }
        }
    }
    out
}

pub fn decode_meshes(bytes: &[u8]) -> Result<Vec<MeshRecord>, DataError> {
    let mut r = Reader::new(bytes, MESH_MAGIC)?;
    let count = r.u32()?;
    (0..count)
        .map(|_| {
            let name = r.name()?;
            let n = r.u32()?;
            let vertices = (0..n)
                .map(|_| Ok([r.f32()?, r.f32()?, r.f32()?]))
                .collect::<Result<Vec<_>, DataError>>()?;
            let t = r.u32()?;
            let triangles = (0..t)
                .map(|_| {
                    let tri = [r.u32()?, r.u32()?, r.u32()?];
                    if tri.iter().any(|&i| i >= n) {
                        return Err(DataError::Malformed(format!(
                            "{name}: triangle index out of range"
                        )));
                    }
                    Ok(tri)
                })
                .collect::<Result<Vec<_>, DataError>>()?;
            Ok(MeshRecord {
                name,
                mesh: crate::stl::Mesh {
                    vertices,
                    triangles,
                },
            })
        })
        .collect()
}

fn put_name(out: &mut Vec<u8>, name: &str) {
    assert!(name.len() < 256, "record names are short");
    out.push(name.len() as u8);
    out.extend(name.as_bytes());
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], magic: &[u8; 8]) -> Result<Self, DataError> {
        if bytes.len() < 8 || &bytes[..8] != magic {
            return Err(DataError::Malformed(format!(
                "expected the magic {:?}",
                String::from_utf8_lossy(magic)
            )));
        }
        Ok(Reader { bytes, at: 8 })
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DataError> {
        let end = self.at + n;
        let s = self
            .bytes
            .get(self.at..end)
            .ok_or_else(|| DataError::Malformed(format!("truncated at byte {}", self.at)))?;
        self.at = end;
        Ok(s)
    }

    fn u32(&mut self) -> Result<u32, DataError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn f32(&mut self) -> Result<f32, DataError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    fn f64(&mut self) -> Result<f64, DataError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    fn name(&mut self) -> Result<String, DataError> {
        let n = self.take(1)?[0] as usize;
        String::from_utf8(self.take(n)?.to_vec())
            .map_err(|_| DataError::Malformed("a record name is not UTF-8".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hulls_round_trip_and_truncation_is_an_error() {
        let records = vec![HullRecord {
            name: "shoulder".into(),
            points: vec![Point3::new(0.1, -0.2, 0.3), Point3::new(1e-9, 2.0, -3.5)],
        }];
        let bytes = encode_hulls(&records);
        assert_eq!(decode_hulls(&bytes).unwrap(), records);
        assert!(decode_hulls(&bytes[..bytes.len() - 1]).is_err());
        assert!(decode_hulls(b"CLRMESH1\0\0\0\0").is_err());
    }
}
