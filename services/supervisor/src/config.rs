//! The supervisor's part of the pipeline TOML: the `[supervisor]` table and its `[[supervisor.stages]]`.
//!
//! The same file is handed to every stage as `--config <file>`; each reader takes only its own
//! tables, so unknown tables are ignored here.

use std::path::{Path, PathBuf};
use std::time::Duration;

use clearance_messages::topics::{self, Ports};
use serde::Deserialize;

/// Everything wrong with a pipeline file, named so that the user can fix it.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parse {
        path: PathBuf,
        source: toml::de::Error,
    },
    #[error("{path}: [supervisor] {field}: {reason}")]
    Invalid {
        path: PathBuf,
        field: String,
        reason: String,
    },
}

#[derive(Debug, Clone, Deserialize)]
struct File {
    supervisor: SupervisorConfig,
}

/// The `[supervisor]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Period of the Health heartbeat and of the stale-resource sweep (Node::list).
    #[serde(default = "default_tick_ms")]
    pub tick_ms: u64,
    /// Period at which the supervisor drains the topics it watches and checks their deadlines.
    /// It is not woken by each sample, so that it never competes with the stages for a core on
    /// the sample path; the subscriber buffers (64 samples) hold far more than one period.
    #[serde(default = "default_watch_ms")]
    pub watch_ms: u64,
    /// Stop the run after this many seconds (0: run until a `finishes_run` stage ends or a signal).
    #[serde(default)]
    pub max_seconds: f64,
    /// After a `finishes_run` stage ended, let the downstream stages drain for this long.
    #[serde(default = "default_drain_ms")]
    pub drain_ms: u64,
    /// Time a stage gets to exit after SIGTERM before it is killed.
    #[serde(default = "default_grace_ms")]
    pub grace_ms: u64,
    /// Latency budgets measured from the payload stamps.
    #[serde(default)]
    pub budgets: Budgets,
    /// Real-time settings of the supervisor itself (its watchers must keep up with the stages
    /// when those run SCHED_FIFO, or it loses samples from its subscriber buffers), applied to
    /// itself at start like a stage's.
    #[serde(default)]
    pub realtime: Realtime,
    /// Where to write the summary as JSON (optional; the text summary always goes to stdout).
    #[serde(default)]
    pub summary_json: Option<PathBuf>,
    /// The stages, started in this order and stopped in this order (upstream first, so that
    /// downstream stages see their inputs close and drain).
    #[serde(rename = "stages")]
    pub stages: Vec<StageConfig>,
}

/// End-to-end budgets (per-hop budgets are per stage).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budgets {
    /// Acquisition to the alert decision on the analytical path.
    #[serde(default = "default_e2e_us")]
    pub end_to_end_us: u64,
    /// Acquisition to the neural estimate.
    #[serde(default = "default_neural_us")]
    pub neural_us: u64,
}

impl Default for Budgets {
    fn default() -> Self {
        Self {
            end_to_end_us: default_e2e_us(),
            neural_us: default_neural_us(),
        }
    }
}

/// One `[[supervisor.stages]]` entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    /// Short name used in logs, Health and the summary ("acquire", "fk", ...).
    pub name: String,
    /// Executable name, looked up next to the supervisor's own executable (or an absolute path).
    pub binary: String,
    /// Arguments after `--config <file>`.
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment variables for this stage.
    #[serde(default)]
    pub env: std::collections::BTreeMap<String, String>,
    /// For a binary that is not one of the pipeline's own (a test stand-in, a wrapper): the
    /// kind of stage whose ports it has (`ports = "acquire"`). Otherwise the kind is the
    /// binary's (`clearance-fk`: fk).
    #[serde(default)]
    pub ports: Option<String>,
    /// The topic this stage publishes (a service name), watched with `deadline_ms`: derived from
    /// its kind's ports ([`crate::graph::derive`]), never written in the file.
    #[serde(skip)]
    pub publishes: Option<String>,
    /// The topics this stage reads in this run (for Health's input status: closed while their
    /// publisher is down): derived like `publishes`.
    #[serde(skip)]
    pub inputs: Vec<String>,
    /// Longest silence allowed on `publishes` before it is a fault.
    #[serde(default = "default_deadline_ms")]
    pub deadline_ms: u64,
    /// Budget of this stage's hop (from its input's stamp to its own publish stamp).
    #[serde(default = "default_hop_us")]
    pub hop_budget_us: u64,
    /// When this stage exits with status 0 the run is over (the mock scenario finished).
    #[serde(default)]
    pub finishes_run: bool,
    /// Off the safety path (the view, the recorder): it only subscribes; its faults are shown in
    /// Health and it is restarted like any stage, but the alert never goes FAULT for it.
    #[serde(default)]
    pub observer: bool,
    /// `false`: listed but not started (e.g. the view in the bench configs; `--enable NAME`
    /// starts it for one run).
    #[serde(default = "default_enabled")]
    pub enabled: bool,
    #[serde(default)]
    pub restart: RestartPolicy,
    #[serde(default)]
    pub realtime: Realtime,
}

