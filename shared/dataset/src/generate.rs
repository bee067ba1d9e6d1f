//! Seeded, parallel generation. Samples come in fixed-size chunks, each with its own generator
//! seeded from (seed, chunk index), so the output does not depend on the number of threads.

use crate::protocol::Protocol;
use clearance_kinematics::{
    distance_batch, pair_count, pair_index, ArmsConfig, ArmsScene, ConfigRow, DistanceRow, Scene,
    BATCH_LANES, JOINTS, MAX_ARMS,
};
use clearance_neural::encoding::RAW_COLUMNS;
use clearance_neural::{Encoding, NeuralError};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use thiserror::Error;

/// Samples per chunk: the unit of work and of seeding.
pub const CHUNK: usize = 4096;

#[derive(Debug, Error)]
pub enum GenerateError {
    #[error("invalid protocol: {0}")]
    Protocol(String),
    #[error("encoding {encoding} failed on sample {index}: {source}")]
    Encoding {
        encoding: Encoding,
        index: usize,
        source: NeuralError,
    },
}

/// Generated samples, row-major arrays.
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    pub rows: usize,
    /// `rows * RAW_COLUMNS`: base_x, base_y, base_z, base_yaw, r1_q1..r1_q7, r2_q1..r2_q7.
    pub inputs: Vec<f64>,
    pub axis: Vec<f64>,
    pub surface: Vec<f64>,
    /// `rows * 2`: closest links of robot 1 and robot 2 on the axis model (1-based).
    pub links: Vec<u8>,
    /// Per requested encoding, `rows * encoding.features()` features.
    pub features: Vec<(Encoding, Vec<f32>)>,
    /// Samples drawn by the near-collision rule, and how many candidates were drawn for them.
    pub near_rows: usize,
    pub near_candidates: usize,
    /// Optional mesh labels (`clearance datagen --geometry mesh`), filled by the caller.
    pub mesh: Option<MeshLabels>,
    /// Three or four arms ([`generate_arms`]): the inputs are [`arms_row_len`] values a row and
    /// `axis`, `surface` and `links` the minimum over the pairs; `None`: two arms.
    pub arms: Option<PairLabels>,
}

/// Per-pair labels of three or four arms, the pairs in reading order ([`lex_pairs`]).
#[derive(Clone, Debug, Default)]
pub struct PairLabels {
    pub count: usize,
    /// `rows * pair_count(count)`: every pair's axis distance (m).
    pub axis: Vec<f64>,
    /// `rows * pair_count(count)`: every pair's capsule surface distance (m).
    pub surface: Vec<f64>,
    /// `rows * 2`: the arms (1-based) of the axis minimum, whose links `Dataset::links` holds.
    pub closest_arms: Vec<u8>,
}

/// The pairs `i < j` of `count` arms (0-based) in reading order: 1-2, 1-3, .., 2-3, ..
pub fn lex_pairs(count: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..count).flat_map(move |i| (i + 1..count).map(move |j| (i, j)))
}

/// Values of an N-arm input row: the base (x, y, z, yaw) of every arm from the second, then
/// the joints of every arm from the first (two arms: the 18 columns of today's schema).
pub const fn arms_row_len(count: usize) -> usize {
    4 * (count - 1) + JOINTS * count
}

/// The configuration of an N-arm input row (the [`arms_row_len`] layout).
pub fn arms_config(count: usize, row: &[f64]) -> ArmsConfig {
    let mut c = ArmsConfig::new(count).expect("2 to 4 arms");
    for arm in 1..count {
        let b = &row[4 * (arm - 1)..4 * arm];
        c.set_base(
            arm,
            &clearance_kinematics::BasePose::from_xyz_yaw(b[0], b[1], b[2], b[3]),
        );
    }
    let joints = &row[4 * (count - 1)..];
    for arm in 0..count {
        c.set_joints(
            arm,
            joints[JOINTS * arm..JOINTS * (arm + 1)]
                .try_into()
                .expect("7 joints"),
        );
    }
    c
}

