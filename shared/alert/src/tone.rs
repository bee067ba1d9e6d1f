//! The alarm signals as PCM, after IEC 60601-1-8, and a minimal WAV (RIFF, 16-bit mono PCM)
//! encoder and decoder.
//!
//! Each priority sounds a *burst* of pulses, repeated after an interburst silence while the
//! condition lasts: high priority 10 pulses (3 + 2, a pause, 3 + 2), medium 3 pulses. Every pulse
//! is a harmonic tone (a fundamental and four harmonics, all within 8 dB of it) with linear rise
//! and fall ramps, so that it is heard and located in a noisy room as the standard asks, and the
//! two priorities differ in rhythm, pitch and repetition. docs/alert.md gives the figures and the
//! standard's ranges; `tests/alarm_signal.rs` measures them from the PCM.

use crate::priority::AlarmPriority;

/// Sample rate of the generated signals (Hz).
pub const SAMPLE_RATE: u32 = 16_000;
/// Peak amplitude (of i16::MAX): loud enough for a cart in an operating room, no clipping.
const AMPLITUDE: f64 = 0.6;
/// Relative amplitudes of the fundamental and its harmonics 2..5 (0, -1.9, -4.4, -6.0, -8.0 dB):
/// the standard asks for at least four harmonics in 300-4000 Hz within 15 dB of the fundamental.
const HARMONICS: [f64; 5] = [1.0, 0.8, 0.6, 0.5, 0.4];

/// One priority's burst: its pulse and the silences between consecutive pulses.
struct Burst {
    fundamental_hz: f64,
    /// The pulse at full amplitude (ms).
    plateau_ms: f64,
    /// Each linear ramp, up and down (ms): the 10-90 % rise time is 0.8 of it.
    ramp_ms: f64,
    /// Silence between pulse k and k + 1 (ms), one entry fewer than pulses.
    gaps_ms: &'static [f64],
}

/// High: pulses of 120 ms + 2 x 25 ms ramps (effective duration 125-145 ms, 75-200 allowed),
/// 60 ms apart (pulse spacing 65-105 ms by any of the 10 / 50 / 90 % conventions, 50-125
/// allowed); the 3rd-4th and 7th-8th spacings are 2 x spacing + pulse duration (the gap a
/// missing pulse leaves: 60 + 120 + 2 x 25 + 60 = 290 ms); the 5th-6th 500 ms (0.35-1.3 s).
const HIGH: Burst = Burst {
    fundamental_hz: 660.0,
    plateau_ms: 120.0,
    ramp_ms: 25.0,
    gaps_ms: &[60.0, 60.0, 290.0, 60.0, 500.0, 60.0, 290.0, 60.0, 60.0],
};

/// Medium: pulses of 160 ms + 2 x 30 ms ramps (effective duration 166-190 ms, 125-250 allowed),
/// 150 ms apart (spacing 156-204 ms, 125-250 allowed).
const MEDIUM: Burst = Burst {
    fundamental_hz: 440.0,
    plateau_ms: 160.0,
    ramp_ms: 30.0,
    gaps_ms: &[150.0, 150.0],
};

/// What the sound sink sounds: a priority's burst, repeated; `escalated` repeats a medium
/// priority burst at the shorter interval of an unanswered WARNING.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AlarmSignal {
    pub priority: AlarmPriority,
    pub escalated: bool,
}

impl AlarmSignal {
    pub const SILENT: AlarmSignal = AlarmSignal::of(AlarmPriority::None);

    pub const fn of(priority: AlarmPriority) -> AlarmSignal {
        AlarmSignal {
            priority,
            escalated: false,
        }
    }

    pub fn is_silent(self) -> bool {
        self.priority == AlarmPriority::None
    }

