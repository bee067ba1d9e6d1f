//! `[ros2_source]`: the acquire stage's `ros2` backend, and `[ros2]`: the observer
//! `clearance-ros2` (docs/ros2.md). Their schema is here so that the supervisor checks them at
//! load without linking a DDS implementation; the code is shared/ros2 and services/ros2.
//!
//! ```toml
//! [ros2_source]                    # acquire backend = "ros2"; the domain is ROS_DOMAIN_ID's
//! joint_states = ["/joint_states"] # one topic for both arms, or two: arm 1's, then arm 2's
//! joint_prefix = ["arm_1_", "arm_2_"]   # joint names are prefix + joint, per arm
//! joints = ["joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "joint_7"]
//! reliability = "reliable"         # "reliable" (ROS 2 default, ros2_control) or "best_effort" (sensor data)
//! depth = 10                       # keep-last history of the readers
//! stamp = "header"                 # date a reading by its header stamp, or by its "arrival"
//! # max_age_ms                     # not set: derived, = [alert] staleness_limit_ms (another value is refused)
//! future_tolerance_ms = 5          # a header stamp later than now by more is refused
//! idle_publish_ms = 5              # while no JointState arrives, publish the held (ageing) data this often
//! publisher_window_ms = 1000       # two writers of one arm within this window: that arm is refused
//! base = "tf"                      # robot 2's base from "tf" (/tf, /tf_static), "fixed" (base2)
//!                                  # or "ndi" (the tracker: [ros2_source.tracker], as [kortex.tracker])
//! base_frames = ["arm_1_base_link", "arm_2_base_link"]
//! tf_max_age_ms = 500              # a dynamic (/tf) transform on the path older than this is invalid
//! base2 = { xyz = [0.9, 0, 0], rpy = [0, 0, 3.14159] }   # base = "fixed"
//! # [ros2_source.tracker]          # base = "ndi": mode = "capi", host, port, calibration, ...
//!                                  # (with [[arms]]: every "ndi" arm's, one calibration per arm)
//!
//! [ros2]                           # the observer clearance-ros2
//! decimation = 1                   # distances and velocity scale: every Nth decision
//! status_hz = 10                   # /clearance/status and /diagnostics (and on every state change)
//! markers_hz = 10                  # /clearance/markers (0 = off)
//! stale_ms = 300                   # no Alert for this long: STALE, velocity scale 0
//! poll_ms = 2                      # how often the observer takes what the pipeline published
//! frame_id = "arm_1_base_link"     # robot 1's base frame, the markers' frame
//! depth = 10                       # keep-last history of its writers (reliable, volatile)
//! ```

use serde::{Deserialize, Serialize};

