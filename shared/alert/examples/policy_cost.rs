//! Cost of one policy decision (analytical + neural fused), on the alert stage's sample path.
//! `cargo run --release -p clearance-alert --example policy_cost [samples]`

use clearance_alert::{AlertConfig, AnalyticalInput, NeuralInput, Policy};
use std::time::Instant;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000_000);
    let mut policy = Policy::new(AlertConfig::default(), 0);
    let ms = 1_000_000u64;
    let mut warnings = 0u64;
    for (label, neural_first) in [
        ("neural first", true),
        ("neural second (re-decided)", false),
    ] {
        let start = Instant::now();
        let first = if neural_first { 1 } else { n + 1 };
        for seq in first..first + n {
            // A slow sweep across the 0.2 m threshold.
            let axis = 0.1 + 0.3 * ((seq % 20_000) as f64 / 20_000.0);
            let a = AnalyticalInput {
                seq,
                t_acquired_ns: seq * ms,
                axis_m: axis,
                surface_m: axis - 0.15,
                valid: true,
                link_r1: 3,
                link_r2: 4,
            };
            let nn = NeuralInput {
                seq,
                t_acquired_ns: seq * ms,
                distance_m: axis + 0.01,
                valid: true,
                extrapolated: None,
                pairs: clearance_alert::NeuralPairs::NONE,
            };
            if neural_first {
                policy.on_neural(nn, seq * ms + 100_000);
                policy.on_analytical(a, seq * ms + 200_000);
            } else {
                policy.on_analytical(a, seq * ms + 100_000);
                policy.on_neural(nn, seq * ms + 200_000);
            }
            warnings += policy.take_transitions().len() as u64;
        }
        let per = start.elapsed().as_nanos() as f64 / n as f64;
        println!("{label}: {per:.0} ns per sample ({n} samples)");
    }
    println!("transitions: {warnings}");
}
