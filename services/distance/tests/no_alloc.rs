//! The per-sample work of fk and distance allocates nothing (a counting global allocator), the
//! mesh clearance included once its EPA buffers have grown (one warm-up pass).

use clearance_distance::{DistanceConfig, DistanceStage};
use clearance_kinematics::GeometryFk;
use clearance_messages::ArmState;
use clearance_runtime::Stage;
use clearance_scenario::Scenario;
use std::alloc::{GlobalAlloc, Layout, System};

struct Counting;

thread_local! {
    /// This thread's allocations (the tests of this file may run in parallel threads).
    static THREAD_ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn fk_and_distance_do_not_allocate_per_sample() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios/random_walk.toml");
    let states: Vec<ArmState> = Scenario::load(&path).unwrap().run(1).take(2000).collect();
    let fk = GeometryFk::new([0.3, 0.3]);
    let mut distance =
        DistanceStage::new(clearance_distance::link_radii(&DistanceConfig::default()).unwrap());
    let mut sum = 0.0;
    let before = THREAD_ALLOCATIONS.with(|c| c.get());
    for s in &states {
        let g = fk.checked(s);
        let c = distance.process(&g);
        sum += c.axis.distance_m;
    }
    let after = THREAD_ALLOCATIONS.with(|c| c.get());
    assert!(sum.is_finite() && sum > 0.0);
    assert_eq!(after - before, 0, "allocations in 2000 samples");
}

#[test]
fn the_mesh_clearance_does_not_allocate_per_sample_once_warm() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios/approach.toml");
    let states: Vec<ArmState> = Scenario::load(&path).unwrap().run(1).collect();
    let fk = GeometryFk::new([0.0; 2]);
    let cfg = DistanceConfig {
        mesh: true,
        ..DistanceConfig::default()
    };
    let mut distance = DistanceStage::from_config(&cfg, &[0.0; 2]).unwrap();
    let geometry: Vec<_> = states.iter().map(|s| fk.geometry(s)).collect();
    let run = |distance: &mut DistanceStage| {
        let (mut sum, mut overlapping) = (0.0, 0);
        for g in &geometry {
            let m = distance.process(g).mesh().expect("mesh").distance_m;
            sum += m;
            overlapping += usize::from(m < 0.0);
        }
        (sum, overlapping)
    };
    let warm = run(&mut distance);
    let before = THREAD_ALLOCATIONS.with(|c| c.get());
    let again = run(&mut distance);
    let after = THREAD_ALLOCATIONS.with(|c| c.get());
    assert_eq!(warm, again, "the same results the second time");
    assert!(
        again.0.is_finite() && again.1 > 0,
        "the approach reaches contact: {again:?}"
    );
    assert_eq!(
        after - before,
        0,
        "allocations in {} samples",
        geometry.len()
    );
}
