//! The pipeline TOML: each stage reads only its own section, plus `[isolation]`.
//!
//! ```toml
//! [isolation]
//! prefix = "clr_"                 # iceoryx2 resource prefix (env CLEARANCE_IOX_PREFIX wins)
//! root = "/tmp/clearance-iox/"    # iceoryx2 root path (env CLEARANCE_IOX_ROOT wins)
//!
//! [fk]
//! input_deadline_ms = 100         # StageSettings, flattened into every stage's section
//! health_stage = "acquire"        # upstream stage watched in Health
//! realtime_priority = 0           # opt-in SCHED_FIFO priority (0 = off)
//! cpu = 1                         # opt-in CPU pinning (absent = off)
//! lock_memory = false             # opt-in mlockall
//! ```

use crate::error::RuntimeError;
use crate::Result;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::path::Path as StdPath;
use std::time::Duration;

pub const ENV_PREFIX: &str = "CLEARANCE_IOX_PREFIX";
pub const ENV_ROOT: &str = "CLEARANCE_IOX_ROOT";

/// The `[isolation]` section: where this pipeline's iceoryx2 resources live, so that several
/// pipelines (and parallel tests) share one machine without seeing each other.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Isolation {
    pub prefix: Option<String>,
    pub root: Option<String>,
}

impl Isolation {
    /// The `[isolation]` section of `path` (empty if absent), then the environment overrides.
    pub fn load(path: &StdPath) -> Result<Self> {
        let iso: Isolation = load_section(path, "isolation")?;
        Ok(iso.with_env())
    }

    /// Apply CLEARANCE_IOX_PREFIX and CLEARANCE_IOX_ROOT where set and non-empty.
    pub fn with_env(mut self) -> Self {
        if let Some(p) = std::env::var(ENV_PREFIX).ok().filter(|v| !v.is_empty()) {
            self.prefix = Some(p);
        }
        if let Some(r) = std::env::var(ENV_ROOT).ok().filter(|v| !v.is_empty()) {
            self.root = Some(r);
        }
        self
    }

    /// An iceoryx2 config with this prefix and root path (defaults elsewhere).
    pub fn iox_config(&self) -> Result<Config> {
        let mut cfg = Config::default();
        if let Some(prefix) = &self.prefix {
            cfg.global.prefix =
                FileName::new(prefix.as_bytes()).map_err(|e| RuntimeError::Isolation {
                    what: "prefix",
                    value: prefix.clone(),
                    message: format!("not a valid file name ({e:?})"),
                })?;
        }
        if let Some(root) = &self.root {
            let mut r = root.clone();
            if !r.ends_with('/') {
                r.push('/');
            }
            let path = Path::new(r.as_bytes()).map_err(|e| RuntimeError::Isolation {
                what: "root",
                value: root.clone(),
                message: format!("not a valid path ({e:?})"),
            })?;
            std::fs::create_dir_all(&r).map_err(|e| RuntimeError::Isolation {
                what: "root",
                value: root.clone(),
                message: format!("cannot create the directory: {e}"),
            })?;
            cfg.global.set_root_path(&path);
        }
        Ok(cfg)
    }
}

impl Isolation {
    /// Files of this prefix left in /dev/shm (after a clean run: only iceoryx2's 16-byte
    /// global management file).
    pub fn shm_files(&self) -> Vec<std::path::PathBuf> {
        let Some(prefix) = &self.prefix else {
            return Vec::new();
        };
        let Ok(dir) = std::fs::read_dir("/dev/shm") else {
            return Vec::new();
        };
        dir.filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with(prefix.as_str()))
            .map(|e| e.path())
            .collect()
    }

    /// Remove this prefix's shared memory and the root folder together (tests, after every
    /// process of the run has exited).
    pub fn remove_all(&self) {
        for f in self.shm_files() {
            let _ = std::fs::remove_file(f);
        }
        if let Some(root) = &self.root {
            let _ = std::fs::remove_dir_all(root);
        }
    }
}

/// Calls [`Isolation::remove_all`] when dropped, also when a test panics. Declare it before
/// the nodes and child processes of the run so that it drops after them.
pub struct RemoveOnDrop(pub Isolation);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        self.0.remove_all();
    }
}

/// Settings every stage section has (flatten it into the stage's own section struct).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(default)]
pub struct StageSettings {
    /// The input must deliver a sample at least this often (ms); a miss stops publishing until
    /// fresh data arrives and is logged.
    pub input_deadline_ms: u64,
    /// Interval of the housekeeping tick (shutdown flag, Health), ms.
    pub tick_ms: u64,
    /// The upstream stage whose Health is watched: while it is not alive, outputs carry
    /// reason UPSTREAM_DOWN. Empty = not watched.
    pub health_stage: String,
    /// Opt-in real time: SCHED_FIFO priority (1..99), 0 = normal scheduling.
    pub realtime_priority: u32,
    /// Opt-in: pin the stage to this CPU.
    pub cpu: Option<usize>,
    /// Opt-in: mlockall the stage's memory.
    pub lock_memory: bool,
}

