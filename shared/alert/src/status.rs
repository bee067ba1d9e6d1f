//! The compact live status line: both estimates, the state, the sample rate and the latency.
//! On a terminal it is redrawn in place (`\r`); elsewhere (logs, pipes) it is a plain line per
//! interval.

use crate::config::StatusMode;
use crate::policy::{Counters, Decision, Prediction};
use std::io::Write;

/// The line for one interval.
#[derive(Clone, Debug, PartialEq)]
pub struct StatusSnapshot {
    pub decision: Decision,
    /// The latest fused neural estimate and its age now (ms), whether or not the current
    /// decision fused one (a provisional decision has none yet).
    pub neural: Option<(f64, f64)>,
    /// Analytical samples per second over the interval.
    pub rate_hz: f64,
    /// Acquisition-to-alert latency over the interval: the latest and the largest (µs).
    pub latency_us: Option<f64>,
    pub max_latency_us: Option<f64>,
    /// WARNING and FAULT entries, budget misses and neural misses so far.
    pub counters: Counters,
    /// Detail for the reasons (e.g. which stage is down), from the live stage.
    pub detail: Option<String>,
}

fn metres(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:5.3}"),
        _ => "  -- ".into(),
    }
}

fn micros(v: Option<f64>) -> String {
    match v {
        Some(v) => format!("{v:.0}"),
        None => "--".into(),
    }
}

fn neural(n: Option<(f64, f64)>) -> String {
    match n {
        Some((d, age_ms)) if d.is_finite() => format!("{d:5.3} ({age_ms:.0} ms ago)"),
        _ => "  --  (none yet)".into(),
    }
}

/// The prediction: the axis rate, the distance predicted at the horizon and the time to the
/// threshold at the current rate (`--` when not closing); all `--` without a prediction.
fn prediction(p: Option<Prediction>) -> String {
    match p {
        Some(p) => {
            let ttt = if p.time_to_threshold_s.is_finite() {
                format!("{:4.2} s", p.time_to_threshold_s.min(99.99))
            } else {
                "  -- ".into()
            };
            format!(
                "rate {:+5.2} m/s pred {} m ttt {ttt}",
                p.axis_rate_m_s,
                metres(Some(p.predicted_axis_m))
            )
        }
        None => "rate   --  m/s pred   --  m ttt   -- ".into(),
    }
}