impl StageConfig {
    /// The ports of its kind: `ports` where set, else its binary's; None for a binary that is
    /// not one of the pipeline's (it reads and publishes nothing the supervisor watches).
    pub fn kind(&self) -> Option<&'static Ports> {
        match &self.ports {
            Some(kind) => topics::ports(kind),
            None => topics::ports_of_binary(&self.binary),
        }
    }
}

/// The keys a stage entry had while the file declared the graph: each one written, as the
/// field (`stages[1] (fk).inputs`) and why it is an error.
pub fn retired_port_keys(supervisor: &toml::Value) -> Vec<(String, String)> {
    let Some(stages) = supervisor.get("stages").and_then(toml::Value::as_array) else {
        return Vec::new();
    };
    let mut found = Vec::new();
    for (i, stage) in stages.iter().enumerate() {
        let name = stage
            .get("name")
            .and_then(toml::Value::as_str)
            .unwrap_or("");
        for key in ["inputs", "publishes"] {
            if stage.get(key).is_some() {
                found.push((
                    format!("stages[{i}] ({name}).{key}"),
                    RETIRED_PORTS.to_owned(),
                ));
            }
        }
    }
    found
}

/// Why `inputs` and `publishes` are errors now.
pub const RETIRED_PORTS: &str = "retired key: the ports are declared by the stage itself \
(clearance_messages::topics::PORTS) and the graph is derived from the enabled stages' binaries: \
remove it (a stand-in binary names the kind whose ports it has: `ports = \"acquire\"`)";

/// When and how fast a failed stage is started again.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartPolicy {
    /// `always` (also after exit 0), `on-failure` (default) or `never`.
    #[serde(default)]
    pub mode: RestartMode,
    /// Give up (and end the run with exit code 3) after this many restarts within `window_s`.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_window_s")]
    pub window_s: u64,
    /// First delay; doubled after each restart up to `backoff_max_ms`.
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    #[serde(default = "default_backoff_max_ms")]
    pub backoff_max_ms: u64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            mode: RestartMode::default(),
            max_restarts: default_max_restarts(),
            window_s: default_window_s(),
            backoff_ms: default_backoff_ms(),
            backoff_max_ms: default_backoff_max_ms(),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartMode {
    Always,
    #[default]
    OnFailure,
    Never,
}

/// A process's real-time settings: the pipeline's one real-time schema (clearance-config
/// `realtime`), honoured by every stage through the runtime, which the supervisor passes it to.
pub use clearance_config::Realtime;

fn default_enabled() -> bool {
    true
}
fn default_tick_ms() -> u64 {
    100
}
fn default_watch_ms() -> u64 {
    5
}
fn default_drain_ms() -> u64 {
    300
}
fn default_grace_ms() -> u64 {
    2000
}
fn default_e2e_us() -> u64 {
    1000
}
fn default_neural_us() -> u64 {
    2000
}
fn default_deadline_ms() -> u64 {
    50
}
fn default_hop_us() -> u64 {
    500
}
fn default_max_restarts() -> u32 {
    5
}
fn default_window_s() -> u64 {
    60
}
fn default_backoff_ms() -> u64 {
    50
}
fn default_backoff_max_ms() -> u64 {
    2000
}

