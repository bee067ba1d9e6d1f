//! Joint limits of the Gen3 (URDF values, docs/gen3.md). Joints 1, 3, 5 and 7 are continuous.
//! Here because they define a valid [`ArmState`](crate::ArmState) (`IN_LIMITS`,
//! `VELOCITIES_VALID`); clearance-kinematics re-exports them.

use crate::JOINTS;
use std::f64::consts::PI;
use thiserror::Error;

/// Symmetric limit of each joint in radians; `None` for continuous joints.
pub const JOINT_LIMITS: [Option<f64>; JOINTS] =
    [None, Some(2.24), None, Some(2.57), None, Some(2.09), None];

/// The hard velocity limit of each joint (rad/s): MoveIt's limits for the Gen3, 1.33 rad/s for
/// joints 1-4 and 1.16 rad/s for joints 5-7 (docs/gen3.md, "Velocity limits").
pub const JOINT_SPEED_LIMITS: [f64; JOINTS] = [1.33, 1.33, 1.33, 1.33, 1.16, 1.16, 1.16];

/// A measured joint velocity beyond its hard limit times this factor is no motion the arm can
/// make but a corrupted reading (a unit error, a bad frame): the velocities of the sample are
/// then invalid and the prediction unavailable (docs/prediction.md, "Plausible velocities").
pub const VELOCITY_PLAUSIBILITY_FACTOR: f64 = 1.5;

/// Every velocity of `dq` (rad/s) finite and within [`VELOCITY_PLAUSIBILITY_FACTOR`] times its
/// joint's [`JOINT_SPEED_LIMITS`] entry.
pub fn velocities_plausible(dq: &[f64; JOINTS]) -> bool {
    dq.iter()
        .zip(JOINT_SPEED_LIMITS)
        .all(|(v, limit)| v.is_finite() && v.abs() <= limit * VELOCITY_PLAUSIBILITY_FACTOR)
}

/// Angle wrapped into [-pi, pi): the Kortex API reports [0, 360) degrees.
#[inline]
pub fn wrap_angle(q: f64) -> f64 {
    (q + PI).rem_euclid(2.0 * PI) - PI
}

/// A joint outside its range, or an angle that is not a finite number.
#[derive(Clone, Copy, Debug, Error, PartialEq)]
pub enum LimitViolation {
    #[error("joint {joint} is {value} rad, which is not a finite number")]
    NotFinite { joint: usize, value: f64 },
    #[error(
        "joint {joint} is {wrapped:.4} rad ({deg:.2} deg), outside its limit of +/-{limit} rad by {excess:.4} rad ({excess_deg:.2} deg)",
        deg = wrapped.to_degrees(),
        excess_deg = excess.to_degrees()
    )]
    OutOfRange {
        /// 1-based joint number.
        joint: usize,
        /// The angle as given, wrapped into [-pi, pi).
        wrapped: f64,
        limit: f64,
        /// How far beyond the limit, radians.
        excess: f64,
    },
}

/// The first joint of `q` that is not finite or outside its limit.
pub fn check_limits(q: &[f64; JOINTS]) -> Result<(), LimitViolation> {
    for (i, (&value, limit)) in q.iter().zip(JOINT_LIMITS).enumerate() {
        if !value.is_finite() {
            return Err(LimitViolation::NotFinite {
                joint: i + 1,
                value,
            });
        }
        if let Some(limit) = limit {
            let wrapped = wrap_angle(value);
            if wrapped.abs() > limit {
                return Err(LimitViolation::OutOfRange {
                    joint: i + 1,
                    wrapped,
                    limit,
                    excess: wrapped.abs() - limit,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocities_beyond_the_plausibility_bound_are_refused() {
        let mut dq = [0.0; JOINTS];
        assert!(velocities_plausible(&dq));
        for j in 0..JOINTS {
            let bound = JOINT_SPEED_LIMITS[j] * VELOCITY_PLAUSIBILITY_FACTOR;
            dq[j] = -bound;
            assert!(velocities_plausible(&dq), "joint {} at the bound", j + 1);
            dq[j] = bound * 1.0001;
            assert!(
                !velocities_plausible(&dq),
                "joint {} beyond the bound",
                j + 1
            );
            dq[j] = f64::NAN;
            assert!(!velocities_plausible(&dq));
            dq[j] = 0.0;
        }
        // A velocity in deg/s read as rad/s: 57 x.
        dq[1] = 1.0f64.to_degrees();
        assert!(!velocities_plausible(&dq));
    }

    #[test]
    fn wrap_handles_kortex_degrees() {
        assert!((wrap_angle(230f64.to_radians()) - (-130f64).to_radians()).abs() < 1e-12);
        assert!((wrap_angle(-PI) + PI).abs() < 1e-12);
        assert!((wrap_angle(PI) + PI).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn reports_joint_and_excess() {
        let mut q = [0.0; JOINTS];
        assert_eq!(check_limits(&q), Ok(()));
        q[5] = 2.10; // joint 6, the paper's configuration 1
        match check_limits(&q) {
            Err(LimitViolation::OutOfRange { joint, excess, .. }) => {
                assert_eq!(joint, 6);
                assert!((excess - 0.01).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        let msg = check_limits(&q).unwrap_err().to_string();
        assert!(
            msg.contains("joint 6") && msg.contains("0.0100 rad"),
            "{msg}"
        );
        // Continuous joints are never out of range, whatever their representation.
        let q = [10.0, 0.0, -20.0, 0.0, 300.0, 0.0, 1e3];
        assert_eq!(check_limits(&q), Ok(()));
        // 360-degree representation of -130 degrees on joint 4 is inside +/-147.3 degrees.
        let q = [0.0, 0.0, 0.0, 230f64.to_radians(), 0.0, 0.0, 0.0];
        assert_eq!(check_limits(&q), Ok(()));
        let q = [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(matches!(
            check_limits(&q),
            Err(LimitViolation::NotFinite { joint: 2, .. })
        ));
    }
}
