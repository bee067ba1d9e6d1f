//! clearance-bench-latency: the whole pipeline at 1 kHz for N seconds under the supervisor, with
//! per-hop and end-to-end latency percentiles (from the supervisor's HDR histograms over the payload
//! stamps), CPU use and resident memory per process (from /proc, start vs end), samples sent and
//! received, and in the same run the compute floor and the IPC floor. Writes JSON and prints a
//! table. `scripts/bench-latency --seconds N --json FILE` builds and runs it.

mod floors;
mod procstat;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use clearance_messages::services;
use clearance_supervisor::children::apply_realtime;
use clearance_supervisor::config::{Realtime, SupervisorConfig};
use clearance_supervisor::iox::Isolation;
use clearance_supervisor::latency::LatencyReport;
use serde::Serialize;
use serde_json::Value;

#[derive(Parser)]
#[command(name = "clearance-bench-latency")]
struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Seconds of pipeline at 1 kHz.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Seconds of the IPC floor.
    #[arg(long, default_value_t = 10.0)]
    floor_seconds: f64,
    /// The pipeline file.
    #[arg(long, default_value = "config/bench-rt.toml")]
    config: PathBuf,
    /// Where to write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Cmd {
    /// (internal) the publisher process of the IPC floor.
    IpcPub { seconds: f64 },
    /// (internal) the subscriber process of the IPC floor.
    IpcSub { timeout_s: f64 },
}

#[derive(Serialize)]
struct ProcessFigures {
    name: String,
    pid: u32,
    cpu_percent: f64,
    rss_start_kb: u64,
    rss_end_kb: u64,
    peak_rss_kb: u64,
}

#[derive(Serialize)]
struct Targets {
    end_to_end_p99_le_150us: bool,
    end_to_end_p999_le_500us: bool,
    no_sample_lost: bool,
    cost_per_hop_le_1_25x_raw_hop: bool,
}

#[derive(Serialize)]
struct Figures {
    seconds: f64,
    cpus: usize,
    end_to_end: Option<LatencyReport>,
    neural: Option<LatencyReport>,
    hops: Vec<LatencyReport>,
    samples_sent: u64,
    samples_received: u64,
    samples_lost: u64,
    processes: Vec<ProcessFigures>,
    compute_floor: LatencyReport,
    ipc_floor: LatencyReport,
    ipc_floor_lost: u64,
    /// (end-to-end p50 - compute floor p50) / hops on the analytical path.
    pipeline_cost_per_hop_us: f64,
    cost_per_hop_over_raw_hop: f64,
    targets: Targets,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let iso = Isolation::from_pipeline_file(&args.config).unwrap_or(Isolation {
        prefix: None,
        root: None,
    });
    match args.cmd {
        Some(Cmd::IpcPub { seconds }) => return floors::ipc_publish(&iso, seconds, 1000.0),
        Some(Cmd::IpcSub { timeout_s }) => return floors::ipc_subscribe(&iso, timeout_s),
        None => {}
    }
    let run_prefix = format!("bench{}_", std::process::id());
    let run_root = std::env::temp_dir().join(format!("clearance-{run_prefix}"));
    let result = bench(&args, &run_prefix, &run_root);
    let _ = std::fs::remove_dir_all(&run_root);
    result
}

