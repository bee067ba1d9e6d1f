//! The compact live status line: both estimates, the state, the sample rate and the latency.
//! On a terminal it is redrawn in place (`\r`); elsewhere (logs, pipes) it is a plain line per
//! interval.

use crate::config::StatusMode;
use crate::policy::{Counters, Decision, Prediction};
use crate::reasons::{AlertState, Reasons};
use crate::sound::Silence;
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
    /// The audio pause's time left (ns), while the sound is paused.
    pub paused_for_ns: Option<u64>,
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

const CLEARING: &str = "clearing: above the warning level, not yet at the clearing level";

/// The state's reasons in words. A held state says what holds it (the hold time, in ms at the
/// interval's sample rate) instead of the reasons that raised it and no longer hold.
/// A WARNING kept only by the hysteresis (every warning reason back above its warning level,
/// not yet at its clearing level) says so too.
fn reasons_in_words(d: &Decision, rate_hz: f64) -> String {
    if d.state <= d.active.state() || d.hold_left == 0 {
        let warning = d.active & Reasons::WARNING_MASK;
        let only_clearing = !warning.is_empty()
            && d.clearing.contains(warning)
            && !d.active.intersects(Reasons::FAULT_MASK);
        if d.state == AlertState::Warning && only_clearing {
            let rest = d.active & Reasons::NOTICE_MASK;
            return if rest.is_empty() {
                CLEARING.into()
            } else {
                format!("{CLEARING}; {}", rest.words())
            };
        }
        return d.reasons.words();
    }
    let hold = if rate_hz >= 1.0 {
        let ms = f64::from(d.hold_left) * 1e3 / rate_hz;
        format!("holding: clear for {ms:.0} ms more")
    } else {
        format!("holding: clear for {} samples more", d.hold_left)
    };
    if d.active.is_empty() {
        hold
    } else {
        // What is still active (a notice, or a warning under a held FAULT) is said after it.
        format!("{hold}; {}", d.active.words())
    }
}

/// The audio pause's countdown, `AUDIO PAUSED 1:58` (whole seconds, rounded up: it never
/// shows 0:00 while still paused).
pub fn pause_countdown(left_ns: u64) -> String {
    let s = left_ns.div_ceil(1_000_000_000);
    format!("AUDIO PAUSED {}:{:02}", s / 60, s % 60)
}

/// The line's groups, separated by " | "; the distances share one unit (" m").
#[derive(Clone, Copy, PartialEq, Eq)]
enum Group {
    State,
    Pause,
    Priority,
    Distances,
    Prediction,
    Rate,
    Counts,
    Neural,
}

/// One field of the line: what it says and how much it matters (0 = most). Fields are dropped
/// whole, least important first, until the line fits the terminal.
struct Field {
    group: Group,
    priority: u8,
    text: String,
}

/// The fields in the order of the line. Priorities: the audio pause's countdown (while paused)
/// and the state (with the alarm priority's marks, `!!!` high, `!!` medium, so that colour is
/// never the only carrier) with its reason, then the axis distance, the priority in words, the surface, the neural
/// estimate, the prediction, then the rest.
fn fields(s: &StatusSnapshot) -> Vec<Field> {
    let d = &s.decision;
    let mut words = reasons_in_words(d, s.rate_hz);
    if let Some(detail) = &s.detail {
        words = format!("{words} ({detail})");
    }
    let c = &s.counters;
    let field = |group, priority, text| Field {
        group,
        priority,
        text,
    };
    let priority = d.priority();
    let state = match priority.marks() {
        "" => format!("{:<7}  {words}", d.state.name()),
        marks => format!("{marks} {:<7}  {words}", d.state.name()),
    };
    // The pause first, always kept: the operator must never miss that the sound is off.
    let mut fields = Vec::new();
    if let Some(left) = s.paused_for_ns {
        fields.push(field(Group::Pause, 0, pause_countdown(left)));
    }
    fields.push(field(Group::State, 0, state));
    if priority != crate::AlarmPriority::None {
        fields.push(field(Group::Priority, 6, priority.words().to_owned()));
    }
    fields.extend([
        field(
            Group::Distances,
            2,
            format!("axis {}", metres(Some(d.axis_m))),
        ),
        field(
            Group::Distances,
            3,
            format!("surf {}", metres(Some(d.surface_m))),
        ),
        field(Group::Distances, 4, format!("nn {}", neural(s.neural))),
        field(Group::Prediction, 5, prediction(d.prediction)),
        field(
            Group::Rate,
            7,
            format!(
                "{:4.0} Hz lat {}/{} µs",
                s.rate_hz,
                micros(s.latency_us),
                micros(s.max_latency_us)
            ),
        ),
        field(
            Group::Counts,
            8,
            format!("W {} F {} late {}", c.warnings, c.faults, c.budget_misses),
        ),
        field(
            Group::Neural,
            9,
            format!("nn miss {} late {}", c.neural_missing, c.neural_late),
        ),
    ]);
    fields
}

