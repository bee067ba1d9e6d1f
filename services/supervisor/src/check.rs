//! The whole pipeline file checked at load, before anything starts (and by `--check CONFIG`):
//! every table and key strict, each stage's own table parsed and verified as the stage will
//! (so that a wrong value is exit 2 here, never a restart loop), and the graph of the stages,
//! derived from their binaries (the file declares no topic).

use std::path::Path;

use clearance_config::{ConfigError, Document, Invalid, TABLES};
use clearance_messages::topics::ALERT;
use clearance_messages::Topic;

use crate::config::{self, SupervisorConfig};
use crate::graph;

/// A pipeline file that passed every check.
#[derive(Debug)]
pub struct Checked {
    pub supervisor: SupervisorConfig,
}

/// Checks `path` with the stages named in `enable` turned on; every error found, or the config.
pub fn check_file(path: &Path, enable: &[String]) -> Result<Checked, Vec<ConfigError>> {
    let doc = Document::load(path).map_err(|e| vec![e])?;
    check_document(&doc, enable)
}

pub fn check_document(doc: &Document, enable: &[String]) -> Result<Checked, Vec<ConfigError>> {
    if !doc.has("supervisor") {
        // Its other tables would only add noise (a scenario file has none of ours).
        return Err(vec![ConfigError::file(
            doc.path(),
            "no [supervisor] table: not a pipeline file (docs/pipeline.md)",
        )]);
    }
    let mut errors = doc.unknown_tables(TABLES);
    let supervisor = supervisor_table(doc, enable, &mut errors);

    if let Err(e) = doc
        .table::<clearance_runtime::Isolation>("isolation")
        .and_then(|iso| iso.check().map_err(|e| doc.invalid("isolation", e)))
    {
        errors.push(e);
    }
    let acquire_overridden = supervisor.as_ref().is_some_and(|s| {
        s.stages.iter().any(|st| {
            graph::table_of(&st.binary) == Some("acquire")
                && st.args.iter().any(|a| a == "--scenario" || a == "--replay")
        })
    });
    for (table, check) in clearance_config::STAGE_TABLE_CHECKS {
        let used = supervisor.as_ref().is_some_and(|s| {
            s.stages
                .iter()
                .any(|st| graph::table_of(&st.binary) == Some(*table))
        });
        // A table is checked where it is written or where a stage will read it (its defaults
        // must then work: `[acquire]` absent is the mock backend without a scenario).
        if !(doc.has(table) || used) {
            continue;
        }
        let result = if *table == "acquire" && acquire_overridden {
            doc.table::<clearance_config::stages::AcquireConfig>(table)
                .map(|_| ())
        } else {
            check(doc)
        };
        if let Err(e) = result {
            errors.push(e);
        }
    }
    if let Err(e) = acquire_sources(doc, acquire_overridden) {
        errors.push(e);
    }
    if let Some(e) = mesh_rule(doc) {
        errors.push(e);
    }

    if let Some(cfg) = &supervisor {
        let nodes: Vec<graph::Node> = cfg
            .stages
            .iter()
            .map(|s| graph::Node {
                stage: s,
                health_stage: health_stage(doc, &s.binary),
            })
            .collect();
        for e in graph::check(&nodes) {
            errors.push(doc.invalid("supervisor", e));
        }
        if let Some(e) = neural_input(doc, &cfg.stages) {
            errors.push(doc.invalid("supervisor", e));
        }
    }
    match (supervisor, errors.is_empty()) {
        (Some(supervisor), true) => Ok(Checked { supervisor }),
        _ => Err(errors),
    }
}

