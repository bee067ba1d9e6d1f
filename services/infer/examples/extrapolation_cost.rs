//! The cost of the neural prediction in the infer stage: `InferStage::process` without the
//! extrapolated estimate, with it as two single-row calls, and with it as one two-row call.
//!
//! `cargo run --release -p clearance-infer --example extrapolation_cost [-- --paced-calls N]`
//!
//! - back to back: thread CPU time per call over 2,000 samples of the random walk, the three
//!   variants interleaved, median of 7 repeats (the machine's load moves it little);
//! - paced: one call per millisecond with the thread asleep in between, as in the pipeline
//!   (cold caches), wall time of each call, p50 / p99 over N calls per variant (default 2,000),
//!   the variants interleaved in rounds of 100.

use clearance_infer::{InferConfig, InferStage, PairEvaluation};
use clearance_messages::ArmState;
use clearance_runtime::Stage;
use clearance_scenario::Scenario;
use std::hint::black_box;
use std::time::{Duration, Instant};

// As the infer binary: tract allocates on every call (see src/main.rs).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime fills the struct we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let paced_calls: usize = std::env::args()
        .skip_while(|a| a != "--paced-calls")
        .nth(1)
        .map_or(2000, |v| v.parse().expect("--paced-calls N"));
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios/random_walk.toml");
    let states: Vec<ArmState> = Scenario::load(&path).unwrap().run(1).take(2000).collect();
    let load = || {
        InferStage::load(
            &InferConfig::default(),
            &clearance_neural::default_model_path(),
        )
        .unwrap()
    };
    let mut variants: Vec<(&str, InferStage)> = vec![
        ("current configuration only", load().with_horizon_ms(0)),
        (
            "+ extrapolated, two single-row calls",
            load().with_pair_evaluation(PairEvaluation::Separate),
        ),
        (
            "+ extrapolated, one two-row call",
            load().with_pair_evaluation(PairEvaluation::Batched),
        ),
    ];
    // Warm up every plan.
    for (_, v) in variants.iter_mut() {
        for s in states.iter().take(200) {
            black_box(v.process(s));
        }
    }

    let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    for _ in 0..7 {
        for (i, (_, v)) in variants.iter_mut().enumerate() {
            let t0 = thread_cpu_ns();
            for s in &states {
                black_box(v.process(black_box(s)));
            }
            cpu[i].push((thread_cpu_ns() - t0) as f64 / states.len() as f64 / 1000.0);
        }
    }

    let mut paced: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    let rounds = paced_calls.div_ceil(100);
    let mut k = 0;
    for _ in 0..rounds {
        for (i, (_, v)) in variants.iter_mut().enumerate() {
            for _ in 0..100 {
                std::thread::sleep(Duration::from_millis(1));
                let s = &states[k % states.len()];
                k += 1;
                let t0 = Instant::now();
                black_box(v.process(black_box(s)));
                paced[i].push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
    }

    println!(
        "{:<40} {:>22} {:>18} {:>18}",
        "infer process()", "back to back CPU µs", "paced p50 µs", "paced p99 µs"
    );
    for (i, (name, _)) in variants.iter().enumerate() {
        let med = percentile(&mut cpu[i], 0.5);
        let p50 = percentile(&mut paced[i], 0.5);
        let p99 = percentile(&mut paced[i], 0.99);
        println!("{name:<40} {med:>22.1} {p50:>18.1} {p99:>18.1}");
    }
    println!(
        "(back to back: median of 7 repeats over {} samples; paced: {} calls per variant, one per ms)",
        states.len(),
        paced[0].len()
    );
}