use crate::{Arms, ConfigError, Document, Invalid, Table};

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    #[default]
    Reliable,
    BestEffort,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StampSource {
    #[default]
    Header,
    Arrival,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BaseSource {
    #[default]
    Tf,
    Fixed,
    /// The NDI tracker (`[ros2_source.tracker]`, the schema of `[kortex.tracker]`).
    Ndi,
}

/// Robot 2's base in robot 1's frame, measured once: position (m), roll, pitch, yaw (rad).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedBase {
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2SourceConfig {
    pub joint_states: Vec<String>,
    pub joint_prefix: Vec<String>,
    pub joints: Vec<String>,
    pub reliability: Reliability,
    pub depth: i32,
    pub stamp: StampSource,
    /// How old a reading may be and still be served: the staleness limit, derived from its one
    /// home `[alert] staleness_limit_ms` ([`Ros2SourceConfig::with_staleness_limit`]); None in a
    /// file that does not write it.
    pub max_age_ms: Option<f64>,
    pub future_tolerance_ms: f64,
    pub idle_publish_ms: u64,
    pub publisher_window_ms: u64,
    pub base: BaseSource,
    pub base_frames: Vec<String>,
    pub tf_max_age_ms: f64,
    pub base2: Option<FixedBase>,
    /// base = "ndi": the tracker, the `[kortex.tracker]` schema (shared/hardware's
    /// `TrackerConfig`, checked there: the supervisor at load, the source at start).
    pub tracker: Option<toml::Table>,
}

impl Default for Ros2SourceConfig {
    fn default() -> Self {
        Ros2SourceConfig {
            joint_states: vec!["/joint_states".into()],
            joint_prefix: vec!["arm_1_".into(), "arm_2_".into()],
            joints: (1..=7).map(|j| format!("joint_{j}")).collect(),
            reliability: Reliability::Reliable,
            depth: 10,
            stamp: StampSource::Header,
            max_age_ms: None,
            future_tolerance_ms: 5.0,
            idle_publish_ms: 5,
            publisher_window_ms: 1000,
            base: BaseSource::Tf,
            base_frames: vec!["arm_1_base_link".into(), "arm_2_base_link".into()],
            tf_max_age_ms: 500.0,
            base2: None,
            tracker: None,
        }
    }
}

fn topic_ok(t: &str) -> bool {
    t.len() > 1 && t.starts_with('/') && !t.contains(char::is_whitespace)
}

/// The age limit of a reading where no staleness limit was given: the alert's default.
pub const DEFAULT_MAX_AGE_MS: f64 = 10.0;

impl Ros2SourceConfig {
    /// The section with `max_age_ms` set to the staleness limit (`[alert] staleness_limit_ms`,
    /// its one home), as the kortex backend's `arm_max_age_ms`: a lower value would turn a late
    /// reading into a FAULT before the system is blind, a higher one would serve joints the alert
    /// already judges stale. A file that writes another value is refused.
    pub fn with_staleness_limit(mut self, limit_ms: u64) -> Result<Self, Invalid> {
        match self.max_age_ms {
            Some(set) if set != limit_ms as f64 => Err(Invalid::new(
                "max_age_ms",
                format!(
                    "{set}: the age limit of a JointState reading is the staleness limit, \
                     [alert] staleness_limit_ms = {limit_ms}: remove the key (it is derived) or \
                     set the limit there"
                ),
            )),
            _ => {
                self.max_age_ms = Some(limit_ms as f64);
                Ok(self)
            }
        }
    }

    /// The age limit of a reading in ms: the derived staleness limit, or the alert's default
    /// before [`Ros2SourceConfig::with_staleness_limit`].
    pub fn max_age_ms(&self) -> f64 {
        self.max_age_ms.unwrap_or(DEFAULT_MAX_AGE_MS)
    }

    /// The joint names of arm `i` (0 = robot 1), in joint order.
    pub fn joint_names(&self, arm: usize) -> Vec<String> {
        let prefix = self.joint_prefix.get(arm).map_or("", String::as_str);
        self.joints.iter().map(|j| format!("{prefix}{j}")).collect()
    }

    /// The two arms of a file without `[[arms]]`: topics, prefixes and base frames in arm
    /// order (one topic: both arms'), arm 2's base from `base` (and `base2`).
    pub fn two_arms(&self) -> Result<Vec<Ros2Arm>, Invalid> {
        let base = match (self.base, &self.base2) {
            (BaseSource::Tf, _) => Ros2Base::Tf,
            (BaseSource::Ndi, _) => Ros2Base::Ndi,
            (BaseSource::Fixed, Some(b)) => Ros2Base::Fixed(b.clone()),
            (BaseSource::Fixed, None) => {
                return Err(Invalid::new(
                    "base2",
                    "base = \"fixed\" needs base2 = { xyz = [..], rpy = [..] }",
                ))
            }
        };
        let at = |v: &[String], i: usize| v.get(i).or(v.first()).cloned().unwrap_or_default();
        Ok((0..2)
            .map(|i| Ros2Arm {
                topic: at(&self.joint_states, i),
                prefix: at(&self.joint_prefix, i),
                base_frame: at(&self.base_frames, i),
                base: if i == 0 {
                    Ros2Base::World
                } else {
                    base.clone()
                },
            })
            .collect())
    }

    pub fn check(&self) -> Result<(), Invalid> {
        if !(1..=2).contains(&self.joint_states.len()) {
            return Err(Invalid::new(
                "joint_states",
                format!(
                    "{:?}: one topic (both arms) or two (arm 1's, arm 2's)",
                    self.joint_states
                ),
            ));
        }
        if let Some(t) = self.joint_states.iter().find(|t| !topic_ok(t)) {
            return Err(Invalid::new(
                "joint_states",
                format!("{t:?}: a ROS 2 topic name starts with '/' and has no spaces"),
            ));
        }
        if self.joint_prefix.len() != 2 {
            return Err(Invalid::new(
                "joint_prefix",
                format!("{:?}: two prefixes, arm 1's and arm 2's", self.joint_prefix),
            ));
        }
        if self.joints.len() != 7 || self.joints.iter().any(String::is_empty) {
            return Err(Invalid::new(
                "joints",
                format!(
                    "{:?}: the seven joint names of a Gen3, in order",
                    self.joints
                ),
            ));
        }
        let (a, b) = (self.joint_names(0), self.joint_names(1));
        if self.joint_states.len() == 1 && a.iter().any(|n| b.contains(n)) {
            return Err(Invalid::new(
                "joint_prefix",
                format!(
                    "{:?}: both arms on one topic need different joint names (prefixes)",
                    self.joint_prefix
                ),
            ));
        }
        if !(1..=1000).contains(&self.depth) {
            return Err(Invalid::new(
                "depth",
                format!("{}: must be 1..=1000", self.depth),
            ));
        }
        for (key, v) in [
            ("future_tolerance_ms", self.future_tolerance_ms),
            ("tf_max_age_ms", self.tf_max_age_ms),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Invalid::new(key, format!("{v}: must be a duration >= 0")));
            }
        }
        if self.idle_publish_ms == 0 {
            return Err(Invalid::new("idle_publish_ms", "0: must be at least 1"));
        }
        match self.base {
            BaseSource::Tf => {
                if self.base_frames.len() != 2 || self.base_frames.iter().any(String::is_empty) {
                    return Err(Invalid::new(
                        "base_frames",
                        format!(
                            "{:?}: robot 1's and robot 2's base frames",
                            self.base_frames
                        ),
                    ));
                }
            }
            BaseSource::Fixed => match &self.base2 {
                None => {
                    return Err(Invalid::new(
                        "base2",
                        "base = \"fixed\" needs base2 = { xyz = [..], rpy = [..] }",
                    ))
                }
                Some(b) if b.xyz.iter().chain(&b.rpy).any(|v| !v.is_finite()) => {
                    return Err(Invalid::new("base2", "not finite"))
                }
                Some(_) => {}
            },
            BaseSource::Ndi if self.tracker.is_none() => {
                return Err(Invalid::new(
                    "tracker",
                    "base = \"ndi\" needs a [ros2_source.tracker] table (mode, host, port, \
                     calibration: as [kortex.tracker])",
                ))
            }
            BaseSource::Ndi => {}
        }
        Ok(())
    }
}