/// The mesh surface clearance of every row (the convex hulls of the Gen3 link meshes, negative
/// when they overlap) and its closest bodies (0 = base .. 7 = bracelet, 8 = tool); for three or
/// four arms the minimum over the pairs, with its arms and every pair's distance.
#[derive(Clone, Debug, Default)]
pub struct MeshLabels {
    /// The model, in words (bracelet, instruments), for the metadata.
    pub model: String,
    pub distance: Vec<f64>,
    /// `rows * 2`.
    pub bodies: Vec<u8>,
    /// Three or four arms, else empty: `rows * pairs`, every pair's distance ([`lex_pairs`]).
    pub pair_distance: Vec<f64>,
    /// Three or four arms, else empty: `rows * 2`, the arms (1-based) of the minimum.
    pub closest_arms: Vec<u8>,
}

struct Chunk {
    rows: Vec<ConfigRow>,
    labels: Vec<DistanceRow>,
    near_rows: usize,
    near_candidates: usize,
}

/// Generates `rows` samples on `threads` threads; `progress` is called with the rows done.
pub fn generate(
    protocol: &Protocol,
    scene: &Scene,
    rows: usize,
    seed: u64,
    encodings: &[Encoding],
    threads: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Dataset, GenerateError> {
    protocol.validate().map_err(GenerateError::Protocol)?;
    let chunks = rows.div_ceil(CHUNK);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Chunk>>> = Mutex::new((0..chunks).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= chunks {
                    break;
                }
                let len = CHUNK.min(rows - k * CHUNK);
                let chunk = sample_chunk(protocol, scene, seed, k as u64, len);
                results.lock().unwrap()[k] = Some(chunk);
                progress(done.fetch_add(len, Ordering::Relaxed) + len);
            });
        }
    });
    let chunks: Vec<Chunk> = results
        .into_inner()
        .unwrap()
        .into_iter()
        .flatten()
        .collect();
    let mut data = Dataset {
        rows,
        ..Dataset::default()
    };
    data.inputs.reserve(rows * RAW_COLUMNS);
    for c in &chunks {
        data.near_rows += c.near_rows;
        data.near_candidates += c.near_candidates;
        for (row, label) in c.rows.iter().zip(&c.labels) {
            data.inputs.extend_from_slice(&row.base);
            data.inputs.extend_from_slice(&row.q1);
            data.inputs.extend_from_slice(&row.q2);
            data.axis.push(label.axis);
            data.surface.push(label.surface);
            data.links
                .extend_from_slice(&[label.link_r1, label.link_r2]);
        }
    }
    for &encoding in encodings {
        data.features
            .push((encoding, encode_all(&data.inputs, encoding, threads)?));
    }
    Ok(data)
}

/// Generates `rows` samples of `count` (3 or 4) arms on `threads` threads: every arm's joints
/// from the protocol's joint ranges and the bases of arms 2..`count` each drawn like arm 2's
/// (the protocol's base box, independently); labelled with every pair's distances of the N-arm
/// scene and the minimum over the pairs; the near share conditioned on the minimum axis
/// distance. Chunked and seeded as [`generate`]; no feature encodings (the models are two-arm).
pub fn generate_arms(
    protocol: &Protocol,
    scene: &ArmsScene,
    count: usize,
    rows: usize,
    seed: u64,
    threads: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Dataset, GenerateError> {
    protocol.validate().map_err(GenerateError::Protocol)?;
    if !(3..=MAX_ARMS).contains(&count) {
        return Err(GenerateError::Protocol(format!(
            "{count} arms: the N-arm generator takes 3 to {MAX_ARMS} (two arms: generate)"
        )));
    }
    let chunks = rows.div_ceil(CHUNK);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<ArmsChunk>>> = Mutex::new((0..chunks).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= chunks {
                    break;
                }
                let len = CHUNK.min(rows - k * CHUNK);
                let chunk = sample_arms_chunk(protocol, scene, count, seed, k as u64, len);
                results.lock().unwrap()[k] = Some(chunk);
                progress(done.fetch_add(len, Ordering::Relaxed) + len);
            });
        }
    });
    let pairs = pair_count(count);
    let mut data = Dataset {
        rows,
        ..Dataset::default()
    };
    let mut labels = PairLabels {
        count,
        ..PairLabels::default()
    };
    data.inputs.reserve(rows * arms_row_len(count));
    for c in results.into_inner().unwrap().into_iter().flatten() {
        data.near_rows += c.near_rows;
        data.near_candidates += c.near_candidates;
        data.inputs.extend_from_slice(&c.inputs);
        for r in &c.results {
            let (i, j, axis) = r.min_axis();
            data.axis.push(axis.distance);
            data.surface.push(r.min_surface().2.distance);
            data.links.extend_from_slice(&[axis.link_a, axis.link_b]);
            labels
                .closest_arms
                .extend_from_slice(&[i as u8 + 1, j as u8 + 1]);
            for (i, j) in lex_pairs(count) {
                let d = &r.pairs[pair_index(i, j)];
                labels.axis.push(d.axis.distance);
                labels.surface.push(d.surface.distance);
            }
        }
    }
    debug_assert_eq!(labels.axis.len(), rows * pairs);
    data.arms = Some(labels);
    Ok(data)
}

