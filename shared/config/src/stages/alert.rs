//! The `[alert]` section of the pipeline TOML: thresholds, budgets, outputs. Every key has a
//! default (docs/alert.md lists them); unknown keys are rejected so that a typo cannot silently
//! leave a threshold at its default.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("alert config: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("alert config: {field} = {value}: {why}")]
    Invalid {
        field: &'static str,
        value: String,
        why: &'static str,
    },
}

/// Where the audible warning goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SoundKind {
    /// No sound.
    Null,
    /// Write each tone played to a WAV file in `sound_dir` (tests, silent machines).
    Wav,
    /// The cart's sound device through `aplay` or `paplay`; falls back to null with a warning.
    Device,
}

/// How the live status line is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StatusMode {
    /// Redrawn in place on a terminal, plain periodic lines otherwise.
    Auto,
    /// Always one line per interval.
    Plain,
    /// No status line.
    Off,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlertConfig {
    /// WARNING when the axis-to-axis distance (analytical or neural) falls below this (m).
    pub warn_axis_m: f64,
    /// ... and it clears only above this (m, hysteresis; >= warn_axis_m).
    pub clear_axis_m: f64,
    /// Optional WARNING threshold on the surface (capsule) distance (m).
    pub warn_surface_m: Option<f64>,
    /// Its clearing level (m); default warn_surface_m + (clear_axis_m - warn_axis_m).
    pub clear_surface_m: Option<f64>,
    /// WARNING (`mesh_below`) when the mesh surface clearance (the convex hulls of the Gen3
    /// link meshes, negative when they overlap) falls below this (m), on every sample that
    /// carries one (`[distance] mesh = true`); 0 turns the mesh rule off. The default, 0.05 m,
    /// is the surface clearance the paper's 0.2 m axis rule stands for (0.2 m minus two 75 mm
    /// cylinder radii), held on the arm's real shape; docs/geometry.md has the figures.
    pub warn_mesh_m: f64,
    /// Its clearing level (m); default warn_mesh_m + (clear_axis_m - warn_axis_m).
    pub clear_mesh_m: Option<f64>,
    /// Samples without any warning reason before WARNING may be left (the hold time in samples:
    /// 200 = 200 ms at 1 kHz; counted in samples so that replays at any speed decide alike).
    pub hold_samples: u32,
    /// Consecutive fresh, valid samples without any fault reason before FAULT may be left.
    pub fault_hold_samples: u32,
    /// The staleness limit (ms): the system is blind, and FAULT (stale input), when the latest
    /// fresh valid analytical decision is older than this, counted from the sample's
    /// acquisition. Derived in docs/alert.md from the arms' closing speed and the margin the
    /// threshold leaves; every latency budget is a fraction of it.
    pub staleness_limit_ms: u64,
    /// An analytical sample older than this at arrival (acquisition to alert, µs) is counted
    /// and shown as a missed budget (a notice, not a FAULT while within the staleness limit).
    pub analytical_budget_us: u64,
    /// Fuse the neural estimate (false when the pipeline runs no infer stage).
    pub use_neural: bool,
    /// A neural estimate older than this at arrival (µs) is late and not fused.
    pub neural_budget_us: u64,
    /// Consecutive samples without a timely, valid neural estimate before the neural path is
    /// reported absent (the `neural_missing` notice; not a FAULT: the analytical path decides).
    pub neural_miss_limit: u32,
    /// |analytical axis - neural| above this (m) counts as a disagreement ...
    pub disagreement_m: f64,
    /// ... and this many consecutive disagreements are a FAULT.
    pub disagreement_samples: u32,
    /// Health silent for longer than this (ms) is a FAULT; 0 = Health not required (a stage
    /// run without a supervisor).
    pub health_deadline_ms: u64,
    /// The JSONL transition log; none = no log.
    pub event_log: Option<PathBuf>,
    pub sound: SoundKind,
    /// Folder of the WAV sink's files.
    pub sound_dir: PathBuf,
    pub status: StatusMode,
    /// Status line period (ms).
    pub status_interval_ms: u64,
    /// Housekeeping tick of the live stage (ms): deadlines of Health and of pending neural
    /// estimates, the status line, shutdown.
    pub tick_ms: u64,
    /// The stopping horizon (ms): WARNING (`predicted_below`) when the axis distance predicted
    /// this far ahead at its current rate falls below `warn_axis_m`. The default is the sum of
    /// the pipeline's worst fresh latency, the teleoperation stop and the Gen3's braking
    /// (docs/prediction.md, with the figures used); 0 turns the prediction off.
    pub horizon_ms: u64,
    /// A sample without a prediction (its distance rates missing or invalid: joint velocities
    /// invalid) is a FAULT (`prediction_missing`) instead of a notice.
    pub prediction_required: bool,
    /// How long an audio pause silences the alarm when the request names no duration (s): the
    /// operator page's button and `clearance-alert --pause 0`. IEC 60601-1-8's audio pause;
    /// the display still shows the alarm. At most `audio_pause_max_s`.
    pub audio_pause_s: u64,
    /// The longest audio pause a request may ask for (s); longer requests are cut to it. At
    /// most 300: a pause is a nurse's "not now", not an off switch.
    pub audio_pause_max_s: u64,
    /// A WARNING (medium priority) sounding unanswered (no pause) for longer than this (s)
    /// escalates: its bursts repeat at the shorter interval; the escalation is logged.
    pub escalate_after_s: f64,
    /// The start-up FAULT (no data yet) is shown but not sounded for this long (s) after the
    /// alert stage starts, while the arms connect; a cart still blind after it sounds its high
    /// priority alarm. 0 sounds at once; at most 60.
    pub startup_grace_s: f64,
}

