//! `clearance eval`: metrics of the neural estimate (tract) against the exact distances of a
//! `clearance datagen` dataset: regression errors, error by band, and the warning rule at the
//! paper's 0.2 m and at the model's safety operating threshold; a table on stdout, JSON on request.
//! A set labelled by the mesh too (`clearance datagen --geometry mesh`) is also scored by it: the
//! network's and the exact axis rule's warnings against the mesh surface clearance below
//! `--mesh-warn` (the arm's real shape; docs/geometry.md).

use crate::predict::ModelArgs;
use anyhow::Context;
use clearance_dataset::Labelled;
use clearance_neural::metrics::{threshold_for_recall, Report, Warning};
use clearance_neural::Model;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset directory written by `clearance datagen` (held out from training).
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Use only the first N rows.
    #[arg(long, value_name = "N")]
    pub rows: Option<usize>,
    /// Write the metrics as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also report the warning threshold this set would need for this recall at 0.2 m.
    #[arg(long, value_name = "RECALL", default_value_t = 0.999)]
    pub recall: f64,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Mesh surface clearance (m) below which a warning is due, for sets with mesh labels (the
    /// default is `[alert] warn_mesh_m`'s).
    #[arg(long, value_name = "M", default_value_t = MESH_WARN_M)]
    pub mesh_warn: f64,
}

/// `[alert] warn_mesh_m`'s default (clearance_alert::DEFAULT_WARN_MESH_M; a test holds them
/// equal).
pub const MESH_WARN_M: f64 = 0.05;

/// A warning rule ("warn where this value is below its threshold") scored against the mesh
/// truth (a warning is due where the mesh clearance is below the mesh threshold): the confusion
/// counts and rates of [`Warning::of`] with the mesh as the truth.
#[derive(Serialize, Debug, PartialEq)]
pub struct MeshScore {
    pub rule: String,
    #[serde(flatten)]
    pub warning: Warning,
}

impl MeshScore {
    pub fn of(rule: &str, value: &[f64], warn_below: f64, mesh: &[f64], mesh_below: f64) -> Self {
        MeshScore {
            rule: rule.into(),
            warning: Warning::of(value, mesh, mesh_below, warn_below),
        }
    }
}

#[derive(Serialize)]
struct ByMesh {
    mesh_warn_m: f64,
    rules: Vec<MeshScore>,
}

#[derive(Serialize)]
struct Output<'a> {
    model: &'a str,
    encoding: &'a str,
    data: String,
    seconds: f64,
    threshold_for_recall: f64,
    recall_target: f64,
    #[serde(flatten)]
    report: &'a Report,
    #[serde(skip_serializing_if = "Option::is_none")]
    by_mesh: Option<ByMesh>,
}

pub fn threads(option: Option<usize>) -> anyhow::Result<usize> {
    let n = option.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    anyhow::ensure!(n > 0, "--threads must be at least 1");
    Ok(n)
}

