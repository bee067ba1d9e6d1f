//! Batch evaluation laid out for SIMD: configurations are gathered `BATCH_LANES` at a time into
//! lanes and the same generic kernels as the scalar path run on all lanes at once.

use crate::gen3::{JOINTS, POINTS};
use crate::scene::Scene;
use clearance_geometry::chain::{scan_axis, scan_pairs};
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

/// Axis-to-axis distance of one configuration, the paper's quantity alone.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisRow {
    pub axis: f64,
    /// Closest links, 1-based.
    pub link_r1: u8,
    pub link_r2: u8,
}

type V = Lanes<BATCH_LANES>;

/// Axis and surface distance of every row; `out` must be as long as `rows`.
pub fn distance_batch(scene: &Scene, rows: &[ConfigRow], out: &mut [DistanceRow]) {
    for_each_lane_group(rows, out, |rows, out| {
        let (a, na, b, nb) = chains(scene, rows);
        let scan = scan_pairs(&a[..na], &b[..nb], &scene.radii[0].0, &scene.radii[1].0);
        let axis = scan.axis_sq.sqrt();
        for (l, row) in out.iter_mut().enumerate() {
            let (link_r1, link_r2) = links(scan.axis_pair.0[l]);
            *row = DistanceRow {
                axis: axis.0[l],
                surface: scan.surface.0[l],
                link_r1,
                link_r2,
            };
        }
    });
}

/// Axis-to-axis distance only of every row (no capsule surface): the paper's model, faster.
pub fn axis_distance_batch(scene: &Scene, rows: &[ConfigRow], out: &mut [AxisRow]) {
    for_each_lane_group(rows, out, |rows, out| {
        let (a, na, b, nb) = chains(scene, rows);
        let (axis_sq, pair) = scan_axis(&a[..na], &b[..nb]);
        let axis = axis_sq.sqrt();
        for (l, row) in out.iter_mut().enumerate() {
            let (link_r1, link_r2) = links(pair.0[l]);
            *row = AxisRow {
                axis: axis.0[l],
                link_r1,
                link_r2,
            };
        }
    });
}

/// Runs `kernel` on groups of `BATCH_LANES` rows; the last group is padded with copies of its
/// last row and only the real rows are written back.
fn for_each_lane_group<O: Copy + Default>(
    rows: &[ConfigRow],
    out: &mut [O],
    kernel: impl Fn(&[ConfigRow; BATCH_LANES], &mut [O; BATCH_LANES]),
) {
    assert_eq!(rows.len(), out.len(), "one output row per input row");
    let mut chunks = rows.chunks_exact(BATCH_LANES);
    let mut outs = out.chunks_exact_mut(BATCH_LANES);
    for (rows, out) in (&mut chunks).zip(&mut outs) {
        kernel(rows.try_into().unwrap(), out.try_into().unwrap());
    }
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut padded = [rest[rest.len() - 1]; BATCH_LANES];
        padded[..rest.len()].copy_from_slice(rest);
        let mut tmp = [O::default(); BATCH_LANES];
        kernel(&padded, &mut tmp);
        outs.into_remainder().copy_from_slice(&tmp[..rest.len()]);
    }
}

type LaneChain = [[V; 3]; POINTS + 1];

/// Chain points of both arms for a group of rows, lane `l` holding row `l`.
#[inline(always)]
fn chains(scene: &Scene, rows: &[ConfigRow; BATCH_LANES]) -> (LaneChain, usize, LaneChain, usize) {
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
    (a, na, b, nb)
}

/// 1-based links of a flattened pair index.
fn links(pair: f64) -> (u8, u8) {
    let pair = pair as usize;
    ((pair / MAX_LINKS + 1) as u8, (pair % MAX_LINKS + 1) as u8)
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
            let mut axis_only = vec![AxisRow::default(); rows.len()];
            axis_distance_batch(&scene, &rows, &mut axis_only);
            for (o, a) in out.iter().zip(&axis_only) {
                assert!((o.axis - a.axis).abs() < 1e-12, "{} vs {}", o.axis, a.axis);
            }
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
