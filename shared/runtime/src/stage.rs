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
//! - a silent input is drained every [`REARM`] although nothing woke the stage: iceoryx2 can lose
//!   a listener's wake-up for good (tests/lost_wakeup.rs), and a drain re-arms it;
//! - a gap in `seq` (samples lost upstream): the output carries reason SEQ_GAP (invalid);
//!   a smaller `seq` than before is a restarted source and starts a new stream;
//! - the watched upstream stage dead or restarting in Health: outputs carry UPSTREAM_DOWN.
//!
//! Opt-in anticipation of a periodic input ([`Stage::anticipation`], docs/pipeline.md): a stage
//! whose computation runs several times slower from cold caches (the neural network after a
//! millisecond asleep on a VM: 24 us warm, 85 us cold) wakes `lead` before the next sample is
//! due, warms up ([`Stage::warm_up`]) and polls its input until the sample arrives or `tail`
//! after it was due. It costs CPU time every period; the other stages do not use it.

use crate::config::StageSettings;
use crate::error::{iox, RuntimeError};
use crate::ipc::{Input, Output};
use crate::shutdown::Shutdown;
use crate::Result;
use clearance_messages::health::fault;
use clearance_messages::{monotonic_ns, reason, services, ArmState, Health, Payload, StageStatus};
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;
use iceoryx2::waitset::WaitSetRunResult;
use std::time::Duration;

/// One processing step of the pipeline: one input sample in, one output sample out.
pub trait Stage {
    type In: Payload;
    type Out: Payload;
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

    /// Opt-in: anticipate the next sample of a periodic input (None: wait on the WaitSet only).
    fn anticipation(&self) -> Option<Anticipation> {
        None
    }

    /// Called `lead` before the next sample is due when anticipation is on: touch what
    /// `process` needs (e.g. run the network once on the last input) so that it runs warm.
    fn warm_up(&mut self) {}
}

/// When to wake before the next sample of a periodic input is due, and how long to poll for it
/// after it was due before waiting on the WaitSet again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Anticipation {
    pub lead: Duration,
    pub tail: Duration,
    /// Between two polls: zero spins (the fastest catch, but a spinning vCPU slows its host
    /// sibling, measured in docs/pipeline.md); otherwise sleep this long, halting the CPU.
    pub poll: Duration,
}

/// When the next sample of a periodic input is due, from the last 8 samples: the period is the
/// median of their spacings, and the schedule's phase the earliest of them (a sample can be late,
/// never early, so a late one moves the forecast not at all). None until a period is known.
#[derive(Clone, Debug, Default)]
pub struct Forecast {
    /// (seq, acquisition time) of the latest samples of one stream, oldest first.
    recent: Vec<(u64, u64)>,
}

impl Forecast {
    const WINDOW: usize = 8;
    /// Periods outside 0.1..100 ms are not a schedule (a stall, a slow source).
    const PERIOD_NS: std::ops::RangeInclusive<u64> = 100_000..=100_000_000;

    pub fn observe(&mut self, seq: u64, t_acquired_ns: u64) {
        if let Some(&(last_seq, last_t)) = self.recent.last() {
            let gap_ns = t_acquired_ns.saturating_sub(last_t);
            if seq <= last_seq || gap_ns > *Self::PERIOD_NS.end() {
                // A restarted source or a long silence: a new schedule.
                self.recent.clear();
            }
        }
        if self.recent.len() == Self::WINDOW {
            self.recent.remove(0);
        }
        self.recent.push((seq, t_acquired_ns));
    }

    pub fn next_due_ns(&self) -> Option<u64> {
        let mut periods = [0u64; Self::WINDOW];
        let mut n = 0;
        for w in self.recent.windows(2) {
            let (ds, dt) = (w[1].0 - w[0].0, w[1].1.saturating_sub(w[0].1));
            if ds == 1 && Self::PERIOD_NS.contains(&dt) {
                periods[n] = dt;
                n += 1;
            }
        }
        if n == 0 {
            return None;
        }
        let periods = &mut periods[..n];
        periods.sort_unstable();
        let period = periods[(n - 1) / 2];
        let next_seq = self.recent.last()?.0 + 1;
        self.recent
            .iter()
            .map(|&(seq, t)| t + (next_seq - seq) * period)
            .min()
    }
}

