//! The verdict on each injection and on the run, from the observer's timeline alone.
//!
//! Every check says whether it depends on timing (`timing: true`: a detection budget, a FAULT a
//! stall of the whole machine could cause): a loaded machine may fail those, never the others.

use clearance_messages::alert::reason;
use clearance_messages::arm_state::source_error;
use clearance_messages::health::fault as hfault;
use clearance_messages::{AlertState, StageStatus};
use serde::Serialize;

use crate::inject::Injected;
use crate::observe::{AlertRecord, Timeline};
use crate::plan::{Action, Expect};
use crate::stalls::{FaultEntry, Stall};

/// What the verdicts need besides the timeline: the machine's own stalls (the SCHED_FIFO 99
/// probe of the latency harness) and the FAULT entries of the alert's event log with the stall
/// inside each one's blind window, so that a late detection or a FAULT where none is due is
/// told apart when the machine itself did not run (the harness's classification, reused).
pub struct Machine<'a> {
    pub stalls: &'a [Stall],
    pub faults: &'a [FaultEntry],
    pub staleness_limit_ns: u64,
}

impl Machine<'_> {
    /// The longest machine stall (ms) between `from_ns` and `to_ns`.
    pub fn stall_ms(&self, from_ns: u64, to_ns: u64) -> Option<f64> {
        self.stalls
            .iter()
            .filter(|s| s.woke_ns >= from_ns && s.due_ns <= to_ns)
            .map(|s| s.late_ns() as f64 / 1e6)
            .reduce(f64::max)
    }

    /// The event log's FAULT entries between `from_ns` and `to_ns`: (all, explained by a
    /// machine stall).
    pub fn faults_in(&self, from_ns: u64, to_ns: u64) -> (usize, usize) {
        let inside: Vec<&FaultEntry> = self
            .faults
            .iter()
            .filter(|f| (from_ns..=to_ns).contains(&f.t_ns))
            .collect();
        let explained = inside
            .iter()
            .filter(|f| f.explained_by_machine(self.staleness_limit_ns))
            .count();
        (inside.len(), explained)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub name: &'static str,
    pub pass: bool,
    /// Depends on timing (may fail on a loaded machine without a fault of the pipeline).
    pub timing: bool,
    pub detail: String,
}

fn check(name: &'static str, pass: bool, timing: bool, detail: impl Into<String>) -> Check {
    Check {
        name,
        pass,
        timing,
        detail: detail.into(),
    }
}

/// The verdict on one injection.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    pub name: String,
    pub expect: Expect,
    /// Seconds from the start of the soak.
    pub at_s: f64,
    pub duration_ms: u64,
    pub budget_ms: f64,
    pub budget_basis: &'static str,
    /// FAULT seen (for the alert stage itself: Health reporting it down).
    pub detected: bool,
    /// From the injection to the first FAULT Alert (alert stage: to Health reporting it down).
    pub detection_latency_ms: Option<f64>,
    /// The reasons of that first FAULT.
    pub fault_reasons: Vec<&'static str>,
    /// How long the fault lasted (a killed stage: until Health showed it up again).
    pub fault_lasted_ms: f64,
    /// SAFE Alerts published while the fault lasted (must be 0).
    pub safe_while_fault: u64,
    /// From the end of the fault to the first SAFE Alert.
    pub time_to_safe_ms: Option<f64>,
    /// The samples the pipeline lost inside this injection's window (allowed).
    pub lost_in_window: u64,
    /// The longest machine stall between the injection and the detection (ms; the probe).
    pub machine_stall_ms: Option<f64>,
    /// Over the budget, but by no more than the machine stalled meanwhile: the machine's
    /// lateness, not the pipeline's (the budget check passes, and says so).
    pub late_by_machine: bool,
    /// Simulator faults: the control commands as sent (ms after the injection: negative for
    /// commands before the one the injection is timed from) and their answer times.
    pub commands: Vec<(String, f64, f64)>,
    pub error: Option<String>,
    pub checks: Vec<Check>,
    pub pass: bool,
}

