//! Cost of the mesh clearance of two to four arms per configuration (issue 24), each call timed
//! by the thread's CPU clock: the two-arm `MeshScene::clearance` (the anchor), the N-arm path
//! that computes every pair (`ArmsMeshScene::clearance`, before culling) and the minimum-only
//! path that culls pairs (`min_clearance`), the three taken in turn on each configuration (the
//! order rotating, so that cache warmth and a drift of the machine's load hit all alike).
//! Inputs: `arms_configs` (arm 2 by the uniform protocol, arms 3 and 4 the same turned by +-90
//! degrees about arm 1: carts around one table); vision bracelets, no tools.
//!   cargo run --release -p clearance-bench-micro --example arms_mesh_cost [-- CONFIGS [SEED]]

use clearance_bench_micro::arms_configs;
use clearance_kinematics::MAX_ARMS;
use clearance_mesh::{ArmsMeshScene, MeshScene, PairMesh};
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

struct Stats {
    mean: f64,
    p50: f64,
    p99: f64,
    p999: f64,
}

fn stats(ns: &mut [f64]) -> Stats {
    ns.sort_by(f64::total_cmp);
    let q = |p: f64| ns[((ns.len() as f64 * p) as usize).min(ns.len() - 1)] / 1e3;
    Stats {
        mean: ns.iter().sum::<f64>() / ns.len() as f64 / 1e3,
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .map_or(50_000, |a| a.parse().expect("CONFIGS is a count"));
    let seed: u64 = args
        .next()
        .map_or(44, |a| a.parse().expect("SEED is a number"));
    let two = MeshScene::default();
    let arms = ArmsMeshScene::from_two(&two);
    let overhead = {
        let start = thread_cpu_ns();
        for _ in 0..10_000 {
            black_box(thread_cpu_ns());
        }
        (thread_cpu_ns() - start) as f64 / 10_000.0
    };
    println!(
        "mesh clearance of 2 to {MAX_ARMS} arms, {n} configurations per count (seed {seed}), vision bracelets, no tools, one core, thread CPU time (load average {:.2} at the start):",
        load_average()
    );
    let mut anchor = f64::NAN;
    for count in 2..=MAX_ARMS {
        let configs = arms_configs(n, count, seed);
        // Warm up: the embedded hulls are decoded on first use.
        black_box(arms.clearance(&configs[0]).expect("finite"));
        let mut ns = [
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        ];
        let (mut culled, mut pairs) = (0usize, 0usize);
        for (k, c) in configs.iter().enumerate() {
            for turn in 0..3 {
                let which = (k + turn) % 3;
                let start = thread_cpu_ns();
                let min = match which {
                    0 => {
                        black_box(two.clearance(
                            black_box(c.joints(0)),
                            black_box(c.joints(1)),
                            black_box(c.base(1)),
                        ));
                        None
                    }
                    1 => {
                        black_box(arms.clearance(black_box(c)).expect("finite"));
                        None
                    }
                    _ => Some(black_box(arms.min_clearance(black_box(c)).expect("finite"))),
                };
                ns[which].push((thread_cpu_ns() - start) as f64 - overhead);
                if let Some(m) = min {
                    pairs += m.pair_count();
                    culled += m.pairs[..m.pair_count()]
                        .iter()
                        .filter(|p| matches!(p, PairMesh::Culled { .. }))
                        .count();
                }
            }
        }
        let [pair12, every, min] = ns.map(|mut v| stats(&mut v));
        if count == 2 {
            anchor = every.mean;
        }
        let line = |name: &str, s: &Stats| {
            println!(
                "  {count} arms, {name}: mean {:.2} us ({:.2} x two arms), p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us",
                s.mean,
                s.mean / anchor,
                s.p50,
                s.p99,
                s.p999
            );
        };
        line("arms 1-2 by MeshScene::clearance", &pair12);
        line("every pair (ArmsMeshScene::clearance)", &every);
        line("minimum only, culled (min_clearance)", &min);
        println!(
            "  {count} arms: {:.1} % of the pairs culled on the minimum-only path",
            100.0 * culled as f64 / pairs.max(1) as f64
        );
    }
}

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}
