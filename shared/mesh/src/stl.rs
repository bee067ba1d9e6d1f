//! Binary STL: an 80-byte header, a u32 triangle count, then per triangle 12 f32 (normal and
//! three vertices) and a u16 attribute. Vertices are shared by exact bit equality, so that the
//! mesh keeps its topology.

use nalgebra::Point3;
use std::collections::HashMap;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StlError {
    #[error("{what}: {len} bytes is too short for a binary STL header (84 bytes)")]
    TooShort { what: String, len: usize },
    #[error("{what}: the header announces {triangles} triangles ({expected} bytes), the file has {len} bytes")]
    WrongLength {
        what: String,
        triangles: usize,
        expected: usize,
        len: usize,
    },
    #[error("{what}: triangle {triangle} has a coordinate that is not a finite number")]
    NotFinite { what: String, triangle: usize },
}

/// An indexed triangle mesh in f32, as stored in the STL.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    pub fn points(&self) -> Vec<Point3<f64>> {
        self.vertices
            .iter()
            .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64))
            .collect()
    }
}

/// Parses a binary STL; `what` names the source in errors.
pub fn parse_binary(what: &str, bytes: &[u8]) -> Result<Mesh, StlError> {
    if bytes.len() < 84 {
        return Err(StlError::TooShort {
            what: what.into(),
            len: bytes.len(),
        });
    }
    let triangles = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    let expected = 84 + triangles * 50;
    if bytes.len() != expected {
        return Err(StlError::WrongLength {
            what: what.into(),
            triangles,
            expected,
            len: bytes.len(),
        });
    }
    let mut mesh = Mesh::default();
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    for t in 0..triangles {
        let record = &bytes[84 + t * 50..84 + (t + 1) * 50];
        let f = |k: usize| f32::from_le_bytes(record[k * 4..k * 4 + 4].try_into().unwrap());
        let mut tri = [0u32; 3];
        for (v, slot) in tri.iter_mut().enumerate() {
            let p = [f(3 + 3 * v), f(4 + 3 * v), f(5 + 3 * v)];
            if p.iter().any(|c| !c.is_finite()) {
                return Err(StlError::NotFinite {
                    what: what.into(),
                    triangle: t,
                });
            }
            let key = p.map(f32::to_bits);
            *slot = *index.entry(key).or_insert_with(|| {
                mesh.vertices.push(p);
                (mesh.vertices.len() - 1) as u32
            });
        }
        mesh.triangles.push(tri);
    }
    Ok(mesh)
}

/// Volume enclosed by a closed, consistently oriented triangle mesh (divergence theorem).
pub fn enclosed_volume(points: &[Point3<f64>], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum::<f64>()
        .abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stl(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b.extend((tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend([0u8; 12]);
            for v in t {
                for c in v {
                    b.extend(c.to_le_bytes());
                }
            }
            b.extend([0u8; 2]);
        }
        b
    }

    #[test]
    fn shares_vertices_and_measures_a_tetrahedron() {
        let o = [0.0, 0.0, 0.0];
        let (x, y, z) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        let bytes = stl(&[[o, y, x], [o, x, z], [o, z, y], [x, y, z]]);
        let mesh = parse_binary("tet", &bytes).unwrap();
        assert_eq!(mesh.vertices.len(), 4);
        assert_eq!(mesh.triangles.len(), 4);
        let v = enclosed_volume(&mesh.points(), &mesh.triangles);
        assert!((v - 1.0 / 6.0).abs() < 1e-12, "{v}");
    }

    #[test]
    fn rejects_truncated_files_with_their_name() {
        let mut bytes = stl(&[[[0.0; 3]; 3]]);
        bytes.pop();
        let err = parse_binary("arm.stl", &bytes).unwrap_err().to_string();
        assert!(
            err.contains("arm.stl") && err.contains("133 bytes"),
            "{err}"
        );
        assert!(parse_binary("x", &[0u8; 10]).is_err());
    }
}
