//! `[[arms]]`: the arms at the table, 2 to 4 entries (docs/pipeline.md). A file without it is
//! today's two arms: arm 1 the world, arm 2 where its source says, instruments from `[fk]`.
//!
//! ```toml
//! [[arms]]
//! name = "camera"          # unique, not empty
//! mock_arm = 1             # mock: the scenario's arm it plays (1-based; default its position)
//! kortex = "192.168.1.10"  # kortex: the arm's address, its one home (each used once; required
//!                          # on backend kortex; [[kortex.arm]] k carries arm k's ports, ...)
//! ros2_topic = "/joint_states"   # ros2: its JointState topic (default; arms may share one)
//! ros2_prefix = "left_"    # ros2: its JointState joint-name prefix (default "arm_K_")
//! ros2_base_frame = "left_base_link"   # ros2: its base frame in tf (default prefix + "base_link")
//! base = "world"           # arm 1: "world" (its base is the world frame, the default)
//!                          # arms 2..: "scenario" (mock), "fixed" (base_xyz / base_rpy), "ndi"
//!                          # (its cart's tracker tool: kortex, ros2), "tf" (ros2)
//! base_xyz = [1.2, 0, 0]   # base = "fixed": position in arm 1's base frame, m
//! base_rpy = [0, 0, 3.14]  # base = "fixed": roll, pitch, yaw, rad
//! tool_length_m = 0.0      # the instrument along the flange z axis, m (0 = none)
//! ```
//!
//! One home per parameter: with `[[arms]]` the instruments are its `tool_length_m` and `[fk]
//! tool_length_m` is refused; on the ros2 backend each arm's topic, prefix, base frame and base
//! are its `ros2_topic`, `ros2_prefix`, `ros2_base_frame` and `base`, and `[ros2_source]
//! joint_states`, `joint_prefix`, `base_frames`, `base`, `base2` are refused (its `tracker` is
//! the one tracker of every "ndi" base, docs/ros2.md); on the kortex backend an arm's address is its `kortex` here and `[[kortex.arm]]
//! host` is refused (shared/hardware/src/kortex/source.rs). The mesh clearance (`[distance] mesh
//! = true`) covers every pair of any count.

use serde::{Deserialize, Serialize};

use crate::stages::acquire::{AcquireConfig, Backend};
use crate::{ConfigError, Document, Invalid};

/// Most arms a pipeline carries (the messages' size).
pub const MAX_ARMS: usize = 4;

/// Where an arm's base pose comes from.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BaseSource {
    /// Arm 1: its base is the world frame.
    World,
    /// Mock: the scenario's base of the arm it plays.
    Scenario,
    /// `base_xyz` / `base_rpy` in arm 1's base frame.
    Fixed,
    /// Kortex, ROS 2: the tracker tool on its cart (tool k for arm k).
    Ndi,
    /// ROS 2: the tf tree.
    Tf,
}

impl BaseSource {
    pub fn name(self) -> &'static str {
        match self {
            BaseSource::World => "world",
            BaseSource::Scenario => "scenario",
            BaseSource::Fixed => "fixed",
            BaseSource::Ndi => "ndi",
            BaseSource::Tf => "tf",
        }
    }
}

/// One `[[arms]]` entry.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ArmEntry {
    pub name: String,
    pub mock_arm: Option<usize>,
    pub kortex: Option<String>,
    pub ros2_topic: Option<String>,
    pub ros2_prefix: Option<String>,
    pub ros2_base_frame: Option<String>,
    pub base: Option<BaseSource>,
    pub base_xyz: Option<[f64; 3]>,
    pub base_rpy: Option<[f64; 3]>,
    pub tool_length_m: f64,
}

/// The arms of a pipeline, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Arms {
    /// The entries (two default ones, "arm 1" and "arm 2", when the file has no `[[arms]]`).
    pub arms: Vec<ArmEntry>,
    /// The file has `[[arms]]`.
    pub declared: bool,
}

impl Arms {
    /// Today's two arms.
    pub fn two() -> Self {
        let arm = |k: usize, base| ArmEntry {
            name: format!("arm {k}"),
            base: Some(base),
            ..ArmEntry::default()
        };
        Arms {
            arms: vec![arm(1, BaseSource::World), arm(2, BaseSource::Scenario)],
            declared: false,
        }
    }

    pub fn count(&self) -> usize {
        self.arms.len()
    }

