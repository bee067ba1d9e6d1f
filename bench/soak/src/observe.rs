//! The soak's own, independent view of the pipeline: a subscriber of Alert and of Health (as the
//! latency harness and the end-to-end tests subscribe), drained every 2 ms by one thread into a
//! timeline. Every time in it is a payload stamp (CLOCK_MONOTONIC of the publishing process),
//! never the time this thread happened to look, so a late look changes no figure.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, Result};
use clearance_messages::{services, Alert, AlertState, Health, Stage, StageStatus};
use clearance_runtime::ipc::{self as rt, SUBSCRIBER_BUFFER};
use clearance_runtime::Isolation;
use iceoryx2::prelude::*;

/// One Alert as published.
#[derive(Debug, Clone, Copy)]
pub struct AlertRecord {
    /// The alert stage's publish stamp.
    pub t_ns: u64,
    pub seq: u64,
    /// The decided sample's acquisition time; 0 for a decision on a deadline or on Health.
    pub t_acquired_ns: u64,
    pub state: AlertState,
    pub reason: u32,
}

/// One stage in one Health publication.
#[derive(Debug, Clone, PartialEq)]
pub struct StageSnapshot {
    pub name: String,
    pub pid: u32,
    pub status: Option<StageStatus>,
    pub faults: u32,
    pub restarts: u32,
    /// The source stage's permanent errors (`clearance_messages::arm_state::source_error` bits).
    pub source_errors: u32,
    /// Off the safety path (view, recorder).
    pub observer: bool,
}

/// One Health publication.
#[derive(Debug, Clone)]
pub struct HealthRecord {
    /// The supervisor's publish time.
    pub t_ns: u64,
    pub stages: Vec<StageSnapshot>,
}

impl HealthRecord {
    pub fn stage(&self, name: &str) -> Option<&StageSnapshot> {
        self.stages.iter().find(|s| s.name == name)
    }
}

/// Everything seen so far.
#[derive(Debug, Default)]
pub struct Timeline {
    pub alerts: Vec<AlertRecord>,
    pub health: Vec<HealthRecord>,
    /// Alert stamps of the first sample of each poll that found a buffer full (a loss of the
    /// observer's own may lie just before it).
    pub full_drains_at: Vec<u64>,
}

impl Timeline {
    pub fn last_alert(&self) -> Option<&AlertRecord> {
        self.alerts.last()
    }

    pub fn last_health(&self) -> Option<&HealthRecord> {
        self.health.last()
    }

    /// Alerts published at or after `t_ns` (the timeline is in publish order).
    pub fn alerts_since(&self, t_ns: u64) -> &[AlertRecord] {
        let i = self.alerts.partition_point(|a| a.t_ns < t_ns);
        &self.alerts[i..]
    }

    pub fn health_since(&self, t_ns: u64) -> &[HealthRecord] {
        let i = self.health.partition_point(|h| h.t_ns < t_ns);
        &self.health[i..]
    }
}

/// What the observer knows about its own reading: a loss of ours must never count as the
/// pipeline's.
#[derive(Debug, Default)]
pub struct OwnFigures {
    /// Polls that found a subscriber buffer full (at least `SUBSCRIBER_BUFFER` samples waiting):
    /// older samples may have been overwritten before we read them.
    pub full_drains: AtomicU64,
    /// The longest time between two polls, in µs (the buffer holds 64 ms of Alerts).
    pub max_poll_gap_us: AtomicU64,
    /// Whether the observer thread runs SCHED_FIFO (else ordinary load can delay it).
    pub fifo: AtomicBool,
}

/// The observer thread and what it collects.
pub struct Observer {
    pub timeline: Arc<Mutex<Timeline>>,
    stop: Arc<AtomicBool>,
    pub own: Arc<OwnFigures>,
    thread: Option<JoinHandle<Result<()>>>,
}

const POLL: Duration = Duration::from_millis(2);

/// The observer's SCHED_FIFO priority: above every ordinary process (the compilers of a busy
/// machine), below every stage of the pipeline (30-53 in the soak configs), so that it reads in
/// time without taking a CPU from what it measures.
pub const OBSERVER_FIFO_PRIORITY: i32 = 20;