impl Default for StageSettings {
    fn default() -> Self {
        StageSettings {
            input_deadline_ms: 100,
            tick_ms: 50,
            health_stage: String::new(),
            realtime_priority: 0,
            cpu: None,
            lock_memory: false,
        }
    }
}

impl StageSettings {
    pub fn input_deadline(&self) -> Duration {
        Duration::from_millis(self.input_deadline_ms.max(1))
    }

    pub fn tick(&self) -> Duration {
        Duration::from_millis(self.tick_ms.max(1))
    }
}

/// Deserialize section `section` of the TOML file `path` into `T` (T::default() when the file
/// has no such section). Errors name the file, the section and the offending key.
pub fn load_section<T: DeserializeOwned + Default>(path: &StdPath, section: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|source| RuntimeError::ConfigRead {
        path: path.to_owned(),
        source,
    })?;
    parse_section(&text, path, section)
}

/// [`load_section`] on text already read; `path` only names the source in errors.
pub fn parse_section<T: DeserializeOwned + Default>(
    text: &str,
    path: &StdPath,
    section: &str,
) -> Result<T> {
    let table: toml::Table = toml::from_str(text).map_err(|e| RuntimeError::ConfigParse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    match table.get(section) {
        None => Ok(T::default()),
        Some(value) => {
            value
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| RuntimeError::ConfigSection {
                    path: path.to_owned(),
                    section: section.to_owned(),
                    message: e.to_string(),
                })
        }
    }
}

/// A relative path from a config file: the first that exists of `path` from the CWD, next to
/// the config file, and in the config folder's parent (the repository root for config/*.toml);
/// `path` itself when none exists (the caller's error then names it).
pub fn resolve_path(path: &StdPath, config: &StdPath) -> std::path::PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_owned();
    }
    let dir = config.parent().unwrap_or(StdPath::new(""));
    [dir.join(path), dir.join("..").join(path)]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_owned())
}

/// A unique name fragment for tests: the process id and a counter.
pub fn unique_suffix() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{}_{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Fk {
        #[serde(flatten)]
        stage: StageSettings,
    }

    #[test]
    fn sections_defaults_and_errors() {
        let p = StdPath::new("pipeline.toml");
        let text = "[isolation]\nprefix = \"t1_\"\n[fk]\ninput_deadline_ms = 7\n[alert]\nx = 1\n";
        let iso: Isolation = parse_section(text, p, "isolation").unwrap();
        assert_eq!(iso.prefix.as_deref(), Some("t1_"));
        let s: StageSettings = parse_section(text, p, "fk").unwrap();
        assert_eq!(s.input_deadline_ms, 7);
        assert_eq!(s.tick_ms, 50);
        let fk: Fk = parse_section(text, p, "fk").unwrap();
        assert_eq!(fk.stage.input_deadline_ms, 7);
        let missing: StageSettings = parse_section(text, p, "distance").unwrap();
        assert_eq!(missing, StageSettings::default());
        let err = parse_section::<Isolation>("[isolation]\nprefx = 1\n", p, "isolation")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("pipeline.toml") && err.contains("[isolation]") && err.contains("prefx"),
            "{err}"
        );
        let err = parse_section::<Isolation>("[isolation\n", p, "isolation")
            .unwrap_err()
            .to_string();
        assert!(err.contains("pipeline.toml"), "{err}");
    }

    #[test]
    fn relative_paths_resolve_from_the_config() {
        let dir = std::env::temp_dir().join(format!("clr-resolve-{}", unique_suffix()));
        std::fs::create_dir_all(dir.join("config/scenarios")).unwrap();
        std::fs::write(dir.join("config/scenarios/a.toml"), "").unwrap();
        std::fs::write(dir.join("config/b.toml"), "").unwrap();
        let cfg = dir.join("config/demo.toml");
        let a = resolve_path(StdPath::new("config/scenarios/a.toml"), &cfg);
        assert!(a.exists(), "{a:?}");
        assert!(resolve_path(StdPath::new("b.toml"), &cfg).exists());
        let missing = resolve_path(StdPath::new("nope.toml"), &cfg);
        assert_eq!(missing, StdPath::new("nope.toml"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_prefix_is_named() {
        let iso = Isolation {
            prefix: Some("a/b".into()),
            root: None,
        };
        let err = iso.iox_config().unwrap_err().to_string();
        assert!(err.contains("prefix") && err.contains("a/b"), "{err}");
    }
}