fn bench(args: &Args, prefix: &str, root: &Path) -> Result<()> {
    let own = std::env::current_exe()?;
    let bin_dir = own.parent().context("exe dir")?.to_owned();
    let iox_root = root.join("iox");
    let env = [
        ("CLEARANCE_IOX_PREFIX", prefix.to_string()),
        ("CLEARANCE_IOX_ROOT", iox_root.display().to_string()),
    ];

    eprintln!("compute floor ...");
    let compute = floors::compute_floor(20_000);

    // The raw hop runs where the pipeline's first hop runs: the publisher placed like acquire
    // and the subscriber like fk (CPUs and SCHED_FIFO priority from the same file).
    let (pub_rt, sub_rt) = first_hop_placement(&args.config)?;
    eprintln!(
        "IPC floor: {} s at 1 kHz, publisher {} -> subscriber {} ...",
        args.floor_seconds,
        describe(&pub_rt),
        describe(&sub_rt)
    );
    let sub = Command::new(&own)
        .args(["--config"])
        .arg(&args.config)
        .args(["ipc-sub", &format!("{}", args.floor_seconds + 10.0)])
        .envs(env.clone())
        .stdout(Stdio::piped())
        .spawn()?;
    place(sub.id(), &sub_rt);
    std::thread::sleep(Duration::from_millis(200));
    let mut publ = Command::new(&own)
        .args(["--config"])
        .arg(&args.config)
        .args(["ipc-pub", &format!("{}", args.floor_seconds)])
        .envs(env.clone())
        .spawn()?;
    place(publ.id(), &pub_rt);
    let pub_status = publ.wait()?;
    let out = sub.wait_with_output()?;
    if !pub_status.success() || !out.status.success() {
        bail!(
            "IPC floor processes failed: publisher {pub_status}, subscriber {}",
            out.status
        );
    }
    let ipc: Value = serde_json::from_slice(&out.stdout).context("IPC floor output")?;
    let ipc_floor: LatencyReport = serde_json::from_value(ipc["report"].clone())?;
    let ipc_lost = ipc["lost"].as_u64().unwrap_or(0);

    eprintln!(
        "pipeline: {} s at 1 kHz under the supervisor ({}) ...",
        args.seconds,
        args.config.display()
    );
    let summary_path = root.join("summary.json");
    std::fs::create_dir_all(root)?;
    let supervisor = bin_dir.join("clearance-supervisor");
    let mut sup = Command::new(&supervisor)
        .arg("--config")
        .arg(&args.config)
        .arg("--max-seconds")
        .arg(format!("{}", args.seconds))
        .arg("--summary-json")
        .arg(&summary_path)
        .envs(env)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("start {}", supervisor.display()))?;
    let sup_pid = sup.id();
    let t0 = Instant::now();
    // Start readings after a warm-up, end readings shortly before the run ends.
    let warmup = Duration::from_secs_f64((args.seconds * 0.1).clamp(1.0, 5.0));
    std::thread::sleep(warmup);
    let start_readings = read_children(sup_pid);
    let start_at = Instant::now();
    let end_at = t0 + Duration::from_secs_f64((args.seconds - 1.0).max(warmup.as_secs_f64() + 0.5));
    std::thread::sleep(end_at.saturating_duration_since(Instant::now()));
    let end_readings = read_children(sup_pid);
    let dt = start_at.elapsed().as_secs_f64();
    let status = sup.wait()?;
    if !status.success() {
        bail!("the supervisor exited with {status}");
    }
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(&summary_path)?)?;

    let ticks = procstat::clock_ticks_per_second();
    let processes = end_readings
        .iter()
        .filter_map(|(pid, name, end)| {
            let (_, _, start) = start_readings.iter().find(|(p, _, _)| p == pid)?;
            Some(ProcessFigures {
                name: name.clone(),
                pid: *pid,
                cpu_percent: (end.cpu_ticks - start.cpu_ticks) as f64 / ticks / dt * 100.0,
                rss_start_kb: start.rss_kb,
                rss_end_kb: end.rss_kb,
                peak_rss_kb: end.peak_rss_kb,
            })
        })
        .collect();

    let latencies: Vec<LatencyReport> = serde_json::from_value(summary["latencies"].clone())?;
    let find = |name: &str| latencies.iter().find(|l| l.name == name).cloned();
    let end_to_end = find("end to end");
    let neural = find("neural end to end");
    let hops: Vec<LatencyReport> = latencies
        .iter()
        .filter(|l| l.name != "end to end" && l.name != "neural end to end")
        .cloned()
        .collect();
    let topic = |name: &str| {
        summary["topics"]
            .as_array()
            .and_then(|ts| ts.iter().find(|t| t["topic"] == name))
            .cloned()
    };
    let sent = topic("clearance/arm_state")
        .and_then(|t| t["received"].as_u64())
        .unwrap_or(0);
    let received = topic("clearance/alert")
        .and_then(|t| t["seqs"].as_u64())
        .unwrap_or(0);
    let lost: u64 = summary["topics"]
        .as_array()
        .map(|ts| ts.iter().filter_map(|t| t["lost"].as_u64()).sum())
        .unwrap_or(0);

    let e2e_p50 = end_to_end.as_ref().map_or(f64::NAN, |l| l.p50_us);
    let cost_per_hop = (e2e_p50 - compute.p50_us) / 3.0; // acquire -> fk -> distance -> alert
    let ratio = cost_per_hop / ipc_floor.p50_us;
    let figures = Figures {
        seconds: args.seconds,
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
        targets: Targets {
            end_to_end_p99_le_150us: end_to_end.as_ref().is_some_and(|l| l.p99_us <= 150.0),
            end_to_end_p999_le_500us: end_to_end.as_ref().is_some_and(|l| l.p999_us <= 500.0),
            no_sample_lost: lost == 0 && sent > 0 && received >= sent,
            cost_per_hop_le_1_25x_raw_hop: ratio <= 1.25,
        },
        end_to_end,
        neural,
        hops,
        samples_sent: sent,
        samples_received: received,
        samples_lost: lost,
        processes,
        compute_floor: compute,
        ipc_floor,
        ipc_floor_lost: ipc_lost,
        pipeline_cost_per_hop_us: cost_per_hop,
        cost_per_hop_over_raw_hop: ratio,
    };
    print_table(&figures);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&figures)?)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// CPUs and scheduling of the acquire stage (the publisher of arm_state) and of the fk stage (its
