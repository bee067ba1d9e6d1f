//! The sink role: several inputs, no pipeline output (alert, record, view).
//!
//! A sink's inputs are [`SinkInput`]s, each one of three kinds:
//! - woken with a deadline ([`SinkInput::with_deadline`]): its listener wakes the sink, and a
//!   silence of `deadline` is reported ([`SinkInput::missed`]);
//! - woken without a deadline ([`SinkInput::woken`]);
//! - polled ([`SinkInput::polled`]): no listener, read when the sink likes (on another input's
//!   wake-up or the tick). A listener costs every publisher a notification per sample, so an
//!   observer that needs no wake-up (view, record) holds none.
//!
//! [`run_sink`] owns the loop: the WaitSet, the deadlines, the periodic tick, the lost-wake-up
//! re-arm, shutdown, and the per-input counts (seq gaps, restarts, repeats, samples taken on
//! the re-arm check). Its handler is called once per wake-up, after the loop has marked on every
//! input why it woke; it must drain ([`SinkInput::drain`]) every input that is
//! [`SinkInput::due`], or the WaitSet wakes again at once.
//!
//! The re-arm (docs/pipeline.md, "A lost wake-up"): iceoryx2 can lose a listener's wake-up for
//! good, and only a drain re-arms it. A woken input with a deadline is checked (due) whenever it
//! was silent for [`REARM`] or its deadline, whichever is shorter; every woken input is due on
//! the tick (the only re-arm of one without a deadline). The clock is read only on a silent check of a deadline longer than [`REARM`],
//! never per sample.

use crate::error::{iox, iox_at, RuntimeError};
use crate::ipc::PolledInput;
use crate::shutdown::Shutdown;
use crate::stage::REARM;
use crate::Result;
use clearance_messages::{monotonic_ns, Payload};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;
use iceoryx2::waitset::WaitSetRunResult;
use std::cell::Cell;
use std::time::Duration;

/// Counts of one input.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InputStats {
    /// Samples taken.
    pub received: u64,
    /// Missing from the seq sequence (overwritten in the subscriber buffer before they were read,
    /// or never published).
    pub lost: u64,
    /// Gaps in the seq sequence (each of `lost` samples or more).
    pub seq_gaps: u64,
    /// Times the seq went backwards: the publisher restarted.
    pub restarts: u64,
    /// Samples with seq 0 or the previous seq again (the alert's decisions on silence).
    pub repeats: u64,
    pub last_seq: u64,
    /// Times the deadline passed with nothing received.
    pub deadline_misses: u64,
    /// Samples found by the re-arm check (a silent deadline), not by a wake-up: their
    /// notification was lost, or came no sooner than the check (a stalled vCPU wakes to both).
    pub taken_on_rearm: u64,
}

/// What a sequence number says about the stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeqEvent {
    Next,
    /// `lost` samples are missing before this one.
    Gap {
        lost: u64,
    },
    /// Smaller than before: the publisher restarted its sequence.
    Restart,
    /// Seq 0 or the previous seq again: a decision without a new sample.
    Repeat,
}

impl InputStats {
    /// Count the sample `seq`.
    pub fn observe(&mut self, seq: u64) -> SeqEvent {
        self.received += 1;
        let last = self.last_seq;
        let event = if seq == 0 || seq == last {
            self.repeats += 1;
            SeqEvent::Repeat
        } else if last != 0 && seq > last + 1 {
            let lost = seq - last - 1;
            self.lost += lost;
            self.seq_gaps += 1;
            SeqEvent::Gap { lost }
        } else if last != 0 && seq < last {
            self.restarts += 1;
            SeqEvent::Restart
        } else {
            SeqEvent::Next
        };
        if seq != 0 {
            self.last_seq = seq;
        }
        event
    }
}

/// Why the loop woke, for one input: set by [`run_sink`] before each call of the handler.
#[derive(Clone, Copy, Debug, Default)]
struct Woke {
    /// Its listener fired.
    event: bool,
    /// Its re-arm check fired (silent for REARM or its deadline).
    check: bool,
    /// Its deadline passed with nothing received.
    missed: bool,
    /// The sink's tick.
    tick: bool,
}

