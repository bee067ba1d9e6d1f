//! clearance-ros2-play: a mock scenario played into ROS 2, the stand-in for a dual-arm ros2_kortex
//! launch (docs/ros2.md): `scripts/demo --ros2` runs config/ros2.toml against it, and the latency
//! bench (`clearance-bench-latency --config config/bench-ros2.toml`) uses it as the publisher
//! and, with `listen`, as the raw DDS peer beside acquire.
//!
//! - `play`: the scenario's samples (shared/scenario, the mock backend's own) as
//!   `sensor_msgs/msg/JointState` on `/joint_states` (joints `arm_1_joint_1` .. `arm_2_joint_7`,
//!   positions and velocities, the header stamped when the message is written) paced at the
//!   scenario's rate by the runtime's [`Pacer`], and both bases on `/tf_static` (`world` ->
//!   `arm_1_base_link` at the origin, `world` -> `arm_2_base_link` at the scenario's base2),
//!   as robot_state_publisher latches them. Reliable, volatile, depth 10 (joint_state_broadcaster)
//!   or best effort (`--best-effort`).
//! - `listen`: reads `/joint_states` as acquire does and writes the raw DDS one-way latency of
//!   every message (header stamp to arrival on this machine's clock) as percentiles in JSON.
//!
//! Exit codes: 0 done or stopped by SIGINT/SIGTERM, 1 error.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context as _, Result};
use clap::{Args as ClapArgs, Parser, Subcommand};
use clearance_kinematics::BasePose;
use clearance_messages::{monotonic_ns, ArmState, JOINTS};
use clearance_ros2::msg::{
    Header, JointState, Quaternion, TfMessage, Transform, TransformStamped, Vector3,
};
use clearance_ros2::time::{date, now_stamp, realtime_ns, Dated};
use clearance_ros2::{Context, Qos};
use clearance_runtime::pacing::Pacer;
use clearance_runtime::{logging, sleep_until_or, Shutdown};
use clearance_scenario::Scenario;

#[derive(Parser)]
#[command(
    version,
    about = "a mock scenario into ROS 2 (JointState, /tf_static), and a raw DDS peer"
)]
struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Publish the scenario as JointState at its rate, the bases on /tf_static.
    Play(PlayArgs),
    /// Read /joint_states and write the one-way latency (header stamp to arrival) as JSON.
    Listen {
        #[arg(long)]
        seconds: f64,
        #[arg(long)]
        json: PathBuf,
        #[arg(long)]
        best_effort: bool,
    },
}

#[derive(ClapArgs)]
struct PlayArgs {
    /// The mock scenario (config/scenarios/*.toml).
    #[arg(long, default_value = "config/scenarios/approach.toml")]
    scenario: PathBuf,
    /// Messages per second (default: the scenario's rate).
    #[arg(long)]
    rate: Option<f64>,
    /// Stop after this many seconds (0: after the scenario, or never with --repeat).
    #[arg(long, default_value_t = 0.0)]
    seconds: f64,
    /// From the start again after the scenario's end.
    #[arg(long)]
    repeat: bool,
    /// Best-effort writer (the sensor-data profile) instead of reliable.
    #[arg(long)]
    best_effort: bool,
    /// Wait until this many JointState readers are discovered before the first message (at
    /// most --wait-s; 0: do not wait).
    #[arg(long, default_value_t = 1)]
    wait_readers: usize,
    #[arg(long, default_value_t = 60.0)]
    wait_s: f64,
}

const TOPIC: &str = "/joint_states";
const FRAMES: [&str; 2] = ["arm_1_base_link", "arm_2_base_link"];

/// Both arms' joints as one JointState, as a dual-arm joint_state_broadcaster sends them.
fn joint_state(s: &ArmState, names: &[String]) -> JointState {
    JointState {
        header: Header {
            stamp: now_stamp(),
            frame_id: String::new(),
        },
        name: names.to_vec(),
        // One value per name: the two arms' (the arrays' slots past them are not joints).
        position: s.q[..names.len()].to_vec(),
        velocity: s.dq[..names.len()].to_vec(),
        effort: Vec::new(),
    }
}

fn transform(child: &str, pose: &BasePose) -> TransformStamped {
    let iso = pose.to_isometry();
    let (t, r) = (iso.translation.vector, iso.rotation);
    TransformStamped {
        header: Header {
            stamp: now_stamp(),
            frame_id: "world".into(),
        },
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: Quaternion {
                x: r.i,
                y: r.j,
                z: r.k,
                w: r.w,
            },
        },
    }
}

