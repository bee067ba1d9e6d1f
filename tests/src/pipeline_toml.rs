//! The pipeline TOML of the end-to-end tests, built in one place: the analytical chain (acquire,
//! fk, distance, alert), optionally infer, the view and the recorder, with the tests' generous
//! deadlines and budgets (a loaded machine must not turn a late sample into a FAULT: these tests
//! check decisions, the latency harness checks timing), and every file in the run's folder.
//!
//! ```ignore
//! let text = Pipeline::new(&run, "backend = \"mock\"\nscenario = \"...\"")
//!     .record("mode = \"never\"")
//!     .render();
//! ```

use std::fmt::Write as _;

use crate::{config_dir, Run};

/// A pipeline file for one run; [`Pipeline::render`] writes it.
#[derive(Debug, Clone)]
pub struct Pipeline {
    dir: String,
    acquire: String,
    start_gate: bool,
    deadline_ms: u64,
    restart: String,
    drain_ms: u64,
    infer: bool,
    view: Option<(String, String)>,
    record: Option<Record>,
    /// The alert's sound goes to WAV files in `<dir>/sounds` instead of nowhere.
    sound_wav: bool,
    tables: String,
    stages: String,
    finishes_run: bool,
}

#[derive(Debug, Clone)]
struct Record {
    restart: String,
    binary: String,
}

impl Pipeline {
    /// acquire with the `[acquire]` keys `acquire` (backend, scenario, ...), fk, distance and
    /// the alert without the neural estimate; acquire starts once its readers listen and 1 s
    /// after every stage is up; deadlines 500 ms; no restart; 500 ms of drain.
    pub fn new(run: &Run, acquire: &str) -> Self {
        Pipeline {
            dir: run.dir.display().to_string(),
            acquire: acquire.to_owned(),
            start_gate: true,
            deadline_ms: 500,
            restart: r#"mode = "never""#.into(),
            drain_ms: 500,
            infer: false,
            view: None,
            record: None,
            tables: String::new(),
            stages: String::new(),
            finishes_run: true,
            sound_wav: false,
        }
    }

    /// More tables (`[ros2_source]`, `[ros2]`, ...), written before `[supervisor]`.
    pub fn tables(mut self, text: &str) -> Self {
        self.tables.push_str(text);
        self.tables.push('\n');
        self
    }

    /// More `[[supervisor.stages]]` entries, after the chain (before the view and the recorder).
    pub fn stages(mut self, text: &str) -> Self {
        self.stages.push_str(text);
        self.stages.push('\n');
        self
    }

    /// Whether acquire's end ends the run (the mock and replay scenarios; a ROS 2 source runs
    /// until the test stops the supervisor).
    pub fn finishes_run(mut self, yes: bool) -> Self {
        self.finishes_run = yes;
        self
    }

    /// The alert's sound as WAV files in the run's `sounds/` folder (one per change of signal).
    pub fn sound_wav(mut self) -> Self {
        self.sound_wav = true;
        self
    }

    /// No `wait_for_subscribers` and no start delay: acquire starts on the supervisor's own
    /// announcement of its readers alone.
    pub fn without_start_gate(mut self) -> Self {
        self.start_gate = false;
        self
    }

    /// The deadline of every stage's output topic.
    pub fn deadline_ms(mut self, ms: u64) -> Self {
        self.deadline_ms = ms;
        self
    }

    /// The restart policy (the inside of `restart = { .. }`) of acquire, fk, distance, alert.
    pub fn restart(mut self, policy: &str) -> Self {
        self.restart = policy.to_owned();
        self
    }

    pub fn drain_ms(mut self, ms: u64) -> Self {
        self.drain_ms = ms;
        self
    }

    /// The neural path too: infer with the shipped model, read by the alert.
    pub fn infer(mut self) -> Self {
        self.infer = true;
        self
    }

    /// The view (an observer, restarted on failure) serving its page and its Foxglove endpoint
    /// on these addresses.
    pub fn view(mut self, page: impl ToString, foxglove: impl ToString) -> Self {
        self.view = Some((page.to_string(), foxglove.to_string()));
        self
    }