/// reader that publishes arm_geometry) in the pipeline file; CPU 0 and 1 where a stage sets none.
fn first_hop_placement(config: &Path) -> Result<(Realtime, Realtime)> {
    let cfg = SupervisorConfig::load(config)?;
    let find = |test: &dyn Fn(&clearance_supervisor::config::StageConfig) -> bool, cpu: usize| {
        let mut rt = cfg
            .stages
            .iter()
            .find(|s| test(s))
            .map(|s| s.realtime.clone())
            .unwrap_or_default();
        if rt.cpus.is_empty() {
            rt.cpus = vec![cpu];
        }
        rt
    };
    let publishes = |s: &clearance_supervisor::config::StageConfig, topic: &str| {
        s.publishes.as_deref() == Some(topic)
    };
    let publisher = find(&|s| publishes(s, services::ARM_STATE), 0);
    let subscriber = find(&|s| publishes(s, services::ARM_GEOMETRY), 1);
    Ok((publisher, subscriber))
}

fn describe(rt: &Realtime) -> String {
    match rt.fifo_priority {
        Some(p) => format!("on CPU {:?} SCHED_FIFO {p}", rt.cpus),
        None => format!("on CPU {:?}", rt.cpus),
    }
}

fn place(pid: u32, rt: &Realtime) {
    for w in apply_realtime(pid, rt) {
        eprintln!("warning: {w}");
    }
}

fn read_children(parent: u32) -> Vec<(u32, String, procstat::ProcSample)> {
    let mut v: Vec<_> = procstat::children(parent)
        .into_iter()
        .filter_map(|(pid, name)| procstat::read(pid).map(|s| (pid, name, s)))
        .collect();
    if let Some(s) = procstat::read(parent) {
        v.push((parent, "clearance-supervisor".into(), s));
    }
    v
}

fn print_table(f: &Figures) {
    println!("pipeline {} s at 1 kHz on {} CPUs", f.seconds, f.cpus);
    println!("{}", LatencyReport::header());
    for l in f
        .end_to_end
        .iter()
        .chain(f.neural.iter())
        .chain(f.hops.iter())
    {
        println!("{}", l.row());
    }
    println!("{}", f.compute_floor.row());
    println!("{}", f.ipc_floor.row());
    println!(
        "samples sent {} received {} lost {}; IPC floor lost {}",
        f.samples_sent, f.samples_received, f.samples_lost, f.ipc_floor_lost
    );
    println!(
        "pipeline cost per hop {:.1} µs = {:.2} x the raw hop (p50 {:.1} µs)",
        f.pipeline_cost_per_hop_us, f.cost_per_hop_over_raw_hop, f.ipc_floor.p50_us
    );
    println!(
        "{:<24} {:>7} {:>8} {:>12} {:>10} {:>10}",
        "process", "pid", "cpu %", "rss start kB", "rss end kB", "peak kB"
    );
    for p in &f.processes {
        println!(
            "{:<24} {:>7} {:>8.1} {:>12} {:>10} {:>10}",
            p.name, p.pid, p.cpu_percent, p.rss_start_kb, p.rss_end_kb, p.peak_rss_kb
        );
    }
    println!(
        "targets: e2e p99 <= 150 µs: {}, p99.9 <= 500 µs: {}, no sample lost: {}, cost per hop <= 1.25 x raw: {}",
        f.targets.end_to_end_p99_le_150us,
        f.targets.end_to_end_p999_le_500us,
        f.targets.no_sample_lost,
        f.targets.cost_per_hop_le_1_25x_raw_hop
    );
}
