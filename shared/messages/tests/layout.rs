//! The payload layout is part of the inter-process contract: a change must be deliberate.

use clearance_messages::*;
use std::mem::{align_of, size_of};

#[test]
fn sizes_and_alignment_are_stable() {
    assert_eq!(size_of::<Stamps>(), 40);
    assert_eq!(size_of::<RigidTransform>(), 96);
    // Sized for four arms (six pairs) with a count: arm k's joints at q[7 (k - 1)..].
    assert_eq!((MAX_ARMS, MAX_PAIRS), (4, 6));
    assert_eq!(
        size_of::<ArmState>(),
        8 + 8 + 40 + 8 + 224 + 224 + 4 * 96 + 4 + 16 + 4
    );
    assert_eq!(std::mem::offset_of!(ArmState, dq), 64 + 224);
    assert_eq!(
        size_of::<ArmGeometry>(),
        8 + 8 + 40 + 4 * 216 + 4 * 96 + 8 + 8 + 4 * 216 + 224 + 4 * 96
    );
    assert_eq!(size_of::<ClosestPair>(), 64);
    // The pair's arm numbers took two bytes of the old padding: the two-arm layout is kept.
    assert_eq!(std::mem::offset_of!(ClosestPair, link), 56);
    assert_eq!(std::mem::offset_of!(ClosestPair, arms), 58);
    assert_eq!(size_of::<PairClearance>(), 3 * 64 + 16);
    assert_eq!(
        size_of::<Clearance>(),
        8 + 8 + 40 + 128 + 8 + 16 + 64 + 8 + 6 * 208
    );
    assert_eq!(
        std::mem::offset_of!(Clearance, mesh),
        8 + 8 + 40 + 128 + 8 + 16
    );
    assert_eq!(
        size_of::<NeuralClearance>(),
        8 + 8 + 40 + 8 + 8 + 32 + 8 + 16 + 8 + 2 * 8 * 6
    );
    assert_eq!(size_of::<Alert>(), 8 + 8 + 40 + 24 + 16 + 24 + 8);
    assert_eq!(
        std::mem::offset_of!(Alert, time_to_threshold_s),
        8 + 8 + 40 + 24 + 16 + 16
    );
    assert_eq!(size_of::<StageHealth>(), 88);
    assert_eq!(size_of::<Health>(), 8 + 8 + 40 + 8 + 88 * MAX_STAGES);
    assert_eq!(
        size_of::<RecordStatus>(),
        8 + 8 + 4 + 4 + 4 + 4 + 8 + 4 * 8 * RECORD_TOPICS
    );
    for a in [
        align_of::<ArmState>(),
        align_of::<ArmGeometry>(),
        align_of::<Clearance>(),
        align_of::<NeuralClearance>(),
        align_of::<Alert>(),
        align_of::<Health>(),
        align_of::<RecordStatus>(),
    ] {
        assert_eq!(a, 8);
    }
}

#[test]
fn arm_state_validation_names_what_is_wrong() {
    let mut s = ArmState::empty(1, SourceKind::Mock);
    assert!(!s.is_valid(), "an empty sample is never valid");
    s.q[..14].fill(0.0);
    s.dq[..14].fill(0.0);
    s.validate(true);
    assert!(
        s.is_valid(),
        "two arms: arms 3 and 4 (NaN) are not looked at"
    );
    assert_eq!(
        s.flags,
        arm_state::flags::USABLE | arm_state::flags::VELOCITIES_VALID
    );
    assert_eq!(s.reason, 0);

    s.q[3] = f64::NAN;
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.reason, reason::JOINTS_NOT_FINITE);
    assert_eq!(s.bad_arms, 0b01, "arm 1 named");

    s.q[3] = 0.0;
    s.q[8] = 2.5; // robot 2 joint 2, limit 2.24
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.reason, reason::JOINTS_OUT_OF_LIMITS);
    assert_eq!(s.bad_arms, 0b10, "arm 2 named");

    s.q[8] = 0.0;
    s.validate(false);
    assert_eq!(s.reason, reason::BASE_INVALID);
    s.bases[1].axes[0] = [2.0, 0.0, 0.0];
    s.validate(true);
    assert_eq!(s.reason, reason::BASE_INVALID);
    s.bases[1].axes[0] = [-1.0, 0.0, 0.0]; // left-handed
    s.validate(true);
    assert_eq!(s.reason, reason::BASE_INVALID);

    s.bases[1] = RigidTransform::IDENTITY;
    s.dq[0] = f64::INFINITY;
    s.validate(true);
    assert!(s.is_valid(), "velocities are informational");
    assert_eq!(s.reason, reason::VELOCITIES_INVALID);

    // Finite but beyond the plausibility bound (joint 5 of robot 2: 1.16 rad/s x 1.5): a
    // corrupted reading, invalid like a NaN one; at the bound it is still a motion.
    s.dq[0] = 0.0;
    let bound = clearance_messages::limits::JOINT_SPEED_LIMITS[4]
        * clearance_messages::limits::VELOCITY_PLAUSIBILITY_FACTOR;
    s.dq[11] = -bound;
    s.validate(true);
    assert_eq!(s.reason, 0);
    assert_ne!(s.flags & arm_state::flags::VELOCITIES_VALID, 0);
    s.dq[11] = -bound * 1.001;
    s.validate(true);
    assert!(s.is_valid());
    assert_eq!(s.reason, reason::VELOCITIES_INVALID);
    assert_eq!(s.flags & arm_state::flags::VELOCITIES_VALID, 0);
    s.dq[11] = 0.0;

    // A source fault survives validation.
    assert_eq!(s.bad_arms, 0);
    s.reason |= reason::SOURCE_FAULT;
    s.validate(true);
    assert!(!s.is_valid());
    assert_ne!(s.reason & reason::SOURCE_FAULT, 0);
}

