//! Mesh clearance per configuration (FK frames, capsule bounds, GJK/EPA on the convex parts),
//! cycling through 1024 uniform configurations; criterion reports the mean. The distribution
//! (p99) comes from `examples/mesh_cost.rs`.

use clearance_bench_micro::{kernel_inputs, KernelInputs};
use clearance_kinematics::Scene;
use clearance_mesh::{Bracelet, MeshScene};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use std::time::Duration;

const N: usize = 1024;

fn mesh(c: &mut Criterion) {
    let KernelInputs { configs, bases, .. } = kernel_inputs(N, 42);
    let mut g = c.benchmark_group("mesh_clearance");
    g.throughput(Throughput::Elements(1));
    for (name, bracelet) in [
        ("vision", Bracelet::Vision),
        ("no_vision", Bracelet::NoVision),
    ] {
        let scene = MeshScene::from_scene(&Scene::default(), [bracelet; 2]);
        let mut i = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % N;
                scene.clearance(black_box(&configs[i].q1), &configs[i].q2, &bases[i])
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    targets = mesh
}
criterion_main!(benches);
