//! The stage abstraction and its WaitSet loop.
//!
//! A [`Stage`] turns one input sample into one output sample. [`run_stage`] owns everything
//! else: the ports, the WaitSet with a deadline on the input and an interval tick, stamping the
//! stage's publish time, sequence-gap detection, Health of the upstream stage, and shutdown.
//!
//! Fail-safe behaviour (docs/architecture.md: silence is never SAFE):
//! - input deadline missed: publish nothing, log once per silence (a warning only while the
//!   pipeline runs: at info before the first sample and once the source stopped), count it;
//!   resume on the next fresh sample (downstream deadlines turn the silence into FAULT);
//! - a gap in `seq` (samples lost upstream): the output carries reason SEQ_GAP (invalid);
//!   a smaller `seq` than before is a restarted source and starts a new stream;
//! - the watched upstream stage dead or restarting in Health: outputs carry UPSTREAM_DOWN.

use crate::config::StageSettings;
use crate::error::{iox, RuntimeError};
use crate::ipc::{Input, Output};
use crate::shutdown::Shutdown;
use crate::Result;
use clearance_messages::health::fault;
use clearance_messages::{
    monotonic_ns, reason, services, Alert, ArmGeometry, ArmState, Clearance, Health,
    NeuralClearance, StageStatus, Stamps,
};
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;
use iceoryx2::waitset::WaitSetRunResult;
use std::fmt::Debug;

/// What the runtime needs to know about a payload.
pub trait Sample: Debug + ZeroCopySend + Copy + 'static {
    fn seq(&self) -> u64;
    fn stamps_mut(&mut self) -> &mut Stamps;
    fn reason_mut(&mut self) -> &mut u32;
}

macro_rules! impl_sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            fn seq(&self) -> u64 { self.seq }
            fn stamps_mut(&mut self) -> &mut Stamps { &mut self.stamps }
            fn reason_mut(&mut self) -> &mut u32 { &mut self.reason }
        }
    )*};
}
impl_sample!(ArmState, ArmGeometry, Clearance, NeuralClearance, Alert);

/// One processing step of the pipeline: one input sample in, one output sample out.
pub trait Stage {
    type In: Sample;
    type Out: Sample;
    /// Which stamp this stage sets on its output.
    const STAGE: clearance_messages::Stage;
    const INPUT: &'static str;
    const OUTPUT: &'static str;

    /// Called once after the ports exist, before the first sample.
    fn start(&mut self) -> std::result::Result<(), String> {
        Ok(())
    }

    /// The output for `input`: same seq, t_acquired_ns and stamps, and an explicit validity
    /// (invalid in, invalid out with the reason). Must not allocate.
    fn process(&mut self, input: &Self::In) -> Self::Out;

    /// Called once when the loop ends.
    fn stop(&mut self) {}
}

/// Counters of one run, logged at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunSummary {
    pub received: u64,
    pub published: u64,
    pub deadline_misses: u64,
    pub seq_gaps: u64,
    pub source_restarts: u64,
}

/// Tracks `seq` continuity of the input.
#[derive(Debug, Default)]
struct SeqTracker {
    last: u64,
}

enum SeqEvent {
    Next,
    Gap(u64),
    Restart,
}

impl SeqTracker {
    fn observe(&mut self, seq: u64) -> SeqEvent {
        let last = std::mem::replace(&mut self.last, seq);
        if last == 0 || seq == last + 1 {
            SeqEvent::Next
        } else if seq > last {
            SeqEvent::Gap(seq - last - 1)
        } else {
            SeqEvent::Restart
        }
    }
}

/// True while Health says `stage` is down (dead, restarting, crashed).
fn upstream_down(health: &Health, stage: &str) -> bool {
    match health.stage(stage) {
        None => false,
        Some(s) => {
            matches!(
                s.status(),
                Some(StageStatus::Restarting) | Some(StageStatus::Dead)
            ) || s.faults & (fault::CRASHED | fault::RESTARTING | fault::DEAD) != 0
        }
    }
}