/// The longest start-up grace `startup_grace_s` may allow (s): a cart blind for longer must sound.
pub const MAX_STARTUP_GRACE_S: f64 = 60.0;

/// The longest audio pause `audio_pause_max_s` may allow (s).
pub const MAX_AUDIO_PAUSE_S: u64 = 300;

/// The default mesh warning threshold (m): see [`AlertConfig::warn_mesh_m`].
pub const DEFAULT_WARN_MESH_M: f64 = 0.05;

/// The default stopping horizon (ms), derived in docs/prediction.md: 10 ms pipeline latency
/// (the staleness limit: the oldest decision that is still fresh) + 20 ms teleoperation stop +
/// 125 ms of Gen3 braking from 0.5 m/s, rounded up.
pub const DEFAULT_HORIZON_MS: u64 = 160;

impl Default for AlertConfig {
    fn default() -> Self {
        AlertConfig {
            warn_axis_m: 0.20,
            clear_axis_m: 0.22,
            warn_surface_m: None,
            clear_surface_m: None,
            warn_mesh_m: DEFAULT_WARN_MESH_M,
            clear_mesh_m: None,
            hold_samples: 200,
            fault_hold_samples: 200,
            staleness_limit_ms: 10,
            analytical_budget_us: 2_000,
            use_neural: true,
            neural_budget_us: 2_000,
            neural_miss_limit: 100,
            disagreement_m: 0.15,
            disagreement_samples: 100,
            health_deadline_ms: 0,
            event_log: Some(PathBuf::from("alert-events.jsonl")),
            sound: SoundKind::Null,
            sound_dir: PathBuf::from("alert-sounds"),
            status: StatusMode::Auto,
            status_interval_ms: 100,
            tick_ms: 10,
            horizon_ms: DEFAULT_HORIZON_MS,
            prediction_required: false,
            audio_pause_s: 120,
            audio_pause_max_s: MAX_AUDIO_PAUSE_S,
            escalate_after_s: 10.0,
            startup_grace_s: 10.0,
        }
    }
}

impl AlertConfig {
    /// Parse the body of an `[alert]` section (keys only) and validate it.
    pub fn from_section_str(text: &str) -> Result<Self, ConfigError> {
        let config: AlertConfig = toml::from_str(text)?;
        config.validated()
    }

    /// The `[alert]` section of a whole pipeline TOML file (defaults if the section is absent).
    pub fn from_pipeline_str(text: &str) -> Result<Self, ConfigError> {
        #[derive(Deserialize)]
        struct Pipeline {
            #[serde(default)]
            alert: Option<toml::Value>,
        }
        let pipeline: Pipeline = toml::from_str(text)?;
        match pipeline.alert {
            Some(section) => Self::from_value(section),
            None => Ok(AlertConfig::default()),
        }
    }

    /// From an already parsed `[alert]` table.
    pub fn from_value(section: toml::Value) -> Result<Self, ConfigError> {
        let config: AlertConfig = section.try_into()?;
        config.validated()
    }

    /// The surface clearing level, defaulted from the axis hysteresis band.
    pub fn surface_clear_m(&self) -> Option<f64> {
        self.warn_surface_m.map(|w| {
            self.clear_surface_m
                .unwrap_or(w + (self.clear_axis_m - self.warn_axis_m))
        })
    }

    /// The mesh rule's warning and clearing levels; None when it is off (`warn_mesh_m = 0`).
    pub fn mesh_levels(&self) -> Option<(f64, f64)> {
        (self.warn_mesh_m > 0.0).then(|| {
            let clear = self
                .clear_mesh_m
                .unwrap_or(self.warn_mesh_m + (self.clear_axis_m - self.warn_axis_m));
            (self.warn_mesh_m, clear)
        })
    }

