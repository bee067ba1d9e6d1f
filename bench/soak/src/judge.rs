//! The verdict on each injection and on the run, from the observer's timeline alone.
//!
//! Every check says whether it depends on timing (`timing: true`: a detection budget, a FAULT a
//! stall of the whole machine could cause): a loaded machine may fail those, never the others.

use clearance_messages::alert::reason;
use clearance_messages::health::fault as hfault;
use clearance_messages::{AlertState, StageStatus};
use serde::Serialize;

use crate::inject::Injected;
use crate::observe::{AlertRecord, Timeline};
use crate::plan::{Action, Expect};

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
}

/// Forward gaps in the seqs of the sample decisions on Alert. A seq that steps back is a
/// restarted source (a new stream), a repeated seq a neural re-decision: neither is a loss.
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
    // A full disk starts before its probe: the window starts when the disk was filled.
    let start = inj
        .disk
        .as_ref()
        .map_or(inj.t_inject_ns, |d| d.t_filled_ns.min(inj.t_inject_ns));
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

/// The stage a kill or a freeze acts on ("" for the others).
fn target(f: &crate::plan::Fault) -> &str {
    match &f.action {
        Action::Kill { stage } | Action::Freeze { stage } => stage,
        _ => "",
    }
}

pub fn judge(inj: &Injected, tl: &Timeline, gaps: &[Gap], t_start_ns: u64) -> Verdict {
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
            checks.push(check(
                "FAULT within the budget",
                v.detection_latency_ms.is_some_and(|l| l <= f.budget_ms),
                true,
                format!("budget {:.1} ms: {}", f.budget_ms, f.budget_basis),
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
            checks.push(check(
                "no FAULT at all",
                faults == 0,
                true,
                format!(
                    "{faults} FAULT Alerts in the window (a stall of the machine can cause one)"
                ),
            ));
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
    }
    v.pass = checks.iter().all(|c| c.pass);
    v.checks = checks;
    v
}

/// A FAULT entered outside every injection's window, after the start-up and before the stop.
#[derive(Debug, Clone, Serialize)]
pub struct FalseFault {
    pub at_s: f64,
    pub reasons: Vec<&'static str>,
}

pub fn false_faults(
    tl: &Timeline,
    windows: &[(u64, u64)],
    from_ns: u64,
    to_ns: u64,
    t_start_ns: u64,
) -> Vec<FalseFault> {
    let mut out = Vec::new();
    let mut prev = AlertState::Fault;
    for a in &tl.alerts {
        let entered = a.state == AlertState::Fault && prev != AlertState::Fault;
        prev = a.state;
        if !entered || a.t_ns < from_ns || a.t_ns > to_ns {
            continue;
        }
        if windows
            .iter()
            .any(|(w0, w1)| a.t_ns >= *w0 && a.t_ns <= *w1)
        {
            continue;
        }
        out.push(FalseFault {
            at_s: ms(a.t_ns.saturating_sub(t_start_ns)) / 1e3,
            reasons: reason::names(a.reason),
        });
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
    }

    #[test]
    fn false_faults_are_entries_outside_the_windows() {
        use AlertState::*;
        let tl = Timeline {
            alerts: vec![
                a(1, 1, 1, Fault), // start-up
                a(2, 2, 2, Safe),
                a(3, 3, 3, Fault), // inside the window 3..4
                a(4, 4, 4, Safe),
                a(5, 5, 5, Fault), // outside
                a(6, 6, 6, Fault),
            ],
            health: Vec::new(),
        };
        let f = false_faults(&tl, &[(3_000_000, 4_000_000)], 1_500_000, 10_000_000, 0);
        assert_eq!(f.len(), 1);
        assert!((f[0].at_s - 0.005).abs() < 1e-9);
    }
}