    /// A short name for files and logs: `HIGH`, `MEDIUM`, `MEDIUM-ESCALATED`, `SILENT`.
    pub fn name(self) -> &'static str {
        match (self.priority, self.escalated) {
            (AlarmPriority::None, _) => "SILENT",
            (AlarmPriority::Medium, false) => "MEDIUM",
            (AlarmPriority::Medium, true) => "MEDIUM-ESCALATED",
            (AlarmPriority::High, _) => "HIGH",
        }
    }

    /// The silence after a burst before the next one (the standard's interburst interval:
    /// high 2.5-15 s, medium 2.5-30 s).
    pub fn interburst_ms(self) -> f64 {
        match (self.priority, self.escalated) {
            (AlarmPriority::None, _) => 0.0,
            (AlarmPriority::High, _) => 3_000.0,
            (AlarmPriority::Medium, false) => 6_000.0,
            (AlarmPriority::Medium, true) => 3_000.0,
        }
    }
}

/// One burst of `signal`'s priority, without the silence after it (empty when silent).
pub fn burst(signal: AlarmSignal) -> Vec<i16> {
    let spec = match signal.priority {
        AlarmPriority::None => return Vec::new(),
        AlarmPriority::Medium => &MEDIUM,
        AlarmPriority::High => &HIGH,
    };
    let mut pcm = Vec::new();
    pulse(&mut pcm, spec);
    for &gap in spec.gaps_ms {
        silence(&mut pcm, gap);
        pulse(&mut pcm, spec);
    }
    pcm
}

/// One cycle of `signal`: its burst and the interburst silence; played in a loop while the
/// signal lasts (empty when silent).
pub fn cycle(signal: AlarmSignal) -> Vec<i16> {
    let mut pcm = burst(signal);
    if !pcm.is_empty() {
        silence(&mut pcm, signal.interburst_ms());
    }
    pcm
}

fn samples_for(ms: f64) -> usize {
    (SAMPLE_RATE as f64 * ms / 1000.0).round() as usize
}

/// The harmonic tone at time `t` (s), unscaled.
fn harmonic_wave(fundamental_hz: f64, t: f64) -> f64 {
    HARMONICS
        .iter()
        .enumerate()
        .map(|(k, a)| a * (2.0 * std::f64::consts::PI * fundamental_hz * (k + 1) as f64 * t).sin())
        .sum()
}

fn pulse(pcm: &mut Vec<i16>, spec: &Burst) {
    let ramp = samples_for(spec.ramp_ms).max(1);
    let n = samples_for(spec.plateau_ms) + 2 * ramp;
    // Scale by the wave's own peak over one period (its harmonics never peak together).
    let period = 1.0 / spec.fundamental_hz;
    let peak = (0..2000)
        .map(|i| harmonic_wave(spec.fundamental_hz, period * i as f64 / 2000.0).abs())
        .fold(0.0f64, f64::max);
    for i in 0..n {
        let t = i as f64 / SAMPLE_RATE as f64;
        let envelope = (i.min(n - 1 - i) as f64 / ramp as f64).min(1.0);
        let v = harmonic_wave(spec.fundamental_hz, t) / peak * AMPLITUDE * envelope;
        pcm.push((v * i16::MAX as f64) as i16);
    }
}

fn silence(pcm: &mut Vec<i16>, ms: f64) {
    pcm.resize(pcm.len() + samples_for(ms), 0);
}

