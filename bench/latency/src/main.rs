//! clearance-bench-latency: the whole pipeline at 1 kHz for N seconds under the supervisor, with
//! per-hop and end-to-end latency percentiles (from the supervisor's HDR histograms over the payload
//! stamps), CPU use and resident memory per process (from /proc, start vs end), samples sent and
//! received, and in the same run the compute floor and the IPC floor. Writes JSON and prints a
//! table. `scripts/bench-latency --seconds N --json FILE` builds and runs it. With a pipeline file
//! on the ros2 backend (config/bench-ros2.toml) it measures the ROS 2 input instead ([`ros2`]).

mod floors;
mod procstat;
mod ros2;
mod stalls;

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
    /// Pipeline runs of `--seconds` each; the headline figures are their medians.
    #[arg(long, default_value_t = 1)]
    runs: usize,
    /// Compare with this stage started (listed with `enabled = false` in the config, e.g. the
    /// view or the recorder; repeatable): every run is done twice, without and with, alternating.
    /// `mesh` is no stage: it runs the config with `[distance] mesh = true` (the mesh clearance
    /// on the analytical path, docs/geometry.md). `TABLE.KEY=VALUE` is a setting instead of a
    /// stage: the runs "with" use a copy of the config with it (VALUE in TOML, e.g.
    /// `--with infer.anticipate_lead_us=200`).
    #[arg(long = "with", value_name = "STAGE|TABLE.KEY=VALUE")]
    with: Vec<String>,
    /// Leave out the machine-stall probe (one SCHED_FIFO 99 thread per CPU waking every 2 ms that
    /// tells the FAULTs the machine caused from the pipeline's own).
    #[arg(long)]
    no_stall_probe: bool,
    /// Compare with another build: a checkout of the repository whose binaries are built
    /// (`DIR/target/release`). Every run is done twice, with this build and with DIR's,
    /// alternating which goes first; DIR's runs use DIR's copy of `--config` and run in DIR. The
    /// figures "this / against" are medians over the runs of each (issue 22's before/after).
    #[arg(long, value_name = "DIR", conflicts_with = "with")]
    against: Option<PathBuf>,
    /// Compare with another pipeline file of this build (e.g. config/bench-rt-4arms.toml, four
    /// arms): every run is done twice, with `--config` and with FILE, alternating which goes
    /// first; the figures "FILE / --config" are medians over the runs of each (issue 24's four
    /// arms beside two). The IPC floor and the stall probe are `--config`'s.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["with", "against"])]
    versus: Option<PathBuf>,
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

/// One pipeline run.
#[derive(Serialize)]
struct RunFigures {
    /// The stages started beyond the config's enabled ones.
    with: Vec<String>,
    /// The checkout whose binaries ran (`--against`); absent for this build.
    #[serde(skip_serializing_if = "Option::is_none")]
    build: Option<PathBuf>,
    /// The pipeline file of this run when it is `--versus`'s; absent for `--config`.
    #[serde(skip_serializing_if = "Option::is_none")]
    versus: Option<PathBuf>,
    seconds: f64,
    end_to_end: Option<LatencyReport>,
    neural: Option<LatencyReport>,
    hops: Vec<LatencyReport>,
    samples_sent: u64,
    samples_received: u64,
    samples_lost: u64,
    processes: Vec<ProcessFigures>,
    /// FAULT entries while running, less the start-up FAULT: with no fault injected, each is a
    /// false alarm.
    false_faults: u64,
    false_faults_per_hour: f64,
    /// The FAULT entries of the alert's event log while running, each with the machine stall
    /// inside its blind window.
    faults: Vec<stalls::FaultEntry>,
    /// FAULTs of blindness while the machine itself did not run a SCHED_FIFO 99 thread for at
    /// least half the staleness limit (the stall probe): the machine's, not the pipeline's.
    faults_explained_by_machine_stalls: u64,
    /// The other FAULT entries per hour: the false alarms the pipeline is responsible for.
    pipeline_false_faults_per_hour: f64,
    /// The stall probe's figures per CPU (empty with --no-stall-probe).
    machine_stalls: Vec<stalls::StallFigures>,
    /// With the ros2 backend: the raw DDS one-way latency of the same JointState messages to a
    /// second reader placed like acquire (the end-to-end figure is then header stamp -> decision).
    #[serde(skip_serializing_if = "Option::is_none")]
    ros2_raw_dds: Option<ros2::RawDds>,
    /// Alert samples per state and FAULT entries by reason (from the supervisor's summary).
    alert_states: Value,
    /// End-to-end p99 over the raw iceoryx2 hop's p99 of the same invocation.
    end_to_end_p99_over_raw_hop_p99: f64,
    /// Neural end-to-end p99 over the analytical end-to-end p99.
    neural_p99_over_end_to_end_p99: f64,
    pipeline_cost_per_hop_us: f64,
    cost_per_hop_over_raw_hop: f64,
}

