//! A manual probe: `cargo run --release -p clearance-ros2 --example probe` inside a network
//! namespace beside tests/python/ros2_peer.py; prints what the ros2 source composes and writes
//! Float64 on /clearance/axis_distance.

use clearance_config::stages::ros2::Ros2SourceConfig;
use clearance_ros2::msg::Float64;
use clearance_ros2::{Context, Qos, Ros2Source};

fn main() {
    tracing_subscriber_init();
    let cfg = Ros2SourceConfig::default();
    let arms = cfg.two_arms().expect("two arms");
    let mut src = Ros2Source::start(&cfg, &arms).expect("start");
    let ctx = Context::from_env().expect("ctx");
    let w = ctx
        .writer::<Float64>("/clearance/axis_distance", Qos::Reliable { depth: 10 })
        .expect("writer");
    for seq in 1..=3000u64 {
        let (s, sourced) = src.next_sample(seq).expect("sample");
        if seq % 500 == 0 {
            println!(
                "seq {seq} valid {} reason {:#x} q1 {:.3} base {:?} stats {:?} t_data {}",
                s.is_valid(),
                s.reason,
                s.q[0],
                s.bases[1].position,
                src.stats,
                sourced.t_data_ns
            );
        }
        let _ = w.write(Float64 { data: seq as f64 }, None);
    }
}

fn tracing_subscriber_init() {}
