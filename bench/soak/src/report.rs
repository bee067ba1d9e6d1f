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
    /// Samples the pipeline lost (gaps the alert stage saw: the `samples_lost` reason on the
    /// decision after them) inside the injection windows: allowed.
    pub lost_in_windows: u64,
    /// The same outside the windows. Must be 0.
    pub lost_outside_windows: u64,
    /// The first gaps outside the windows, the pipeline's and the observer's.
    pub gaps_outside: Vec<GapFigure>,
    /// The soak's own subscriber: its losses apart from the pipeline's.
    pub observer: ObserverFigures,
    /// The supervisor's own count of lost samples over every topic, windows included.
    pub supervisor_lost_total: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct GapFigure {
    /// Seconds from the start.
    pub at_s: f64,
    pub lost: u64,
    /// The alert stage saw it (the pipeline's loss); false: the observer's own.
    pub pipeline: bool,
    /// The longest machine stall inside the gap (ms; the probe).
    pub machine_stall_ms: Option<f64>,
    /// The observer found its buffer full right after the gap (how its own losses look).
    pub observer_full_drain: bool,
}

/// The soak's own subscriber of Alert and Health.
#[derive(Debug, Clone, Serialize)]
pub struct ObserverFigures {
    /// It ran SCHED_FIFO (above ordinary processes, below the pipeline).
    pub fifo: bool,
    /// Polls that found a buffer full (samples may have been overwritten before they were read).
    pub full_drains: u64,
    /// The longest time between two of its polls.
    pub max_poll_gap_ms: f64,
    /// Samples the alert decided and the observer missed (gaps without the alert's
    /// `samples_lost`): the soak's loss, never counted as the pipeline's.
    pub lost_outside_windows: u64,
    pub lost_in_windows: u64,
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
    /// `uptime` at the start and at the end: the machine's load with every figure (other
    /// engineers' builds share the cores).
    pub uptime_start: String,
    pub uptime_end: String,
    pub limits: Limits,
    pub injections: Vec<Verdict>,
    pub skipped: Vec<Skipped>,
    pub samples: Samples,
    /// Every FAULT entered outside the windows (the raw figure), each classified.
    pub false_faults: Vec<FalseFault>,
    pub false_faults_per_hour: f64,
    /// The same less those the machine's own stalls explain: the pipeline's (goal <= 10 / h).
    pub pipeline_false_faults_per_hour: f64,
    /// SAFE decisions on data older than the staleness limit (must be 0), and those excused
    /// by a machine stall between decision and publication.
    pub safe_on_stale_data: u64,
    pub safe_on_stale_data_in_machine_stalls: u64,
    /// The oldest data a SAFE decision was published on (ms).
    pub oldest_safe_decision_ms: f64,
    /// The data age of every sample decision outside the windows: the margin left to the
    /// staleness limit in steady running.
    pub data_age_outside_windows: crate::judge::AgeFigures,
    /// The machine-stall probe's figures per CPU.
    pub machine_stalls: Vec<crate::stalls::StallFigures>,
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
    let o = &r.samples.observer;
    println!(
        "samples decided {}, lost by the pipeline outside the injection windows {} (must be 0), inside {}; supervisor's total lost {}",
        r.samples.decided,
        r.samples.lost_outside_windows,
        r.samples.lost_in_windows,
        r.samples.supervisor_lost_total,
    );
    println!(
        "the soak's own subscriber ({}): missed {} outside the windows, {} inside; {} full drains; longest poll gap {:.1} ms",
        if o.fifo { "SCHED_FIFO" } else { "ordinary scheduling" },
        o.lost_outside_windows,
        o.lost_in_windows,
        o.full_drains,
        o.max_poll_gap_ms
    );
    if !r.samples.gaps_outside.is_empty() {
        let g: Vec<String> = r
            .samples
            .gaps_outside
            .iter()
            .map(|g| {
                format!(
                    "{:.1} s {} ({}{}{})",
                    g.at_s,
                    g.lost,
                    if g.pipeline { "pipeline" } else { "observer" },
                    if g.observer_full_drain {
                        ", observer buffer full"
                    } else {
                        ""
                    },
                    g.machine_stall_ms
                        .map_or(String::new(), |s| format!(", machine stall {s:.1} ms"))
                )
            })
            .collect();
        println!("gaps outside the windows: {}", g.join(", "));
    }
    let pipeline_ff = r
        .false_faults
        .iter()
        .filter(|f| !f.explained_by_machine)
        .count();
    println!(
        "false FAULTs outside the injection windows: {} in {:.0} s ({:.1} per hour raw), of them the pipeline's own (not in a machine stall) {} ({:.1} per hour){}",
        r.false_faults.len(),
        r.seconds_outside_windows,
        r.false_faults_per_hour,
        pipeline_ff,
        r.pipeline_false_faults_per_hour,
        if r.false_faults.is_empty() {
            String::new()
        } else {
            format!(
                ": {}",
                r.false_faults
                    .iter()
                    .map(|f| format!(
                        "{:.1} s {}{}{}",
                        f.at_s,
                        f.reasons.join("+"),
                        match (f.explained_by_machine, f.machine_stall_ms) {
                            (true, Some(s)) => format!(" (machine stall {s:.1} ms)"),
                            (false, Some(s)) => format!(" (stall {s:.1} ms: not enough)"),
                            _ => String::new(),
                        },
                        f.lead_in.map_or(String::new(), |l| format!(
                            " [nothing decided for {:.1} ms after a decision on {:.1} ms old data \
                             ({:.1} ms at most in the 20 ms before); stalls {:.1} ms summed]",
                            l.silent_ms, l.last_age_ms, l.age_before_ms, l.stalls_sum_ms
                        ))
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    println!(
        "SAFE on data older than the staleness limit: {} (+{} in machine stalls); oldest data of a SAFE decision {:.2} ms",
        r.safe_on_stale_data, r.safe_on_stale_data_in_machine_stalls, r.oldest_safe_decision_ms
    );
    let age = &r.data_age_outside_windows;
    println!(
        "data age of the decisions outside the windows ({}): p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms (limit {:.0} ms)",
        age.decisions, age.p50_ms, age.p99_ms, age.p999_ms, age.max_ms, r.limits.staleness_limit_ms
    );
    let stalls: Vec<String> = r
        .machine_stalls
        .iter()
        .map(|s| {
            format!(
                "CPU {}{}: {} over 1 ms, {} over 5 ms, {} over 10 ms, max {:.1} ms",
                s.cpu,
                if s.fifo {
                    ""
                } else {
                    " (no SCHED_FIFO: not proof)"
                },
                s.over_1ms,
                s.over_5ms,
                s.over_10ms,
                s.max_late_us / 1e3
            )
        })
        .collect();
    println!(
        "machine stalls (SCHED_FIFO 99 probe): {}",
        stalls.join("; ")
    );
    println!("uptime at the start: {}", r.uptime_start);
    println!("uptime at the end:   {}", r.uptime_end);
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
