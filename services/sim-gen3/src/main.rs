//! clearance-sim-gen3: a simulated Kinova Gen3 speaking the Kortex API on real sockets (TCP
//! sessions, UDP BaseCyclic feedback), the stand-in for an arm in tests and in a hardware-free
//! demo of the `kortex` acquire backend.
//!
//! `clearance-sim-gen3 [--bind 127.0.0.1] [--tcp-port 0] [--udp-port 0] [--scenario FILE --arm 1..4]
//!  [--drop-every N] [--drop-probability P] [--delay-us D] [--jitter-us J] [--seed S]
//!  [--control PATH]`
//!
//! `--control PATH`: a UNIX stream socket for faults at run time, one command per line, each
//! answered `ok` or `error <why>`: `drop-link MS` (close every connection, refuse new ones for
//! MS), `delay MS DURATION_MS` (every reply MS late for DURATION_MS), `refuse-login DURATION_MS`
//! (the wrong-credentials answer to every login), `nan DURATION_MS` (NaN joint positions).
//!
//! Prints one line `tcp=ADDR udp=ADDR` on stdout once both sockets listen (port 0 = ephemeral).
//! Credentials: --username/--password, else KORTEX_USERNAME/KORTEX_PASSWORD, else admin/admin;
//! a client with other credentials is refused. Runs until SIGINT/SIGTERM.

use anyhow::{Context, Result};
use clap::Parser;
use clearance_hardware::kortex::sim::{Impairments, SimConfig, SimGen3, Still, Trajectory};
use clearance_hardware::kortex::Credentials;
use clearance_hardware::sim_control::ControlServer;
use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(version, about = "simulated Kinova Gen3 (Kortex API on TCP and UDP)")]
struct Args {
    /// Set when the supervisor starts the simulator as a stage (it passes `--config
    /// <pipeline.toml>` first): the simulator then registers an iceoryx2 node under the
    /// pipeline's [isolation], which is how the supervisor sees a stage up. Nothing else is read.
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// TCP port (Kortex: 10000); 0 = ephemeral.
    #[arg(long, default_value_t = 0)]
    tcp_port: u16,
    /// UDP port (Kortex: 10001); 0 = ephemeral.
    #[arg(long, default_value_t = 0)]
    udp_port: u16,
    #[arg(long)]
    username: Option<String>,
    #[arg(long)]
    password: Option<String>,
    /// A mock scenario (acquire's format) whose joint trajectory this arm plays.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Which arm of the scenario this simulator is (1 to the scenario's arm count, at most 4:
    /// one process per arm, as one Gen3 per cart).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=4))]
    arm: u8,
    /// Without a scenario: a fixed pose, 7 joint angles in rad, comma separated.
    #[arg(long, value_delimiter = ',', num_args = 7)]
    pose: Option<Vec<f64>>,
    /// Drop the response to every N-th RefreshFeedback (0 = never).
    #[arg(long, default_value_t = 0)]
    drop_every: u64,
    /// Drop each RefreshFeedback response with this probability.
    #[arg(long, default_value_t = 0.0)]
    drop_probability: f64,
    /// Delay every UDP response by this many microseconds ...
    #[arg(long, default_value_t = 0)]
    delay_us: u64,
    /// ... plus a uniform random extra up to this many microseconds.
    #[arg(long, default_value_t = 0)]
    jitter_us: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fault-control socket (UNIX stream): see the module documentation.
    #[arg(long)]
    control: Option<PathBuf>,
}

fn trajectory(args: &Args) -> Result<Arc<dyn Trajectory>> {
    if let Some(path) = &args.scenario {
        let arm = clearance_sim_gen3::scenario_arm(path, args.arm)
            .with_context(|| format!("scenario {}", path.display()))?;
        return Ok(Arc::new(arm));
    }
    let pose = args
        .pose
        .clone()
        .unwrap_or_else(|| vec![0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5]);
    Ok(Arc::new(Still(
        pose.try_into().expect("clap checks 7 values"),
    )))
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let args = Args::parse();
    let _node = match &args.config {
        Some(path) => Some(clearance_runtime::register_presence(path, "sim-gen3")?),
        None => None,
    };
    let credentials = Credentials::from_config_or_env(None);
    let credentials = Credentials {
        username: args.username.clone().unwrap_or(credentials.username),
        password: args.password.clone().unwrap_or(credentials.password),
    };
    let cfg = SimConfig {
        bind: args.bind,
        tcp_port: args.tcp_port,
        udp_port: args.udp_port,
        credentials,
        impairments: Impairments {
            drop_every: args.drop_every,
            drop_probability: args.drop_probability,
            delay: Duration::from_micros(args.delay_us),
            jitter: Duration::from_micros(args.jitter_us),
            seed: args.seed,
        },
    };
    let sim = SimGen3::start(cfg, trajectory(&args)?).context("bind the simulator's sockets")?;
    let faults = sim.faults();
    let _control =
        ControlServer::for_option(args.control.as_deref(), move |line| faults.command(line))?;
    let stop = sim.stop_flag();
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("signal handler")?;
    println!("tcp={} udp={}", sim.tcp_addr(), sim.udp_addr());
    std::io::stdout().flush()?;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let c = sim.counters();
    tracing::info!(
        sessions = c.sessions.load(Ordering::Relaxed),
        refused = c.refused_logins.load(Ordering::Relaxed),
        feedback_requests = c.feedback_requests.load(Ordering::Relaxed),
        dropped = c.feedback_dropped.load(Ordering::Relaxed),
        "sim-gen3 stopped"
    );
    sim.stop();
    Ok(())
}
