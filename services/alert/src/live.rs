//! The live alert stage: Clearance, NeuralClearance and Health in (a WaitSet with a deadline on
//! the analytical input and an interval tick), Alert out, and the event log, the sound sink and
//! the status line driven from the policy's decisions and transitions.
//!
//! What sounds is the annunciator's ([`clearance_alert::Annunciator`]), told every decision: the
//! priority's signal on each change of it, the audio pause (requests on `clearance/alarm_pause`,
//! polled: an operator control never wakes the stage, it is read on every wake-up and the tick)
//! and the escalation of an unanswered WARNING. It never touches a decision: the Alert topic and
//! the log's transitions are the policy's alone. Its state goes out on `clearance/alarm_audio`
//! (the page's and `--pause`'s countdown) and its events into the event log.
//!
//! The neural estimate never wakes the stage: it is read (without a system call) before each
//! analytical sample is decided and at every other wake-up (tick, deadline, Health). Its arrival
//! thus never preempts the analytical path, which runs at lower priorities on the same CPU
//! (docs/pipeline.md, "The neural path"). A neural estimate published before its analytical
//! sample is fused at once; one that comes later re-decides its sample when the next sample or
//! the tick wakes the stage, within the neural budget at 1 kHz (the policy guarantees the same
//! final state either way).

use crate::convert;
use anyhow::{Context, Result};
use clearance_alert::status::StatusLine;
use clearance_alert::{
    AlarmSignal, AlertConfig, Annunciator, AnnunciatorConfig, AnnunciatorEvent, Counters, Decision,
    DecisionSource, EventLog, Policy,
};
use clearance_messages::alarm::answer;
use clearance_messages::{
    monotonic_ns, services, AlarmAudio, AlarmPause, Alert, Clearance, Health, NeuralClearance,
    Stage, Stamps,
};
use clearance_runtime::{run_sink, Inputs, Output, PolledInput, Shutdown, SinkInput};
use iceoryx2::prelude::*;
use std::io::{IsTerminal, Stdout};
use std::time::Duration;

/// Counts of one run, logged at the end.
#[derive(Debug, Default, Clone, Copy)]
pub struct Summary {
    pub alerts_published: u64,
    pub transitions: u64,
    /// Audio pause requests taken, and the pauses they began.
    pub pause_requests: u64,
    pub pauses: u64,
    /// Clearance samples found on the re-arm check (its silent staleness check), not by a
    /// wake-up: a lost notification, or one no sooner than the check (a stalled vCPU wakes to
    /// both).
    pub taken_on_deadline: u64,
    pub policy: Counters,
}

/// Everything a decision drives.
struct Fusion {
    policy: Policy,
    out: Output<ipc::Service, Alert>,
    health_reader: convert::HealthReader,
    /// Stamps of the latest analytical sample, for a neural re-decision of the same seq.
    last_stamps: Stamps,
    sink: Box<dyn clearance_alert::sound::SoundSink>,
    silence: clearance_alert::sound::Silence,
    event_log: Option<EventLog>,
    log_failed: bool,
    status: StatusLine<Stdout>,
    summary: Summary,
    /// What sounds: the annunciator, and the signal the sink was last told.
    annunciator: Annunciator,
    /// Set by the first transition (out of the start-up FAULT), or when the start-up FAULT
    /// outlasts `startup_grace_ns` after `started_ns`: nothing sounds before.
    armed: bool,
    started_ns: u64,
    startup_grace_ns: u64,
    sounding: AlarmSignal,
    audio_out: Output<ipc::Service, AlarmAudio>,
    audio: AlarmAudio,
    audio_published_ns: u64,
}

/// `clearance/alarm_audio` goes out on every change and at least this often (ns): the page's
/// countdown and `--pause`'s answer.
const AUDIO_EVERY_NS: u64 = 250_000_000;

impl Fusion {
    /// A decision on a sample carries that sample's stamps; one on a deadline or on Health
    /// carries no sample (t_acquired_ns = 0), so that it never counts as a latency.
    fn publish(&mut self, d: &Decision, stamps: Stamps) -> Result<()> {
        let mut alert = match d.source {
            DecisionSource::Analytical | DecisionSource::Neural => convert::alert(d, stamps),
            DecisionSource::Deadline | DecisionSource::Health => {
                let mut a = convert::alert(d, Stamps::default());
                a.t_acquired_ns = 0;
                a
            }
        };
        if self.silence.is_silent() {
            alert.reason |= clearance_messages::alert::reason::NO_SOUND;
        }
        alert.stamps.set(Stage::Alert, monotonic_ns());
        self.out.publish(alert)?;
        self.summary.alerts_published += 1;
        // Every decision reaches the annunciator, so that a change of priority (a brief
        // contact among them) sounds at once, whatever the wake-up drains with it. The start-up
        // FAULT (no data yet) is shown, not sounded, while the arms connect: the first
        // transition arms the sound, or the grace running out on a cart still blind (the
        // deadline re-publishes the FAULT every tick, so this is seen within a tick).
        if !self.armed {
            if d.state != clearance_alert::AlertState::Fault {
                self.armed = true;
            } else if d.t_ns.saturating_sub(self.started_ns) >= self.startup_grace_ns {
                self.armed = true;
                tracing::warn!(
                    grace_s = self.startup_grace_ns as f64 / 1e9,
                    "no fresh decision since start-up: the FAULT sounds (high priority)"
                );
            }
        }
        if self.armed {
            self.annunciator.update(d.condition(), d.t_ns);
            self.sound();
        }
        Ok(())
    }