/// Run `stage` on `node` until `shutdown` is requested: the WaitSet loop of every stage.
pub fn run_stage<S: IoxService, T: Stage>(
    node: &Node<S>,
    stage: &mut T,
    settings: &StageSettings,
    shutdown: &Shutdown,
) -> Result<RunSummary>
where
    iceoryx2::port::listener::Listener<S>: SynchronousMultiplexing,
{
    let name = T::STAGE.name();
    let input = Input::<S, T::In>::open(node, T::INPUT)?;
    // The pipeline's source topic, to tell a stopped source two hops up from a silent upstream
    // (a port factory only: no port, nothing received).
    let source = crate::ipc::pubsub::<S, ArmState>(node, services::ARM_STATE)?;
    let output = Output::<S, T::Out>::open(node, T::OUTPUT)?;
    let health = if settings.health_stage.is_empty() {
        None
    } else {
        Some(Input::<S, Health>::open(node, services::HEALTH)?)
    };
    crate::realtime::apply(name, settings);
    stage.start().map_err(|message| RuntimeError::Stage {
        stage: name,
        message,
    })?;

    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(iox("create waitset"))?;
    let input_guard = ws
        .attach_deadline(input.listener(), settings.input_deadline())
        .map_err(iox(format!("attach deadline on {}", T::INPUT)))?;
    let health_guard = match &health {
        Some(h) => Some(
            ws.attach_notification(h.listener())
                .map_err(iox("attach health listener"))?,
        ),
        None => None,
    };
    let tick = ws
        .attach_interval(settings.tick())
        .map_err(iox("attach interval"))?;
    tracing::info!(
        stage = name,
        input = T::INPUT,
        output = T::OUTPUT,
        deadline_ms = settings.input_deadline_ms,
        "stage running"
    );

    let mut summary = RunSummary::default();
    let mut seq = SeqTracker::default();
    let mut stale = false;
    let mut down = false;
    let mut failure: Option<RuntimeError> = None;

    let mut on_event = |id: WaitSetAttachmentId<S>| {
        let step = (|| -> Result<()> {
            let event = id.has_event_from(&input_guard);
            let missed = id.has_missed_deadline(&input_guard);
            // On a missed deadline drain too: a sample published before our listener existed
            // sits in the subscriber without a notification.
            let mut drained = 0;
            if event || missed {
                drained = input.drain(|sample| {
                    summary.received += 1;
                    let mut extra = if down { reason::UPSTREAM_DOWN } else { 0 };
                    match seq.observe(sample.seq()) {
                        SeqEvent::Next => {}
                        SeqEvent::Gap(lost) => {
                            summary.seq_gaps += 1;
                            extra |= reason::SEQ_GAP;
                            tracing::warn!(
                                stage = name,
                                seq = sample.seq(),
                                lost,
                                "samples lost on the input"
                            );
                        }
                        SeqEvent::Restart => {
                            summary.source_restarts += 1;
                            tracing::info!(
                                stage = name,
                                seq = sample.seq(),
                                "input restarted its sequence"
                            );
                        }
                    }
                    if stale {
                        stale = false;
                        tracing::info!(stage = name, seq = sample.seq(), "input recovered");
                    }
                    let mut out = stage.process(sample);
                    *out.reason_mut() |= extra;
                    out.stamps_mut().set(T::STAGE, monotonic_ns());
                    match output.publish(out) {
                        Ok(()) => summary.published += 1,
                        Err(e) => {
                            if failure.is_none() {
                                failure = Some(e);
                            }
                        }
                    }
                })?;
            }
            if missed && drained == 0 {
                summary.deadline_misses += 1;
                if !stale {
                    stale = true;
                    let deadline_ms = settings.input_deadline_ms;
                    let upstream_publishers = input
                        .publishers()
                        .min(source.dynamic_config().number_of_publishers());
                    match Silence::of(summary.received, upstream_publishers) {
                        Silence::NotStarted => tracing::info!(
                            stage = name,
                            input = T::INPUT,
                            deadline_ms,
                            "input not flowing yet: waiting for its first sample"
                        ),
                        Silence::UpstreamStopped => tracing::info!(
                            stage = name,
                            input = T::INPUT,
                            "input stopped: its publisher or the source is gone; publishing nothing until fresh data"
                        ),
                        Silence::Missed => tracing::warn!(
                            stage = name,
                            input = T::INPUT,
                            deadline_ms,
                            "input missed its deadline: publishing nothing until fresh data"
                        ),
                    }
                }
            }
            if let (Some(h), Some(g)) = (&health, &health_guard) {
                if id.has_event_from(g) {
                    let mut latest = None;
                    h.drain(|s| latest = Some(*s))?;
                    if let Some(health) = latest {
                        let now_down = upstream_down(&health, &settings.health_stage);
                        if now_down != down {
                            tracing::warn!(stage = name, upstream = %settings.health_stage, down = now_down, "upstream health changed");
                            down = now_down;
                        }
                    }
                }
            }
            let _ = &tick;
            Ok(())
        })();
        if let Err(e) = step {
            failure.get_or_insert(e);
        }
        if failure.is_some() || shutdown.requested() {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    };

    let mut wait_error = None;
    loop {
        match ws.wait_and_process(&mut on_event) {
            Ok(WaitSetRunResult::AllEventsHandled) | Ok(WaitSetRunResult::Interrupt) => {}
            Ok(_) => break,
            Err(e) => {
                wait_error = Some(RuntimeError::Iox {
                    what: "waitset".into(),
                    detail: format!("{e:?}"),
                });
                break;
            }
        }
        if shutdown.requested() {
            break;
        }
    }
    let failure = failure.or(wait_error);
    stage.stop();
    tracing::info!(stage = name, ?summary, "stage stopped");
    match failure {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// Why an input is silent past its deadline, for the log: only a live pipeline falling silent is
/// a warning. Before the first sample (the source waits for its subscribers or its start delay)
/// and once the upstream process or the source (acquire, whose ArmState feeds every path) has
/// stopped — the end of a scenario, a clean stop — the silence is expected; each is still
/// counted as a deadline miss, and a crash is the supervisor's to report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Silence {
    NotStarted,
    UpstreamStopped,
    Missed,
}

impl Silence {
    /// `publishers`: the fewer of the input's and the source topic's publishers.
    fn of(received: u64, publishers: usize) -> Silence {
        if received == 0 {
            Silence::NotStarted
        } else if publishers == 0 {
            Silence::UpstreamStopped
        } else {
            Silence::Missed
        }
    }
}

#[cfg(test)]
mod silence_tests {
    use super::Silence;

    #[test]
    fn only_a_live_publisher_falling_silent_is_a_missed_deadline() {
        assert_eq!(Silence::of(0, 1), Silence::NotStarted);
        assert_eq!(Silence::of(0, 0), Silence::NotStarted);
        assert_eq!(Silence::of(10, 0), Silence::UpstreamStopped);
        assert_eq!(Silence::of(10, 1), Silence::Missed);
    }
}