/// `[supervisor]` read strictly, validated, with the enabled set applied.
fn supervisor_table(
    doc: &Document,
    enable: &[String],
    errors: &mut Vec<ConfigError>,
) -> Option<SupervisorConfig> {
    if !doc.has("supervisor") {
        errors.push(ConfigError::file(
            doc.path(),
            "no [supervisor] table: not a pipeline file (see docs/pipeline.md)",
        ));
        return None;
    }
    if let Some(raw) = doc.get("supervisor") {
        let retired = config::retired_port_keys(raw);
        if !retired.is_empty() {
            for (field, why) in retired {
                errors.push(doc.invalid("supervisor", Invalid::new(field, why)));
            }
            return None;
        }
    }
    let mut cfg: SupervisorConfig = match doc.table_opt("supervisor", &[]) {
        Ok(cfg) => cfg?,
        Err(e) => {
            errors.push(e);
            return None;
        }
    };
    let located = |e: config::ConfigError| match e {
        config::ConfigError::Invalid { field, reason, .. } => {
            doc.invalid("supervisor", Invalid::new(field, reason))
        }
        other => ConfigError::file(doc.path(), other.to_string()),
    };
    if let Err(e) = cfg.validate(doc.path()) {
        errors.push(located(e));
        return None;
    }
    if let Err(e) = cfg.apply_enabled(doc.path(), enable, use_neural(doc)) {
        errors.push(located(e));
        return None;
    }
    Some(cfg)
}

/// The `health_stage` a stage's own table sets (with that table's default), for the stages
/// that have one.
fn health_stage(doc: &Document, binary: &str) -> Option<String> {
    use clearance_config::stages::{DistanceConfig, FkConfig, InferConfig};
    // An unreadable table is reported by its own check; the graph then uses the default.
    match graph::table_of(binary)? {
        "fk" => Some(doc.read_table::<FkConfig>().unwrap_or_default().stage),
        "distance" => Some(doc.read_table::<DistanceConfig>().unwrap_or_default().stage),
        "infer" => Some(doc.read_table::<InferConfig>().unwrap_or_default().stage),
        _ => None,
    }
    .map(|s| s.health_stage)
}

/// `[alert] use_neural` (its default where the table cannot be read: its own check reports it).
fn use_neural(doc: &Document) -> bool {
    doc.table::<clearance_alert::AlertConfig>("alert")
        .unwrap_or_default()
        .use_neural
}

/// With `[alert] use_neural` the alert reads the neural estimate: an enabled stage must publish
/// it (the derived graph leaves an input nobody publishes out, so it is checked here).
fn neural_input(doc: &Document, stages: &[config::StageConfig]) -> Option<Invalid> {
    let (i, alert) = stages
        .iter()
        .enumerate()
        .find(|(_, s)| s.kind().is_some_and(|k| k.stage == ALERT.stage))?;
    let neural = Topic::NeuralClearance.name();
    let published = stages
        .iter()
        .any(|s| s.publishes.as_deref() == Some(neural));
    (use_neural(doc) && !published).then(|| {
        Invalid::new(
            format!("stages[{i}] ({}).inputs", alert.name),
            format!(
                "{neural:?}: no enabled stage publishes it, and [alert] use_neural = true (the default) reads it: enable infer, or set use_neural = false"
            ),
        )
    })
}

/// A mesh threshold written in `[alert]` needs the distance stage to compute the mesh
/// clearance: otherwise the rule would silently judge nothing.
fn mesh_rule(doc: &Document) -> Option<ConfigError> {
    let alert = doc.get("alert")?.as_table()?;
    let written = ["warn_mesh_m", "clear_mesh_m"]
        .into_iter()
        .find(|k| alert.contains_key(*k))?;
    let warn = doc
        .table::<clearance_alert::AlertConfig>("alert")
        .map_or(0.0, |a| a.warn_mesh_m);
    let mesh = doc
        .read_table::<clearance_config::stages::DistanceConfig>()
        .is_ok_and(|d| d.mesh);
    (warn > 0.0 && !mesh).then(|| {
        doc.invalid(
            "alert",
            Invalid::new(
                written,
                "the mesh rule needs the mesh clearance: set [distance] mesh = true (or warn_mesh_m = 0)",
            ),
        )
    })
}

