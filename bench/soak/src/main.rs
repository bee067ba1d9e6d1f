//! clearance-soak: the whole pipeline at 1 kHz under the supervisor while a schedule injects,
//! one after another with recovery time between, every fault a cart meets (kill -9 and
//! SIGSTOP of stages, arm links dropped, delayed, refused and NaN, tracker silent, frozen and out
//! of volume, the event log's disk full). An independent subscriber of Alert and Health judges
//! each injection: FAULT within the budget, no SAFE while the fault lasts, SAFE again only on
//! fresh data, no sample lost outside the injection windows, memory and file descriptors flat,
//! false FAULTs between injections. Writes JSON, prints a table, exits 1 when a check fails.
//! `scripts/soak --minutes N --json FILE [--backend mock|kortex-sim] [--repeat K]` builds and
//! runs it (docs/soak.md).

mod inject;
mod judge;
mod observe;
mod pipeline;
mod plan;
mod procs;
mod report;
// The latency harness's machine-stall probe and its FAULT classification, shared rather than
// copied (as procs.rs shares its /proc reader): a FAULT of the soak is the pipeline's only when
// the machine itself ran.
#[allow(dead_code)]
#[path = "../../latency/src/stalls.rs"]
mod stalls;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Parser, ValueEnum};
use clearance_messages::{monotonic_ns, AlertState, StageStatus};

use crate::inject::{inject, wait_for, Injected};
use crate::observe::{Observer, Timeline};
use crate::pipeline::{offers_flag, prepare, RunDir, SmallDisk, Supervisor};
use crate::plan::{Capabilities, Expect};
use crate::report::{Report, Samples};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Backend {
    Mock,
    KortexSim,
}

impl Backend {
    fn name(self) -> &'static str {
        match self {
            Backend::Mock => "mock",
            Backend::KortexSim => "kortex-sim",
        }
    }
}

#[derive(Parser, Debug)]
#[command(name = "clearance-soak", version)]
struct Args {
    /// Length of the soak in minutes; the injections are spread over it (0: back to back, each
    /// after the pipeline is SAFE again: the short version the tests run).
    #[arg(long, default_value_t = 10.0)]
    minutes: f64,
    /// Where to write the results as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Backend::Mock)]
    backend: Backend,
    /// Every fault this many times.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// The pipeline file (default: config/soak-<backend>.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Only these faults (repeatable; names as in the table, e.g. kill-fk).
    #[arg(long = "only", value_name = "FAULT")]
    only: Vec<String>,
    /// Longest wait for the pipeline to be SAFE (before an injection, after one, at the start).
    #[arg(long, default_value_t = 60.0)]
    settle_timeout_s: f64,
}

/// SAFE without interruption for this long before an injection.
const STEADY: Duration = Duration::from_millis(500);

fn main() {
    let args = Args::parse();
    match soak(&args) {
        Ok(pass) => std::process::exit(if pass { 0 } else { 1 }),
        Err(e) => {
            eprintln!("clearance-soak: {e:#}");
            std::process::exit(2);
        }
    }
}

/// Every stage of `stages` Alive in the latest Health, and SAFE for `STEADY` on Alert.
fn steady(t: &Timeline, stages: &[String]) -> Option<()> {
    let h = t.last_health()?;
    let all_up = stages.iter().all(|s| {
        h.stage(s)
            .is_some_and(|x| x.status == Some(StageStatus::Alive) && x.pid != 0)
    });
    let last = t.last_alert()?;
    let since = last.t_ns.saturating_sub(STEADY.as_nanos() as u64);
    let recent = t.alerts_since(since);
    let safe = last.state == AlertState::Safe
        && t.alerts.first().is_some_and(|a| a.t_ns < since)
        && recent.iter().all(|a| a.state == AlertState::Safe);
    (all_up && safe && monotonic_ns().saturating_sub(last.t_ns) < 50_000_000).then_some(())
}

