//! The scene of `clearance distance`: instruments and capsule radii, from the command line or a
//! TOML file (command-line options override the file).

use anyhow::{bail, ensure, Context};
use clearance_geometry::{LinkRadii, MAX_LINKS};
use clearance_kinematics::{ArmsScene, Tool, MAX_ARMS};
use serde::Deserialize;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct SceneArgs {
    /// Instrument on robot 1's flange: a segment this long (m) along the flange z axis.
    #[arg(long, value_name = "M")]
    pub tool1_length: Option<f64>,
    /// Instrument on robot 2's flange (m).
    #[arg(long, value_name = "M")]
    pub tool2_length: Option<f64>,
    /// Instrument on robot 3's flange (m), for files with three or four arms.
    #[arg(long, value_name = "M")]
    pub tool3_length: Option<f64>,
    /// Instrument on robot 4's flange (m).
    #[arg(long, value_name = "M")]
    pub tool4_length: Option<f64>,
    /// Capsule radii of every arm: 8 comma-separated metres (links 1..7, then the tool), or
    /// `gen3` (link meshes, the default) or `paper` (75 mm everywhere).
    #[arg(long, value_name = "R1,..,R8")]
    pub radii: Option<String>,
    /// Capsule radii of robot 1 only (overrides --radii).
    #[arg(long, value_name = "R1,..,R8")]
    pub radii1: Option<String>,
    /// Capsule radii of robot 2 only (overrides --radii).
    #[arg(long, value_name = "R1,..,R8")]
    pub radii2: Option<String>,
    /// Capsule radii of robot 3 only (overrides --radii).
    #[arg(long, value_name = "R1,..,R8")]
    pub radii3: Option<String>,
    /// Capsule radii of robot 4 only (overrides --radii).
    #[arg(long, value_name = "R1,..,R8")]
    pub radii4: Option<String>,
    /// TOML scene file with [robot1] to [robot4] tables holding `tool_length` and `radii`.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    robot1: ArmFile,
    #[serde(default)]
    robot2: ArmFile,
    #[serde(default)]
    robot3: ArmFile,
    #[serde(default)]
    robot4: ArmFile,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    tool_length: Option<f64>,
    radii: Option<RadiiFile>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RadiiFile {
    Preset(String),
    Values(Vec<f64>),
}

impl SceneArgs {
    /// The scene of all four arms (a file's arms beyond its count are not used).
    pub fn arms_scene(&self) -> anyhow::Result<ArmsScene> {
        let mut scene = ArmsScene::default();
        if let Some(path) = &self.scene {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading scene file {}", path.display()))?;
            let file: SceneFile =
                toml::from_str(&text).with_context(|| format!("scene file {}", path.display()))?;
            let arms = [&file.robot1, &file.robot2, &file.robot3, &file.robot4];
            for (arm, spec) in arms.into_iter().enumerate() {
                let what = |field: &str| format!("{}: robot{}.{field}", path.display(), arm + 1);
                if let Some(length) = spec.tool_length {
                    scene.tools[arm] = Some(tool(length, &what("tool_length"))?);
                }
                match &spec.radii {
                    Some(RadiiFile::Preset(name)) => {
                        scene.radii[arm] = preset(name, &what("radii"))?
                    }
                    Some(RadiiFile::Values(v)) => scene.radii[arm] = values(v, &what("radii"))?,
                    None => {}
                }
            }
        }
        let tools = [
            self.tool1_length,
            self.tool2_length,
            self.tool3_length,
            self.tool4_length,
        ];
        for (arm, length) in tools.into_iter().enumerate() {
            if let Some(length) = length {
                scene.tools[arm] = Some(tool(length, &format!("--tool{}-length", arm + 1))?);
            }
        }
        if let Some(r) = &self.radii {
            scene.radii = [parse_radii(r, "--radii")?; MAX_ARMS];
        }
        let per_arm = [&self.radii1, &self.radii2, &self.radii3, &self.radii4];
        for (arm, r) in per_arm.into_iter().enumerate() {
            if let Some(r) = r {
                scene.radii[arm] = parse_radii(r, &format!("--radii{}", arm + 1))?;
            }
        }
        Ok(scene)
    }
}

fn tool(length: f64, what: &str) -> anyhow::Result<Tool> {
    ensure!(
        length.is_finite() && length > 0.0,
        "{what}: {length} is not a positive length in metres"
    );
    Ok(Tool { length })
}

fn preset(name: &str, what: &str) -> anyhow::Result<LinkRadii> {
    match name {
        "gen3" => Ok(LinkRadii::GEN3),
        "paper" => Ok(LinkRadii::PAPER),
        _ => bail!("{what}: unknown radii preset {name:?} (gen3 or paper, or {MAX_LINKS} values)"),
    }
}

fn values(v: &[f64], what: &str) -> anyhow::Result<LinkRadii> {
    ensure!(
        v.len() == MAX_LINKS,
        "{what}: {} values given, expected {MAX_LINKS} (links 1..7 and the tool)",
        v.len()
    );
    for (i, r) in v.iter().enumerate() {
        ensure!(
            r.is_finite() && *r >= 0.0,
            "{what}: radius {} is {r}, expected a length >= 0 m",
            i + 1
        );
    }
    Ok(LinkRadii(v.try_into().expect("length checked")))
}

fn parse_radii(text: &str, what: &str) -> anyhow::Result<LinkRadii> {
    if text.chars().all(|c| c.is_ascii_alphabetic()) {
        return preset(text, what);
    }
    let v = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .with_context(|| format!("{what}: {s:?} is not a number"))
        })
        .collect::<anyhow::Result<Vec<f64>>>()?;
    values(&v, what)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> SceneArgs {
        SceneArgs {
            tool1_length: None,
            tool2_length: None,
            tool3_length: None,
            tool4_length: None,
            radii: None,
            radii1: None,
            radii2: None,
            radii3: None,
            radii4: None,
            scene: None,
        }
    }

    #[test]
    fn command_line_radii_and_tools() {
        let mut a = args();
        assert_eq!(a.arms_scene().unwrap(), ArmsScene::default());
        a.radii = Some("paper".into());
        a.radii2 = Some("0.1,0.1,0.1,0.1,0.1,0.1,0.1,0.02".into());
        a.tool2_length = Some(0.3);
        let s = a.arms_scene().unwrap();
        assert_eq!(s.radii[0], LinkRadii::PAPER);
        assert_eq!(s.radii[1].0[7], 0.02);
        assert_eq!(s.tools[..2], [None, Some(Tool { length: 0.3 })]);
        a.radii1 = Some("0.1,0.1".into());
        let e = a.arms_scene().unwrap_err().to_string();
        assert!(e.contains("--radii1: 2 values given, expected 8"), "{e}");
        a.radii1 = None;
        a.tool1_length = Some(-1.0);
        assert!(a
            .arms_scene()
            .unwrap_err()
            .to_string()
            .contains("--tool1-length"));
    }

    #[test]
    fn scene_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.toml");
        std::fs::write(
            &path,
            "[robot1]\ntool_length = 0.25\nradii = \"paper\"\n[robot2]\nradii = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.01]\n",
        )
        .unwrap();
        let mut a = args();
        a.scene = Some(path.clone());
        let s = a.arms_scene().unwrap();
        assert_eq!(s.tools[..2], [Some(Tool { length: 0.25 }), None]);
        assert_eq!(s.radii[0], LinkRadii::PAPER);
        assert_eq!(s.radii[1].0[0], 0.05);
        // Command-line options override the file.
        a.tool1_length = Some(0.1);
        assert_eq!(a.arms_scene().unwrap().tools[0], Some(Tool { length: 0.1 }));
        std::fs::write(&path, "[robot3]\ntool_length = 0.2\n").unwrap();
        assert_eq!(a.arms_scene().unwrap().tools[2], Some(Tool { length: 0.2 }));
        std::fs::write(&path, "[robot5]\n").unwrap();
        let e = format!("{:#}", a.arms_scene().unwrap_err());
        assert!(e.contains("robot5"), "{e}");
    }
}