fn render(fields: &[&Field]) -> String {
    let mut out = String::new();
    let mut previous: Option<Group> = None;
    for f in fields {
        match previous {
            None => {}
            Some(g) if g == f.group => out.push(' '),
            Some(g) => {
                if g == Group::Distances {
                    out.push_str(" m");
                }
                out.push_str(" | ");
            }
        }
        out.push_str(&f.text);
        previous = Some(f.group);
    }
    if previous == Some(Group::Distances) {
        out.push_str(" m");
    }
    out
}

/// One line, no newline: the state and what it means in words first (after the audio pause's
/// countdown, while paused), then the figures:
/// `!! WARNING  arms too close | medium priority | axis 0.183 surf 0.033 nn 0.190 (1 ms ago) m | rate -0.52 m/s pred 0.100 m ttt 0.00 s | 1000 Hz lat 42/120 µs | W 3 F 1 late 0 | nn miss 0 late 0`
pub fn format_status(s: &StatusSnapshot) -> String {
    render(&fields(s).iter().collect::<Vec<_>>())
}

/// The line within `columns` (at most `columns - 1` characters, so that the terminal never
/// wraps it). Fields are taken by priority, each whole where it still fits, so that no number is
/// ever cut and a field never gives way to a less important one; only the reasons' words, when
/// they alone are too long, are cut (ending in "…").
pub fn fit_status(s: &StatusSnapshot, columns: usize) -> String {
    let max = columns.saturating_sub(1);
    let all = fields(s);
    let mut by_priority: Vec<usize> = (0..all.len()).collect();
    by_priority.sort_by_key(|&i| all[i].priority);
    let mut keep = vec![false; all.len()];
    let kept = |keep: &[bool]| -> Vec<&Field> {
        all.iter()
            .zip(keep)
            .filter(|(_, &k)| k)
            .map(|(f, _)| f)
            .collect()
    };
    for &i in &by_priority {
        keep[i] = true;
        // The pause, the state and its words always stay (cut below if they alone are too
        // long).
        if all[i].priority > 0 && render(&kept(&keep)).chars().count() > max {
            keep[i] = false;
        }
    }
    let mut line = render(&kept(&keep));
    if line.chars().count() > max {
        line = line.chars().take(max.saturating_sub(1)).collect();
        line.push('…');
    }
    line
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
    /// redrawn in place, so it is fitted to them ([`fit_status`]).
    width: Option<usize>,
    detail: Option<String>,
    /// The latest state given to `tick` that no line shows yet: drawn by `finish`, so that the
    /// last line on the screen counts what the run's summary counts.
    undrawn: Option<Latest>,
    /// The sound sink's silence: said once, on a line of its own, when it falls silent.
    sound: Option<Silence>,
    sound_said: bool,
    /// The audio pause's end (the stage's clock, ns), while paused.
    paused_until_ns: Option<u64>,
}

/// What `tick` was last given.
#[derive(Clone, Copy)]
struct Latest {
    now_ns: u64,
    decision: Decision,
    neural: Option<(f64, u64)>,
    counters: Counters,
}