    /// The instrument length of every arm (0 beyond the count), when `[[arms]]` declares them.
    pub fn tool_lengths(&self) -> Option<[f64; MAX_ARMS]> {
        self.declared
            .then(|| std::array::from_fn(|k| self.arms.get(k).map_or(0.0, |a| a.tool_length_m)))
    }

    /// The scenario arm (1-based) each arm plays on the mock backend.
    pub fn mock_arms(&self) -> Vec<usize> {
        self.arms
            .iter()
            .enumerate()
            .map(|(k, a)| a.mock_arm.unwrap_or(k + 1))
            .collect()
    }
}

/// `[[arms]]` of `doc`, read strictly and checked, with what it needs of `[acquire]`, `[fk]`
/// and `[distance]`; [`Arms::two`] when the file has none.
pub fn load_arms(doc: &Document) -> Result<Arms, ConfigError> {
    let keys = crate::keys_of::<ArmEntry>();
    let Some(arms) = doc.table_opt::<Vec<ArmEntry>>("arms", &keys)? else {
        return Ok(Arms::two());
    };
    let at = |i: usize, e: Invalid| doc.invalid_in_array("arms", i, e);
    let n = arms.len();
    if !(2..=MAX_ARMS).contains(&n) {
        return Err(at(
            n.saturating_sub(1).min(MAX_ARMS),
            Invalid::new(
                "",
                format!("{n} [[arms]] entries: a pipeline carries 2 to {MAX_ARMS} arms"),
            ),
        ));
    }
    let acquire: AcquireConfig = doc.table("acquire").unwrap_or_default();
    for (i, a) in arms.iter().enumerate() {
        let arm = i + 1;
        let who = format!("arm {arm} ({:?})", a.name);
        if a.name.trim().is_empty() {
            return Err(at(
                i,
                Invalid::new("name", format!("arm {arm} has no name")),
            ));
        }
        if let Some(j) = arms[..i].iter().position(|b| b.name == a.name) {
            return Err(at(
                i,
                Invalid::new(
                    "name",
                    format!("arms {} and {arm} are both named {:?}", j + 1, a.name),
                ),
            ));
        }
        if let Some(addr) = &a.kortex {
            if let Some(j) = arms[..i]
                .iter()
                .position(|b| b.kortex.as_deref() == Some(addr))
            {
                return Err(at(
                    i,
                    Invalid::new(
                        "kortex",
                        format!(
                            "the Kortex address {addr} is used by arms {} and {arm}",
                            j + 1
                        ),
                    ),
                ));
            }
        }
        if acquire.backend == Backend::Kortex && a.kortex.is_none() {
            return Err(at(
                i,
                Invalid::new(
                    "kortex",
                    format!("{who} has no Kortex address: kortex = \"<host>\" (backend kortex)"),
                ),
            ));
        }
        if let Some(m) = a.mock_arm {
            if !(1..=MAX_ARMS).contains(&m) {
                return Err(at(
                    i,
                    Invalid::new("mock_arm", format!("{m} must be a scenario arm, 1 to 4")),
                ));
            }
        }
        let mock = a.mock_arm.unwrap_or(arm);
        if let Some(j) = arms[..i]
            .iter()
            .enumerate()
            .position(|(k, b)| b.mock_arm.unwrap_or(k + 1) == mock)
        {
            return Err(at(
                i,
                Invalid::new(
                    "mock_arm",
                    format!("arms {} and {arm} both play scenario arm {mock}", j + 1),
                ),
            ));
        }
        if !(a.tool_length_m.is_finite() && (0.0..=2.0).contains(&a.tool_length_m)) {
            return Err(at(
                i,
                Invalid::new(
                    "tool_length_m",
                    format!("{} must be in [0, 2] m", a.tool_length_m),
                ),
            ));
        }
        let base = match (i, a.base) {
            (0, None | Some(BaseSource::World)) => BaseSource::World,
            (0, Some(b)) => {
                return Err(at(
                    i,
                    Invalid::new(
                        "base",
                        format!(
                            "\"{}\": arm 1's base is the world frame (base = \"world\")",
                            b.name()
                        ),
                    ),
                ))
            }
            (_, None) => {
                return Err(at(
                    i,
                    Invalid::new(
                        "base",
                        format!(
                            "{who} has no base source: base = \"scenario\" (mock), \"fixed\" \
                             (with base_xyz), \"ndi\" (kortex) or \"tf\" (ros2)"
                        ),
                    ),
                ))
            }
            (_, Some(BaseSource::World)) => {
                return Err(at(
                    i,
                    Invalid::new("base", format!("{who}: only arm 1's base is the world")),
                ))
            }
            (_, Some(b)) => b,
        };
        match (base, a.base_xyz, a.base_rpy) {
            (BaseSource::Fixed, None, _) => {
                return Err(at(
                    i,
                    Invalid::new(
                        "base_xyz",
                        format!("{who}: base = \"fixed\" needs base_xyz"),
                    ),
                ))
            }
            (BaseSource::Fixed, Some(xyz), rpy) => {
                let v = xyz.iter().chain(rpy.iter().flatten());
                if let Some(bad) = v.copied().find(|v| !v.is_finite()) {
                    return Err(at(
                        i,
                        Invalid::new("base_xyz", format!("{who}: {bad} is not finite")),
                    ));
                }
            }
            (_, Some(_), _) | (_, _, Some(_)) => {
                let key = if a.base_xyz.is_some() {
                    "base_xyz"
                } else {
                    "base_rpy"
                };
                return Err(at(
                    i,
                    Invalid::new(
                        key,
                        format!(
                            "{who}: {key} is for base = \"fixed\" (base is \"{}\")",
                            base.name()
                        ),
                    ),
                ));
            }
            _ => {}
        }
        let allowed: &[BaseSource] = match acquire.backend {
            Backend::Mock => &[BaseSource::Scenario, BaseSource::Fixed],
            Backend::Replay => &[BaseSource::Scenario, BaseSource::Fixed],
            Backend::Kortex => &[BaseSource::Ndi, BaseSource::Fixed],
            Backend::Ros2 => &[BaseSource::Tf, BaseSource::Fixed, BaseSource::Ndi],
        };
        if acquire.backend != Backend::Ros2 {
            let ros2 = [
                ("ros2_topic", &a.ros2_topic),
                ("ros2_prefix", &a.ros2_prefix),
                ("ros2_base_frame", &a.ros2_base_frame),
            ];
            if let Some((key, _)) = ros2.iter().find(|(_, v)| v.is_some()) {
                return Err(at(
                    i,
                    Invalid::new(
                        *key,
                        format!(
                            "{who}: {key} is for backend = \"ros2\" (the backend is {:?})",
                            acquire.backend
                        ),
                    ),
                ));
            }
        }
        if i > 0 && !allowed.contains(&base) {
            let names: Vec<&str> = allowed.iter().map(|b| b.name()).collect();
            return Err(at(
                i,
                Invalid::new(
                    "base",
                    format!(
                        "{who}: base = \"{}\" is not a base source of the {:?} backend ({})",
                        base.name(),
                        acquire.backend,
                        names.join(", ")
                    ),
                ),
            ));
        }
    }
    let fk_tools = doc
        .get("fk")
        .and_then(toml::Value::as_table)
        .is_some_and(|t| t.contains_key("tool_length_m"));
    if fk_tools {
        return Err(doc.invalid(
            "fk",
            Invalid::new(
                "tool_length_m",
                "with [[arms]] each arm's instrument is its tool_length_m (one home): remove it here",
            ),
        ));
    }
    let arms = Arms {
        arms,
        declared: true,
    };
    if acquire.backend == Backend::Ros2 {
        crate::stages::ros2::ros2_arms(doc, &arms)?;
    }
    Ok(arms)
}