    /// Tell the sink the annunciator's signal when it changed (a sink loops a signal by itself:
    /// its burst, then the interburst silence of its priority, while it lasts).
    fn sound(&mut self) {
        let signal = self.annunciator.signal();
        if signal != self.sounding {
            self.sounding = signal;
            self.sink.play(signal);
        }
    }

    /// An operator's audio pause request (the page's button or `--pause`).
    fn pause(&mut self, p: &AlarmPause, now: u64) {
        self.summary.pause_requests += 1;
        // What the annunciator said before belongs to no requester.
        self.log_events(None);
        let asked = (p.seconds > 0).then(|| u64::from(p.seconds) * 1_000_000_000);
        let until = self.annunciator.pause(now, asked);
        let by = format!("{} (pid {})", p.requester(), p.requester_pid);
        match until {
            Some(until) => {
                self.summary.pauses += 1;
                tracing::warn!(
                    by = %by,
                    seconds = until.saturating_sub(now).div_ceil(1_000_000_000),
                    "audio paused: the alarm is silent, the decision and the display unchanged"
                );
            }
            None => tracing::info!(by = %by, "audio pause asked while nothing sounds: ignored"),
        }
        self.log_events(Some(&by));
        self.audio.request_pid = p.requester_pid;
        self.audio.request_seq = p.seq;
        self.audio.answer = if until.is_some() {
            answer::PAUSED
        } else {
            answer::NOTHING_TO_PAUSE
        };
        self.sound();
    }

    /// The annunciator's events into the event log (and the stage's log).
    fn log_events(&mut self, requester: Option<&str>) {
        for e in self.annunciator.take_events() {
            match e {
                AnnunciatorEvent::AudioPauseEnded { why, .. } => {
                    tracing::info!(?why, "audio pause ended: the alarm sounds again")
                }
                AnnunciatorEvent::Escalated { .. } => {
                    tracing::warn!("WARNING unanswered: escalated (its bursts repeat sooner)")
                }
                AnnunciatorEvent::AudioPaused { .. } | AnnunciatorEvent::PauseIgnored { .. } => {}
            }
            if let Some(log) = &mut self.event_log {
                let written = match requester {
                    Some(by) => log.write_event_by(&e, by),
                    None => log.write_event(&e),
                };
                if let Err(e) = written {
                    if !self.log_failed {
                        tracing::error!("{e}: events are no longer logged");
                        self.log_failed = true;
                    }
                }
            }
        }
    }

    /// `clearance/alarm_audio` on a change, and every [`AUDIO_EVERY_NS`].
    fn publish_audio(&mut self, now: u64) -> Result<()> {
        let a = &self.annunciator;
        let mut next = AlarmAudio {
            paused_until_ns: a.paused_for(now).map_or(0, |left| now + left),
            sounding: self.sounding.priority.code(),
            paused_priority: a.paused_priority().map_or(0, |p| p.code()),
            escalated: u8::from(a.escalated()),
            no_sound: u8::from(self.silence.is_silent()),
            ..self.audio
        };
        let changed = AlarmAudio {
            seq: 0,
            t_ns: 0,
            ..next
        } != AlarmAudio {
            seq: 0,
            t_ns: 0,
            ..self.audio
        };
        if !changed && now.saturating_sub(self.audio_published_ns) < AUDIO_EVERY_NS {
            return Ok(());
        }
        next.seq = self.audio.seq + 1;
        next.t_ns = now;
        self.audio_out.publish(next)?;
        self.audio = next;
        self.audio_published_ns = now;
        Ok(())
    }

    fn analytical(&mut self, c: &Clearance) -> Result<()> {
        let (pairs, n) = convert::pairs(c);
        self.policy
            .set_pairs(&pairs[..n], c.bad_arms, c.lagging_arms);
        let d = self.policy.on_analytical_with_mesh(
            convert::analytical(c),
            convert::rate(c),
            convert::mesh(c),
            monotonic_ns(),
        );
        self.last_stamps = c.stamps;
        self.publish(&d, c.stamps)?;
        self.status
            .record(Some(monotonic_ns().saturating_sub(c.t_acquired_ns)));
        Ok(())
    }

