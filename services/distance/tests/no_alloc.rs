//! The per-sample work of fk and distance allocates nothing (a counting global allocator).

use clearance_acquire::Scenario;
use clearance_distance::{DistanceConfig, DistanceStage};
use clearance_fk::{FkConfig, FkStage};
use clearance_messages::ArmState;
use clearance_runtime::Stage;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
    let mut fk = FkStage::new(&FkConfig {
        tool_length_m: [0.3, 0.3],
        ..FkConfig::default()
    });
    let mut distance =
        DistanceStage::new(clearance_distance::link_radii(&DistanceConfig::default()).unwrap());
    let mut sum = 0.0;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for s in &states {
        let g = fk.process(s);
        let c = distance.process(&g);
        sum += c.axis.distance_m;
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(sum.is_finite() && sum > 0.0);
    assert_eq!(after - before, 0, "allocations in 2000 samples");
}