impl Table for Ros2SourceConfig {
    const NAME: &'static str = "ros2_source";

    /// The table's own rules, and `max_age_ms` against `[alert] staleness_limit_ms` (an invalid
    /// `[alert]` is its own table's error: its default limit here).
    fn verify(&self, doc: &Document) -> Result<(), Invalid> {
        let limit = doc
            .table::<super::AlertConfig>("alert")
            .unwrap_or_default()
            .staleness_limit_ms;
        self.clone().with_staleness_limit(limit)?;
        if doc.has("arms") {
            per_arm_keys_refused(doc)?;
        }
        self.check()
    }
}

/// The keys of `[ros2_source]` that `[[arms]]` carries per arm: with `[[arms]]` each has its
/// one home there and is refused here (as `[fk] tool_length_m` beside `[[arms]] tool_length_m`).
/// `tracker` is not one: it is the one tracker of every arm on `base = "ndi"` (tool k on arm
/// k's cart), as `[kortex.tracker]`.
pub const PER_ARM_KEYS: [(&str, &str); 5] = [
    ("joint_states", "ros2_topic"),
    ("joint_prefix", "ros2_prefix"),
    ("base_frames", "ros2_base_frame"),
    ("base", "base"),
    ("base2", "base_xyz / base_rpy"),
];