    /// The recorder, last (started last: acquire waits for it; stopped last: it records
    /// everything), writing into the run's `recordings/`, with this restart policy.
    pub fn record(mut self, restart: &str) -> Self {
        self.record = Some(Record {
            restart: restart.to_owned(),
            binary: "clearance-record".into(),
        });
        self
    }

    /// The recorder's binary (a wrapper that starts the real one, for instance).
    pub fn record_binary(mut self, binary: &str) -> Self {
        if let Some(r) = &mut self.record {
            r.binary = binary.to_owned();
        }
        self
    }

    pub fn render(&self) -> String {
        let dir = &self.dir;
        let mut t = String::new();
        let _ = writeln!(t, "[acquire]\n{}", self.acquire);
        if self.start_gate {
            // fk and the supervisor, infer and the recorder when they run.
            let readers = 2 + u32::from(self.infer) + u32::from(self.record.is_some());
            let _ = writeln!(t, "wait_for_subscribers = {readers}\nstart_delay_ms = 1000");
        }
        t.push_str("\n[fk]\nhealth_stage = \"acquire\"\n\n[distance]\nhealth_stage = \"fk\"\nradii = \"gen3\"\n");
        if self.infer {
            let model = config_dir().join("../models/clearance-axis.onnx");
            let _ = writeln!(
                t,
                "\n[infer]\nhealth_stage = \"acquire\"\nmodel = \"{}\"",
                model.display()
            );
        }
        t.push_str("\n[alert]\n");
        if !self.infer {
            t.push_str("use_neural = false\n");
        }
        let sound = if self.sound_wav {
            format!("sound = \"wav\"\nsound_dir = \"{dir}/sounds\"")
        } else {
            "sound = \"null\"".to_owned()
        };
        let _ = writeln!(
            t,
            r#"event_log = "{dir}/alert-events.jsonl"
{sound}
status = "off"
staleness_limit_ms = 500
analytical_budget_us = 500000
neural_budget_us = 500000
health_deadline_ms = 2000"#
        );
        if let Some((page, foxglove)) = &self.view {
            let _ = writeln!(
                t,
                "\n[view]\nbind = \"{page}\"\nfoxglove_bind = \"{foxglove}\""
            );
        }
        if self.record.is_some() {
            let _ = writeln!(
                t,
                "\n[record]\ndir = \"{dir}/recordings\"\nflush_ms = 200\nfsync = false"
            );
        }
        t.push_str(&self.tables);
        let _ = writeln!(
            t,
            r#"
[supervisor]
tick_ms = 50
drain_ms = {}
budgets = {{ end_to_end_us = 2000000, neural_us = 2000000 }}"#,
            self.drain_ms
        );
        // The stages name no topic: their ports are their binaries' (the supervisor derives the
        // graph, the alert's neural input from `use_neural`).
        let mut chain = vec!["acquire", "fk", "distance"];
        if self.infer {
            chain.push("infer");
        }
        chain.push("alert");
        for name in chain {
            let _ = writeln!(
                t,
                "\n[[supervisor.stages]]\nname = \"{name}\"\nbinary = \"clearance-{name}\"\ndeadline_ms = {}\nhop_budget_us = 2000000",
                self.deadline_ms
            );
            if name == "acquire" && self.finishes_run {
                t.push_str("finishes_run = true\n");
            }
            let _ = writeln!(t, "restart = {{ {} }}", self.restart);
        }
        t.push_str(&self.stages);
        if self.view.is_some() {
            t.push_str(
                r#"
[[supervisor.stages]]
name = "view"
binary = "clearance-view"
observer = true
restart = { mode = "on-failure", backoff_ms = 100, backoff_max_ms = 1000, max_restarts = 20 }
"#,
            );
        }
        if let Some(r) = &self.record {
            // A wrapper has the recorder's ports (it reads ArmState: acquire waits for it).
            let _ = writeln!(
                t,
                r#"
# Last: started last (the start gate waits for it) and stopped last (it records everything).
[[supervisor.stages]]
name = "record"
binary = "{}"
ports = "record"
observer = true
restart = {{ {} }}"#,
                r.binary, r.restart
            );
        }
        t
    }
}
