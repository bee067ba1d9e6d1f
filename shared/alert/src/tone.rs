//! The warning tones as PCM, and a minimal WAV (RIFF, 16-bit mono PCM) encoder and decoder.
//!
//! WARNING: a repeated 880 Hz beep (150 ms on, 150 ms off). FAULT: a continuous two-tone,
//! 660 Hz and 990 Hz alternating every 250 ms with no gap. SAFE: silence. The two are told apart
//! by ear (beeping vs. a continuous siren) and by their spectra.

use crate::reasons::AlertState;

/// Sample rate of the generated tones (Hz).
pub const SAMPLE_RATE: u32 = 16_000;
/// Peak amplitude (of i16::MAX): loud enough for a cart in an operating room, no clipping.
const AMPLITUDE: f64 = 0.6;
/// Fade in/out of each tone burst (ms), against clicks.
const FADE_MS: f64 = 5.0;

/// One cycle of the pattern of `state` (empty for SAFE); played in a loop while the state lasts.
pub fn pattern(state: AlertState) -> Vec<i16> {
    let mut pcm = Vec::new();
    match state {
        AlertState::Safe => {}
        AlertState::Warning => {
            for _ in 0..2 {
                burst(&mut pcm, 880.0, 150.0);
                silence(&mut pcm, 150.0);
            }
        }
        AlertState::Fault => {
            burst(&mut pcm, 660.0, 250.0);
            burst(&mut pcm, 990.0, 250.0);
        }
    }
    pcm
}

fn samples_for(ms: f64) -> usize {
    (SAMPLE_RATE as f64 * ms / 1000.0).round() as usize
}

fn burst(pcm: &mut Vec<i16>, hz: f64, ms: f64) {
    let n = samples_for(ms);
    let fade = samples_for(FADE_MS).max(1);
    for i in 0..n {
        let t = i as f64 / SAMPLE_RATE as f64;
        let envelope = (i.min(n - 1 - i) as f64 / fade as f64).min(1.0);
        let v = (2.0 * std::f64::consts::PI * hz * t).sin() * AMPLITUDE * envelope;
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

    /// Frequency of a stretch of PCM from its zero crossings.
    fn frequency(pcm: &[i16]) -> f64 {
        let crossings = pcm.windows(2).filter(|w| (w[0] < 0) != (w[1] < 0)).count();
        crossings as f64 / 2.0 / (pcm.len() as f64 / SAMPLE_RATE as f64)
    }

    fn ms(v: f64) -> usize {
        samples_for(v)
    }

    #[test]
    fn warning_is_a_repeated_880_hz_beep() {
        let p = pattern(AlertState::Warning);
        assert_eq!(p.len(), ms(600.0));
        let f = frequency(&p[ms(10.0)..ms(140.0)]);
        assert!((f - 880.0).abs() < 15.0, "{f}");
        assert!(
            p[ms(151.0)..ms(299.0)].iter().all(|&s| s == 0),
            "gap is silent"
        );
        let f2 = frequency(&p[ms(310.0)..ms(440.0)]);
        assert!((f2 - 880.0).abs() < 15.0, "{f2}");
    }

    #[test]
    fn fault_is_a_continuous_two_tone() {
        let p = pattern(AlertState::Fault);
        assert_eq!(p.len(), ms(500.0));
        let low = frequency(&p[ms(10.0)..ms(240.0)]);
        let high = frequency(&p[ms(260.0)..ms(490.0)]);
        assert!((low - 660.0).abs() < 15.0, "{low}");
        assert!((high - 990.0).abs() < 15.0, "{high}");
        // No silent stretch longer than the fades: continuous.
        let longest_quiet = p
            .split(|s| s.unsigned_abs() > 1000)
            .map(|run| run.len())
            .max()
            .unwrap();
        assert!(longest_quiet < ms(12.0), "{longest_quiet}");
        assert!(pattern(AlertState::Safe).is_empty());
        let peak = p.iter().map(|s| s.unsigned_abs()).max().unwrap();
        assert!(peak > 15_000 && peak < i16::MAX as u16, "{peak}");
    }

    #[test]
    fn wav_round_trip_and_bad_files() {
        let p = pattern(AlertState::Fault);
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
