//! Cost of the mesh clearance per sample on the embedded scenarios (what the distance stage
//! pays with `[distance] mesh = true`, with its data in the cache: in the running pipeline the
//! other stages evict it between samples). Wall time per call; run it on an idle machine.
//!   cargo run --release -p clearance-distance --example mesh_scenario_cost [-- SCENARIO.toml ...]

use clearance_kinematics::BasePose;
use clearance_mesh::MeshScene;
use clearance_scenario::Scenario;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios");
    let mut paths: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if paths.is_empty() {
        for name in [
            "approach",
            "fast_approach",
            "sweep",
            "threshold_crossing",
            "random_walk",
        ] {
            paths.push(dir.join(format!("{name}.toml")));
        }
    }
    let scene = MeshScene::default();
    println!(
        "mesh clearance per sample, vision bracelets, no tools, wall time (load average {}):",
        load_average()
    );
    for path in &paths {
        let scenario = Scenario::load(path)?;
        let states: Vec<_> = scenario.run(1).collect();
        let configs: Vec<_> = states
            .iter()
            .map(|s| (s.q1(), s.q2(), BasePose::from(s.bases[1])))
            .collect();
        // Warm-up: the embedded hulls are decoded on first use.
        black_box(scene.clearance(&configs[0].0, &configs[0].1, &configs[0].2));
        let mut ns: Vec<f64> = configs
            .iter()
            .map(|(q1, q2, base)| {
                let t = Instant::now();
                black_box(scene.clearance(black_box(q1), black_box(q2), black_box(base)));
                t.elapsed().as_nanos() as f64
            })
            .collect();
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("?");
        ns.sort_by(f64::total_cmp);
        let q = |p: f64| ns[((ns.len() as f64 * p) as usize).min(ns.len() - 1)] / 1e3;
        let mean = ns.iter().sum::<f64>() / ns.len() as f64 / 1e3;
        println!(
            "  {name:<20} {} samples: mean {mean:.2} us, p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us",
            ns.len(),
            q(0.5),
            q(0.99),
            q(0.999),
            ns[ns.len() - 1] / 1e3
        );
    }
    Ok(())
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}
