//! The simulated Gen3 publishes joint velocities that are the true derivatives of the joint
//! trajectory it publishes: checked on the trajectory the binary plays (the library half) against
//! finite differences of its own positions, after the end of the scenario (standing still), and
//! over the wire (Kortex feedback, degrees as f32) through the client the kortex backend uses.

mod common;

use clearance_hardware::kortex::sim::Trajectory;
use clearance_kinematics::wrap_angle;
use common::Sim;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios")
        .join(name)
}

/// (q, dq) the simulator reports in the middle of sample period `i`.
fn at(t: &dyn Trajectory, rate_hz: f64, i: usize) -> ([f64; 7], [f64; 7]) {
    t.at(Duration::from_secs_f64((i as f64 + 0.5) / rate_hz))
}

/// Every moving, noise-free shipped scenario, both arms (threshold_crossing's angles carry
/// measurement noise, which is not motion; faults.toml holds still and jumps a joint out of
/// range on purpose).
#[test]
fn the_velocities_are_the_derivatives_of_the_positions() {
    for name in [
        "approach.toml",
        "fast_approach.toml",
        "sweep.toml",
        "random_walk.toml",
        "paper.toml",
    ] {
        for arm in [1u8, 2] {
            let traj = clearance_sim_gen3::scenario_arm(&scenario(name), arm).unwrap();
            let (rate, n) = (traj.rate_hz, traj.samples.len());
            let dt = 1.0 / rate;
            let mut errors = Vec::with_capacity(n);
            let mut moving = 0;
            let (mut prev, mut cur) = (at(&traj, rate, 0), at(&traj, rate, 1));
            for i in 1..n - 1 {
                let next = at(&traj, rate, i + 1);
                for j in 0..7 {
                    let (qm, q, qp, v) = (prev.0[j], cur.0[j], next.0[j], cur.1[j]);
                    if !(qm.is_finite() && q.is_finite() && qp.is_finite() && v.is_finite()) {
                        continue;
                    }
                    // At a segment boundary the velocity may jump (a sweep starts moving): the
                    // published velocity is then one of the one-sided derivatives.
                    let back = (q - qm) / dt;
                    let fwd = (qp - q) / dt;
                    let central = (qp - qm) / (2.0 * dt);
                    let err = (v - back)
                        .abs()
                        .min((v - fwd).abs())
                        .min((v - central).abs());
                    assert!(
                        err < 2e-3,
                        "{name} arm {arm} sample {i} joint {}: velocity {v} rad/s, finite differences {back} / {central} / {fwd}",
                        j + 1
                    );
                    errors.push(err);
                    moving += usize::from(v.abs() > 0.05);
                }
                (prev, cur) = (cur, next);
            }
            errors.sort_by(f64::total_cmp);
            let median = errors[errors.len() / 2];
            let p99 = errors[errors.len() * 99 / 100];
            assert!(
                median < 1e-5 && p99 < 5e-4,
                "{name} arm {arm}: median {median}, p99 {p99} rad/s"
            );
            assert!(moving > 100, "{name} arm {arm}: the arm moves ({moving})");
            // After the end the arm stands still where the scenario left it.
            let (q_end, _) = traj.samples[n - 1];
            let (q, dq) = traj.at(Duration::from_secs_f64(n as f64 / rate + 1.0));
            assert_eq!(q, q_end, "{name} arm {arm}");
            assert_eq!(
                dq, [0.0; 7],
                "{name} arm {arm}: held at the end, not moving"
            );
        }
    }
}

/// Over the wire: every feedback's velocities are those of the trajectory sample whose angles it
/// carries (units, sign and pairing through the Kortex encoding and the client's decoding).
#[test]
fn the_feedback_carries_the_velocities_of_its_positions() {
    let path = scenario("fast_approach.toml");
    let sim = Sim::start(&["--scenario", path.to_str().unwrap(), "--arm", "1"]);
    let mut client = sim.client("admin");

    let traj = clearance_sim_gen3::scenario_arm(&path, 1).unwrap();
    let dist = |a: &[f64; 7], b: &[f64; 7]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| wrap_angle(x - y).abs())
            .fold(0.0, f64::max)
    };
    // The scenario moves from 1.0 s to 2.2 s (then holds, then retreats): poll until enough
    // readings of a moving arm came, however slowly this machine runs.
    let deadline = Instant::now() + Duration::from_secs(60);
    let (mut moving, mut readings) = (0, 0);
    while moving < 50 {
        assert!(
            Instant::now() < deadline,
            "{moving} moving readings of {readings}"
        );
        let Ok(r) = client.poll() else { continue };
        readings += 1;
        let d: Vec<f64> = traj.samples.iter().map(|(q, _)| dist(q, &r.q)).collect();
        let nearest = d.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 1e-5,
            "reading {:?} not on the trajectory ({nearest})",
            r.q
        );
        // Among the samples this reading could be (equal angles within the wire's f32 degrees),
        // one has its velocities.
        let matched = traj
            .samples
            .iter()
            .zip(&d)
            .filter(|(_, &di)| di <= nearest + 1e-5)
            .any(|((_, dq), _)| dq.iter().zip(&r.dq).all(|(a, b)| (a - b).abs() < 1e-5));
        assert!(
            matched,
            "reading q {:?} dq {:?}: no sample with these velocities",
            r.q, r.dq
        );
        moving += usize::from(r.dq.iter().any(|v| v.abs() > 0.05));
    }
    drop(sim);
}
