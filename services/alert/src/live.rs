//! The live alert stage: Clearance, NeuralClearance and Health in (a WaitSet with a deadline on
//! the analytical input and an interval tick), Alert out, and the event log, the sound sink and
//! the status line driven from the policy's decisions and transitions.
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
use clearance_alert::{AlertConfig, Counters, Decision, DecisionSource, EventLog, Policy};
use clearance_messages::{
    monotonic_ns, services, Alert, Clearance, Health, NeuralClearance, Stage, Stamps,
};
use clearance_runtime::{run_sink, Inputs, Output, Shutdown, SinkInput};
use iceoryx2::prelude::*;
use std::io::{IsTerminal, Stdout};
use std::time::Duration;

/// Counts of one run, logged at the end.
#[derive(Debug, Default, Clone, Copy)]
pub struct Summary {
    pub alerts_published: u64,
    pub transitions: u64,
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
}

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
        Ok(())
    }

    fn analytical(&mut self, c: &Clearance) -> Result<()> {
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

    /// Log and sound the transitions, draw the status line.
    fn after(&mut self) -> Result<()> {
        for t in self.policy.take_transitions() {
            self.summary.transitions += 1;
            tracing::info!(seq = t.seq, from = %t.from, to = %t.to, reasons = ?t.reasons, "alert transition");
            self.sink.play(clearance_alert::AlarmSignal::of(
                self.policy.last_decision().priority(),
            ));
            if let Some(log) = &mut self.event_log {
                if let Err(e) = log.write(&t) {
                    if !self.log_failed {
                        tracing::error!("{e}: transitions are no longer logged");
                        self.log_failed = true;
                    }
                }
            }
        }
        self.status.tick(
            monotonic_ns(),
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
    let stdout = std::io::stdout();
    let is_tty = stdout.is_terminal();
    let sink = clearance_alert::sound::open(config.sound, &config.sound_dir);
    let mut f = Fusion {
        policy: Policy::new(config.clone(), monotonic_ns()),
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
    };
    tracing::info!(
        warn_axis_m = config.warn_axis_m,
        clear_axis_m = config.clear_axis_m,
        warn_surface_m = ?config.warn_surface_m,
        use_neural = config.use_neural,
        staleness_limit_ms = config.staleness_limit_ms,
        event_log = ?config.event_log,
        sound = %f.sink.describe(),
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
        f.after()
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
