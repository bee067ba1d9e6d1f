//! Kernels per configuration: forward kinematics, distances given points, FK plus distance on
//! the scalar path, and the SIMD batch path. Inputs cycle through 1024 uniform configurations
//! so that branch prediction cannot learn one case.

use clearance_bench_micro::{kernel_inputs, KernelInputs};
use clearance_geometry::{arm_distance, axis_distance, LinkRadii};
use clearance_kinematics::{
    axis_distance_batch, distance_batch, distance_rate_batch, forward, AxisRow, BasePose,
    DistanceRateRow, DistanceRow, MotionRow, Scene,
};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use std::time::Duration;

const N: usize = 1024;

fn kernels(c: &mut Criterion) {
    let KernelInputs {
        configs,
        bases,
        chains,
    } = kernel_inputs(N, 42);
    let scene = Scene::default();
    let mut g = c.benchmark_group("per_configuration");
    g.throughput(Throughput::Elements(1));
    let mut i = 0;
    let mut next = move || {
        i = (i + 1) % N;
        i
    };

    g.bench_function("fk_both_arms", |b| {
        b.iter(|| {
            let k = next();
            let r = &configs[k];
            (
                forward(black_box(&r.q1), &BasePose::IDENTITY),
                forward(black_box(&r.q2), &bases[k]),
            )
        })
    });
    g.bench_function("axis_distance_given_points", |b| {
        b.iter(|| {
            let (a, z) = &chains[next()];
            axis_distance(black_box(a), black_box(z))
        })
    });
    g.bench_function("axis_and_surface_distance_given_points", |b| {
        b.iter(|| {
            let (a, z) = &chains[next()];
            arm_distance(
                black_box(a),
                black_box(z),
                &LinkRadii::GEN3,
                &LinkRadii::GEN3,
            )
        })
    });
    g.bench_function("fk_plus_axis_distance_scalar", |b| {
        b.iter(|| {
            let k = next();
            let r = &configs[k];
            scene.axis_distance(black_box(&r.q1), black_box(&r.q2), &bases[k])
        })
    });
    g.bench_function("fk_plus_axis_and_surface_scalar", |b| {
        b.iter(|| {
            let k = next();
            let r = &configs[k];
            scene.evaluate(black_box(&r.q1), black_box(&r.q2), &bases[k])
        })
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43);
    let motions: Vec<MotionRow> = configs
        .iter()
        .map(|c| MotionRow {
            config: *c,
            dq1: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
            dq2: std::array::from_fn(|_| rng.gen_range(-1.3..1.3)),
        })
        .collect();
    g.bench_function("fk_plus_axis_and_surface_with_rates_scalar", |b| {
        b.iter(|| {
            let k = next();
            let m = &motions[k];
            scene.evaluate_rates(
                black_box(&m.config.q1),
                &m.dq1,
                black_box(&m.config.q2),
                &m.dq2,
                &bases[k],
            )
        })
    });
    g.finish();

    let mut g = c.benchmark_group("batch");
    g.throughput(Throughput::Elements(N as u64));
    let mut out = vec![DistanceRow::default(); N];
    g.bench_function("fk_plus_axis_and_surface_1024_configurations", |b| {
        b.iter(|| distance_batch(&scene, black_box(&configs), &mut out))
    });
    let mut rate_out = vec![DistanceRateRow::default(); N];
    g.bench_function(
        "fk_plus_axis_and_surface_with_rates_1024_configurations",
        |b| b.iter(|| distance_rate_batch(&scene, black_box(&motions), &mut rate_out)),
    );
    let mut axis_out = vec![AxisRow::default(); N];
    g.bench_function("fk_plus_axis_1024_configurations", |b| {
        b.iter(|| axis_distance_batch(&scene, black_box(&configs), &mut axis_out))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = kernels
}
criterion_main!(benches);
