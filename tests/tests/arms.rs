//! Three and four arms end to end (issue 24): the mock scenarios of config/scenarios/arms*.toml
//! through acquire, fk, distance and alert under the supervisor, real processes over real
//! shared memory. Every WARNING names the pair that raised it, SAFE when clear, an arm going
//! invalid is a FAULT naming it; `--check` refuses what cannot work (exit 2, naming it).

use std::time::{Duration, Instant};

use clearance_e2e::{config_dir, Pipeline, Run};
use clearance_messages::alert::priority;
use clearance_messages::{services, Alert, AlertState};
use clearance_supervisor::iox;

const NO_RESTART: &str = r#"mode = "never""#;

const THREE: &str = r#"
[[arms]]
name = "camera"

[[arms]]
name = "left"
base = "scenario"

[[arms]]
name = "right"
base = "scenario"
"#;

const FOUR: &str = r#"
[[arms]]
name = "a"

[[arms]]
name = "b"
base = "scenario"

[[arms]]
name = "c"
base = "scenario"

[[arms]]
name = "d"
base = "scenario"
"#;

/// A folder of this test process's own.
fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("clearance-arms-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn scenario(name: &str) -> String {
    config_dir()
        .join("scenarios")
        .join(name)
        .display()
        .to_string()
}

/// The decisions of the run's event log (the annunciator's lines skipped), as JSON.
fn transitions(run: &Run) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.dir.join("alert-events.jsonl")).unwrap();
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("event").is_none())
        .collect()
}

/// Runs the mock `scenario` with `arms` to its end; its transitions.
fn run_arms(scenario_file: &str, arms: &str) -> (Run, Vec<serde_json::Value>) {
    run_arms_with(scenario_file, arms, |t| t)
}

/// Starts the mock `scenario` with `arms`, the pipeline file changed by `edit` first.
fn start_arms(scenario_file: &str, arms: &str, edit: impl FnOnce(String) -> String) -> Run {
    let mut run = Run::new("").unwrap();
    let text = Pipeline::new(
        &run,
        &format!("backend = \"mock\"\nscenario = \"{scenario_file}\""),
    )
    .restart(NO_RESTART)
    .tables(arms)
    .render();
    std::fs::write(&run.config, edit(text)).unwrap();
    run.start_supervisor().unwrap();
    run
}

/// [`run_arms`] with the pipeline file changed by `edit` first.
fn run_arms_with(
    scenario_file: &str,
    arms: &str,
    edit: impl FnOnce(String) -> String,
) -> (Run, Vec<serde_json::Value>) {
    let mut run = start_arms(scenario_file, arms, edit);
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let summary = run.summary().unwrap();
    assert_eq!(summary["stop_reason"], "finished", "{summary:#}");
    let t = transitions(&run);
    (run, t)
}

/// The transitions decided on samples (not the end-of-run silence).
fn on_samples(t: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    t.iter()
        .filter(|v| v["source"] == "analytical" || v["source"] == "neural")
        .collect()
}

/// The transitions decided on samples, asserted to go through exactly `states`.
fn decided_as<'a>(
    run: &Run,
    t: &'a [serde_json::Value],
    states: &[&str],
) -> Vec<&'a serde_json::Value> {
    let s = on_samples(t);
    let seen: Vec<&str> = s.iter().map(|v| to(v)).collect();
    assert_eq!(seen, states, "{t:#?}\n{}", run.logs());
    s
}

fn to(v: &serde_json::Value) -> &str {
    v["to"].as_str().unwrap_or("")
}

#[test]
fn three_arms_two_approaches_in_turn_each_warning_names_its_pair() {
    let (run, t) = run_arms(&scenario("arms3_in_turn.toml"), THREE);
    let s = decided_as(&run, &t, &["SAFE", "WARNING", "SAFE", "WARNING", "SAFE"]);
    assert_eq!(s[1]["arms"], serde_json::json!([1, 2]), "{:#}", s[1]);
    assert!(
        s[1]["pair"]
            .as_str()
            .unwrap()
            .starts_with("arm 1 and arm 2, links 7 and 7"),
        "{:#}",
        s[1]
    );
    assert_eq!(s[3]["arms"], serde_json::json!([2, 3]), "{:#}", s[3]);
    assert!(
        s[3]["pair"]
            .as_str()
            .unwrap()
            .starts_with("arm 2 and arm 3"),
        "{:#}",
        s[3]
    );
    // The scenario's second approach starts after 5.5 s: the first WARNING ended before it.
    assert!(s[2]["seq"].as_u64().unwrap() < 5_500, "{:#}", s[2]);
}

#[test]
fn four_arms_the_last_pair_approaching_is_named() {
    let (run, t) = run_arms(&scenario("arms4_approach.toml"), FOUR);
    let s = decided_as(&run, &t, &["SAFE", "WARNING", "SAFE"]);
    assert_eq!(s[1]["arms"], serde_json::json!([3, 4]), "{:#}", s[1]);
    assert!(
        s[1]["pair"]
            .as_str()
            .unwrap()
            .starts_with("arm 3 and arm 4"),
        "{:#}",
        s[1]
    );
}

