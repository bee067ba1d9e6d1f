//! What the alarm sounds, given the decision: the audio pause and the escalation of an unanswered
//! WARNING, as a pure state machine driven by times passed in (like [`crate::Policy`]).
//!
//! The annunciator never changes a decision: the state, the Alert topic and the event log's
//! transitions are the policy's. It only chooses the [`AlarmSignal`] the sound sink plays, and
//! reports the pause and the escalation as events of their own for the event log:
//! - **Audio pause** (IEC 60601-1-8's "audio paused"): silences the sound for a while (default
//!   2 minutes, at most 5). A condition of higher priority than the one paused, or contact,
//!   sounds at once and ends the pause; the pause also ends when the alarm clears (SAFE), so a
//!   later WARNING sounds again, and when it times out.
//! - **Escalation**: a WARNING (medium priority) that lasts longer than `escalate_after` without
//!   a pause repeats at the shorter escalated interval until it clears or is paused.
//! - **No chatter**: a higher priority sounds at once, silence (SAFE: the policy has its own hold)
//!   too; a lower priority that is still an alarm (contact over, the arms still too close; a
//!   FAULT cleared into a WARNING) only once it has lasted [`DOWNGRADE_NS`], so that a surface
//!   clearance flickering around 0 does not restart the bursts on every sample.

use crate::priority::AlarmPriority;
use crate::tone::AlarmSignal;
use serde::Serialize;

/// The longest audio pause the standard's spirit allows here (a nurse's "not now", not an off
/// switch): `audio_pause_s` is capped at this.
pub const MAX_PAUSE_NS: u64 = 300 * 1_000_000_000;
pub const DEFAULT_PAUSE_NS: u64 = 120 * 1_000_000_000;
pub const DEFAULT_ESCALATE_AFTER_NS: u64 = 10 * 1_000_000_000;
/// How long a lower, still alarming priority must last before the sound steps down to it (ns).
pub const DOWNGRADE_NS: u64 = 1_000_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AnnunciatorConfig {
    /// How long a pause lasts when the request names no duration (ns).
    pub pause_ns: u64,
    /// How long a WARNING may sound unanswered before it escalates (ns).
    pub escalate_after_ns: u64,
    /// The longest pause a request may ask for (ns; at most [`MAX_PAUSE_NS`]).
    pub max_pause_ns: u64,
}

impl AnnunciatorConfig {
    /// `[alert] audio_pause_s`, `audio_pause_max_s` and `escalate_after_s`.
    pub fn from_alert(c: &crate::AlertConfig) -> Self {
        const S: u64 = 1_000_000_000;
        AnnunciatorConfig {
            pause_ns: c.audio_pause_s.saturating_mul(S),
            escalate_after_ns: (c.escalate_after_s * 1e9) as u64,
            max_pause_ns: c.audio_pause_max_s.saturating_mul(S).min(MAX_PAUSE_NS),
        }
    }
}

impl Default for AnnunciatorConfig {
    fn default() -> Self {
        AnnunciatorConfig {
            pause_ns: DEFAULT_PAUSE_NS,
            escalate_after_ns: DEFAULT_ESCALATE_AFTER_NS,
            max_pause_ns: MAX_PAUSE_NS,
        }
    }
}

/// The alarm condition of the current decision, as far as the sound is concerned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Condition {
    pub priority: AlarmPriority,
    /// The surfaces touch (capsule or mesh clearance at or below 0): breaks any pause.
    pub contact: bool,
}

impl Condition {
    pub const CLEAR: Condition = Condition {
        priority: AlarmPriority::None,
        contact: false,
    };
}

/// Why a pause ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PauseEnd {
    /// Its time ran out.
    Expired,
    /// A condition of higher priority than the one paused began.
    HigherPriority,
    /// The arms touch.
    Contact,
    /// The alarm cleared (SAFE).
    Cleared,
}

