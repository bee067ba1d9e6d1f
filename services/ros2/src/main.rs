//! clearance-ros2: `clearance-ros2 --config pipeline.toml`; reads [ros2], [alert] warn_axis_m,
//! [distance] radii and [isolation]; the ROS 2 domain is ROS_DOMAIN_ID's (docs/ros2.md).
//! A sink of the runtime whose tick is `poll_ms`: every Alert taken on a tick is published
//! (distances and velocity scale, decimated), the status on its own rate and on every change of
//! state, the markers on theirs.
//! Exit codes: 0 stopped by SIGINT/SIGTERM, 1 error (bad config, DDS, iceoryx2).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, Result};
use clap::Parser;
use clearance_config::stages::ros2::Ros2Config;
use clearance_messages::{monotonic_ns, Alert, AlertState, ArmGeometry, Clearance};
use clearance_ros2::msg::{DiagnosticArray, Float64, Header, MarkerArray};
use clearance_ros2::time::now_stamp;
use clearance_ros2::{Context, Qos, Writer};
use clearance_ros2_bridge::{floats, markers, status, FLOAT_TOPICS};
use clearance_runtime::{
    create_node, load_section, logging, run_sink, Inputs, Isolation, Shutdown, SinkInput,
};
use iceoryx2::prelude::*;

#[derive(Parser, Debug)]
#[command(version, about = "clearance's decision into ROS 2 (an observer)")]
struct Args {
    /// The pipeline TOML; this process reads [ros2], [alert], [distance] and [isolation].
    #[arg(long)]
    config: PathBuf,
}

struct Writers {
    status: Writer<DiagnosticArray>,
    diagnostics: Writer<DiagnosticArray>,
    /// The writers of [`FLOAT_TOPICS`], in its order (the velocity scale last).
    floats: Vec<Writer<Float64>>,
    markers: Writer<MarkerArray>,
}

/// The velocity scale's index in [`FLOAT_TOPICS`].
const SCALE: usize = 2;

/// A write that fails is counted and logged once: ROS being down must not stop the observer.
#[derive(Default)]
struct WriteErrors {
    count: u64,
}

