//! clearance-view: `clearance-view --config pipeline.toml`; reads [view] (see the crate docs),
//! [alert] warn_axis_m, [distance] radii and [isolation].
//! Exit codes: 0 stopped by SIGINT/SIGTERM, 1 error (bad config, a port in use, ...).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context as _, Result};
use clap::Parser;
use clearance_messages::{monotonic_ns, services, AlarmPause, PauseSource};
use clearance_runtime::{create_node, logging, run_sink, Isolation, Output, Shutdown};
use clearance_view::config::Settings;
use clearance_view::feed::Feed;
use clearance_view::foxglove_out::FoxgloveOut;
use clearance_view::model::Model;
use clearance_view::web;
use iceoryx2::prelude::*;
use tokio_tungstenite::tungstenite::Utf8Bytes;

#[derive(Parser, Debug)]
#[command(version, about = "clearance operator display and Foxglove endpoint")]
struct Args {
    /// The pipeline TOML; this process reads [view], [alert], [distance] and [isolation].
    #[arg(long)]
    config: PathBuf,
}

fn run(args: &Args) -> Result<()> {
    let settings = Settings::load(&args.config)?;
    // Before any file of our own is opened (the descriptor is the launcher's).
    let inherited = web::inherited_listener(settings.page_addr)?;
    if inherited.is_some() {
        tracing::info!(addr = %settings.page_addr, "the operator page on the inherited socket");
    }
    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>("view", &iso.iox_config()?)?;
    let feed = Feed::open(&node)?;
    let mut model = Model::new(
        settings.radii,
        settings.warn_axis_m,
        settings.view.stale_ms,
        monotonic_ns(),
    )
    .with_meshes(settings.bracelet);

    // The servers' threads; the iceoryx2 ports stay on this thread (they are !Send).
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("view-web")
        .enable_all()
        .build()
        .context("start the server threads")?;
    let first = serde_json::to_string(&model.frame(monotonic_ns()))?;
    let (frames, frames_rx) = tokio::sync::watch::channel(Utf8Bytes::from(first));
    // The page's audio pause button: requests the page server accepted, published here (the
    // iceoryx2 ports stay on this thread) on the operator control topic the alert reads.
    let (pause_tx, pause_rx) = std::sync::mpsc::sync_channel::<web::PauseRequest>(16);
    let control = Arc::new(
        web::Control::new(settings.page_addr, pause_tx).context("the page's pause token")?,
    );
    let pause_out = Output::<ipc::Service, AlarmPause>::open(&node, services::ALARM_PAUSE)?;
    let mut pause_seq = 0u64;
    runtime.spawn(web::bind_and_serve(
        settings.page_addr,
        inherited,
        frames_rx,
        settings.view.max_clients,
        control,
    ));

    // A port in use must not crash-loop the view: both servers retry their bind.
    let foxglove_server = Arc::new(Mutex::new(None));
    // The SDK's context must live as long as the process: its channels and the server only
    // refer to it weakly (dropped, nothing is advertised).
    let foxglove_ctx = foxglove::Context::new();
    let foxglove = match settings.foxglove_addr {
        None => None,
        Some(addr) => {
            let ctx = foxglove_ctx.clone();
            let out = FoxgloveOut::new(&ctx, settings.bracelet)?;
            let handle = runtime.handle().clone();
            let slot = foxglove_server.clone();
            runtime.spawn(async move {
                let mut warned = false;
                loop {
                    let started = foxglove::WebSocketServer::new()
                        .name("clearance")
                        .bind(addr.ip().to_string(), addr.port())
                        .context(&ctx)
                        .tokio_runtime(&handle)
                        .start()
                        .await;
                    match started {
                        Ok(server) => {
                            tracing::info!(url = %format!("ws://{addr}"), "Foxglove endpoint");
                            *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(server);
                            return;
                        }
                        Err(e) => {
                            if !warned {
                                tracing::error!(%addr, error = %e, "[view] foxglove_bind: cannot start; retrying every 2 s");
                                warned = true;
                            }
                            tokio::time::sleep(web::BIND_RETRY).await;
                        }
                    }
                }
            });
            Some(out)
        }
    };

    // A sink of the runtime: a frame every period (its tick), every input polled.
    let period = Duration::from_secs_f64(1.0 / settings.view.frame_hz);
    run_sink(
        "view",
        feed.inputs(),
        period,
        &shutdown,
        |_| -> Result<()> {
            while let Ok(p) = pause_rx.try_recv() {
                pause_seq += 1;
                let requester = format!("page {}", p.peer);
                pause_out.publish(AlarmPause::new(
                    pause_seq,
                    p.seconds,
                    PauseSource::Page,
                    &requester,
                    monotonic_ns(),
                ))?;
            }
            feed.poll(&mut model)?;
            let frame = model.frame(monotonic_ns());
            frames.send_replace(Utf8Bytes::from(serde_json::to_string(&frame)?));
            if let Some(out) = &foxglove {
                out.log(&frame, model.geometry(), &model.radii().0);
            }
            Ok(())
        },
    )?;
    if let Some(server) = foxglove_server
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
    {
        let _ = server.stop();
    }
    runtime.shutdown_timeout(Duration::from_secs(1));
    drop(foxglove_ctx);
    tracing::info!("view stopped");
    Ok(())
}

fn main() {
    let args = Args::parse();
    logging::init("view");
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-view: error: {e:#}");
        std::process::exit(1);
    }
}