/// Something the event log records beside the transitions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum AnnunciatorEvent {
    /// The sound is paused until `until_ns` (the caller's clock), while `priority` sounded.
    AudioPaused {
        t_ns: u64,
        until_ns: u64,
        priority: AlarmPriority,
    },
    /// A pause request while nothing sounded: nothing to pause.
    PauseIgnored {
        t_ns: u64,
    },
    AudioPauseEnded {
        t_ns: u64,
        why: PauseEnd,
    },
    /// A WARNING sounded longer than `escalate_after` unanswered: it repeats sooner now.
    Escalated {
        t_ns: u64,
        since_ns: u64,
    },
}

#[derive(Clone, Copy, Debug)]
struct Pause {
    until_ns: u64,
    /// The priority that sounded when the pause began.
    priority: AlarmPriority,
}

pub struct Annunciator {
    config: AnnunciatorConfig,
    condition: Condition,
    /// The priority the sound gives (the condition's, a step down delayed by [`DOWNGRADE_NS`]),
    /// and since when the condition has been lower than it.
    sounded: AlarmPriority,
    lower_since_ns: Option<u64>,
    /// When the current medium priority condition began sounding (or was last answered).
    medium_since_ns: Option<u64>,
    escalated: bool,
    pause: Option<Pause>,
    events: Vec<AnnunciatorEvent>,
}

impl Annunciator {
    pub fn new(config: AnnunciatorConfig) -> Self {
        Annunciator {
            config,
            condition: Condition::CLEAR,
            sounded: AlarmPriority::None,
            lower_since_ns: None,
            medium_since_ns: None,
            escalated: false,
            pause: None,
            events: Vec::new(),
        }
    }

    /// The decision's condition at `t_ns`; call on every decision (and on a tick, so that a pause
    /// expires and a WARNING escalates on time even when no sample arrives).
    pub fn update(&mut self, condition: Condition, t_ns: u64) {
        let before = self.condition;
        self.condition = condition;
        if condition.priority >= self.sounded || condition.priority == AlarmPriority::None {
            self.sounded = condition.priority;
            self.lower_since_ns = None;
        } else {
            let since = *self.lower_since_ns.get_or_insert(t_ns);
            if t_ns.saturating_sub(since) >= DOWNGRADE_NS {
                self.sounded = condition.priority;
                self.lower_since_ns = None;
            }
        }
        if let Some(p) = self.pause {
            let why = if condition.priority == AlarmPriority::None {
                Some(PauseEnd::Cleared)
            } else if condition.contact && !before.contact {
                Some(PauseEnd::Contact)
            } else if condition.priority > p.priority {
                Some(PauseEnd::HigherPriority)
            } else if t_ns >= p.until_ns {
                Some(PauseEnd::Expired)
            } else {
                None
            };
            if let Some(why) = why {
                self.end_pause(t_ns, why);
            }
        }
        if condition.priority == AlarmPriority::Medium {
            let since = *self.medium_since_ns.get_or_insert(t_ns);
            let answered = self.pause.is_some();
            if !self.escalated
                && !answered
                && t_ns.saturating_sub(since) > self.config.escalate_after_ns
            {
                self.escalated = true;
                self.events.push(AnnunciatorEvent::Escalated {
                    t_ns,
                    since_ns: since,
                });
            }
        } else {
            self.medium_since_ns = None;
            self.escalated = false;
        }
    }

    /// The operator asks for quiet at `t_ns` for `duration_ns` (the configured pause when
    /// `None`; capped at the configured maximum, itself at most [`MAX_PAUSE_NS`]). Returns the time the pause ends, or `None` when
    /// nothing sounds (nothing to pause; logged as such).
    pub fn pause(&mut self, t_ns: u64, duration_ns: Option<u64>) -> Option<u64> {
        if self.condition.priority == AlarmPriority::None {
            self.events.push(AnnunciatorEvent::PauseIgnored { t_ns });
            return None;
        }
        let duration = duration_ns
            .unwrap_or(self.config.pause_ns)
            .min(self.config.max_pause_ns)
            .min(MAX_PAUSE_NS);
        let until_ns = t_ns.saturating_add(duration);
        // What is silenced is what sounds (a step down may still be pending).
        let priority = self.sounded.max(self.condition.priority);
        self.pause = Some(Pause { until_ns, priority });
        // A pause answers the WARNING: it no longer escalates, and its clock starts again.
        self.escalated = false;
        self.medium_since_ns = (self.condition.priority == AlarmPriority::Medium).then_some(t_ns);
        self.events.push(AnnunciatorEvent::AudioPaused {
            t_ns,
            until_ns,
            priority,
        });
        Some(until_ns)
    }

