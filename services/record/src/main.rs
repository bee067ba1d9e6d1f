//! clearance-record: every sample of every topic into MCAP files (docs/recording.md).
//!
//! `clearance-record --config pipeline.toml [--dir DIR]`; its table is `[record]`
//! (`clearance_record::config`). Started by the supervisor as an observer stage: it publishes
//! only its own status (`clearance/record_status`, every 100 ms: what it received, wrote, dropped
//! and lost, and whether it can write; the supervisor shows it in Health), and it never slows a
//! stage (iceoryx2 subscribers with safe overflow never block a publisher; the receive loop only
//! copies samples into a bounded queue; the disk is the writer thread's).
//!
//! A disk that is full or fails does not stop it: it counts every sample it cannot write and
//! tries a new file every second (`clearance_record::writer`).
//!
//! On SIGINT/SIGTERM it reads what is left, finishes the file (summary and footer), publishes its
//! last status and prints its summary: per topic received, written, dropped (queue full: the disk
//! did not keep up; or a write failed) and lost (overwritten before it read them). Exit codes: 0
//! stopped, 1 error (config, iceoryx2).

use anyhow::{bail, Context, Result};
use clap::Parser;
use clearance_messages::record::record_flag;
use clearance_messages::{monotonic_ns, services, RecordStatus};
use clearance_record::config::{CompressionKind, RecordConfig};
use clearance_record::file::FileOptions;
use clearance_record::receive::{Drain, DrainError};
use clearance_record::scene::SceneBuilder;
use clearance_record::topics;
use clearance_record::writer::{self, Progress, WriterReport, WriterSettings};
use clearance_runtime::config::resolve_path;
use clearance_runtime::{
    create_node, load_section, logging, run_sink, Inputs, Isolation, Output, Shutdown,
};
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How often the recorder publishes its status.
const STATUS_PERIOD: Duration = Duration::from_millis(100);

#[derive(Parser, Debug)]
#[command(version, about = "clearance recorder: every topic into MCAP files")]
struct Args {
    /// The pipeline TOML; this process reads [record], [isolation], [distance] (capsule radii)
    /// and [infer] (the model whose card it attaches).
    #[arg(long)]
    config: PathBuf,
    /// Write the files here (overrides [record] dir and CLEARANCE_RUN_DIR/recordings).
    #[arg(long)]
    dir: Option<PathBuf>,
}

fn main() {
    let args = Args::parse();
    logging::init("record");
    // A file size limit (RLIMIT_FSIZE) must fail the write (EFBIG, counted like a full disk),
    // not kill the recorder with SIGXFSZ.
    // SAFETY: setting a signal's disposition to ignore, before any thread exists.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    if let Err(e) = run(&args) {
        tracing::error!("{e:#}");
        eprintln!("clearance-record: error: {e:#}");
        std::process::exit(1);
    }
}

/// The attachments: the pipeline config, the model card, and any `attach` files.
fn attachments(args: &Args, cfg: &RecordConfig) -> Result<Vec<(String, String, Vec<u8>)>> {
    let mut out = Vec::new();
    let read = |p: &Path| {
        std::fs::read(p).with_context(|| format!("[record] attach: cannot read {}", p.display()))
    };
    out.push((
        "pipeline.toml".into(),
        "application/toml".into(),
        read(&args.config)?,
    ));
    let doc = clearance_config::Document::load(&args.config)?;
    if let Some(model) = clearance_record::config::infer_model(&doc)? {
        let card = resolve_path(&model.with_extension("toml"), &args.config);
        match std::fs::read(&card) {
            Ok(bytes) => out.push(("model-card.toml".into(), "application/toml".into(), bytes)),
            Err(e) => tracing::warn!(card = %card.display(), error = %e, "model card not attached"),
        }
    }
    for p in &cfg.attach {
        let p = resolve_path(p, &args.config);
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.push((name, "application/octet-stream".into(), read(&p)?));
    }
    Ok(out)
}