fn per_arm_keys_refused(doc: &Document) -> Result<(), Invalid> {
    let Some(raw) = doc
        .get(Ros2SourceConfig::NAME)
        .and_then(toml::Value::as_table)
    else {
        return Ok(());
    };
    match PER_ARM_KEYS.iter().find(|(k, _)| raw.contains_key(*k)) {
        Some((key, home)) => Err(Invalid::new(
            *key,
            format!(
                "with [[arms]] each arm's {} is its [[arms]] {home} (one home): remove it here",
                match *key {
                    "joint_states" => "JointState topic",
                    "joint_prefix" => "joint-name prefix",
                    "base_frames" => "base frame",
                    _ => "base source",
                }
            ),
        )),
        None => Ok(()),
    }
}

/// Where one arm's base pose comes from on the ros2 backend.
#[derive(Clone, Debug, PartialEq)]
pub enum Ros2Base {
    /// Arm 1: its base is the world frame.
    World,
    /// The tf tree: the arm's base frame joined to arm 1's through their common ancestor.
    Tf,
    /// Measured once, in arm 1's base frame.
    Fixed(FixedBase),
    /// The NDI tracker of `[ros2_source.tracker]`: arm k's base is tool k relative to tool 1
    /// (robot 2's of a two-arm file: tool 2).
    Ndi,
}

/// One arm of the ros2 backend: its JointState topic, its joint-name prefix, its base frame and
/// where its base comes from. From `[ros2_source]` in a two-arm file, from `[[arms]]` otherwise
/// ([`ros2_arms`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Ros2Arm {
    pub topic: String,
    pub prefix: String,
    /// Its base frame in the tf tree (arm 1's: the frame every tf base is looked up in).
    pub base_frame: String,
    pub base: Ros2Base,
}

impl Ros2Arm {
    /// Its joint names, prefix + joint, in joint order.
    pub fn joint_names(&self, joints: &[String]) -> Vec<String> {
        joints
            .iter()
            .map(|j| format!("{}{j}", self.prefix))
            .collect()
    }
}

