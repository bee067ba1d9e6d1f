//! The alarm signals measured as a sound engineer would, from the PCM of the WAV files the WAV
//! sink writes (not from the generator's constants), against IEC 60601-1-8's tables:
//! - pulse: fundamental 150-1000 Hz; at least 4 harmonics in 300-4000 Hz within 15 dB of the
//!   fundamental; effective duration high 75-200 ms, medium 125-250 ms; rise time 10-20 % of the
//!   effective duration; fall time at most the pulse spacing minus the rise time;
//! - burst: high 10 pulses spaced x x (2x + td) x (0.35-1.3 s) x (2x + td) x x with x 50-125 ms,
//!   medium 3 pulses spaced y y with y 125-250 ms; amplitudes within 10 dB of each other;
//!   interburst interval high 2.5-15 s, medium 2.5-30 s.
//!
//! Durations and spacings are checked by both readings of the standard's figure seen in
//! practice: between the 50 % points of the envelope, and between the 90 % points (duration from
//! the rise's to the fall's, spacing from the fall's to the next rise's).

use clearance_alert::sound::{SoundSink, WavFileSink};
use clearance_alert::tone::parse_wav;
use clearance_alert::{AlarmPriority, AlarmSignal};

/// The WAV file the sink writes for `signal`: (sample rate, PCM).
fn recorded(signal: AlarmSignal) -> (f64, Vec<f64>) {
    let dir = tempfile::tempdir().unwrap();
    let mut sink = WavFileSink::create(dir.path()).unwrap();
    sink.play(signal);
    let files = sink.files();
    assert_eq!(files.len(), 1, "one file per signal played: {files:?}");
    let (rate, pcm) = parse_wav(&std::fs::read(&files[0]).unwrap()).unwrap();
    (
        rate as f64,
        pcm.iter().map(|&s| s as f64 / 32768.0).collect(),
    )
}

/// The amplitude envelope: the largest |sample| within half a period of the lowest allowed
/// fundamental (150 Hz) on either side.
fn envelope(pcm: &[f64], rate: f64) -> Vec<f64> {
    let half = (rate / 150.0 / 2.0).ceil() as usize;
    (0..pcm.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(pcm.len());
            pcm[lo..hi].iter().fold(0.0f64, |m, s| m.max(s.abs()))
        })
        .collect()
}

/// One pulse as measured on the envelope: the times (s) where it crosses 10, 50 and 90 % of its
/// peak, rising and falling, and its peak.
#[derive(Debug, Clone, Copy)]
struct Pulse {
    rise: [f64; 3],
    fall: [f64; 3],
    peak: f64,
    start: usize,
    end: usize,
}

impl Pulse {
    fn duration(&self, level: usize) -> f64 {
        self.fall[level] - self.rise[level]
    }
    fn rise_time(&self) -> f64 {
        self.rise[2] - self.rise[0]
    }
    fn fall_time(&self) -> f64 {
        self.fall[0] - self.fall[2]
    }
}

/// Indices into `Pulse::rise` / `Pulse::fall` (index 0 is the 10 % point, used by the rise and
/// fall times).
const P50: usize = 1;
const P90: usize = 2;

