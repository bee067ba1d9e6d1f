//! Writes a dataset as .npy files plus `metadata.json` into a directory.

use crate::generate::{arms_row_len, lex_pairs, Dataset};
use crate::npy;
use crate::protocol::Protocol;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
#[error("cannot write {path}: {source}")]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

#[derive(Debug, Serialize)]
pub struct LabelStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub median: f64,
    pub below_0_2m: usize,
    pub share_below_0_2m: f64,
}

impl LabelStats {
    pub fn of(values: &[f64]) -> LabelStats {
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len().max(1) as f64;
        let below = values.iter().filter(|&&v| v < 0.2).count();
        LabelStats {
            min: sorted.first().copied().unwrap_or(f64::NAN),
            max: sorted.last().copied().unwrap_or(f64::NAN),
            mean: values.iter().sum::<f64>() / n,
            median: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
            below_0_2m: below,
            share_below_0_2m: below as f64 / n,
        }
    }
}

#[derive(Debug, Serialize)]
pub struct FileEntry {
    pub file: String,
    pub dtype: String,
    pub shape: Vec<usize>,
    pub description: String,
}

#[derive(Debug, Serialize)]
pub struct Metadata {
    pub format: &'static str,
    pub protocol: Protocol,
    pub seed: u64,
    pub rows: usize,
    pub near_rows: usize,
    pub near_candidates_drawn: usize,
    pub input_columns: Vec<String>,
    /// Three or four arms only (two-arm metadata is as it was).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arms: Option<usize>,
    /// Three or four arms: the columns of pair_axis_distance.npy and pair_surface_distance.npy.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pair_axis_columns: Option<Vec<String>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pair_surface_columns: Option<Vec<String>>,
    pub axis_distance_m: LabelStats,
    pub surface_distance_m: LabelStats,
    /// With mesh labels only (`below_0_2m` counts below 0.2 m of surface clearance).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mesh_distance_m: Option<LabelStats>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mesh_model: Option<String>,
    pub files: Vec<FileEntry>,
    pub generator: String,
    pub seconds: f64,
}

/// The input columns of `arms` arms: two arms today's schema (`base_*`, then the joints);
/// three or four `r{k}_base_*` of every arm from the second, then every arm's joints.
pub fn input_columns(arms: usize) -> Vec<String> {
    let mut cols: Vec<String> = Vec::new();
    for arm in 2..=arms {
        let prefix = if arms == 2 {
            "base_".to_string()
        } else {
            format!("r{arm}_base_")
        };
        cols.extend(["x", "y", "z", "yaw"].map(|f| format!("{prefix}{f}")));
    }
    for arm in 1..=arms {
        cols.extend((1..=7).map(|j| format!("r{arm}_q{j}")));
    }
    cols
}

/// `{what}_{i}_{j}_m` for every pair of `arms` arms in reading order (1-based).
pub fn pair_columns(what: &str, arms: usize) -> Vec<String> {
    lex_pairs(arms)
        .map(|(i, j)| format!("{what}_{}_{}_m", i + 1, j + 1))
        .collect()
}

/// Feature file name of an encoding.
pub fn features_file(encoding: clearance_neural::Encoding) -> String {
    format!("features_{}.npy", encoding.name())
}