/// What `[acquire]` reads beyond its own table: the mock scenario (parsed and checked as acquire
/// will) and, for the kortex backend, the `[kortex]` table (its schema is the acquire crate's).
fn acquire_sources(doc: &Document, overridden: bool) -> Result<(), ConfigError> {
    use clearance_config::stages::acquire::{AcquireConfig, Backend};
    let Ok(cfg) = doc.table::<AcquireConfig>("acquire") else {
        return Ok(()); // reported by the table's own check
    };
    if doc.has("kortex") || cfg.backend == Backend::Kortex {
        let kortex: clearance_hardware::kortex::source::KortexSection = doc.table("kortex")?;
        // An arm reading's age limit is the staleness limit (`[alert]`, its one home).
        let limit = doc
            .table::<clearance_config::stages::AlertConfig>("alert")
            .unwrap_or_default()
            .staleness_limit_ms;
        let kortex = kortex
            .with_staleness_limit(limit)
            .map_err(|e| doc.invalid("kortex", kortex_error(e)))?;
        if cfg.backend == Backend::Kortex {
            // With [[arms]]: each arm's address and base from there (an unreadable [[arms]]
            // is reported by its own check).
            let kortex = match clearance_config::load_arms(doc) {
                Ok(arms) => kortex
                    .with_arms(&arms, doc)
                    .map_err(|e| doc.invalid("kortex", kortex_error(e)))?,
                Err(_) => return Ok(()),
            };
            kortex
                .check()
                .map_err(|e| doc.invalid("kortex", kortex_error(e)))?;
        }
    }
    if cfg.backend == Backend::Ros2 {
        ros2_tracker(doc)?;
    }
    if let (Backend::Mock, Some(scenario), false) = (cfg.backend, &cfg.scenario, overridden) {
        let path = doc.resolve(scenario);
        if path.is_file() {
            clearance_scenario::Scenario::load(&path)
                .map_err(|e| doc.invalid("acquire", Invalid::new("scenario", e.to_string())))?;
        }
    }
    Ok(())
}

/// The ros2 backend's NDI tracker: `[ros2_source] base = "ndi"` of a two-arm file (robot 2's),
/// or `[[arms]]` with any `base = "ndi"` (one tool per arm, as `[kortex.tracker]`): its
/// `tracker` table read and checked as the source will (the `[kortex.tracker]` schema and
/// checks, shared/hardware's).
fn ros2_tracker(doc: &Document) -> Result<(), ConfigError> {
    use clearance_config::stages::ros2::{BaseSource, Ros2SourceConfig};
    use clearance_hardware::ndi::tracked_base::TrackerConfig;
    let Ok(cfg) = doc.table::<Ros2SourceConfig>("ros2_source") else {
        return Ok(()); // reported by the table's own check
    };
    // With [[arms]]: the arm count when an arm is on the tracker (an unreadable [[arms]], or
    // an "ndi" base without the table, is reported by its own check).
    let arms = if doc.has("arms") {
        let Ok(arms) = clearance_config::load_arms(doc) else {
            return Ok(());
        };
        let ndi = Some(clearance_config::BaseSource::Ndi);
        if !arms.arms.iter().any(|a| a.base == ndi) {
            return Ok(());
        }
        Some(arms.count())
    } else if cfg.base == BaseSource::Ndi {
        None
    } else {
        return Ok(());
    };
    let Some(table) = cfg.tracker else {
        return Ok(());
    };
    let tracker: TrackerConfig = table.try_into().map_err(|e: toml::de::Error| {
        doc.invalid(
            "ros2_source",
            Invalid::new("tracker", e.message().to_owned()),
        )
    })?;
    match arms {
        Some(n) => tracker.check_arms(n),
        None => tracker.check(),
    }
    .map_err(|e| {
        doc.invalid(
            "ros2_source",
            Invalid::new(format!("tracker.{}", e.key()), e.to_string()),
        )
    })
}