/// Medians over the runs of one kind (without or with the `--with` stages).
#[derive(Serialize)]
struct Medians {
    with: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    build: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    versus: Option<PathBuf>,
    runs: usize,
    end_to_end_p50_us: f64,
    end_to_end_p99_us: f64,
    end_to_end_p999_us: f64,
    neural_p99_us: f64,
    /// The median over runs of each run's neural p99 / end-to-end p99 (issue target: <= 2).
    neural_p99_over_end_to_end_p99: f64,
    end_to_end_p99_over_raw_hop_p99: f64,
    cost_per_hop_over_raw_hop: f64,
    false_faults_per_hour: f64,
    pipeline_false_faults_per_hour: f64,
    samples_lost: u64,
    /// With the ros2 backend: the medians of the runs' raw DDS one-way p50 and p99.
    #[serde(skip_serializing_if = "Option::is_none")]
    ros2_raw_dds_p50_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ros2_raw_dds_p99_us: Option<f64>,
}

/// One build's median figures over another's (`--against`).
#[derive(Serialize)]
struct Ratios {
    end_to_end_p50: f64,
    end_to_end_p99: f64,
    neural_p99: f64,
}

#[derive(Serialize)]
struct Figures {
    seconds: f64,
    cpus: usize,
    load_average_1min_at_start: f64,
    runs: Vec<RunFigures>,
    medians: Vec<Medians>,
    /// With `--with`: median end-to-end p99 with the stages over without (target <= 1.1).
    #[serde(skip_serializing_if = "Option::is_none")]
    with_over_without_end_to_end_p99: Option<f64>,
    /// With `--against`: this build's medians over the other build's.
    #[serde(skip_serializing_if = "Option::is_none")]
    this_over_against: Option<Ratios>,
    /// With `--versus`: the medians of `--versus`'s file over `--config`'s.
    #[serde(skip_serializing_if = "Option::is_none")]
    versus_over_config: Option<Ratios>,
    false_faults_per_hour: f64,
    /// The same, less the FAULTs the machine's own stalls explain (see RunFigures).
    pipeline_false_faults_per_hour: f64,
    compute_floor: LatencyReport,
    ipc_floor: LatencyReport,
    ipc_floor_lost: u64,
    /// The targets, judged on the medians of the runs without `--with` stages.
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
    // DDS only inside a private network namespace: the harness re-runs itself there.
    if ros2::is_ros2(&args.config) {
        if let Some(status) = ros2::in_private_netns()? {
            std::process::exit(status.code().unwrap_or(1));
        }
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

    let load = procstat::load_average_1min();
    let mut runs = Vec::new();
    for i in 0..args.runs.max(1) {
        // A variant: the stages started beyond the config's, the build (None: this one) and
        // the pipeline file (None: --config).
        type Choice<'a> = (Vec<String>, Option<&'a Path>, Option<&'a Path>);
        let mut variants: Vec<Choice> = vec![(Vec::new(), None, None)];
        if !args.with.is_empty() {
            variants.push((args.with.clone(), None, None));
        }
        if let Some(dir) = &args.against {
            variants.push((Vec::new(), Some(dir.as_path()), None));
        }
        if let Some(file) = &args.versus {
            variants.push((Vec::new(), None, Some(file.as_path())));
        }
        // Alternate which variant goes first, so that a drift of the machine hits both alike.
        if i % 2 == 1 {
            variants.reverse();
        }
        for (with, build, versus) in variants {
            eprintln!(
                "pipeline run {}/{}: {} s at 1 kHz under the supervisor ({}){}{} ...",
                i + 1,
                args.runs.max(1),
                args.seconds,
                versus.unwrap_or(&args.config).display(),
                if with.is_empty() {
                    String::new()
                } else {
                    format!(" with {}", with.join(", "))
                },
                build.map_or(String::new(), |d| format!(", the build in {}", d.display()))
            );
            let variant = Variant {
                build,
                versus,
                with: &with,
            };
            runs.push(run_pipeline(
                args, &bin_dir, &variant, root, &env, &compute, &ipc_floor,
            )?);
        }
    }
    let this: Vec<&RunFigures> = runs
        .iter()
        .filter(|r| r.with.is_empty() && r.build.is_none() && r.versus.is_none())
        .collect();
    let mut medians = vec![medians_of(&this, Vec::new(), None)];
    let mut with_over_without = None;
    if !args.with.is_empty() {
        let with: Vec<&RunFigures> = runs.iter().filter(|r| !r.with.is_empty()).collect();
        let m = medians_of(&with, args.with.clone(), None);
        with_over_without = Some(m.end_to_end_p99_us / medians[0].end_to_end_p99_us);
        medians.push(m);
    }
    let mut this_over_against = None;
    if let Some(dir) = &args.against {
        let other: Vec<&RunFigures> = runs.iter().filter(|r| r.build.is_some()).collect();
        let m = medians_of(&other, Vec::new(), Some(dir.clone()));
        this_over_against = Some(Ratios {
            end_to_end_p50: medians[0].end_to_end_p50_us / m.end_to_end_p50_us,
            end_to_end_p99: medians[0].end_to_end_p99_us / m.end_to_end_p99_us,
            neural_p99: medians[0].neural_p99_us / m.neural_p99_us,
        });
        medians.push(m);
    }
    let mut versus_over_config = None;
    if let Some(file) = &args.versus {
        let other: Vec<&RunFigures> = runs.iter().filter(|r| r.versus.is_some()).collect();
        let mut m = medians_of(&other, Vec::new(), None);
        m.versus = Some(file.clone());
        versus_over_config = Some(Ratios {
            end_to_end_p50: m.end_to_end_p50_us / medians[0].end_to_end_p50_us,
            end_to_end_p99: m.end_to_end_p99_us / medians[0].end_to_end_p99_us,
            neural_p99: m.neural_p99_us / medians[0].neural_p99_us,
        });
        medians.push(m);
    }
    let m0 = &medians[0];
    let figures = Figures {
        seconds: args.seconds,
        cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
        load_average_1min_at_start: load,
        targets: Targets {
            end_to_end_p99_le_150us: m0.end_to_end_p99_us <= 150.0,
            end_to_end_p999_le_500us: m0.end_to_end_p999_us <= 500.0,
            no_sample_lost: runs.iter().all(|r| {
                r.samples_lost == 0 && r.samples_sent > 0 && r.samples_received >= r.samples_sent
            }),
            cost_per_hop_le_1_25x_raw_hop: m0.cost_per_hop_over_raw_hop <= 1.25,
        },
        false_faults_per_hour: m0.false_faults_per_hour,
        pipeline_false_faults_per_hour: m0.pipeline_false_faults_per_hour,
        runs,
        medians,
        with_over_without_end_to_end_p99: with_over_without,
        this_over_against,
        versus_over_config,
        compute_floor: compute,
        ipc_floor,
        ipc_floor_lost: ipc_lost,
    };
    print_table(&figures);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&figures)?)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// What one run starts: the stages beyond the config's, the build (None: this one) and the
