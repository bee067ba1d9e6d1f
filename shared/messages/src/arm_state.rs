//! ArmState: what acquire publishes, the joint feedback of two to four arms and the pose of
//! every arm's base in arm 1's base frame (the world).

pub mod source_error;

use crate::limits::{check_limits, velocities_plausible};
use crate::reason;
use crate::stamps::Stamps;
use crate::{JOINTS, MAX_ARMS};
use iceoryx2::prelude::*;

/// Where a sample came from.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceKind {
    Mock = 1,
    Replay = 2,
    Kortex = 3,
    /// ROS 2 JointState and tf (acquire's `ros2` backend).
    Ros2 = 4,
}

impl SourceKind {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(SourceKind::Mock),
            2 => Some(SourceKind::Replay),
            3 => Some(SourceKind::Kortex),
            4 => Some(SourceKind::Ros2),
            _ => None,
        }
    }

    /// The name used in recordings ("mock", "replay", "kortex", "ros2"; "unknown" for any other byte).
    pub fn name_of(v: u8) -> &'static str {
        match Self::from_u8(v) {
            Some(SourceKind::Mock) => "mock",
            Some(SourceKind::Replay) => "replay",
            Some(SourceKind::Kortex) => "kortex",
            Some(SourceKind::Ros2) => "ros2",
            None => "unknown",
        }
    }

    /// The kind a recording names (the inverse of [`SourceKind::name_of`]).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "mock" => Some(SourceKind::Mock),
            "replay" => Some(SourceKind::Replay),
            "kortex" => Some(SourceKind::Kortex),
            "ros2" => Some(SourceKind::Ros2),
            _ => None,
        }
    }
}

/// A rigid transform: a position and the columns of a rotation matrix (the frame's x, y and z
/// axes expressed in the parent frame), the layout of `clearance_kinematics::BasePose` (the two convert
/// with `From`, in clearance-kinematics).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::RigidTransform")]
pub struct RigidTransform {
    pub position: [f64; 3],
    pub axes: [[f64; 3]; 3],
}