/// The arms of the ros2 backend: a file without `[[arms]]` is the two arms of `[ros2_source]`
/// (`joint_states`, `joint_prefix`, `base_frames`, `base`, `base2`, unchanged); with `[[arms]]`
/// each arm's `ros2_topic` (default "/joint_states"), `ros2_prefix` (default "arm_K_"),
/// `ros2_base_frame` (default prefix + "base_link") and `base` ("tf", "fixed", or "ndi": tool k
/// of the one `[ros2_source.tracker]` on arm k's cart, as the kortex backend's). Refused,
/// naming the entry and the key: two arms on one topic with the same joint names, two arms
/// with one tf base frame, a topic that is not a ROS name, an "ndi" base without
/// `[ros2_source.tracker]` (its content is the tracker's schema, checked by the supervisor and
/// the source: shared/hardware).
pub fn ros2_arms(doc: &Document, arms: &Arms) -> Result<Vec<Ros2Arm>, ConfigError> {
    if !arms.declared {
        let cfg: Ros2SourceConfig = doc.table(Ros2SourceConfig::NAME)?;
        return cfg
            .two_arms()
            .map_err(|e| doc.invalid(Ros2SourceConfig::NAME, e));
    }
    use crate::arms::BaseSource as ArmBase;
    let at = |i: usize, e: Invalid| doc.invalid_in_array("arms", i, e);
    let mut out: Vec<Ros2Arm> = Vec::new();
    for (i, a) in arms.arms.iter().enumerate() {
        let k = i + 1;
        let who = format!("arm {k} ({:?})", a.name);
        let topic = a
            .ros2_topic
            .clone()
            .unwrap_or_else(|| "/joint_states".into());
        if !topic_ok(&topic) {
            return Err(at(
                i,
                Invalid::new(
                    "ros2_topic",
                    format!(
                        "{who}: {topic:?}: a ROS 2 topic name starts with '/' and has no spaces"
                    ),
                ),
            ));
        }
        let prefix = a.ros2_prefix.clone().unwrap_or_else(|| format!("arm_{k}_"));
        if prefix.contains(char::is_whitespace) {
            return Err(at(
                i,
                Invalid::new("ros2_prefix", format!("{who}: {prefix:?} has white space")),
            ));
        }
        let base_frame = a
            .ros2_base_frame
            .clone()
            .unwrap_or_else(|| format!("{prefix}base_link"));
        if base_frame.trim().is_empty() {
            return Err(at(
                i,
                Invalid::new("ros2_base_frame", format!("{who}: an empty base frame")),
            ));
        }
        let base = match (i, a.base) {
            (0, _) => Ros2Base::World,
            (_, Some(ArmBase::Tf)) => Ros2Base::Tf,
            (_, Some(ArmBase::Fixed)) => Ros2Base::Fixed(FixedBase {
                xyz: a.base_xyz.unwrap_or_default(),
                rpy: a.base_rpy.unwrap_or_default(),
            }),
            (_, Some(ArmBase::Ndi)) => Ros2Base::Ndi,
            (_, b) => {
                return Err(at(
                    i,
                    Invalid::new(
                        "base",
                        format!(
                        "{who}: base = {:?} is not a base source of the ros2 backend (tf, fixed, ndi)",
                        b.map_or("none", |b| b.name())
                    ),
                    ),
                ))
            }
        };
        if let Some(j) = out
            .iter()
            .position(|o| o.topic == topic && o.prefix == prefix)
        {
            return Err(at(
                i,
                Invalid::new(
                    "ros2_prefix",
                    format!(
                        "arms {} and {k} both read the joints {prefix}joint_1 .. on {topic}: \
                         give them different ros2_prefix (or each its own ros2_topic)",
                        j + 1
                    ),
                ),
            ));
        }
        out.push(Ros2Arm {
            topic,
            prefix,
            base_frame,
            base,
        });
    }
    let tracker = doc
        .get(Ros2SourceConfig::NAME)
        .and_then(|t| t.get("tracker"))
        .is_some();
    if let (Some(i), false) = (out.iter().position(|a| a.base == Ros2Base::Ndi), tracker) {
        return Err(doc.invalid(
            Ros2SourceConfig::NAME,
            Invalid::new(
                "tracker",
                format!(
                    "arm {} ({:?}) has base = \"ndi\": it needs a [ros2_source.tracker] table \
                     (mode, host, port, one calibration per arm: as [kortex.tracker])",
                    i + 1,
                    arms.arms[i].name
                ),
            ),
        ));
    }
    // A tf base is arm 1's frame joined to the arm's: every frame looked up is used once.
    if out.iter().any(|a| a.base == Ros2Base::Tf) {
        for i in 1..out.len() {
            if out[i].base != Ros2Base::Tf {
                continue;
            }
            let clash = (0..i)
                .filter(|&j| j == 0 || out[j].base == Ros2Base::Tf)
                .find(|&j| out[j].base_frame == out[i].base_frame);
            if let Some(j) = clash {
                return Err(at(
                    i,
                    Invalid::new(
                        "ros2_base_frame",
                        format!(
                            "arms {} and {} both have the base frame {:?} in the tf tree: give \
                             each arm its own ros2_base_frame",
                            j + 1,
                            i + 1,
                            out[i].base_frame
                        ),
                    ),
                ));
            }
        }
    }
    Ok(out)
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    pub decimation: u32,
    pub status_hz: f64,
    pub markers_hz: f64,
    pub stale_ms: u64,
    pub poll_ms: u64,
    pub frame_id: String,
    pub depth: i32,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Ros2Config {
            decimation: 1,
            status_hz: 10.0,
            markers_hz: 10.0,
            stale_ms: 300,
            poll_ms: 2,
            frame_id: "arm_1_base_link".into(),
            depth: 10,
        }
    }
}

