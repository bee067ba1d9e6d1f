//! The compact live status line: both estimates, the state, the sample rate and the latency.
//! On a terminal it is redrawn in place (`\r`); elsewhere (logs, pipes) it is a plain line per
//! interval.

use crate::config::StatusMode;
use crate::policy::{Counters, Decision};
use std::io::Write;

/// The line for one interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatusSnapshot {
    pub decision: Decision,
    /// Analytical samples per second over the interval.
    pub rate_hz: f64,
    /// Acquisition-to-alert latency over the interval: the latest and the largest (µs).
    pub latency_us: Option<f64>,
    pub max_latency_us: Option<f64>,
    /// WARNING and FAULT entries and neural misses so far.
    pub counters: Counters,
}

fn metres(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:6.3} m"),
        _ => "    -- m".into(),
    }
}

fn micros(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{v:5.0}"),
        None => "   --".into(),
    }
}

/// One line, fixed width, no newline:
/// `WARNING axis  0.183 m surf  0.033 m nn  0.190 m | 1000 Hz | lat    42/  120 µs | seq 12345 | W 3 F 1 | nn miss 0 late 0 | axis_below`
pub fn format_status(s: &StatusSnapshot) -> String {
    let d = &s.decision;
    format!(
        "{:<7} axis {} surf {} nn {} | {:4.0} Hz | lat {}/{} µs | seq {} | W {} F {} | nn miss {} late {} | {}",
        d.state.name(),
        metres(Some(d.axis_m)),
        metres(Some(d.surface_m)),
        metres(d.neural_m),
        s.rate_hz,
        micros(s.latency_us),
        micros(s.max_latency_us),
        d.seq,
        s.counters.warnings,
        s.counters.faults,
        s.counters.neural_missing,
        s.counters.neural_late,
        d.reasons.describe(),
    )
}

/// Draws the status line at most once per interval.
pub struct StatusLine<W: Write> {
    out: W,
    redraw: bool,
    enabled: bool,
    interval_ns: u64,
    last_draw_ns: Option<u64>,
    samples: u64,
    latest_latency_ns: Option<u64>,
    max_latency_ns: Option<u64>,
    last_len: usize,
}

impl<W: Write> StatusLine<W> {
    /// `is_tty`: whether `out` is a terminal (redrawn in place in `Auto` mode).
    pub fn new(out: W, mode: StatusMode, is_tty: bool, interval_ms: u64) -> Self {
        StatusLine {
            out,
            redraw: mode == StatusMode::Auto && is_tty,
            enabled: mode != StatusMode::Off,
            interval_ns: interval_ms.max(1) * 1_000_000,
            last_draw_ns: None,
            samples: 0,
            latest_latency_ns: None,
            max_latency_ns: None,
            last_len: 0,
        }
    }

    /// Count an analytical sample and its acquisition-to-alert latency.
    pub fn record(&mut self, latency_ns: Option<u64>) {
        self.samples += 1;
        if let Some(l) = latency_ns {
            self.latest_latency_ns = Some(l);
            self.max_latency_ns = Some(self.max_latency_ns.map_or(l, |m| m.max(l)));
        }
    }

    /// Draw if an interval has passed since the last line. Returns the line drawn.
    pub fn tick(
        &mut self,
        now_ns: u64,
        decision: &Decision,
        counters: &Counters,
    ) -> std::io::Result<Option<String>> {
        let Some(last) = self.last_draw_ns else {
            self.last_draw_ns = Some(now_ns);
            return Ok(None);
        };
        let elapsed = now_ns.saturating_sub(last);
        if !self.enabled || elapsed < self.interval_ns {
            return Ok(None);
        }
        let us = |ns: u64| ns as f64 / 1_000.0;
        let line = format_status(&StatusSnapshot {
            decision: *decision,
            rate_hz: self.samples as f64 * 1e9 / elapsed as f64,
            latency_us: self.latest_latency_ns.map(us),
            max_latency_us: self.max_latency_ns.map(us),
            counters: *counters,
        });
        if self.redraw {
            // Pad over a longer previous line.
            let pad = self.last_len.saturating_sub(line.chars().count());
            write!(self.out, "\r{line}{:pad$}", "")?;
        } else {
            writeln!(self.out, "{line}")?;
        }
        self.out.flush()?;
        self.last_len = line.chars().count();
        self.last_draw_ns = Some(now_ns);
        self.samples = 0;
        self.latest_latency_ns = None;
        self.max_latency_ns = None;
        Ok(Some(line))
    }

