//! The source role: a producer of samples, paced (a schedule: the mock, replay) or event-driven
//! (a sample whenever the hardware gives one).
//!
//! A [`Source`] says when its next sample is due and makes it; [`run_source`] owns the rest:
//! waiting for the due time while seeing shutdown, the output's stamps (a source's sample
//! carries only its own publish stamp), publishing, and the count. Real-time placement is the
//! node's ([`crate::create_node`]).

use crate::error::RuntimeError;
use crate::ipc::Output;
use crate::shutdown::Shutdown;
use clearance_messages::{monotonic_ns, Payload, Stamps};
use iceoryx2::service::Service as IoxService;

/// A producer of samples.
pub trait Source {
    type Out: Payload;
    type Error: From<RuntimeError>;

    /// When the next sample is due (CLOCK_MONOTONIC ns), asked at `now_ns`; None: the source
    /// has ended. A paced source gives its schedule; an event-driven one `now_ns`, and its
    /// [`Source::sample`] waits for the event.
    fn next_due(&mut self, now_ns: u64) -> Option<u64>;

    /// The sample due now; `now_ns` is when the wait for it ended. The source sets its
    /// `t_acquired_ns`; the runtime its stamps.
    fn sample(&mut self, now_ns: u64) -> Result<Self::Out, Self::Error>;

    /// Called with each sample once it is published (e.g. to record it).
    fn published(&mut self, _sample: &Self::Out) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Counts of one run of a source.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SourceSummary {
    pub published: u64,
    /// Whether the run ended by a shutdown request (not by the source's end).
    pub stopped: bool,
}

/// Run `source` until it ends or `shutdown` is requested, publishing on `output`.
pub fn run_source<S: IoxService, T: Source>(
    output: &Output<S, T::Out>,
    source: &mut T,
    shutdown: &Shutdown,
) -> Result<SourceSummary, T::Error> {
    let mut summary = SourceSummary::default();
    let stop = || shutdown.requested();
    while let Some(due) = source.next_due(monotonic_ns()) {
        if !sleep_until_or(due, stop) {
            summary.stopped = true;
            break;
        }
        let mut sample = source.sample(monotonic_ns())?;
        stamp(&mut sample, monotonic_ns());
        output.publish(sample)?;
        summary.published += 1;
        source.published(&sample)?;
    }
    if shutdown.requested() {
        summary.stopped = true;
    }
    Ok(summary)
}

/// A source's sample carries only its own publish stamp.
fn stamp<T: Payload>(sample: &mut T, now_ns: u64) {
    let stamps = sample.stamps_mut();
    *stamps = Stamps::default();
    if let Some(stage) = T::PUBLISHER {
        stamps.set(stage, now_ns);
    }
}

/// Sleep until CLOCK_MONOTONIC reaches `t_ns`, in steps of at most 50 ms so that a shutdown
/// request is seen; false if `stop` said so first.
pub fn sleep_until_or(t_ns: u64, stop: impl Fn() -> bool) -> bool {
    const STEP: u64 = 50_000_000;
    loop {
        if stop() {
            return false;
        }
        let now = monotonic_ns();
        if now >= t_ns {
            return true;
        }
        // An early end of the sleep (EINTR) only goes round the loop once more.
        crate::stage::sleep_until_ns(t_ns.min(now + STEP));
    }
}

#[cfg(test)]
mod tests {
    use super::stamp;
    use clearance_messages::{ArmState, Payload, SourceKind};

    #[test]
    fn a_source_sample_carries_only_its_own_stamp() {
        let mut s = ArmState::empty(3, SourceKind::Mock);
        s.stamps.fk_ns = 9;
        s.stamps.alert_ns = 9;
        stamp(&mut s, 42);
        assert_eq!(s.stamps().acquire_ns, 42);
        assert_eq!((s.stamps.fk_ns, s.stamps.alert_ns), (0, 0));
    }
}
