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

/// The observer thread and what it collects.
pub struct Observer {
    pub timeline: Arc<Mutex<Timeline>>,
    stop: Arc<AtomicBool>,
    /// Polls in which a subscriber buffer may have overflowed (more than 48 samples at once):
    /// our own losses, so that they are never counted as the pipeline's.
    pub near_overflows: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<()>>>,
}

const POLL: Duration = Duration::from_millis(2);

impl Observer {
    pub fn start(iso: &Isolation) -> Result<Self> {
        let cfg = iso.iox_config()?;
        let timeline = Arc::new(Mutex::new(Timeline::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let near_overflows = Arc::new(AtomicU64::new(0));
        let (tl, st, no) = (timeline.clone(), stop.clone(), near_overflows.clone());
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
                let _ = ready_tx.send(());
                while !st.load(Ordering::Relaxed) {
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
                    if batch_a.len() > 48 {
                        no.fetch_add(1, Ordering::Relaxed);
                    }
                    if !batch_a.is_empty() || !batch_h.is_empty() {
                        let mut t = tl.lock().expect("timeline lock");
                        t.alerts.extend(batch_a);
                        t.health.extend(batch_h);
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
            near_overflows,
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
                observer: s.is_observer(),
            })
            .collect(),
    }
}