/// Counters of one run, logged at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunSummary {
    pub received: u64,
    pub published: u64,
    pub deadline_misses: u64,
    pub seq_gaps: u64,
    pub source_restarts: u64,
    /// Anticipations (wake-ups before a forecast sample), and those in which the sample came
    /// while polling.
    pub anticipated: u64,
    pub anticipation_hits: u64,
    /// Input samples found by the re-arm check ([`REARM`]) rather than woken for: their
    /// notification was lost, or came no sooner than the check (a stalled vCPU wakes to both).
    pub taken_on_rearm: u64,
}

/// How often a silent input is drained although no notification woke the stage. iceoryx2 can
/// lose a listener's wake-up for good (tests/lost_wakeup.rs): the samples go on arriving and
/// nothing wakes the WaitSet until the listener is drained. With this check a lost wake-up
/// costs at most this long, a counted budget overrun, not a blind pipeline; at 1 kHz it never
/// fires while samples flow. The input's own deadline (`input_deadline_ms`) is kept apart.
pub const REARM: Duration = Duration::from_millis(2);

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
    let source = crate::ipc::pubsub::<S, ArmState>(node, services::ARM_STATE)?;
    let output = Output::<S, T::Out>::open(node, T::OUTPUT)?;
    let health = if settings.health_stage.is_empty() {
        None
    } else {
        Some(Input::<S, Health>::open(node, services::HEALTH)?)
    };
    stage.start().map_err(|message| RuntimeError::Stage {
        stage: name,
        message,
    })?;

    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(iox("create waitset"))?;
    let input_guard = ws
        .attach_deadline(input.listener(), settings.input_deadline().min(REARM))
        .map_err(iox(format!("attach deadline on {}", T::INPUT)))?;
    let health_guard = match &health {
        Some(h) => Some(
            ws.attach_notification(h.listener())
                .map_err(iox("attach health listener"))?,
        ),
        None => None,
    };
    let _tick = ws
        .attach_interval(settings.tick())
        .map_err(iox("attach interval"))?;
    let anticipation = stage.anticipation();
    tracing::info!(
        stage = name,
        input = T::INPUT,
        output = T::OUTPUT,
        deadline_ms = settings.input_deadline_ms,
        anticipation = ?anticipation,
        "stage running"
    );

    let mut flow = Flow {
        name,
        stage,
        output: &output,
        summary: RunSummary::default(),
        seq: SeqTracker::default(),
        stale: false,
        down: false,
        failure: None,
        // Kept only for an anticipating stage: the others need no per-sample bookkeeping.
        forecast: anticipation.map(|_| Forecast::default()),
        anticipated: None,
        quiet_since_ns: monotonic_ns(),
    };
    let deadline_ns = settings.input_deadline().as_nanos() as u64;
    let mut wait_error = None;
    loop {
        // With anticipation, the wait ends `lead` before the next sample is due at the latest.
        // Once per due time: a sample that does not come is waited for on the WaitSet.
        let wake_at = anticipation.and_then(|a| {
            let due = flow.forecast.as_ref()?.next_due_ns()?;
            (flow.anticipated != Some(due)).then(|| due.saturating_sub(a.lead.as_nanos() as u64))
        });
        let mut on_event = |id: WaitSetAttachmentId<S>| {
            let step = (|| -> Result<()> {
                let event = id.has_event_from(&input_guard);
                let missed = id.has_missed_deadline(&input_guard);
                let mut drained = 0;
                if event || missed {
                    drained = input.drain(|sample| flow.on_sample(sample))?;
                }
                if drained > 0 && missed {
                    flow.on_rearm(drained);
                }
                // The clock only on a silent check, never per sample.
                if missed && drained == 0 {
                    let now = monotonic_ns();
                    if now.saturating_sub(flow.quiet_since_ns) >= deadline_ns {
                        flow.quiet_since_ns = now;
                        let publishers = input
                            .publishers()
                            .min(source.dynamic_config().number_of_publishers());
                        flow.on_missed_deadline(settings.input_deadline_ms, publishers);
                    }
                }
                if let (Some(h), Some(g)) = (&health, &health_guard) {
                    if id.has_event_from(g) {
                        let mut latest = None;
                        h.drain(|s| latest = Some(*s))?;
                        if let Some(health) = latest {
                            flow.on_health(&health, &settings.health_stage);
                        }
                    }
                }
                Ok(())
            })();
            if let Err(e) = step {
                flow.failure.get_or_insert(e);
            }
            if flow.failure.is_some() || shutdown.requested() {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        };
        let result = match wake_at {
            // epoll waits whole milliseconds, rounded up: wait the whole ones on the WaitSet
            // (events are handled meanwhile), sleep the rest to the exact time.
            Some(t) => match t.saturating_sub(monotonic_ns()) / 1_000_000 {
                0 => {
                    sleep_until_ns(t);
                    Ok(WaitSetRunResult::AllEventsHandled)
                }
                ms => {
                    ws.wait_and_process_once_with_timeout(&mut on_event, Duration::from_millis(ms))
                }
            },
            None => ws.wait_and_process_once(&mut on_event),
        };
        match result {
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
        if flow.failure.is_some() || shutdown.requested() {
            break;
        }
        if let (Some(a), Some(t)) = (anticipation, wake_at) {
            if monotonic_ns() >= t {
                flow.anticipated = flow.forecast.as_ref().and_then(Forecast::next_due_ns);
                if let Err(e) = flow.anticipate(&input, a, shutdown) {
                    flow.failure.get_or_insert(e);
                    break;
                }
            }
        }
    }
    let failure = flow.failure.take().or(wait_error);
    let summary = flow.summary;
    stage.stop();
    tracing::info!(stage = name, ?summary, "stage stopped");
    match failure {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// Sleep until CLOCK_MONOTONIC reaches `t_ns` (at once if it has).
pub(crate) fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: plain syscall on a timespec we own; a null remainder is allowed with ABSTIME. An
    // EINTR only ends the sleep early (the caller then polls a little longer).
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// The state of a running stage between WaitSet wake-ups.
struct Flow<'a, S: IoxService, T: Stage> {
    name: &'static str,
    stage: &'a mut T,
    output: &'a Output<S, T::Out>,
    summary: RunSummary,
    seq: SeqTracker,
    stale: bool,
    down: bool,
    failure: Option<RuntimeError>,
    forecast: Option<Forecast>,
    /// The due time of the latest anticipation.
    anticipated: Option<u64>,
    /// The last input sample, or the last missed deadline counted since.
    quiet_since_ns: u64,
}

impl<S: IoxService, T: Stage> Flow<'_, S, T> {
    /// One input sample: sequence checks, process, stamp, publish.
    fn on_sample(&mut self, sample: &T::In) {
        let name = self.name;
        self.summary.received += 1;
        if let Some(f) = &mut self.forecast {
            f.observe(sample.seq(), sample.t_acquired_ns());
        }
        let mut extra = if self.down { reason::UPSTREAM_DOWN } else { 0 };
        match self.seq.observe(sample.seq()) {
            SeqEvent::Next => {}
            SeqEvent::Gap(lost) => {
                self.summary.seq_gaps += 1;
                extra |= reason::SEQ_GAP;
                tracing::warn!(
                    stage = name,
                    seq = sample.seq(),
                    lost,
                    "samples lost on the input"
                );
            }
            SeqEvent::Restart => {
                self.summary.source_restarts += 1;
                tracing::info!(
                    stage = name,
                    seq = sample.seq(),
                    "input restarted its sequence"
                );
            }
        }
        if self.stale {
            self.stale = false;
            tracing::info!(stage = name, seq = sample.seq(), "input recovered");
        }
        let mut out = self.stage.process(sample);
        if let Some(reason) = out.reason_mut() {
            *reason |= extra;
        }
        let now = monotonic_ns();
        out.stamps_mut().set(T::STAGE, now);
        self.quiet_since_ns = now;
        match self.output.publish(out) {
            Ok(()) => self.summary.published += 1,
            Err(e) => {
                self.failure.get_or_insert(e);
            }
        }
    }

    /// Samples that waited without a wake-up, taken by the re-arm check: count, log the first.
    fn on_rearm(&mut self, samples: usize) {
        if self.summary.taken_on_rearm == 0 {
            tracing::warn!(
                stage = self.name,
                samples,
                "input samples found by the re-arm check, not by a wake-up (a lost or late notification)"
            );
        }
        self.summary.taken_on_rearm += samples as u64;
    }

    /// The input's deadline passed with nothing received: count it, log once per silence.
    fn on_missed_deadline(&mut self, deadline_ms: u64, upstream_publishers: usize) {
        self.summary.deadline_misses += 1;
        if self.stale {
            return;
        }
        self.stale = true;
        let (stage, input) = (self.name, T::INPUT);
        match Silence::of(self.summary.received, upstream_publishers) {
            Silence::NotStarted => tracing::info!(
                stage,
                input,
                deadline_ms,
                "input not flowing yet: waiting for its first sample"
            ),
            Silence::UpstreamStopped => tracing::info!(
                stage,
                input,
                "input stopped: its publisher or the source is gone; publishing nothing until fresh data"
            ),
            Silence::Missed => tracing::warn!(
                stage,
                input,
                deadline_ms,
                "input missed its deadline: publishing nothing until fresh data"
            ),
        }
    }

    fn on_health(&mut self, health: &Health, upstream: &str) {
        let now_down = upstream_down(health, upstream);
        if now_down != self.down {
            tracing::warn!(stage = self.name, upstream = %upstream, down = now_down, "upstream health changed");
            self.down = now_down;
        }
    }

    /// Woken `lead` before the next sample is due: warm up, then poll the input until a sample
    /// arrives (handled at once, with its notifications) or `tail` after it was due.
    fn anticipate(
        &mut self,
        input: &Input<S, T::In>,
        a: Anticipation,
        shutdown: &Shutdown,
    ) -> Result<()> {
        let Some(due) = self.forecast.as_ref().and_then(Forecast::next_due_ns) else {
            return Ok(());
        };
        self.summary.anticipated += 1;
        self.stage.warm_up();
        let give_up = due + a.tail.as_nanos() as u64;
        loop {
            if input.receive_pending(|sample| self.on_sample(sample))? > 0 {
                self.summary.anticipation_hits += 1;
                // Consume the notifications of what was taken (and take anything newer).
                input.drain(|sample| self.on_sample(sample))?;
                return Ok(());
            }
            let now = monotonic_ns();
            if now >= give_up || shutdown.requested() {
                return Ok(());
            }
            if a.poll.is_zero() {
                std::hint::spin_loop();
            } else {
                sleep_until_ns((now + a.poll.as_nanos() as u64).min(give_up));
            }
        }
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
mod forecast_tests {
    use super::Forecast;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_next_sample_is_due_one_period_after_the_schedule_of_the_recent_ones() {
        let mut f = Forecast::default();
        assert_eq!(f.next_due_ns(), None);
        f.observe(1, MS);
        assert_eq!(f.next_due_ns(), None, "no period from one sample");
        f.observe(2, 2 * MS);
        assert_eq!(f.next_due_ns(), Some(3 * MS));
        // A late sample (0.4 ms) moves nothing: the next one is due on the schedule.
        f.observe(3, 3 * MS + 400_000);
        assert_eq!(f.next_due_ns(), Some(4 * MS));
        f.observe(4, 4 * MS + 10);
        assert_eq!(f.next_due_ns(), Some(5 * MS));
    }

    #[test]
    fn a_gap_keeps_the_schedule_a_restart_or_a_long_silence_starts_a_new_one() {
        let mut f = Forecast::default();
        f.observe(1, MS);
        f.observe(2, 2 * MS);
        f.observe(4, 4 * MS); // one sample lost: same schedule
        assert_eq!(f.next_due_ns(), Some(5 * MS));
        f.observe(1, 4 * MS + 500_000); // a restart
        assert_eq!(f.next_due_ns(), None);
        f.observe(2, 5 * MS + 500_000);
        assert_eq!(f.next_due_ns(), Some(6 * MS + 500_000));
        f.observe(3, 505 * MS); // 500 ms of silence
        assert_eq!(f.next_due_ns(), None);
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
