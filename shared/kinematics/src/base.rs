//! Pose of an arm's base in robot 1's base frame.

use clearance_messages::RigidTransform;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

/// A rigid transform kept as a position and the columns of a rotation matrix, the form the
/// kinematics kernels consume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasePose {
    pub position: [f64; 3],
    /// Columns of the rotation matrix (the base's x, y and z axes in robot 1's frame).
    pub axes: [[f64; 3]; 3],
}

impl BasePose {
    pub const IDENTITY: BasePose = BasePose {
        position: [0.0; 3],
        axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// Position and yaw about z, the CSV schema's `base_x, base_y, base_z, base_yaw`.
    pub fn from_xyz_yaw(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        BasePose {
            position: [x, y, z],
            axes: [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    /// Position and roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub fn from_xyz_rpy(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Self {
        Self::from_isometry(&Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        ))
    }

    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let m = iso.rotation.to_rotation_matrix();
        let m = m.matrix();
        let col = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)]];
        BasePose {
            position: [iso.translation.x, iso.translation.y, iso.translation.z],
            axes: [col(0), col(1), col(2)],
        }
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.axes;
        let m = Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
        Isometry3::from_parts(
            Translation3::new(self.position[0], self.position[1], self.position[2]),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
        )
    }
}

impl Default for BasePose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// The pipeline's wire form of a pose has the same layout.
impl From<RigidTransform> for BasePose {
    fn from(t: RigidTransform) -> Self {
        BasePose {
            position: t.position,
            axes: t.axes,
        }
    }
}

impl From<BasePose> for RigidTransform {
    fn from(p: BasePose) -> Self {
        RigidTransform {
            position: p.position,
            axes: p.axes,
        }
    }
}