impl RigidTransform {
    pub const IDENTITY: RigidTransform = RigidTransform {
        position: [0.0; 3],
        axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// Finite, orthonormal columns (within 1e-6) and a right-handed frame.
    pub fn is_rigid(&self) -> bool {
        let finite = self
            .position
            .iter()
            .chain(self.axes.iter().flatten())
            .all(|v| v.is_finite());
        if !finite {
            return false;
        }
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let [x, y, z] = &self.axes;
        let unit = [x, y, z].iter().all(|c| (dot(c, c) - 1.0).abs() < 1e-6);
        let orthogonal = dot(x, y).abs() < 1e-6 && dot(y, z).abs() < 1e-6 && dot(x, z).abs() < 1e-6;
        let cross_z = [
            x[1] * y[2] - x[2] * y[1],
            x[2] * y[0] - x[0] * y[2],
            x[0] * y[1] - x[1] * y[0],
        ];
        unit && orthogonal && dot(&cross_z, z) > 0.0
    }
}

/// ArmState validity flags (`ArmState::flags`).
pub mod flags {
    /// Every joint angle of the first `arm_count` arms present and finite.
    pub const JOINTS_VALID: u32 = 1 << 0;
    /// Every joint velocity of those arms present, finite and plausible: within
    /// `limits::VELOCITY_PLAUSIBILITY_FACTOR` times the joint's speed limit
    /// (beyond it a reading is corrupted, not a motion: docs/prediction.md).
    pub const VELOCITIES_VALID: u32 = 1 << 1;
    /// Every base pose (arms 2..) present and a rigid transform.
    pub const BASE_VALID: u32 = 1 << 2;
    /// Every joint within its limit (checked only when JOINTS_VALID).
    pub const IN_LIMITS: u32 = 1 << 3;
    /// What a sample needs for a distance decision.
    pub const USABLE: u32 = JOINTS_VALID | BASE_VALID | IN_LIMITS;
}

/// Joint feedback of `arm_count` arms (2 to [`MAX_ARMS`]) and the pose of every arm's base in
/// arm 1's base frame. The arrays are sized for four arms; entries beyond `arm_count` are
/// ignored by every check and every stage.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::ArmState")]
pub struct ArmState {
    /// From 1, consecutive; carried through every stage.
    pub seq: u64,
    /// CLOCK_MONOTONIC when the sample was acquired (received from the source).
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// The source's own time of the sample (replay: the recorded receive time; hardware: the
    /// feedback timestamp), in ns on the source's clock; 0 = none.
    pub t_source_ns: u64,
    /// Joint angles, arm 1 joints 1..7, then arm 2's, ... (arm k at `7 (k - 1)..7 k`), rad.
    pub q: [f64; MAX_ARMS * JOINTS],
    /// Joint velocities in the same order, rad/s.
    pub dq: [f64; MAX_ARMS * JOINTS],
    /// Every arm's base in arm 1's base frame: `bases[0]` is the identity (arm 1 is the world).
    pub bases: [RigidTransform; MAX_ARMS],
    /// [`SourceKind`] as u8.
    pub source: u8,
    /// Arms in this sample, 2 to [`MAX_ARMS`] (0 from a publisher that never set it reads as
    /// 2: [`ArmState::arms`]).
    pub arm_count: u8,
    /// Bit k: arm k + 1's data is invalid (non-finite or out-of-limit joints, a base that is
    /// not rigid) or the source lost it ([`ArmState::lost_arms`]); set by
    /// [`ArmState::validate`], so that a FAULT can name the arm.
    pub bad_arms: u8,
    /// Bit k: the source has no fresh reading of arm k + 1, its joints or (arms 2..) its base
    /// (kept by [`ArmState::validate`], which folds it into `bad_arms`).
    pub lost_arms: u8,
    /// [`flags`] bits.
    pub flags: u32,
    /// [`crate::reason`] bits; 0 when the sample is valid.
    pub reason: u32,
    /// Ticks of the source so far that were published more than one period late (acquire's
    /// pacer; a late tick is published late, never skipped). Saturates.
    pub late_ticks: u32,
    /// [`source_error`] bits: permanent errors of the hardware source while they last
    /// (login refused, unknown host, wrong firmware); 0 = none.
    pub source_errors: u32,
    /// Bit k: arm k + 1's reading, still served, lags the newest arm's by more than half the
    /// staleness limit (the kortex and ros2 sources): the arm a `stale_input` FAULT of this
    /// sample names (the sample is dated by its oldest reading), before the source stops
    /// serving it and names it in `lost_arms`.
    pub lagging_arms: u8,
    pub _pad_end: [u8; 3],
}

/// When each source's newest data in a sample was received (CLOCK_MONOTONIC ns; 0 = unknown
/// or none): every arm's reading and the base pose. Kept beside a sample for its recording
/// (`t_arm{k}_ns`, `t_base_ns`), not sent with it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SourceTimes {
    /// Arm k + 1's reading.
    pub arms: [u64; MAX_ARMS],
    /// The base pose (the tracker's frame, or the tf transform).
    pub base: u64,
}

impl SourceTimes {
    /// Every source at `t_ns` (a source without times of its own: the sample's).
    pub fn all(t_ns: u64) -> Self {
        SourceTimes {
            arms: [t_ns; MAX_ARMS],
            base: t_ns,
        }
    }
}

impl ArmState {
    /// A two-arm sample with nothing valid yet; fill it and call [`ArmState::validate`].
    pub fn empty(seq: u64, source: SourceKind) -> Self {
        Self::empty_of(seq, source, 2)
    }

    /// A sample of `arms` arms (2 to [`MAX_ARMS`]; clamped) with nothing valid yet.
    pub fn empty_of(seq: u64, source: SourceKind, arms: usize) -> Self {
        ArmState {
            seq,
            t_acquired_ns: 0,
            stamps: Stamps::default(),
            t_source_ns: 0,
            q: [f64::NAN; MAX_ARMS * JOINTS],
            dq: [f64::NAN; MAX_ARMS * JOINTS],
            bases: [RigidTransform::IDENTITY; MAX_ARMS],
            source: source as u8,
            arm_count: arms.clamp(2, MAX_ARMS) as u8,
            bad_arms: 0,
            lost_arms: 0,
            flags: 0,
            reason: reason::JOINTS_NOT_FINITE | reason::BASE_INVALID | reason::VELOCITIES_INVALID,
            late_ticks: 0,
            source_errors: 0,
            lagging_arms: 0,
            _pad_end: [0; 3],
        }
    }

