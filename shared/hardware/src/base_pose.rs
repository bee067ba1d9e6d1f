//! Robot 2's base in robot 1's base frame from the tracked markers (docs/hardware.md, the seed
//! paper's Eqs. HNDI1, HNDI2, HR12, with the full rotation kept), and the hold that serves the
//! 60 Hz tracker poses to 1 kHz joint samples with a staleness limit.

use crate::ndi::{MarkerPose, PoseProblem, ToolPose};
use clearance_kinematics::BasePose;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::Deserialize;
use thiserror::Error;

/// A marker's fixed pose in its robot's base frame (H_mk^bk), from config.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Marker origin in the base frame, metres.
    pub translation_m: [f64; 3],
    /// Marker orientation in the base frame, unit quaternion w, x, y, z.
    pub quaternion_wxyz: [f64; 4],
}

impl Calibration {
    pub fn isometry(&self) -> Result<Isometry3<f64>, PoseError> {
        iso(self.quaternion_wxyz, self.translation_m)
    }
}

#[derive(Clone, Copy, Debug, Error, PartialEq)]
pub enum PoseError {
    #[error("quaternion {0:?} is not a rotation (norm {1})")]
    NotARotation([f64; 4], f64),
    #[error("non-finite value in pose")]
    NotFinite,
}

fn iso(q: [f64; 4], t: [f64; 3]) -> Result<Isometry3<f64>, PoseError> {
    if q.iter().chain(&t).any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let norm = quat.norm();
    // NDI quaternions are unit to float precision; anything far off is corruption.
    if (norm - 1.0).abs() > 1e-3 {
        return Err(PoseError::NotARotation(q, norm));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    ))
}

/// A tracked marker pose (mm) as an isometry in metres: H_mk^NDI.
pub fn marker_isometry(p: &MarkerPose) -> Result<Isometry3<f64>, PoseError> {
    iso(p.q, p.t_mm.map(|v| v / 1000.0))
}

/// H_b2^b1 = (H_m1^NDI · (H_m1^b1)^-1)^-1 · (H_m2^NDI · (H_m2^b2)^-1).
pub fn base2_in_base1(
    m1_ndi: &Isometry3<f64>,
    m2_ndi: &Isometry3<f64>,
    cal1: &Isometry3<f64>,
    cal2: &Isometry3<f64>,
) -> Isometry3<f64> {
    let b1_ndi = m1_ndi * cal1.inverse();
    let b2_ndi = m2_ndi * cal2.inverse();
    b1_ndi.inverse() * b2_ndi
}

/// Why a joint sample has no valid base pose.
#[derive(Clone, Copy, Debug, Error, PartialEq)]
pub enum BaseInvalid {
    #[error("no tracker frame yet")]
    NoPoseYet,
    #[error("marker of robot {robot} missing")]
    Missing { robot: u8 },
    #[error("marker of robot {robot} out of the tracking volume")]
    OutOfVolume { robot: u8 },
    #[error("marker of robot {robot} disabled")]
    Disabled { robot: u8 },
    #[error("marker of robot {robot}: {error}")]
    BadPose { robot: u8, error: PoseError },
    #[error("newest tracker frame is {age_ms:.1} ms old (limit {limit_ms:.1} ms)")]
    Stale { age_ms: f64, limit_ms: f64 },
}

/// Holds the newest tracker result for the joint samples between tracker frames.
#[derive(Clone, Debug)]
pub struct BasePoseHold {
    cal1: Isometry3<f64>,
    cal2: Isometry3<f64>,
    max_age_ns: u64,
    /// Receive time of the newest tracker frame and what it gave.
    latest: Option<(u64, Result<BasePose, BaseInvalid>)>,
    /// Frames seen / frames that gave no pose.
    pub frames: u64,
    pub invalid_frames: u64,
}

impl BasePoseHold {
    pub fn new(cal1: &Calibration, cal2: &Calibration, max_age_ms: f64) -> Result<Self, PoseError> {
        Ok(BasePoseHold {
            cal1: cal1.isometry()?,
            cal2: cal2.isometry()?,
            max_age_ns: (max_age_ms * 1e6) as u64,
            latest: None,
            frames: 0,
            invalid_frames: 0,
        })
    }

    /// A tracker frame received at `t_receive_ns` with both markers' results. A missing or
    /// out-of-volume marker replaces the held pose: the last good pose is never served past a
    /// frame that says it is no longer valid.
    pub fn update(&mut self, t_receive_ns: u64, m1: &ToolPose, m2: &ToolPose) {
        self.update_robot(t_receive_ns, m1, m2, 2);
    }

