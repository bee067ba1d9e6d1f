//! The alert stage as a real process on real shared memory: this test is the mock publisher of
//! Clearance, NeuralClearance and Health, and reads the Alerts back.

use clearance_alert::{replay, AlertConfig, AnalyticalInput, NeuralInput, OfflineSample};
use clearance_messages::alert::reason;
use clearance_messages::geometry::VALID;
use clearance_messages::health::fault;
use clearance_messages::{
    monotonic_ns, services, Alert, AlertState, Clearance, ClosestPair, Health, NeuralClearance,
    StageHealth, StageStatus, Stamps,
};
use clearance_runtime::{create_node, Input, Isolation, Output};
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_clearance-alert");

/// An isolated run: its own iceoryx2 prefix and root, its own folder; cleaned up on drop.
struct Run {
    prefix: String,
    dir: tempfile::TempDir,
    child: Option<Child>,
}

impl Run {
    fn new(tag: &str) -> Run {
        Run {
            prefix: format!("al{}{tag}_", std::process::id()),
            dir: tempfile::tempdir().unwrap(),
            child: None,
        }
    }

    fn root(&self) -> PathBuf {
        self.dir.path().join("iox")
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn isolation(&self) -> Isolation {
        Isolation {
            prefix: Some(self.prefix.clone()),
            root: Some(format!("{}/", self.root().display())),
        }
    }

    fn write_config(&self, alert_section: &str) -> PathBuf {
        let path = self.path("pipeline.toml");
        let text = format!(
            "[isolation]\nprefix = \"{}\"\nroot = \"{}/\"\n\n[alert]\n{alert_section}",
            self.prefix,
            self.root().display()
        );
        std::fs::write(&path, text).unwrap();
        path
    }

    fn spawn(&mut self, config: &Path) {
        let stdout = std::fs::File::create(self.path("stdout.txt")).unwrap();
        let stderr = std::fs::File::create(self.path("stderr.txt")).unwrap();
        let child = Command::new(BIN)
            .arg("--config")
            .arg(config)
            .env("RUST_LOG", "info")
            .env_remove("CLEARANCE_IOX_PREFIX")
            .env_remove("CLEARANCE_IOX_ROOT")
            .stdout(Stdio::from(stdout))
            .stderr(if std::env::var_os("ALERT_TEST_STDERR").is_some() {
                Stdio::inherit()
            } else {
                Stdio::from(stderr)
            })
            .spawn()
            .unwrap();
        self.child = Some(child);
    }

    /// SIGTERM, then the exit status within 10 s.
    fn terminate(&mut self) -> std::process::ExitStatus {
        let mut child = self.child.take().unwrap();
        // SAFETY: kill(2) on the pid of our own, still unreaped child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                return status;
            }
            if Instant::now() > end {
                let _ = child.kill();
                panic!("clearance-alert did not exit after SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(self.path("stderr.txt")).unwrap_or_default()
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        // iceoryx2 leaves a small management file per prefix in /dev/shm.
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

fn clearance(seq: u64, axis: f64) -> Clearance {
    let t = monotonic_ns();
    let pair = |d: f64| ClosestPair {
        distance_m: d,
        witness: [[0.0; 3]; 2],
        link: [4, 5],
        arms: [1, 2],
        _pad: [0; 4],
    };
    let stamps = Stamps {
        acquire_ns: t,
        fk_ns: t,
        distance_ns: t,
        ..Stamps::default()
    };
    Clearance {
        seq,
        t_acquired_ns: t,
        stamps,
        axis: pair(axis),
        surface: pair(axis - 0.15),
        flags: VALID,
        reason: 0,
        axis_rate_m_s: f64::NAN,
        surface_rate_m_s: f64::NAN,
        mesh: ClosestPair::NONE,
        pair_count: 0,
        bad_arms: 0,
        lagging_arms: 0,
        _pad_pairs: [0; 5],
        pairs: [clearance_messages::PairClearance::NONE; 6],
    }
}

fn neural_of(c: &Clearance, d: f64) -> NeuralClearance {
    NeuralClearance {
        predicted_m: d,
        flags: VALID,
        model_id: 1,
        ..NeuralClearance::invalid(c.seq, c.t_acquired_ns, c.stamps, 0)
    }
}

fn health(fk_status: StageStatus, faults: u32) -> Health {
    let mut h = Health::EMPTY;
    let mut fk = StageHealth::new("fk");
    fk.status = fk_status as u8;
    fk.faults = faults;
    let mut me = StageHealth::new("alert");
    me.status = StageStatus::Alive as u8;
    h.stages[0] = fk;
    h.stages[1] = me;
    h.stage_count = 2;
    h.t_acquired_ns = monotonic_ns();
    h
}

/// The test's side of the pipeline.
struct Peer {
    clearance: Output<ipc::Service, Clearance>,
    neural: Output<ipc::Service, NeuralClearance>,
    health: Output<ipc::Service, Health>,
    alerts: Input<ipc::Service, Alert>,
    received: Vec<Alert>,
    _node: Node<ipc::Service>,
}

impl Peer {
    fn new(run: &Run) -> Peer {
        let cfg = run.isolation().iox_config().unwrap();
        let node = create_node::<ipc::Service>("alert_test", &cfg).unwrap();
        Peer {
            clearance: Output::open(&node, services::CLEARANCE).unwrap(),
            neural: Output::open(&node, services::NEURAL_CLEARANCE).unwrap(),
            health: Output::open(&node, services::HEALTH).unwrap(),
            alerts: Input::open(&node, services::ALERT).unwrap(),
            received: Vec::new(),
            _node: node,
        }
    }

    fn collect(&mut self) {
        let received = &mut self.received;
        self.alerts.drain(|a| received.push(*a)).unwrap();
    }

    /// Collect until an alert for `seq` decided on that sample has been received.
    #[track_caller]
    fn wait_for_seq(&mut self, seq: u64) -> Alert {
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            self.collect();
            let found = self
                .received
                .iter()
                .rev()
                .find(|a| a.seq == seq && a.t_acquired_ns != 0);
            if let Some(a) = found {
                return *a;
            }
            assert!(Instant::now() < end, "no alert for seq {seq}");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Collect until an alert received from now on satisfies `pred` (at most `timeout`).
    #[track_caller]
    fn wait_for(&mut self, timeout: Duration, pred: impl Fn(&Alert) -> bool) -> Alert {
        let end = Instant::now() + timeout;
        let mut seen = self.received.len();
        loop {
            self.collect();
            if let Some(a) = self.received[seen..].iter().find(|a| pred(a)) {
                return *a;
            }
            seen = self.received.len();
            assert!(
                Instant::now() < end,
                "no such alert within {timeout:?}; last: {:?}; sampleless: {:?}",
                self.received.last(),
                self.received
                    .iter()
                    .enumerate()
                    .filter(|(_, a)| a.t_acquired_ns == 0)
                    .map(|(i, a)| (i, a.seq, a.state, a.reason, a.stamps.alert_ns))
                    .collect::<Vec<_>>()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Publish `(axis, neural)` as seq `first..`, 2 ms apart; each neural estimate goes before
    /// its sample, except every tenth, which goes after it (and re-decides the sample). Returns
    /// what the stage was given, for the offline replay.
    fn script(&mut self, first: u64, samples: &[(f64, f64)]) -> Vec<OfflineSample> {
        let mut given = Vec::new();
        for (i, &(axis, nn)) in samples.iter().enumerate() {
            let seq = first + i as u64;
            let c = clearance(seq, axis);
            let n = neural_of(&c, nn);
            let after = seq.is_multiple_of(10);
            if !after {
                self.neural.publish(n).unwrap();
            }
            self.clearance.publish(c).unwrap();
            if after {
                self.neural.publish(n).unwrap();
            }
            given.push(OfflineSample {
                analytical: AnalyticalInput {
                    seq,
                    t_acquired_ns: c.t_acquired_ns,
                    axis_m: axis,
                    surface_m: axis - 0.15,
                    valid: true,
                    link_r1: 4,
                    link_r2: 5,
                },
                neural: Some(NeuralInput {
                    seq,
                    t_acquired_ns: c.t_acquired_ns,
                    distance_m: nn,
                    valid: true,
                    extrapolated: None,
                    pairs: clearance_alert::NeuralPairs::NONE,
                }),
                t_ns: c.t_acquired_ns,
                rate: None,
                mesh: None,
            });
            // 2 ms apart: a stage descheduled for up to 128 ms (64-sample buffers) loses nothing.
            std::thread::sleep(Duration::from_millis(2));
            self.collect();
        }
        given
    }

    /// The last state published for each seq (sample decisions only).
    fn final_states(&self) -> BTreeMap<u64, AlertState> {
        self.received
            .iter()
            .filter(|a| a.t_acquired_ns != 0)
            .map(|a| (a.seq, a.state()))
            .collect()
    }
}

/// Budgets far above any scheduling hiccup of a loaded CI machine: the budget rules have their
/// own unit tests; here the sample-by-sample comparison must not depend on timing.
const SECTION: &str = "hold_samples = 20
fault_hold_samples = 10
staleness_limit_ms = 3000
analytical_budget_us = 2000000
neural_budget_us = 2000000
neural_miss_limit = 1000
disagreement_samples = 1000
status = \"plain\"
status_interval_ms = 100
sound = \"wav\"
";

/// A started stage: its config (SECTION, its event log and WAV folder, then `extra`), and the
/// test's side of the pipeline once the stage has subscribed to it.
struct Started {
    config: PathBuf,
    events: PathBuf,
    sounds: PathBuf,
    peer: Peer,
}

impl Run {
    fn start(&mut self, extra: &str) -> Started {
        let events = self.path("events.jsonl");
        let sounds = self.path("sounds");
        let config = self.write_config(&format!(
            "{SECTION}event_log = \"{}\"\nsound_dir = \"{}\"\n{extra}",
            events.display(),
            sounds.display()
        ));
        let peer = Peer::new(self);
        self.spawn(&config);
        assert!(
            peer.clearance
                .wait_for_subscribers(1, Duration::from_secs(20)),
            "the stage never subscribed: {}",
            self.stderr()
        );
        assert!(peer.neural.wait_for_subscribers(1, Duration::from_secs(5)));
        Started {
            config,
            events,
            sounds,
            peer,
        }
    }
}

fn wire(state: clearance_alert::AlertState) -> AlertState {
    match state {
        clearance_alert::AlertState::Safe => AlertState::Safe,
        clearance_alert::AlertState::Warning => AlertState::Warning,
        clearance_alert::AlertState::Fault => AlertState::Fault,
    }
}

#[test]
fn live_stage_matches_the_offline_policy_and_fails_safe() {
    let mut run = Run::new("a");
    let Started {
        config,
        events,
        sounds,
        mut peer,
    } = run.start("");
    peer.wait_for(Duration::from_secs(5), |a| a.t_acquired_ns == 0);

    // A slow approach to 0.12 m and retreat with ±12 mm noise around the thresholds; the neural
    // estimate is offset and noisy, and dips below the threshold on its own around seq 100.
    let samples: Vec<(f64, f64)> = (0..500)
        .map(|i| {
            let x = i as f64 / 499.0;
            let noise = 0.012 * ((i as f64 * 12.9898).sin() * 43758.5453).fract();
            let axis = 0.12 + 0.3 * (2.0 * x - 1.0).abs() + noise;
            let nn = if (95..110).contains(&i) {
                0.15
            } else {
                axis + 0.02 - noise
            };
            (axis, nn)
        })
        .collect();
    let given = peer.script(1, &samples);

    let cfg = AlertConfig::from_pipeline_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    let (offline, offline_log) = replay(&cfg, &given);

    peer.wait_for_seq(500);
    std::thread::sleep(Duration::from_millis(50));
    peer.collect();
    let expected: BTreeMap<u64, AlertState> =
        offline.iter().map(|d| (d.seq, wire(d.state))).collect();
    assert_eq!(peer.final_states(), expected, "live and offline differ");
    let kinds: Vec<_> = offline_log.iter().map(|t| (t.from, t.to)).collect();
    assert!(
        kinds.len() >= 4,
        "the scenario crosses the thresholds: {kinds:?}"
    );
    assert_eq!(
        peer.received[0].state(),
        AlertState::Fault,
        "start-up FAULT"
    );

    // NaN: FAULT for that very sample, then fault_hold_samples fresh samples to leave it.
    let bad = clearance(501, f64::NAN);
    peer.neural.publish(neural_of(&bad, 0.5)).unwrap();
    peer.clearance.publish(bad).unwrap();
    let a = peer.wait_for_seq(501);
    assert_eq!(a.state(), AlertState::Fault);
    assert_ne!(a.reason & reason::INVALID_DATA, 0);
    peer.script(502, &[(0.5, 0.5); 12]);
    peer.wait_for_seq(513);
    let states = peer.final_states();
    assert!(
        (502..511).all(|s| states[&s] == AlertState::Fault),
        "{states:?}"
    );
    assert_eq!(states[&511], AlertState::Safe);

    // A dead stage in Health: FAULT at once, and while it stays down.
    peer.health
        .publish(health(StageStatus::Dead, fault::CRASHED))
        .unwrap();
    let a = peer.wait_for(Duration::from_secs(5), |a| a.t_acquired_ns == 0);
    assert_eq!(a.state(), AlertState::Fault);
    assert_ne!(a.reason & reason::STAGE_DOWN, 0);
    peer.script(514, &[(0.5, 0.5); 5]);
    peer.wait_for_seq(518);
    assert_eq!(peer.final_states()[&518], AlertState::Fault);
    peer.health.publish(health(StageStatus::Alive, 0)).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    peer.script(519, &[(0.5, 0.5); 22]);
    peer.wait_for_seq(540);
    assert_eq!(peer.final_states()[&540], AlertState::Safe);

    // Silence beyond the 3 s staleness limit: FAULT without a sample.
    let t = Instant::now();
    let a = peer.wait_for(Duration::from_secs(5), |a| a.t_acquired_ns == 0);
    assert_eq!(a.state(), AlertState::Fault);
    assert_ne!(a.reason & reason::STALE_INPUT, 0);
    assert!(
        t.elapsed() >= Duration::from_millis(500),
        "{:?}",
        t.elapsed()
    );
    // ... re-published every tick while the silence lasts.
    let b = peer.wait_for(Duration::from_secs(2), |a| a.t_acquired_ns == 0);
    assert_eq!(b.state(), AlertState::Fault);
    assert!(b.stamps.alert_ns > a.stamps.alert_ns);

    let status = run.terminate();
    assert!(status.success(), "{status:?}: {}", run.stderr());

    // The event log: the offline transitions, then the fail-safe ones.
    use clearance_alert::AlertState as P;
    let logged: Vec<(u64, P, P)> = clearance_alert::event_log::read(&events)
        .unwrap()
        .iter()
        .map(|t| (t.seq, t.from, t.to))
        .collect();
    let want: Vec<(u64, P, P)> = offline_log.iter().map(|t| (t.seq, t.from, t.to)).collect();
    assert_eq!(&logged[..want.len()], &want[..]);
    let rest: Vec<P> = logged[want.len()..].iter().map(|l| l.2).collect();
    assert_eq!(
        rest,
        [P::Fault, P::Safe, P::Fault, P::Safe, P::Fault],
        "{logged:?}"
    );

    // Sounds: one WAV per change of the annunciator's signal: at least one per transition out
    // of SAFE, and the contacts of the approach (its capsule surfaces below 0) on top, high
    // priority at once (a step down waits a second, so they cannot chatter).
    let wavs = wavs(&sounds);
    let raised = logged
        .windows(2)
        .filter(|l| l[0].2 == P::Safe && l[1].2 != P::Safe)
        .count();
    assert!(
        wavs.len() >= raised && wavs.len() <= 3 * logged.len(),
        "{wavs:?} for {logged:?}"
    );
    assert!(wavs.iter().any(|w| w.ends_with("MEDIUM.wav")));
    assert!(wavs.iter().any(|w| w.ends_with("HIGH.wav")));

    // The status line went to stdout as plain lines.
    let out = std::fs::read_to_string(run.path("stdout.txt")).unwrap();
    assert!(
        out.lines().any(|l| l.contains("axis") && l.contains("Hz")),
        "{out}"
    );
    assert!(!out.contains('\r'));
}

#[test]
fn a_bad_alert_section_is_refused_with_the_key_named() {
    let run = Run::new("b");
    let config = run.write_config("warn_axis_m = 0.3\nclear_axis_m = 0.25\n");
    let out = Command::new(BIN)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("clear_axis_m") && err.contains("pipeline.toml"),
        "{err}"
    );
}

/// CLEARANCE_RUN_DIR (scripts/demo sets one per run) puts the event log into the run's folder.
#[test]
fn the_run_dir_holds_the_event_log() {
    let mut run = Run::new("rd");
    let configured = run.path("elsewhere/alert-events.jsonl");
    let config = run.write_config(&format!(
        "event_log = \"{}\"\nstatus = \"off\"\n",
        configured.display()
    ));
    let run_dir = run.path("run-1");
    let child = Command::new(BIN)
        .arg("--config")
        .arg(&config)
        .env("CLEARANCE_RUN_DIR", &run_dir)
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .stdout(Stdio::null())
        .stderr(Stdio::from(
            std::fs::File::create(run.path("stderr.txt")).unwrap(),
        ))
        .spawn()
        .unwrap();
    run.child = Some(child);
    let log = run_dir.join("alert-events.jsonl");
    let end = Instant::now() + Duration::from_secs(30);
    while !log.exists() {
        assert!(
            Instant::now() < end,
            "no {}: {}",
            log.display(),
            run.stderr()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(run.terminate().success(), "{}", run.stderr());
    assert!(!configured.exists(), "the configured path was used too");
}

/// The names of the WAV files the sink wrote so far, in order (`0001-MEDIUM.wav`, ...).
fn wavs(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".wav"))
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// The signal names of the WAV files (`MEDIUM`, `HIGH`, `MEDIUM-ESCALATED`).
fn signals(dir: &Path) -> Vec<String> {
    wavs(dir)
        .iter()
        .map(|n| n[5..n.len() - 4].to_owned())
        .collect()
}

/// The annunciator's lines of the event log.
fn log_events(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("event").is_some())
        .collect()
}

impl Peer {
    /// Keep publishing `(axis, neural)` (from seq `*seq` on) until `done` holds (at most 60 s),
    /// so that the stage never goes stale meanwhile; what was given, for the replay.
    fn hold(
        &mut self,
        seq: &mut u64,
        sample: (f64, f64),
        mut done: impl FnMut() -> bool,
    ) -> Vec<OfflineSample> {
        let mut given = Vec::new();
        let end = Instant::now() + Duration::from_secs(60);
        while !done() {
            assert!(Instant::now() < end, "not done within 60 s");
            given.extend(self.script(*seq, &[sample; 5]));
            *seq += 5;
        }
        given
    }
}

/// `clearance-alert --pause SECONDS` as the status-line terminal runs it.
fn pause_command(config: &Path, seconds: u32) -> Child {
    Command::new(BIN)
        .arg("--config")
        .arg(config)
        .arg("--pause")
        .arg(seconds.to_string())
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finished(child: &mut Child) -> bool {
    child.try_wait().unwrap().is_some()
}

fn output(child: Child) -> (bool, String) {
    let o = child.wait_with_output().unwrap();
    (
        o.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    )
}

/// The audio pause and the escalation (issue 25) on the live stage: what sounds is the
/// annunciator's (one WAV per change of signal), the pause silences a WARNING and is logged with
/// its requester, contact sounds at once and ends it, an unanswered WARNING escalates; and the
/// Alerts are the offline policy's all along: pausing changes no decision.
#[test]
fn the_audio_pause_silences_a_warning_and_contact_sounds_at_once() {
    let mut run = Run::new("p");
    let Started {
        config,
        events,
        sounds,
        mut peer,
    } = run.start("audio_pause_s = 60\nescalate_after_s = 1.5\n");
    let mut given = Vec::new();
    let mut seq = 1;
    const SAFE: (f64, f64) = (0.5, 0.5);
    const WARN: (f64, f64) = (0.18, 0.18);
    // Contact: the capsule surfaces (axis - 0.15 here) below 0.
    const CONTACT: (f64, f64) = (0.14, 0.14);

    // SAFE: nothing sounds, and a pause has nothing to pause (logged).
    let mut cli = pause_command(&config, 0);
    given.extend(peer.hold(&mut seq, SAFE, || finished(&mut cli)));
    let (ok, said) = output(cli);
    assert!(ok && said.contains("nothing to pause"), "{said}");
    assert!(wavs(&sounds).is_empty(), "{:?}", wavs(&sounds));

    // WARNING: the medium priority signal.
    given.extend(peer.hold(&mut seq, WARN, || !wavs(&sounds).is_empty()));
    // Paused from the terminal for 30 s: silent, even past the escalation time.
    let mut cli = pause_command(&config, 30);
    given.extend(peer.hold(&mut seq, WARN, || finished(&mut cli)));
    let (ok, said) = output(cli);
    assert!(ok && said.starts_with("AUDIO PAUSED 0:"), "{said}");
    let t = Instant::now();
    given.extend(peer.hold(&mut seq, WARN, || t.elapsed() > Duration::from_millis(2000)));
    assert_eq!(signals(&sounds), ["MEDIUM"], "the pause is silent");

    // Contact: high priority at once, the pause ended.
    given.extend(peer.hold(&mut seq, CONTACT, || wavs(&sounds).len() == 2));
    // Apart again, a WARNING nobody answers: medium, then escalated after 1.5 s.
    given.extend(peer.hold(&mut seq, WARN, || wavs(&sounds).len() == 4));
    assert_eq!(
        signals(&sounds),
        ["MEDIUM", "HIGH", "MEDIUM", "MEDIUM-ESCALATED"]
    );
    peer.wait_for_seq(seq - 1);
    std::thread::sleep(Duration::from_millis(50));
    peer.collect();
    let status = run.terminate();
    assert!(status.success(), "{status:?}: {}", run.stderr());

    // Pausing changed no decision: the live Alerts are the offline policy's.
    let cfg = AlertConfig::from_pipeline_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    let (offline, offline_log) = replay(&cfg, &given);
    let expected: BTreeMap<u64, AlertState> =
        offline.iter().map(|d| (d.seq, wire(d.state))).collect();
    assert_eq!(peer.final_states(), expected, "live and offline differ");
    let logged: Vec<(u64, clearance_alert::AlertState)> = clearance_alert::event_log::read(&events)
        .unwrap()
        .iter()
        .map(|t| (t.seq, t.to))
        .collect();
    let want: Vec<(u64, clearance_alert::AlertState)> =
        offline_log.iter().map(|t| (t.seq, t.to)).collect();
    assert_eq!(logged, want, "the log's states are the policy's");

    // Every pause and its end, and the escalation, in the log.
    let ev = log_events(&events);
    let kinds: Vec<&str> = ev.iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        [
            "pause_ignored",
            "audio_paused",
            "audio_pause_ended",
            "escalated"
        ],
        "{ev:#?}"
    );
    assert!(
        ev[0]["requester"]
            .as_str()
            .unwrap()
            .starts_with("terminal pid "),
        "{ev:#?}"
    );
    assert_eq!(ev[1]["priority"], "medium");
    let paused_ns = ev[1]["until_ns"].as_u64().unwrap() - ev[1]["t_ns"].as_u64().unwrap();
    assert_eq!(paused_ns, 30_000_000_000);
    assert_eq!(ev[2]["why"], "contact");
}

/// The start-up FAULT (no data yet) is shown, not sounded, while the arms connect; a cart still
/// blind when `startup_grace_s` has passed sounds its high priority alarm (issue 25).
#[test]
fn a_cart_blind_since_start_up_sounds_after_the_grace() {
    let mut run = Run::new("g");
    let t0 = Instant::now();
    let Started {
        config: _,
        events: _,
        sounds,
        mut peer,
    } = run.start("startup_grace_s = 1.5\n");
    // No data at all: FAULT from the first Alert on, and high priority.
    let a = peer.wait_for(Duration::from_secs(5), |a| a.t_acquired_ns == 0);
    assert_eq!(a.state(), AlertState::Fault);
    assert_eq!(a.priority(), clearance_messages::alert::priority::HIGH);
    let end = Instant::now() + Duration::from_secs(20);
    while wavs(&sounds).is_empty() {
        assert!(
            Instant::now() < end,
            "the blind cart never sounded: {}",
            run.stderr()
        );
        peer.collect();
        std::thread::sleep(Duration::from_millis(20));
    }
    // Never before the grace ran out (a lower bound: no load can make it sound early).
    assert!(
        t0.elapsed() >= Duration::from_millis(1500),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(signals(&sounds), ["HIGH"]);
    assert!(
        run.stderr().contains("no fresh decision since start-up"),
        "{}",
        run.stderr()
    );
    assert!(run.terminate().success());
}