/// pipeline file (None: `--config`).
struct Variant<'a> {
    with: &'a [String],
    build: Option<&'a Path>,
    versus: Option<&'a Path>,
}

fn medians_of(runs: &[&RunFigures], with: Vec<String>, build: Option<PathBuf>) -> Medians {
    let of = |f: &dyn Fn(&RunFigures) -> f64| median(runs.iter().map(|r| f(r)).collect());
    let e2e =
        |r: &RunFigures, f: fn(&LatencyReport) -> f64| r.end_to_end.as_ref().map_or(f64::NAN, f);
    Medians {
        with,
        build,
        versus: None,
        runs: runs.len(),
        end_to_end_p50_us: of(&|r| e2e(r, |l| l.p50_us)),
        end_to_end_p99_us: of(&|r| e2e(r, |l| l.p99_us)),
        end_to_end_p999_us: of(&|r| e2e(r, |l| l.p999_us)),
        neural_p99_us: of(&|r| r.neural.as_ref().map_or(f64::NAN, |l| l.p99_us)),
        neural_p99_over_end_to_end_p99: of(&|r| r.neural_p99_over_end_to_end_p99),
        end_to_end_p99_over_raw_hop_p99: of(&|r| r.end_to_end_p99_over_raw_hop_p99),
        cost_per_hop_over_raw_hop: of(&|r| r.cost_per_hop_over_raw_hop),
        false_faults_per_hour: of(&|r| r.false_faults_per_hour),
        pipeline_false_faults_per_hour: of(&|r| r.pipeline_false_faults_per_hour),
        samples_lost: runs.iter().map(|r| r.samples_lost).sum(),
        ros2_raw_dds_p50_us: runs
            .iter()
            .any(|r| r.ros2_raw_dds.is_some())
            .then(|| of(&|r| r.ros2_raw_dds.as_ref().map_or(f64::NAN, |d| d.p50_us))),
        ros2_raw_dds_p99_us: runs
            .iter()
            .any(|r| r.ros2_raw_dds.is_some())
            .then(|| of(&|r| r.ros2_raw_dds.as_ref().map_or(f64::NAN, |d| d.p99_us))),
    }
}

