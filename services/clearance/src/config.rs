//! The configuration columns of the CSV schema, parsed into the kinematics crate's types.

use clearance_csvio::{Columns, CsvError, Header, Line};
use clearance_kinematics::{BasePose, ConfigRow, JOINTS};

/// Column names in the order of [`ConfigRow`]: base x, y, z, yaw, robot 1's joints, robot 2's.
pub fn config_column_names() -> Vec<String> {
    let mut names: Vec<String> = ["base_x", "base_y", "base_z", "base_yaw"]
        .map(String::from)
        .into();
    for arm in 1..=2 {
        names.extend((1..=JOINTS).map(|j| joint_column(arm, j)));
    }
    names
}

/// Name of joint `joint` (1-based) of robot `arm` (1 or 2).
pub fn joint_column(arm: usize, joint: usize) -> String {
    format!("r{arm}_q{joint}")
}

const VALUES: usize = 4 + 2 * JOINTS;

/// Where the configuration columns are, and whether robot 2's base has roll and pitch.
pub struct ConfigColumns {
    columns: Columns,
    full_rotation: bool,
}

/// One parsed row.
pub struct Config {
    pub row: ConfigRow,
    /// Robot 2's base roll and pitch (rad), when the input has those columns.
    pub roll_pitch: Option<[f64; 2]>,
}

impl ConfigColumns {
    /// The 18 schema columns; `base_roll` and `base_pitch` too if either is present.
    pub fn resolve(header: &Header) -> Result<ConfigColumns, CsvError> {
        let mut names = config_column_names();
        let full_rotation = header.contains("base_roll") || header.contains("base_pitch");
        if full_rotation {
            names.extend(["base_roll".to_string(), "base_pitch".to_string()]);
        }
        Ok(ConfigColumns {
            columns: header.columns(&names)?,
            full_rotation,
        })
    }

    pub fn full_rotation(&self) -> bool {
        self.full_rotation
    }

    pub fn parse(&self, line: &Line<'_>) -> Result<Config, CsvError> {
        let mut v = [0.0; VALUES + 2];
        let v = &mut v[..self.columns.len()];
        line.numbers(&self.columns, v)?;
        let mut row = ConfigRow {
            base: [v[0], v[1], v[2], v[3]],
            ..ConfigRow::default()
        };
        row.q1.copy_from_slice(&v[4..4 + JOINTS]);
        row.q2.copy_from_slice(&v[4 + JOINTS..VALUES]);
        Ok(Config {
            row,
            roll_pitch: self.full_rotation.then(|| [v[VALUES], v[VALUES + 1]]),
        })
    }
}

impl Config {
    /// Robot 2's base pose.
    pub fn base_pose(&self) -> BasePose {
        let [x, y, z, yaw] = self.row.base;
        match self.roll_pitch {
            Some([roll, pitch]) => BasePose::from_xyz_rpy(x, y, z, roll, pitch, yaw),
            None => BasePose::from_xyz_yaw(x, y, z, yaw),
        }
    }
}