/// The pulses of `pcm`: runs of the envelope above 5 % of the signal's peak.
fn pulses(pcm: &[f64], rate: f64) -> Vec<Pulse> {
    let env = envelope(pcm, rate);
    let top = env.iter().fold(0.0f64, |m, &e| m.max(e));
    assert!(top > 0.1, "the signal is nearly silent: peak {top}");
    let mut runs = Vec::new();
    let mut start = None;
    for (i, &e) in env.iter().enumerate() {
        match (start, e > 0.05 * top) {
            (None, true) => start = Some(i),
            (Some(s), false) => {
                runs.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    assert!(start.is_none(), "the signal ends inside a pulse");
    runs.into_iter()
        .map(|(s, e)| {
            // Envelope of this pulse's own samples (the window above smears its edges by half
            // a period; measuring on |x| per period-wide block would be as good).
            let peak = env[s..e].iter().fold(0.0f64, |m, &v| m.max(v));
            let cross_up =
                |frac: f64| (s..e).find(|&i| env[i] >= frac * peak).unwrap() as f64 / rate;
            let cross_down =
                |frac: f64| (s..e).rev().find(|&i| env[i] >= frac * peak).unwrap() as f64 / rate;
            Pulse {
                rise: [cross_up(0.1), cross_up(0.5), cross_up(0.9)],
                fall: [cross_down(0.1), cross_down(0.5), cross_down(0.9)],
                peak,
                start: s,
                end: e,
            }
        })
        .collect()
}

/// The magnitude of `pcm` at `hz` (a Hann-windowed single-bin DFT).
fn magnitude(pcm: &[f64], rate: f64, hz: f64) -> f64 {
    let n = pcm.len() as f64;
    let (mut re, mut im) = (0.0, 0.0);
    for (i, s) in pcm.iter().enumerate() {
        let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1.0)).cos();
        let phase = 2.0 * std::f64::consts::PI * hz * i as f64 / rate;
        re += s * w * phase.cos();
        im -= s * w * phase.sin();
    }
    (re * re + im * im).sqrt()
}

/// The spectral peaks (Hz, magnitude) of the steady middle of a pulse between 100 and 5000 Hz,
/// on a 5 Hz grid: local maxima above 10 % (-20 dB) of the largest, above the Hann window's side lobes (-31 dB).
fn spectral_peaks(pcm: &[f64], rate: f64) -> Vec<(f64, f64)> {
    let grid: Vec<(f64, f64)> = (20..=1000)
        .map(|k| {
            let hz = k as f64 * 5.0;
            (hz, magnitude(pcm, rate, hz))
        })
        .collect();
    let top = grid.iter().fold(0.0f64, |m, &(_, v)| m.max(v));
    (1..grid.len() - 1)
        .filter(|&i| {
            grid[i].1 > 0.1 * top && grid[i].1 >= grid[i - 1].1 && grid[i].1 > grid[i + 1].1
        })
        .map(|i| grid[i])
        .collect()
}

fn db(ratio: f64) -> f64 {
    20.0 * ratio.log10()
}

/// The pulse's spectrum: a fundamental in range and at least four harmonics in 300-4000 Hz
/// within 15 dB of it.
fn check_spectrum(pcm: &[f64], rate: f64, pulse: &Pulse, what: &str) {
    let middle = &pcm
        [pulse.start + (pulse.end - pulse.start) / 4..pulse.end - (pulse.end - pulse.start) / 4];
    let peaks = spectral_peaks(middle, rate);
    let &(f0, a0) = peaks.first().expect("a spectrum with peaks");
    assert!(
        (150.0..=1000.0).contains(&f0),
        "{what}: fundamental {f0} Hz outside 150-1000 Hz (peaks {peaks:?})"
    );
    // Every peak is a harmonic of the fundamental (a harmonic tone, not noise or a chord).
    for &(hz, _) in &peaks {
        let k = (hz / f0).round();
        assert!(
            (hz - k * f0).abs() <= 10.0,
            "{what}: peak at {hz} Hz is no harmonic of {f0} Hz ({peaks:?})"
        );
    }
    let harmonics: Vec<(f64, f64)> = peaks
        .iter()
        .skip(1)
        .filter(|&&(hz, a)| (300.0..=4000.0).contains(&hz) && db(a / a0).abs() <= 15.0)
        .copied()
        .collect();
    assert!(
        harmonics.len() >= 4,
        "{what}: {} harmonics within 15 dB in 300-4000 Hz ({peaks:?})",
        harmonics.len()
    );
}

struct Expect {
    pulses: usize,
    duration_ms: (f64, f64),
    /// Allowed spacing between consecutive pulses, by the spacing x of the first two and the
    /// pulse duration: a function of (x, td) giving the range for each gap.
    spacing: fn(usize, f64, f64) -> (f64, f64),
    x_ms: (f64, f64),
    interburst_s: (f64, f64),
}

/// The spacing rule of the high priority burst (Table 3): x x (2x + td) x (0.35-1.3 s) x
/// (2x + td) x x; the (2x + td) spacings within 5 % plus one sample grid step.
fn high_spacing(gap: usize, x: f64, td: f64) -> (f64, f64) {
    match gap {
        2 | 6 => {
            let v = 2.0 * x + td;
            (v * 0.95 - 0.5, v * 1.05 + 0.5)
        }
        4 => (350.0, 1300.0),
        _ => (x * 0.95 - 0.5, x * 1.05 + 0.5),
    }
}

fn even_spacing(_gap: usize, x: f64, _td: f64) -> (f64, f64) {
    (x * 0.95 - 0.5, x * 1.05 + 0.5)
}

fn check_signal(signal: AlarmSignal, expect: Expect) {
    let what = signal.name();
    let (rate, pcm) = recorded(signal);
    let found = pulses(&pcm, rate);
    assert_eq!(found.len(), expect.pulses, "{what}: pulses {found:#?}");
    // The interburst interval: the silence after the last pulse (the file is one cycle; the
    // sink plays it again at once).
    let tail_s = (pcm.len() - found.last().unwrap().end) as f64 / rate;
    assert!(
        (expect.interburst_s.0..=expect.interburst_s.1).contains(&tail_s),
        "{what}: interburst {tail_s} s"
    );
    let loudest = found.iter().fold(0.0f64, |m, p| m.max(p.peak));
    for (i, p) in found.iter().enumerate() {
        assert!(
            db(loudest / p.peak) <= 10.0,
            "{what}: pulse {i} is {} dB below the loudest",
            db(loudest / p.peak)
        );
        for level in [P50, P90] {
            let td = p.duration(level) * 1000.0;
            assert!(
                (expect.duration_ms.0..=expect.duration_ms.1).contains(&td),
                "{what}: pulse {i} lasts {td} ms (level {level})"
            );
            let rise = p.rise_time() / p.duration(level);
            assert!(
                (0.10..=0.20).contains(&rise),
                "{what}: pulse {i} rises in {} % of its duration (level {level})",
                rise * 100.0
            );
        }
        check_spectrum(&pcm, rate, p, &format!("{what} pulse {i}"));
    }
    for level in [P50, P90] {
        let spacing = |k: usize| (found[k + 1].rise[level] - found[k].fall[level]) * 1000.0;
        let x = spacing(0);
        assert!(
            (expect.x_ms.0..=expect.x_ms.1).contains(&x),
            "{what}: pulse spacing {x} ms (level {level})"
        );
        let td = found[0].duration(level) * 1000.0;
        for k in 0..found.len() - 1 {
            let (lo, hi) = (expect.spacing)(k, x, td);
            let s = spacing(k);
            assert!(
                (lo..=hi).contains(&s),
                "{what}: spacing {k}-{} is {s} ms, allowed {lo}-{hi} (level {level})",
                k + 1
            );
            // The fall must end before the next rise begins: tf <= ts - tr.
            let tf = found[k].fall_time() * 1000.0;
            let tr = found[k + 1].rise_time() * 1000.0;
            assert!(
                tf <= s - tr + 0.5,
                "{what}: fall {tf} ms, spacing {s}, rise {tr}"
            );
        }
    }
}

#[test]
fn the_high_priority_signal_meets_the_standard() {
    check_signal(
        AlarmSignal::of(AlarmPriority::High),
        Expect {
            pulses: 10,
            duration_ms: (75.0, 200.0),
            spacing: high_spacing,
            x_ms: (50.0, 125.0),
            interburst_s: (2.5, 15.0),
        },
    );
}

#[test]
fn the_medium_priority_signal_meets_the_standard() {
    for escalated in [false, true] {
        check_signal(
            AlarmSignal {
                priority: AlarmPriority::Medium,
                escalated,
            },
            Expect {
                pulses: 3,
                duration_ms: (125.0, 250.0),
                spacing: even_spacing,
                x_ms: (125.0, 250.0),
                interburst_s: (2.5, 30.0),
            },
        );
    }
}

/// An escalated WARNING repeats sooner; the two priorities differ in pitch as well as rhythm.
#[test]
fn escalation_shortens_the_interval_and_priorities_differ_in_pitch() {
    let medium = recorded(AlarmSignal::of(AlarmPriority::Medium)).1;
    let escalated = recorded(AlarmSignal {
        priority: AlarmPriority::Medium,
        escalated: true,
    })
    .1;
    assert!(escalated.len() < medium.len());
    let (rate, high) = recorded(AlarmSignal::of(AlarmPriority::High));
    let f0 = |pcm: &[f64]| {
        let p = pulses(pcm, rate)[0];
        spectral_peaks(&pcm[p.start + 400..p.end - 400], rate)[0].0
    };
    assert!(f0(&high) > f0(&medium) + 100.0);
}

/// The analysis itself can fail: a pure tone (the old WARNING beep) has no harmonics.
#[test]
#[should_panic(expected = "harmonics within 15 dB")]
fn a_pure_tone_fails_the_spectrum_check() {
    let rate = 16_000.0;
    let mut pcm: Vec<f64> = (0..3_200)
        .map(|i| {
            let t = i as f64 / rate;
            let env = (i.min(3_199 - i) as f64 / 400.0).min(1.0);
            0.5 * env * (2.0 * std::f64::consts::PI * 880.0 * t).sin()
        })
        .collect();
    pcm.resize(6_400, 0.0);
    let p = pulses(&pcm, rate)[0];
    check_spectrum(&pcm, rate, &p, "pure tone");
}