    fn end_pause(&mut self, t_ns: u64, why: PauseEnd) {
        self.pause = None;
        if self.condition.priority == AlarmPriority::Medium {
            self.medium_since_ns = Some(t_ns);
        }
        self.events
            .push(AnnunciatorEvent::AudioPauseEnded { t_ns, why });
    }

    /// What the sink should sound now.
    pub fn signal(&self) -> AlarmSignal {
        if self.pause.is_some() {
            return AlarmSignal::SILENT;
        }
        AlarmSignal {
            priority: self.sounded,
            escalated: self.escalated && self.sounded == AlarmPriority::Medium,
        }
    }

    /// The time left in the pause at `t_ns` (ns), for the countdown; `None` when not paused.
    pub fn paused_for(&self, t_ns: u64) -> Option<u64> {
        self.pause.map(|p| p.until_ns.saturating_sub(t_ns))
    }

    /// The priority that sounded when the current pause began (None when not paused).
    pub fn paused_priority(&self) -> Option<AlarmPriority> {
        self.pause.map(|p| p.priority)
    }

    /// The condition last given to [`Self::update`].
    pub fn condition(&self) -> Condition {
        self.condition
    }

    pub fn escalated(&self) -> bool {
        self.escalated
    }

    /// The events since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<AnnunciatorEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;
    const MEDIUM: Condition = Condition {
        priority: AlarmPriority::Medium,
        contact: false,
    };
    const HIGH: Condition = Condition {
        priority: AlarmPriority::High,
        contact: false,
    };
    const CONTACT: Condition = Condition {
        priority: AlarmPriority::High,
        contact: true,
    };

    fn annunciator() -> Annunciator {
        Annunciator::new(AnnunciatorConfig::default())
    }

