//! `clearance datagen`: labelled configurations for training and evaluation (clearance-dataset),
//! with a progress bar; `--geometry mesh` adds the mesh surface clearance of every row
//! (`mesh_distance.npy`, `mesh_bodies.npy`). `--arms 3` or `4`: rows of three or four arms,
//! every pair labelled and the minimum over the pairs (docs/cli.md).

use crate::distance::{BraceletArg, Geometry};
use anyhow::Context;
use clearance_dataset::{
    arms_config, arms_row_len, generate, generate_arms, lex_pairs, write_dataset, Dataset,
    MeshLabels, Protocol, Range,
};
use clearance_kinematics::{pair_index, ArmsScene, BasePose, Scene, JOINTS, MAX_ARMS};
use clearance_mesh::{ArmsMeshScene, MeshScene};
use clearance_neural::Encoding;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory (created): .npy files and metadata.json.
    #[arg(short, long, value_name = "DIR")]
    pub out: PathBuf,
    /// Number of samples.
    #[arg(long, default_value_t = 1_000_000)]
    pub rows: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Share of samples drawn conditioned on an axis distance below --near-below (0 = the plain
    /// uniform protocol of docs/gen3.md, the held-out protocol).
    #[arg(long, default_value_t = 0.0)]
    pub near_share: f64,
    /// Upper bound of the near-collision band (m).
    #[arg(long, default_value_t = 0.25)]
    pub near_below: f64,
    /// Robot 2's base x range (m), LO,HI.
    #[arg(long, value_name = "LO,HI", default_value = "0.4,1.2")]
    pub base_x: String,
    #[arg(long, value_name = "LO,HI", default_value = "-0.4,0.4")]
    pub base_y: String,
    #[arg(long, value_name = "LO,HI", default_value = "-0.05,0.05")]
    pub base_z: String,
    /// Robot 2's base yaw range (rad).
    #[arg(
        long,
        value_name = "LO,HI",
        default_value = "-3.141592653589793,3.141592653589793"
    )]
    pub base_yaw: String,
    /// Feature encodings to write (comma-separated): sincos8, sincos14+base, fkpoints48,
    /// fkpoints48+mid49, fkpoints48+sampled49 (default: the shipped model's, fkpoints48+sampled49;
    /// two arms only: the models are two-arm).
    #[arg(long, value_name = "LIST")]
    pub encodings: Option<String>,
    /// Arms per row, 2 to 4: arms 3 and 4 get their bases drawn like robot 2's (the --base-*
    /// box, independently) and every pair is labelled.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub arms: usize,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Never draw the progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// `mesh` also labels every row with its mesh surface clearance (the convex hulls of the
    /// Gen3 link meshes, negative when they overlap) and closest bodies.
    #[arg(long, value_enum, default_value_t)]
    pub geometry: Geometry,
    /// Bracelet of both arms for `--geometry mesh`.
    #[arg(long, value_enum, default_value_t)]
    pub bracelet: BraceletArg,
}

