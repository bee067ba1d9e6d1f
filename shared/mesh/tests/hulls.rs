//! The embedded hulls: the climbing support function equals a full scan on every part.

use clearance_mesh::gen3_hulls;
use nalgebra::Vector3;
use parry3d_f64::shape::SupportMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn climbing_support_is_exact_on_every_embedded_hull() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for h in gen3_hulls() {
        let query = h.hull.query();
        let mut worst: f64 = 0.0;
        for _ in 0..20_000 {
            let dir = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let climbed = query.local_support_point(&dir).coords.dot(&dir);
            let scanned = h
                .hull
                .points()
                .iter()
                .map(|p| p.coords.dot(&dir))
                .fold(f64::NEG_INFINITY, f64::max);
            worst = worst.max(scanned - climbed);
        }
        assert!(worst < 1e-12, "{}: climbing falls {worst} short", h.mesh);
    }
}

#[test]
fn the_parts_of_every_mesh_enclose_all_its_vertices() {
    use clearance_mesh::data::decode_meshes;
    use clearance_mesh::frames::urdf_to_dh;
    let to_dh = urdf_to_dh();
    let meshes = decode_meshes(include_bytes!("data/gen3_meshes.bin")).unwrap();
    let mut report = Vec::new();
    for m in &meshes {
        let parts: Vec<_> = gen3_hulls().iter().filter(|h| h.mesh == m.name).collect();
        assert!(!parts.is_empty(), "{} has no hull", m.name);
        let body = parts[0].body;
        let mut worst = f64::NEG_INFINITY;
        for p in m.mesh.points() {
            let p = to_dh[body] * p;
            // How far outside each part (largest face-plane excess); inside one part is enough.
            let outside = parts
                .iter()
                .map(|h| {
                    let pts = h.hull.points();
                    h.hull
                        .triangles()
                        .iter()
                        .map(|t| {
                            let [a, b, c] = t.map(|i| pts[i as usize]);
                            let n = (b - a).cross(&(c - a));
                            let len = n.norm();
                            if len < 1e-15 {
                                f64::NEG_INFINITY
                            } else {
                                (p - a).dot(&n) / len
                            }
                        })
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(outside);
        }
        report.push(format!("{} {:.2} um", m.name, worst * 1e6));
        assert!(
            worst <= 1e-9,
            "{}: a vertex lies {worst} m outside its hull",
            m.name
        );
    }
    eprintln!("largest vertex excess over its hull: {}", report.join(", "));
}