#[test]
fn three_arms_in_contact_sound_high_naming_the_pair_that_touches() {
    // arms3_contact: arms 2 and 3 lean in until their capsules overlap, and stay there; the
    // camera arm stays clear. Contact is the high priority of a WARNING (docs/alert.md).
    let mut run = start_arms(&scenario("arms3_contact.toml"), THREE, |t| t);
    let node = iox::create_node("e2e-arms-contact", &run.iox_config()).unwrap();
    let alerts = iox::watch::<Alert>(&node, services::ALERT).unwrap();
    // The contact lasts the scenario's last 2.5 s: read the Alerts until the first of it.
    let end = Instant::now() + Duration::from_secs(60);
    let mut contact = None;
    while contact.is_none() && Instant::now() < end {
        while let Ok(Some(a)) = alerts.subscriber.receive() {
            if a.state() == AlertState::Warning && a.priority == priority::HIGH {
                contact = Some(*a);
                break;
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let a = contact.unwrap_or_else(|| panic!("no contact on the Alert topic\n{}", run.logs()));
    assert_eq!(a.arms, [2, 3], "{a:?}");
    assert!(a.surface_m <= 0.0, "contact is an overlap: {a:?}");
    // The event log: one WARNING, about arms 2 and 3, never FAULT on the valid samples.
    let t = transitions(&run);
    let s = decided_as(&run, &t, &["SAFE", "WARNING"]);
    assert_eq!(s[1]["arms"], serde_json::json!([2, 3]), "{:#}", s[1]);
}

#[test]
fn three_arms_with_the_mesh_clearance_the_mesh_rule_names_its_pair() {
    // The mesh clearance of every pair on; the axis threshold out of reach and no prediction,
    // so that only the mesh rule can warn: arms 2 and 3 lean in until their links 7 touch.
    let (run, t) = run_arms_with(&scenario("arms3_approach.toml"), THREE, |text| {
        let on = text.replacen("radii = \"gen3\"\n", "radii = \"gen3\"\nmesh = true\n", 1);
        let mesh_only = on.replacen(
            "[alert]\n",
            "[alert]\nwarn_axis_m = 0.01\nclear_axis_m = 0.02\nhorizon_ms = 0\n",
            1,
        );
        assert!(mesh_only.contains("mesh = true") && mesh_only.contains("horizon_ms = 0"));
        mesh_only
    });
    let s = decided_as(&run, &t, &["SAFE", "WARNING", "SAFE"]);
    let w = s[1];
    assert_eq!(w["reasons"], serde_json::json!(["mesh_below"]), "{w:#}");
    assert_eq!(w["arms"], serde_json::json!([2, 3]), "{w:#}");
    assert!(w["mesh_m"].as_f64().unwrap() < 0.05, "{w:#}");
    assert!(
        w["pair"].as_str().unwrap().starts_with("arm 2 and arm 3"),
        "{w:#}"
    );
    // The SAFE before it carried the mesh clearance of the closest pair too.
    assert!(s[0]["mesh_m"].as_f64().is_some(), "{:#}", s[0]);
}

#[test]
fn an_arm_going_invalid_is_a_fault_that_names_it() {
    // arms3_approach with arm 3's joint 3 (joint 17 of 21) NaN for 100 samples while clear.
    let file = scratch("fault").join("arms3_fault.toml");
    let text = std::fs::read_to_string(scenario("arms3_approach.toml")).unwrap()
        + "\n[[fault]]\nkind = \"nan\"\nat_seq = 600\ncount = 100\njoint = 17\n";
    std::fs::write(&file, text).unwrap();
    let (run, t) = run_arms(&file.display().to_string(), THREE);
    let s = on_samples(&t);
    let fault = s
        .iter()
        .find(|v| to(v) == "FAULT")
        .unwrap_or_else(|| panic!("no FAULT: {t:#?}\n{}", run.logs()));
    let seq = fault["seq"].as_u64().unwrap();
    assert!((600..700).contains(&seq), "{fault:#}");
    assert_eq!(fault["bad_arms"], 4, "{fault:#}");
    assert_eq!(fault["arms_invalid"], "arm 3 invalid", "{fault:#}");
    // Never SAFE during the fault; SAFE again after it, then the approach of arms 2 and 3.
    let after: Vec<&str> = s
        .iter()
        .filter(|v| v["seq"].as_u64().unwrap() >= seq)
        .map(|v| to(v))
        .collect();
    assert_eq!(after[..3], ["FAULT", "SAFE", "WARNING"], "{t:#?}");
    let safe = s
        .iter()
        .find(|v| to(v) == "SAFE" && v["seq"].as_u64().unwrap() > seq);
    assert!(safe.unwrap()["seq"].as_u64().unwrap() >= 700, "{t:#?}");
    let warning = s.iter().find(|v| to(v) == "WARNING").unwrap();
    assert_eq!(warning["arms"], serde_json::json!([2, 3]), "{warning:#}");
}

#[test]
fn check_refuses_what_three_or_four_arms_cannot_be() {
    let base = std::fs::read_to_string(config_dir().join("demo-3arms.toml")).unwrap();
    // The mesh clearance covers every pair of three or four arms.
    let mesh = base.replacen("[distance]\n", "[distance]\nmesh = true\n", 1);
    assert_ne!(mesh, base);
    let (code, out) = clearance_e2e::check_pipeline_text(&mesh);
    assert_eq!(code, 0, "{out}");
    clearance_e2e::assert_check_refuses(&base, &[
        (
            "name = \"right\"",
            "name = \"left\"",
            "arms 2 and 3 are both named \"left\"",
        ),
        ("base = \"scenario\"\n\n[[arms]]\nname = \"right\"", "\n[[arms]]\nname = \"right\"", "has no base source"),
        ("[[arms]]\nname = \"camera\"", "[[arms]]\nname = \"camera\"\nkortex = \"10.0.0.9\"\n\n[[arms]]\nname = \"x\"\nbase = \"scenario\"\nkortex = \"10.0.0.9\"", "is used by arms 1 and 2"),
        ("[[arms]]\nname = \"left\"", "[[arms]]\nname = \"e\"\nbase = \"scenario\"\n\n[[arms]]\nname = \"f\"\nbase = \"scenario\"\n\n[[arms]]\nname = \"left\"", "5 [[arms]] entries"),
    ]);
}