impl SupervisorConfig {
    /// Reads and validates the `[supervisor]` table of a pipeline file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// The `[supervisor]` table of `text`, validated, with every listed stage's ports derived
    /// (the alert's neural input as `[alert] use_neural` says).
    pub fn parse(path: &Path, text: &str) -> Result<Self, ConfigError> {
        let raw: toml::Table = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: path.to_owned(),
            source,
        })?;
        if let Some((field, reason)) = raw
            .get("supervisor")
            .and_then(|s| retired_port_keys(s).into_iter().next())
        {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                field,
                reason,
            });
        }
        let file: File = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: path.to_owned(),
            source,
        })?;
        let mut cfg = file.supervisor;
        cfg.validate(path)?;
        let use_neural =
            clearance_alert::AlertConfig::from_pipeline_str(text).map_or(true, |a| a.use_neural);
        crate::graph::derive(&mut cfg.stages, use_neural);
        Ok(cfg)
    }

    pub(crate) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |field: String, reason: String| ConfigError::Invalid {
            path: path.to_owned(),
            field,
            reason,
        };
        if self.stages.is_empty() {
            return Err(invalid("stages".into(), "no stage configured".into()));
        }
        if self.tick_ms == 0 {
            return Err(invalid("tick_ms".into(), "must be at least 1".into()));
        }
        // 64 samples of buffer at 1 kHz: a longer period would lose samples from the counts.
        if !(1..=50).contains(&self.watch_ms) {
            return Err(invalid(
                "watch_ms".into(),
                format!("{} is outside 1..=50", self.watch_ms),
            ));
        }
        if !(self.max_seconds >= 0.0 && self.max_seconds.is_finite()) {
            return Err(invalid(
                "max_seconds".into(),
                format!("must be a finite number >= 0, got {}", self.max_seconds),
            ));
        }
        for (i, stage) in self.stages.iter().enumerate() {
            let field = |name: &str| format!("stages[{i}] ({}).{name}", stage.name);
            if stage.name.is_empty()
                || !stage
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(invalid(
                    format!("stages[{i}].name"),
                    format!(
                        "{:?} must be non-empty ASCII letters, digits, '-' or '_'",
                        stage.name
                    ),
                ));
            }
            if self.stages[..i].iter().any(|s| s.name == stage.name) {
                return Err(invalid(field("name"), "duplicate stage name".into()));
            }
            if stage.binary.is_empty() {
                return Err(invalid(field("binary"), "empty".into()));
            }
            if let Some(kind) = stage
                .ports
                .as_deref()
                .filter(|k| topics::ports(k).is_none())
            {
                let e =
                    clearance_config::Invalid::not_one_of("", "stage kind", kind, &topics::kinds());
                let hint = e
                    .suggestion
                    .map_or(String::new(), |s| format!(" (did you mean `{s}`?)"));
                return Err(invalid(field("ports"), format!("{}{hint}", e.message)));
            }
            if let (Some(kind), Some(own)) = (&stage.ports, topics::ports_of_binary(&stage.binary))
            {
                if kind != own.stage {
                    return Err(invalid(
                        field("ports"),
                        format!(
                            "{} has the ports of {:?}, its own: remove `ports`",
                            stage.binary, own.stage
                        ),
                    ));
                }
            }
            if stage.deadline_ms == 0 {
                return Err(invalid(field("deadline_ms"), "must be at least 1".into()));
            }
            if stage.restart.backoff_ms == 0
                || stage.restart.backoff_max_ms < stage.restart.backoff_ms
            {
                return Err(invalid(
                    field("restart"),
                    "need 0 < backoff_ms <= backoff_max_ms".into(),
                ));
            }
            if let Err(e) = stage.realtime.verify("realtime") {
                return Err(invalid(field(&e.key), e.message));
            }
        }
        if let Err(e) = self.realtime.verify("realtime") {
            return Err(invalid(e.key, e.message));
        }
        Ok(())
    }

    /// Turns on the stages named in `names` (listed with `enabled = false`), then drops the
    /// stages still disabled and derives the graph of those that run (`use_neural`: `[alert]
    /// use_neural`). An unknown name is an error.
    pub fn apply_enabled(
        &mut self,
        path: &Path,
        names: &[String],
        use_neural: bool,
    ) -> Result<(), ConfigError> {
        for name in names {
            let Some(s) = self.stages.iter_mut().find(|s| &s.name == name) else {
                let known: Vec<&str> = self.stages.iter().map(|s| s.name.as_str()).collect();
                return Err(ConfigError::Invalid {
                    path: path.to_owned(),
                    field: "stages".into(),
                    reason: format!(
                        "--enable {name}: no such stage (stages: {})",
                        known.join(", ")
                    ),
                });
            };
            s.enabled = true;
        }
        self.stages.retain(|s| s.enabled);
        crate::graph::derive(&mut self.stages, use_neural);
        self.announce_arm_state_readers();
        if self.stages.is_empty() {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                field: "stages".into(),
                reason: "every stage is disabled".into(),
            });
        }
        Ok(())
    }

    /// Tells the stage that publishes ArmState how many readers it has in this run (its start
    /// gate: no sample before every one of them listens, the recorder included): the
    /// supervisor's own watcher plus every enabled stage that reads ArmState. A value
    /// the stage's `env` sets itself is kept.
    fn announce_arm_state_readers(&mut self) {
        let topic = clearance_messages::services::ARM_STATE;
        let readers = 1 + self
            .stages
            .iter()
            .filter(|s| s.inputs.iter().any(|i| i == topic))
            .count();
        for s in self
            .stages
            .iter_mut()
            .filter(|s| s.publishes.as_deref() == Some(topic))
        {
            s.env
                .entry(clearance_config::stages::acquire::READERS_ENV.into())
                .or_insert_with(|| readers.to_string());
        }
    }

    pub fn watch(&self) -> Duration {
        Duration::from_millis(self.watch_ms)
    }

    pub fn tick(&self) -> Duration {
        Duration::from_millis(self.tick_ms)
    }
}