    fn neural(&mut self, n: &NeuralClearance) -> Result<()> {
        if let Some(d) = self.policy.on_neural(convert::neural(n), monotonic_ns()) {
            let mut stamps = self.last_stamps;
            stamps.set(Stage::Infer, n.stamps.get(Stage::Infer));
            self.publish(&d, stamps)?;
        }
        Ok(())
    }

    fn health(&mut self, h: &Health) -> Result<()> {
        let input = self.health_reader.read(h);
        let down = (input.stages_down != 0)
            .then(|| format!("down: {}", convert::stage_names(h, input.stages_down)));
        // A permanent source error (login refused, unknown host, wrong firmware) is said first:
        // it is what the operator must fix.
        // Then a stage down; then a recorder that cannot write (off the safety path: said,
        // never a FAULT).
        let parts: Vec<String> = [
            convert::source_errors(h),
            down,
            convert::recorder_trouble(h),
        ]
        .into_iter()
        .flatten()
        .collect();
        let detail = (!parts.is_empty()).then(|| parts.join("; "));
        self.status.set_detail(detail);
        tracing::debug!(seq = h.seq, ?input, "Health");
        if let Some(d) = self.policy.on_health(input, monotonic_ns()) {
            tracing::warn!(
                down = %convert::stage_names(h, input.stages_down),
                "Health reports a stage down: FAULT"
            );
            self.publish(&d, Stamps::default())?;
        }
        Ok(())
    }

    /// Deadlines; while an input is silent the FAULT is re-published every tick, so that
    /// consumers of Alert get a positive FAULT rather than silence.
    /// `upstream_present`: the Clearance topic still has a publisher (when it has none, the
    /// pipeline is stopping or the distance stage is gone: FAULT all the same, logged quietly).
    fn tick(&mut self, upstream_present: bool) -> Result<()> {
        if let Some(d) = self.policy.on_tick(monotonic_ns()) {
            if d.active.contains(clearance_alert::Reasons::STALE_INPUT) {
                let limit = self.policy.config().staleness_limit_ms;
                if upstream_present {
                    tracing::warn!(
                        staleness_limit_ms = limit,
                        "no fresh analytical decision within the staleness limit (or Health silent): FAULT"
                    );
                } else {
                    tracing::info!(
                        staleness_limit_ms = limit,
                        "Clearance has no publisher (stopping, or the distance stage is gone): FAULT"
                    );
                }
            }
            self.publish(&d, Stamps::default())?;
        } else if self.policy.silent() {
            let d = Decision {
                t_ns: monotonic_ns(),
                source: DecisionSource::Deadline,
                ..*self.policy.last_decision()
            };
            self.publish(&d, Stamps::default())?;
        }
        Ok(())
    }

    /// Log the transitions and the annunciator's events, take the pause requests, keep the
    /// sound and `clearance/alarm_audio` current, draw the status line.
    fn after(&mut self, pause_in: &PolledInput<ipc::Service, AlarmPause>) -> Result<()> {
        for t in self.policy.take_transitions() {
            self.summary.transitions += 1;
            tracing::info!(seq = t.seq, from = %t.from, to = %t.to, priority = %t.priority, reasons = ?t.reasons, pair = %t.pair, arms_invalid = %t.arms_invalid, "alert transition");
            if let Some(log) = &mut self.event_log {
                if let Err(e) = log.write(&t) {
                    if !self.log_failed {
                        tracing::error!("{e}: transitions are no longer logged");
                        self.log_failed = true;
                    }
                }
            }
        }
        let now = monotonic_ns();
        // The clock alone ends a pause and escalates a WARNING: on every wake-up and tick.
        if self.armed {
            self.annunciator
                .update(self.policy.last_decision().condition(), now);
        }
        let mut requests = Vec::new();
        pause_in.receive_pending(|p| requests.push(*p))?;
        for p in &requests {
            self.pause(p, now);
        }
        self.log_events(None);
        self.sound();
        self.publish_audio(now)?;
        self.status.set_paused_until(
            self.annunciator
                .paused_for(now)
                .map(|left| now.saturating_add(left)),
        );
        self.status.tick(
            now,
            self.policy.last_decision(),
            self.policy.last_neural(),
            self.policy.counters(),
        )?;
        Ok(())
    }
}

