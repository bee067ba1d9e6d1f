//! The shipped scenario files load and do what their comments promise.

use clearance_kinematics::{BasePose, Scene};
use clearance_messages::{reason, ArmState};
use clearance_scenario::Scenario;
use std::path::PathBuf;

fn load(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios")
        .join(name);
    Scenario::load(&p).unwrap()
}

/// Axis distance of every `step`-th sample.
fn distances(s: &Scenario, step: usize) -> Vec<(u64, f64)> {
    let scene = Scene::default();
    s.run(1)
        .step_by(step)
        .filter(ArmState::is_valid)
        .map(|a| {
            let d = scene.axis_distance(&a.q1(), &a.q2(), &BasePose::from(a.base2()));
            (a.seq, d.distance)
        })
        .collect()
}

#[test]
fn approach_goes_well_below_the_threshold_and_back() {
    let s = load("approach.toml");
    assert_eq!(s.len(), 9000);
    let d = distances(&s, 10);
    assert_eq!(d.len(), 900, "every sample valid");
    let min = d.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    assert!(min < 0.1, "{min}");
    assert!(d[0].1 > 0.6 && d.last().unwrap().1 > 0.6);
}

#[test]
fn threshold_crossing_is_slow_and_noisy_around_0_2() {
    let s = load("threshold_crossing.toml");
    let d = distances(&s, 1);
    let min = d.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    let max = d.iter().map(|x| x.1).fold(0.0, f64::max);
    assert!(min < 0.17 && max > 0.23, "{min} {max}");
    // Noise makes the raw signal cross 0.2 m many times: the policy's hysteresis must cope.
    let crossings = d
        .windows(2)
        .filter(|w| (w[0].1 < 0.2) != (w[1].1 < 0.2))
        .count();
    assert!(crossings > 4, "{crossings}");
}

#[test]
fn paper_sweep_walk_and_faults_load() {
    let p = load("paper.toml");
    assert_eq!(p.len(), 20_000);
    let samples: Vec<ArmState> = p.run(1).collect();
    // Configuration 1 (held at samples 1001..2000) has robot 1 joint 6 beyond its limit.
    assert_eq!(samples[1500].reason, reason::JOINTS_OUT_OF_LIMITS);
    assert!(samples[3500].is_valid());
    assert_eq!(load("sweep.toml").len(), 36_000);
    let walk = load("random_walk.toml");
    assert!(walk.run(1).all(|s| s.is_valid()));
    let f = load("faults.toml");
    let bad: Vec<u64> = f.run(1).filter(|s| !s.is_valid()).map(|s| s.seq).collect();
    assert_eq!(bad.len(), 100);
    assert_eq!(
        (bad[0], bad[49], bad[50], bad[99]),
        (2000, 2049, 4000, 4049)
    );
    assert!(f.pause_before(6000).is_some());
}
