//! The pipeline file's schema, read strictly.
//!
//! One TOML file describes a pipeline: `[isolation]`, `[supervisor]` with its stages, and one
//! table per stage. Every process reads it: each stage its own tables, the supervisor all of them
//! at load, before anything starts. Strict everywhere: an unknown table ([`TABLES`]) or key is an
//! error naming the file, the line, the table and the key, with the closest valid name
//! ([`suggest`]).
//!
//! Where each table's keys live (adding a key is one field in its struct):
//! - `[fk]`, `[distance]`, `[infer]`, `[acquire]`, `[record]`, `[view]`: [`stages`] here, plus
//!   the keys every stage has ([`StageSettings`]);
//! - `[alert]`: [`stages::alert`] (re-exported by clearance-alert), checked here by
//!   [`check_alert`];
//! - `[kortex]`: shared/hardware/src/kortex/source.rs; `[isolation]`: shared/runtime;
//!   `[supervisor]`: services/supervisor (the supervisor checks those three);
//! - every process's real-time settings, its `realtime` table in the supervisor's stage list:
//!   [`Realtime`] ([`realtime`]), the one schema every process honours.
//!
//! A parameter several processes need has one home, read strictly and validated there by each
//! of them, never copied into another table or sent on the wire to be compared:
//! - the staleness limit, the stopping horizon and the thresholds: `[alert]`
//!   (`staleness_limit_ms`, `horizon_ms`, `warn_axis_m`, ...), read with [`load_alert`] by the
//!   alert, infer (the horizon of its extrapolated estimate), the kortex and ros2 sources (the
//!   age limit of an arm reading) and the view (the threshold it draws);
//! - whether the mesh clearance is on: `[distance] mesh`, read by the distance stage and checked
//!   by the supervisor against the alert's mesh rule.

pub mod arms;
pub mod document;
pub mod error;
pub mod realtime;
pub mod stage;
pub mod stages;
pub mod suggest;

pub use arms::{load_arms, load_arms_file, ArmEntry, Arms, BaseSource};
pub use document::{keys_of, Document, Table, TABLES};
pub use error::{ConfigError, Invalid};
pub use realtime::Realtime;
pub use stage::StageSettings;

use std::path::{Path, PathBuf};

/// A relative path from a config file: the first that exists of `path` from the CWD, next to
/// the config file, and in the config folder's parent (the repository root for config/*.toml);
/// `path` itself when none exists (the caller's error then names it).
pub fn resolve_path(path: &Path, config: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_owned();
    }
    let dir = config.parent().unwrap_or(Path::new(""));
    [dir.join(path), dir.join("..").join(path)]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_owned())
}

/// `[alert]` read strictly and validated by its own rules (the alert policy's).
pub fn check_alert(doc: &Document) -> Result<stages::AlertConfig, ConfigError> {
    let cfg: stages::AlertConfig = doc.table("alert")?;
    cfg.validated().map_err(|e| match e {
        stages::alert::ConfigError::Invalid { field, value, why } => {
            doc.invalid("alert", Invalid::new(field, format!("{value}: {why}")))
        }
        other => doc.invalid("alert", Invalid::new("", other.to_string())),
    })
}

/// `[alert]` of the pipeline file `path` (the home of the parameters several processes need),
/// read strictly and validated as the alert reads it; its defaults where the file has none.
pub fn load_alert(path: &Path) -> Result<stages::AlertConfig, ConfigError> {
    let doc = Document::load(path)?;
    doc.check_tables(TABLES)?;
    check_alert(&doc)
}

