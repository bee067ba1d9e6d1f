//! The kernels of benches/kernels.rs timed by the thread's CPU clock instead of the wall clock:
//! on a machine shared with other jobs the wall clock also counts the time the thread waited
//! for a core, its CPU time does not. Prints the median of 7 repeats in ns per configuration.
//!   cargo run --release -p clearance-bench-micro --example cpu_time

use clearance_bench_micro::{arms_configs, kernel_inputs, KernelInputs};
use clearance_geometry::{arm_distance, arm_distance_rate_points, axis_distance, LinkRadii};
use clearance_kinematics::{
    axis_distance_batch, distance_batch, distance_rate_batch, forward, forward_velocity, ArmsScene,
    AxisRow, BasePose, DistanceRateRow, DistanceRow, MotionRow, Scene, MAX_ARMS,
};
use rand::{Rng, SeedableRng};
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

/// Median CPU ns per configuration of `f`, which evaluates `per_call` configurations.
fn measure(name: &str, per_call: usize, mut f: impl FnMut()) {
    let calls = (2_000_000 / per_call).max(1);
    for _ in 0..calls / 10 {
        f(); // warm up
    }
    let mut samples: Vec<f64> = (0..7)
        .map(|_| {
            let start = thread_cpu_ns();
            for _ in 0..calls {
                f();
            }
            (thread_cpu_ns() - start) as f64 / (calls * per_call) as f64
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    println!("{name:<40} {:>8.1} ns per configuration", samples[3]);
}

fn main() {
    const N: usize = 1024;
    let KernelInputs {
        configs,
        bases,
        chains,
    } = kernel_inputs(N, 42);
    let scene = Scene::default();
    let mut k = 0;
    let mut next = move || {
        k = (k + 1) % N;
        k
    };
    measure("fk_both_arms", 1, || {
        let i = next();
        black_box((
            forward(black_box(&configs[i].q1), &BasePose::IDENTITY),
            forward(black_box(&configs[i].q2), &bases[i]),
        ));
    });
    measure("axis_distance_given_points", 1, || {
        let (a, b) = &chains[next()];
        black_box(axis_distance(black_box(a), black_box(b)));
    });
    measure("axis_and_surface_distance_given_points", 1, || {
        let (a, b) = &chains[next()];
        black_box(arm_distance(
            black_box(a),
            black_box(b),
            &LinkRadii::GEN3,
            &LinkRadii::GEN3,
        ));
    });
    measure("fk_plus_axis_distance_scalar", 1, || {
        let i = next();
        black_box(scene.axis_distance(black_box(&configs[i].q1), &configs[i].q2, &bases[i]));
    });
    measure("fk_plus_axis_and_surface_scalar", 1, || {
        let i = next();
        black_box(scene.evaluate(black_box(&configs[i].q1), &configs[i].q2, &bases[i]));
    });
    let mut out = vec![DistanceRow::default(); N];
    measure("batch_fk_plus_axis_and_surface", N, || {
        distance_batch(&scene, black_box(&configs), &mut out);
        black_box(&out);
    });
    let mut axis_out = vec![AxisRow::default(); N];
    measure("batch_fk_plus_axis", N, || {
        axis_distance_batch(&scene, black_box(&configs), &mut axis_out);
        black_box(&axis_out);
    });

    // Two to four arms (issue 24): every arm's FK and every pair's axis and surface distance
    // with witnesses, the scalar N-arm scene; the target for four arms (six pairs) is at most
    // 6 x two arms.
    let arms_scene = ArmsScene::default();
    for count in 2..=MAX_ARMS {
        let inputs = arms_configs(N, count, 44);
        measure(&format!("arms_{count}_fk_plus_every_pair"), 1, || {
            black_box(arms_scene.evaluate(black_box(&inputs[next()])));
        });
    }

    // The same with joint velocities: point velocities and the rates of both distances
    // (docs/prediction.md; the budget is 1.5 x the kernels above).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43);
    let motions: Vec<MotionRow> = configs
        .iter()
        .map(|c| MotionRow {
            config: *c,
            dq1: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
            dq2: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
        })
        .collect();
    let moving: Vec<_> = motions
        .iter()
        .zip(&bases)
        .map(|(m, b)| {
            let a = forward_velocity(&m.config.q1, &m.dq1, &BasePose::IDENTITY);
            let z = forward_velocity(&m.config.q2, &m.dq2, b);
            (a.points, a.velocities, z.points, z.velocities)
        })
        .collect();
    measure("fk_with_velocities_both_arms", 1, || {
        let i = next();
        let m = &motions[i];
        black_box((
            forward_velocity(black_box(&m.config.q1), &m.dq1, &BasePose::IDENTITY),
            forward_velocity(black_box(&m.config.q2), &m.dq2, &bases[i]),
        ));
    });
    measure("axis_and_surface_with_rates_given_points", 1, || {
        let (a, va, b, vb) = &moving[next()];
        black_box(arm_distance_rate_points(
            black_box(a),
            va,
            black_box(b),
            vb,
            &LinkRadii::GEN3,
            &LinkRadii::GEN3,
        ));
    });
    measure("fk_plus_axis_and_surface_with_rates", 1, || {
        let i = next();
        let m = &motions[i];
        black_box(scene.evaluate_rates(
            black_box(&m.config.q1),
            &m.dq1,
            &m.config.q2,
            &m.dq2,
            &bases[i],
        ));
    });
    let mut rate_out = vec![DistanceRateRow::default(); N];
    measure("batch_fk_plus_axis_and_surface_with_rates", N, || {
        distance_rate_batch(&scene, black_box(&motions), &mut rate_out);
        black_box(&rate_out);
    });
}