fn soak(args: &Args) -> Result<bool> {
    let own = std::env::current_exe()?;
    let bin_dir = own.parent().context("exe dir")?.to_owned();
    let cwd = std::env::current_dir()?;
    let config = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("config/soak-{}.toml", args.backend.name())));
    let run = RunDir::new()?;
    let kortex_sims = args.backend == Backend::KortexSim;
    let sim_control = kortex_sims
        && offers_flag(&bin_dir.join("clearance-sim-gen3"), "--control")
        && offers_flag(&bin_dir.join("clearance-sim-ndi"), "--control");
    let prepared = prepare(&config, &run, sim_control)?;
    let (disk, disk_skip) = match SmallDisk::mount(&run.events_dir()) {
        Ok(d) => (Some(d), String::new()),
        Err(why) => (None, format!("skipped: {why}")),
    };
    let caps = Capabilities {
        kortex: prepared.kortex,
        sim_control,
        disk_full: disk.is_some(),
    };
    let (mut faults, skipped) = plan::faults(
        &prepared.stages,
        &prepared.limits,
        caps,
        &disk_skip,
        "the simulators have no --control option (clearance-sim-gen3/-ndi --help)",
    );
    if !args.only.is_empty() {
        faults.retain(|f| args.only.contains(&f.name));
    }
    let schedule = plan::schedule(&faults, args.repeat);
    let settle = Duration::from_secs_f64(args.settle_timeout_s);

    // The machine-stall probe (one SCHED_FIFO 99 thread per CPU, as the latency harness runs
    // it), from before the start to the stop.
    let cpus: Vec<usize> =
        (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect();
    let probe = stalls::StallProbe::start(&cpus, 2_000_000);
    let mut sup = Supervisor::start(&bin_dir, &cwd, &prepared, &run)?;
    // Declared after the supervisor, so dropped before it on an early error too (see below).
    let observer = Observer::start(&run.isolation())?;
    eprintln!(
        "soak: {} ({}), {} injections over {} min; waiting for the pipeline to be SAFE ...",
        args.backend.name(),
        config.display(),
        schedule.len(),
        args.minutes
    );
    if wait_for(&observer, settle, |t| steady(t, &prepared.stages)).is_none() {
        let code = sup.exited();
        bail!(
            "the pipeline was not SAFE with every stage up within {settle:?} (supervisor exit {code:?}); its log:\n{}",
            tail(&sup.log(), 40)
        );
    }
    let t_start = monotonic_ns();
    let clock = Instant::now();
    let load_start = procs::load_average_1min();
    let uptime_start = procs::uptime();
    let sup_pid = sup.pid();
    // The Health is copied out first: /proc is read without holding the observer's timeline.
    let read_procs = |observer: &Observer| {
        let t = clock.elapsed().as_secs_f64();
        let health = observer.with(|tl| tl.last_health().cloned());
        (t, procs::read_all(health.as_ref(), sup_pid))
    };
    let mut readings = vec![read_procs(&observer)];
    // The injections on time: this thread at SCHED_FIFO below the observer (back to ordinary
    // scheduling for the judging at the end).
    let main_fifo = observe::fifo(observe::OBSERVER_FIFO_PRIORITY - 10);

    let slot = Duration::from_secs_f64(args.minutes * 60.0 / schedule.len().max(1) as f64);
    let mut done: Vec<Injected> = Vec::new();
    for (i, fault) in schedule.iter().enumerate() {
        if let Some(code) = sup.exited() {
            bail!(
                "the supervisor exited ({code}) during the soak; its log:\n{}",
                tail(&sup.log(), 40)
            );
        }
        let slot_end = clock + slot * (i as u32 + 1);
        if wait_for(&observer, settle, |t| steady(t, &prepared.stages)).is_none() {
            eprintln!(
                "soak: not SAFE before {}: injected all the same",
                fault.name
            );
        } else if i > 0 {
            readings.push(read_procs(&observer));
        }
        eprintln!("soak: [{}/{}] {}", i + 1, schedule.len(), fault.name);
        let inj = inject(fault, &observer, &run, disk.as_ref(), settle);
        if let Some(e) = &inj.error {
            eprintln!("soak: {}: {e}", fault.name);
        }
        // Wait for the recovery the verdict looks for (SAFE after the fault's end) ...
        let t_end = inj.t_end_ns;
        if fault.expect == Expect::Fault {
            wait_for(&observer, settle, |t| {
                t.alerts_since(t_end + 1)
                    .iter()
                    .any(|a| a.state == AlertState::Safe)
                    .then_some(())
            });
        }
        // ... and for the window of the no-FAULT checks to pass.
        std::thread::sleep(
            Duration::from_millis(1100)
                .saturating_sub(Duration::from_nanos(monotonic_ns().saturating_sub(t_end))),
        );
        done.push(inj);
        std::thread::sleep(slot_end.saturating_duration_since(Instant::now()));
    }
    // The last recovery settles before the end readings.
    wait_for(&observer, settle, |t| steady(t, &prepared.stages));
    readings.push(read_procs(&observer));
    let load_end = procs::load_average_1min();
    let uptime_end = procs::uptime();
    let t_stop = monotonic_ns();
    let seconds = clock.elapsed().as_secs_f64();
    if main_fifo {
        observe::ordinary();
    }
    let own = {
        use std::sync::atomic::Ordering::Relaxed;
        report::ObserverFigures {
            fifo: observer.own.fifo.load(Relaxed),
            full_drains: observer.own.full_drains.load(Relaxed),
            max_poll_gap_ms: observer.own.max_poll_gap_us.load(Relaxed) as f64 / 1e3,
            lost_outside_windows: 0,
            lost_in_windows: 0,
        }
    };
    // Our node goes first: the supervisor removes the prefix's last files only once no node of
    // the run is left.
    let tl = observer.finish()?;
    let supervisor_exit_code = sup.stop(Duration::from_secs(30));
    let (machine_stalls, stall_list) = probe.finish();

    let event_log_text = std::fs::read_to_string(&prepared.event_log).unwrap_or_default();
    let (event_log_lines, event_log_readable) = read_event_log(&prepared.event_log);
    let log = sup.log();
    let event_log_write_error_reported = log.contains("No space left on device");
    drop(disk);

    let summary = sup.summary().unwrap_or(serde_json::Value::Null);
    let report = assemble(
        args,
        &config,
        &prepared.limits,
        &tl,
        &done,
        skipped,
        Figures {
            t_start,
            t_stop,
            seconds,
            load_start,
            load_end,
            readings,
            supervisor_exit_code,
            summary,
            event_log_lines,
            event_log_readable,
            event_log_write_error_reported,
            observer: own,
            uptime_start,
            uptime_end,
            machine_stalls,
            stall_list,
            event_log_text,
        },
    );
    report::print_table(&report);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    if !report.pass {
        eprintln!("soak: the pipeline's log ends:\n{}", tail(&log, 20));
    }
    Ok(report.pass)
}