fn play(a: &PlayArgs, shutdown: &Shutdown) -> Result<()> {
    let PlayArgs {
        scenario,
        rate,
        seconds,
        repeat,
        best_effort,
        wait_readers,
        wait_s,
    } = a;
    let (seconds, repeat, best_effort, wait_readers, wait_s) =
        (*seconds, *repeat, *best_effort, *wait_readers, *wait_s);
    let sc = Scenario::load(scenario).with_context(|| format!("{}", scenario.display()))?;
    let rate = rate.unwrap_or(sc.rate_hz);
    anyhow::ensure!(
        rate > 0.0 && rate <= 10_000.0,
        "--rate {rate}: must be in (0, 10000]"
    );
    let ctx = Context::from_env()?;
    let qos = if best_effort {
        Qos::BestEffort { depth: 10 }
    } else {
        Qos::Reliable { depth: 10 }
    };
    let joints = ctx.writer::<JointState>(TOPIC, qos)?;
    let tf_static = ctx.writer::<TfMessage>("/tf_static", Qos::Latched)?;
    let names: Vec<String> = ["arm_1_", "arm_2_"]
        .iter()
        .flat_map(|p| (1..=JOINTS).map(move |j| format!("{p}joint_{j}")))
        .collect();
    // Latched: a reader that joins later still gets the tree.
    tf_static
        .write(
            TfMessage {
                transforms: vec![
                    transform(FRAMES[0], &BasePose::from_xyz_yaw(0.0, 0.0, 0.0, 0.0)),
                    transform(FRAMES[1], &sc.base2.pose()),
                ],
            },
            None,
        )
        .map_err(|e| anyhow::anyhow!("/tf_static: {e:?}"))?;
    if wait_readers > 0 {
        let end = monotonic_ns() + (wait_s * 1e9) as u64;
        while ctx.readers_of(TOPIC) < wait_readers {
            if shutdown.requested() {
                return Ok(());
            }
            if monotonic_ns() > end {
                tracing::warn!(
                    wait_readers,
                    wait_s,
                    "JointState readers not matched: playing anyway"
                );
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    tracing::info!(
        scenario = %sc.name,
        rate_hz = rate,
        samples = sc.len(),
        domain_id = ctx.domain_id(),
        best_effort,
        "playing into ROS 2"
    );
    let stop_at = (seconds > 0.0).then(|| monotonic_ns() + (seconds * 1e9) as u64);
    let mut pacer = Pacer::new((1e9 / rate).round() as u64);
    let (mut sent, mut errors) = (0u64, 0u64);
    'outer: loop {
        for s in sc.run(1) {
            let due = pacer.next_due(monotonic_ns());
            if stop_at.is_some_and(|t| due >= t) || !sleep_until_or(due, || shutdown.requested()) {
                break 'outer;
            }
            match joints.write(joint_state(&s, &names), None) {
                Ok(()) => sent += 1,
                Err(e) => {
                    errors += 1;
                    if errors.is_power_of_two() {
                        tracing::warn!(errors, error = ?e, "JointState write failed");
                    }
                }
            }
        }
        if !repeat && stop_at.is_none() {
            break;
        }
    }
    tracing::info!(sent, errors, late = pacer.late, "played");
    Ok(())
}

fn listen(seconds: f64, json: &Path, best_effort: bool, shutdown: &Shutdown) -> Result<()> {
    let ctx = Context::from_env()?;
    let qos = if best_effort {
        Qos::BestEffort { depth: 10 }
    } else {
        Qos::Reliable { depth: 10 }
    };
    let mut reader = ctx.reader::<JointState>(TOPIC, qos)?;
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let end = monotonic_ns() + (seconds * 1e9) as u64;
    let (mut refused, mut messages) = (0u64, 0u64);
    while monotonic_ns() < end && !shutdown.requested() {
        let mut got = false;
        while let Ok(Some(s)) = reader.take_next_sample() {
            got = true;
            let t_receive = monotonic_ns();
            messages += 1;
            // The acquire source's own dating (time.rs): the stamp on this machine's clock.
            match date(&s.value().header.stamp, realtime_ns(), t_receive, u64::MAX) {
                Dated::At(t) => hist.saturating_record(t_receive.saturating_sub(t).max(1)),
                _ => refused += 1,
            }
        }
        if !got {
            // A short sleep, not a poll: the figure is the DDS path's, read within ~50 µs.
            std::thread::sleep(Duration::from_micros(50));
        }
    }
    let us = |q: f64| hist.value_at_quantile(q) as f64 / 1e3;
    let report = serde_json::json!({
        "name": "raw DDS one-way (JointState stamp -> arrival)",
        "count": hist.len(),
        "messages": messages,
        "undated": refused,
        "p50_us": us(0.5),
        "p99_us": us(0.99),
        "p999_us": us(0.999),
        "max_us": hist.max() as f64 / 1e3,
    });
    std::fs::write(json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("write {}", json.display()))?;
    tracing::info!(%report, "listened");
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("ros2-play");
    let run = || -> Result<()> {
        let shutdown = Shutdown::on_signals()?;
        match &args.cmd {
            Cmd::Play(a) => play(a, &shutdown),
            Cmd::Listen {
                seconds,
                json,
                best_effort,
            } => listen(*seconds, json, *best_effort, &shutdown),
        }
    };
    if let Err(e) = run() {
        tracing::error!("{e:#}");
        eprintln!("clearance-ros2-play: error: {e:#}");
        std::process::exit(1);
    }
}