    /// Arms in this sample: `arm_count` within 2..=[`MAX_ARMS`] (an unset 0 is the two arms of
    /// publishers older than the count; a count beyond four is clamped: the arrays end there).
    pub fn arms(&self) -> usize {
        (self.arm_count as usize).clamp(2, MAX_ARMS)
    }

    /// Joint angles of arm `arm` (0-based).
    pub fn joints_of(&self, arm: usize) -> [f64; JOINTS] {
        self.q[arm * JOINTS..(arm + 1) * JOINTS]
            .try_into()
            .expect("7 joints")
    }

    /// Joint velocities of arm `arm` (0-based).
    pub fn velocities_of(&self, arm: usize) -> [f64; JOINTS] {
        self.dq[arm * JOINTS..(arm + 1) * JOINTS]
            .try_into()
            .expect("7 joints")
    }

    pub fn q1(&self) -> [f64; JOINTS] {
        self.joints_of(0)
    }

    pub fn q2(&self) -> [f64; JOINTS] {
        self.joints_of(1)
    }

    /// Arm 2's base in arm 1's frame (the two-arm scene's base).
    pub fn base2(&self) -> RigidTransform {
        self.bases[1]
    }

    /// Set `flags`, `reason` and `bad_arms` from the data of the first `arm_count` arms
    /// (keeping reasons the source already set, such as SOURCE_FAULT, and its `lost_arms`).
    /// `base_present` is false when the source has no base pose for this sample.
    pub fn validate(&mut self, base_present: bool) {
        let n = self.arms();
        let mut f = 0;
        let mut r = self.reason
            & !(reason::JOINTS_NOT_FINITE
                | reason::JOINTS_OUT_OF_LIMITS
                | reason::BASE_INVALID
                | reason::VELOCITIES_INVALID);
        let mut bad = self.lost_arms & ((1u8 << n) - 1);
        let (mut finite, mut in_limits, mut plausible, mut bases_ok) = (true, true, true, true);
        for arm in 0..n {
            let q = self.joints_of(arm);
            let bit = 1u8 << arm;
            if !q.iter().all(|v| v.is_finite()) {
                finite = false;
                bad |= bit;
            } else if check_limits(&q).is_err() {
                in_limits = false;
                bad |= bit;
            }
            plausible &= velocities_plausible(&self.velocities_of(arm));
            if arm > 0 && !(base_present && self.bases[arm].is_rigid()) {
                bases_ok = false;
                // A missing base is the source's, not one arm's; a broken one is that arm's.
                if base_present {
                    bad |= bit;
                }
            }
        }
        if finite {
            f |= flags::JOINTS_VALID;
            if in_limits {
                f |= flags::IN_LIMITS;
            } else {
                r |= reason::JOINTS_OUT_OF_LIMITS;
            }
        } else {
            r |= reason::JOINTS_NOT_FINITE;
        }
        if plausible {
            f |= flags::VELOCITIES_VALID;
        } else {
            r |= reason::VELOCITIES_INVALID;
        }
        if bases_ok {
            f |= flags::BASE_VALID;
        } else {
            r |= reason::BASE_INVALID;
        }
        self.flags = f;
        self.reason = r;
        self.bad_arms = bad;
    }

    /// A copy with flags and reasons recomputed from the data (a consumer's check that does not
    /// trust the publisher's flags; a base the publisher marked missing stays missing).
    pub fn revalidated(&self) -> ArmState {
        let mut s = *self;
        s.validate(self.flags & flags::BASE_VALID != 0);
        s
    }

    /// Usable for a distance decision: joints finite and in limits, base valid, and no
    /// blocking reason.
    pub fn is_valid(&self) -> bool {
        self.flags & flags::USABLE == flags::USABLE && self.reason & reason::BLOCKING == 0
    }

    pub fn source_kind(&self) -> Option<SourceKind> {
        SourceKind::from_u8(self.source)
    }
}
