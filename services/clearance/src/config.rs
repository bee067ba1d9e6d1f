//! The configuration columns of the CSV schema, parsed into the kinematics crate's types: two
//! arms (today's schema) or three to four (docs/cli.md).

use clearance_csvio::{Columns, CsvError, Header, Line};
use clearance_kinematics::{ArmsConfig, BasePose, ConfigRow, JOINTS, MAX_ARMS};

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

/// Name of joint `joint` (1-based) of robot `arm` (1-based).
pub fn joint_column(arm: usize, joint: usize) -> String {
    format!("r{arm}_q{joint}")
}

/// Name of the velocity of joint `joint` (1-based) of robot `arm` (1-based), rad/s.
pub fn velocity_column(arm: usize, joint: usize) -> String {
    format!("r{arm}_dq{joint}")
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
        // Arm 2's base may also be named like the other arms' (r2_base_*).
        let prefix = if !header.contains("base_x") && header.contains("r2_base_x") {
            "r2_base_"
        } else {
            "base_"
        };
        let mut names = config_column_names();
        for name in &mut names[..4] {
            *name = name.replace("base_", prefix);
        }
        let full_rotation = ROLL_PITCH
            .iter()
            .any(|f| header.contains(&format!("{prefix}{f}")));
        if full_rotation {
            names.extend(ROLL_PITCH.map(|f| format!("{prefix}{f}")));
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

/// The arms of an input file: two (today's schema, the batch kernels) or three to four.
pub enum Arms {
    Two(ConfigColumns),
    Many(ArmsColumns),
}

impl Arms {
    /// Finds the arms of the header: arm `k` is there when any `r{k}_q*` or `r{k}_base_*`
    /// column is; three or more arms need every arm from 1 to the last, each complete. A
    /// missing column of an arm, an arm beyond the fourth or a base of arm 1 is an error naming
    /// the file, row 1 (the header) and the column.
    pub fn resolve(header: &Header) -> Result<Arms, CsvError> {
        let file = header.file();
        let err = |column: &str, problem: String| CsvError::Cell {
            file: file.to_string(),
            row: 1,
            column: column.to_string(),
            problem,
        };
        let mut last = 0;
        for name in header.names() {
            let Some((arm, what)) = arm_column(name) else {
                continue;
            };
            if arm == 0 || arm > MAX_ARMS {
                return Err(err(
                    name,
                    format!(
                        "arm {arm}: clearance takes arms 1 to {MAX_ARMS} (2 to {MAX_ARMS} arms)"
                    ),
                ));
            }
            if arm == 1 && matches!(what, ArmColumn::Base) {
                return Err(err(
                    name,
                    "arm 1's base is the world frame: it has no base columns".into(),
                ));
            }
            // The arms are those with joints or a base; a velocity alone makes no arm.
            if what != ArmColumn::Velocity {
                last = last.max(arm);
            }
        }
        let arms = last.max(2);
        if let Some((name, arm)) = header.names().iter().find_map(|n| match arm_column(n) {
            Some((arm, ArmColumn::Velocity)) if arm > arms => Some((n, arm)),
            _ => None,
        }) {
            return Err(err(
                name,
                format!(
                    "a joint velocity of arm {arm}, but the file has arms 1 to {arms} \
                     (no r{arm}_q1..r{arm}_q7)"
                ),
            ));
        }
        if last < 3 {
            let has_arm2 = header
                .names()
                .iter()
                .any(|n| matches!(arm_column(n), Some((2, _))) || n.starts_with("base_"));
            if last == 1 && !has_arm2 {
                return Err(err(
                    "r2_q1",
                    format!("missing: the file has one arm, clearance takes 2 to {MAX_ARMS}"),
                ));
            }
            return ConfigColumns::resolve(header).map(Arms::Two);
        }
        ArmsColumns::resolve(header, last).map(Arms::Many)
    }
}

#[derive(Clone, Copy, PartialEq)]
enum ArmColumn {
    Joint,
    Velocity,
    Base,
}

/// `r{k}_q{j}`, `r{k}_dq{j}` or `r{k}_base_{x,y,z,yaw,roll,pitch}`: the arm `k` and the kind.
fn arm_column(name: &str) -> Option<(usize, ArmColumn)> {
    let rest = name.strip_prefix('r')?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    let arm: usize = rest[..digits].parse().ok()?;
    let what = rest[digits..].strip_prefix('_')?;
    let joint = |s: &str| s.parse::<usize>().is_ok_and(|j| (1..=JOINTS).contains(&j));
    if what.strip_prefix('q').is_some_and(joint) {
        Some((arm, ArmColumn::Joint))
    } else if what.strip_prefix("dq").is_some_and(joint) {
        Some((arm, ArmColumn::Velocity))
    } else if BASE_FIELDS
        .iter()
        .chain(&ROLL_PITCH)
        .any(|f| what.strip_prefix("base_") == Some(*f))
    {
        Some((arm, ArmColumn::Base))
    } else {
        None
    }
}

const BASE_FIELDS: [&str; 4] = ["x", "y", "z", "yaw"];
const ROLL_PITCH: [&str; 2] = ["roll", "pitch"];

/// The columns of three or four arms: per arm from the second its base (`r{k}_base_x, _y, _z,
/// _yaw`, optionally `_roll, _pitch`; arm 2 also `base_*`), then every arm's joints; optionally
/// every arm's joint velocities `r{k}_dq1..7`.
pub struct ArmsColumns {
    count: usize,
    columns: Columns,
    /// Per arm (index 1..count): whether its base has roll and pitch.
    roll_pitch: [bool; MAX_ARMS],
    /// `r1_dq1..r{count}_dq7`, arm by arm, when the file has joint velocities.
    velocities: Option<Columns>,
}

impl ArmsColumns {
    fn resolve(header: &Header, count: usize) -> Result<ArmsColumns, CsvError> {
        let file = header.file();
        let err = |column: String, problem: String| CsvError::Cell {
            file: file.to_string(),
            row: 1,
            column,
            problem,
        };
        let present = |arm: usize| -> Vec<&str> {
            header
                .names()
                .iter()
                .filter(|n| arm_column(n).is_some_and(|(k, _)| k == arm))
                .map(String::as_str)
                .collect()
        };
        let missing = |arm: usize, column: String| {
            let have = present(arm);
            let problem = if have.is_empty() {
                format!(
                    "missing: the file has arms up to {count}, but no column of arm {arm} \
                     (arms are numbered from 1 without gaps)"
                )
            } else {
                format!(
                    "missing: arm {arm} needs r{arm}_q1..r{arm}_q7 and its base; the file has \
                     {}",
                    have.join(",")
                )
            };
            err(column, problem)
        };
        let mut names = Vec::new();
        let mut roll_pitch = [false; MAX_ARMS];
        for arm in 2..=count {
            // Arm 2's base: today's base_* or r2_base_*, not both.
            let prefix = if arm == 2 && header.contains("base_x") {
                if let Some(both) = BASE_FIELDS
                    .iter()
                    .chain(&ROLL_PITCH)
                    .map(|f| format!("r2_base_{f}"))
                    .find(|n| header.contains(n))
                {
                    return Err(err(
                        both,
                        "arm 2's base is given twice: base_* and r2_base_*; keep one".into(),
                    ));
                }
                "base_".to_string()
            } else {
                format!("r{arm}_base_")
            };
            roll_pitch[arm - 1] = ROLL_PITCH
                .iter()
                .any(|f| header.contains(&format!("{prefix}{f}")));
            let fields = if roll_pitch[arm - 1] {
                &[BASE_FIELDS.as_slice(), ROLL_PITCH.as_slice()].concat()
            } else {
                &BASE_FIELDS.to_vec()
            };
            for f in fields {
                names.push(format!("{prefix}{f}"));
            }
        }
        for arm in 1..=count {
            names.extend((1..=JOINTS).map(|j| joint_column(arm, j)));
        }
        if let Some(name) = names.iter().find(|n| !header.contains(n)) {
            let arm = arm_column(name).map_or(2, |(k, _)| k);
            return Err(missing(arm, name.clone()));
        }
        // Joint velocities: any of them needs all of every arm (as r1_dq*, r2_dq* of two arms).
        let velocities = if header
            .names()
            .iter()
            .any(|n| matches!(arm_column(n), Some((_, ArmColumn::Velocity))))
        {
            let names: Vec<String> = (1..=count)
                .flat_map(|arm| (1..=JOINTS).map(move |j| velocity_column(arm, j)))
                .collect();
            if let Some(name) = names.iter().find(|n| !header.contains(n)) {
                return Err(err(
                    name.clone(),
                    format!(
                        "missing: the file has joint velocities, so every arm needs \
                         r{{k}}_dq1..r{{k}}_dq7 (arms 1 to {count})"
                    ),
                ));
            }
            Some(header.columns(&names)?)
        } else {
            None
        };
        Ok(ArmsColumns {
            count,
            columns: header.columns(&names)?,
            roll_pitch,
            velocities,
        })
    }

    /// Whether the rows carry every arm's joint velocities.
    pub fn has_velocities(&self) -> bool {
        self.velocities.is_some()
    }

    /// Every arm's joint velocities (rad/s; the first `count` set), when the file has them.
    pub fn parse_velocities(
        &self,
        line: &Line<'_>,
    ) -> Result<Option<[[f64; JOINTS]; MAX_ARMS]>, CsvError> {
        let Some(columns) = &self.velocities else {
            return Ok(None);
        };
        let mut v = [0.0; MAX_ARMS * JOINTS];
        line.numbers(columns, &mut v[..self.count * JOINTS])?;
        Ok(Some(std::array::from_fn(|arm| {
            std::array::from_fn(|j| v[arm * JOINTS + j])
        })))
    }

    pub fn count(&self) -> usize {
        self.count
    }

    pub fn parse(&self, line: &Line<'_>) -> Result<ArmsConfig, CsvError> {
        const MOST: usize = (MAX_ARMS - 1) * 6 + MAX_ARMS * JOINTS;
        let mut v = [0.0; MOST];
        let v = &mut v[..self.columns.len()];
        line.numbers(&self.columns, v)?;
        let mut config = ArmsConfig::new(self.count).expect("3 or 4 arms");
        let mut at = 0;
        for arm in 1..self.count {
            let base = if self.roll_pitch[arm] {
                let b = &v[at..at + 6];
                at += 6;
                BasePose::from_xyz_rpy(b[0], b[1], b[2], b[4], b[5], b[3])
            } else {
                let b = &v[at..at + 4];
                at += 4;
                BasePose::from_xyz_yaw(b[0], b[1], b[2], b[3])
            };
            config.set_base(arm, &base);
        }
        for arm in 0..self.count {
            config.set_joints(arm, v[at..at + JOINTS].try_into().expect("7 joints"));
            at += JOINTS;
        }
        Ok(config)
    }
}