/// One run of the pipeline under the supervisor, measured.
#[allow(clippy::too_many_arguments)]
fn run_pipeline(
    args: &Args,
    bin_dir: &Path,
    variant: &Variant,
    root: &Path,
    env: &[(&str, String); 2],
    compute: &LatencyReport,
    ipc_floor: &LatencyReport,
) -> Result<RunFigures> {
    let (with, build) = (variant.with, variant.build);
    let summary_path = root.join("summary.json");
    std::fs::create_dir_all(root)?;
    let _ = std::fs::remove_file(&summary_path);
    // Another build runs in its own checkout, with its own copy of the config.
    let (supervisor, workdir) = match build {
        None => (bin_dir.join("clearance-supervisor"), PathBuf::from(".")),
        Some(dir) => (
            dir.join("target/release/clearance-supervisor"),
            dir.to_path_buf(),
        ),
    };
    let base_config = workdir.join(variant.versus.unwrap_or(&args.config));
    let settings: Vec<Setting> = with.iter().filter_map(|w| Setting::parse(w)).collect();
    let config = if settings.is_empty() {
        base_config.clone()
    } else {
        with_settings(&base_config, root, &settings)?
    };
    let config = std::path::absolute(&config)?;
    let mut cmd = Command::new(&supervisor);
    cmd.current_dir(&workdir);
    cmd.arg("--config")
        .arg(&config)
        .arg("--max-seconds")
        .arg(format!("{}", args.seconds))
        .arg("--summary-json")
        .arg(&summary_path);
    for stage in with.iter().filter(|w| Setting::parse(w).is_none()) {
        cmd.arg("--enable").arg(stage);
    }
    let (event_log, staleness_limit_ns) = alert_event_log(&base_config)?;
    let event_log = workdir.join(event_log);
    let probe = (!args.no_stall_probe).then(|| {
        let cpus: Vec<usize> =
            (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect();
        stalls::StallProbe::start(&cpus, 2_000_000)
    });
    let run_from_ns = clearance_messages::monotonic_ns();
    let run_to_ns = run_from_ns + (args.seconds * 1e9) as u64;
    let mut sup = cmd
        .envs(env.iter().cloned())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("start {}", supervisor.display()))?;
    let sup_pid = sup.id();
    // The ROS 2 publisher and the raw DDS reader (placed like acquire), from the same build.
    let peers = if ros2::is_ros2(&base_config) {
        let (acquire_rt, _) = first_hop_placement(&base_config)?;
        // Real-time like ros2_control's loop (a publisher at normal priority stalls past the
        // staleness limit under load: docs/ros2.md), above infer's 40 on CPU 0.
        let play_rt = Realtime {
            cpus: vec![0],
            fifo_priority: Some(45),
            ..Default::default()
        };
        let dir = build.map_or(bin_dir.to_path_buf(), |d| d.join("target/release"));
        Some(ros2::Peers::start(
            &dir,
            root,
            args.seconds,
            &acquire_rt,
            &play_rt,
            place,
        )?)
    } else {
        None
    };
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
    let ros2_raw_dds = peers.map(ros2::Peers::finish).transpose()?;
    let (machine_stalls, stall_list) = probe.map(|p| p.finish()).unwrap_or_default();
    if !status.success() {
        bail!("the supervisor exited with {status}");
    }
    // The alert writes the log anew each run; the time window keeps out anything older.
    let faults = std::fs::read_to_string(&event_log)
        .map(|log| stalls::faults_in_window(&log, run_from_ns, run_to_ns, &stall_list))
        .unwrap_or_default();
    let faults_explained_by_machine_stalls = faults
        .iter()
        .filter(|f| f.explained_by_machine(staleness_limit_ns))
        .count() as u64;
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
    let alert = topic("clearance/alert");
    let received = alert.as_ref().and_then(|t| t["seqs"].as_u64()).unwrap_or(0);
    let lost: u64 = summary["topics"]
        .as_array()
        .map(|ts| ts.iter().filter_map(|t| t["lost"].as_u64()).sum())
        .unwrap_or(0);
    // The first FAULT is the start-up state (no data yet): not an alarm.
    let false_faults = summary["faults_entered_while_running"]
        .as_u64()
        .unwrap_or(0)
        .saturating_sub(1);
    let run_s = summary["seconds"].as_f64().unwrap_or(args.seconds);

    let e2e_p50 = end_to_end.as_ref().map_or(f64::NAN, |l| l.p50_us);
    let e2e_p99 = end_to_end.as_ref().map_or(f64::NAN, |l| l.p99_us);
    let cost_per_hop = (e2e_p50 - compute.p50_us) / 3.0; // acquire -> fk -> distance -> alert
    Ok(RunFigures {
        with: with.to_vec(),
        build: build.map(Path::to_path_buf),
        versus: variant.versus.map(Path::to_path_buf),
        seconds: run_s,
        samples_sent: sent,
        samples_received: received,
        samples_lost: lost,
        processes,
        false_faults,
        false_faults_per_hour: false_faults as f64 * 3600.0 / run_s.max(1e-9),
        pipeline_false_faults_per_hour: (faults.len() as u64)
            .saturating_sub(faults_explained_by_machine_stalls)
            as f64
            * 3600.0
            / run_s.max(1e-9),
        faults,
        faults_explained_by_machine_stalls,
        machine_stalls,
        ros2_raw_dds,
        alert_states: alert.map(|a| a["alerts"].clone()).unwrap_or(Value::Null),
        end_to_end_p99_over_raw_hop_p99: e2e_p99 / ipc_floor.p99_us,
        neural_p99_over_end_to_end_p99: neural.as_ref().map_or(f64::NAN, |l| l.p99_us) / e2e_p99,
        pipeline_cost_per_hop_us: cost_per_hop,
        cost_per_hop_over_raw_hop: cost_per_hop / ipc_floor.p50_us,
        end_to_end,
        neural,
        hops,
    })
}

