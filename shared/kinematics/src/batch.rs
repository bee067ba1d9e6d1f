//! Batch evaluation laid out for SIMD: configurations are gathered `BATCH_LANES` at a time into
//! lanes and the same generic kernels as the scalar path run on all lanes at once.

use crate::gen3::{JOINTS, POINTS};
use crate::scene::Scene;
use clearance_geometry::chain::{scan_axis, scan_pairs};
use clearance_geometry::scan_pairs_rates;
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

/// A configuration with the joint velocities of both arms (rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionRow {
    pub config: ConfigRow,
    pub dq1: [f64; JOINTS],
    pub dq2: [f64; JOINTS],
}

/// Distances of one configuration and their rates of change (m/s, negative = closing).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DistanceRateRow {
    pub distance: DistanceRow,
    pub axis_rate: f64,
    pub surface_rate: f64,
}

type V = Lanes<BATCH_LANES>;

/// Axis and surface distance of every row with their rates; `out` must be as long as `rows`.
pub fn distance_rate_batch(scene: &Scene, rows: &[MotionRow], out: &mut [DistanceRateRow]) {
    for_each_lane_group(rows, out, |rows, out| {
        let configs = rows.map(|r| r.config);
        let lane = |f: &dyn Fn(&MotionRow) -> f64| Lanes(std::array::from_fn(|l| f(&rows[l])));
        let dq1: [V; JOINTS] = std::array::from_fn(|j| lane(&|r| r.dq1[j]));
        let dq2: [V; JOINTS] = std::array::from_fn(|j| lane(&|r| r.dq2[j]));
        let (q1, q2, (pos2, axes2)) = (
            joints(&configs, 1),
            joints(&configs, 2),
            base_lanes(&configs),
        );
        let (zero, one) = (V::splat(0.0), V::splat(1.0));
        let identity = [[one, zero, zero], [zero, one, zero], [zero, zero, one]];
        let (a, va, na) = scene.chain_motion(0, &q1, &dq1, [zero; 3], identity);
        let (b, vb, nb) = scene.chain_motion(1, &q2, &dq2, pos2, axes2);
        let scan = scan_pairs_rates(
            &a[..na],
            &va[..na],
            &b[..nb],
            &vb[..nb],
            &scene.radii[0].0,
            &scene.radii[1].0,
        );
        let axis = scan.axis_sq.sqrt();
        for (l, row) in out.iter_mut().enumerate() {
            let (link_r1, link_r2) = links(scan.axis_pair.0[l]);
            *row = DistanceRateRow {
                distance: DistanceRow {
                    axis: axis.0[l],
                    surface: scan.surface.0[l],
                    link_r1,
                    link_r2,
                },
                axis_rate: scan.axis_rate.0[l],
                surface_rate: scan.surface_rate.0[l],
            };
        }
    });
}

/// Joint angles of robot `arm` (1 or 2) of a group of rows, lane `l` holding row `l`.
#[inline(always)]
fn joints(rows: &[ConfigRow; BATCH_LANES], arm: usize) -> [V; JOINTS] {
    std::array::from_fn(|j| {
        Lanes(std::array::from_fn(|l| {
            if arm == 1 {
                rows[l].q1[j]
            } else {
                rows[l].q2[j]
            }
        }))
    })
}

/// Robot 2's base (position and yaw axes) of a group of rows.
#[inline(always)]
fn base_lanes(rows: &[ConfigRow; BATCH_LANES]) -> ([V; 3], [[V; 3]; 3]) {
    let lane = |f: &dyn Fn(&ConfigRow) -> f64| Lanes(std::array::from_fn(|l| f(&rows[l])));
    let (sy, cy) = lane(&|r| r.base[3]).sin_cos();
    let (zero, one) = (V::splat(0.0), V::splat(1.0));
    let pos = [
        lane(&|r| r.base[0]),
        lane(&|r| r.base[1]),
        lane(&|r| r.base[2]),
    ];
    (pos, [[cy, sy, zero], [-sy, cy, zero], [zero, zero, one]])
}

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
fn for_each_lane_group<I: Copy, O: Copy + Default>(
    rows: &[I],
    out: &mut [O],
    kernel: impl Fn(&[I; BATCH_LANES], &mut [O; BATCH_LANES]),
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
    fn rate_batch_equals_scalar_scene() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for scene in [
            Scene::default(),
            Scene {
                tools: [Some(Tool { length: 0.25 }), None],
                ..Scene::default()
            },
        ] {
            let rows: Vec<MotionRow> = (0..203)
                .map(|_| MotionRow {
                    config: ConfigRow {
                        base: [
                            rng.gen_range(0.4..1.2),
                            rng.gen_range(-0.4..0.4),
                            rng.gen_range(-0.05..0.05),
                            rng.gen_range(-3.2..3.2),
                        ],
                        q1: std::array::from_fn(|_| rng.gen_range(-3.2..3.2)),
                        q2: std::array::from_fn(|_| rng.gen_range(-3.2..3.2)),
                    },
                    dq1: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
                    dq2: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
                })
                .collect();
            let mut out = vec![DistanceRateRow::default(); rows.len()];
            distance_rate_batch(&scene, &rows, &mut out);
            let configs: Vec<ConfigRow> = rows.iter().map(|r| r.config).collect();
            let mut plain = vec![DistanceRow::default(); rows.len()];
            distance_batch(&scene, &configs, &mut plain);
            for ((r, o), p) in rows.iter().zip(&out).zip(&plain) {
                let c = &r.config;
                let base = BasePose::from_xyz_yaw(c.base[0], c.base[1], c.base[2], c.base[3]);
                let s = scene.evaluate_rates(&c.q1, &r.dq1, &c.q2, &r.dq2, &base);
                assert!((o.distance.axis - p.axis).abs() < 1e-12);
                assert!((o.distance.surface - p.surface).abs() < 1e-12);
                assert!((s.distance.axis.distance - o.distance.axis).abs() < 1e-12);
                assert!(
                    (s.axis_rate - o.axis_rate).abs() < 1e-9,
                    "{} vs {}",
                    s.axis_rate,
                    o.axis_rate
                );
                assert!((s.surface_rate - o.surface_rate).abs() < 1e-9);
            }
        }
    }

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