impl WriteErrors {
    fn check<E: std::fmt::Debug>(&mut self, topic: &str, r: Result<(), E>) {
        if let Err(e) = r {
            self.count += 1;
            if self.count.is_power_of_two() {
                tracing::warn!(topic, errors = self.count, error = ?e, "ROS 2 write failed");
            }
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let cfg: Ros2Config = load_section(&args.config, "ros2")?;
    cfg.check().map_err(|e| anyhow::anyhow!("[ros2] {e}"))?;
    // The alert's own threshold, read strictly and validated where it has its one home.
    let warn_axis_m = clearance_config::load_alert(&args.config)?.warn_axis_m;
    let distance: clearance_config::stages::DistanceConfig =
        load_section(&args.config, "distance")?;
    let radii = clearance_mesh::pipeline::link_radii(&distance)
        .map_err(|e| anyhow::anyhow!("[distance]: {e}"))?;

    let shutdown = Shutdown::on_signals()?;
    let ctx = Context::from_env()?;
    let qos = Qos::Reliable { depth: cfg.depth };
    let w = Writers {
        status: ctx.writer("/clearance/status", qos)?,
        diagnostics: ctx.writer("/diagnostics", qos)?,
        floats: FLOAT_TOPICS
            .iter()
            .map(|t| ctx.writer(t, qos))
            .collect::<Result<_, _>>()?,
        markers: ctx.writer("/clearance/markers", qos)?,
    };
    tracing::info!(domain_id = ctx.domain_id(), warn_axis_m, "ROS 2 writers up");

    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("ros2", &iso.iox_config()?)?;
    // Polled: no listener, so the alert stage never notifies this observer (docs/pipeline.md).
    let alerts = SinkInput::<ipc::Service, Alert>::polled(&node)?;
    let clearances = SinkInput::<ipc::Service, Clearance>::polled(&node)?.latest_only();
    let geometries = SinkInput::<ipc::Service, ArmGeometry>::polled(&node)?.latest_only();

    let status_ns = (1e9 / cfg.status_hz) as u64;
    let markers_ns = if cfg.markers_hz > 0.0 {
        (1e9 / cfg.markers_hz) as u64
    } else {
        u64::MAX
    };
    let stale_ns = cfg.stale_ms * 1_000_000;
    let mut last_alert: Option<Alert> = None;
    let mut last_alert_ns = monotonic_ns();
    let mut last_state: Option<AlertState> = None;
    let mut was_stale = false;
    let mut last_status_ns = 0u64;
    let mut last_markers_ns = 0u64;
    // Clearances by seq (the newest few), to name the closest links of the alert's own sample.
    let mut recent: std::collections::VecDeque<Clearance> = Default::default();
    let mut geometry: Option<ArmGeometry> = None;
    let mut decisions = 0u64;
    let mut errors = WriteErrors::default();

    run_sink(
        "ros2",
        Inputs::new()
            .with(&alerts)
            .with(&clearances)
            .with(&geometries),
        Duration::from_millis(cfg.poll_ms),
        &shutdown,
        |_| -> Result<()> {
            clearances.receive_pending(|c| {
                if recent.len() == 64 {
                    recent.pop_front();
                }
                recent.push_back(*c);
            })?;
            geometries.receive_pending(|g| geometry = Some(*g))?;
            let mut taken: Vec<Alert> = Vec::new();
            alerts.receive_pending(|a| taken.push(*a))?;
            let now = monotonic_ns();
            for a in &taken {
                decisions += 1;
                if (decisions - 1).is_multiple_of(u64::from(cfg.decimation)) {
                    let values = floats(a, warn_axis_m);
                    for ((topic, writer), data) in FLOAT_TOPICS.iter().zip(&w.floats).zip(values) {
                        errors.check(topic, writer.write(Float64 { data }, None));
                    }
                }
            }
            if let Some(a) = taken.last() {
                last_alert = Some(*a);
                last_alert_ns = now;
            }
            let stale = now.saturating_sub(last_alert_ns) > stale_ns;
            if stale && !was_stale {
                tracing::warn!(
                    stale_ms = cfg.stale_ms,
                    "no Alert from the pipeline: STALE, velocity scale 0"
                );
            } else if !stale && was_stale {
                tracing::info!("Alerts again");
            }
            let state = last_alert.filter(|_| !stale).map(|a| a.state());
            let changed = state != last_state || stale != was_stale;
            was_stale = stale;
            last_state = state;
            if changed || now.saturating_sub(last_status_ns) >= status_ns {
                last_status_ns = now;
                let c =
                    last_alert.and_then(|a| recent.iter().rev().find(|c| c.seq == a.seq).copied());
                let msg = DiagnosticArray {
                    header: Header {
                        stamp: now_stamp(),
                        frame_id: String::new(),
                    },
                    status: vec![status(
                        last_alert.as_ref(),
                        c.as_ref(),
                        stale || last_alert.is_none(),
                    )],
                };
                errors.check("/clearance/status", w.status.write(msg.clone(), None));
                errors.check("/diagnostics", w.diagnostics.write(msg, None));
                if stale || last_alert.is_none() {
                    // Blind: tell a servo node to stop, at the status rate.
                    errors.check(
                        FLOAT_TOPICS[SCALE],
                        w.floats[SCALE].write(Float64 { data: 0.0 }, None),
                    );
                }
            }
            if now.saturating_sub(last_markers_ns) >= markers_ns {
                if let Some(g) = &geometry {
                    last_markers_ns = now;
                    let c = recent
                        .iter()
                        .rev()
                        .find(|c| c.seq == g.seq)
                        .or(recent.back());
                    let m = markers(g, &radii, c, &cfg.frame_id, now_stamp());
                    errors.check("/clearance/markers", w.markers.write(m, None));
                }
            }
            Ok(())
        },
    )
    .context("the ROS 2 observer's loop")?;
    tracing::info!(
        decisions,
        write_errors = errors.count,
        "ros2 observer stopped"
    );
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("ros2");
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-ros2: error: {e:#}");
        std::process::exit(1);
    }
}