struct ArmsChunk {
    /// `len * arms_row_len(count)`.
    inputs: Vec<f64>,
    results: Vec<clearance_kinematics::ArmsResult>,
    near_rows: usize,
    near_candidates: usize,
}

fn sample_arms_chunk(
    protocol: &Protocol,
    scene: &ArmsScene,
    count: usize,
    seed: u64,
    k: u64,
    len: usize,
) -> ArmsChunk {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k + 1);
    let near_target = (len as f64 * protocol.near_share).round() as usize;
    let mut rows: Vec<Vec<f64>> = (0..len - near_target)
        .map(|_| protocol.sample_arms(&mut rng, count))
        .collect();
    let mut results: Vec<_> = rows
        .iter()
        .map(|r| scene.evaluate(&arms_config(count, r)))
        .collect();
    let (mut near, mut near_candidates) = (0, 0);
    while near < near_target {
        let r = protocol.sample_arms(&mut rng, count);
        near_candidates += 1;
        let e = scene.evaluate(&arms_config(count, &r));
        if e.min_axis().2.distance < protocol.near_below_m {
            rows.push(r);
            results.push(e);
            near += 1;
        }
    }
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.shuffle(&mut rng);
    ArmsChunk {
        inputs: order
            .iter()
            .flat_map(|&i| rows[i].iter().copied())
            .collect(),
        results: order.iter().map(|&i| results[i]).collect(),
        near_rows: near_target,
        near_candidates,
    }
}

fn sample_chunk(protocol: &Protocol, scene: &Scene, seed: u64, k: u64, len: usize) -> Chunk {
    // Distinct, well-mixed streams per chunk.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k + 1);
    let near_target = (len as f64 * protocol.near_share).round() as usize;
    let mut rows: Vec<ConfigRow> = (0..len - near_target)
        .map(|_| protocol.sample(&mut rng))
        .collect();
    let mut labels = vec![DistanceRow::default(); rows.len()];
    distance_batch(scene, &rows, &mut labels);

    let mut near_candidates = 0;
    let mut candidates = [ConfigRow::default(); 8 * BATCH_LANES];
    let mut cand_labels = [DistanceRow::default(); 8 * BATCH_LANES];
    let mut near = 0;
    while near < near_target {
        for c in candidates.iter_mut() {
            *c = protocol.sample(&mut rng);
        }
        distance_batch(scene, &candidates, &mut cand_labels);
        near_candidates += candidates.len();
        for (c, l) in candidates.iter().zip(&cand_labels) {
            if near < near_target && l.axis < protocol.near_below_m {
                rows.push(*c);
                labels.push(*l);
                near += 1;
            }
        }
    }
    // Mix near and plain samples so that any prefix of the file has the recorded share.
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.shuffle(&mut rng);
    Chunk {
        rows: order.iter().map(|&i| rows[i]).collect(),
        labels: order.iter().map(|&i| labels[i]).collect(),
        near_rows: near_target,
        near_candidates,
    }
}

