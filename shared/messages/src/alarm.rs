//! The audio pause (IEC 60601-1-8): the operator's request to silence the alarm sound for a while
//! ([`AlarmPause`], the `clearance/alarm_pause` topic: published by the operator page's view and
//! by `clearance-alert --pause`, read by the alert stage), and the alert stage's account of what
//! it sounds ([`AlarmAudio`], `clearance/alarm_audio`: not a pipeline topic, read by the view and
//! by `clearance-alert --pause` for its answer).
//!
//! A pause never changes a decision: the Alert topic and the event log's transitions are the
//! same with or without it. It is the one input the safety path takes from an observer, and it
//! can only silence the sound for at most 5 minutes; a higher priority or contact sounds at once.

use crate::stamps::Stamps;
use iceoryx2::prelude::*;

/// Room for the requester's name ("page 127.0.0.1:51234", "terminal pid 4242").
pub const REQUESTER_LEN: usize = 40;

/// Who asked (`AlarmPause::source`).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PauseSource {
    /// The operator page's button (through the view).
    Page = 1,
    /// `clearance-alert --pause SECONDS` on the status-line terminal.
    Terminal = 2,
}

impl PauseSource {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(PauseSource::Page),
            2 => Some(PauseSource::Terminal),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PauseSource::Page => "page",
            PauseSource::Terminal => "terminal",
        }
    }
}

/// An audio pause request.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::AlarmPause")]
pub struct AlarmPause {
    /// The requester's own count from 1 (with `requester_pid`, what the alert's answer names).
    pub seq: u64,
    /// CLOCK_MONOTONIC time of the request, ns.
    pub t_acquired_ns: u64,
    /// Unused (no stage stamps a request); kept for the payload trait.
    pub stamps: Stamps,
    /// How long to pause (s); 0 = the configured `[alert] audio_pause_s`. Longer than
    /// `audio_pause_max_s` is cut to it.
    pub seconds: u32,
    /// The requesting process (the view, or the `--pause` command).
    pub requester_pid: u32,
    /// [`PauseSource`].
    pub source: u8,
    pub _pad: [u8; 3],
    /// Always 0 (a request has no validity reasons).
    pub reason: u32,
    /// Who, in words, zero-padded ([`crate::fixed_str`]).
    pub requester: [u8; REQUESTER_LEN],
}

impl AlarmPause {
    pub fn new(
        seq: u64,
        seconds: u32,
        source: PauseSource,
        requester: &str,
        t_ns: u64,
    ) -> AlarmPause {
        AlarmPause {
            seq,
            t_acquired_ns: t_ns,
            stamps: Stamps::default(),
            seconds,
            requester_pid: std::process::id(),
            source: source as u8,
            _pad: [0; 3],
            reason: 0,
            requester: crate::fixed_str(requester),
        }
    }

    pub fn requester(&self) -> &str {
        crate::str_of(&self.requester)
    }

    pub fn source(&self) -> Option<PauseSource> {
        PauseSource::from_u8(self.source)
    }
}

/// What became of the latest request (`AlarmAudio::answer`).
pub mod answer {
    /// No request yet.
    pub const NONE: u8 = 0;
    /// The sound is paused.
    pub const PAUSED: u8 = 1;
    /// Nothing sounded: nothing to pause (logged).
    pub const NOTHING_TO_PAUSE: u8 = 2;
}

/// The alert stage's sound, published on a change and a few times a second.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::AlarmAudio")]
pub struct AlarmAudio {
    /// Publications from 1.
    pub seq: u64,
    /// CLOCK_MONOTONIC publish time, ns.
    pub t_ns: u64,
    /// The pause's end (CLOCK_MONOTONIC, ns); 0 = not paused.
    pub paused_until_ns: u64,
    /// The latest request answered: its requester's pid and seq, and [`answer`].
    pub request_pid: u32,
    pub _pad0: u32,
    pub request_seq: u64,
    pub answer: u8,
    /// The priority sounding now (the Alert's `priority` code; 0 while paused or SAFE).
    pub sounding: u8,
    /// The priority paused (0 = not paused).
    pub paused_priority: u8,
    /// 1: an unanswered WARNING escalated (its bursts repeat sooner).
    pub escalated: u8,
    /// 1: the sound sink cannot sound (no player or device).
    pub no_sound: u8,
    pub _pad1: [u8; 3],
}

impl AlarmAudio {
    pub const EMPTY: AlarmAudio = AlarmAudio {
        seq: 0,
        t_ns: 0,
        paused_until_ns: 0,
        request_pid: 0,
        _pad0: 0,
        request_seq: 0,
        answer: answer::NONE,
        sounding: 0,
        paused_priority: 0,
        escalated: 0,
        no_sound: 0,
        _pad1: [0; 3],
    };

    /// The pause's time left at `now_ns` (ns); None when not paused.
    pub fn paused_for(&self, now_ns: u64) -> Option<u64> {
        (self.paused_until_ns != 0).then(|| self.paused_until_ns.saturating_sub(now_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_carry_their_requester_and_the_pause_its_time_left() {
        let p = AlarmPause::new(3, 120, PauseSource::Page, "page 127.0.0.1:5000", 10);
        assert_eq!(p.requester(), "page 127.0.0.1:5000");
        assert_eq!(p.source(), Some(PauseSource::Page));
        assert_eq!(p.requester_pid, std::process::id());
        let mut a = AlarmAudio::EMPTY;
        assert_eq!(a.paused_for(5), None);
        a.paused_until_ns = 100;
        assert_eq!(a.paused_for(40), Some(60));
        assert_eq!(a.paused_for(140), Some(0));
        assert_eq!(std::mem::size_of::<AlarmPause>() % 8, 0);
    }
}
