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