impl Ros2Config {
    pub fn check(&self) -> Result<(), Invalid> {
        if self.decimation == 0 {
            return Err(Invalid::new("decimation", "0: must be at least 1"));
        }
        if !(self.status_hz.is_finite() && self.status_hz > 0.0 && self.status_hz <= 1000.0) {
            return Err(Invalid::new(
                "status_hz",
                format!("{}: must be in (0, 1000]", self.status_hz),
            ));
        }
        if !(self.markers_hz.is_finite() && (0.0..=100.0).contains(&self.markers_hz)) {
            return Err(Invalid::new(
                "markers_hz",
                format!("{}: must be in [0, 100] (0 = off)", self.markers_hz),
            ));
        }
        if self.stale_ms == 0 {
            return Err(Invalid::new("stale_ms", "0: must be at least 1"));
        }
        if !(1..=100).contains(&self.poll_ms) {
            return Err(Invalid::new(
                "poll_ms",
                format!("{}: must be 1..=100", self.poll_ms),
            ));
        }
        if self.frame_id.is_empty() {
            return Err(Invalid::new("frame_id", "empty: robot 1's base frame"));
        }
        if !(1..=1000).contains(&self.depth) {
            return Err(Invalid::new(
                "depth",
                format!("{}: must be 1..=1000", self.depth),
            ));
        }
        Ok(())
    }
}

impl Table for Ros2Config {
    const NAME: &'static str = "ros2";

    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        self.check()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_errors_name_the_key() {
        Ros2SourceConfig::default().check().unwrap();
        Ros2Config::default().check().unwrap();
        assert_eq!(
            Ros2SourceConfig::default().joint_names(1)[6],
            "arm_2_joint_7"
        );
        let same = Ros2SourceConfig {
            joint_prefix: vec![String::new(), String::new()],
            ..Default::default()
        };
        assert_eq!(same.check().unwrap_err().key, "joint_prefix");
        let per_arm = Ros2SourceConfig {
            joint_states: vec!["/arm_1/joint_states".into(), "/arm_2/joint_states".into()],
            joint_prefix: vec![String::new(), String::new()],
            ..Default::default()
        };
        per_arm.check().unwrap();
        let bad = Ros2SourceConfig {
            joint_states: vec!["joint_states".into()],
            ..Default::default()
        };
        assert_eq!(bad.check().unwrap_err().key, "joint_states");
        let fixed = Ros2SourceConfig {
            base: BaseSource::Fixed,
            ..Default::default()
        };
        assert_eq!(fixed.check().unwrap_err().key, "base2");
        let ndi = Ros2SourceConfig {
            base: BaseSource::Ndi,
            ..Default::default()
        };
        assert_eq!(ndi.check().unwrap_err().key, "tracker");
        let r = Ros2Config {
            decimation: 0,
            ..Default::default()
        };
        assert_eq!(r.check().unwrap_err().key, "decimation");
    }

    #[test]
    fn max_age_is_the_staleness_limit_derived_and_another_value_is_refused() {
        let derived = Ros2SourceConfig::default()
            .with_staleness_limit(25)
            .unwrap();
        assert_eq!(derived.max_age_ms, Some(25.0));
        assert_eq!(derived.max_age_ms(), 25.0);
        let same = Ros2SourceConfig {
            max_age_ms: Some(25.0),
            ..Default::default()
        };
        assert_eq!(same.with_staleness_limit(25).unwrap().max_age_ms(), 25.0);
        let other = Ros2SourceConfig {
            max_age_ms: Some(500.0),
            ..Default::default()
        };
        let e = other.with_staleness_limit(10).unwrap_err();
        assert_eq!(e.key, "max_age_ms");
        assert!(
            e.message.starts_with("500:") && e.message.contains("staleness_limit_ms = 10"),
            "{}",
            e.message
        );
    }

    const THREE: &str = r#"
[acquire]
backend = "ros2"

[[arms]]
name = "camera"

[[arms]]
name = "left"
base = "tf"

[[arms]]
name = "right"
base = "fixed"
base_xyz = [1.2, 1.2, 0.0]
base_rpy = [0.0, 0.0, -1.5]
"#;