    /// How often the live stage checks the staleness limit while the analytical input is
    /// silent: a fifth of the limit (at least 1 ms), so that blindness is detected within
    /// 1.2 x the limit of the last fresh sample's acquisition.
    pub fn staleness_check(&self) -> std::time::Duration {
        std::time::Duration::from_micros((self.staleness_limit_ms * 200).max(1000))
    }

    /// Check every value; the error names the key and the value.
    pub fn validated(self) -> Result<Self, ConfigError> {
        fn bad(field: &'static str, value: impl ToString, why: &'static str) -> ConfigError {
            ConfigError::Invalid {
                field,
                value: value.to_string(),
                why,
            }
        }
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, v, "must be a finite number > 0"))
            }
        };
        positive("warn_axis_m", self.warn_axis_m)?;
        positive("clear_axis_m", self.clear_axis_m)?;
        if self.clear_axis_m < self.warn_axis_m {
            return Err(bad(
                "clear_axis_m",
                self.clear_axis_m,
                "must be >= warn_axis_m",
            ));
        }
        if let Some(w) = self.warn_surface_m {
            positive("warn_surface_m", w)?;
        } else if let Some(c) = self.clear_surface_m {
            return Err(bad("clear_surface_m", c, "needs warn_surface_m"));
        }
        if let (Some(w), Some(c)) = (self.warn_surface_m, self.clear_surface_m) {
            positive("clear_surface_m", c)?;
            if c < w {
                return Err(bad("clear_surface_m", c, "must be >= warn_surface_m"));
            }
        }
        if !(self.warn_mesh_m.is_finite() && self.warn_mesh_m >= 0.0) {
            return Err(bad(
                "warn_mesh_m",
                self.warn_mesh_m,
                "must be a finite number >= 0 (0 turns the mesh rule off)",
            ));
        }
        if let Some(c) = self.clear_mesh_m {
            if self.warn_mesh_m == 0.0 {
                return Err(bad("clear_mesh_m", c, "needs warn_mesh_m > 0"));
            }
            positive("clear_mesh_m", c)?;
            if c < self.warn_mesh_m {
                return Err(bad("clear_mesh_m", c, "must be >= warn_mesh_m"));
            }
        }
        positive("disagreement_m", self.disagreement_m)?;
        for (field, v) in [
            ("staleness_limit_ms", self.staleness_limit_ms),
            ("analytical_budget_us", self.analytical_budget_us),
            ("neural_budget_us", self.neural_budget_us),
            ("status_interval_ms", self.status_interval_ms),
            ("tick_ms", self.tick_ms),
        ] {
            if v == 0 {
                return Err(bad(field, v, "must be > 0"));
            }
        }
        if self.analytical_budget_us > self.staleness_limit_ms * 1000 {
            return Err(bad(
                "analytical_budget_us",
                self.analytical_budget_us,
                "must be within the staleness limit (staleness_limit_ms x 1000)",
            ));
        }
        if self.horizon_ms > 10_000 {
            return Err(bad(
                "horizon_ms",
                self.horizon_ms,
                "must be at most 10000 (a linear prediction that far ahead means nothing)",
            ));
        }
        if self.prediction_required && self.horizon_ms == 0 {
            return Err(bad(
                "prediction_required",
                self.prediction_required,
                "needs horizon_ms > 0 (0 turns the prediction off)",
            ));
        }
        if self.audio_pause_max_s == 0 || self.audio_pause_max_s > MAX_AUDIO_PAUSE_S {
            return Err(bad(
                "audio_pause_max_s",
                self.audio_pause_max_s,
                "must be between 1 and 300 (a pause is not an off switch)",
            ));
        }
        if self.audio_pause_s == 0 || self.audio_pause_s > self.audio_pause_max_s {
            return Err(bad(
                "audio_pause_s",
                self.audio_pause_s,
                "must be between 1 and audio_pause_max_s",
            ));
        }
        if !(self.escalate_after_s.is_finite() && self.escalate_after_s > 0.0) {
            return Err(bad(
                "escalate_after_s",
                self.escalate_after_s,
                "must be a finite number > 0",
            ));
        }
        if !(self.startup_grace_s.is_finite()
            && (0.0..=MAX_STARTUP_GRACE_S).contains(&self.startup_grace_s))
        {
            return Err(bad(
                "startup_grace_s",
                self.startup_grace_s,
                "must be between 0 and 60 (a cart blind for longer must sound)",
            ));
        }
        for (field, v) in [
            ("neural_miss_limit", self.neural_miss_limit),
            ("disagreement_samples", self.disagreement_samples),
        ] {
            if v == 0 {
                return Err(bad(field, v, "must be > 0"));
            }
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_threshold() {
        let c = AlertConfig::from_section_str("").unwrap();
        assert_eq!(c, AlertConfig::default());
        assert_eq!(c.warn_axis_m, 0.2);
        assert!(c.clear_axis_m > c.warn_axis_m);
        assert_eq!(c.surface_clear_m(), None);
        assert_eq!(c.warn_mesh_m, 0.05);
        let (warn, clear) = c.mesh_levels().unwrap();
        assert!(warn == 0.05 && (clear - 0.07).abs() < 1e-12);
    }

    #[test]
    fn mesh_rule_levels_and_errors() {
        let c = AlertConfig::from_section_str("warn_mesh_m = 0\n").unwrap();
        assert_eq!(c.mesh_levels(), None, "0 turns the mesh rule off");
        let c = AlertConfig::from_section_str("warn_mesh_m = 0.03\nclear_mesh_m = 0.04\n").unwrap();
        assert_eq!(c.mesh_levels(), Some((0.03, 0.04)));
        for (text, key) in [
            ("warn_mesh_m = -0.01\n", "warn_mesh_m"),
            ("warn_mesh_m = nan\n", "warn_mesh_m"),
            ("warn_mesh_m = 0.05\nclear_mesh_m = 0.04\n", "clear_mesh_m"),
            ("warn_mesh_m = 0\nclear_mesh_m = 0.04\n", "clear_mesh_m"),
            ("warn_mesh = 0.05\n", "warn_mesh"),
        ] {
            let e = AlertConfig::from_section_str(text).unwrap_err().to_string();
            assert!(e.contains(key), "{text:?}: {e}");
        }
    }

    #[test]
    fn pipeline_section_is_read_and_others_ignored() {
        let c = AlertConfig::from_pipeline_str(
            "[acquire]\nrate_hz = 1000\n[alert]\nwarn_axis_m = 0.25\nclear_axis_m = 0.3\nwarn_surface_m = 0.05\nsound = \"wav\"\n",
        )
        .unwrap();
        assert_eq!(c.warn_axis_m, 0.25);
        assert_eq!(c.sound, SoundKind::Wav);
        assert!((c.surface_clear_m().unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(
            AlertConfig::from_pipeline_str("[acquire]\n").unwrap(),
            AlertConfig::default()
        );
    }

    #[test]
    fn bad_values_name_the_key() {
        let e = AlertConfig::from_section_str("warn_axis_m = 0.3\nclear_axis_m = 0.2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("clear_axis_m") && e.contains("0.2"), "{e}");
        let e = AlertConfig::from_section_str("warn_axis_m = nan\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("warn_axis_m") && e.contains("NaN"), "{e}");
        let e = AlertConfig::from_section_str("warn_axs_m = 0.3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("warn_axs_m"), "{e}");
        let e = AlertConfig::from_section_str("staleness_limit_ms = 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("staleness_limit_ms"), "{e}");
        let e = AlertConfig::from_section_str("clear_surface_m = 0.1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("warn_surface_m"), "{e}");
        let e = AlertConfig::from_section_str("horizon_ms = 0\nprediction_required = true\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("prediction_required") && e.contains("horizon_ms"),
            "{e}"
        );
        let e = AlertConfig::from_section_str("horizon_ms = 60000\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("horizon_ms = 60000"), "{e}");
        let c = AlertConfig::from_section_str("horizon_ms = 0\n").unwrap();
        assert_eq!(c.horizon_ms, 0);
        for (text, key) in [
            ("audio_pause_max_s = 301\n", "audio_pause_max_s = 301"),
            ("audio_pause_max_s = 0\n", "audio_pause_max_s = 0"),
            ("audio_pause_s = 0\n", "audio_pause_s = 0"),
            ("audio_pause_max_s = 60\n", "audio_pause_s = 120"),
            ("escalate_after_s = 0\n", "escalate_after_s = 0"),
            ("escalate_after_s = nan\n", "escalate_after_s = NaN"),
            ("startup_grace_s = 61\n", "startup_grace_s = 61"),
            ("startup_grace_s = -1\n", "startup_grace_s = -1"),
        ] {
            let e = AlertConfig::from_section_str(text).unwrap_err().to_string();
            assert!(e.contains(key), "{text:?}: {e}");
        }
        let c = AlertConfig::from_section_str(
            "audio_pause_s = 30\naudio_pause_max_s = 60\nescalate_after_s = 2.5\n",
        )
        .unwrap();
        assert_eq!((c.audio_pause_s, c.audio_pause_max_s), (30, 60));
        assert_eq!(c.escalate_after_s, 2.5);
        let e = AlertConfig::from_section_str("sound = \"loud\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("loud"), "{e}");
    }
}