/// A `[kortex]` setup error as the key it names.
fn kortex_error(e: clearance_hardware::kortex::source::KortexSetupError) -> Invalid {
    use clearance_hardware::kortex::source::KortexSetupError as K;
    let key = match &e {
        K::ArmCount(_) | K::ArmTables { .. } => "arm".to_owned(),
        K::HostTwice { .. } | K::NoHost { .. } => "arm.host".to_owned(),
        K::Base { .. } => "arms.base".to_owned(),
        K::Rate(_) => "rate_hz".to_owned(),
        K::Tracker(t) => format!("tracker.{}", t.key()),
        K::ArmMaxAge { .. } => "arm_max_age_ms".to_owned(),
    };
    Invalid::new(key, e.to_string())
}

/// The report of `--check`: one line per error.
pub fn render(errors: &[ConfigError]) -> String {
    let mut out = String::new();
    for e in errors {
        out.push_str(&format!("error: {e}\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mesh_threshold_needs_the_mesh_clearance() {
        let doc = |t: &str| Document::parse(Path::new("p.toml"), t).unwrap();
        let e = mesh_rule(&doc("[alert]\nwarn_mesh_m = 0.08\n")).expect("an error");
        assert!(e.to_string().contains("warn_mesh_m"), "{e}");
        let on = "[alert]\nwarn_mesh_m = 0.08\n[distance]\nmesh = true\n";
        assert!(mesh_rule(&doc(on)).is_none());
        assert!(mesh_rule(&doc("[alert]\nwarn_mesh_m = 0\n")).is_none());
        assert!(mesh_rule(&doc("[alert]\nwarn_axis_m = 0.2\n")).is_none());
    }

    #[test]
    fn an_ndi_base_of_the_ros2_backend_is_checked_as_the_kortex_tracker() {
        let doc = |t: &str| Document::parse(Path::new("p.toml"), t).unwrap();
        // Refused, the error saying each of `want`.
        let refused = |text: &str, want: &[&str]| {
            let e = ros2_tracker(&doc(text)).expect_err(want[0]).to_string();
            assert!(want.iter().all(|w| e.contains(w)), "{want:?}: {e}");
        };
        let c = "{ translation_m = [0, 0, 0], quaternion_wxyz = [1, 0, 0, 0] }";
        let head = "[acquire]\nbackend = \"ros2\"\n[ros2_source]\nbase = \"ndi\"\n";
        let one = format!("{head}[ros2_source.tracker]\ncalibration = [{c}]\n");
        refused(&one, &["tracker.calibration", "found 1"]);
        refused(
            &format!("{head}[ros2_source.tracker]\nhots = \"127.0.0.1\"\n"),
            &["hots"],
        );
        let two = format!("{head}[ros2_source.tracker]\ncalibration = [{c}, {c}]\n");
        ros2_tracker(&doc(&two)).unwrap();
        // [[arms]]: one calibration per arm (three here), never mode = "fixed".
        let arms = "[acquire]\nbackend = \"ros2\"\n[[arms]]\nname = \"a\"\n[[arms]]\nname = \"b\"\nbase = \"ndi\"\n[[arms]]\nname = \"c\"\nbase = \"tf\"\n";
        refused(
            &two.replace(head, arms),
            &["tracker.calibration", "3 arms, found 2"],
        );
        refused(
            &format!(
                "{arms}[ros2_source.tracker]\nmode = \"fixed\"\nbase2 = {{ xyz = [1, 0, 0] }}\n"
            ),
            &["tracker.mode", "one home"],
        );
        let three = format!("{arms}[ros2_source.tracker]\ncalibration = [{c}, {c}, {c}]\n");
        ros2_tracker(&doc(&three)).unwrap();
    }

    #[test]
    fn every_known_table_is_checked() {
        let mut checked: Vec<&str> = clearance_config::STAGE_TABLE_CHECKS
            .iter()
            .map(|(n, _)| *n)
            .collect();
        // Checked here: isolation, supervisor, and kortex (with acquire's sources).
        checked.extend(["isolation", "supervisor", "kortex"]);
        checked.sort();
        let mut known = TABLES.to_vec();
        known.sort();
        assert_eq!(checked, known);
    }
}