/// The truth the model was trained for, from its card.
pub fn truth<'a>(model: &Model, data: &'a Labelled) -> anyhow::Result<&'a [f64]> {
    match model.signature().quantity.as_str() {
        "axis_distance_m" => Ok(&data.axis),
        "surface_distance_m" => Ok(&data.surface),
        other => anyhow::bail!("model predicts {other:?}, which datasets do not label"),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.recall > 0.0 && args.recall <= 1.0,
        "--recall must be in (0, 1], got {}",
        args.recall
    );
    let threads = threads(args.threads)?;
    let model = args.model.load()?;
    let data = Labelled::read(&args.data, args.rows).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(data.rows > 0, "{}: no rows", args.data.display());
    let truth = truth(&model, &data)?;
    let started = Instant::now();
    let mut pred = vec![0.0; data.rows];
    model.predict_raw_rows(&data.inputs, &mut pred, threads)?;
    let seconds = started.elapsed().as_secs_f64();
    let sig = model.signature();
    let report = Report::of(&pred, truth, sig.paper_threshold_m, sig.safety_threshold_m);
    let needed = threshold_for_recall(&pred, truth, sig.paper_threshold_m, args.recall);
    println!(
        "model {} on {} ({} rows, {:.1} s)",
        sig.id,
        args.data.display(),
        data.rows,
        seconds
    );
    print!("{}", report.table());
    println!(
        "{:<28} {needed:.4} m (for recall {} at {} m on this set)",
        "threshold this set needs", args.recall, sig.paper_threshold_m
    );
    let by_mesh = data.mesh.as_ref().map(|mesh| {
        anyhow::ensure!(
            args.mesh_warn.is_finite(),
            "--mesh-warn {} is not a finite distance",
            args.mesh_warn
        );
        let w = args.mesh_warn;
        let rules = vec![
            MeshScore::of(
                &format!("network < {} m", sig.paper_threshold_m),
                &pred,
                sig.paper_threshold_m,
                mesh,
                w,
            ),
            MeshScore::of(
                &format!("network < {} m (safety threshold)", sig.safety_threshold_m),
                &pred,
                sig.safety_threshold_m,
                mesh,
                w,
            ),
            MeshScore::of("exact axis < 0.2 m", &data.axis, 0.2, mesh, w),
            MeshScore::of(
                &format!("exact capsule surface < {w} m"),
                &data.surface,
                w,
                mesh,
                w,
            ),
        ];
        println!("scored by the mesh: a warning is due where the mesh surface clearance < {w} m");
        println!(
            "{:<40} {:>8} {:>8} {:>8} {:>9} {:>9}",
            "rule", "tp", "fp", "fn", "recall", "precision"
        );
        for r in &rules {
            let s = &r.warning;
            println!(
                "{:<40} {:>8} {:>8} {:>8} {:>8.2}% {:>8.2}%",
                r.rule,
                s.tp,
                s.fp,
                s.fn_,
                100.0 * s.recall,
                100.0 * s.precision
            );
        }
        Ok(ByMesh {
            mesh_warn_m: w,
            rules,
        })
    });
    let by_mesh = by_mesh.transpose()?;
    if let Some(path) = &args.json {
        let out = Output {
            model: &sig.id,
            encoding: sig.encoding.name(),
            data: args.data.display().to_string(),
            seconds,
            threshold_for_recall: needed,
            recall_target: args.recall,
            report: &report,
            by_mesh,
        };
        let text = serde_json::to_string_pretty(&out)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[derive(Parser)]
    struct Cli<A: clap::Args> {
        #[command(flatten)]
        args: A,
    }

    fn parse<A: clap::Args>(args: &[&str]) -> A {
        Cli::<A>::parse_from(std::iter::once("clearance").chain(args.iter().copied())).args
    }

    #[test]
    fn datagen_then_eval_then_importance_with_the_shipped_model() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("set");
        let data_s = data.to_str().unwrap();
        crate::datagen::run(parse(&[
            "--out",
            data_s,
            "--rows",
            "3000",
            "--seed",
            "5",
            "--near-share",
            "0.2",
            "--encodings",
            "fkpoints48,sincos8",
            "--no-progress",
            "--geometry",
            "mesh",
        ]))
        .unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(data.join("metadata.json")).unwrap())
                .unwrap();
        assert_eq!(meta["rows"], 3000);
        assert_eq!(meta["protocol"]["near_share"], 0.2);
        assert!(data.join("features_sincos8.npy").exists());
        assert!(
            meta["mesh_distance_m"]["median"].as_f64().unwrap() > 0.0,
            "{meta}"
        );
        // The mesh labels are the library's, row by row.
        let set = clearance_dataset::Labelled::read(&data, Some(50)).unwrap();
        let mesh = clearance_mesh::MeshScene::default();
        for (i, m) in set.mesh.as_ref().expect("mesh labels").iter().enumerate() {
            let r = set.row(i);
            let base = clearance_kinematics::BasePose::from_xyz_yaw(r[0], r[1], r[2], r[3]);
            let q1: [f64; 7] = std::array::from_fn(|j| r[4 + j]);
            let q2: [f64; 7] = std::array::from_fn(|j| r[11 + j]);
            assert_eq!(*m, mesh.clearance(&q1, &q2, &base).distance, "row {i}");
        }

        let json = dir.path().join("eval.json");
        super::run(parse(&[
            "--data",
            data_s,
            "--json",
            json.to_str().unwrap(),
            "--threads",
            "2",
        ]))
        .unwrap();
        let eval: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(eval["rows"], 3000);
        // The shipped model is a real estimate: far better than predicting the mean.
        assert!(eval["r2"].as_f64().unwrap() > 0.9, "{eval}");
        let at = &eval["at_paper_threshold"];
        let total: u64 = ["tp", "fp", "fn_", "tn"]
            .iter()
            .map(|k| at[k].as_u64().unwrap())
            .sum();
        assert_eq!(total, 3000);
        let rules = eval["by_mesh"]["rules"]
            .as_array()
            .expect("scored by the mesh");
        assert_eq!(rules.len(), 4);
        for r in rules {
            let n: u64 = ["tp", "fp", "fn_", "tn"]
                .iter()
                .map(|k| r[k].as_u64().unwrap())
                .sum();
            assert_eq!(n, 3000, "{r}");
        }
        // The exact axis rule at 0.2 m never misses a 5 cm mesh warning on this set (the
        // uniform protocol's figure in docs/geometry.md: 0 of 200,000).
        assert_eq!(rules[2]["fn_"], 0, "{}", rules[2]);

        let imp = dir.path().join("imp.json");
        crate::importance::run(parse(&[
            "--data",
            data_s,
            "--rows",
            "1000",
            "--json",
            imp.to_str().unwrap(),
        ]))
        .unwrap();
        let imp: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&imp).unwrap()).unwrap();
        let cols = imp["columns"].as_array().unwrap();
        assert_eq!(cols.len(), 18);
        let drop = |name: &str| {
            cols.iter().find(|c| c["column"] == name).unwrap()["drop_in_r2"]
                .as_f64()
                .unwrap()
        };
        // q7 moves no model point; the shoulder joints matter (the paper's finding).
        assert!(drop("r1_q7").abs() < 1e-9, "{imp}");
        assert!(drop("r1_q1") > 0.1 && drop("r2_q2") > 0.1, "{imp}");
    }

    #[test]
    fn the_mesh_threshold_is_the_alerts() {
        assert_eq!(super::MESH_WARN_M, clearance_alert::DEFAULT_WARN_MESH_M);
    }

    #[test]
    fn missing_dataset_is_named() {
        let err = super::run(parse(&["--data", "/nonexistent/set"])).unwrap_err();
        assert!(
            format!("{err:#}").contains("/nonexistent/set/inputs.npy"),
            "{err:#}"
        );
    }
}