/// Run until `shutdown` is requested: the alert is a sink of the runtime
/// ([`clearance_runtime::run_sink`]) driving the policy.
pub fn run(node: &Node<ipc::Service>, config: AlertConfig, shutdown: &Shutdown) -> Result<Summary> {
    // While Clearance is silent the staleness limit is checked every fifth of it.
    let clearance_in =
        SinkInput::<ipc::Service, Clearance>::with_deadline(node, config.staleness_check())?;
    let neural_in = if config.use_neural {
        Some(SinkInput::<ipc::Service, NeuralClearance>::polled(node)?)
    } else {
        None
    };
    let health_in = SinkInput::<ipc::Service, Health>::woken(node)?;
    // An operator control, from the view or `--pause`: polled, never a wake-up of its own, and
    // no sample input (its seqs are each requester's own).
    let pause_in = PolledInput::<ipc::Service, AlarmPause>::open(node, services::ALARM_PAUSE)?;
    let stdout = std::io::stdout();
    let is_tty = stdout.is_terminal();
    let sink = clearance_alert::sound::open(config.sound, &config.sound_dir);
    let started_ns = monotonic_ns();
    let mut f = Fusion {
        policy: Policy::new(config.clone(), started_ns),
        out: Output::<ipc::Service, Alert>::open(node, services::ALERT)?,
        health_reader: convert::HealthReader::new(Stage::Alert.name()),
        last_stamps: Stamps::default(),
        silence: sink.silence(),
        event_log: match &config.event_log {
            Some(path) => Some(EventLog::create(path)?),
            None => None,
        },
        log_failed: false,
        status: StatusLine::new(stdout, config.status, is_tty, config.status_interval_ms)
            .with_width(is_tty.then(terminal_columns).flatten())
            .with_sound(sink.silence()),
        sink,
        summary: Summary::default(),
        annunciator: Annunciator::new(AnnunciatorConfig::from_alert(&config)),
        armed: false,
        started_ns,
        startup_grace_ns: (config.startup_grace_s * 1e9) as u64,
        sounding: AlarmSignal::SILENT,
        audio_out: Output::<ipc::Service, AlarmAudio>::open(node, services::ALARM_AUDIO)?,
        audio: AlarmAudio::EMPTY,
        audio_published_ns: 0,
    };
    tracing::info!(
        warn_axis_m = config.warn_axis_m,
        clear_axis_m = config.clear_axis_m,
        warn_surface_m = ?config.warn_surface_m,
        use_neural = config.use_neural,
        staleness_limit_ms = config.staleness_limit_ms,
        event_log = ?config.event_log,
        sound = %f.sink.describe(),
        audio_pause_s = config.audio_pause_s,
        audio_pause_max_s = config.audio_pause_max_s,
        escalate_after_s = config.escalate_after_s,
        startup_grace_s = config.startup_grace_s,
        "alert stage running"
    );

    // Consumers learn the start-up state (FAULT until data flows) at once.
    let start = *f.policy.last_decision();
    f.publish(&start, Stamps::default())?;

    // Neural estimates published before a sample are taken first, without a system call.
    let take_neural = |f: &mut Fusion| -> Result<()> {
        if let Some(n) = &neural_in {
            n.try_receive_pending(|s| f.neural(s))?;
        }
        Ok(())
    };
    let inputs = Inputs::new().with(&clearance_in).with(&health_in);
    let tick = Duration::from_millis(config.tick_ms);
    let result = run_sink("alert", inputs, tick, shutdown, |wake| -> Result<()> {
        let event = clearance_in.woken_by_event();
        let missed = clearance_in.missed();
        // Clearance is drained on its re-arm check and on the tick too (the runtime's `due`):
        // iceoryx2 can lose a listener's wake-up for good (shared/runtime/tests/lost_wakeup.rs),
        // and a drain takes what waits and re-arms the listener.
        if clearance_in.due() {
            clearance_in.try_drain(|c| {
                take_neural(&mut f)?;
                f.analytical(c)
            })?;
        }
        if !event {
            take_neural(&mut f)?;
            if missed {
                f.tick(clearance_in.publishers() > 0)?;
            }
        }
        // Health likewise on the tick (a lost wake-up there would look like silent Health).
        if health_in.due() {
            health_in.try_drain(|h| f.health(h))?;
        }
        if wake.tick {
            f.tick(clearance_in.publishers() > 0)?;
        }
        f.after(&pause_in)
    });
    let _ = f.status.finish();
    f.summary.policy = *f.policy.counters();
    f.summary.taken_on_deadline = clearance_in.stats().taken_on_rearm;
    tracing::info!(summary = ?f.summary, "alert stage stopped");
    result.context("alert stage")?;
    Ok(f.summary)
}

/// The width of the terminal on stdout, if it is one.
fn terminal_columns() -> Option<usize> {
    // SAFETY: TIOCGWINSZ only writes the winsize struct passed to it.
    unsafe {
        let mut ws: libc::winsize = std::mem::zeroed();
        (libc::ioctl(libc::STDOUT_FILENO, libc::TIOCGWINSZ, &mut ws) == 0 && ws.ws_col > 0)
            .then_some(ws.ws_col as usize)
    }
}