/// What the run measured besides the timeline.
struct Figures {
    t_start: u64,
    t_stop: u64,
    seconds: f64,
    load_start: f64,
    load_end: f64,
    /// Memory and descriptors at every steady moment (seconds from the start).
    readings: Vec<(f64, Vec<procs::Reading>)>,
    supervisor_exit_code: i32,
    summary: serde_json::Value,
    event_log_lines: u64,
    event_log_readable: bool,
    event_log_write_error_reported: bool,
    observer: report::ObserverFigures,
    /// `uptime` at the start and at the end (the machine's load, with the time).
    uptime_start: String,
    uptime_end: String,
    machine_stalls: Vec<stalls::StallFigures>,
    stall_list: Vec<stalls::Stall>,
    event_log_text: String,
}

fn assemble(
    args: &Args,
    config: &Path,
    limits: &plan::Limits,
    tl: &Timeline,
    done: &[Injected],
    skipped: Vec<plan::Skipped>,
    fig: Figures,
) -> Report {
    let (gaps, decided) = judge::gaps(&tl.alerts);
    let staleness_limit_ns = (limits.staleness_limit_ms * 1e6) as u64;
    let fault_entries = stalls::faults_in_window(
        &fig.event_log_text,
        fig.t_start,
        fig.t_stop,
        &fig.stall_list,
    );
    let machine = judge::Machine {
        stalls: &fig.stall_list,
        faults: &fault_entries,
        staleness_limit_ns,
    };
    let injections: Vec<judge::Verdict> = done
        .iter()
        .map(|i| judge::judge(i, tl, &gaps, fig.t_start, &machine))
        .collect();
    let windows: Vec<(u64, u64)> = done
        .iter()
        .map(|i| judge::window(i, tl, 10_000_000))
        .collect();
    let outside = |g: &judge::Gap| !windows.iter().any(|(a, b)| g.from_ns < *b && g.to_ns > *a);
    // The pipeline's losses (the alert stage saw the gap) apart from the observer's own.
    let sum = |pipeline: bool, out: bool| -> u64 {
        gaps.iter()
            .filter(|g| g.pipeline == pipeline && outside(g) == out)
            .map(|g| g.lost)
            .sum()
    };
    let lost_outside = sum(true, true);
    let lost_inside = sum(true, false);
    let mut observer = fig.observer;
    observer.lost_outside_windows = sum(false, true);
    observer.lost_in_windows = sum(false, false);
    let gaps_outside = gaps
        .iter()
        .filter(|g| outside(g))
        .take(40)
        .map(|g| report::GapFigure {
            at_s: g.from_ns.saturating_sub(fig.t_start) as f64 / 1e9,
            lost: g.lost,
            pipeline: g.pipeline,
            machine_stall_ms: machine.stall_ms(g.from_ns, g.to_ns),
            // The observer's poll that followed found its buffer full (the sample after the gap
            // is the first it kept).
            observer_full_drain: tl
                .full_drains_at
                .iter()
                .any(|&t| t >= g.to_ns && t <= g.to_ns + 100_000_000),
        })
        .collect();
    // The base of the false-FAULT rate: the steady running between the windows.
    let in_windows_ns: u64 = windows
        .iter()
        .map(|&(a, b)| b.min(fig.t_stop).saturating_sub(a.max(fig.t_start)))
        .sum();
    let outside_s = (fig
        .t_stop
        .saturating_sub(fig.t_start)
        .saturating_sub(in_windows_ns)) as f64
        / 1e9;
    let false_faults =
        judge::false_faults(tl, &machine, &windows, fig.t_start, fig.t_stop, fig.t_start);
    let per_hour = false_faults.len() as f64 * 3600.0 / outside_s.max(1.0);
    let pipeline_false_faults = false_faults
        .iter()
        .filter(|f| !f.explained_by_machine)
        .count();
    let pipeline_per_hour = pipeline_false_faults as f64 * 3600.0 / outside_s.max(1.0);
    let (safe_stale, safe_stale_by_machine, oldest_safe_ms) =
        judge::safe_on_stale_data(tl, &machine, 1_000_000);
    let processes = procs::compare(&fig.readings);
    let supervisor_lost_total = fig.summary["topics"]
        .as_array()
        .map(|ts| ts.iter().filter_map(|t| t["lost"].as_u64()).sum())
        .unwrap_or(0);

    let mut failed = Vec::new();
    for v in &injections {
        for c in v.checks.iter().filter(|c| !c.pass) {
            failed.push(format!(
                "{}: {}{}",
                v.name,
                c.name,
                if c.timing { " (timing)" } else { "" }
            ));
        }
    }
    if lost_outside > 0 {
        failed.push(format!(
            "{lost_outside} samples lost by the pipeline outside the injection windows"
        ));
    }
    if pipeline_per_hour > 10.0 {
        failed.push(format!(
            "{pipeline_false_faults} false FAULTs of the pipeline's own ({pipeline_per_hour:.1} per hour, goal <= 10 loaded; {} in all with the machine's stalls) (timing)",
            false_faults.len()
        ));
    }
    if safe_stale > 0 {
        failed.push(format!(
            "{safe_stale} SAFE decisions on data older than the staleness limit"
        ));
    }
    for p in processes.iter().filter(|p| !p.flat) {
        failed.push(format!(
            "{}: memory or file descriptors grew ({} -> {} kB, {} -> {} fds)",
            p.name, p.rss_start_kb, p.rss_end_kb, p.fds_start, p.fds_end
        ));
    }
    if fig.supervisor_exit_code != 0 {
        failed.push(format!(
            "the supervisor exited with {}",
            fig.supervisor_exit_code
        ));
    }
    if !fig.event_log_readable {
        failed.push("the event log is not readable JSONL at the end".into());
    }
    Report {
        backend: args.backend.name().into(),
        config: config.display().to_string(),
        minutes: args.minutes,
        repeat: args.repeat,
        seconds: fig.seconds,
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
        load_average_1min_start: fig.load_start,
        load_average_1min_end: fig.load_end,
        uptime_start: fig.uptime_start,
        uptime_end: fig.uptime_end,
        limits: *limits,
        pass: failed.is_empty(),
        injections,
        skipped,
        samples: Samples {
            decided,
            lost_in_windows: lost_inside,
            lost_outside_windows: lost_outside,
            gaps_outside,
            observer,
            supervisor_lost_total,
        },
        false_faults,
        false_faults_per_hour: per_hour,
        pipeline_false_faults_per_hour: pipeline_per_hour,
        safe_on_stale_data: safe_stale,
        safe_on_stale_data_in_machine_stalls: safe_stale_by_machine,
        oldest_safe_decision_ms: oldest_safe_ms,
        data_age_outside_windows: judge::data_age_outside(tl, &windows, fig.t_start, fig.t_stop),
        machine_stalls: fig.machine_stalls,
        seconds_outside_windows: outside_s,
        processes,
        supervisor_exit_code: fig.supervisor_exit_code,
        supervisor_summary: fig.summary,
        event_log_lines: fig.event_log_lines,
        event_log_readable: fig.event_log_readable,
        event_log_write_error_reported: fig.event_log_write_error_reported,
        failed,
    }
}

/// Lines of the event log and whether each is a JSON object (a full disk must not leave a
/// torn line).
fn read_event_log(path: &Path) -> (u64, bool) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (0, false);
    };
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let ok = lines
        .iter()
        .all(|l| serde_json::from_str::<serde_json::Value>(l).is_ok_and(|v| v.is_object()));
    (lines.len() as u64, ok)
}

fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}
