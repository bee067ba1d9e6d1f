//! Three and four arms: every pair judged with its own hysteresis, the decision naming the pair
//! (and its links) that raised it, an invalid arm named in a FAULT; one pair is today's policy.

mod common;

use clearance_alert::{bad_arms_words, pair_words, AlertState, PairInput, Policy};
use common::{config, sample, MS};

fn pair(arms: [u8; 2], axis: f64, links: [u8; 2]) -> PairInput {
    PairInput {
        arms,
        axis_m: axis,
        surface_m: axis - 0.15,
        links,
    }
}

/// Three pairs of three arms: `(1,2)`, `(1,3)`, `(2,3)` at these axis distances.
fn step(p: &mut Policy, seq: u64, d: [f64; 3]) -> clearance_alert::Decision {
    let pairs = [
        pair([1, 2], d[0], [7, 7]),
        pair([1, 3], d[1], [6, 7]),
        pair([2, 3], d[2], [5, 8]),
    ];
    p.set_pairs(&pairs, 0);
    let min = d.iter().copied().fold(f64::INFINITY, f64::min);
    p.on_analytical(sample(seq, min), seq * MS + MS / 2)
}

#[test]
fn each_pair_has_its_own_hysteresis_and_the_decision_names_it() {
    let cfg = config();
    let (warn, clear) = (cfg.warn_axis_m, cfg.clear_axis_m);
    let mid = (warn + clear) / 2.0;
    let mut p = Policy::new(cfg.clone(), 0);
    let far = 1.0;
    // The start-up FAULT clears after the fault hold.
    let mut d = step(&mut p, 1, [far; 3]);
    for seq in 2..=5 {
        d = step(&mut p, seq, [far; 3]);
    }
    assert_eq!(d.state, AlertState::Safe);
    // Arms 1 and 3 below the threshold: WARNING about that pair and its links.
    let d = step(&mut p, 6, [far, warn - 0.01, far]);
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!((d.arms, d.link_r1, d.link_r2), ([1, 3], 6, 7));
    assert_eq!(
        pair_words(d.arms, [d.link_r1, d.link_r2]),
        "arm 1 and arm 3, links 6 and 7"
    );
    // Pair (1,3) back inside its hysteresis band, pair (2,3) only there too: (2,3) never
    // latched, so only (1,3) keeps the warning, and the decision still names it although
    // (2,3) is now the closest.
    let d = step(&mut p, 7, [far, mid, mid - 0.001]);
    assert_eq!(d.state, AlertState::Warning);
    assert_eq!(d.arms, [1, 3]);
    // (1,3) clears; (2,3) in the band never warned: the hold runs out, SAFE, about the closest.
    let mut last = None;
    for seq in 8..=12 {
        last = Some(step(&mut p, seq, [far, far, mid - 0.001]));
    }
    let d = last.unwrap();
    assert_eq!(d.state, AlertState::Safe, "{d:?}");
    assert_eq!(d.arms, [2, 3], "SAFE names the closest pair");
    // The minimum alone would have latched: a two-arm policy on the minimum stays in WARNING
    // at seq 7..; the per-pair one does not confuse the pairs.
    let mut t = p.take_transitions();
    t.retain(|t| t.to == AlertState::Warning);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].arms, [1, 3]);
    assert_eq!(t[0].pair, "arm 1 and arm 3, links 6 and 7");
}

#[test]
fn a_bad_arm_is_a_fault_that_names_it() {
    let mut p = Policy::new(config(), 0);
    for seq in 1..=3 {
        step(&mut p, seq, [1.0; 3]);
    }
    p.set_pairs(&[], 0b100);
    let mut bad = sample(4, f64::NAN);
    bad.valid = false;
    let d = p.on_analytical(bad, 4 * MS);
    assert_eq!((d.state, d.bad_arms), (AlertState::Fault, 0b100));
    let t = p.take_transitions();
    assert_eq!(t.last().unwrap().arms_invalid, "arm 3 invalid");
    assert_eq!(bad_arms_words(0b1010), "arms 2 and 4 invalid");
    assert_eq!(
        pair_words([3, 4], [2, 8]),
        "arm 3 and arm 4, links 2 and tool"
    );
}

#[test]
fn without_pairs_the_sample_is_arms_1_and_2() {
    let mut p = Policy::new(config(), 0);
    // Past the start-up FAULT's hold, far; then close with no pairs set: arms 1 and 2.
    for seq in 1..=5 {
        p.on_analytical(sample(seq, 1.0), seq * MS + MS / 2);
    }
    let d = p.on_analytical(sample(6, 0.1), 6 * MS + MS / 2);
    assert_eq!(
        (d.state, d.arms, d.link_r1),
        (AlertState::Warning, [1, 2], 7)
    );
}
