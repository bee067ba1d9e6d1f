//! The fault schedule: what is injected, in which order, how long each fault lasts, what the
//! pipeline must do about it and within which detection budget (docs/soak.md).

use serde::Serialize;

/// How a fault is put into the running pipeline.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "how", rename_all = "kebab-case")]
pub enum Action {
    /// `kill -9` of a stage (the supervisor restarts it).
    Kill { stage: String },
    /// SIGSTOP, then SIGCONT after the fault's duration: the stage is frozen, not dead.
    Freeze { stage: String },
    /// A line on a simulator's `--control` socket; the simulator ends the fault after the
    /// duration by itself. Several `;`-separated commands are sent one after another; the
    /// injection is timed from the last one, the one the pipeline can see (a refused login
    /// shows only at the next login, which the `drop-link` after it forces), its duration from
    /// the first.
    Control { sim: String, command: String },
    /// The filesystem under the event log full (a small tmpfs filled up); while it is full a
    /// frozen fk stage makes the alert log transitions it cannot write.
    DiskFull,
}

/// What the pipeline must do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// FAULT within the budget, no SAFE while the fault lasts, SAFE again once fresh valid data
    /// flows after it.
    Fault,
    /// An observer (view, recorder) killed: no FAULT, the stage restarted.
    ObserverRestart,
    /// The neural stage frozen: no FAULT (the analytical path decides), the `neural_missing`
    /// notice while it lasts.
    NeuralNotice,
    /// An arm answering late, but within the staleness limit: no FAULT (a late reading is a
    /// counted notice while the decision stays within the limit), and every decision dated by
    /// its data (at least `min_age_ms` old: the reply's delay), never by its arrival.
    LateData { min_age_ms: u64 },
}

/// One injection of the schedule.
#[derive(Debug, Clone, Serialize)]
pub struct Fault {
    /// Short name, e.g. "kill-fk", "tracker-silence".
    pub name: String,
    pub action: Action,
    pub expect: Expect,
    /// How long the fault lasts (0 for a kill: it lasts until the stage is up again).
    pub duration_ms: u64,
    /// The detection budget: from the injection to the first FAULT Alert.
    pub budget_ms: f64,
    /// Why the budget is what it is (docs/soak.md gives the derivation).
    pub budget_basis: &'static str,
}

/// The reply delay of `arm-late-replies`: below the cart's 3 ms request timeout, so every
/// reply is taken, and far below the staleness limit.
pub const LATE_REPLY_MS: u64 = 2;

/// The limits the budgets follow from, read from the pipeline file.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Limits {
    /// `[alert] staleness_limit_ms`.
    pub staleness_limit_ms: f64,
    /// The age limit of an arm reading, the staleness limit (kortex backend only).
    pub arm_max_age_ms: f64,
    /// `[kortex.tracker] max_age_ms` (kortex backend only).
    pub tracker_max_age_ms: f64,
    /// `[kortex.tracker] poll_hz` (kortex backend only).
    pub tracker_poll_hz: f64,
}

impl Limits {
    /// Blindness is a FAULT within 1.2 x the staleness limit of the last fresh sample (the alert
    /// stage checks every fifth of it, docs/alert.md rule 5).
    pub fn blind_ms(&self) -> f64 {
        1.2 * self.staleness_limit_ms
    }
}

/// What can be injected in this run.
#[derive(Debug, Clone, Copy)]
pub struct Capabilities {
    pub kortex: bool,
    /// The simulators take `--control` (sim-gen3 and sim-ndi).
    pub sim_control: bool,
    /// A tmpfs can be mounted under the event log.
    pub disk_full: bool,
}

/// A fault that cannot be injected here, and why (reported as skipped, never as passed).
#[derive(Debug, Clone, Serialize)]
pub struct Skipped {
    pub name: String,
    pub why: String,
}