/// A complete WAV file (44-byte header + little-endian 16-bit mono PCM).
pub fn wav_bytes(pcm: &[i16], sample_rate: u32) -> Vec<u8> {
    let data_len = (pcm.len() * 2) as u32;
    let mut out = Vec::with_capacity(44 + data_len as usize);
    out.extend_from_slice(b"RIFF");
    out.extend_from_slice(&(36 + data_len).to_le_bytes());
    out.extend_from_slice(b"WAVEfmt ");
    out.extend_from_slice(&16u32.to_le_bytes()); // fmt chunk size
    out.extend_from_slice(&1u16.to_le_bytes()); // PCM
    out.extend_from_slice(&1u16.to_le_bytes()); // mono
    out.extend_from_slice(&sample_rate.to_le_bytes());
    out.extend_from_slice(&(sample_rate * 2).to_le_bytes()); // byte rate
    out.extend_from_slice(&2u16.to_le_bytes()); // block align
    out.extend_from_slice(&16u16.to_le_bytes()); // bits per sample
    out.extend_from_slice(b"data");
    out.extend_from_slice(&data_len.to_le_bytes());
    for s in pcm {
        out.extend_from_slice(&s.to_le_bytes());
    }
    out
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("not a 16-bit mono PCM WAV written by wav_bytes: {0}")]
pub struct WavError(&'static str);

/// Decode a WAV written by [`wav_bytes`]: (sample rate, PCM).
pub fn parse_wav(bytes: &[u8]) -> Result<(u32, Vec<i16>), WavError> {
    if bytes.len() < 44 || &bytes[0..4] != b"RIFF" || &bytes[8..16] != b"WAVEfmt " {
        return Err(WavError("missing RIFF/WAVE/fmt header"));
    }
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    if u16_at(20) != 1 || u16_at(22) != 1 || u16_at(34) != 16 {
        return Err(WavError("not 16-bit mono PCM"));
    }
    if &bytes[36..40] != b"data" || u32_at(40) as usize != bytes.len() - 44 {
        return Err(WavError("data chunk length does not match the file"));
    }
    let pcm = bytes[44..]
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]))
        .collect();
    Ok((u32_at(24), pcm))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The generator's own shape; the standard's figures are measured from the PCM in
    /// tests/alarm_signal.rs.
    #[test]
    fn bursts_have_their_pulse_counts_and_cycles_their_silence() {
        let pulses = |pcm: &[i16]| {
            let loud: Vec<bool> = pcm.iter().map(|s| s.unsigned_abs() > 500).collect();
            // Runs of loud samples, with zero crossings inside a pulse bridged (< 2 ms quiet).
            let mut count = 0;
            let mut quiet = usize::MAX;
            for l in loud {
                if l {
                    if quiet > samples_for(2.0) {
                        count += 1;
                    }
                    quiet = 0;
                } else {
                    quiet = quiet.saturating_add(1);
                }
            }
            count
        };
        let high = AlarmSignal::of(AlarmPriority::High);
        let medium = AlarmSignal::of(AlarmPriority::Medium);
        assert_eq!(pulses(&burst(high)), 10);
        assert_eq!(pulses(&burst(medium)), 3);
        assert!(burst(AlarmSignal::SILENT).is_empty() && cycle(AlarmSignal::SILENT).is_empty());
        let tail = cycle(medium).len() - burst(medium).len();
        assert_eq!(tail, samples_for(6_000.0));
        let escalated = AlarmSignal {
            escalated: true,
            ..medium
        };
        assert!(cycle(escalated).len() < cycle(medium).len());
        assert_eq!(burst(escalated), burst(medium));
        let peak = burst(high).iter().map(|s| s.unsigned_abs()).max().unwrap();
        assert!(peak > 15_000 && peak < i16::MAX as u16, "{peak}");
    }

    #[test]
    fn wav_round_trip_and_bad_files() {
        let p = burst(AlarmSignal::of(AlarmPriority::High));
        let bytes = wav_bytes(&p, SAMPLE_RATE);
        assert_eq!(bytes.len(), 44 + 2 * p.len());
        assert_eq!(parse_wav(&bytes).unwrap(), (SAMPLE_RATE, p));
        assert!(parse_wav(&bytes[..40]).is_err());
        assert!(parse_wav(&bytes[..bytes.len() - 1]).is_err());
        let mut stereo = bytes.clone();
        stereo[22] = 2;
        assert_eq!(parse_wav(&stereo), Err(WavError("not 16-bit mono PCM")));
    }
}
