//! The shipped pipeline files keep the order that makes a clean stop quiet.

use clearance_supervisor::config::SupervisorConfig;
use std::path::Path;

/// The supervisor stops the stages in config order. A hardware simulator listed before acquire
/// vanished under a running acquire at every stop: "session dropped" warnings, invalid samples
/// and a last-moment FAULT. Every simulator must come after acquire.
#[test]
fn simulators_are_stopped_after_acquire() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let Ok(cfg) = SupervisorConfig::load(&path) else {
            continue; // not a pipeline file with a [supervisor] table
        };
        let names: Vec<&str> = cfg.stages.iter().map(|s| s.name.as_str()).collect();
        let Some(acquire) = names.iter().position(|&n| n == "acquire") else {
            continue;
        };
        for (i, stage) in cfg.stages.iter().enumerate() {
            if stage.binary.starts_with("clearance-sim-") {
                assert!(
                    i > acquire,
                    "{}: simulator {:?} is listed before acquire ({names:?})",
                    path.display(),
                    stage.name
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 3, "config/kortex-sim.toml has three simulators");
}

/// `clearance-supervisor --check FILE`: its exit code, stdout and stderr.
fn check(path: &Path) -> (i32, String, String) {
    let out = std::process::Command::new(clearance_e2e::binary("clearance-supervisor").unwrap())
        .arg("--check")
        .arg(path)
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Every pipeline file shipped in config/ passes `--check`; the other files there are scenarios.
#[test]
fn every_shipped_config_passes_check() {
    let dir = clearance_e2e::config_dir();
    let mut pipelines = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if !text.lines().any(|l| l.trim() == "[supervisor]") {
            clearance_scenario::Scenario::load(&path).unwrap_or_else(|e| {
                panic!("{}: neither a pipeline nor a scenario: {e}", path.display())
            });
            continue;
        }
        let (code, stdout, stderr) = check(&path);
        pipelines += 1;
        // The cart's file names the files its installation provides (the tracker's tool
        // definitions under /etc/clearance): absent on a development machine, and then the only
        // errors allowed.
        let errors: Vec<&str> = stderr
            .lines()
            .filter(|l| l.starts_with("error: "))
            .collect();
        if code == 2
            && !errors.is_empty()
            && errors
                .iter()
                .all(|e| e.contains(" /etc/clearance/") && e.contains("not found"))
        {
            continue;
        }
        assert_eq!(code, 0, "{}:\n{stderr}", path.display());
        assert!(stdout.contains(": ok ("), "{stdout}");
    }
    assert!(pipelines >= 5, "demo, bench, bench-rt, cart, kortex-sim");
}

/// A small valid pipeline (no infer: the alert runs without the neural path) to break one way
/// at a time. It names no topic: `--check` derives the graph from the stages' binaries.
fn base() -> String {
    let scenario = clearance_e2e::config_dir().join("scenarios/approach.toml");
    format!(
        r#"[isolation]
prefix = "cfgcheck_"

[acquire]
backend = "mock"
scenario = "{}"

[alert]
use_neural = false

[supervisor]
[[supervisor.stages]]
name = "acquire"
binary = "clearance-acquire"
finishes_run = true

[[supervisor.stages]]
name = "fk"
binary = "clearance-fk"

[[supervisor.stages]]
name = "distance"
binary = "clearance-distance"

[[supervisor.stages]]
name = "alert"
binary = "clearance-alert"
"#,
        scenario.display()
    )
}

/// Each broken file: how it is broken from `base()`, and what the error must say.
fn broken() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let b = base();
    let append = |extra: &str| format!("{b}\n{extra}\n");
    vec![
        (
            "misspelt table",
            b.replace("[alert]", "[alrt]"),
            vec!["[alrt]", "did you mean `alert`"],
        ),
        (
            "misspelt isolation",
            b.replace("[isolation]", "[isolaton]"),
            vec!["did you mean `isolation`"],
        ),
        (
            "misspelt key of a stage table",
            append("[fk]\ninput_deadlne_ms = 5"),
            vec!["[fk] input_deadlne_ms", "did you mean `input_deadline_ms`"],
        ),
        (
            "misspelt backend",
            b.replace("backend = \"mock\"", "backend = \"mok\""),
            vec!["[acquire]", "did you mean `mock`"],
        ),
        (
            "missing scenario file",
            b.replace("scenarios/approach.toml", "scenarios/no-such.toml"),
            vec!["[acquire] scenario", "not found"],
        ),
        (
            "bad alert value",
            b.replace("use_neural = false", "use_neural = false\nwarn_axis_m = 0.3"),
            vec!["[alert] clear_axis_m", "must be >= warn_axis_m"],
        ),
        (
            "misspelt alert key",
            b.replace("use_neural = false", "use_neural = false\nwarn_axs_m = 0.3"),
            vec!["did you mean `warn_axis_m`"],
        ),
        (
            "mesh threshold without the mesh clearance",
            b.replace("use_neural = false", "use_neural = false\nwarn_mesh_m = 0.08"),
            vec!["[alert] warn_mesh_m", "[distance] mesh = true"],
        ),
        (
            "misspelt stage key",
            b.replace("finishes_run = true", "finishes_rn = true"),
            vec!["finishes_rn", "did you mean `finishes_run`"],
        ),
        (
            "unknown stage kind of a stand-in",
            b.replace(
                "binary = \"clearance-fk\"",
                "binary = \"/opt/fk-wrapper\"\nports = \"fks\"",
            ),
            vec!["(fk).ports", "did you mean `fk`"],
        ),
        (
            "input without a publisher",
            b.replace(
                "binary = \"clearance-fk\"",
                "binary = \"clearance-fk\"\nenabled = false",
            ),
            vec![
                "(distance).inputs",
                "\"clearance/arm_geometry\": no enabled stage publishes it",
            ],
        ),
        (
            "health stage not upstream",
            append("[distance]\nhealth_stage = \"acquire\""),
            vec!["(distance).health_stage", "(fk)"],
        ),
        (
            "the safety path reads an observer",
            b.replace(
                "binary = \"clearance-fk\"",
                "binary = \"clearance-fk\"\nobserver = true",
            ),
            vec!["(distance).inputs", "observer \"fk\""],
        ),
        (
            "missing model",
            append(
                "[infer]\nmodel = \"models/no-such.onnx\"\n\n[[supervisor.stages]]\nname = \"infer\"\nbinary = \"clearance-infer\"",
            ),
            vec!["[infer] model", "no-such.onnx not found"],
        ),
        (
            "the alert's neural input without infer",
            b.replace("use_neural = false\n", ""),
            vec![
                "(alert).inputs",
                "\"clearance/neural_clearance\": no enabled stage publishes it",
                "use_neural = true",
            ],
        ),
        (
            "a file that still declares a stage's ports",
            b.replace(
                "binary = \"clearance-fk\"",
                "binary = \"clearance-fk\"\ninputs = [\"clearance/arm_state\"]\npublishes = \"clearance/arm_geometry\"",
            ),
            vec![
                "broken.toml:20: [supervisor] stages[1] (fk).inputs: retired key",
                "broken.toml:21: [supervisor] stages[1] (fk).publishes: retired key",
                "the ports are declared by the stage itself",
            ],
        ),
        (
            "a retired real-time key",
            append("[fk]\nrealtime_priority = 50"),
            vec![
                "[fk] realtime_priority",
                "retired real-time key",
                "did you mean `realtime = { fifo_priority = N }`",
            ],
        ),
        (
            "a real-time value that cannot work",
            b.replace(
                "binary = \"clearance-fk\"",
                "binary = \"clearance-fk\"\nrealtime = { cpus = [1, 1], fifo_priority = 120 }",
            ),
            vec!["(fk).realtime.fifo_priority", "outside 1..=99"],
        ),
        (
            "a kortex table the backend refuses",
            b.replace("backend = \"mock\"", "backend = \"kortex\"")
                + "\n[kortex]\n[[kortex.arm]]\nhost = \"127.0.0.1\"\n",
            vec!["[kortex] arm", "needs exactly two [[kortex.arm]] tables"],
        ),
        (
            "a misspelt kortex key",
            b.replace("backend = \"mock\"", "backend = \"kortex\"")
                + "\n[kortex]\nrate_hz = 1000\n[kortex.tracker]\nhots = \"x\"\n",
            vec!["[kortex]", "did you mean `host`"],
        ),
        (
            "an arm age limit other than the staleness limit",
            b.replace("backend = \"mock\"", "backend = \"kortex\"")
                + "\n[kortex]\narm_max_age_ms = 5\n",
            vec![
                "[kortex] arm_max_age_ms",
                "is the staleness limit, [alert] staleness_limit_ms = 10",
            ],
        ),
        (
            "a JointState age limit other than the staleness limit",
            b.replace("backend = \"mock\"", "backend = \"ros2\"")
                + "\n[ros2_source]\nmax_age_ms = 500\n",
            vec![
                "[ros2_source] max_age_ms",
                "500: the age limit of a JointState reading is the staleness limit, [alert] staleness_limit_ms = 10",
            ],
        ),
        (
            "not a pipeline file",
            "[acquire]\nbackend = \"mock\"\n".into(),
            vec!["no [supervisor] table"],
        ),
    ]
}

