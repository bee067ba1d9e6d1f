//! Per-sample cost of each stage's computation (no IPC): fk, distance, infer.
//! `cargo bench -p clearance-bench-micro --bench stages` (here, not in a stage's crate, because it
//! runs three stages: no stage depends on another)

use clearance_distance::{DistanceConfig, DistanceStage};
use clearance_fk::{FkConfig, FkStage};
use clearance_infer::{InferConfig, InferStage};
use clearance_messages::ArmState;
use clearance_runtime::Stage;
use clearance_scenario::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn stages(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios/random_walk.toml");
    let states: Vec<ArmState> = Scenario::load(&path).unwrap().run(1).take(1024).collect();
    let mut fk = FkStage::new(&FkConfig::default());
    let mut distance =
        DistanceStage::new(clearance_distance::link_radii(&DistanceConfig::default()).unwrap());
    let geometry: Vec<_> = states.iter().map(|s| fk.process(s)).collect();
    let mut infer = InferStage::load(
        &InferConfig::default(),
        &clearance_neural::default_model_path(),
    )
    .unwrap();
    let mut i = 0;
    let mut next = || {
        i = (i + 1) % states.len();
        i
    };
    c.bench_function("fk_stage_process", |b| {
        b.iter(|| black_box(fk.process(black_box(&states[next()]))))
    });
    c.bench_function("distance_stage_process", |b| {
        b.iter(|| black_box(distance.process(black_box(&geometry[next()]))))
    });
    c.bench_function("infer_stage_process", |b| {
        b.iter(|| black_box(infer.process(black_box(&states[next()]))))
    });
}

criterion_group!(benches, stages);
criterion_main!(benches);