/// SCHED_FIFO at `priority` for the calling thread; false when refused (not root).
pub fn fifo(priority: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscall on the calling thread (tid 0) with a struct we own.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

/// Back to ordinary scheduling for the calling thread.
pub fn ordinary() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as above.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

impl Observer {
    pub fn start(iso: &Isolation) -> Result<Self> {
        let cfg = iso.iox_config()?;
        let timeline = Arc::new(Mutex::new(Timeline::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let own = Arc::new(OwnFigures::default());
        let (tl, st, no) = (timeline.clone(), stop.clone(), own.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("soak-observer".into())
            .spawn(move || -> Result<()> {
                let node = rt::create_node::<ipc::Service>(
                    &format!("soak-observer-{}", std::process::id()),
                    &cfg,
                )?;
                let alerts = rt::pubsub::<ipc::Service, Alert>(&node, services::ALERT)?
                    .subscriber_builder()
                    .buffer_size(SUBSCRIBER_BUFFER)
                    .create()
                    .map_err(|e| anyhow!("subscribe to Alert: {e:?}"))?;
                let health = rt::pubsub::<ipc::Service, Health>(&node, services::HEALTH)?
                    .subscriber_builder()
                    .buffer_size(SUBSCRIBER_BUFFER)
                    .create()
                    .map_err(|e| anyhow!("subscribe to Health: {e:?}"))?;
                no.fifo
                    .store(fifo(OBSERVER_FIFO_PRIORITY), Ordering::Relaxed);
                let _ = ready_tx.send(());
                let mut last_poll = std::time::Instant::now();
                let mut full_at: Vec<u64> = Vec::new();
                while !st.load(Ordering::Relaxed) {
                    let gap = last_poll.elapsed().as_micros() as u64;
                    last_poll = std::time::Instant::now();
                    no.max_poll_gap_us.fetch_max(gap, Ordering::Relaxed);
                    let mut batch_a = Vec::new();
                    while let Some(s) = alerts
                        .receive()
                        .map_err(|e| anyhow!("receive Alert: {e:?}"))?
                    {
                        batch_a.push(record_alert(&s));
                    }
                    let mut batch_h = Vec::new();
                    while let Some(s) = health
                        .receive()
                        .map_err(|e| anyhow!("receive Health: {e:?}"))?
                    {
                        batch_h.push(record_health(&s));
                    }
                    if batch_a.len() >= SUBSCRIBER_BUFFER || batch_h.len() >= SUBSCRIBER_BUFFER {
                        no.full_drains.fetch_add(1, Ordering::Relaxed);
                        if let Some(a) = batch_a.first() {
                            full_at.push(a.t_ns);
                        }
                    }
                    if !batch_a.is_empty() || !batch_h.is_empty() || !full_at.is_empty() {
                        let mut t = tl.lock().expect("timeline lock");
                        t.alerts.extend(batch_a);
                        t.health.extend(batch_h);
                        t.full_drains_at.append(&mut full_at);
                    }
                    std::thread::sleep(POLL);
                }
                Ok(())
            })?;
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .map_err(|_| anyhow!("the observer could not open Alert and Health"))?;
        Ok(Self {
            timeline,
            stop,
            own,
            thread: Some(thread),
        })
    }

    /// Read the timeline.
    pub fn with<R>(&self, f: impl FnOnce(&Timeline) -> R) -> R {
        f(&self.timeline.lock().expect("timeline lock"))
    }

    pub fn finish(mut self) -> Result<Timeline> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join()
                .map_err(|_| anyhow!("the observer thread panicked"))??;
        }
        let mut t = self.timeline.lock().expect("timeline lock");
        Ok(std::mem::take(&mut *t))
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn record_alert(a: &Alert) -> AlertRecord {
    AlertRecord {
        t_ns: a.stamps.get(Stage::Alert),
        seq: a.seq,
        t_acquired_ns: a.t_acquired_ns,
        state: a.state(),
        reason: a.reason,
    }
}

fn record_health(h: &Health) -> HealthRecord {
    HealthRecord {
        t_ns: h.t_acquired_ns,
        stages: h
            .stages()
            .iter()
            .map(|s| StageSnapshot {
                name: s.name().to_owned(),
                pid: s.pid,
                status: s.status(),
                faults: s.faults,
                restarts: s.restarts,
                source_errors: s.source_errors,
                observer: s.is_observer(),
            })
            .collect(),
    }
}
