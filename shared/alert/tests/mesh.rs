//! The mesh rule: `mesh_below` below `warn_mesh_m` on samples that carry a mesh clearance, with
//! hysteresis to `clear_mesh_m` and the warning hold; it only raises; samples without one leave
//! it silent; 0 turns it off; the decision and the event log carry the mesh clearance.

use clearance_alert::{
    replay, AlertConfig, AlertState, AnalyticalInput, NeuralInput, OfflineSample, Policy, Reasons,
};
use AlertState::{Fault, Safe, Warning};

mod common;
use common::{config, sample, MS};

/// Samples seq = first.. with the axis far (0.5 m) and the given mesh clearances.
fn states(p: &mut Policy, first: u64, meshes: &[Option<f64>]) -> Vec<AlertState> {
    meshes
        .iter()
        .enumerate()
        .map(|(i, &m)| {
            let seq = first + i as u64;
            p.on_analytical_with_mesh(sample(seq, 0.5), None, m, seq * MS + 100_000)
                .state
        })
        .collect()
}

fn safe_policy(config: AlertConfig) -> Policy {
    let mut p = Policy::new(config, 0);
    assert_eq!(states(&mut p, 1, &[Some(0.3); 2]), [Fault, Safe]);
    p.take_transitions();
    p
}

#[test]
fn default_threshold_is_five_centimetres_with_the_axis_band() {
    let c = AlertConfig::default();
    assert_eq!(c.warn_mesh_m, 0.05);
    let (warn, clear) = c.mesh_levels().unwrap();
    assert_eq!(warn, 0.05);
    assert!((clear - 0.07).abs() < 1e-12);
}

#[test]
fn warns_below_the_threshold_with_hysteresis_and_hold() {
    let mut p = safe_policy(config());
    // 0.051 is clear; 0.049 warns though the axis distance is 0.5 m; 0.06 stays (below the
    // clearing level 0.07); 0.071 clears the reason, and the hold keeps WARNING for 3 samples.
    let got = states(
        &mut p,
        3,
        &[
            Some(0.051),
            Some(0.049),
            Some(0.06),
            Some(0.069),
            Some(0.071),
            Some(0.3),
            Some(0.3),
            Some(0.3),
        ],
    );
    assert_eq!(
        got,
        [Safe, Warning, Warning, Warning, Warning, Warning, Safe, Safe]
    );
    let d = p.last_decision();
    assert_eq!(d.mesh_m, Some(0.3));
    let t = p.take_transitions();
    assert_eq!(t.len(), 2);
    assert_eq!((t[0].seq, t[0].to), (4, Warning));
    assert!(t[0].reasons.contains(&"mesh_below"), "{:?}", t[0].reasons);
    assert_eq!(t[0].mesh_m, Some(0.049));
    assert_eq!((t[1].seq, t[1].to), (9, Safe));
}

#[test]
fn a_penetration_warns_and_the_rule_only_raises() {
    let mut p = safe_policy(config());
    let d = p.on_analytical_with_mesh(sample(3, 0.5), None, Some(-0.012), 3 * MS + 100_000);
    assert_eq!(d.state, Warning);
    assert!(d.active.contains(Reasons::MESH_BELOW));
    assert!(!d.active.contains(Reasons::AXIS_BELOW));
    // The axis rule still warns with a clear mesh: the rules add up.
    let mut p = safe_policy(config());
    let d = p.on_analytical_with_mesh(sample(3, 0.15), None, Some(0.2), 3 * MS + 100_000);
    assert_eq!(d.state, Warning);
    assert!(d.active.contains(Reasons::AXIS_BELOW) && !d.active.contains(Reasons::MESH_BELOW));
}

#[test]
fn samples_without_a_mesh_or_with_the_rule_off_leave_it_silent() {
    let mut p = safe_policy(config());
    assert_eq!(states(&mut p, 3, &[None, None]), [Safe, Safe]);
    assert_eq!(p.last_decision().mesh_m, None);
    // A non-finite mesh never reaches the policy from the distance stage (COMPUTE_FAILED);
    // here it judges nothing.
    assert_eq!(states(&mut p, 5, &[Some(f64::NAN)]), [Safe]);
    let off = AlertConfig {
        warn_mesh_m: 0.0,
        ..config()
    };
    let mut p = safe_policy(off);
    assert_eq!(states(&mut p, 3, &[Some(-0.05), Some(0.0)]), [Safe, Safe]);
    // An invalid sample is a FAULT whatever its mesh says.
    let mut p = safe_policy(config());
    let bad = AnalyticalInput {
        valid: false,
        ..sample(3, 0.5)
    };
    let d = p.on_analytical_with_mesh(bad, None, Some(0.01), 3 * MS + 100_000);
    assert_eq!(d.state, Fault);
    assert!(!d.active.contains(Reasons::MESH_BELOW));
}

#[test]
fn a_fused_neural_estimate_keeps_the_mesh_reason() {
    let cfg = AlertConfig {
        use_neural: true,
        ..config()
    };
    let neural = |seq: u64| NeuralInput {
        seq,
        t_acquired_ns: seq * MS,
        distance_m: 0.5,
        valid: true,
        extrapolated: None,
        pairs: clearance_alert::NeuralPairs::NONE,
    };
    let mut p = Policy::new(cfg, 0);
    for seq in 1..=2 {
        p.on_analytical_with_mesh(sample(seq, 0.5), None, Some(0.3), seq * MS + 100_000);
        p.on_neural(neural(seq), seq * MS + 200_000);
    }
    assert_eq!(p.state(), Safe);
    // The analytical decision is provisional until the neural estimate of its seq arrives;
    // deciding again with it keeps the mesh reason (the pending sample carries its mesh).
    let d = p.on_analytical_with_mesh(sample(3, 0.5), None, Some(0.02), 3 * MS + 100_000);
    assert!(d.provisional && d.state == Warning);
    assert_eq!(
        p.on_neural(neural(3), 3 * MS + 200_000),
        None,
        "raised nothing"
    );
    let last = p.last_decision();
    assert!(!last.provisional && last.state == Warning);
    assert!(
        last.active.contains(Reasons::MESH_BELOW),
        "{:?}",
        last.active
    );
    assert_eq!(last.mesh_m, Some(0.02));
}

#[test]
fn offline_replay_uses_the_mesh() {
    let samples: Vec<OfflineSample> = (1..=6)
        .map(|seq| {
            let m = if seq == 4 { 0.01 } else { 0.3 };
            OfflineSample::analytical(sample(seq, 0.5)).with_mesh(Some(m))
        })
        .collect();
    let (decisions, transitions) = replay(&config(), &samples);
    let states: Vec<AlertState> = decisions.iter().map(|d| d.state).collect();
    assert_eq!(states, [Fault, Safe, Safe, Warning, Warning, Warning]);
    assert_eq!(transitions.last().map(|t| t.mesh_m), Some(Some(0.01)));
}