/// The mesh labels of every row of an N-arm `data` (3 or 4 arms), on `threads` threads: the
/// minimum over the pairs, its bodies and arms, every pair's distance.
pub fn arms_mesh_labels(
    data: &Dataset,
    count: usize,
    mesh: &ArmsMeshScene,
    threads: usize,
) -> anyhow::Result<MeshLabels> {
    let (cols, rows) = (arms_row_len(count), data.rows);
    let pairs: Vec<(usize, usize)> = lex_pairs(count).collect();
    let mut distance = vec![0.0; rows];
    let mut bodies = vec![0u8; rows * 2];
    let mut arms = vec![0u8; rows * 2];
    let mut pair_distance = vec![0.0; rows * pairs.len()];
    let per = rows.div_ceil(threads.max(1)).max(1);
    let results: Vec<anyhow::Result<()>> = std::thread::scope(|s| {
        let handles: Vec<_> = distance
            .chunks_mut(per)
            .zip(bodies.chunks_mut(2 * per))
            .zip(arms.chunks_mut(2 * per))
            .zip(pair_distance.chunks_mut(pairs.len() * per))
            .zip(0..)
            .map(|((((d, b), a), p), k)| {
                let (inputs, pairs) = (&data.inputs, &pairs);
                s.spawn(move || {
                    for (i, d) in d.iter_mut().enumerate() {
                        let row = k * per + i;
                        let c = arms_config(count, &inputs[row * cols..][..cols]);
                        let m = mesh
                            .clearance(&c)
                            .with_context(|| format!("mesh clearance of sample {row}"))?;
                        let (ai, aj, min) = m.min();
                        *d = min.distance;
                        b[2 * i..2 * i + 2].copy_from_slice(&[min.body_a, min.body_b]);
                        a[2 * i..2 * i + 2].copy_from_slice(&[ai as u8 + 1, aj as u8 + 1]);
                        for (v, &(pi, pj)) in p[i * pairs.len()..].iter_mut().zip(pairs) {
                            *v = m.pairs[pair_index(pi, pj)]
                                .computed()
                                .expect("every pair computed")
                                .distance;
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    results.into_iter().collect::<anyhow::Result<()>>()?;
    Ok(MeshLabels {
        model: String::new(),
        distance,
        bodies,
        pair_distance,
        closest_arms: arms,
    })
}

/// The mesh labels of every row of `data`, on `threads` threads (rows in order).
pub fn mesh_labels(data: &Dataset, mesh: &MeshScene, threads: usize) -> (Vec<f64>, Vec<u8>) {
    let cols = clearance_neural::encoding::RAW_COLUMNS;
    let rows = data.rows;
    let mut distance = vec![0.0; rows];
    let mut bodies = vec![0u8; rows * 2];
    let per = rows.div_ceil(threads.max(1)).max(1);
    std::thread::scope(|s| {
        for ((d, b), k) in distance
            .chunks_mut(per)
            .zip(bodies.chunks_mut(2 * per))
            .zip(0..)
        {
            let inputs = &data.inputs;
            s.spawn(move || {
                for (i, (d, b)) in d.iter_mut().zip(b.chunks_mut(2)).enumerate() {
                    let r = &inputs[(k * per + i) * cols..][..cols];
                    let base = BasePose::from_xyz_yaw(r[0], r[1], r[2], r[3]);
                    let q1: [f64; JOINTS] = std::array::from_fn(|j| r[4 + j]);
                    let q2: [f64; JOINTS] = std::array::from_fn(|j| r[4 + JOINTS + j]);
                    let m = mesh.clearance(&q1, &q2, &base);
                    *d = m.distance;
                    b.copy_from_slice(&[m.body_a, m.body_b]);
                }
            });
        }
    });
    (distance, bodies)
}

fn range(flag: &str, text: &str) -> anyhow::Result<Range> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let parse = |s: &str| {
        s.parse::<f64>()
            .with_context(|| format!("--{flag} {text:?}: {s:?} is not a number"))
    };
    anyhow::ensure!(parts.len() == 2, "--{flag} {text:?}: expected LO,HI");
    Ok(Range::new(parse(parts[0])?, parse(parts[1])?))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.rows > 0, "--rows must be at least 1");
    anyhow::ensure!(
        (2..=MAX_ARMS).contains(&args.arms),
        "--arms {}: clearance takes 2 to {MAX_ARMS} arms",
        args.arms
    );
    let many = args.arms > 2;
    anyhow::ensure!(
        !(many && args.encodings.is_some()),
        "--encodings with --arms {}: the feature encodings are two-arm (the models see one pair); \
         leave --encodings out for three or four arms",
        args.arms
    );
    let threads = crate::eval::threads(args.threads)?;
    let protocol = Protocol {
        name: if args.near_share > 0.0 {
            "uniform+near"
        } else {
            "uniform"
        }
        .into(),
        base_x: range("base-x", &args.base_x)?,
        base_y: range("base-y", &args.base_y)?,
        base_z: range("base-z", &args.base_z)?,
        base_yaw: range("base-yaw", &args.base_yaw)?,
        near_share: args.near_share,
        near_below_m: args.near_below,
        ..Protocol::uniform()
    };
    let encodings = args
        .encodings
        .as_deref()
        .unwrap_or("fkpoints48+sampled49")
        .split(',')
        .map(|s| Encoding::parse(s.trim()))
        .collect::<Result<Vec<_>, _>>()?;
    let bar = if args.no_progress {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(args.rows as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} samples {per_sec} eta {eta}")
            .expect("valid template"),
    );
    let started = Instant::now();
    let progress = |done: usize| bar.set_position(done as u64);
    let mut data = if many {
        generate_arms(
            &protocol,
            &ArmsScene::default(),
            args.arms,
            args.rows,
            args.seed,
            threads,
            &progress,
        )?
    } else {
        generate(
            &protocol,
            &Scene::default(),
            args.rows,
            args.seed,
            &encodings,
            threads,
            &progress,
        )?
    };
    bar.finish_and_clear();
    if many && args.geometry == Geometry::Mesh {
        let mesh =
            ArmsMeshScene::from_scene(&ArmsScene::default(), [args.bracelet.bracelet(); MAX_ARMS]);
        data.mesh = Some(MeshLabels {
            model: format!("{:?} bracelets, no instruments", args.bracelet),
            ..arms_mesh_labels(&data, args.arms, &mesh, threads)?
        });
    } else if args.geometry == Geometry::Mesh {
        let mesh = MeshScene::from_scene(&Scene::default(), [args.bracelet.bracelet(); 2]);
        let (distance, bodies) = mesh_labels(&data, &mesh, threads);
        data.mesh = Some(MeshLabels {
            model: format!("{:?} bracelets, no instruments", args.bracelet),
            distance,
            bodies,
            ..MeshLabels::default()
        });
    }
    let seconds = started.elapsed().as_secs_f64();
    let meta = write_dataset(&args.out, &data, &protocol, args.seed, seconds)?;
    eprintln!(
        "{} samples ({} near-collision) in {seconds:.2} s -> {}; axis distance below 0.2 m: {:.1}%, median {:.3} m",
        meta.rows,
        meta.near_rows,
        args.out.display(),
        100.0 * meta.axis_distance_m.share_below_0_2m,
        meta.axis_distance_m.median
    );
    if let Some(m) = &meta.mesh_distance_m {
        eprintln!(
            "mesh surface clearance: median {:.3} m, min {:.3} m",
            m.median, m.min
        );
    }
    Ok(())
}