    #[test]
    fn a_pause_silences_until_it_expires() {
        let mut a = annunciator();
        a.update(MEDIUM, 0);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::Medium));
        assert_eq!(a.pause(S, None), Some(121 * S));
        a.update(MEDIUM, 60 * S);
        assert_eq!(a.signal(), AlarmSignal::SILENT);
        assert_eq!(a.paused_for(60 * S), Some(61 * S));
        a.update(MEDIUM, 121 * S);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::Medium));
        assert_eq!(
            a.take_events(),
            [
                AnnunciatorEvent::AudioPaused {
                    t_ns: S,
                    until_ns: 121 * S,
                    priority: AlarmPriority::Medium
                },
                AnnunciatorEvent::AudioPauseEnded {
                    t_ns: 121 * S,
                    why: PauseEnd::Expired
                }
            ]
        );
    }

    #[test]
    fn a_higher_priority_or_contact_sounds_at_once() {
        let mut a = annunciator();
        a.update(MEDIUM, 0);
        a.pause(0, None);
        a.update(HIGH, S);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::High));
        // Paused during a FAULT, the arms then touch: contact breaks that pause too.
        a.pause(2 * S, None);
        a.update(HIGH, 3 * S);
        assert_eq!(a.signal(), AlarmSignal::SILENT);
        a.update(CONTACT, 4 * S);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::High));
        let ends: Vec<PauseEnd> = a
            .take_events()
            .into_iter()
            .filter_map(|e| match e {
                AnnunciatorEvent::AudioPauseEnded { why, .. } => Some(why),
                _ => None,
            })
            .collect();
        assert_eq!(ends, [PauseEnd::HigherPriority, PauseEnd::Contact]);
    }

    #[test]
    fn a_pause_ends_when_the_alarm_clears_and_nothing_to_pause_is_logged() {
        let mut a = annunciator();
        assert_eq!(a.pause(0, None), None);
        a.update(MEDIUM, S);
        a.pause(S, Some(30 * S));
        a.update(Condition::CLEAR, 2 * S);
        a.update(MEDIUM, 3 * S);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::Medium));
        let events = a.take_events();
        assert_eq!(events[0], AnnunciatorEvent::PauseIgnored { t_ns: 0 });
        assert_eq!(
            events[2],
            AnnunciatorEvent::AudioPauseEnded {
                t_ns: 2 * S,
                why: PauseEnd::Cleared
            }
        );
    }

    #[test]
    fn pauses_are_capped_at_five_minutes() {
        let mut a = annunciator();
        a.update(HIGH, 0);
        assert_eq!(a.pause(0, Some(3_600 * S)), Some(300 * S));
        let mut short = Annunciator::new(AnnunciatorConfig {
            max_pause_ns: 60 * S,
            ..AnnunciatorConfig::default()
        });
        short.update(MEDIUM, 0);
        assert_eq!(short.pause(0, Some(90 * S)), Some(60 * S));
        assert_eq!(short.paused_priority(), Some(AlarmPriority::Medium));
        let c = AnnunciatorConfig::from_alert(&crate::AlertConfig::default());
        assert_eq!(c, AnnunciatorConfig::default());
    }

    #[test]
    fn an_unanswered_warning_escalates_and_a_pause_answers_it() {
        let mut a = annunciator();
        a.update(MEDIUM, 0);
        a.update(MEDIUM, 10 * S);
        assert!(!a.escalated(), "not beyond 10 s yet");
        a.update(MEDIUM, 10 * S + 1);
        assert!(a.escalated());
        assert!(a.signal().escalated);
        assert_eq!(
            a.take_events(),
            [AnnunciatorEvent::Escalated {
                t_ns: 10 * S + 1,
                since_ns: 0
            }]
        );
        // Paused: silent and no longer escalated; after the pause the clock starts again.
        a.pause(11 * S, Some(5 * S));
        assert_eq!(a.signal(), AlarmSignal::SILENT);
        a.update(MEDIUM, 16 * S);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::Medium));
        a.update(MEDIUM, 25 * S);
        assert!(!a.escalated());
        a.update(MEDIUM, 26 * S + 1);
        assert!(a.escalated());
        // A FAULT in between is high priority, never "escalated"; a new WARNING starts afresh.
        a.update(HIGH, 27 * S);
        assert!(!a.signal().escalated);
        a.update(MEDIUM, 28 * S);
        assert!(!a.escalated());
    }

    #[test]
    fn a_step_down_waits_a_second_and_a_flickering_contact_does_not_chatter() {
        let mut a = annunciator();
        a.update(MEDIUM, 0);
        // The surfaces touch and part on alternate samples (1 ms apart): high all along.
        for i in 1..500 {
            a.update(if i % 2 == 1 { CONTACT } else { MEDIUM }, i * 1_000_000);
            assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::High), "{i}");
        }
        // Apart for good: medium once that has lasted a second.
        a.update(MEDIUM, 500_000_000);
        a.update(MEDIUM, 1_499_000_000);
        assert_eq!(a.signal().priority, AlarmPriority::High);
        a.update(MEDIUM, 1_500_000_000);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::Medium));
        // Silence (SAFE) at once.
        a.update(HIGH, 2 * S);
        a.update(Condition::CLEAR, 2 * S + 1);
        assert_eq!(a.signal(), AlarmSignal::SILENT);
        // A pause during a pending step down silences the high priority that sounds: a
        // FAULT again does not end it, contact does.
        a.update(HIGH, 3 * S);
        a.update(MEDIUM, 3 * S + 1);
        a.pause(3 * S + 2, None);
        a.update(HIGH, 3 * S + 3);
        assert_eq!(a.signal(), AlarmSignal::SILENT);
        a.update(CONTACT, 3 * S + 4);
        assert_eq!(a.signal(), AlarmSignal::of(AlarmPriority::High));
    }
}