#[test]
fn broken_configs_fail_check_with_exit_2_and_say_why() {
    struct Dir(std::path::PathBuf);
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    let dir = Dir(std::env::temp_dir().join(format!("clearance-cfgcheck-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0).unwrap();
    let good = dir.0.join("good.toml");
    std::fs::write(&good, base()).unwrap();
    let (code, _, stderr) = check(&good);
    assert_eq!(code, 0, "the base must be valid:\n{stderr}");
    for (what, text, wanted) in broken() {
        let path = dir.0.join("broken.toml");
        std::fs::write(&path, &text).unwrap();
        let (code, _, stderr) = check(&path);
        assert_eq!(code, 2, "{what}: exit {code}\n{stderr}");
        assert!(stderr.contains("broken.toml"), "{what}: {stderr}");
        for w in wanted {
            assert!(stderr.contains(w), "{what}: no {w:?} in\n{stderr}");
        }
    }
}

/// A config error found at load is exit 2 before any stage starts, not a restart loop that ends
/// in exit 3 (the restart limit).
#[test]
fn a_config_error_is_exit_2_at_load_not_a_restart_loop() {
    let mut run =
        clearance_e2e::Run::new(&base().replace("backend = \"mock\"", "backend = \"mok\""))
            .unwrap();
    run.start_supervisor().unwrap();
    let code = run
        .wait_supervisor(std::time::Duration::from_secs(20))
        .unwrap();
    assert_eq!(code, 2, "{}", run.logs());
    assert!(run.logs().contains("did you mean `mock`"), "{}", run.logs());
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
}

/// The port registry the supervisor derives the graph from is what the stages really open (their
/// loop's `INPUT` / `OUTPUT` are taken from it).
#[test]
fn the_port_registry_is_what_the_stages_open() {
    use clearance_messages::topics::ports;
    use clearance_runtime::Stage;
    fn same<S: Stage>(stage: &str) {
        let p = ports(stage).unwrap();
        let inputs: Vec<&str> = p.inputs.iter().map(|t| t.name()).collect();
        assert_eq!(inputs, [S::INPUT], "{stage}");
        assert_eq!(p.publishes.map(|t| t.name()), Some(S::OUTPUT), "{stage}");
    }
    same::<clearance_fk::FkStage>("fk");
    same::<clearance_distance::DistanceStage>("distance");
    same::<clearance_infer::InferStage>("infer");
}