pub fn write_dataset(
    dir: &Path,
    data: &Dataset,
    protocol: &Protocol,
    seed: u64,
    seconds: f64,
) -> Result<Metadata, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError {
        path: dir.to_path_buf(),
        source,
    })?;
    let n = data.rows;
    let arms = data.arms.as_ref().map_or(2, |a| a.count);
    let cols = arms_row_len(arms);
    let many = arms > 2;
    let mut files = Vec::new();
    let mut put = |name: String,
                   dtype: &str,
                   shape: Vec<usize>,
                   description: String,
                   w: &dyn Fn(&mut BufWriter<File>) -> std::io::Result<()>| {
        let path = dir.join(&name);
        let result = File::create(&path).and_then(|f| {
            let mut out = BufWriter::with_capacity(1 << 20, f);
            w(&mut out)?;
            out.flush()
        });
        result.map_err(|source| WriteError { path, source })?;
        files.push(FileEntry {
            file: name,
            dtype: dtype.into(),
            shape,
            description,
        });
        Ok::<(), WriteError>(())
    };
    put(
        "inputs.npy".into(),
        "float64",
        vec![n, cols],
        if many {
            "every other arm's base pose and every arm's joint angles, input_columns order (m, rad)"
        } else {
            "base pose and joint angles, input_columns order (m, rad)"
        }
        .into(),
        &|o| npy::write(o, &[n, cols], &data.inputs),
    )?;
    let min = if many { " over every pair of arms" } else { "" };
    put(
        "axis_distance.npy".into(),
        "float64",
        vec![n],
        format!("axis-to-axis minimum distance (m){min}, the paper's quantity"),
        &|o| npy::write(o, &[n], &data.axis),
    )?;
    put(
        "surface_distance.npy".into(),
        "float64",
        vec![n],
        format!("capsule surface distance with the Gen3 link radii (m){min}"),
        &|o| npy::write(o, &[n], &data.surface),
    )?;
    put(
        "closest_links.npy".into(),
        "uint8",
        vec![n, 2],
        if many {
            "closest links of the closest arms (closest_arms.npy) on the axis model, 1-based"
        } else {
            "closest link of robot 1 and robot 2 on the axis model, 1-based"
        }
        .into(),
        &|o| npy::write(o, &[n, 2], &data.links),
    )?;
    if let Some(a) = &data.arms {
        let p = a.axis.len() / n.max(1);
        put(
            "closest_arms.npy".into(),
            "uint8",
            vec![n, 2],
            "the two arms (1-based, lower first) of the smallest axis distance".into(),
            &|o| npy::write(o, &[n, 2], &a.closest_arms),
        )?;
        put(
            "pair_axis_distance.npy".into(),
            "float64",
            vec![n, p],
            "every pair's axis-to-axis distance (m), pair_axis_columns order".into(),
            &|o| npy::write(o, &[n, p], &a.axis),
        )?;
        put(
            "pair_surface_distance.npy".into(),
            "float64",
            vec![n, p],
            "every pair's capsule surface distance (m), pair_surface_columns order".into(),
            &|o| npy::write(o, &[n, p], &a.surface),
        )?;
    }
    if let Some(m) = &data.mesh {
        put(
            "mesh_distance.npy".into(),
            "float64",
            vec![n],
            format!(
                "mesh surface clearance (m){min}, convex hulls of the Gen3 link meshes ({}), negative = penetration depth",
                m.model
            ),
            &|o| npy::write(o, &[n], &m.distance),
        )?;
        put(
            "mesh_bodies.npy".into(),
            "uint8",
            vec![n, 2],
            if many {
                "closest bodies of the mesh minimum's arms (mesh_closest_arms.npy), 0 = base .. 7 = bracelet, 8 = tool"
            } else {
                "closest bodies of robot 1 and robot 2 on the mesh model, 0 = base .. 7 = bracelet, 8 = tool"
            }
            .into(),
            &|o| npy::write(o, &[n, 2], &m.bodies),
        )?;
        if many {
            let p = m.pair_distance.len() / n.max(1);
            put(
                "mesh_closest_arms.npy".into(),
                "uint8",
                vec![n, 2],
                "the two arms (1-based, lower first) of the smallest mesh distance".into(),
                &|o| npy::write(o, &[n, 2], &m.closest_arms),
            )?;
            put(
                "mesh_pair_distance.npy".into(),
                "float64",
                vec![n, p],
                "every pair's mesh surface clearance (m), mesh_distance_{i}_{j}_m in pair_axis_columns' pair order".into(),
                &|o| npy::write(o, &[n, p], &m.pair_distance),
            )?;
        }
    }
    for (encoding, features) in &data.features {
        let f = encoding.features();
        put(
            features_file(*encoding),
            "float32",
            vec![n, f],
            format!("network input, encoding {encoding} (clearance-neural)"),
            &|o| npy::write(o, &[n, f], features),
        )?;
    }
    let meta = Metadata {
        format: "clearance-dataset 1",
        protocol: protocol.clone(),
        seed,
        rows: n,
        near_rows: data.near_rows,
        near_candidates_drawn: data.near_candidates,
        input_columns: input_columns(arms),
        arms: many.then_some(arms),
        pair_axis_columns: many.then(|| pair_columns("axis_distance", arms)),
        pair_surface_columns: many.then(|| pair_columns("surface_distance", arms)),
        axis_distance_m: LabelStats::of(&data.axis),
        surface_distance_m: LabelStats::of(&data.surface),
        mesh_distance_m: data.mesh.as_ref().map(|m| LabelStats::of(&m.distance)),
        mesh_model: data.mesh.as_ref().map(|m| m.model.clone()),
        files,
        generator: format!("clearance-dataset {}", env!("CARGO_PKG_VERSION")),
        seconds,
    };
    let path = dir.join("metadata.json");
    let text = serde_json::to_string_pretty(&meta).expect("metadata serialises");
    std::fs::write(&path, text + "\n").map_err(|source| WriteError { path, source })?;
    Ok(meta)
}
