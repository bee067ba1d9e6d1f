//! The soak's JSON file and its table on stdout.

use serde::Serialize;
use serde_json::Value;

use crate::judge::{FalseFault, Verdict};
use crate::plan::{Limits, Skipped};
use crate::procs::Flatness;

#[derive(Debug, Serialize)]
pub struct Samples {
    /// Sample decisions seen on Alert.
    pub decided: u64,
    pub lost_in_windows: u64,
    /// Must be 0.
    pub lost_outside_windows: u64,
    /// The first gaps outside the windows (seconds from the start, samples).
    pub gaps_outside: Vec<(f64, u64)>,
    /// Polls in which the soak's own subscriber may have overflowed (its loss, not the
    /// pipeline's): non-zero makes the loss figures an upper bound.
    pub observer_near_overflows: u64,
    /// The supervisor's own count of lost samples over every topic, windows included.
    pub supervisor_lost_total: u64,
}

#[derive(Debug, Serialize)]
pub struct Report {
    pub backend: String,
    pub config: String,
    pub minutes: f64,
    pub repeat: usize,
    pub seconds: f64,
    pub cpus: usize,
    pub load_average_1min_start: f64,
    pub load_average_1min_end: f64,
    pub limits: Limits,
    pub injections: Vec<Verdict>,
    pub skipped: Vec<Skipped>,
    pub samples: Samples,
    pub false_faults: Vec<FalseFault>,
    pub false_faults_per_hour: f64,
    /// Seconds outside every injection window (the base of the false-FAULT rate).
    pub seconds_outside_windows: f64,
    pub processes: Vec<Flatness>,
    pub supervisor_exit_code: i32,
    pub supervisor_summary: Value,
    /// The event log at the end: lines, and whether every line is a JSON object.
    pub event_log_lines: u64,
    pub event_log_readable: bool,
    /// The alert stage said that it could not write its event log (disk full).
    pub event_log_write_error_reported: bool,
    /// Names of the failed checks ("injection: check"), timing ones marked.
    pub failed: Vec<String>,
    pub pass: bool,
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.prec$}"))
}

pub fn print_table(r: &Report) {
    println!(
        "== clearance soak: {} ({}), {:.0} s, {} CPUs, load {:.2} -> {:.2} ==",
        r.backend, r.config, r.seconds, r.cpus, r.load_average_1min_start, r.load_average_1min_end
    );
    println!(
        "{:<24} {:>8} {:>8} {:>10} {:>8} {:>6} {:>9} {:>10} {:>6} {:>5}",
        "injection",
        "at s",
        "lasted",
        "detect ms",
        "budget",
        "in",
        "SAFE in",
        "to SAFE",
        "lost",
        "pass"
    );
    for v in &r.injections {
        let timing_only = !v.pass && v.checks.iter().all(|c| c.pass || c.timing);
        println!(
            "{:<24} {:>8.1} {:>8.0} {:>10} {:>8} {:>6} {:>9} {:>10} {:>6} {:>5}",
            v.name,
            v.at_s,
            v.fault_lasted_ms,
            opt(v.detection_latency_ms, 2),
            if v.budget_ms > 0.0 {
                format!("{:.1}", v.budget_ms)
            } else {
                "-".into()
            },
            if v.budget_ms > 0.0 {
                match v.detection_latency_ms {
                    Some(l) if l <= v.budget_ms => "yes",
                    _ => "NO",
                }
            } else {
                "-"
            },
            v.safe_while_fault,
            opt(v.time_to_safe_ms, 0),
            v.lost_in_window,
            if v.pass {
                "ok"
            } else if timing_only {
                "LATE"
            } else {
                "FAIL"
            }
        );
    }
    for s in &r.skipped {
        println!("{:<24} skipped: {}", s.name, s.why);
    }
    println!(
        "samples decided {}, lost outside the injection windows {} (must be 0), inside {}; supervisor's total lost {}; observer near-overflows {}",
        r.samples.decided,
        r.samples.lost_outside_windows,
        r.samples.lost_in_windows,
        r.samples.supervisor_lost_total,
        r.samples.observer_near_overflows
    );
    println!(
        "false FAULTs outside the injection windows: {} in {:.0} s ({:.1} per hour){}",
        r.false_faults.len(),
        r.seconds_outside_windows,
        r.false_faults_per_hour,
        if r.false_faults.is_empty() {
            String::new()
        } else {
            format!(
                ": {}",
                r.false_faults
                    .iter()
                    .map(|f| format!("{:.1} s {}", f.at_s, f.reasons.join("+")))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    println!(
        "{:<12} {:>8} {:>6} {:>8} {:>10} {:>10} {:>6} {:>6} {:>5}",
        "process", "pid", "procs", "span s", "rss kB", "rss end", "fds", "end", "flat"
    );
    for p in &r.processes {
        println!(
            "{:<12} {:>8} {:>6} {:>8.0} {:>10} {:>10} {:>6} {:>6} {:>5}",
            p.name,
            p.pid,
            p.processes,
            p.span_s,
            p.rss_start_kb,
            p.rss_end_kb,
            p.fds_start,
            p.fds_end,
            if p.flat { "yes" } else { "NO" }
        );
    }
    println!(
        "event log: {} lines, readable {}, write error reported {}; supervisor exit code {}",
        r.event_log_lines,
        r.event_log_readable,
        r.event_log_write_error_reported,
        r.supervisor_exit_code
    );
    if r.pass {
        println!("PASS: every check passed");
    } else {
        println!("FAIL: {}", r.failed.join("; "));
    }
}
