//! clearance-sim-ndi: a simulated NDI position sensor (Combined API over TCP) for tests and
//! hardware-free demos of the `kortex` backend's base poses.
//!
//! `clearance-sim-ndi [--port 0] [--tool "qw,qx,qy,qz,tx,ty,tz"]... [--missing N]
//!  [--out-of-volume N] [--corrupt-every N] [--silent-after-s S] [--freeze-tag TAG]
//!  [--control PATH]`
//!
//! Prints `tcp=ADDR` on stdout once it listens. Tool poses: quaternion (scalar first) and
//! translation in mm, as the tracker reports them. Runs until SIGINT/SIGTERM. It speaks the
//! Combined API as a Polaris Vega does (docs/hardware.md): PlusToolkit's ndicapi and
//! scikit-surgerynditracker work against it.
//!
//! `--control PATH`: a UNIX stream socket for faults at run time, one command per line, each
//! answered `ok` or `error <why>`: `silence MS` (answer nothing), `freeze MS` (the same frame
//! number and poses), `out-of-volume MS` (every tool out of the measurement volume), `missing
//! TOOL MS` (tool TOOL, 1-based, not seen: one cart's marker hidden).
//!
//! One `--tool` per cart, in arm order (two to four: tool k is arm k's, `[kortex.tracker]
//! calibration` has one entry each); without any, two tools.

use anyhow::{bail, Context, Result};
use clap::Parser;
use clearance_hardware::ndi::sim::{SimBehaviour, SimNdi, SimTool, DEFAULT_FREEZE_TAG};
use clearance_hardware::ndi::MarkerPose;
use clearance_hardware::sim_control::ControlServer;
use std::io::Write;
use std::net::IpAddr;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "simulated NDI position sensor (Combined API over TCP)"
)]
struct Args {
    /// Set when the supervisor starts the simulator as a stage (it passes `--config
    /// <pipeline.toml>` first): the simulator then registers an iceoryx2 node under the
    /// pipeline's [isolation], which is how the supervisor sees a stage up. Nothing else is read.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// TCP port (Vega: 8765); 0 = ephemeral.
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// A tool pose "qw,qx,qy,qz,tx,ty,tz" (mm), one per tool, in handle order.
    #[arg(long = "tool")]
    tools: Vec<String>,
    /// Report tool N (1-based) as missing.
    #[arg(long)]
    missing: Vec<usize>,
    /// Report tool N (1-based) as partially out of volume.
    #[arg(long)]
    out_of_volume: Vec<usize>,
    /// Corrupt the CRC of every N-th BX reply (0 = never).
    #[arg(long, default_value_t = 0)]
    corrupt_every: u64,
    /// Stop answering BX after this many seconds.
    #[arg(long)]
    silent_after_s: Option<f64>,
    #[arg(long, default_value_t = 60.0)]
    rate_hz: f64,
    /// The firmware named by the `Freeze Tag` line of the VER:0 reply.
    #[arg(long, default_value = DEFAULT_FREEZE_TAG)]
    freeze_tag: String,
    /// Fault-control socket (UNIX stream): see the module documentation.
    #[arg(long)]
    control: Option<std::path::PathBuf>,
}

fn parse_tool(s: &str) -> Result<MarkerPose> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--tool {s:?}: not 7 numbers"))?;
    if v.len() != 7 {
        bail!(
            "--tool {s:?}: expected qw,qx,qy,qz,tx,ty,tz (7 numbers), got {}",
            v.len()
        );
    }
    Ok(MarkerPose {
        q: [v[0], v[1], v[2], v[3]],
        t_mm: [v[4], v[5], v[6]],
        error_mm: 0.15,
    })
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let args = Args::parse();
    let _node = match &args.config {
        Some(path) => Some(clearance_runtime::register_presence(path, "sim-ndi")?),
        None => None,
    };
    let mut tools = args
        .tools
        .iter()
        .map(|s| parse_tool(s))
        .collect::<Result<Vec<_>>>()?;
    if tools.is_empty() {
        // Two markers: robot 1's at the tracker's origin and robot 2's 0.8 m to the side.
        tools.push(parse_tool("1,0,0,0,0,0,-1500")?);
        tools.push(parse_tool("1,0,0,0,800,0,-1500")?);
    }
    let tools = tools
        .into_iter()
        .enumerate()
        .map(|(i, pose)| SimTool {
            pose,
            missing: args.missing.contains(&(i + 1)),
            out_of_volume: args.out_of_volume.contains(&(i + 1)),
        })
        .collect();
    let sim = SimNdi::start_with_firmware(
        args.bind,
        args.port,
        SimBehaviour {
            tools,
            rate_hz: args.rate_hz,
            corrupt_every: args.corrupt_every,
            silent: false,
        },
        &args.freeze_tag,
    )
    .context("bind the simulator's socket")?;
    let faults = sim.faults();
    let _control =
        ControlServer::for_option(args.control.as_deref(), move |line| faults.command(line))?;
    let stop = sim.stop_flag();
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("signal handler")?;
    println!("tcp={}", sim.addr());
    std::io::stdout().flush()?;
    let start = Instant::now();
    let mut silent = false;
    while !stop.load(Ordering::SeqCst) {
        if !silent
            && args
                .silent_after_s
                .is_some_and(|s| start.elapsed().as_secs_f64() >= s)
        {
            sim.update(|b| b.silent = true);
            silent = true;
            tracing::info!("sim-ndi now silent");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    tracing::info!(frames_served = sim.bx_served(), "sim-ndi stopped");
    Ok(())
}
