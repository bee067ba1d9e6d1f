//! A convex hull for parry's GJK/EPA whose support function climbs the hull's vertex graph from
//! the vertex of the previous query instead of scanning every vertex: on a convex polytope a
//! vertex with no better neighbour maximises a linear function, and successive GJK directions are
//! close, so a query costs a few dot products whatever the vertex count.

use nalgebra::{Point3, Vector3};
use parry3d_f64::shape::SupportMap;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum HullError {
    #[error("{what}: a convex hull needs at least 4 points that are not coplanar, got {points}")]
    Degenerate { what: String, points: usize },
}

/// A convex hull: its vertices and, for every vertex, the vertices it shares an edge with.
#[derive(Clone, Debug)]
pub struct Hull {
    points: Vec<Point3<f64>>,
    /// Neighbours of vertex `v`: `neighbours[offsets[v]..offsets[v + 1]]`.
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
    triangles: Vec<[u32; 3]>,
    /// Support vertex of the centre direction of every cube-map cell: where climbing starts.
    starts: Vec<u32>,
}

/// Cells per cube face edge of the start table.
const CELLS: usize = 8;

/// The cube-map cell of a direction: its major axis and sign, and the other two coordinates
/// divided by the major one, binned.
#[inline]
fn cell(dir: &Vector3<f64>) -> usize {
    let a = dir.abs();
    let (major, u, v) = if a.x >= a.y && a.x >= a.z {
        (0, dir.y, dir.z)
    } else if a.y >= a.z {
        (1, dir.z, dir.x)
    } else {
        (2, dir.x, dir.y)
    };
    let m = dir[major];
    if m == 0.0 {
        return 0;
    }
    let face = major * 2 + usize::from(m < 0.0);
    let bin = |c: f64| (((c / m.abs() + 1.0) * 0.5 * CELLS as f64) as usize).min(CELLS - 1);
    (face * CELLS + bin(u)) * CELLS + bin(v)
}

/// The centre direction of a cube-map cell.
fn cell_direction(index: usize) -> Vector3<f64> {
    let (face, rest) = (index / (CELLS * CELLS), index % (CELLS * CELLS));
    let centre = |b: usize| (b as f64 + 0.5) / CELLS as f64 * 2.0 - 1.0;
    let (u, v) = (centre(rest / CELLS), centre(rest % CELLS));
    let m = if face % 2 == 0 { 1.0 } else { -1.0 };
    match face / 2 {
        0 => Vector3::new(m, u, v),
        1 => Vector3::new(v, m, u),
        _ => Vector3::new(u, v, m),
    }
}

impl Hull {
    /// The convex hull of `points` (parry's quickhull).
    pub fn new(what: &str, points: &[Point3<f64>]) -> Result<Hull, HullError> {
        let degenerate = || HullError::Degenerate {
            what: what.into(),
            points: points.len(),
        };
        if points.len() < 4 || !spans_space(points) {
            return Err(degenerate());
        }
        let (vertices, triangles) =
            parry3d_f64::transformation::try_convex_hull(points).map_err(|_| degenerate())?;
        if vertices.len() < 4 || triangles.len() < 4 {
            return Err(degenerate());
        }
        let mut adjacency: Vec<Vec<u32>> = vec![Vec::new(); vertices.len()];
        for t in &triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                adjacency[a as usize].push(b);
                adjacency[b as usize].push(a);
            }
        }
        let mut offsets = vec![0u32];
        let mut neighbours = Vec::new();
        for mut list in adjacency {
            list.sort_unstable();
            list.dedup();
            neighbours.extend(list);
            offsets.push(neighbours.len() as u32);
        }
        let starts = (0..6 * CELLS * CELLS)
            .map(|i| {
                let dir = cell_direction(i);
                let mut best = 0;
                for (k, p) in vertices.iter().enumerate() {
                    if p.coords.dot(&dir) > vertices[best].coords.dot(&dir) {
                        best = k;
                    }
                }
                best as u32
            })
            .collect();
        Ok(Hull {
            points: vertices,
            offsets,
            neighbours,
            triangles,
            starts,
        })
    }

    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    pub fn volume(&self) -> f64 {
        crate::stl::enclosed_volume(&self.points, &self.triangles)
    }

    /// The vertex furthest along `dir`, climbing from the start table's vertex for it.
    #[inline]
    pub fn support(&self, dir: &Vector3<f64>) -> u32 {
        self.support_from(dir, self.starts[cell(dir)])
    }

    /// The vertex furthest along `dir`, climbing from vertex `start`.
    #[inline]
    pub fn support_from(&self, dir: &Vector3<f64>, start: u32) -> u32 {
        let mut best = start;
        let mut best_dot = self.points[best as usize].coords.dot(dir);
        loop {
            let mut improved = false;
            let range =
                self.offsets[best as usize] as usize..self.offsets[best as usize + 1] as usize;
            for &n in &self.neighbours[range] {
                let d = self.points[n as usize].coords.dot(dir);
                if d > best_dot {
                    best_dot = d;
                    best = n;
                    improved = true;
                }
            }
            if !improved {
                return best;
            }
        }
    }

    /// The hull as a parry support map.
    pub fn query(&self) -> HullQuery<'_> {
        HullQuery { hull: self }
    }
}

/// Whether the points span a solid: quickhull needs four that are not coplanar.
fn spans_space(points: &[Point3<f64>]) -> bool {
    let p0 = points[0];
    let far = |f: &dyn Fn(&Point3<f64>) -> f64| {
        points
            .iter()
            .copied()
            .max_by(|a, b| f(a).total_cmp(&f(b)))
            .expect("points")
    };
    let p1 = far(&|p| (p - p0).norm());
    let axis = p1 - p0;
    let p2 = far(&|p| (p - p0).cross(&axis).norm());
    let normal = axis.cross(&(p2 - p0));
    let scale = axis.norm();
    let height = far(&|p| (p - p0).dot(&normal).abs());
    normal.norm() > 1e-12 * scale * scale
        && (height - p0).dot(&normal).abs() > 1e-9 * scale * normal.norm()
}

/// [`Hull`] as a parry support map.
pub struct HullQuery<'a> {
    hull: &'a Hull,
}

impl SupportMap for HullQuery<'_> {
    #[inline]
    fn local_support_point(&self, dir: &Vector3<f64>) -> Point3<f64> {
        self.hull.points[self.hull.support(dir) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn climbing_support_equals_a_full_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // An elongated blob with many near-coplanar points, like a link's tube.
        let points: Vec<Point3<f64>> = (0..3000)
            .map(|_| {
                let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
                let r = 0.046 * rng.gen_range(0.9..1.0f64).sqrt();
                Point3::new(r * a.cos(), r * a.sin(), rng.gen_range(-0.2..0.2))
            })
            .collect();
        let hull = Hull::new("blob", &points).unwrap();
        let query = hull.query();
        for _ in 0..5000 {
            let dir = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let climbed = query.local_support_point(&dir).coords.dot(&dir);
            let scanned = points
                .iter()
                .map(|p| p.coords.dot(&dir))
                .fold(f64::NEG_INFINITY, f64::max);
            assert!((climbed - scanned).abs() < 1e-12, "{climbed} vs {scanned}");
        }
    }

    #[test]
    fn flat_input_is_an_error_naming_the_shape() {
        let flat: Vec<_> = (0..10)
            .map(|i| Point3::new(i as f64, (i * i) as f64, 0.0))
            .collect();
        let err = Hull::new("plate", &flat).unwrap_err().to_string();
        assert!(err.contains("plate"), "{err}");
    }
}
