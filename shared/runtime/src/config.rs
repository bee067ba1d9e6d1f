//! The pipeline TOML: each stage reads only its own section, plus `[isolation]`, strictly
//! (clearance-config: an unknown table or key is an error naming it, with the closest name).
//!
//! ```toml
//! [isolation]
//! prefix = "clr_"                 # iceoryx2 resource prefix (env CLEARANCE_IOX_PREFIX wins)
//! root = "/tmp/clearance-iox/"    # iceoryx2 root path (env CLEARANCE_IOX_ROOT wins)
//!
//! [fk]
//! input_deadline_ms = 100         # StageSettings, flattened into every stage's section
//! health_stage = "acquire"        # upstream stage watched in Health
//! ```
//!
//! A stage's real-time settings are its `realtime` table in `[[supervisor.stages]]`
//! ([`crate::realtime`]).

use crate::error::RuntimeError;
use crate::Result;
use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use serde::de::DeserializeOwned;
use serde::Deserialize;

pub use clearance_config::{resolve_path, StageSettings};
use std::path::Path as StdPath;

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

    /// The prefix a valid file name and the root a valid path (what [`Isolation::iox_config`]
    /// needs), checked without creating anything.
    pub fn check(&self) -> std::result::Result<(), clearance_config::Invalid> {
        if let Some(prefix) = &self.prefix {
            FileName::new(prefix.as_bytes()).map_err(|e| {
                clearance_config::Invalid::new(
                    "prefix",
                    format!("{prefix:?} is not a valid file name ({e:?})"),
                )
            })?;
        }
        if let Some(root) = &self.root {
            let mut r = root.clone();
            if !r.ends_with('/') {
                r.push('/');
            }
            Path::new(r.as_bytes()).map_err(|e| {
                clearance_config::Invalid::new(
                    "root",
                    format!("{root:?} is not a valid path ({e:?})"),
                )
            })?;
        }
        Ok(())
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

/// Deserialize section `section` of the TOML file `path` into `T` (T::default() when the file
/// has no such section), strictly: an unknown table anywhere in the file, or an unknown key in
/// this section, is an error naming the file, the line, the table and the key.
pub fn load_section<T: DeserializeOwned + Default>(path: &StdPath, section: &str) -> Result<T> {
    let doc = clearance_config::Document::load(path)?;
    doc.check_tables(clearance_config::TABLES)?;
    Ok(doc.table(section)?)
}

/// [`load_section`] on text already read; `path` only names the source in errors.
pub fn parse_section<T: DeserializeOwned + Default>(
    text: &str,
    path: &StdPath,
    section: &str,
) -> Result<T> {
    let doc = clearance_config::Document::parse(path, text)?;
    doc.check_tables(clearance_config::TABLES)?;
    Ok(doc.table(section)?)
}

/// A stage's own [`clearance_config::Table`] from the file `path`, read strictly and verified
/// (the same check the supervisor runs at load).
pub fn load_table<T: clearance_config::Table>(path: &StdPath) -> Result<T> {
    let doc = clearance_config::Document::load(path)?;
    doc.check_tables(clearance_config::TABLES)?;
    Ok(doc.load_table()?)
}

/// [`load_table`] without the verification (for a stage whose command line overrides values
/// it checks itself, such as infer's `--model`).
pub fn read_table<T: clearance_config::Table>(path: &StdPath) -> Result<T> {
    let doc = clearance_config::Document::load(path)?;
    doc.check_tables(clearance_config::TABLES)?;
    Ok(doc.read_table()?)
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
    fn unknown_tables_and_keys_are_errors_with_the_closest_name() {
        let p = StdPath::new("pipeline.toml");
        let err = parse_section::<Isolation>("[isolaton]\nprefix = \"x_\"\n", p, "isolation")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("[isolaton]") && err.contains("did you mean `isolation`"),
            "{err}"
        );
        let err = parse_section::<Isolation>("[isolation]\nprefx = \"x_\"\n", p, "isolation")
            .unwrap_err()
            .to_string();
        assert!(err.contains("did you mean `prefix`"), "{err}");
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
