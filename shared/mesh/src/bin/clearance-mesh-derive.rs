//! Derives the embedded shape data from Kinova's Gen3 link meshes (binary STL, BSD-3):
//! per body the convex hull of its mesh, carried from the URDF link frame into the DH body frame,
//! and the meshes themselves as the brute-force test fixture.
//!
//!     cargo run --release -p clearance-mesh --bin clearance-mesh-derive -- MESH_DIR
//!
//! writes shared/mesh/data/gen3_hulls.bin and shared/mesh/tests/data/gen3_meshes.bin and prints
//! per mesh its size, the hull's vertex count and the hull's excess volume over the mesh.

use anyhow::{Context, Result};
use clearance_mesh::data::{encode_hulls, encode_meshes, HullRecord, MeshRecord};
use clearance_mesh::frames::urdf_to_dh;
use clearance_mesh::hull::Hull;
use clearance_mesh::model::MESH_BODIES;
use clearance_mesh::stl::{enclosed_volume, parse_binary};
use clearance_mesh::triangle::closest_on_triangle;
use nalgebra::Point3;
use std::path::{Path, PathBuf};

fn main() -> Result<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .context("usage: clearance-mesh-derive MESH_DIR (the Gen3 *_link.STL files)")?,
    );
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let to_dh = urdf_to_dh();
    let mut hulls = Vec::new();
    let mut meshes = Vec::new();
    println!("| mesh | body | triangles | vertices | convex parts | hull vertices | shell volume (cm^3) | one hull (cm^3) | parts (cm^3) | part surface off the mesh, p95 / max |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for &(name, body) in MESH_BODIES {
        let path = dir.join(format!("{name}.STL"));
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let mesh = parse_binary(&path.display().to_string(), &bytes)?;
        let urdf_points = mesh.points();
        let mesh_volume = enclosed_volume(&urdf_points, &mesh.triangles);
        let dh_points: Vec<_> = urdf_points.iter().map(|p| to_dh[body] * p).collect();
        let whole = Hull::new(name, &dh_points)?;
        let parts = best_split(
            name,
            &urdf_points,
            &dh_points,
            &mesh.triangles,
            whole.volume(),
        )?;
        let hull_volume: f64 = parts.iter().map(Hull::volume).sum();
        let mut worst = (0.0f64, 0.0f64);
        for part in &parts {
            let (p95, max) = hull_deviation(part, &dh_points, &mesh.triangles);
            worst = (worst.0.max(p95), worst.1.max(max));
        }
        println!(
            "| {name} | {body} | {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} / {:.1} mm |",
            mesh.triangles.len(),
            mesh.vertices.len(),
            parts.len(),
            parts
                .iter()
                .map(|h| h.points().len().to_string())
                .collect::<Vec<_>>()
                .join(" + "),
            mesh_volume * 1e6,
            whole.volume() * 1e6,
            hull_volume * 1e6,
            worst.0 * 1e3,
            worst.1 * 1e3
        );
        for (i, part) in parts.iter().enumerate() {
            hulls.push(HullRecord {
                name: format!("{name}/{i}"),
                points: part.points().to_vec(),
            });
        }
        meshes.push(MeshRecord {
            name: name.into(),
            mesh,
        });
    }
    let hull_path = crate_dir.join("data/gen3_hulls.bin");
    std::fs::write(&hull_path, encode_hulls(&hulls))?;
    let mesh_path = crate_dir.join("tests/data/gen3_meshes.bin");
    std::fs::write(&mesh_path, encode_meshes(&meshes))?;
    println!("wrote {} and {}", hull_path.display(), mesh_path.display());
    Ok(())
}

/// How far the hull's surface stands off the mesh: the distance from points spread over the
/// hull's faces (area-weighted, a fixed pseudo-random sequence) to the nearest mesh triangle,
/// 95th percentile and maximum. This is what the hull can take off a clearance.
fn hull_deviation(hull: &Hull, mesh: &[Point3<f64>], triangles: &[[u32; 3]]) -> (f64, f64) {
    const SAMPLES: usize = 1500;
    let faces = hull.triangles();
    let points = hull.points();
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| points[i as usize]);
        (b - a).cross(&(c - a)).norm() * 0.5
    };
    let total: f64 = faces.iter().map(area).sum();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut distances = Vec::with_capacity(SAMPLES);
    for _ in 0..SAMPLES {
        let mut pick = uniform() * total;
        let face = faces
            .iter()
            .find(|t| {
                pick -= area(t);
                pick <= 0.0
            })
            .unwrap_or(&faces[faces.len() - 1]);
        let [a, b, c] = face.map(|i| points[i as usize]);
        let (mut u, mut v) = (uniform(), uniform());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p = a + (b - a) * u + (c - a) * v;
        let d = triangles
            .iter()
            .map(|t| {
                let [x, y, z] = t.map(|i| mesh[i as usize]);
                (closest_on_triangle(&p, &x, &y, &z) - p).norm_squared()
            })
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        distances.push(d);
    }
    distances.sort_by(f64::total_cmp);
    (distances[SAMPLES * 95 / 100], distances[SAMPLES - 1])
}

/// Split a mesh in two convex parts along a URDF frame plane when that shrinks the hull volume
/// by at least `MIN_GAIN`: the plane giving the smallest total is searched over the three axes.
/// A triangle belongs to every side it has a vertex on, so the parts' hulls together enclose the
/// whole mesh.
fn best_split(
    name: &str,
    urdf: &[Point3<f64>],
    dh: &[Point3<f64>],
    triangles: &[[u32; 3]],
    whole: f64,
) -> Result<Vec<Hull>> {
    const MIN_GAIN: f64 = 0.15;
    const CUTS: usize = 24;
    let mut best: Option<(f64, Vec<Hull>)> = None;
    for axis in 0..3 {
        let (lo, hi) = urdf
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p[axis]), h.max(p[axis]))
            });
        for c in 1..CUTS {
            let cut = lo + (hi - lo) * c as f64 / CUTS as f64;
            let side = |below: bool| -> Vec<Point3<f64>> {
                let mut keep = vec![false; dh.len()];
                for t in triangles {
                    if t.iter().any(|&i| (urdf[i as usize][axis] < cut) == below) {
                        for &i in t {
                            keep[i as usize] = true;
                        }
                    }
                }
                dh.iter()
                    .zip(&keep)
                    .filter(|(_, &k)| k)
                    .map(|(p, _)| *p)
                    .collect()
            };
            let (a, b) = (side(true), side(false));
            let (Ok(a), Ok(b)) = (Hull::new(name, &a), Hull::new(name, &b)) else {
                continue;
            };
            let total = a.volume() + b.volume();
            if best.as_ref().is_none_or(|(v, _)| total < *v) {
                best = Some((total, vec![a, b]));
            }
        }
    }
    match best {
        Some((total, parts)) if total < (1.0 - MIN_GAIN) * whole => Ok(parts),
        _ => Ok(vec![Hull::new(name, dh)?]),
    }
}
