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
    // bounded EPA), in turn, the one that goes first alternating: the second call of a
    // configuration finds its hull data in the cache, and a drift of the machine's load hits
    // both alike.
    let mut ns = Vec::with_capacity(n);
    let mut ns_parry = Vec::with_capacity(n);
    // The shipped EPA's cost by outcome: hulls apart (GJK only) or overlapping (EPA too).
    let (mut apart, mut overlapping) = (Vec::new(), Vec::new());
    // Its work by outcome, summed: configurations, GJK queries and iterations, EPA queries and
    // iterations.
    let mut work = [[0u64; 5]; 2];
    let mut queries = vec![0u64; 256];
    // MESH_COST_COLD=1: the caches flushed before every call, as in the pipeline, where the
    // other stages run between two samples (a buffer larger than the last-level cache share
    // read through, untimed).
    let cold = std::env::var_os("MESH_COST_COLD").is_some();
    let mut flush = vec![0u64; if cold { 4 << 20 } else { 0 }];
    let mut evict = || {
        for (i, v) in flush.iter_mut().enumerate().step_by(8) {
            *v = v.wrapping_add(i as u64);
        }
        black_box(&flush);
    };
    let time = |parry: bool, c: &clearance_kinematics::ConfigRow, b: &BasePose| {
        clearance_mesh::gjk::take_counts();
        let start = thread_cpu_ns();
        let m = if parry {
            clearance_mesh::gjk::with_parry_epa(|| {
                scene.clearance(black_box(&c.q1), black_box(&c.q2), black_box(b))
            })
        } else {
            scene.clearance(black_box(&c.q1), black_box(&c.q2), black_box(b))
        };
        let end = thread_cpu_ns();
        let counts = clearance_mesh::gjk::take_counts();
        (black_box(m), (end - start) as f64 - overhead, counts)
    };
    for (i, (c, b)) in configs.iter().zip(&bases).enumerate() {
        let first_parry = i % 2 == 1;
        if cold {
            evict();
        }
        let (m0, t0, k0) = time(first_parry, c, b);
        if cold {
            evict();
        }
        let (m1, t1, k1) = time(!first_parry, c, b);
        let ((m, t, k), (_, tp, _)) = if first_parry {
            ((m1, t1, k1), (m0, t0, k0))
        } else {
            ((m0, t0, k0), (m1, t1, k1))
        };
        ns.push(t);
        ns_parry.push(tp);
        let w = &mut work[usize::from(m.distance < 0.0)];
        for (s, v) in w.iter_mut().zip([
            1,
            k.gjk_queries,
            k.gjk_iterations,
            k.epa_queries,
            k.epa_iterations,
        ]) {
            *s += v;
        }
        if m.distance < 0.0 {
            overlapping.push(t);
        } else {
            apart.push(t);
        }
        if std::env::var_os("MESH_COST_DEBUG").is_some() && t > 40_000.0 {
            eprintln!(
                "{:.1} us d {:.4} q {} bodies {}-{}",
                t / 1e3,
                m.distance,
                m.exact_queries,
                m.body_a,
                m.body_b
            );
        }
        queries[m.exact_queries as usize] += 1;
    }
    if let Some(k) = std::env::var("MESH_COST_PROFILE_OVERLAP")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        // For a profiler: the overlapping configurations only, k times over.
        let over: Vec<(&clearance_kinematics::ConfigRow, &BasePose)> = configs
            .iter()
            .zip(&bases)
            .filter(|(c, b)| scene.clearance(&c.q1, &c.q2, b).distance < 0.0)
            .collect();
        for _ in 0..k {
            for (c, b) in &over {
                black_box(scene.clearance(black_box(&c.q1), black_box(&c.q2), black_box(b)));
            }
        }
        return;
    }
    println!(
        "mesh clearance, {n} uniform configurations (seed {seed}), vision bracelets, no tools, one core, thread CPU time, caches {} (load average {:.2} at the start):",
        if cold { "flushed before each call" } else { "warm" },
        load_average()
    );
    let share = 100.0 * overlapping.len() as f64 / n as f64;
    let overlapping_name = format!("  of them overlapping ({share:.1} %)");
    for (name, ns) in [
        ("bounded EPA (shipped)", &mut ns),
        ("  of them apart", &mut apart),
        (overlapping_name.as_str(), &mut overlapping),
        ("parry's EPA (before)", &mut ns_parry),
    ] {
        if ns.is_empty() {
            continue;
        }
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
    for (name, w) in ["apart", "overlapping"].iter().zip(&work) {
        let per = |k: usize| w[k] as f64 / w[0].max(1) as f64;
        println!(
            "  {name}: per configuration {:.2} GJK queries ({:.1} iterations each), {:.2} EPA queries ({:.1} iterations each)",
            per(1),
            w[2] as f64 / w[1].max(1) as f64,
            per(3),
            w[4] as f64 / w[3].max(1) as f64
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