fn run(args: &Args) -> Result<()> {
    let mut cfg: RecordConfig = load_section(&args.config, "record")?;
    if let Some(d) = &args.dir {
        cfg.dir = d.clone();
    } else if let Some(run_dir) = std::env::var_os("CLEARANCE_RUN_DIR").filter(|d| !d.is_empty()) {
        // A folder of this run's own (scripts/demo sets one per run), as for the alert's log.
        cfg.dir = PathBuf::from(run_dir).join("recordings");
    }
    if let Err(e) = cfg.validate() {
        bail!("{}: {e}", args.config.display());
    }
    let distance: clearance_config::stages::DistanceConfig =
        load_section(&args.config, "distance")?;
    let radii = clearance_mesh::pipeline::link_radii(&distance)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;

    let mut metadata = BTreeMap::new();
    metadata.insert("config".into(), args.config.display().to_string());
    metadata.insert("recorder_pid".into(), std::process::id().to_string());
    metadata.insert(
        "log_time_clock".into(),
        "CLOCK_MONOTONIC ns (publish stamp of the stage)".into(),
    );
    metadata.insert(
        "started_utc".into(),
        clearance_record::clock::utc_stamp(clearance_record::clock::realtime_ns()),
    );
    if let Ok(stage) = std::env::var("CLEARANCE_STAGE") {
        metadata.insert("stage".into(), stage);
    }
    let settings = WriterSettings {
        dir: cfg.dir.clone(),
        prefix: cfg.prefix.clone(),
        options: FileOptions {
            compress: cfg.compression == CompressionKind::Lz4,
            chunk_bytes: cfg.chunk_kib * 1024,
            attachments: attachments(args, &cfg)?,
            metadata,
            scene: cfg.scene_hz > 0.0,
        },
        flush: Duration::from_millis(cfg.flush_ms),
        fsync: cfg.fsync,
        max_bytes: cfg.max_file_mb * 1024 * 1024,
        max_age: Duration::from_secs(cfg.max_file_s),
        scene: (cfg.scene_hz > 0.0).then(|| {
            SceneBuilder::new(radii, cfg.scene_hz)
                .with_meshes(clearance_mesh::pipeline::bracelet(distance.bracelet))
        }),
    };

    let shutdown = Shutdown::on_signals()?;
    let iso = Isolation::load(&args.config)?;
    let node = create_node::<ipc::Service>(
        &format!("record-{}", std::process::id()),
        &iso.iox_config()?,
    )?;
    let info = topics::topics();
    let (tx, rx) = crossbeam::channel::bounded(cfg.queue_samples);
    let writer_topics = info.clone();
    let progress = std::sync::Arc::new(Progress::default());
    let writer_progress = progress.clone();
    let writer = std::thread::Builder::new()
        .name("record-writer".into())
        .spawn(move || {
            lower_this_threads_priority();
            writer::run_with(rx, writer_topics, settings, writer_progress)
        })
        .context("start the writer thread")?;
    let status_out = Output::<ipc::Service, RecordStatus>::open(&node, services::RECORD_STATUS)?;
    let mut status = StatusPublisher {
        out: status_out,
        seq: 0,
        failed_to_publish: false,
    };
    // Subscribe only once the writer is up: the first file exists before the first sample.
    let mut subs = topics::subscribe_all(&node)?;
    tracing::info!(
        topics = info.len(),
        dir = %cfg.dir.display(),
        poll_ms = cfg.poll_ms,
        queue = cfg.queue_samples,
        "recording"
    );

    let started = Instant::now();
    // A sink of the runtime with polled inputs only: every topic is read on its tick.
    let period = Duration::from_millis(cfg.poll_ms);
    let mut next_status = Instant::now();
    let drain_all = |subs: &mut [Box<dyn Drain>]| -> Result<(), DrainError> {
        subs.iter_mut().try_for_each(|s| s.drain(&tx))
    };
    let mut result = run_sink(
        "record",
        Inputs::<ipc::Service>::new(),
        period,
        &shutdown,
        |_| -> Result<(), DrainError> {
            drain_all(&mut subs)?;
            if Instant::now() >= next_status {
                status.publish(&subs, &progress);
                next_status = Instant::now() + STATUS_PERIOD;
            }
            Ok(())
        },
    )
    .map(|_| ());
    if result.is_ok() {
        // One last pass: what was published before the signal.
        result = drain_all(&mut subs);
    }
    drop(tx);
    let report = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    // The last word: everything written or counted.
    status.publish(&subs, &progress);
    let elapsed = started.elapsed();
    print_summary(&subs, &info, &report, elapsed);
    result?;
    Ok(())
}

/// The recorder's status topic (`RecordStatus`), read by the supervisor.
struct StatusPublisher {
    out: Output<ipc::Service, RecordStatus>,
    seq: u64,
    failed_to_publish: bool,
}