/// One run of consecutive lost samples seen on Alert.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Gap {
    pub lost: u64,
    /// Acquisition times of the samples before and after the gap.
    pub from_ns: u64,
    pub to_ns: u64,
    /// The alert stage itself saw the gap: the decision after it carries the `samples_lost`
    /// reason (the alert's own seq check). Without it, the alert decided every sample and the
    /// soak's own subscriber missed some: the observer's loss, not the pipeline's.
    pub pipeline: bool,
}

/// Forward gaps in the seqs of the sample decisions on Alert. A seq that steps back is a
/// restarted source (a new stream), a repeated seq a neural re-decision: neither is a loss.
/// Each gap is the pipeline's when the alert stage saw it too ([`Gap::pipeline`]).
pub fn gaps(alerts: &[AlertRecord]) -> (Vec<Gap>, u64) {
    let mut out = Vec::new();
    let mut last: Option<(u64, u64)> = None;
    let mut decided = 0;
    for a in alerts.iter().filter(|a| a.t_acquired_ns != 0) {
        match last {
            Some((seq, t)) if a.seq > seq + 1 => out.push(Gap {
                lost: a.seq - seq - 1,
                from_ns: t,
                to_ns: a.t_acquired_ns,
                pipeline: a.reason & reason::SAMPLES_LOST != 0,
            }),
            Some((seq, _)) if a.seq == seq => continue,
            _ => {}
        }
        decided += 1;
        last = Some((a.seq, a.t_acquired_ns));
    }
    (out, decided)
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// The window of an injection: from the injection to SAFE again (or the fault's end plus 2 s
/// when SAFE never came), widened by `pad_ns` both ways.
pub fn window(inj: &Injected, tl: &Timeline, pad_ns: u64) -> (u64, u64) {
    let safe = first_safe_after(tl, inj.t_end_ns).map(|a| a.t_ns);
    let end = safe
        .unwrap_or(inj.t_end_ns + 2_000_000_000)
        .max(inj.t_end_ns);
    // A full disk starts before its probe: the window starts when the disk was filled; a
    // simulator fault of several commands with its first.
    let start = inj
        .disk
        .as_ref()
        .map_or(inj.t_inject_ns, |d| d.t_filled_ns.min(inj.t_inject_ns));
    let start = inj
        .commands
        .first()
        .map_or(start, |c| c.t_sent_ns.min(start));
    (start.saturating_sub(pad_ns), end + pad_ns)
}

fn first_safe_after(tl: &Timeline, t_ns: u64) -> Option<&AlertRecord> {
    tl.alerts_since(t_ns + 1)
        .iter()
        .find(|a| a.state == AlertState::Safe)
}

/// The first moment after `t0` at which Health shows `stage` down.
fn health_down_after(tl: &Timeline, stage: &str, t0: u64) -> Option<u64> {
    let down = hfault::CRASHED | hfault::RESTARTING | hfault::DEAD;
    tl.health_since(t0).iter().find_map(|h| {
        h.stage(stage)
            .filter(|s| s.faults & down != 0 || s.status != Some(StageStatus::Alive))
            .map(|_| h.t_ns)
    })
}

/// Health faults that make a safety stage count as down for the alert (docs/alert.md).
const SAFETY_DOWN: u32 = hfault::CRASHED
    | hfault::RESTARTING
    | hfault::DEAD
    | hfault::OUTPUT_SILENT
    | hfault::INPUT_CLOSED
    | hfault::START_FAILED;

/// The arm whose login a fault refuses.
fn refused_login(f: &crate::plan::Fault) -> Option<source_error::Device> {
    match &f.action {
        Action::Control { sim, command } if command.starts_with("refuse-login") => {
            Some(match sim.as_str() {
                "sim-arm1" => source_error::Device::Arm1,
                _ => source_error::Device::Arm2,
            })
        }
        _ => None,
    }
}

/// The stage a kill or a freeze acts on ("" for the others).
fn target(f: &crate::plan::Fault) -> &str {
    match &f.action {
        Action::Kill { stage } | Action::Freeze { stage } => stage,
        _ => "",
    }
}

pub fn judge(
    inj: &Injected,
    tl: &Timeline,
    gaps: &[Gap],
    t_start_ns: u64,
    machine: &Machine,
) -> Verdict {
    let f = &inj.fault;
    let (t0, t_end) = (inj.t_inject_ns, inj.t_end_ns);
    let (w0, w1) = window(inj, tl, 10_000_000);
    let lost_in_window = gaps
        .iter()
        .filter(|g| g.from_ns < w1 && g.to_ns > w0)
        .map(|g| g.lost)
        .sum();
    let mut checks = vec![check(
        "injected",
        inj.error.is_none(),
        false,
        inj.error.clone().unwrap_or_else(|| "as planned".into()),
    )];
    let mut v = Verdict {
        name: f.name.clone(),
        expect: f.expect,
        at_s: ms(t0.saturating_sub(t_start_ns)) / 1e3,
        duration_ms: f.duration_ms,
        budget_ms: f.budget_ms,
        budget_basis: f.budget_basis,
        detected: false,
        detection_latency_ms: None,
        fault_reasons: Vec::new(),
        fault_lasted_ms: ms(t_end.saturating_sub(t0)),
        safe_while_fault: 0,
        time_to_safe_ms: None,
        lost_in_window,
        machine_stall_ms: None,
        late_by_machine: false,
        commands: inj
            .commands
            .iter()
            .map(|c| {
                let rel = |t: u64| (t as f64 - t0 as f64) / 1e6;
                (c.command.clone(), rel(c.t_sent_ns), rel(c.t_answered_ns))
            })
            .collect(),
        error: inj.error.clone(),
        checks: Vec::new(),
        pass: false,
    };
    // The search for the detection ends 2 s after the fault did.
    let horizon = t_end + 2_000_000_000;
    let in_window = |a: &&AlertRecord| a.t_ns <= t_end + 1_000_000_000;
    match f.expect {
        Expect::Fault => {
            let alert_killed = matches!(&f.action, Action::Kill { stage } if stage == "alert");
            let detected_at = if alert_killed {
                v.fault_reasons = vec!["stage_down"];
                health_down_after(tl, "alert", t0).filter(|t| *t <= horizon)
            } else {
                tl.alerts_since(t0)
                    .iter()
                    .take_while(|a| a.t_ns <= horizon)
                    .find(|a| a.state == AlertState::Fault)
                    .map(|a| {
                        v.fault_reasons = reason::names(a.reason);
                        a.t_ns
                    })
            };
            v.detected = detected_at.is_some();
            v.detection_latency_ms = detected_at.map(|t| ms(t.saturating_sub(t0)));
            checks.push(check(
                "FAULT detected",
                v.detected,
                false,
                match v.detection_latency_ms {
                    Some(l) => format!("after {l:.2} ms ({})", v.fault_reasons.join(", ")),
                    None => "no FAULT within 2 s of the fault's end".into(),
                },
            ));
            v.machine_stall_ms = detected_at.and_then(|t| machine.stall_ms(t0, t));
            let over_ms = v
                .detection_latency_ms
                .map_or(f64::INFINITY, |l| l - f.budget_ms);
            v.late_by_machine = over_ms > 0.0 && v.machine_stall_ms.is_some_and(|s| s >= over_ms);
            checks.push(check(
                "FAULT within the budget",
                over_ms <= 0.0 || v.late_by_machine,
                true,
                if v.late_by_machine {
                    format!(
                        "{over_ms:.2} ms over the budget of {:.1} ms, while the machine itself stalled for {:.2} ms (the probe): the machine's lateness",
                        f.budget_ms,
                        v.machine_stall_ms.unwrap_or(0.0)
                    )
                } else {
                    format!("budget {:.1} ms: {}", f.budget_ms, f.budget_basis)
                },
            ));
            // SAFE from the moment the FAULT was due until the fault ended is a SAFE while blind.
            let from = detected_at.unwrap_or(t0 + (f.budget_ms * 1e6) as u64);
            v.safe_while_fault = tl
                .alerts_since(from)
                .iter()
                .take_while(|a| a.t_ns <= t_end)
                .filter(|a| a.state == AlertState::Safe)
                .count() as u64;
            checks.push(check(
                "no SAFE while the fault lasts",
                v.safe_while_fault == 0,
                false,
                format!("{} SAFE Alerts", v.safe_while_fault),
            ));
            let safe = first_safe_after(tl, t_end);
            v.time_to_safe_ms = safe.map(|a| ms(a.t_ns - t_end));
            checks.push(check(
                "SAFE again after the fault",
                safe.is_some(),
                false,
                v.time_to_safe_ms
                    .map_or("never".into(), |t| format!("{t:.0} ms after its end")),
            ));
            checks.push(check(
                "SAFE only on fresh valid data",
                safe.is_some_and(|a| a.t_acquired_ns > t_end),
                false,
                safe.map_or("no SAFE".into(), |a| {
                    format!(
                        "first SAFE decided on a sample acquired {:.1} ms after the fault's end",
                        (a.t_acquired_ns as f64 - t_end as f64) / 1e6
                    )
                }),
            ));
            if let Some(device) = refused_login(f) {
                // A permanent error is a state of its own, said in Health (and by it on the
                // status line), not only a FAULT (docs/hardware.md).
                let bit = source_error::bit(device, source_error::Kind::AuthRefused);
                let shown = tl
                    .health_since(t0)
                    .iter()
                    .take_while(|h| h.t_ns <= t_end + 1_000_000_000)
                    .find(|h| h.stages.iter().any(|s| s.source_errors & bit != 0));
                checks.push(check(
                    "the refused login in Health",
                    shown.is_some(),
                    false,
                    match shown {
                        Some(h) => format!(
                            "{} said {:.0} ms after the injection",
                            source_error::describe(bit).unwrap_or_default(),
                            ms(h.t_ns.saturating_sub(t0))
                        ),
                        None => "never said while the login was refused".into(),
                    },
                ));
            }
            if let Some(d) = &inj.disk {
                let early = tl
                    .alerts_since(d.t_filled_ns)
                    .iter()
                    .take_while(|a| a.t_ns < d.t_first_freeze_ns.max(d.t_filled_ns))
                    .filter(|a| a.state == AlertState::Fault)
                    .count();
                checks.push(check(
                    "no FAULT from the full disk alone",
                    early == 0,
                    true,
                    format!("{early} FAULT Alerts between filling the disk and the freeze"),
                ));
            }
            if matches!(f.action, Action::DiskFull) {
                checks.push(check(
                    "a transition met the full disk",
                    inj.log_write_failed,
                    false,
                    format!(
                        "{} fk freezes until a transition no longer reached the event log",
                        inj.disk_probes
                    ),
                ));
                checks.push(check(
                    "the alert stage survives a full disk",
                    inj.pid_before != 0 && inj.pid_before == inj.pid_after,
                    false,
                    format!("pid {} before, {} after", inj.pid_before, inj.pid_after),
                ));
            }
        }
        Expect::ObserverRestart | Expect::NeuralNotice => {
            let window_alerts = || tl.alerts_since(t0).iter().take_while(in_window);
            let faults = window_alerts()
                .filter(|a| a.state == AlertState::Fault)
                .count();
            let down = window_alerts()
                .filter(|a| a.state == AlertState::Fault && a.reason & reason::STAGE_DOWN != 0)
                .count();
            // A stage of the safety path Health reported down meanwhile (output silent in a
            // stall of the machine, say) explains a stage_down; blaming the observer or the
            // frozen neural stage would not.
            let w_end = t_end + 1_000_000_000;
            let blamed: Vec<String> = {
                let mut v: Vec<String> = tl
                    .health_since(t0)
                    .iter()
                    .take_while(|h| h.t_ns <= w_end)
                    .flat_map(|h| h.stages.iter())
                    .filter(|s| !s.observer && s.faults & SAFETY_DOWN != 0)
                    .filter(|s| !(f.expect == Expect::NeuralNotice && s.name == target(f)))
                    .map(|s| s.name.clone())
                    .collect();
                v.sort();
                v.dedup();
                v
            };
            checks.push(check(
                "no FAULT for the stage",
                down == 0 || !blamed.is_empty(),
                false,
                if down == 0 {
                    "no stage_down".to_string()
                } else if blamed.is_empty() {
                    format!("{down} FAULT Alerts with stage_down, no safety stage down in Health")
                } else {
                    format!(
                        "{down} FAULT Alerts with stage_down, from {} down in Health meanwhile",
                        blamed.join(", ")
                    )
                },
            ));
            checks.push(no_fault_at_all(faults, machine, t0, t_end));
            if f.expect == Expect::ObserverRestart {
                checks.push(check(
                    "restarted",
                    inj.pid_after != 0 && inj.pid_after != inj.pid_before,
                    false,
                    format!("pid {} -> {}", inj.pid_before, inj.pid_after),
                ));
            } else {
                let notice = window_alerts().any(|a| a.reason & reason::NEURAL_MISSING != 0);
                checks.push(check(
                    "neural_missing notice",
                    notice,
                    false,
                    if notice { "shown" } else { "never shown" },
                ));
            }
        }
        Expect::LateData { min_age_ms } => {
            // Every decision on a sample taken once the late replies are the newest data (20 ms
            // in) until the delay ends is at least the reply delay old: dated by the data's
            // request, not by its arrival. Any load only makes it older.
            let (from, to) = (t0 + 20_000_000, t_end.saturating_sub(5_000_000));
            let decided: Vec<&AlertRecord> = tl
                .alerts_since(from)
                .iter()
                .take_while(|a| a.t_ns <= to)
                .filter(|a| a.t_acquired_ns != 0)
                .collect();
            let min_ns = min_age_ms * 1_000_000;
            let younger = decided
                .iter()
                .filter(|a| a.t_ns.saturating_sub(a.t_acquired_ns) < min_ns)
                .count();
            let ages: Vec<f64> = decided
                .iter()
                .map(|a| ms(a.t_ns.saturating_sub(a.t_acquired_ns)))
                .collect();
            let notices = decided
                .iter()
                .filter(|a| a.reason & reason::BUDGET_MISSED != 0)
                .count();
            checks.push(check(
                "decisions dated by their data",
                !decided.is_empty() && younger == 0,
                false,
                format!(
                    "{} decisions while the replies were {min_age_ms} ms late, {younger} younger than that; age {:.2}..{:.2} ms; {notices} with the missed_budget notice",
                    decided.len(),
                    ages.iter().copied().reduce(f64::min).unwrap_or(f64::NAN),
                    ages.iter().copied().reduce(f64::max).unwrap_or(f64::NAN),
                ),
            ));
            let faults = tl
                .alerts_since(t0)
                .iter()
                .take_while(in_window)
                .filter(|a| a.state == AlertState::Fault)
                .count();
            checks.push(no_fault_at_all(faults, machine, t0, t_end));
        }
    }
    v.pass = checks.iter().all(|c| c.pass);
    v.checks = checks;
    v
}

/// "No FAULT at all" in an injection's window (to 1 s after its end), passed also when every
/// FAULT the alert entered there is blindness during a stall of the machine itself.
fn no_fault_at_all(fault_alerts: usize, machine: &Machine, t0: u64, t_end: u64) -> Check {
    let (entered, explained) = machine.faults_in(t0, t_end + 1_000_000_000);
    let by_machine = fault_alerts > 0 && entered > 0 && explained == entered;
    check(
        "no FAULT at all",
        fault_alerts == 0 || by_machine,
        true,
        if by_machine {
            format!(
                "{fault_alerts} FAULT Alerts in the window, every FAULT entered ({entered}) blindness while the machine itself stalled"
            )
        } else {
            format!(
                "{fault_alerts} FAULT Alerts in the window; FAULT entered {entered}, {explained} of them in a machine stall"
            )
        },
    )
}

/// A FAULT entered outside every injection's window, after the start-up and before the stop.
#[derive(Debug, Clone, Serialize)]
pub struct FalseFault {
    pub at_s: f64,
    pub reasons: Vec<String>,
    /// The longest machine stall inside its blind window (ms; the probe).
    pub machine_stall_ms: Option<f64>,
    /// Blindness while the machine itself stalled for at least half the staleness limit: the
    /// machine's FAULT, not the pipeline's (the latency harness's rule).
    pub explained_by_machine: bool,
    /// What the observer saw before it: where the blind time went.
    pub lead_in: Option<LeadIn>,
}

/// The observer's view of the decisions before a stale FAULT: did the decisions stop coming
/// (the pipeline or the machine did not run), or did they keep coming on older and older data
/// (the source served old readings)?
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct LeadIn {
    /// From the last sample decision before the FAULT to the FAULT (ms): nothing was decided.
    pub silent_ms: f64,
    /// That last decision's data age at its publication (ms).
    pub last_age_ms: f64,
    /// The oldest data age of the decisions in the 20 ms before that one (ms).
    pub age_before_ms: f64,
    /// Every probe stall in the blind window, summed over the CPUs (ms).
    pub stalls_sum_ms: f64,
}

/// The decisions before a FAULT at `t_ns` whose blind window starts at `t_acquired_ns`.
pub fn lead_in(tl: &Timeline, machine: &Machine, t_ns: u64, t_acquired_ns: u64) -> Option<LeadIn> {
    // The timeline is in publish order: the sample decisions before the FAULT, newest first.
    let mut before = tl.alerts[..tl.alerts.partition_point(|a| a.t_ns < t_ns)]
        .iter()
        .rev()
        .filter(|a| a.t_acquired_ns != 0);
    let last = before.next()?;
    let age_before_ms = std::iter::once(last)
        .chain(before)
        .take_while(|a| a.t_ns + 20_000_000 >= last.t_ns)
        .map(|a| ms(a.t_ns.saturating_sub(a.t_acquired_ns)))
        .fold(0.0, f64::max);
    let stalls_sum_ms = machine
        .stalls
        .iter()
        .filter(|s| s.woke_ns >= t_acquired_ns && s.due_ns <= t_ns)
        .map(|s| s.late_ns() as f64 / 1e6)
        .sum();
    Some(LeadIn {
        silent_ms: ms(t_ns.saturating_sub(last.t_ns)),
        last_age_ms: ms(last.t_ns.saturating_sub(last.t_acquired_ns)),
        age_before_ms,
        stalls_sum_ms,
    })
}

/// The data age of the sample decisions outside every window, at their publication (ms).
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct AgeFigures {
    pub decisions: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub p999_ms: f64,
    pub max_ms: f64,
}

/// [`AgeFigures`] of the decisions published between `from_ns` and `to_ns` outside `windows`.
pub fn data_age_outside(
    tl: &Timeline,
    windows: &[(u64, u64)],
    from_ns: u64,
    to_ns: u64,
) -> AgeFigures {
    let mut ages: Vec<u64> = tl
        .alerts
        .iter()
        .filter(|a| a.t_acquired_ns != 0 && (from_ns..=to_ns).contains(&a.t_ns))
        .filter(|a| !windows.iter().any(|(w0, w1)| (*w0..=*w1).contains(&a.t_ns)))
        .map(|a| a.t_ns.saturating_sub(a.t_acquired_ns))
        .collect();
    if ages.is_empty() {
        return AgeFigures::default();
    }
    ages.sort_unstable();
    let at = |q: f64| ms(ages[((ages.len() - 1) as f64 * q).round() as usize]);
    AgeFigures {
        decisions: ages.len() as u64,
        p50_ms: at(0.5),
        p99_ms: at(0.99),
        p999_ms: at(0.999),
        max_ms: at(1.0),
    }
}

/// The FAULT entries of the alert's event log (with their stalls, [`crate::stalls`]) outside
/// every window, between `from_ns` and `to_ns`.
pub fn false_faults(
    tl: &Timeline,
    machine: &Machine,
    windows: &[(u64, u64)],
    from_ns: u64,
    to_ns: u64,
    t_start_ns: u64,
) -> Vec<FalseFault> {
    machine
        .faults
        .iter()
        .filter(|f| (from_ns..=to_ns).contains(&f.t_ns))
        .filter(|f| !windows.iter().any(|(w0, w1)| (*w0..=*w1).contains(&f.t_ns)))
        .map(|f| FalseFault {
            at_s: ms(f.t_ns.saturating_sub(t_start_ns)) / 1e3,
            reasons: f.reasons.clone(),
            machine_stall_ms: f.machine_stall_us.map(|us| us / 1e3),
            explained_by_machine: f.explained_by_machine(machine.staleness_limit_ns),
            lead_in: lead_in(tl, machine, f.t_ns, f.t_acquired_ns),
        })
        .collect()
}

/// SAFE decided on data older than the staleness limit: SAFE sample decisions whose age at
/// publication exceeds the limit by more than `slack_ns` (the stamp is taken just after the
/// decision), less those during which the machine itself stalled for the excess. Returns
/// (unexplained, explained, oldest SAFE age in ms).
pub fn safe_on_stale_data(tl: &Timeline, machine: &Machine, slack_ns: u64) -> (u64, u64, f64) {
    let mut out = (0, 0, 0.0f64);
    for a in tl
        .alerts
        .iter()
        .filter(|a| a.state == AlertState::Safe && a.t_acquired_ns != 0)
    {
        let age = a.t_ns.saturating_sub(a.t_acquired_ns);
        out.2 = out.2.max(ms(age));
        let over = age.saturating_sub(machine.staleness_limit_ns);
        if over <= slack_ns {
            continue;
        }
        if machine
            .stall_ms(a.t_acquired_ns, a.t_ns)
            .is_some_and(|s| s * 1e6 >= over as f64)
        {
            out.1 += 1;
        } else {
            out.0 += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(t_ms: u64, seq: u64, acq_ms: u64, state: AlertState) -> AlertRecord {
        AlertRecord {
            t_ns: t_ms * 1_000_000,
            seq,
            t_acquired_ns: acq_ms * 1_000_000,
            state,
            reason: 0,
        }
    }

    #[test]
    fn gaps_count_forward_jumps_only() {
        use AlertState::*;
        let alerts = [
            a(1, 1, 1, Safe),
            a(2, 2, 2, Safe),
            a(2, 2, 2, Safe),  // neural re-decision
            a(3, 0, 0, Fault), // deadline decision
            a(6, 5, 5, Fault), // 3 and 4 lost
            a(9, 1, 9, Fault), // the source restarted
            a(10, 2, 10, Safe),
        ];
        let (g, decided) = gaps(&alerts);
        assert_eq!(decided, 5);
        assert_eq!(g.len(), 1);
        assert_eq!(
            (g[0].lost, g[0].from_ns, g[0].to_ns),
            (2, 2_000_000, 5_000_000)
        );
        assert!(
            !g[0].pipeline,
            "the alert did not see it: the observer's loss"
        );
    }

    #[test]
    fn a_gap_the_alert_saw_is_the_pipelines_one_it_did_not_the_observers() {
        use AlertState::*;
        let mut seen = a(6, 6, 6, Fault);
        seen.reason = reason::SAMPLES_LOST;
        let alerts = [
            a(1, 1, 1, Safe),
            a(2, 2, 2, Safe),
            seen,              // 3..=5 lost before the alert stage
            a(7, 7, 7, Fault), // consecutive
            a(9, 9, 9, Fault), // 8 decided by the alert, missed by the observer
        ];
        let (g, _) = gaps(&alerts);
        assert_eq!(g.len(), 2);
        assert!(g[0].pipeline && g[0].lost == 3);
        assert!(!g[1].pipeline && g[1].lost == 1);
    }

    fn entry(t_ms: u64, acq_ms: u64, reason: &str, stall_us: Option<f64>) -> FaultEntry {
        FaultEntry {
            t_ns: t_ms * 1_000_000,
            t_acquired_ns: acq_ms * 1_000_000,
            reasons: vec![reason.into()],
            machine_stall_us: stall_us,
        }
    }

    #[test]
    fn false_faults_are_entries_outside_the_windows_told_apart_by_the_machines_stalls() {
        let faults = [
            entry(1, 0, "stale_input", None),            // before the start
            entry(3, 2, "stale_input", None),            // inside the window 3..4
            entry(50, 38, "stale_input", Some(9000.0)),  // the machine stalled 9 ms: its FAULT
            entry(80, 68, "stale_input", Some(2000.0)),  // 2 ms cannot blind for 12 ms
            entry(90, 90, "invalid_data", Some(9000.0)), // not blindness: the pipeline's
        ];
        let m = Machine {
            stalls: &[],
            faults: &faults,
            staleness_limit_ns: 10_000_000,
        };
        let tl = Timeline {
            alerts: Vec::new(),
            health: Vec::new(),
            full_drains_at: Vec::new(),
        };
        let f = false_faults(
            &tl,
            &m,
            &[(3_000_000, 4_000_000)],
            1_500_000,
            100_000_000,
            0,
        );
        assert_eq!(f.len(), 3);
        assert!((f[0].at_s - 0.050).abs() < 1e-9);
        let explained: Vec<bool> = f.iter().map(|f| f.explained_by_machine).collect();
        assert_eq!(explained, [true, false, false]);
    }

    #[test]
    fn safe_on_data_older_than_the_limit_is_found_unless_the_machine_stalled() {
        use AlertState::*;
        let tl = Timeline {
            alerts: vec![
                a(10, 1, 9, Safe),   // 1 ms old
                a(30, 2, 19, Safe),  // 11 ms: within the 1 ms slack
                a(50, 3, 35, Safe),  // 15 ms: SAFE on stale data
                a(90, 4, 70, Safe),  // 20 ms, while the machine stalled 12 ms
                a(95, 5, 60, Fault), // a FAULT on old data is right
            ],
            health: Vec::new(),
            full_drains_at: Vec::new(),
        };
        let stalls = [Stall {
            cpu: 0,
            due_ns: 72_000_000,
            woke_ns: 84_000_000,
        }];
        let m = Machine {
            stalls: &stalls,
            faults: &[],
            staleness_limit_ns: 10_000_000,
        };
        let (unexplained, explained, oldest) = safe_on_stale_data(&tl, &m, 1_000_000);
        assert_eq!((unexplained, explained), (1, 1));
        assert!((oldest - 20.0).abs() < 1e-9);
    }

    #[test]
    fn a_false_faults_lead_in_says_how_old_the_data_was_and_how_long_nothing_came() {
        use AlertState::*;
        let tl = Timeline {
            alerts: vec![
                a(10, 1, 9, Safe),
                a(20, 2, 17, Safe), // 3 ms old
                a(25, 3, 24, Safe), // the last sample decision: 1 ms old
                a(28, 0, 0, Safe),  // a decision on a deadline: not a sample's
                a(34, 4, 24, Fault),
            ],
            health: Vec::new(),
            full_drains_at: Vec::new(),
        };
        let stalls = [
            Stall {
                cpu: 0,
                due_ns: 26_000_000,
                woke_ns: 29_000_000,
            },
            Stall {
                cpu: 1,
                due_ns: 30_000_000,
                woke_ns: 32_000_000,
            },
        ];
        let m = Machine {
            stalls: &stalls,
            faults: &[],
            staleness_limit_ns: 10_000_000,
        };
        let l = lead_in(&tl, &m, 34_000_000, 24_000_000).unwrap();
        assert!((l.silent_ms - 9.0).abs() < 1e-9, "{l:?}");
        assert!((l.last_age_ms - 1.0).abs() < 1e-9, "{l:?}");
        assert!((l.age_before_ms - 3.0).abs() < 1e-9, "{l:?}");
        assert!((l.stalls_sum_ms - 5.0).abs() < 1e-9, "{l:?}");
        assert_eq!(lead_in(&tl, &m, 5_000_000, 0), None);
    }
}