/// The notice of a silent sound sink, for the operator's screen.
pub fn no_sound_notice(why: &str) -> String {
    format!("NO AUDIBLE WARNING: {why}. The alarms are shown here and on the operator page only.")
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
            undrawn: None,
            sound: None,
            sound_said: false,
            paused_until_ns: None,
        }
    }

    /// Say on the screen (once, on a line of its own) when this sink has no audible warning.
    pub fn with_sound(mut self, silence: Silence) -> Self {
        self.sound = Some(silence);
        self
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

    /// The audio pause ends at `until_ns` (None: not paused); the line counts it down.
    pub fn set_paused_until(&mut self, until_ns: Option<u64>) {
        self.paused_until_ns = until_ns;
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
        if !self.enabled {
            return Ok(None);
        }
        self.say_silence()?;
        let Some(last) = self.last_draw_ns else {
            self.last_draw_ns = Some(now_ns);
            return Ok(None);
        };
        let latest = Latest {
            now_ns,
            decision: *decision,
            neural,
            counters: *counters,
        };
        if now_ns.saturating_sub(last) < self.interval_ns {
            self.undrawn = Some(latest);
            return Ok(None);
        }
        self.draw(&latest).map(Some)
    }

    /// The sink's silence, once, on a line of its own above the status line.
    fn say_silence(&mut self) -> std::io::Result<()> {
        if self.sound_said {
            return Ok(());
        }
        let Some(why) = self.sound.as_ref().and_then(Silence::why) else {
            return Ok(());
        };
        self.sound_said = true;
        let notice = no_sound_notice(&why);
        if self.redraw {
            let pad = self.last_len.saturating_sub(notice.chars().count());
            writeln!(self.out, "\r{notice}{:pad$}", "")?;
            // The status line starts afresh on the next line.
            self.last_len = 0;
        } else {
            writeln!(self.out, "{notice}")?;
        }
        self.out.flush()
    }

    fn draw(&mut self, l: &Latest) -> std::io::Result<String> {
        let elapsed = l
            .now_ns
            .saturating_sub(self.last_draw_ns.unwrap_or(0))
            .max(1);
        let us = |ns: u64| ns as f64 / 1_000.0;
        let snapshot = StatusSnapshot {
            decision: l.decision,
            neural: l
                .neural
                .map(|(d, t)| (d, l.now_ns.saturating_sub(t) as f64 / 1e6)),
            detail: self.detail.clone(),
            rate_hz: self.samples as f64 * 1e9 / elapsed as f64,
            latency_us: self.latest_latency_ns.map(us),
            max_latency_us: self.max_latency_ns.map(us),
            counters: l.counters,
            paused_for_ns: self
                .paused_until_ns
                .map(|until| until.saturating_sub(l.now_ns)),
        };
        let line = match (self.redraw, self.width) {
            (true, Some(w)) => fit_status(&snapshot, w),
            _ => format_status(&snapshot),
        };
        if self.redraw {
            // Pad over a longer previous line.
            let pad = self.last_len.saturating_sub(line.chars().count());
            write!(self.out, "\r{line}{:pad$}", "")?;
        } else {
            writeln!(self.out, "{line}")?;
        }
        self.out.flush()?;
        self.last_len = line.chars().count();
        self.last_draw_ns = Some(l.now_ns);
        self.undrawn = None;
        self.samples = 0;
        self.latest_latency_ns = None;
        self.max_latency_ns = None;
        Ok(line)
    }

    /// Draw the latest state if no line shows it yet, and end the redrawn line so that later
    /// output starts on a fresh line.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if let Some(latest) = self.undrawn.take() {
            self.draw(&latest)?;
        }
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
            arms: [1, 2],
            bad_arms: 0,
            source: DecisionSource::Analytical,
            provisional: false,
            prediction: None,
            neural_predicted_m: None,
            hold_left: 0,
            clearing: Reasons::NONE,
        }
    }

    /// The line of the issue that asked for the fitting: a WARNING with both estimates, a
    /// prediction and large counts (214 characters whole).
    fn busy() -> StatusSnapshot {
        let mut d = decision(AlertState::Warning, Some(0.165));
        d.reasons = Reasons::AXIS_BELOW | Reasons::NEURAL_BELOW | Reasons::PREDICTED_BELOW;
        d.active = d.reasons;
        d.axis_m = 0.165;
        d.surface_m = 0.057;
        d.prediction = Some(Prediction {
            axis_rate_m_s: -0.52,
            predicted_axis_m: 0.082,
            predicted_surface_m: 0.0,
            time_to_threshold_s: 0.0,
        });
        StatusSnapshot {
            decision: d,
            neural: Some((0.165, 1.0)),
            rate_hz: 840.0,
            latency_us: Some(60.0),
            max_latency_us: Some(2385.0),
            counters: Counters {
                warnings: 1,
                faults: 2,
                budget_misses: 26,
                neural_missing: 184,
                neural_late: 184,
                ..Counters::default()
            },
            detail: None,
            paused_for_ns: None,
        }
    }

    #[test]
    fn the_line_fits_80_120_and_200_columns_by_priority() {
        let s = busy();
        let full = format_status(&s);
        assert_eq!(full.chars().count(), 235, "{full}");
        let fits: Vec<String> = [80, 120, 200].map(|w| fit_status(&s, w)).into();
        for (line, w) in fits.iter().zip([80, 120, 200]) {
            assert!(line.chars().count() < w, "{w}: {line}");
            assert!(
                line.starts_with(
                    "!! WARNING  arms too close, network: too close, approaching fast | "
                ),
                "{w}: {line}"
            );
            // Nothing cut: every " | " group is a whole group of the full line, or its
            // distances with some left out.
            for group in line.split(" | ") {
                let distances = group.strip_suffix(" m").filter(|g| g.starts_with("axis"));
                assert!(
                    full.contains(distances.unwrap_or(group)),
                    "{group:?} cut at {w}"
                );
            }
        }
        // 80: the marks, the state, its reasons and the axis distance; the surface would not
        // fit whole.
        assert_eq!(
            fits[0],
            "!! WARNING  arms too close, network: too close, approaching fast | axis 0.165 m"
        );
        // 120: the surface and the neural estimate too; the prediction would not fit, nor
        // would any of the rest (the priority in words among them: the marks say it).
        assert_eq!(
            fits[1],
            "!! WARNING  arms too close, network: too close, approaching fast | axis 0.165 surf 0.057 nn 0.165 (1 ms ago) m"
        );
        // 200: all but the counts.
        assert_eq!(
            fits[2],
            "!! WARNING  arms too close, network: too close, approaching fast | medium priority | axis 0.165 surf 0.057 nn 0.165 (1 ms ago) m | rate -0.52 m/s pred 0.082 m ttt 0.00 s |  840 Hz lat 60/2385 µs"
        );
        // Wide enough, the line is the whole line.
        assert_eq!(fit_status(&s, 236), full);
        // Paused: the countdown comes first and always stays; at 80 columns the reasons' words
        // give way to it (cut, visibly).
        let mut paused = busy();
        paused.paused_for_ns = Some(118_200_000_000);
        let p: Vec<String> = [80, 120].map(|w| fit_status(&paused, w)).into();
        assert_eq!(
            p[0],
            "AUDIO PAUSED 1:59 | !! WARNING  arms too close, network: too close, approachin…"
        );
        assert_eq!(
            p[1],
            "AUDIO PAUSED 1:59 | !! WARNING  arms too close, network: too close, approaching fast | axis 0.165 surf 0.057 m"
        );
        assert_eq!(pause_countdown(1), "AUDIO PAUSED 0:01");
        assert_eq!(pause_countdown(300_000_000_000), "AUDIO PAUSED 5:00");
        // Reasons too long for the terminal alone: only the words are cut, visibly.
        let mut long = busy();
        long.detail = Some("down: infer; record: NOT RECORDING (No space left on device)".into());
        let cut = fit_status(&long, 40);
        assert_eq!(cut.chars().count(), 39, "{cut}");
        assert!(
            cut.starts_with("!! WARNING  arms too close") && cut.ends_with('…'),
            "{cut}"
        );
    }

    #[test]
    fn a_held_state_says_its_hold_instead_of_the_reasons_that_no_longer_hold() {
        // Late in a WARNING: retreating at 0.263 m, the distance clear; the hold keeps it.
        let mut s = busy();
        s.rate_hz = 1000.0;
        s.decision.reasons = Reasons::AXIS_BELOW | Reasons::PREDICTED_BELOW;
        s.decision.active = Reasons::NONE;
        s.decision.hold_left = 120;
        s.decision.axis_m = 0.263;
        let line = format_status(&s);
        assert!(
            line.starts_with(
                "!! WARNING  holding: clear for 120 ms more | medium priority | axis 0.263"
            ),
            "{line}"
        );
        assert!(
            !line.contains("too close") && !line.contains("approaching"),
            "{line}"
        );
        // With a notice still active, it is said after the hold; the rate sets the ms.
        s.decision.active = Reasons::MISSED_BUDGET;
        s.rate_hz = 500.0;
        assert!(
            format_status(&s)
                .starts_with("!! WARNING  holding: clear for 240 ms more; late sample |"),
            "{}",
            format_status(&s)
        );
        s.rate_hz = 0.0;
        assert!(format_status(&s).starts_with("!! WARNING  holding: clear for 120 samples more;"));
    }

    #[test]
    fn a_warning_kept_by_the_hysteresis_says_it_is_clearing() {
        // Back above the warning level (0.213 m), below the clearing level: "too close" would
        // read wrong; the line says what keeps the WARNING.
        let mut s = busy();
        s.decision.reasons = Reasons::AXIS_BELOW | Reasons::PREDICTED_BELOW;
        s.decision.active = s.decision.reasons;
        s.decision.clearing = s.decision.reasons;
        s.decision.axis_m = 0.213;
        let line = format_status(&s);
        assert!(
            line.starts_with(&format!(
                "!! WARNING  {CLEARING} | medium priority | axis 0.213"
            )),
            "{line}"
        );
        assert!(!line.contains("too close"), "{line}");
        s.decision.active |= Reasons::MISSED_BUDGET;
        let line = format_status(&s);
        assert!(
            line.starts_with(&format!("!! WARNING  {CLEARING}; late sample |")),
            "{line}"
        );
        // One reason truly below its level: the reasons are said as they are.
        s.decision.clearing = Reasons::PREDICTED_BELOW;
        assert!(
            format_status(&s).contains("too close"),
            "{}",
            format_status(&s)
        );
    }

    #[test]
    fn the_last_state_is_drawn_at_the_end_and_a_silent_sink_is_said_once() {
        let d = decision(AlertState::Safe, None);
        let mut fault = decision(AlertState::Fault, None);
        fault.reasons = Reasons::STALE_INPUT;
        fault.active = Reasons::STALE_INPUT;
        let faults = Counters {
            faults: 1,
            ..Counters::default()
        };
        let silence = Silence::because("aplay failed (exit status: 1): audio open error");
        let mut tty = StatusLine::new(Vec::new(), StatusMode::Auto, true, 100)
            .with_width(Some(200))
            .with_sound(silence);
        tty.tick(0, &d, None, &Counters::default()).unwrap();
        tty.tick(100_000_000, &d, None, &Counters::default())
            .unwrap()
            .unwrap();
        // The source falls silent between two lines: the FAULT is drawn by finish().
        assert_eq!(tty.tick(150_000_000, &fault, None, &faults).unwrap(), None);
        tty.finish().unwrap();
        let text = String::from_utf8(tty.into_inner()).unwrap();
        assert_eq!(
            text.matches("NO AUDIBLE WARNING: aplay failed (exit status: 1): audio open error.")
                .count(),
            1,
            "{text:?}"
        );
        let notice_line = text.lines().next().unwrap();
        assert!(notice_line.starts_with("\rNO AUDIBLE WARNING"), "{text:?}");
        let last = text.trim_end().rsplit('\r').next().unwrap();
        assert!(
            last.starts_with("!!! FAULT    blind: no fresh data | high priority |"),
            "{text:?}"
        );
        assert!(last.contains("W 0 F 1"), "{last}");
        assert!(text.ends_with('\n'));

        // Plain lines: the notice is a line of its own too.
        let mut plain = StatusLine::new(Vec::new(), StatusMode::Plain, false, 100)
            .with_sound(Silence::because("no aplay"));
        plain.tick(0, &d, None, &Counters::default()).unwrap();
        plain.tick(10, &d, None, &Counters::default()).unwrap();
        let text = String::from_utf8(plain.into_inner()).unwrap();
        assert_eq!(
            text.lines().collect::<Vec<_>>(),
            [no_sound_notice("no aplay")]
        );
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
            paused_for_ns: None,
        });
        assert_eq!(
            line,
            "!! WARNING  arms too close | medium priority | axis 0.183 surf 0.033 nn 0.190 (1 ms ago) m | rate   --  m/s pred   --  m ttt   --  | 1000 Hz lat 42/120 µs | W 3 F 1 late 2 | nn miss 7 late 0"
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
            paused_for_ns: None,
        });
        assert!(
            line.starts_with("!! WARNING  approaching fast | medium priority | axis 0.300")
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
            paused_for_ns: None,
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
            paused_for_ns: None,
        });
        assert!(
            no_nn.starts_with("!!! FAULT    a stage is down (infer) | high priority | axis 0.183")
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
        assert!(
            line.chars().count() <= 39 && line.starts_with("SAFE     arms too close |"),
            "fitted to the terminal: {line}"
        );

        let mut off = StatusLine::new(Vec::new(), StatusMode::Off, true, 100);
        off.tick(0, &d, None, &Counters::default()).unwrap();
        assert_eq!(
            off.tick(1_000_000_000, &d, None, &Counters::default())
                .unwrap(),
            None
        );
    }
}