/// A table check: its name and what reads and verifies it.
pub type Check = (&'static str, fn(&Document) -> Result<(), ConfigError>);

fn check<T: Table>(doc: &Document) -> Result<(), ConfigError> {
    doc.load_table::<T>().map(|_| ())
}

/// The checks of the tables whose schema is in this crate (the supervisor adds `isolation`,
/// `supervisor` and `kortex`).
pub const STAGE_TABLE_CHECKS: &[Check] = &[
    ("acquire", check::<stages::AcquireConfig>),
    ("fk", check::<stages::FkConfig>),
    ("distance", check::<stages::DistanceConfig>),
    ("infer", check::<stages::InferConfig>),
    ("alert", |doc| check_alert(doc).map(|_| ())),
    ("record", check::<stages::RecordConfig>),
    ("view", check::<stages::ViewConfig>),
    ("ros2_source", check::<stages::Ros2SourceConfig>),
    ("ros2", check::<stages::Ros2Config>),
    ("arms", |doc| load_arms(doc).map(|_| ())),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> Document {
        Document::parse(Path::new("p.toml"), text).unwrap()
    }

    #[test]
    fn flattened_stage_keys_are_suggested() {
        let e = doc("[fk]\ninput_deadlne_ms = 5\n")
            .load_table::<stages::FkConfig>()
            .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("input_deadlne_ms"), "{e}");
        assert_eq!(e.suggestion.as_deref(), Some("input_deadline_ms"), "{e}");
        assert_eq!(e.line, Some(2), "{e}");
        let e = doc("[infer]\nencodng = \"x\"\n")
            .load_table::<stages::InferConfig>()
            .unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("encoding"), "{e}");
        let fk: stages::FkConfig = doc("[fk]\ninput_deadline_ms = 5\ntool_length_m = [0.1, 0]\n")
            .load_table()
            .unwrap();
        assert_eq!(fk.stage.input_deadline_ms, 5);
        assert_eq!(fk.stage.health_stage, "acquire");
    }

    #[test]
    fn values_are_verified_and_located() {
        let e = doc("[fk]\n\ntool_length_m = [0.1, 3]\n")
            .load_table::<stages::FkConfig>()
            .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("tool_length_m[1]"), "{e}");
        assert_eq!(e.line, Some(3), "{e}");
        let e = doc("[acquire]\nbackend = \"mok\"\n")
            .load_table::<stages::AcquireConfig>()
            .unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("mock"), "{e}");
        let e = doc("[acquire]\nscenario = \"nowhere/none.toml\"\n")
            .load_table::<stages::AcquireConfig>()
            .unwrap_err();
        assert!(e.to_string().contains("nowhere/none.toml not found"), "{e}");
        let e = doc("[infer]\nmodel = \"none.onnx\"\n")
            .load_table::<stages::InferConfig>()
            .unwrap_err();
        assert!(e.to_string().contains("none.onnx not found"), "{e}");
        let e = check_alert(&doc("[alert]\nwarn_axis_m = 0.3\nclear_axis_m = 0.2\n")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("clear_axis_m"), "{e}");
        assert_eq!(e.line, Some(3), "{e}");
        let e = check_alert(&doc("[alert]\nwarn_axs_m = 0.3\n")).unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("warn_axis_m"), "{e}");
        let e = doc("[view]\nbind = \"localhost\"\n")
            .load_table::<stages::ViewConfig>()
            .unwrap_err();
        assert!(e.to_string().contains("localhost"), "{e}");
        let e = doc("[record]\npoll_ms = 80\n")
            .load_table::<stages::RecordConfig>()
            .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("poll_ms"), "{e}");
    }

    #[test]
    fn the_retired_real_time_keys_are_errors_naming_the_new_schema() {
        for (table, key) in [
            ("fk", "realtime_priority = 50"),
            ("distance", "cpu = 1"),
            ("infer", "lock_memory = true"),
            ("fk", "realtime_cpu = 1"),
        ] {
            let text = format!("[{table}]\ninput_deadline_ms = 5\n{key}\n");
            let d = doc(&text);
            let e = match table {
                "fk" => d.load_table::<stages::FkConfig>().map(|_| ()),
                "distance" => d.load_table::<stages::DistanceConfig>().map(|_| ()),
                _ => d.load_table::<stages::InferConfig>().map(|_| ()),
            }
            .unwrap_err();
            let name = key.split(' ').next().unwrap();
            assert_eq!(e.key.as_deref(), Some(name), "{e}");
            assert_eq!(e.line, Some(3), "{e}");
            assert!(e.message.contains("[[supervisor.stages]]"), "{e}");
            assert_eq!(e.suggestion.as_deref(), realtime::retired(name), "{e}");
        }
        let e = doc("[acquire]\nscenario = \"x\"\nlock_memory = true\n")
            .read_table::<stages::AcquireConfig>()
            .unwrap_err();
        assert_eq!(
            e.suggestion.as_deref(),
            Some("realtime = { mlockall = true }"),
            "{e}"
        );
    }

    #[test]
    fn the_shared_parameters_are_read_strictly_from_their_home() {
        let dir = std::env::temp_dir().join(format!("clearance-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.toml");
        let read = |text: &str| {
            std::fs::write(&file, text).unwrap();
            load_alert(&file)
        };
        let a = read("[alert]\nhorizon_ms = 250\nstaleness_limit_ms = 20\nwarn_axis_m = 0.15\nclear_axis_m = 0.17\n")
            .unwrap();
        assert_eq!(
            (a.horizon_ms, a.staleness_limit_ms, a.warn_axis_m),
            (250, 20, 0.15)
        );
        assert_eq!(read("[fk]\n").unwrap(), stages::AlertConfig::default());
        let e = read("[alert]\nwarn_axs_m = 0.3\n").unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("warn_axis_m"), "{e}");
        let e = read("[alert]\nwarn_axis_m = 0.3\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("clear_axis_m"), "{e}");
        let e = read("[alrt]\nwarn_axis_m = 0.3\n").unwrap_err();
        assert_eq!(e.suggestion.as_deref(), Some("alert"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_stage_table_check_is_a_known_table() {
        for (name, _) in STAGE_TABLE_CHECKS {
            assert!(TABLES.contains(name), "{name}");
        }
    }
}