/// Every fault once, in schedule order, for the stages `stages` (enabled ones) of the run.
pub fn faults(
    stages: &[String],
    limits: &Limits,
    caps: Capabilities,
    disk_skip_reason: &str,
    control_skip_reason: &str,
) -> (Vec<Fault>, Vec<Skipped>) {
    let blind = limits.blind_ms();
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    let has = |s: &str| stages.iter().any(|x| x == s);
    let blind_basis = "1.2 x staleness_limit_ms (blind: no fresh decision; checked every fifth)";
    for stage in ["acquire", "fk", "distance", "infer", "alert"] {
        if !has(stage) {
            continue;
        }
        out.push(Fault {
            name: format!("kill-{stage}"),
            action: Action::Kill {
                stage: stage.into(),
            },
            expect: Expect::Fault,
            duration_ms: 0,
            budget_ms: blind,
            budget_basis: if stage == "infer" {
                "1.2 x staleness_limit_ms (a dead stage: Health at once, waitpid)"
            } else if stage == "alert" {
                "1.2 x staleness_limit_ms (Alert silent: Health reports the alert stage down)"
            } else {
                blind_basis
            },
        });
    }
    for stage in ["view", "record"] {
        if has(stage) {
            out.push(Fault {
                name: format!("kill-{stage}"),
                action: Action::Kill {
                    stage: stage.into(),
                },
                expect: Expect::ObserverRestart,
                duration_ms: 0,
                budget_ms: 0.0,
                budget_basis: "observer: never a FAULT",
            });
        }
    }
    out.push(Fault {
        name: "freeze-fk".into(),
        action: Action::Freeze { stage: "fk".into() },
        expect: Expect::Fault,
        duration_ms: 500,
        budget_ms: blind,
        budget_basis: blind_basis,
    });
    if has("infer") {
        out.push(Fault {
            name: "freeze-infer".into(),
            action: Action::Freeze {
                stage: "infer".into(),
            },
            expect: Expect::NeuralNotice,
            duration_ms: 500,
            budget_ms: 0.0,
            budget_basis: "the second opinion absent: a notice, never a FAULT",
        });
    }
    if caps.kortex {
        // An arm that stops answering (or answers too late, or NaN) leaves the system blind
        // for that arm: the requirement is the blindness budget, counted from the fault (its
        // last reading came before it). The sample is dated by its oldest arm reading, so the
        // alert's staleness limit judges the arm's data directly (docs/soak.md).
        let arm = blind;
        let arm_basis =
            "1.2 x staleness_limit_ms (blind for that arm: its last reading predates the fault)";
        // The base pose is invalid once older than the tracker's max_age_ms; one poll period
        // later at most the stale pose is noticed, then one sample to decide.
        let tracker = limits.tracker_max_age_ms + 1000.0 / limits.tracker_poll_hz.max(1.0) + blind;
        let tracker_basis =
            "tracker max_age_ms + one poll period + 1.2 x staleness_limit_ms (the base pose, not the arms)";
        let controls: [(&str, &str, String, u64, f64, &'static str); 8] = [
            (
                "arm-drop-link",
                "sim-arm1",
                "drop-link 500".into(),
                500,
                arm,
                arm_basis,
            ),
            (
                "arm-delay",
                "sim-arm1",
                "delay 50 1000".into(),
                1000,
                arm,
                arm_basis,
            ),
            // Late replies within the limit (2 ms, below the 3 ms request timeout): the data
            // is 2-5 ms old, a notice, never a FAULT (Expect::LateData, set below).
            (
                "arm-late-replies",
                "sim-arm1",
                format!("delay {LATE_REPLY_MS} 1000"),
                1000,
                0.0,
                "late data within the staleness limit: a notice, never a FAULT",
            ),
            // A refused login only shows at a new session: the link is dropped once while
            // logins are refused.
            (
                "arm-refuse-login",
                "sim-arm2",
                "refuse-login 2000;drop-link 100".into(),
                2000,
                arm,
                arm_basis,
            ),
            ("arm-nan", "sim-arm2", "nan 300".into(), 300, arm, arm_basis),
            (
                "tracker-silence",
                "sim-ndi",
                "silence 1000".into(),
                1000,
                tracker,
                tracker_basis,
            ),
            (
                "tracker-freeze",
                "sim-ndi",
                "freeze 1000".into(),
                1000,
                tracker,
                tracker_basis,
            ),
            (
                "tracker-out-of-volume",
                "sim-ndi",
                "out-of-volume 1000".into(),
                1000,
                tracker,
                tracker_basis,
            ),
        ];
        for (name, sim, command, duration_ms, budget_ms, budget_basis) in controls {
            if caps.sim_control && has(sim) {
                out.push(Fault {
                    name: name.into(),
                    action: Action::Control {
                        sim: sim.into(),
                        command,
                    },
                    expect: if name == "arm-late-replies" {
                        Expect::LateData {
                            min_age_ms: LATE_REPLY_MS,
                        }
                    } else {
                        Expect::Fault
                    },
                    duration_ms,
                    budget_ms,
                    budget_basis,
                });
            } else {
                skipped.push(Skipped {
                    name: name.into(),
                    why: if caps.sim_control {
                        format!("no stage {sim} in the pipeline")
                    } else {
                        control_skip_reason.into()
                    },
                });
            }
        }
    } else {
        for name in [
            "arm-drop-link",
            "arm-late-replies",
            "arm-delay",
            "arm-refuse-login",
            "arm-nan",
            "tracker-silence",
            "tracker-freeze",
            "tracker-out-of-volume",
        ] {
            skipped.push(Skipped {
                name: name.into(),
                why: "mock backend: no arm simulator or tracker (run --backend kortex-sim)".into(),
            });
        }
    }
    if caps.disk_full {
        out.push(Fault {
            name: "disk-full".into(),
            action: Action::DiskFull,
            expect: Expect::Fault,
            duration_ms: 300,
            budget_ms: blind,
            budget_basis: "the fk freeze while the disk is full: 1.2 x staleness_limit_ms",
        });
    } else {
        skipped.push(Skipped {
            name: "disk-full".into(),
            why: disk_skip_reason.into(),
        });
    }
    (out, skipped)
}

/// The schedule: every fault `repeat` times, round after round.
pub fn schedule(faults: &[Fault], repeat: usize) -> Vec<Fault> {
    (0..repeat.max(1))
        .flat_map(|_| faults.iter().cloned())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            staleness_limit_ms: 10.0,
            arm_max_age_ms: 5.0,
            tracker_max_age_ms: 50.0,
            tracker_poll_hz: 60.0,
        }
    }

    fn stages(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn mock_kills_every_enabled_stage_and_skips_the_hardware_faults_with_a_reason() {
        let caps = Capabilities {
            kortex: false,
            sim_control: false,
            disk_full: false,
        };
        let (f, s) = faults(
            &stages(&["acquire", "fk", "distance", "infer", "alert", "view"]),
            &limits(),
            caps,
            "mount refused",
            "",
        );
        let names: Vec<&str> = f.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "kill-acquire",
                "kill-fk",
                "kill-distance",
                "kill-infer",
                "kill-alert",
                "kill-view",
                "freeze-fk",
                "freeze-infer"
            ]
        );
        assert!(s
            .iter()
            .any(|s| s.name == "disk-full" && s.why == "mount refused"));
        assert_eq!(s.len(), 9);
        assert!(f
            .iter()
            .all(|f| f.expect != Expect::Fault || f.budget_ms == 12.0));
    }

    #[test]
    fn kortex_budgets_follow_the_source_limits() {
        let caps = Capabilities {
            kortex: true,
            sim_control: true,
            disk_full: true,
        };
        let (f, s) = faults(
            &stages(&[
                "acquire", "fk", "distance", "alert", "sim-arm1", "sim-arm2", "sim-ndi",
            ]),
            &limits(),
            caps,
            "",
            "",
        );
        assert!(s.is_empty(), "{s:?}");
        let late = f.iter().find(|f| f.name == "arm-late-replies").unwrap();
        assert_eq!(late.expect, Expect::LateData { min_age_ms: 2 });
        let budget = |n: &str| f.iter().find(|f| f.name == n).unwrap().budget_ms;
        assert_eq!(budget("arm-nan"), 12.0);
        assert!((budget("tracker-freeze") - (50.0 + 1000.0 / 60.0 + 12.0)).abs() < 1e-9);
        assert_eq!(budget("disk-full"), 12.0);
        assert_eq!(schedule(&f, 2).len(), 2 * f.len());
    }
}