    /// [`BasePoseHold::update`] for the base of robot `robot` (its marker `mk`; the reasons name
    /// that robot): the hold of arm 3 or 4 of an N-arm cart layout.
    pub fn update_robot(&mut self, t_receive_ns: u64, m1: &ToolPose, mk: &ToolPose, robot: u8) {
        let marker = |robot: u8, m: &ToolPose| -> Result<Isometry3<f64>, BaseInvalid> {
            match m {
                Ok(p) => marker_isometry(p).map_err(|error| BaseInvalid::BadPose { robot, error }),
                Err(PoseProblem::Missing) => Err(BaseInvalid::Missing { robot }),
                Err(PoseProblem::OutOfVolume) => Err(BaseInvalid::OutOfVolume { robot }),
                Err(PoseProblem::Disabled) => Err(BaseInvalid::Disabled { robot }),
            }
        };
        let result = marker(1, m1).and_then(|a| {
            let b = marker(robot, mk)?;
            Ok(BasePose::from_isometry(&base2_in_base1(
                &a, &b, &self.cal1, &self.cal2,
            )))
        });
        self.frames += 1;
        self.invalid_frames += u64::from(result.is_err());
        self.latest = Some((t_receive_ns, result));
    }

    /// The base pose for a joint sample acquired at `t_ns`.
    pub fn at(&self, t_ns: u64) -> Result<BasePose, BaseInvalid> {
        let Some((t, result)) = &self.latest else {
            return Err(BaseInvalid::NoPoseYet);
        };
        let age = t_ns.saturating_sub(*t);
        if age > self.max_age_ns {
            return Err(BaseInvalid::Stale {
                age_ms: age as f64 / 1e6,
                limit_ms: self.max_age_ns as f64 / 1e6,
            });
        }
        *result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn pose_of(iso: &Isometry3<f64>) -> MarkerPose {
        let q = iso.rotation.quaternion();
        MarkerPose {
            q: [q.w, q.i, q.j, q.k],
            t_mm: (iso.translation.vector * 1000.0).into(),
            error_mm: 0.1,
        }
    }

    #[test]
    fn base_transform_recovers_a_known_rotated_base() {
        // Ground truth: robot 2 at (0.9, 0.1, 0) rotated 180 deg about z and tilted 5 deg.
        let truth = Isometry3::new(
            Vector3::new(0.9, 0.1, 0.0),
            Vector3::z() * std::f64::consts::PI,
        ) * Isometry3::rotation(Vector3::x() * 5f64.to_radians());
        let b1_ndi = Isometry3::new(Vector3::new(-0.3, 0.2, -1.6), Vector3::new(0.1, -0.2, 0.3));
        let b2_ndi = b1_ndi * truth;
        let cal1 = Calibration {
            translation_m: [0.05, 0.0, 0.2],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        };
        let r = UnitQuaternion::from_euler_angles(0.0, 0.3, 0.0);
        let cal2 = Calibration {
            translation_m: [0.0, 0.06, 0.15],
            quaternion_wxyz: [r.w, r.i, r.j, r.k],
        };
        let m1 = b1_ndi * cal1.isometry().unwrap();
        let m2 = b2_ndi * cal2.isometry().unwrap();
        let mut hold = BasePoseHold::new(&cal1, &cal2, 50.0).unwrap();
        hold.update(1_000_000, &Ok(pose_of(&m1)), &Ok(pose_of(&m2)));
        let got = hold.at(2_000_000).unwrap().to_isometry();
        let p = Point3::new(0.3, -0.2, 0.5);
        assert!((got * p - truth * p).norm() < 1e-6, "{got} vs {truth}");
        assert!(got.rotation.angle_to(&truth.rotation) < 1e-6);
    }

    #[test]
    fn missing_out_of_volume_and_stale_poses_are_invalid() {
        let cal = Calibration {
            translation_m: [0.0; 3],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        };
        let mut hold = BasePoseHold::new(&cal, &cal, 20.0).unwrap();
        assert_eq!(hold.at(0), Err(BaseInvalid::NoPoseYet));
        let p = MarkerPose {
            q: [1.0, 0.0, 0.0, 0.0],
            t_mm: [0.0; 3],
            error_mm: 0.1,
        };
        hold.update(0, &Ok(p), &Ok(p));
        assert!(hold.at(19_000_000).is_ok());
        assert!(matches!(
            hold.at(21_000_000),
            Err(BaseInvalid::Stale { .. })
        ));
        hold.update(30_000_000, &Ok(p), &Err(PoseProblem::Missing));
        assert_eq!(hold.at(30_000_001), Err(BaseInvalid::Missing { robot: 2 }));
        hold.update(40_000_000, &Err(PoseProblem::OutOfVolume), &Ok(p));
        assert_eq!(
            hold.at(40_000_001),
            Err(BaseInvalid::OutOfVolume { robot: 1 })
        );
        let bad = MarkerPose {
            q: [0.5, 0.0, 0.0, 0.0],
            ..p
        };
        hold.update(50_000_000, &Ok(bad), &Ok(p));
        assert!(matches!(
            hold.at(50_000_001),
            Err(BaseInvalid::BadPose { robot: 1, .. })
        ));
        assert_eq!((hold.frames, hold.invalid_frames), (4, 3));
    }
}