/// Features of every raw row, in parallel.
pub fn encode_all(
    inputs: &[f64],
    encoding: Encoding,
    threads: usize,
) -> Result<Vec<f32>, GenerateError> {
    let n = encoding.features();
    let rows = inputs.len() / RAW_COLUMNS;
    let mut out = vec![0f32; rows * n];
    let per_thread = rows.div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<(), GenerateError>> = std::thread::scope(|s| {
        let handles: Vec<_> = out
            .chunks_mut(per_thread * n)
            .zip(inputs.chunks(per_thread * RAW_COLUMNS))
            .enumerate()
            .map(|(t, (out, inputs))| {
                s.spawn(move || {
                    for (i, (o, row)) in out
                        .chunks_exact_mut(n)
                        .zip(inputs.chunks_exact(RAW_COLUMNS))
                        .enumerate()
                    {
                        let row: &[f64; RAW_COLUMNS] = row.try_into().unwrap();
                        encoding
                            .encode_row(row, o)
                            .map_err(|source| GenerateError::Encoding {
                                encoding,
                                index: t * per_thread + i,
                                source,
                            })?;
                    }
                    Ok(())
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    results.into_iter().collect::<Result<(), _>>()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_geometry::closest_points;
    use clearance_kinematics::{forward, BasePose};

    fn small(threads: usize, near_share: f64) -> Dataset {
        let protocol = Protocol {
            near_share,
            ..Protocol::uniform()
        };
        let encodings = [Encoding::FkPoints48];
        generate(
            &protocol,
            &Scene::default(),
            9000,
            7,
            &encodings,
            threads,
            &|_| {},
        )
        .unwrap()
    }

    #[test]
    fn reproducible_and_independent_of_threads() {
        let a = small(1, 0.2);
        let b = small(2, 0.2);
        assert_eq!(a.inputs, b.inputs);
        assert_eq!(a.axis, b.axis);
        assert_eq!(a.features[0].1, b.features[0].1);
        assert_eq!(a.inputs.len(), 9000 * RAW_COLUMNS);
        assert_eq!(a.links.len(), 18000);
    }

    #[test]
    fn labels_are_the_scene_distances() {
        let d = small(2, 0.0);
        let scene = Scene::default();
        for i in (0..d.rows).step_by(997) {
            let r = &d.inputs[i * RAW_COLUMNS..(i + 1) * RAW_COLUMNS];
            let q1: [f64; 7] = r[4..11].try_into().unwrap();
            let q2: [f64; 7] = r[11..18].try_into().unwrap();
            let base = BasePose::from_xyz_yaw(r[0], r[1], r[2], r[3]);
            let exact = scene.evaluate(&q1, &q2, &base).distance;
            assert!((exact.axis.distance - d.axis[i]).abs() < 1e-9);
            assert!((exact.surface.distance - d.surface[i]).abs() < 1e-9);
            // The reported pair is one that attains the minimum (ties, e.g. at the zero-length
            // link 6, may name either neighbour).
            let (la, lb) = (d.links[2 * i] as usize, d.links[2 * i + 1] as usize);
            let a = forward(&q1, &BasePose::IDENTITY).points;
            let b = forward(&q2, &base).points;
            let pair = closest_points(&a[la - 1], &a[la], &b[lb - 1], &b[lb]).distance;
            assert!(
                (pair - d.axis[i]).abs() < 1e-9,
                "links {la},{lb}: {pair} vs {}",
                d.axis[i]
            );
        }
    }

    #[test]
    fn near_share_is_drawn_below_the_band() {
        let plain = small(2, 0.0);
        let near = small(2, 0.3);
        let below =
            |d: &Dataset| d.axis.iter().filter(|&&a| a < 0.25).count() as f64 / d.rows as f64;
        assert_eq!(
            near.near_rows,
            (0..3)
                .map(|k| ((CHUNK.min(9000 - k * CHUNK)) as f64 * 0.3).round() as usize)
                .sum::<usize>()
        );
        // The near share adds its 30 % to the plain protocol's own share below the band.
        let expected = 0.3 + 0.7 * below(&plain);
        assert!(
            (below(&near) - expected).abs() < 0.03,
            "{} vs {expected}",
            below(&near)
        );
    }
}
