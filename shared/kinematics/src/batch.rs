//! Batch evaluation laid out for SIMD: configurations are gathered `BATCH_LANES` at a time into
//! lanes and the same generic kernels as the scalar path run on all lanes at once.

use crate::gen3::JOINTS;
use crate::scene::Scene;
use clearance_geometry::chain::scan_pairs;
use clearance_geometry::{Lanes, Real, MAX_LINKS};

/// Configurations evaluated together (two AVX2 registers of f64).
pub const BATCH_LANES: usize = 8;

/// One configuration as read from the CSV schema.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ConfigRow {
    /// Robot 2's base in robot 1's frame: x, y, z (m) and yaw (rad).
    pub base: [f64; 4],
    pub q1: [f64; JOINTS],
    pub q2: [f64; JOINTS],
}

/// Distances of one configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DistanceRow {
    pub axis: f64,
    pub surface: f64,
    /// Closest links on the axis model, 1-based.
    pub link_r1: u8,
    pub link_r2: u8,
}

type V = Lanes<BATCH_LANES>;

/// Axis and surface distance of every row; `out` must be as long as `rows`.
pub fn distance_batch(scene: &Scene, rows: &[ConfigRow], out: &mut [DistanceRow]) {
    assert_eq!(rows.len(), out.len(), "one output row per input row");
    let mut chunks = rows.chunks_exact(BATCH_LANES);
    let mut outs = out.chunks_exact_mut(BATCH_LANES);
    for (rows, out) in (&mut chunks).zip(&mut outs) {
        evaluate_lanes(scene, rows.try_into().unwrap(), out.try_into().unwrap());
    }
    // Remainder: pad with copies of the last row.
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut padded = [rest[rest.len() - 1]; BATCH_LANES];
        padded[..rest.len()].copy_from_slice(rest);
        let mut tmp = [DistanceRow::default(); BATCH_LANES];
        evaluate_lanes(scene, &padded, &mut tmp);
        outs.into_remainder().copy_from_slice(&tmp[..rest.len()]);
    }
}

#[inline(never)]
fn evaluate_lanes(
    scene: &Scene,
    rows: &[ConfigRow; BATCH_LANES],
    out: &mut [DistanceRow; BATCH_LANES],
) {
    let lane = |f: &dyn Fn(&ConfigRow) -> f64| Lanes(std::array::from_fn(|l| f(&rows[l])));
    let q1: [V; JOINTS] = std::array::from_fn(|j| lane(&|r| r.q1[j]));
    let q2: [V; JOINTS] = std::array::from_fn(|j| lane(&|r| r.q2[j]));
    let (sy, cy) = lane(&|r| r.base[3]).sin_cos();
    let zero = V::splat(0.0);
    let one = V::splat(1.0);
    let identity = [[one, zero, zero], [zero, one, zero], [zero, zero, one]];
    let pos2 = [
        lane(&|r| r.base[0]),
        lane(&|r| r.base[1]),
        lane(&|r| r.base[2]),
    ];
    let axes2 = [[cy, sy, zero], [-sy, cy, zero], [zero, zero, one]];

    let (a, na) = scene.chain_points(0, &q1, [zero; 3], identity);
    let (b, nb) = scene.chain_points(1, &q2, pos2, axes2);
    let scan = scan_pairs(&a[..na], &b[..nb], &scene.radii[0].0, &scene.radii[1].0);
    let axis = scan.axis_sq.sqrt();
    for (l, row) in out.iter_mut().enumerate() {
        let pair = scan.axis_pair.0[l] as usize;
        *row = DistanceRow {
            axis: axis.0[l],
            surface: scan.surface.0[l],
            link_r1: (pair / MAX_LINKS + 1) as u8,
            link_r2: (pair % MAX_LINKS + 1) as u8,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::BasePose;
    use crate::scene::Tool;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn batch_equals_scalar_scene() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for scene in [
            Scene::default(),
            Scene {
                tools: [Some(Tool { length: 0.25 }), None],
                ..Scene::default()
            },
        ] {
            let rows: Vec<ConfigRow> = (0..203)
                .map(|_| ConfigRow {
                    base: [
                        rng.gen_range(0.4..1.2),
                        rng.gen_range(-0.4..0.4),
                        rng.gen_range(-0.05..0.05),
                        rng.gen_range(-3.2..3.2),
                    ],
                    q1: std::array::from_fn(|_| rng.gen_range(-3.2..3.2)),
                    q2: std::array::from_fn(|_| rng.gen_range(-3.2..3.2)),
                })
                .collect();
            let mut out = vec![DistanceRow::default(); rows.len()];
            distance_batch(&scene, &rows, &mut out);
            for (r, o) in rows.iter().zip(&out) {
                let base = BasePose::from_xyz_yaw(r.base[0], r.base[1], r.base[2], r.base[3]);
                let s = scene.evaluate(&r.q1, &r.q2, &base);
                let d = s.distance;
                assert!(
                    (d.axis.distance - o.axis).abs() < 1e-12,
                    "{} vs {}",
                    d.axis.distance,
                    o.axis
                );
                assert!((d.surface.distance - o.surface).abs() < 1e-12);
                // Adjacent links share a joint, so the closest pair can tie; the pair reported
                // by the batch must attain the minimum.
                let chain = |arm: usize| {
                    let mut pts = s.arms[arm].points.to_vec();
                    if let Some(t) = scene.tools[arm] {
                        pts.push(
                            pts[7]
                                + s.arms[arm].flange.rotation * nalgebra::Vector3::z() * t.length,
                        );
                    }
                    pts
                };
                let (pa, pb) = (chain(0), chain(1));
                let (i, j) = (o.link_r1 as usize, o.link_r2 as usize);
                let pair =
                    clearance_geometry::closest_points(&pa[i - 1], &pa[i], &pb[j - 1], &pb[j])
                        .distance;
                assert!(
                    (pair - o.axis).abs() < 1e-12,
                    "pair {i}-{j} at {pair}, minimum {}",
                    o.axis
                );
            }
        }
    }
}
