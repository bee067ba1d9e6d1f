//! How the paper's axis rule, the capsule rule and the mesh rule disagree: every configuration of
//! the uniform protocol (gen3.md) and of every mock scenario (config/scenarios) through the three
//! geometry levels. Prints the tables of docs/geometry.md and writes one CSV per source for
//! scripts/geometry-plots.py.
//!   cargo run --release -p clearance --example geometry_rules -- OUT_DIR [UNIFORM_ROWS [vision|no-vision]]

use clearance_kinematics::{BasePose, Scene, JOINT_LIMITS};
use clearance_mesh::{Bracelet, MeshScene};
use clearance_scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The paper's warning distance, axis to axis.
const AXIS_WARN: f64 = 0.2;
/// The surface clearance the paper's rule stands for: 0.2 m minus two 75 mm radii.
const SURFACE_WARN: f64 = 0.05;

struct Row {
    axis: f64,
    capsule: f64,
    mesh: f64,
    pair: (u8, u8),
}

fn evaluate(q1: &[f64; 7], q2: &[f64; 7], base: &BasePose, scene: &Scene, mesh: &MeshScene) -> Row {
    let d = scene.evaluate(q1, q2, base).distance;
    let m = mesh.clearance(q1, q2, base);
    let pair = (m.body_a.min(m.body_b), m.body_a.max(m.body_b));
    Row {
        axis: d.axis.distance,
        capsule: d.surface.distance,
        mesh: m.distance,
        pair,
    }
}

fn report(name: &str, rows: &[Row], out: &Path) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(out.join(format!("{name}.csv")))?);
    writeln!(
        f,
        "axis_distance_m,surface_distance_m,mesh_distance_m,mesh_body_lo,mesh_body_hi"
    )?;
    for r in rows {
        writeln!(
            f,
            "{:.6},{:.6},{:.6},{},{}",
            r.axis, r.capsule, r.mesh, r.pair.0, r.pair.1
        )?;
    }
    let n = rows.len() as f64;
    let pct = |k: usize| 100.0 * k as f64 / n;
    let axis = |r: &Row| r.axis < AXIS_WARN;
    let capsule = |r: &Row| r.capsule < SURFACE_WARN;
    let mesh = |r: &Row| r.mesh < SURFACE_WARN;
    let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    println!("\n### {name}: {} configurations\n", rows.len());
    println!("| rule | warns | warns, mesh rule silent | silent, mesh rule warns |");
    println!("|---|---|---|---|");
    for (label, rule) in [
        ("axis < 0.2 m (paper)", &axis as &dyn Fn(&Row) -> bool),
        ("capsule surface < 0.05 m", &capsule),
        ("mesh surface < 0.05 m", &mesh),
    ] {
        let w = count(rule);
        let extra = count(&|r| rule(r) && !mesh(r));
        let missed = count(&|r| !rule(r) && mesh(r));
        println!(
            "| {label} | {w} ({:.2} %) | {extra} ({:.2} %) | {missed} ({:.3} %) |",
            pct(w),
            pct(extra),
            pct(missed)
        );
    }
    let contact = count(&|r| r.mesh <= 0.0);
    let contact_missed = count(&|r| r.mesh <= 0.0 && !axis(r));
    println!(
        "\nmesh contact (hulls touch or overlap): {contact}; of them the axis rule is silent on {contact_missed}"
    );
    leaves(rows, "axis", |r| r.axis, AXIS_WARN);
    leaves(rows, "capsule", |r| r.capsule, SURFACE_WARN);
    thresholds(rows);
    let fired: Vec<&Row> = rows.iter().filter(|r| axis(r)).collect();
    pair_table(
        "mesh surface clearance where the axis rule fires (mm), by closest body pair",
        fired,
        10,
    );
    Ok(())
}

/// The configurations at a rule's threshold: within this of it (m).
const AT_THRESHOLD: f64 = 0.005;

/// What a rule leaves (the paper's axis rule, or the capsule rule): the smallest mesh clearance
/// where it is silent (`value >= threshold`), and the mesh clearance at its threshold (`value`
/// within 5 mm of it: the clearance at which the rule lets the arms come before it warns), by
/// closest body pair.
fn leaves(rows: &[Row], rule: &str, value: fn(&Row) -> f64, threshold: f64) {
    let silent = rows.iter().filter(|r| value(r) >= threshold);
    let Some(floor) = silent.min_by(|a, b| a.mesh.total_cmp(&b.mesh)) else {
        return;
    };
    println!(
        "\nsmallest mesh clearance where the {rule} rule is silent ({rule} >= {threshold} m): {:.1} mm ({rule} {:.3} m, bodies {}-{})",
        floor.mesh * 1e3,
        value(floor),
        floor.pair.0,
        floor.pair.1
    );
    let at: Vec<&Row> = rows
        .iter()
        .filter(|r| (value(r) - threshold).abs() < AT_THRESHOLD)
        .collect();
    pair_table(
        &format!(
            "mesh surface clearance the {rule} rule leaves: configurations with {rule} in [{:.3}, {:.3}) m (mm), by closest body pair",
            threshold - AT_THRESHOLD,
            threshold + AT_THRESHOLD
        ),
        at,
        14,
    );
}