/// One input of a sink: a subscriber, and a listener unless it is polled.
pub struct SinkInput<S: IoxService, T: Payload> {
    polled: PolledInput<S, T>,
    listener: Option<Listener<S>>,
    deadline: Option<Duration>,
    stats: Cell<InputStats>,
    woke: Cell<Woke>,
    /// Deadlines longer than REARM: `received` at the last silent check and when it changed.
    checked_received: Cell<u64>,
    quiet_since_ns: Cell<u64>,
    /// The first gap, restart and re-arm take are logged; the later ones only counted.
    logged: Cell<Logged>,
    /// Only the latest sample matters (a display): gaps are counted, never logged.
    latest_only: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct Logged {
    gap: bool,
    rearm: bool,
}

impl<S: IoxService, T: Payload> SinkInput<S, T> {
    /// An input whose listener wakes the sink, with a deadline on its silence.
    pub fn with_deadline(node: &Node<S>, deadline: Duration) -> Result<Self> {
        Self::open(node, true, Some(deadline))
    }

    /// An input whose listener wakes the sink, without a deadline (drained on the tick too).
    pub fn woken(node: &Node<S>) -> Result<Self> {
        Self::open(node, true, None)
    }

    /// An input without a listener: never wakes the sink, read when the sink likes.
    pub fn polled(node: &Node<S>) -> Result<Self> {
        Self::open(node, false, None)
    }

    fn open(node: &Node<S>, woken: bool, deadline: Option<Duration>) -> Result<Self> {
        let name = T::TOPIC.name();
        // Listener first: once the subscriber is visible (wait_for_subscribers), the
        // publisher's notifications reach us.
        let listener = match woken {
            true => Some(
                crate::ipc::event(node, name)?
                    .listener_builder()
                    .create()
                    .map_err(iox(format!("create listener on {name:?}")))?,
            ),
            false => None,
        };
        Ok(SinkInput {
            polled: PolledInput::open(node, name)?,
            listener,
            deadline,
            stats: Cell::default(),
            woke: Cell::default(),
            checked_received: Cell::new(0),
            quiet_since_ns: Cell::new(monotonic_ns()),
            logged: Cell::default(),
            latest_only: false,
        })
    }

    /// For a consumer that needs only the latest sample (a display): what overflows its buffer
    /// between two reads is counted as lost but not logged.
    pub fn latest_only(mut self) -> Self {
        self.latest_only = true;
        self
    }

    pub fn name(&self) -> &'static str {
        T::TOPIC.name()
    }

    pub fn stats(&self) -> InputStats {
        self.stats.get()
    }

    /// Number of publishers currently connected: 0 once the upstream process has stopped.
    pub fn publishers(&self) -> usize {
        self.polled.publishers()
    }

    /// Its listener fired in this wake-up.
    pub fn woken_by_event(&self) -> bool {
        self.woke.get().event
    }

    /// Its deadline passed with nothing received, in this wake-up.
    pub fn missed(&self) -> bool {
        self.woke.get().missed
    }

    /// It must be drained in this wake-up: its listener fired, its re-arm check is due, or (a
    /// woken input) the tick.
    pub fn due(&self) -> bool {
        let w = self.woke.get();
        w.event || w.check || (w.tick && self.listener.is_some())
    }

    /// Hand every received sample to `f` in order and, for a woken input, consume its
    /// notifications (which re-arms the listener). Stops at the first error of `f`. Samples
    /// taken on a re-arm check are counted (`taken_on_rearm`).
    ///
    /// Samples first: consuming the notifications is a system call, and it need not delay the
    /// sample. Every notification consumed was sent after its sample, so the second pass takes
    /// each sample whose notification the first pass had not yet seen.
    pub fn try_drain<E: From<RuntimeError>>(
        &self,
        mut f: impl FnMut(&T) -> std::result::Result<(), E>,
    ) -> std::result::Result<usize, E> {
        let mut n = self.try_receive_pending(&mut f)?;
        if let Some(listener) = &self.listener {
            listener
                .try_wait(|_| {})
                .map_err(iox_at("listener on", self.name()))?;
            n += self.try_receive_pending(&mut f)?;
        }
        if n > 0 && self.woke.get().check {
            self.on_rearm(n);
        }
        Ok(n)
    }