/// One line, no newline: the state and what it means in words first, then the figures:
/// `WARNING  arms too close | axis 0.183 surf 0.033 nn 0.190 (1 ms ago) m | rate -0.52 m/s pred 0.100 m ttt 0.00 s | 1000 Hz lat 42/120 µs | W 3 F 1 late 0 | nn miss 0 late 0`
pub fn format_status(s: &StatusSnapshot) -> String {
    let d = &s.decision;
    let mut words = d.reasons.words();
    if let Some(detail) = &s.detail {
        words = format!("{words} ({detail})");
    }
    format!(
        "{:<7}  {} | axis {} surf {} nn {} m | {} | {:4.0} Hz lat {}/{} µs | W {} F {} late {} | nn miss {} late {}",
        d.state.name(),
        words,
        metres(Some(d.axis_m)),
        metres(Some(d.surface_m)),
        neural(s.neural),
        prediction(d.prediction),
        s.rate_hz,
        micros(s.latency_us),
        micros(s.max_latency_us),
        s.counters.warnings,
        s.counters.faults,
        s.counters.budget_misses,
        s.counters.neural_missing,
        s.counters.neural_late,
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
    /// Terminal columns: a redrawn line longer than the terminal would wrap and never be
    /// redrawn in place, so it is cut to fit.
    width: Option<usize>,
    detail: Option<String>,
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
            width: None,
            detail: None,
        }
    }

    /// The terminal's width in columns (redrawn lines are cut to it).
    pub fn with_width(mut self, columns: Option<usize>) -> Self {
        self.width = columns.filter(|&c| c > 20);
        self
    }

    /// Words shown after the reasons until changed (None: nothing).
    pub fn set_detail(&mut self, detail: Option<String>) {
        self.detail = detail;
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
    /// `neural`: the latest fused neural estimate and the acquisition time of its sample.
    pub fn tick(
        &mut self,
        now_ns: u64,
        decision: &Decision,
        neural: Option<(f64, u64)>,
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
        let mut line = format_status(&StatusSnapshot {
            decision: *decision,
            neural: neural.map(|(d, t)| (d, now_ns.saturating_sub(t) as f64 / 1e6)),
            detail: self.detail.clone(),
            rate_hz: self.samples as f64 * 1e9 / elapsed as f64,
            latency_us: self.latest_latency_ns.map(us),
            max_latency_us: self.max_latency_ns.map(us),
            counters: *counters,
        });
        if let (true, Some(w)) = (self.redraw, self.width) {
            if line.chars().count() >= w {
                line = line.chars().take(w - 1).collect();
            }
        }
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
            mesh_m: None,
            link_r1: 4,
            link_r2: 5,
            source: DecisionSource::Analytical,
            provisional: false,
            prediction: None,
            neural_predicted_m: None,
        }
    }

    #[test]
    fn line_shows_both_estimates_state_rate_and_latency() {
        let line = format_status(&StatusSnapshot {
            decision: decision(AlertState::Warning, Some(0.19)),
            neural: Some((0.19, 1.2)),
            rate_hz: 999.6,
            latency_us: Some(42.4),
            max_latency_us: Some(120.0),
            counters: Counters {
                warnings: 3,
                faults: 1,
                neural_missing: 7,
                budget_misses: 2,
                ..Counters::default()
            },
            detail: None,
        });
        assert_eq!(
            line,
            "WARNING  arms too close | axis 0.183 surf 0.033 nn 0.190 (1 ms ago) m | rate   --  m/s pred   --  m ttt   --  | 1000 Hz lat 42/120 µs | W 3 F 1 late 2 | nn miss 7 late 0"
        );
        let mut approaching = decision(AlertState::Warning, None);
        approaching.reasons = Reasons::PREDICTED_BELOW;
        approaching.axis_m = 0.3;
        approaching.prediction = Some(Prediction {
            axis_rate_m_s: -0.8,
            predicted_axis_m: 0.172,
            predicted_surface_m: 0.05,
            time_to_threshold_s: 0.126,
        });
        let line = format_status(&StatusSnapshot {
            decision: approaching,
            neural: None,
            rate_hz: 1000.0,
            latency_us: None,
            max_latency_us: None,
            counters: Counters::default(),
            detail: None,
        });
        assert!(
            line.starts_with("WARNING  approaching fast | axis 0.300")
                && line.contains("| rate -0.80 m/s pred 0.172 m ttt 0.13 s |"),
            "{line}"
        );
        approaching.prediction = approaching.prediction.map(|p| Prediction {
            axis_rate_m_s: 0.1,
            time_to_threshold_s: f64::INFINITY,
            ..p
        });
        let line = format_status(&StatusSnapshot {
            decision: approaching,
            neural: None,
            rate_hz: 1000.0,
            latency_us: None,
            max_latency_us: None,
            counters: Counters::default(),
            detail: None,
        });
        assert!(
            line.contains("rate +0.10 m/s pred 0.172 m ttt   --  |"),
            "{line}"
        );
        let mut fault = decision(AlertState::Fault, None);
        fault.reasons = Reasons::STAGE_DOWN;
        let no_nn = format_status(&StatusSnapshot {
            decision: fault,
            neural: None,
            rate_hz: 0.0,
            latency_us: None,
            max_latency_us: None,
            counters: Counters::default(),
            detail: Some("infer".into()),
        });
        assert!(
            no_nn.starts_with("FAULT    a stage is down (infer) | axis 0.183")
                && no_nn.contains("nn   --  (none yet) m"),
            "{no_nn}"
        );
    }

    #[test]
    fn plain_lines_per_interval_and_redraw_on_a_tty() {
        let d = decision(AlertState::Safe, None);
        let mut plain = StatusLine::new(Vec::new(), StatusMode::Auto, false, 100);
        assert_eq!(
            plain.tick(0, &d, None, &Counters::default()).unwrap(),
            None,
            "first call starts the interval"
        );
        for _ in 0..50 {
            plain.record(Some(30_000));
        }
        assert_eq!(
            plain
                .tick(50_000_000, &d, None, &Counters::default())
                .unwrap(),
            None,
            "too early"
        );
        let line = plain
            .tick(100_000_000, &d, None, &Counters::default())
            .unwrap()
            .unwrap();
        assert!(
            line.contains(" 500 Hz") && line.contains("lat 30/30 µs"),
            "{line}"
        );
        plain
            .tick(200_000_000, &d, None, &Counters::default())
            .unwrap()
            .unwrap();
        let text = String::from_utf8(plain.into_inner()).unwrap();
        assert_eq!(text.lines().count(), 2);
        assert!(!text.contains('\r'));

        let mut tty = StatusLine::new(Vec::new(), StatusMode::Auto, true, 100);
        tty.tick(0, &d, None, &Counters::default()).unwrap();
        tty.tick(100_000_000, &d, None, &Counters::default())
            .unwrap();
        tty.tick(200_000_000, &d, None, &Counters::default())
            .unwrap();
        tty.finish().unwrap();
        let text = String::from_utf8(tty.into_inner()).unwrap();
        assert_eq!(text.matches('\r').count(), 2);
        assert_eq!(text.matches('\n').count(), 1);

        let mut narrow =
            StatusLine::new(Vec::new(), StatusMode::Auto, true, 100).with_width(Some(40));
        narrow.tick(0, &d, None, &Counters::default()).unwrap();
        let line = narrow
            .tick(100_000_000, &d, None, &Counters::default())
            .unwrap()
            .unwrap();
        assert_eq!(line.chars().count(), 39, "cut to the terminal: {line}");

        let mut off = StatusLine::new(Vec::new(), StatusMode::Off, true, 100);
        off.tick(0, &d, None, &Counters::default()).unwrap();
        assert_eq!(
            off.tick(1_000_000_000, &d, None, &Counters::default())
                .unwrap(),
            None
        );
    }
}