/// The distribution of the mesh clearance of `rows` (millimetres): all of them, then the `top`
/// most frequent closest body pairs.
fn pair_table(title: &str, mut rows: Vec<&Row>, top: usize) {
    if rows.is_empty() {
        return;
    }
    rows.sort_by(|a, b| a.mesh.total_cmp(&b.mesh));
    let q = |v: &[&Row], p: f64| v[((v.len() as f64 * p) as usize).min(v.len() - 1)].mesh * 1e3;
    println!("\n{title}:\n");
    println!("| bodies | cases | min | p5 | median | p95 | max |");
    println!("|---|---|---|---|---|---|---|");
    let line = |label: &str, v: &[&Row]| {
        println!(
            "| {label} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} |",
            v.len(),
            q(v, 0.0),
            q(v, 0.05),
            q(v, 0.5),
            q(v, 0.95),
            q(v, 1.0)
        );
    };
    line("all", &rows);
    let mut pairs: Vec<(u8, u8)> = rows.iter().map(|r| r.pair).collect();
    pairs.sort();
    pairs.dedup();
    let mut by_pair: Vec<(usize, (u8, u8))> = pairs
        .iter()
        .map(|p| (rows.iter().filter(|r| r.pair == *p).count(), *p))
        .collect();
    by_pair.sort_by(|a, b| b.cmp(a));
    for (_, p) in by_pair.iter().take(top) {
        let v: Vec<&Row> = rows.iter().copied().filter(|r| r.pair == *p).collect();
        line(&format!("{}-{}", p.0, p.1), &v);
    }
}

/// The mesh rule at several thresholds, alone and added to the paper's axis rule.
fn thresholds(rows: &[Row]) {
    let n = rows.len() as f64;
    let axis_warns = rows.iter().filter(|r| r.axis < AXIS_WARN).count();
    println!("\nmesh threshold (warn_mesh_m) against the paper's axis rule ({axis_warns} axis warnings):\n");
    println!("| warn_mesh_m | mesh rule warns | warns where the axis rule is silent | axis warnings the mesh rule would not give |");
    println!("|---|---|---|---|");
    for t in [0.0, 0.02, 0.03, 0.05, 0.08, 0.10, 0.12] {
        let warns = rows.iter().filter(|r| r.mesh < t).count();
        let added = rows
            .iter()
            .filter(|r| r.mesh < t && r.axis >= AXIS_WARN)
            .count();
        let spared = rows
            .iter()
            .filter(|r| r.mesh >= t && r.axis < AXIS_WARN)
            .count();
        println!(
            "| {t:.2} m | {warns} ({:.2} %) | {added} ({:.3} %) | {spared} ({:.2} %) |",
            100.0 * warns as f64 / n,
            100.0 * added as f64 / n,
            100.0 * spared as f64 / n
        );
    }
}

/// Whether the capsule model (gen3 radii around the DH segments rigid in each body) encloses the
/// hull vertices of every mesh, and the radius of our own enclosing capsule per body.
fn capsule_enclosure() {
    use clearance_geometry::{closest_points, LinkRadii};
    use clearance_mesh::model::dh_segments_in_body;
    println!("\n### capsule model against the hulls\n");
    println!("| mesh | body | gen3 capsules (segment: radius) | hull vertices outside them, max (mm) | bound capsule radius (mm) |");
    println!("|---|---|---|---|---|");
    for h in clearance_mesh::gen3_hulls() {
        let segments = dh_segments_in_body(h.body);
        let r = |s: usize| LinkRadii::GEN3.0[s - 1];
        let outside = h
            .hull
            .points()
            .iter()
            .map(|p| {
                segments
                    .iter()
                    .map(|(s, a, b)| closest_points(a, b, p, p).distance - r(*s))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let caps: Vec<String> = segments
            .iter()
            .map(|(s, _, _)| format!("{s}: {:.0} mm", r(*s) * 1e3))
            .collect();
        println!(
            "| {} | {} | {} | {:+.1} | {:.1} |",
            h.mesh,
            h.body,
            caps.join(", "),
            outside * 1e3,
            h.bound.radius * 1e3
        );
    }
}

fn main() -> anyhow::Result<()> {
    capsule_enclosure();
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "geometry-rules".into()));
    let n: usize = args.next().map_or(Ok(200_000), |a| a.parse())?;
    let bracelet = match args.next().as_deref() {
        None | Some("vision") => Bracelet::Vision,
        Some("no-vision") => Bracelet::NoVision,
        Some(other) => anyhow::bail!("bracelet {other:?}: vision or no-vision"),
    };
    std::fs::create_dir_all(&out)?;
    let scene = Scene::default();
    let mesh = MeshScene::from_scene(&scene, [bracelet; 2]);
    println!("rules: axis < {AXIS_WARN} m; capsule (gen3 radii) and mesh (convex hulls, {bracelet:?} bracelets) surface < {SURFACE_WARN} m");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let rows: Vec<Row> = (0..n)
        .map(|_| {
            let mut q = || -> [f64; 7] {
                std::array::from_fn(|j| {
                    let l = JOINT_LIMITS[j].unwrap_or(PI);
                    rng.gen_range(-l..l)
                })
            };
            let (q1, q2) = (q(), q());
            let base = BasePose::from_xyz_yaw(
                rng.gen_range(0.4..1.2),
                rng.gen_range(-0.4..0.4),
                rng.gen_range(-0.05..0.05),
                rng.gen_range(-PI..PI),
            );
            evaluate(&q1, &q2, &base, &scene, &mesh)
        })
        .collect();
    report("uniform", &rows, &out)?;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .collect();
    files.sort();
    let mut all = Vec::new();
    for path in files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
    {
        let s = Scenario::load(path)?;
        for state in s.run(1) {
            let q1: [f64; 7] = std::array::from_fn(|j| state.q[j]);
            let q2: [f64; 7] = std::array::from_fn(|j| state.q[7 + j]);
            if q1.iter().chain(&q2).any(|v| !v.is_finite()) {
                continue; // fault samples
            }
            all.push(evaluate(
                &q1,
                &q2,
                &BasePose::from(state.bases[1]),
                &scene,
                &mesh,
            ));
        }
    }
    report("scenarios", &all, &out)?;
    Ok(())
}
