//! The payload layout is part of the inter-process contract: a change must be deliberate.

use clearance_messages::*;
use std::mem::{align_of, size_of};

#[test]
fn sizes_and_alignment_are_stable() {
    assert_eq!(size_of::<Stamps>(), 40);
    assert_eq!(size_of::<RigidTransform>(), 96);
    assert_eq!(
        size_of::<ArmState>(),
        8 + 8 + 40 + 8 + 112 + 112 + 96 + 16 + 8
    );
    assert_eq!(
        size_of::<ArmGeometry>(),
        8 + 8 + 40 + 432 + 192 + 16 + 432 + 112 + 96
    );
    assert_eq!(size_of::<ClosestPair>(), 64);
    assert_eq!(size_of::<Clearance>(), 8 + 8 + 40 + 128 + 8 + 16 + 64);
    assert_eq!(
        size_of::<NeuralClearance>(),
        8 + 8 + 40 + 8 + 8 + 32 + 8 + 16
    );
    assert_eq!(size_of::<Alert>(), 8 + 8 + 40 + 24 + 16 + 24);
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
    s.q = [0.0; 14];
    s.dq = [0.0; 14];
    s.validate(true);
    assert!(s.is_valid());
    assert_eq!(
        s.flags,
        arm_state::flags::USABLE | arm_state::flags::VELOCITIES_VALID
    );
    assert_eq!(s.reason, 0);

    s.q[3] = f64::NAN;
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.reason, reason::JOINTS_NOT_FINITE);

    s.q[3] = 0.0;
    s.q[8] = 2.5; // robot 2 joint 2, limit 2.24
    s.validate(true);
    assert!(!s.is_valid());
    assert_eq!(s.reason, reason::JOINTS_OUT_OF_LIMITS);

    s.q[8] = 0.0;
    s.validate(false);
    assert_eq!(s.reason, reason::BASE_INVALID);
    s.base2.axes[0] = [2.0, 0.0, 0.0];
    s.validate(true);
    assert_eq!(s.reason, reason::BASE_INVALID);
    s.base2.axes[0] = [-1.0, 0.0, 0.0]; // left-handed
    s.validate(true);
    assert_eq!(s.reason, reason::BASE_INVALID);

    s.base2 = RigidTransform::IDENTITY;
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