    fn plan(text: &str) -> Result<Vec<Ros2Arm>, ConfigError> {
        let doc = Document::parse(std::path::Path::new("p.toml"), text).unwrap();
        let arms = crate::load_arms(&doc)?;
        doc.load_table::<Ros2SourceConfig>()?;
        ros2_arms(&doc, &arms)
    }

    #[test]
    fn three_arms_from_arms_entries_and_two_from_ros2_source_unchanged() {
        let p = plan(THREE).unwrap();
        assert_eq!(p.len(), 3);
        assert!(p.iter().all(|a| a.topic == "/joint_states"));
        let prefixes: Vec<&str> = p.iter().map(|a| a.prefix.as_str()).collect();
        assert_eq!(prefixes, ["arm_1_", "arm_2_", "arm_3_"]);
        assert_eq!(p[1].base_frame, "arm_2_base_link");
        assert_eq!(
            p[2].joint_names(&Ros2SourceConfig::default().joints)[6],
            "arm_3_joint_7"
        );
        assert_eq!((&p[0].base, &p[1].base), (&Ros2Base::World, &Ros2Base::Tf));
        assert_eq!(
            p[2].base,
            Ros2Base::Fixed(FixedBase {
                xyz: [1.2, 1.2, 0.0],
                rpy: [0.0, 0.0, -1.5]
            })
        );
        // One topic per arm, joints without prefixes, frames named.
        let per_arm = THREE
            .replace(
                "name = \"camera\"",
                "name = \"camera\"\nros2_topic = \"/a/joint_states\"\nros2_prefix = \"\"\nros2_base_frame = \"a_base\"",
            )
            .replace(
                "name = \"left\"",
                "name = \"left\"\nros2_topic = \"/b/joint_states\"\nros2_prefix = \"\"\nros2_base_frame = \"b_base\"",
            );
        let p = plan(&per_arm).unwrap();
        assert_eq!(p[0].topic, "/a/joint_states");
        assert_eq!(
            (p[1].prefix.as_str(), p[1].base_frame.as_str()),
            ("", "b_base")
        );
        // A two-arm file: [ros2_source] as ever.
        let two = "[acquire]\nbackend = \"ros2\"\n[ros2_source]\njoint_states = [\"/a\", \"/b\"]\njoint_prefix = [\"\", \"\"]\n";
        let p = plan(two).unwrap();
        assert_eq!((p[0].topic.as_str(), p[1].topic.as_str()), ("/a", "/b"));
        assert_eq!(p[1].base_frame, "arm_2_base_link");
        assert_eq!(
            p,
            Ros2SourceConfig {
                joint_states: vec!["/a".into(), "/b".into()],
                joint_prefix: vec![String::new(), String::new()],
                ..Default::default()
            }
            .two_arms()
            .unwrap()
        );
    }

