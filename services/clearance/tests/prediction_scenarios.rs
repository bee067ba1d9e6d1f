//! The shipped scenarios with the prediction: their joint velocities give distance rates that
//! are the derivatives of their distances, and on the fast approach the predictive warning
//! fires clearly before the plain one, with no false alarm.

use clearance_alert::{replay, AlertConfig, AlertState, AnalyticalInput, OfflineSample, RateInput};
use clearance_kinematics::{BasePose, Scene};
use clearance_scenario::Scenario;
use std::path::PathBuf;

fn load(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenarios")
        .join(name);
    Scenario::load(&p).unwrap()
}

/// (axis distance, axis rate, closest links) of every sample.
fn series(s: &Scenario) -> Vec<(f64, f64, (u8, u8))> {
    let scene = Scene::default();
    s.run(1)
        .map(|a| {
            assert!(a.is_valid());
            let r = scene.evaluate_rates(
                &a.q1(),
                a.dq[..7].try_into().unwrap(),
                &a.q2(),
                a.dq[7..14].try_into().unwrap(),
                &BasePose::from(a.bases[1]),
            );
            let d = r.distance.axis;
            (d.distance, r.axis_rate, (d.link_a, d.link_b))
        })
        .collect()
}

#[test]
fn scenario_rates_are_the_derivatives_of_their_distances() {
    for name in ["approach.toml", "fast_approach.toml", "sweep.toml"] {
        let s = load(name);
        let dt = 1.0 / s.rate_hz;
        let d = series(&s);
        let (mut checked, mut off) = (0, 0);
        for k in 1..d.len() - 1 {
            // Central differences where the closest pair is the same on both sides.
            if d[k - 1].2 != d[k].2 || d[k + 1].2 != d[k].2 {
                continue;
            }
            let fd = (d[k + 1].0 - d[k - 1].0) / (2.0 * dt);
            checked += 1;
            if (fd - d[k].1).abs() > 1e-4 {
                off += 1;
            }
        }
        // Only the samples at a segment boundary (a sweep starts and stops moving at once:
        // the velocity jumps) may differ.
        assert!(
            checked > d.len() * 9 / 10,
            "{name}: {checked} of {}",
            d.len()
        );
        assert!(off <= 8, "{name}: {off} of {checked} samples off");
    }
}

fn first_warning(s: &Scenario, horizon_ms: u64) -> (u64, Vec<(u64, AlertState)>) {
    let cfg = AlertConfig {
        use_neural: false,
        horizon_ms,
        ..AlertConfig::default()
    };
    let scene = Scene::default();
    let samples: Vec<OfflineSample> = s
        .run(1)
        .map(|a| {
            let r = scene.evaluate_rates(
                &a.q1(),
                a.dq[..7].try_into().unwrap(),
                &a.q2(),
                a.dq[7..14].try_into().unwrap(),
                &BasePose::from(a.bases[1]),
            );
            OfflineSample::analytical(AnalyticalInput {
                seq: a.seq,
                t_acquired_ns: a.seq * 1_000_000,
                axis_m: r.distance.axis.distance,
                surface_m: r.distance.surface.distance,
                valid: true,
                link_r1: r.distance.axis.link_a,
                link_r2: r.distance.axis.link_b,
            })
            .with_rate(Some(RateInput {
                axis_m_s: r.axis_rate,
                surface_m_s: r.surface_rate,
            }))
        })
        .collect();
    let (_, log) = replay(&cfg, &samples);
    let entries: Vec<(u64, AlertState)> = log.iter().map(|t| (t.seq, t.to)).collect();
    let first = log
        .iter()
        .find(|t| t.to == AlertState::Warning)
        .map(|t| t.seq)
        .expect("a warning");
    (first, entries)
}

#[test]
fn the_fast_approach_warns_clearly_before_the_threshold_and_only_once() {
    let s = load("fast_approach.toml");
    let d = series(&s);
    let below = d.iter().position(|x| x.0 < 0.2).unwrap() as u64 + 1;
    let closing = -d[below as usize - 1].1;
    assert!(
        closing > 0.6,
        "the arms close fast at the threshold: {closing} m/s"
    );
    let (plain, plain_log) = first_warning(&s, 0);
    let (predictive, log) = first_warning(&s, AlertConfig::default().horizon_ms);
    assert_eq!(
        plain, below,
        "the plain warning fires at the first sample below 0.2 m"
    );
    let lead = plain - predictive;
    assert!(
        lead >= 100,
        "the predictive warning leads by {lead} ms (closing at {closing} m/s)"
    );
    // One WARNING episode each: the prediction adds no second one (no false alarm).
    let warnings =
        |l: &[(u64, AlertState)]| l.iter().filter(|t| t.1 == AlertState::Warning).count();
    assert_eq!((warnings(&plain_log), warnings(&log)), (1, 1), "{log:?}");
}
