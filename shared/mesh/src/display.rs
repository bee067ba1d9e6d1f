//! Shapes for drawing the arms (the operator page, the Foxglove scenes), never for clearance:
//! per convex part a small convex polytope inside its hull, the convex hull of the hull's support
//! points in `n` directions spread over the sphere. Its vertices are hull vertices, so it lies
//! inside the hull (the clearance's shape) and its size is set by `n`, not by the mesh.

use crate::frames::dh_frames;
use crate::hull::Hull;
use crate::model::{ArmShapes, Bracelet, PartShape};
use clearance_kinematics::JOINTS;
use nalgebra::{Isometry3, Point3, Vector3};

/// One convex part of a body, simplified for drawing, in its DH body frame.
#[derive(Clone, Debug)]
pub struct DisplayPart {
    /// 0 = base .. 7 = bracelet (also the DH frame it is rigid in).
    pub body: u8,
    pub vertices: Vec<Point3<f64>>,
    /// Counter-clockwise seen from outside, indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// The largest distance of a vertex of the part's hull outside this polytope (metres): how
    /// much smaller than the clearance's shape the drawing is at worst.
    pub shortfall: f64,
}

/// `n` directions spread evenly over the unit sphere (a Fibonacci sphere).
pub fn sphere_directions(n: usize) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let r = (1.0 - z * z).sqrt();
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

impl DisplayPart {
    /// The vertices rounded to the millimetre (what the scenes send: the drawing needs no more,
    /// and the text of a JSON scene is shorter).
    pub fn vertices_mm(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        let mm = |v: f64| (v * 1000.0).round() / 1000.0;
        self.vertices
            .iter()
            .map(move |v| [mm(v.x), mm(v.y), mm(v.z)])
    }

    /// The triangles' vertex indices, three a triangle.
    pub fn indices(&self) -> impl Iterator<Item = u32> + '_ {
        self.triangles.iter().flatten().copied()
    }

    fn of(body: u8, hull: &Hull, directions: &[Vector3<f64>]) -> Option<DisplayPart> {
        let mut ids: Vec<u32> = directions.iter().map(|d| hull.support(d)).collect();
        ids.sort_unstable();
        ids.dedup();
        let points: Vec<Point3<f64>> = ids.iter().map(|&i| hull.points()[i as usize]).collect();
        let simple = Hull::new("display part", &points).ok()?;
        let vertices = simple.points().to_vec();
        let triangles = simple.triangles().to_vec();
        let shortfall = hull
            .points()
            .iter()
            .map(|p| outside(&vertices, &triangles, p))
            .fold(0.0, f64::max);
        Some(DisplayPart {
            body,
            vertices,
            triangles,
            shortfall,
        })
    }
}

/// How far `p` lies outside the convex polytope (0 inside): the largest distance beyond the
/// planes of its faces (a lower bound of the Euclidean distance, exact across a face).
fn outside(vertices: &[Point3<f64>], triangles: &[[u32; 3]], p: &Point3<f64>) -> f64 {
    triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let n = (b - a).cross(&(c - a)).try_normalize(1e-15)?;
            Some((p - a).dot(&n))
        })
        .fold(0.0, f64::max)
}

/// The drawing of one arm: its hull parts (not the instrument, a capsule) simplified with `n`
/// support directions.
#[derive(Clone, Debug)]
pub struct ArmDisplay {
    pub parts: Vec<DisplayPart>,
}

impl ArmDisplay {
    pub fn new(bracelet: Bracelet, n: usize) -> ArmDisplay {
        let directions = sphere_directions(n);
        let shapes = ArmShapes::new(bracelet, None);
        let parts = shapes
            .bodies
            .iter()
            .flat_map(|b| b.parts.iter().map(move |p| (b.body, p)))
            .filter_map(|(body, p)| match p.shape {
                PartShape::Hull(h) => DisplayPart::of(body, h, &directions),
                PartShape::Tool(_) => None,
            })
            .collect();
        ArmDisplay { parts }
    }

    /// Every part with its pose (body frame in the frame of `base`) at joint angles `q`.
    pub fn posed<'a>(
        &'a self,
        q: &[f64; JOINTS],
        base: &Isometry3<f64>,
    ) -> impl Iterator<Item = (&'a DisplayPart, Isometry3<f64>)> + 'a {
        let frames = dh_frames(q, base);
        self.parts.iter().map(move |p| (p, frames[p.body as usize]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_parts_lie_inside_their_hulls_and_shrink_with_more_directions() {
        for bracelet in [Bracelet::Vision, Bracelet::NoVision] {
            let coarse = ArmDisplay::new(bracelet, 24);
            let fine = ArmDisplay::new(bracelet, 96);
            let expected = if bracelet == Bracelet::Vision { 13 } else { 12 };
            assert_eq!(coarse.parts.len(), expected);
            assert_eq!(fine.parts.len(), expected);
            let shapes = ArmShapes::new(bracelet, None);
            let hulls: Vec<&Hull> = shapes
                .bodies
                .iter()
                .flat_map(|b| &b.parts)
                .filter_map(|p| match p.shape {
                    PartShape::Hull(h) => Some(h),
                    PartShape::Tool(_) => None,
                })
                .collect();
            for ((c, f), h) in coarse.parts.iter().zip(&fine.parts).zip(hulls) {
                assert!(c.vertices.len() <= 24 && c.vertices.len() >= 8, "{c:?}");
                // Every display vertex is a hull vertex: inside the hull.
                for v in c.vertices.iter().chain(&f.vertices) {
                    assert!(h.points().contains(v));
                }
                // Every triangle faces outwards (the centroid is behind it).
                let centroid = Point3::from(
                    c.vertices.iter().map(|v| v.coords).sum::<Vector3<f64>>()
                        / c.vertices.len() as f64,
                );
                for t in &c.triangles {
                    let [a, b, d] = t.map(|i| c.vertices[i as usize]);
                    assert!((b - a).cross(&(d - a)).dot(&(centroid - a)) < 0.0);
                }
                // More directions, a closer drawing (not strictly: the direction sets differ).
                assert!(f.shortfall <= c.shortfall + 0.005, "body {}", c.body);
                assert!(c.shortfall < 0.03, "body {}: {} m", c.body, c.shortfall);
            }
        }
    }

    #[test]
    fn display_sizes() {
        // The figures of docs/view.md: per part vertices, triangles and shortfall.
        for n in [24, 32, 48] {
            let arm = ArmDisplay::new(Bracelet::Vision, n);
            let v: usize = arm.parts.iter().map(|p| p.vertices.len()).sum();
            let t: usize = arm.parts.iter().map(|p| p.triangles.len()).sum();
            let worst = arm.parts.iter().map(|p| p.shortfall).fold(0.0, f64::max);
            let mean = arm.parts.iter().map(|p| p.shortfall).sum::<f64>() / arm.parts.len() as f64;
            println!(
                "{n} directions: {} parts, {v} vertices, {t} triangles an arm; shortfall mean {:.1} mm, max {:.1} mm",
                arm.parts.len(),
                mean * 1e3,
                worst * 1e3
            );
        }
    }

    #[test]
    fn posed_parts_follow_the_dh_frames() {
        let arm = ArmDisplay::new(Bracelet::Vision, 24);
        let q = [0.1, -0.4, 0.7, 1.2, -0.3, 0.9, 2.0];
        let base = Isometry3::translation(1.0, 0.2, 0.0);
        let frames = dh_frames(&q, &base);
        for (p, pose) in arm.posed(&q, &base) {
            assert_eq!(pose, frames[p.body as usize]);
        }
    }
}