/// The alert's event log (`[alert] event_log`, relative to the working directory) and staleness
/// limit (`[alert] staleness_limit_ms`, default 10) of the pipeline file.
/// A `--with` that changes the config instead of starting a stage: `TABLE.KEY=VALUE`, or `mesh`
/// (the distance stage computes the mesh clearance too: `distance.mesh=true`).
struct Setting {
    table: String,
    key: String,
    value: String,
}

impl Setting {
    fn parse(with: &str) -> Option<Setting> {
        let with = if with == "mesh" {
            "distance.mesh=true"
        } else {
            with
        };
        let (path, value) = with.split_once('=')?;
        let (table, key) = path.split_once('.')?;
        Some(Setting {
            table: table.trim().to_owned(),
            key: key.trim().to_owned(),
            value: value.trim().to_owned(),
        })
    }
}

/// A copy of `config` in `root` with the settings written into their tables (relative paths in
/// it resolve from the working directory, the repository root, as the original's do).
fn with_settings(config: &Path, root: &Path, settings: &[Setting]) -> Result<PathBuf> {
    let text =
        std::fs::read_to_string(config).with_context(|| format!("read {}", config.display()))?;
    let mut doc: toml::Table = text
        .parse()
        .with_context(|| format!("parse {}", config.display()))?;
    for s in settings {
        let value: toml::Value = format!("v = {}", s.value)
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .with_context(|| {
                format!(
                    "--with {}.{}={}: the value is not TOML",
                    s.table, s.key, s.value
                )
            })?;
        let table = doc
            .entry(s.table.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(table) = table.as_table_mut() else {
            bail!("{}: [{}] is not a table", config.display(), s.table);
        };
        table.insert(s.key.clone(), value);
    }
    let path = root.join("bench-with.toml");
    std::fs::write(&path, toml::to_string(&doc)?)
        .with_context(|| format!("write {}", path.display()))?;
    Ok(path)
}

fn alert_event_log(config: &Path) -> Result<(PathBuf, u64)> {
    let text =
        std::fs::read_to_string(config).with_context(|| format!("read {}", config.display()))?;
    let doc: toml::Table = text
        .parse()
        .with_context(|| format!("parse {}", config.display()))?;
    let alert = doc.get("alert").and_then(|a| a.as_table());
    let log = alert
        .and_then(|a| a.get("event_log"))
        .and_then(|v| v.as_str())
        .unwrap_or("alert-events.jsonl");
    let limit_ms = alert
        .and_then(|a| a.get("staleness_limit_ms"))
        .and_then(|v| v.as_integer())
        .unwrap_or(10);
    Ok((PathBuf::from(log), limit_ms.max(0) as u64 * 1_000_000))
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
    for r in &f.runs {
        println!(
            "run: {} s at 1 kHz on {} CPUs{}{}",
            r.seconds.round(),
            f.cpus,
            if r.with.is_empty() {
                String::new()
            } else {
                format!(", with {}", r.with.join(", "))
            },
            r.build
                .as_ref()
                .map_or(String::new(), |d| format!(", the build in {}", d.display()))
        );
        println!("{}", LatencyReport::header());
        for l in r
            .end_to_end
            .iter()
            .chain(r.neural.iter())
            .chain(r.hops.iter())
        {
            println!("{}", l.row());
        }
        println!(
            "samples sent {} received {} lost {}; false FAULTs {} ({:.1} per hour); e2e p99 / raw hop p99 {:.2}; neural p99 / e2e p99 {:.2}",
            r.samples_sent,
            r.samples_received,
            r.samples_lost,
            r.false_faults,
            r.false_faults_per_hour,
            r.end_to_end_p99_over_raw_hop_p99,
            r.neural_p99_over_end_to_end_p99
        );
        if let Some(d) = &r.ros2_raw_dds {
            println!(
                "ROS 2: end to end is the JointState header stamp -> the alert's decision; raw DDS one-way (stamp -> arrival at a reader placed like acquire, same messages): p50 {:.1} / p99 {:.1} / p99.9 {:.1} / max {:.1} µs over {}",
                d.p50_us, d.p99_us, d.p999_us, d.max_us, d.count
            );
        }
        if !r.machine_stalls.is_empty() {
            let stalls: Vec<String> = r
                .machine_stalls
                .iter()
                .map(|m| {
                    format!(
                        "CPU {}{}: {} over 1 ms, {} over 5 ms, {} over 10 ms, max {:.1} ms",
                        m.cpu,
                        if m.fifo {
                            ""
                        } else {
                            " (no SCHED_FIFO: not conclusive)"
                        },
                        m.over_1ms,
                        m.over_5ms,
                        m.over_10ms,
                        m.max_late_us / 1e3
                    )
                })
                .collect();
            println!(
                "machine stalls (SCHED_FIFO 99 probe): {}",
                stalls.join("; ")
            );
            println!(
                "FAULT entries {}: {} explained by a machine stall, pipeline false FAULTs {:.1} per hour",
                r.faults.len(),
                r.faults_explained_by_machine_stalls,
                r.pipeline_false_faults_per_hour
            );
        }
        println!(
            "{:<24} {:>7} {:>8} {:>12} {:>10} {:>10}",
            "process", "pid", "cpu %", "rss start kB", "rss end kB", "peak kB"
        );
        for p in &r.processes {
            println!(
                "{:<24} {:>7} {:>8.1} {:>12} {:>10} {:>10}",
                p.name, p.pid, p.cpu_percent, p.rss_start_kb, p.rss_end_kb, p.peak_rss_kb
            );
        }
    }
    println!("{}", f.compute_floor.row());
    println!("{}", f.ipc_floor.row());
    println!(
        "IPC floor lost {}; load average at start {:.2}",
        f.ipc_floor_lost, f.load_average_1min_at_start
    );
    for m in &f.medians {
        println!(
            "median of {} run(s){}: e2e p50 {:.1} / p99 {:.1} / p99.9 {:.1} µs, e2e p99 = {:.2} x raw hop p99, cost per hop {:.2} x raw hop, neural p99 {:.1} µs ({:.2} x e2e p99), false FAULTs {:.1} per hour ({:.1} the pipeline's), lost {}",
            m.runs,
            if m.with.is_empty() { String::new() } else { format!(" with {}", m.with.join(", ")) }
                + &m.build.as_ref().map_or(String::new(), |d| format!(" of the build in {}", d.display()))
                + &m.versus.as_ref().map_or(String::new(), |f| format!(" of {}", f.display())),
            m.end_to_end_p50_us,
            m.end_to_end_p99_us,
            m.end_to_end_p999_us,
            m.end_to_end_p99_over_raw_hop_p99,
            m.cost_per_hop_over_raw_hop,
            m.neural_p99_us,
            m.neural_p99_over_end_to_end_p99,
            m.false_faults_per_hour,
            m.pipeline_false_faults_per_hour,
            m.samples_lost
        );
        if let (Some(p50), Some(p99)) = (m.ros2_raw_dds_p50_us, m.ros2_raw_dds_p99_us) {
            println!(
                "  ROS 2: JointState stamp -> decision p50 {:.1} / p99 {:.1} µs beside raw DDS one-way p50 {p50:.1} / p99 {p99:.1} µs",
                m.end_to_end_p50_us, m.end_to_end_p99_us
            );
        }
    }
    if let Some(r) = &f.this_over_against {
        println!(
            "this build / the other: e2e p50 {:.2}, e2e p99 {:.2}, neural p99 {:.2} (issue 22: p50 and p99 <= 1.05)",
            r.end_to_end_p50, r.end_to_end_p99, r.neural_p99
        );
    }
    if let Some(r) = f.with_over_without_end_to_end_p99 {
        println!("end-to-end p99 with / without: {r:.2} (target <= 1.1)");
    }
    if let Some(r) = &f.versus_over_config {
        println!(
            "--versus / --config: e2e p50 {:.2}, e2e p99 {:.2}, neural p99 {:.2} (issue 24, four arms / two: e2e p99 <= 1.25)",
            r.end_to_end_p50, r.end_to_end_p99, r.neural_p99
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_is_table_key_value_and_mesh_is_one() {
        let s = Setting::parse("infer.anticipate_lead_us = 200").unwrap();
        assert_eq!(
            (s.table.as_str(), s.key.as_str(), s.value.as_str()),
            ("infer", "anticipate_lead_us", "200")
        );
        let m = Setting::parse("mesh").unwrap();
        assert_eq!(
            (m.table.as_str(), m.key.as_str(), m.value.as_str()),
            ("distance", "mesh", "true")
        );
        // A stage's name is no setting: it is started with --enable.
        assert!(Setting::parse("record").is_none());
        assert!(Setting::parse("view").is_none());
    }

    #[test]
    fn settings_are_written_into_a_copy_of_the_config() {
        let root =
            std::env::temp_dir().join(format!("clearance-bench-with-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        let config = root.join("in.toml");
        std::fs::write(
            &config,
            "[infer]\nmodel = \"m.onnx\"\n[alert]\nwarn_axis_m = 0.2\n",
        )
        .unwrap();
        let settings = [
            Setting::parse("infer.anticipate_lead_us=200").unwrap(),
            Setting::parse("mesh").unwrap(),
        ];
        let out = with_settings(&config, &root, &settings).unwrap();
        let doc: toml::Table = std::fs::read_to_string(&out).unwrap().parse().unwrap();
        assert_eq!(doc["infer"]["anticipate_lead_us"].as_integer(), Some(200));
        assert_eq!(doc["infer"]["model"].as_str(), Some("m.onnx"));
        assert_eq!(doc["distance"]["mesh"].as_bool(), Some(true));
        assert_eq!(doc["alert"]["warn_axis_m"].as_float(), Some(0.2));
        // A value that is not TOML is an error naming the setting.
        let bad = [Setting::parse("infer.model=not toml").unwrap()];
        let err = with_settings(&config, &root, &bad).unwrap_err().to_string();
        assert!(err.contains("infer.model=not toml"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