    /// [`Self::try_drain`] with an infallible `f`.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize> {
        self.try_drain(|s| {
            f(s);
            Ok::<(), RuntimeError>(())
        })
    }

    /// [`Self::try_receive_pending`] with an infallible `f`.
    pub fn receive_pending(&self, mut f: impl FnMut(&T)) -> Result<usize> {
        self.try_receive_pending(|s| {
            f(s);
            Ok::<(), RuntimeError>(())
        })
    }

    /// Hand the samples already received to `f` in order without consuming the notifications
    /// (no system call): for an input read on another input's wake-up; a woken input's pending
    /// notifications wake the sink again and [`Self::try_drain`] consumes them then. Stops at
    /// the first error of `f`.
    pub fn try_receive_pending<E: From<RuntimeError>>(
        &self,
        mut f: impl FnMut(&T) -> std::result::Result<(), E>,
    ) -> std::result::Result<usize, E> {
        let mut stats = self.stats.get();
        let mut n = 0;
        let result = self.polled.try_receive_pending(|sample: &T| {
            n += 1;
            let event = stats.observe(sample.seq());
            self.on_seq(event, sample.seq());
            f(sample)
        });
        self.stats.set(stats);
        result.map(|_| n)
    }

    fn on_seq(&self, event: SeqEvent, seq: u64) {
        match event {
            SeqEvent::Gap { lost } => {
                let mut logged = self.logged.get();
                if !logged.gap && !self.latest_only {
                    logged.gap = true;
                    self.logged.set(logged);
                    tracing::warn!(
                        topic = self.name(),
                        seq,
                        lost,
                        "samples lost before the sink read them (subscriber buffer overflowed, or never published)"
                    );
                }
            }
            SeqEvent::Restart if !self.latest_only => {
                tracing::info!(
                    topic = self.name(),
                    seq,
                    "the publisher restarted its sequence"
                )
            }
            SeqEvent::Restart | SeqEvent::Next | SeqEvent::Repeat => {}
        }
    }

    fn on_rearm(&self, samples: usize) {
        let mut stats = self.stats.get();
        stats.taken_on_rearm += samples as u64;
        self.stats.set(stats);
        let mut logged = self.logged.get();
        if !logged.rearm {
            logged.rearm = true;
            self.logged.set(logged);
            tracing::warn!(
                topic = self.name(),
                samples,
                "input samples found by the re-arm check, not by a wake-up (a lost or late notification)"
            );
        }
    }

    /// The interval of its WaitSet deadline, for an input with a deadline: the shorter of REARM
    /// and its own deadline. One without is re-armed on the tick only (a rare topic such as
    /// Health would otherwise wake the sink every REARM).
    fn check_interval(&self) -> Option<Duration> {
        self.listener.as_ref()?;
        Some(self.deadline?.min(REARM))
    }

    /// Its re-arm check fired: whether its own deadline passed (the clock is read only for a
    /// deadline longer than the check's interval).
    fn deadline_passed(&self) -> bool {
        let Some(deadline) = self.deadline else {
            return false;
        };
        if deadline <= REARM {
            return true;
        }
        let now = monotonic_ns();
        let received = self.stats.get().received;
        if received != self.checked_received.get() {
            self.checked_received.set(received);
            self.quiet_since_ns.set(now);
            return false;
        }
        if now.saturating_sub(self.quiet_since_ns.get()) >= deadline.as_nanos() as u64 {
            self.quiet_since_ns.set(now);
            return true;
        }
        false
    }
}

/// An input as the loop sees it: its listener, its check interval, and its wake-up marks.
trait Attached<S: IoxService> {
    fn listener(&self) -> Option<&Listener<S>>;
    fn check_interval(&self) -> Option<Duration>;
    fn mark(&self, woke: Woke);
    fn deadline_passed(&self) -> bool;
    fn count_miss(&self);
    fn name(&self) -> &'static str;
    fn stats(&self) -> InputStats;
}

impl<S: IoxService, T: Payload> Attached<S> for SinkInput<S, T> {
    fn listener(&self) -> Option<&Listener<S>> {
        self.listener.as_ref()
    }
    fn check_interval(&self) -> Option<Duration> {
        SinkInput::check_interval(self)
    }
    fn mark(&self, woke: Woke) {
        self.woke.set(woke)
    }
    fn deadline_passed(&self) -> bool {
        SinkInput::deadline_passed(self)
    }
    fn count_miss(&self) {
        let mut stats = self.stats.get();
        stats.deadline_misses += 1;
        self.stats.set(stats);
    }
    fn name(&self) -> &'static str {
        SinkInput::name(self)
    }
    fn stats(&self) -> InputStats {
        SinkInput::stats(self)
    }
}

/// The inputs a sink's loop waits on, in any number and of any payload type.
pub struct Inputs<'a, S: IoxService> {
    list: Vec<&'a dyn Attached<S>>,
}

impl<'a, S: IoxService> Inputs<'a, S> {
    pub fn new() -> Self {
        Inputs { list: Vec::new() }
    }