/// `[[arms]]` of the pipeline file `path` ([`load_arms`]).
pub fn load_arms_file(path: &std::path::Path) -> Result<Arms, ConfigError> {
    load_arms(&Document::load(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn arms(text: &str) -> Result<Arms, ConfigError> {
        load_arms(&Document::parse(Path::new("p.toml"), text).unwrap())
    }

    const THREE: &str = r#"
[acquire]
scenario = "x.toml"

[[arms]]
name = "camera"

[[arms]]
name = "left"
base = "scenario"
tool_length_m = 0.3

[[arms]]
name = "right"
base = "fixed"
base_xyz = [0.0, 1.0, 0.0]
"#;

    #[test]
    fn three_arms_read_and_two_without_the_table() {
        let a = arms(THREE).unwrap();
        assert_eq!(a.count(), 3);
        assert_eq!(a.tool_lengths(), Some([0.0, 0.3, 0.0, 0.0]));
        assert_eq!(a.mock_arms(), [1, 2, 3]);
        assert_eq!(a.arms[2].base, Some(BaseSource::Fixed));
        let two = arms("[fk]\ntool_length_m = [0.1, 0]\n").unwrap();
        assert_eq!(two, Arms::two());
        assert_eq!(two.tool_lengths(), None);
    }

    #[test]
    fn errors_name_the_entry_line_and_key() {
        let text = |extra: &str| format!("{THREE}{extra}");
        let e = arms(&text(
            "\n[[arms]]\nname = \"d\"\nbase = \"scenario\"\n\n[[arms]]\nname = \"e\"\nbase = \"scenario\"\n",
        ))
        .unwrap_err();
        assert!(e.message.contains("5 [[arms]] entries"), "{e}");
        assert_eq!(e.line, Some(22), "{e}");
        let e = arms("[[arms]]\nname = \"a\"\n").unwrap_err();
        assert!(e.message.contains("1 [[arms]] entries"), "{e}");
        let e = arms(&THREE.replace("\"right\"", "\"left\"")).unwrap_err();
        assert!(
            e.message.contains("arms 2 and 3 are both named \"left\""),
            "{e}"
        );
        assert_eq!((e.line, e.key.as_deref()), (Some(14), Some("name")), "{e}");
        let e = arms(&THREE.replace("base = \"scenario\"\n", "")).unwrap_err();
        assert!(
            e.message.contains("arm 2 (\"left\") has no base source"),
            "{e}"
        );
        assert_eq!(e.line, Some(8), "{e}");
        let e = arms(
            &THREE
                .replace("name = \"left\"", "name = \"left\"\nkortex = \"10.0.0.2\"")
                .replace(
                    "name = \"right\"",
                    "name = \"right\"\nkortex = \"10.0.0.2\"",
                ),
        )
        .unwrap_err();
        assert!(
            e.message.contains("10.0.0.2 is used by arms 2 and 3"),
            "{e}"
        );
        assert_eq!(e.key.as_deref(), Some("kortex"), "{e}");
        let e = arms(&THREE.replace("base_xyz = [0.0, 1.0, 0.0]", "")).unwrap_err();
        assert!(e.message.contains("needs base_xyz"), "{e}");
        let e = arms(&THREE.replace("name = \"camera\"", "name = \"camera\"\nbase = \"ndi\""))
            .unwrap_err();
        assert!(e.message.contains("arm 1's base is the world"), "{e}");
        let e = arms(&THREE.replace("base = \"scenario\"", "base = \"tf\"")).unwrap_err();
        assert!(
            e.message.contains("not a base source of the Mock backend"),
            "{e}"
        );
        let e = arms(
            &THREE
                .replace("namme", "x")
                .replace("tool_length_m = 0.3", "tool_lenght_m = 0.3"),
        )
        .unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("tool_length_m"), "{e}");
        let e = arms(&format!("{THREE}\n[fk]\ntool_length_m = [0.1, 0.0]\n")).unwrap_err();
        assert_eq!(
            (e.table.as_deref(), e.key.as_deref()),
            (Some("fk"), Some("tool_length_m"))
        );
        // The mesh clearance of every pair (the distance stage's N-arm scene).
        let a = arms(&format!("{THREE}\n[distance]\nmesh = true\n")).unwrap();
        assert_eq!(a.count(), 3);
        let kortex = THREE
            .replace("scenario = \"x.toml\"", "backend = \"kortex\"")
            .replace("base = \"scenario\"", "base = \"ndi\"")
            .replace("base = \"fixed\"", "base = \"ndi\"")
            .replace("base_xyz = [0.0, 1.0, 0.0]", "");
        let e = arms(&kortex).unwrap_err();
        assert!(
            e.message
                .contains("arm 1 (\"camera\") has no Kortex address: kortex = \"<host>\""),
            "{e}"
        );
        assert_eq!((e.line, e.key.as_deref()), (Some(5), Some("kortex")), "{e}");
        let addressed = kortex
            .replace(
                "name = \"camera\"",
                "name = \"camera\"\nkortex = \"10.0.0.1\"",
            )
            .replace("name = \"left\"", "name = \"left\"\nkortex = \"10.0.0.2\"")
            .replace(
                "name = \"right\"",
                "name = \"right\"\nkortex = \"10.0.0.3\"",
            );
        assert_eq!(arms(&addressed).unwrap().count(), 3);
    }
}
