//! Cost of the mesh clearance per configuration on the uniform protocol, each call timed by the
//! thread's CPU clock (robust on a shared machine), with the distribution the cart cares about:
//! p50, p99, p99.9 and max, and how many exact GJK/EPA queries the capsule bounds left.
//!   cargo run --release -p clearance-bench-micro --example mesh_cost [-- CONFIGS [SEED]]

use clearance_bench_micro::uniform_configs;
use clearance_kinematics::BasePose;
use clearance_mesh::MeshScene;
use std::hint::black_box;

fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "CLOCK_THREAD_CPUTIME_ID");
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .map_or(200_000, |a| a.parse().expect("CONFIGS is a count"));
    let seed: u64 = args
        .next()
        .map_or(42, |a| a.parse().expect("SEED is a number"));
    let configs = uniform_configs(n, seed);
    let bases: Vec<BasePose> = configs
        .iter()
        .map(|r| BasePose::from_xyz_yaw(r.base[0], r.base[1], r.base[2], r.base[3]))
        .collect();
    let scene = MeshScene::default();
    // Warm up: the embedded hulls are decoded on first use.
    black_box(scene.clearance(&configs[0].q1, &configs[0].q2, &bases[0]));
    let overhead = {
        let start = thread_cpu_ns();
        for _ in 0..10_000 {
            black_box(thread_cpu_ns());
        }
        (thread_cpu_ns() - start) as f64 / 10_000.0
    };
    // Each configuration timed with the shipped EPA and with parry's own (the code before the
    // bounded EPA), alternating, so that a drift of the machine's load hits both alike.
    let mut ns = Vec::with_capacity(n);
    let mut ns_parry = Vec::with_capacity(n);
    let mut queries = vec![0u64; 256];
    for (c, b) in configs.iter().zip(&bases) {
        let start = thread_cpu_ns();
        let m = scene.clearance(black_box(&c.q1), black_box(&c.q2), black_box(b));
        let end = thread_cpu_ns();
        black_box(m);
        ns.push((end - start) as f64 - overhead);
        if std::env::var_os("MESH_COST_DEBUG").is_some() && (end - start) > 40_000 {
            eprintln!(
                "{:.1} us d {:.4} q {} bodies {}-{}",
                (end - start) as f64 / 1e3,
                m.distance,
                m.exact_queries,
                m.body_a,
                m.body_b
            );
        }
        queries[m.exact_queries as usize] += 1;
        let start = thread_cpu_ns();
        let p = clearance_mesh::gjk::with_parry_epa(|| {
            scene.clearance(black_box(&c.q1), black_box(&c.q2), black_box(b))
        });
        let end = thread_cpu_ns();
        black_box(p);
        ns_parry.push((end - start) as f64 - overhead);
    }
    println!(
        "mesh clearance, {n} uniform configurations (seed {seed}), vision bracelets, no tools, one core, thread CPU time (load average {:.2} at the start):",
        load_average()
    );
    for (name, ns) in [
        ("bounded EPA (shipped)", &mut ns),
        ("parry's EPA (before)", &mut ns_parry),
    ] {
        ns.sort_by(f64::total_cmp);
        let q = |p: f64| ns[((ns.len() as f64 * p) as usize).min(ns.len() - 1)] / 1e3;
        let mean = ns.iter().sum::<f64>() / ns.len() as f64 / 1e3;
        println!(
            "  {name}: mean {mean:.2} us, p50 {:.2} us, p90 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us",
            q(0.5),
            q(0.9),
            q(0.99),
            q(0.999),
            ns[ns.len() - 1] / 1e3
        );
    }
    let total: u64 = queries.iter().sum();
    let mean_q: f64 = queries
        .iter()
        .enumerate()
        .map(|(k, &c)| k as f64 * c as f64)
        .sum::<f64>()
        / total as f64;
    let shown: Vec<String> = queries
        .iter()
        .enumerate()
        .filter(|(_, &c)| c > 0)
        .take(8)
        .map(|(k, &c)| format!("{k}: {:.1} %", 100.0 * c as f64 / total as f64))
        .collect();
    println!(
        "  exact GJK/EPA queries per configuration: mean {mean_q:.2} ({})",
        shown.join(", ")
    );
}

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}