/// Resolves a stage binary: absolute paths as given, bare names next to `own_exe`.
pub fn resolve_binary(binary: &str, own_exe: &Path) -> PathBuf {
    let p = Path::new(binary);
    if p.is_absolute() {
        p.to_owned()
    } else {
        own_exe
            .parent()
            .map(|dir| dir.join(p))
            .unwrap_or_else(|| p.to_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
        [isolation]
        prefix = "x_"

        [supervisor]
        [[supervisor.stages]]
        name = "acquire"
        binary = "clearance-acquire"
        args = ["--scenario", "approach"]
        finishes_run = true
        restart = { mode = "never" }
        realtime = { cpus = [0], fifo_priority = 10 }
    "#;

    #[test]
    fn parses_a_minimal_file_and_ignores_other_tables() {
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), MINIMAL).unwrap();
        assert_eq!(cfg.stages.len(), 1);
        let s = &cfg.stages[0];
        assert_eq!(s.args, ["--scenario", "approach"]);
        assert_eq!(s.restart.mode, RestartMode::Never);
        assert_eq!(s.restart.max_restarts, 5);
        assert_eq!(s.realtime.cpus, [0]);
        assert_eq!(cfg.budgets.end_to_end_us, 1000);
    }

    #[test]
    fn names_the_bad_field() {
        let text = MINIMAL.replace("fifo_priority = 10", "fifo_priority = 120");
        let err = SupervisorConfig::parse(Path::new("t.toml"), &text).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("t.toml") && msg.contains("stages[0] (acquire).realtime.fifo_priority"),
            "{msg}"
        );
    }

    #[test]
    fn one_real_time_schema_checked_for_every_stage_and_the_supervisor() {
        let text = MINIMAL.replace(
            "realtime = { cpus = [0], fifo_priority = 10 }",
            "realtime = { cpus = [0], fifo_priority = 10, mlockall = true, required = true }",
        );
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), &text).unwrap();
        let rt = &cfg.stages[0].realtime;
        assert!(rt.mlockall && rt.required && rt.fifo_priority == Some(10));
        let text = MINIMAL.replace("cpus = [0]", "cpus = [0, 0]");
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("stages[0] (acquire).realtime.cpus[1]"),
            "{msg}"
        );
        let text = MINIMAL.replace(
            "[supervisor]\n",
            "[supervisor]\nrealtime = { fifo_priority = 0 }\n",
        );
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("[supervisor] realtime.fifo_priority"), "{msg}");
    }

    #[test]
    fn rejects_unknown_stage_keys_with_the_line() {
        let text = MINIMAL.replace("finishes_run = true", "finishes_rn = true");
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("finishes_rn"), "{msg}");
    }

    #[test]
    fn watch_period_defaults_to_5_ms_and_must_fit_the_buffers() {
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), MINIMAL).unwrap();
        assert_eq!(cfg.watch(), Duration::from_millis(5));
        let text = MINIMAL.replace("[supervisor]\n", "[supervisor]\nwatch_ms = 80\n");
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("watch_ms") && msg.contains("80"), "{msg}");
    }

    #[test]
    fn disabled_stages_are_dropped_unless_enabled_by_name() {
        let text = format!(
            "{MINIMAL}\n[[supervisor.stages]]\nname = \"view\"\nbinary = \"v\"\nobserver = true\nenabled = false\n"
        );
        let path = Path::new("t.toml");
        let mut cfg = SupervisorConfig::parse(path, &text).unwrap();
        assert!(cfg.stages[1].observer && !cfg.stages[0].observer);
        cfg.clone()
            .apply_enabled(path, &[], true)
            .map(|_| ())
            .unwrap();
        let mut off = cfg.clone();
        off.apply_enabled(path, &[], true).unwrap();
        assert_eq!(off.stages.len(), 1);
        cfg.apply_enabled(path, &["view".into()], true).unwrap();
        assert_eq!(cfg.stages.len(), 2);
        let err = off
            .apply_enabled(path, &["viw".into()], true)
            .unwrap_err()
            .to_string();
        assert!(err.contains("viw") && err.contains("acquire"), "{err}");
    }

    #[test]
    fn the_source_is_told_how_many_readers_of_arm_state_were_started() {
        let text = format!(
            "{MINIMAL}\n[[supervisor.stages]]\nname = \"fk\"\nbinary = \"clearance-fk\"\n\
             [[supervisor.stages]]\nname = \"record\"\nbinary = \"/opt/x/record-wrapper\"\nports = \"record\"\nobserver = true\nenabled = false\n"
        );
        let path = Path::new("t.toml");
        let cfg = SupervisorConfig::parse(path, &text).unwrap();
        assert_eq!(
            cfg.stages[0].publishes.as_deref(),
            Some("clearance/arm_state")
        );
        let readers = |enable: &[String]| {
            let mut c = cfg.clone();
            c.apply_enabled(path, enable, true).unwrap();
            c.stages[0]
                .env
                .get(clearance_config::stages::acquire::READERS_ENV)
                .cloned()
        };
        // The supervisor's watcher and fk; with the recorder enabled for this run, it too.
        assert_eq!(readers(&[]).as_deref(), Some("2"));
        assert_eq!(readers(&["record".into()]).as_deref(), Some("3"));
    }

    #[test]
    fn the_ports_come_from_the_registry_and_the_file_may_not_declare_them() {
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), MINIMAL).unwrap();
        assert_eq!(
            cfg.stages[0].publishes.as_deref(),
            Some("clearance/arm_state")
        );
        assert!(cfg.stages[0].inputs.is_empty());
        for (key, line) in [
            ("publishes", "publishes = \"clearance/arm_state\""),
            ("inputs", "inputs = []"),
        ] {
            let text = MINIMAL.replace(
                "finishes_run = true",
                &format!("finishes_run = true\n{line}"),
            );
            let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
                .unwrap_err()
                .to_string();
            assert!(
                msg.starts_with("t.toml: [supervisor] stages[0] (acquire).")
                    && msg.contains(&format!(".{key}: retired key"))
                    && msg.contains("declared by the stage itself"),
                "{msg}"
            );
        }
        // A stand-in names the kind whose ports it has; an unknown kind is named.
        let stand_in = MINIMAL.replace("clearance-acquire", "/tmp/publisher");
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), &stand_in).unwrap();
        assert_eq!(cfg.stages[0].publishes, None);
        let text = stand_in.replace(
            "finishes_run = true",
            "finishes_run = true\nports = \"acquire\"",
        );
        let cfg = SupervisorConfig::parse(Path::new("t.toml"), &text).unwrap();
        assert_eq!(
            cfg.stages[0].publishes.as_deref(),
            Some("clearance/arm_state")
        );
        let text = text.replace("ports = \"acquire\"", "ports = \"acquir\"");
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("stages[0] (acquire).ports") && msg.contains("did you mean `acquire`"),
            "{msg}"
        );
    }

    #[test]
    fn rejects_duplicate_names() {
        let text =
            format!("{MINIMAL}\n[[supervisor.stages]]\nname = \"acquire\"\nbinary = \"b\"\n");
        let msg = SupervisorConfig::parse(Path::new("t.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("duplicate"), "{msg}");
    }

    #[test]
    fn resolves_binaries_next_to_the_supervisor() {
        let exe = Path::new("/x/target/release/clearance-supervisor");
        assert_eq!(
            resolve_binary("clearance-fk", exe),
            Path::new("/x/target/release/clearance-fk")
        );
        assert_eq!(resolve_binary("/bin/true", exe), Path::new("/bin/true"));
    }
}