    #[test]
    fn with_arms_the_per_arm_keys_of_ros2_source_and_every_clash_are_refused() {
        for (key, home) in PER_ARM_KEYS {
            let value = match key {
                "base" => "\"tf\"",
                "base2" => "{ xyz = [1.0, 0.0, 0.0] }",
                _ => "[\"x\", \"y\"]",
            };
            let e = plan(&format!("{THREE}\n[ros2_source]\n{key} = {value}\n")).unwrap_err();
            assert_eq!(
                (e.table.as_deref(), e.key.as_deref()),
                (Some("ros2_source"), Some(key)),
                "{e}"
            );
            assert!(
                e.message.contains(home) && e.message.contains("one home"),
                "{e}"
            );
        }
        // Two arms on one topic with one prefix.
        let e = plan(&THREE.replace(
            "name = \"right\"",
            "name = \"right\"\nros2_prefix = \"arm_2_\"",
        ))
        .unwrap_err();
        assert_eq!(
            (e.key.as_deref(), e.line),
            (Some("ros2_prefix"), Some(14)),
            "{e}"
        );
        assert!(
            e.message
                .contains("arms 2 and 3 both read the joints arm_2_joint_1"),
            "{e}"
        );
        // Two tf bases with one frame (and arm 1's frame is the reference).
        let e = plan(&THREE.replace(
            "name = \"left\"",
            "name = \"left\"\nros2_base_frame = \"arm_1_base_link\"",
        ))
        .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("ros2_base_frame"), "{e}");
        assert!(
            e.message.contains("arms 1 and 2 both have the base frame"),
            "{e}"
        );
        let e = plan(&THREE.replace(
            "name = \"left\"",
            "name = \"left\"\nros2_topic = \"joints\"",
        ))
        .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("ros2_topic"), "{e}");
        // An NDI base without the tracker's table: refused, naming the table and the arm.
        let ndi = THREE.replace("base = \"tf\"", "base = \"ndi\"");
        let e = plan(&ndi).unwrap_err();
        assert_eq!(
            (e.table.as_deref(), e.key.as_deref()),
            (Some("ros2_source"), Some("tracker")),
            "{e}"
        );
        assert!(
            e.message.starts_with("arm 2 (\"left\") has base = \"ndi\"")
                && e.message.contains("[ros2_source.tracker]"),
            "{e}"
        );
        // A ros2 key on another backend.
        let e = plan(
            &THREE
                .replace(
                    "backend = \"ros2\"",
                    "backend = \"mock\"\nscenario = \"x.toml\"",
                )
                .replace("base = \"tf\"", "base = \"scenario\"\nros2_prefix = \"l_\"")
                .replace("base = \"fixed\"", "base = \"scenario\"")
                .replace(
                    "base_xyz = [1.2, 1.2, 0.0]\nbase_rpy = [0.0, 0.0, -1.5]\n",
                    "",
                ),
        )
        .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("ros2_prefix"), "{e}");
        assert!(e.message.contains("is for backend = \"ros2\""), "{e}");
    }

    #[test]
    fn ndi_bases_with_arms_any_mix_with_the_one_tracker_table() {
        // Arm 2 from tool 2, arm 3 fixed, arm 4 from tool 4: one tracker table for all.
        let four = THREE.replace("base = \"tf\"", "base = \"ndi\"")
            + "\n[[arms]]\nname = \"assist\"\nbase = \"ndi\"\n\n[ros2_source.tracker]\nmode = \"capi\"\n";
        let p = plan(&four).unwrap();
        let bases: Vec<&Ros2Base> = p.iter().map(|a| &a.base).collect();
        assert_eq!(bases[0], &Ros2Base::World);
        assert_eq!((bases[1], bases[3]), (&Ros2Base::Ndi, &Ros2Base::Ndi));
        assert!(matches!(bases[2], Ros2Base::Fixed(_)), "{bases:?}");
        // Without [[arms]]: robot 2 on the tracker as ever.
        let two = "[acquire]\nbackend = \"ros2\"\n[ros2_source]\nbase = \"ndi\"\n[ros2_source.tracker]\nmode = \"capi\"\n";
        assert_eq!(plan(two).unwrap()[1].base, Ros2Base::Ndi);
    }

    #[test]
    fn a_file_is_refused_naming_file_key_and_both_values() {
        let text = "[alert]\nstaleness_limit_ms = 20\n\n[ros2_source]\nmax_age_ms = 10\n";
        let doc = Document::parse(std::path::Path::new("pipeline.toml"), text).unwrap();
        let e = doc
            .load_table::<Ros2SourceConfig>()
            .unwrap_err()
            .to_string();
        for want in [
            "pipeline.toml",
            "ros2_source",
            "max_age_ms",
            "10",
            "staleness_limit_ms = 20",
        ] {
            assert!(e.contains(want), "{want:?} not in {e}");
        }
        let ok = "[alert]\nstaleness_limit_ms = 20\n\n[ros2_source]\nmax_age_ms = 20\n";
        let doc = Document::parse(std::path::Path::new("pipeline.toml"), ok).unwrap();
        doc.load_table::<Ros2SourceConfig>().unwrap();
        let unset = "[alert]\nstaleness_limit_ms = 20\n\n[ros2_source]\n";
        let doc = Document::parse(std::path::Path::new("pipeline.toml"), unset).unwrap();
        doc.load_table::<Ros2SourceConfig>().unwrap();
    }
}