#[test]
fn downstream_validity_is_explicit() {
    let g = ArmGeometry::invalid(3, 10, Stamps::default(), reason::INPUT_STALE);
    assert!(!g.is_valid());
    let mut c = Clearance::invalid(3, 10, Stamps::default(), 0);
    assert!(!c.is_valid(), "no VALID flag, no validity");
    c.flags = geometry::VALID;
    assert!(c.is_valid());
    c.reason = reason::UPSTREAM_DOWN;
    assert!(!c.is_valid());
    let n = NeuralClearance::invalid(1, 1, Stamps::default(), reason::MODEL_FAILED);
    assert!(!n.is_valid());
    assert_eq!(n.model_name(), "");
}

#[test]
fn alert_and_health_enums_fail_safe() {
    let mut a = Alert {
        seq: 1,
        t_acquired_ns: 1,
        stamps: Stamps::default(),
        axis_m: 0.3,
        surface_m: 0.2,
        neural_m: 0.3,
        state: 0,
        priority: 7,
        _pad: [0; 2],
        reason: 0,
        estimates: 0,
        _pad2: 0,
        axis_rate_m_s: f64::NAN,
        predicted_axis_m: f64::NAN,
        time_to_threshold_s: f64::NAN,
        arms: [0; 2],
        links: [0; 2],
        bad_arms: 0,
        _pad3: [0; 3],
    };
    assert_eq!(a.state(), AlertState::Fault);
    assert_eq!(
        a.priority(),
        clearance_messages::alert::priority::HIGH,
        "unknown priority reads as high"
    );
    a.priority = clearance_messages::alert::priority::MEDIUM;
    assert_eq!(a.priority(), clearance_messages::alert::priority::MEDIUM);
    a.state = AlertState::Safe as u8;
    assert_eq!(a.state(), AlertState::Safe);
    a.state = 9;
    assert_eq!(a.state(), AlertState::Fault);

    let mut h = Health::EMPTY;
    h.stages[0] = StageHealth::new("fk");
    h.stages[1] = StageHealth::new("a_stage_name_longer_than_24_bytes");
    h.stage_count = 2;
    assert!(h.stage("fk").is_some());
    assert_eq!(h.stages()[1].name().len(), STAGE_NAME_LEN);
    let fk = h.stage("fk").unwrap();
    assert!(!fk.is_healthy(), "unknown status is not healthy");
    assert_eq!(fk.status(), None);
    h.stages[0].status = StageStatus::Alive as u8;
    assert!(h.stage("fk").unwrap().is_healthy());
    assert_eq!(str_of(&fixed_str::<3>("h€llo")), "h");
}

/// Three and four arms: only the first `arm_count` arms are checked, and the arm that is wrong
/// is named in `bad_arms` (a lost arm too).
#[test]
fn arm_state_of_four_arms_names_the_bad_arm() {
    let mut s = ArmState::empty_of(1, SourceKind::Mock, 3);
    assert_eq!(s.arms(), 3);
    s.q[..21].fill(0.0);
    s.dq[..21].fill(0.0);
    s.bases[2].position = [0.0, 1.0, 0.0];
    s.validate(true);
    assert!(s.is_valid(), "{}", reason::describe(s.reason));
    s.q[14 + 3] = f64::NAN;
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.bad_arms, 0b100);
    assert_eq!(arms_of(s.bad_arms).collect::<Vec<_>>(), [3]);
    s.q[14 + 3] = 0.0;
    s.bases[2].axes[1] = [0.0, 2.0, 0.0];
    s.validate(true);
    assert_eq!((s.reason, s.bad_arms), (reason::BASE_INVALID, 0b100));
    s.bases[2] = RigidTransform::IDENTITY;
    s.arm_count = 4;
    s.validate(true);
    assert_eq!(
        s.reason,
        reason::JOINTS_NOT_FINITE | reason::VELOCITIES_INVALID,
        "arm 4's NaN counts now"
    );
    assert_eq!(s.bad_arms, 0b1000);
    s.q[21..28].fill(0.0);
    s.dq[21..28].fill(0.0);
    s.lost_arms = 0b10;
    s.reason |= reason::SOURCE_FAULT;
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.bad_arms, 0b10, "a lost arm is named and kept");
    assert_eq!(pair_count(4), 6);
    assert_eq!(PAIRS[pair_index(1, 3)], (1, 3));
}