    /// End the redrawn line so that later output starts on a fresh line.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if self.redraw && self.last_len > 0 {
            writeln!(self.out)?;
            self.out.flush()?;
        }
        Ok(())
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::DecisionSource;
    use crate::reasons::{AlertState, Reasons};

    fn decision(state: AlertState, neural: Option<f64>) -> Decision {
        Decision {
            seq: 12345,
            t_acquired_ns: 1,
            t_ns: 2,
            state,
            reasons: Reasons::AXIS_BELOW,
            active: Reasons::AXIS_BELOW,
            axis_m: 0.1834,
            surface_m: 0.0334,
            neural_m: neural,
            link_r1: 4,
            link_r2: 5,
            source: DecisionSource::Analytical,
            provisional: false,
        }
    }

    #[test]
    fn line_shows_both_estimates_state_rate_and_latency() {
        let line = format_status(&StatusSnapshot {
            decision: decision(AlertState::Warning, Some(0.19)),
            rate_hz: 999.6,
            latency_us: Some(42.4),
            max_latency_us: Some(120.0),
            counters: Counters {
                warnings: 3,
                faults: 1,
                neural_missing: 7,
                ..Counters::default()
            },
        });
        assert_eq!(
            line,
            "WARNING axis  0.183 m surf  0.033 m nn  0.190 m | 1000 Hz | lat    42/  120 µs | seq 12345 | W 3 F 1 | nn miss 7 late 0 | axis_below"
        );
        let no_nn = format_status(&StatusSnapshot {
            decision: decision(AlertState::Fault, None),
            rate_hz: 0.0,
            latency_us: None,
            max_latency_us: None,
            counters: Counters::default(),
        });
        assert!(
            no_nn.starts_with("FAULT   axis  0.183 m") && no_nn.contains("nn     -- m"),
            "{no_nn}"
        );
    }

    #[test]
    fn plain_lines_per_interval_and_redraw_on_a_tty() {
        let d = decision(AlertState::Safe, None);
        let mut plain = StatusLine::new(Vec::new(), StatusMode::Auto, false, 100);
        assert_eq!(
            plain.tick(0, &d, &Counters::default()).unwrap(),
            None,
            "first call starts the interval"
        );
        for _ in 0..50 {
            plain.record(Some(30_000));
        }
        assert_eq!(
            plain.tick(50_000_000, &d, &Counters::default()).unwrap(),
            None,
            "too early"
        );
        let line = plain
            .tick(100_000_000, &d, &Counters::default())
            .unwrap()
            .unwrap();
        assert!(
            line.contains(" 500 Hz") && line.contains("lat    30/   30 µs"),
            "{line}"
        );
        plain
            .tick(200_000_000, &d, &Counters::default())
            .unwrap()
            .unwrap();
        let text = String::from_utf8(plain.into_inner()).unwrap();
        assert_eq!(text.lines().count(), 2);
        assert!(!text.contains('\r'));

        let mut tty = StatusLine::new(Vec::new(), StatusMode::Auto, true, 100);
        tty.tick(0, &d, &Counters::default()).unwrap();
        tty.tick(100_000_000, &d, &Counters::default()).unwrap();
        tty.tick(200_000_000, &d, &Counters::default()).unwrap();
        tty.finish().unwrap();
        let text = String::from_utf8(tty.into_inner()).unwrap();
        assert_eq!(text.matches('\r').count(), 2);
        assert_eq!(text.matches('\n').count(), 1);

        let mut off = StatusLine::new(Vec::new(), StatusMode::Off, true, 100);
        off.tick(0, &d, &Counters::default()).unwrap();
        assert_eq!(
            off.tick(1_000_000_000, &d, &Counters::default()).unwrap(),
            None
        );
    }
}