impl StatusPublisher {
    fn publish(&mut self, subs: &[Box<dyn Drain>], progress: &Progress) {
        self.seq += 1;
        let mut s = RecordStatus::EMPTY;
        s.seq = self.seq;
        s.pid = std::process::id();
        for (i, sub) in subs.iter().enumerate() {
            let st = sub.stats();
            s.received[i] = st.received;
            s.lost[i] = st.lost;
            s.written[i] = progress.written[i].load(Ordering::Relaxed);
            // Queue full (counted here) and write failures (counted by the writer).
            s.dropped[i] = st.dropped + progress.dropped[i].load(Ordering::Relaxed);
        }
        if progress.failed.load(Ordering::Relaxed) {
            s.flags |= record_flag::WRITE_FAILED;
            s.write_error = progress.write_error.load(Ordering::Relaxed);
        }
        s.files = progress.files.load(Ordering::Relaxed);
        s.bytes = progress.bytes.load(Ordering::Relaxed);
        s.t_ns = monotonic_ns();
        if let Err(e) = self.out.publish(s) {
            if !self.failed_to_publish {
                tracing::warn!(error = %e, "cannot publish the recorder's status");
                self.failed_to_publish = true;
            }
        }
    }
}

/// Nice +10 for the calling thread only (Linux: a thread id is a process id to setpriority): the
/// writer's bursts of JSON and lz4 must never keep the receive loop, pinned to the same CPU, from
/// draining the 64-sample subscriber buffers in time. Best effort.
fn lower_this_threads_priority() {
    // SAFETY: plain syscalls on this thread.
    let rc = unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10)
    };
    if rc != 0 {
        tracing::warn!(error = %std::io::Error::last_os_error(), "cannot lower the writer thread's priority");
    }
}

/// CPU time of this process (user + system), seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return f64::NAN;
    }
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

fn print_summary(
    subs: &[Box<dyn Drain>],
    info: &[topics::TopicInfo],
    report: &WriterReport,
    elapsed: Duration,
) {
    let secs = elapsed.as_secs_f64().max(1e-9);
    let cpu = cpu_seconds();
    let mut text = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(text, "== clearance recorder summary ==");
    let _ = writeln!(
        text,
        "ran {secs:.1} s, CPU {cpu:.2} s ({:.1} % of one core)",
        100.0 * cpu / secs
    );
    let _ = writeln!(
        text,
        "{:<28} {:>10} {:>10} {:>9} {:>7} {:>8}",
        "topic", "received", "written", "dropped", "lost", "restarts"
    );
    let (mut dropped, mut lost) = (0, 0);
    for (i, s) in subs.iter().enumerate() {
        let st = s.stats();
        let written = report.written.get(i).copied().unwrap_or(0);
        let topic_dropped = st.dropped + report.dropped.get(i).copied().unwrap_or(0);
        dropped += topic_dropped;
        lost += st.lost;
        let _ = writeln!(
            text,
            "{:<28} {:>10} {:>10} {:>9} {:>7} {:>8}",
            info[i].service, st.received, written, topic_dropped, st.lost, st.restarts
        );
    }
    {
        let r = report;
        let _ = writeln!(
            text,
            "{:<28} {:>10} {:>10}",
            topics::SCENE_TOPIC,
            "-",
            r.scenes
        );
        let bytes: u64 = r.files.iter().map(|f| f.bytes).sum();
        let _ = writeln!(
            text,
            "files: {} ({} bytes, {:.0} bytes/s)",
            r.files.len(),
            bytes,
            bytes as f64 / secs
        );
        for f in &r.files {
            let _ = writeln!(
                text,
                "  {} ({} messages, {} bytes{})",
                f.path.display(),
                f.messages,
                f.bytes,
                if f.complete {
                    ""
                } else {
                    ", left by a failed write: readable up to its last chunk"
                }
            );
        }
    }
    if dropped > 0 || lost > 0 {
        tracing::warn!(dropped, lost, "the recording is NOT lossless");
        let _ = writeln!(
            text,
            "NOT LOSSLESS: {dropped} samples dropped (disk too slow or failing), {lost} lost (read too late)"
        );
    } else {
        let _ = writeln!(
            text,
            "lossless: every received sample was written, no seq missing"
        );
    }
    // Not print!: a stdout that cannot be written (a full disk) must not panic the recorder.
    let _ = std::io::Write::write_all(&mut std::io::stdout(), text.as_bytes());
    tracing::info!(dropped, lost, cpu_s = cpu, "recorder stopped");
}