    pub fn with<T: Payload>(mut self, input: &'a SinkInput<S, T>) -> Self {
        self.list.push(input);
        self
    }
}

impl<S: IoxService> Default for Inputs<'_, S> {
    fn default() -> Self {
        Self::new()
    }
}

/// Why the sink woke (beside each input's own marks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Wake {
    /// The sink's periodic tick.
    pub tick: bool,
}

/// Counts of one run of a sink.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SinkSummary {
    /// Handler calls.
    pub wakeups: u64,
    pub ticks: u64,
}

/// Run a sink named `name` until `shutdown` is requested or `handler` fails: wait on `inputs`
/// and a `tick` interval (at which shutdown is seen at the latest), and call `handler` once per
/// wake-up.
pub fn run_sink<S: IoxService, E: From<RuntimeError>>(
    name: &'static str,
    inputs: Inputs<'_, S>,
    tick: Duration,
    shutdown: &Shutdown,
    mut handler: impl FnMut(Wake) -> std::result::Result<(), E>,
) -> std::result::Result<SinkSummary, E>
where
    Listener<S>: SynchronousMultiplexing,
{
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(iox("create waitset"))?;
    let mut guards = Vec::with_capacity(inputs.list.len());
    for input in &inputs.list {
        let guard = match (input.listener(), input.check_interval()) {
            (Some(l), Some(interval)) => Some(
                ws.attach_deadline(l, interval)
                    .map_err(iox(format!("attach the deadline of {}", input.name())))?,
            ),
            (Some(l), None) => Some(
                ws.attach_notification(l)
                    .map_err(iox(format!("attach the listener of {}", input.name())))?,
            ),
            (None, _) => None,
        };
        guards.push(guard);
    }
    let tick_guard = ws.attach_interval(tick).map_err(iox("attach the tick"))?;
    tracing::info!(
        sink = name,
        inputs = ?inputs.list.iter().map(|i| i.name()).collect::<Vec<_>>(),
        tick_ms = tick.as_millis() as u64,
        "sink running"
    );

    let mut summary = SinkSummary::default();
    let mut failure: Option<E> = None;
    while failure.is_none() && !shutdown.requested() {
        let mut on_event = |id: WaitSetAttachmentId<S>| {
            let tick = id.has_event_from(&tick_guard);
            for (input, guard) in inputs.list.iter().zip(&guards) {
                let mut woke = Woke {
                    tick,
                    ..Woke::default()
                };
                if let Some(g) = guard {
                    woke.event = id.has_event_from(g);
                    woke.check = id.has_missed_deadline(g);
                    if woke.check && input.deadline_passed() {
                        woke.missed = true;
                        input.count_miss();
                    }
                }
                input.mark(woke);
            }
            summary.wakeups += 1;
            summary.ticks += u64::from(tick);
            if let Err(e) = handler(Wake { tick }) {
                failure.get_or_insert(e);
            }
            if failure.is_some() || shutdown.requested() {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        };
        match ws.wait_and_process_once(&mut on_event) {
            Ok(WaitSetRunResult::AllEventsHandled) | Ok(WaitSetRunResult::Interrupt) => {}
            Ok(_) => break,
            Err(e) => {
                failure.get_or_insert(
                    RuntimeError::Iox {
                        what: "waitset".into(),
                        detail: format!("{e:?}"),
                    }
                    .into(),
                );
            }
        }
    }
    for input in &inputs.list {
        tracing::info!(sink = name, input = input.name(), stats = ?input.stats(), "sink input");
    }
    tracing::info!(sink = name, ?summary, "sink stopped");
    match failure {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

#[cfg(test)]
mod tests {
    use super::{InputStats, SeqEvent};

    #[test]
    fn seqs_count_gaps_restarts_and_repeats() {
        let mut s = InputStats::default();
        assert_eq!(s.observe(1), SeqEvent::Next);
        assert_eq!(s.observe(2), SeqEvent::Next);
        assert_eq!(s.observe(5), SeqEvent::Gap { lost: 2 });
        assert_eq!(s.observe(5), SeqEvent::Repeat);
        assert_eq!(s.observe(0), SeqEvent::Repeat);
        assert_eq!(s.observe(6), SeqEvent::Next);
        assert_eq!(s.observe(1), SeqEvent::Restart);
        assert_eq!(s.observe(2), SeqEvent::Next);
        assert_eq!(
            (s.received, s.lost, s.seq_gaps, s.restarts, s.repeats, s.last_seq),
            (8, 2, 1, 1, 2, 2)
        );
    }
}
