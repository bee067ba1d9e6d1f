//! The audible warning. [`SoundSink::play`] is told every change of the alert state and must
//! return at once: the alert loop never waits for audio.
//!
//! - [`NullSink`] is silent.
//! - [`WavFileSink`] writes one cycle of each tone played to a numbered WAV file (tests,
//!   machines without a sound device); a transition writes one small file (~20 KB).
//! - [`DeviceSink`] runs a background thread that pipes the tone, in a loop while the state lasts, to a
//!   player process (`aplay`, `paplay` or `pw-play`); [`open`] falls back to null with a warning
//!   where none is installed.

use crate::config::SoundKind;
use crate::reasons::AlertState;
use crate::tone;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::Duration;

pub trait SoundSink: Send {
    /// The alert state is now `state`: sound its tone (or stop, for SAFE). Never blocks.
    fn play(&mut self, state: AlertState);
    /// What this sink is, for the log.
    fn describe(&self) -> String;
}

/// The sink named by the config; the device falls back to null (with a warning) where no player
/// is installed, the WAV sink to null where its folder cannot be created.
pub fn open(kind: SoundKind, wav_dir: &Path) -> Box<dyn SoundSink> {
    match kind {
        SoundKind::Null => Box::new(NullSink),
        SoundKind::Wav => match WavFileSink::create(wav_dir) {
            Ok(sink) => Box::new(sink),
            Err(e) => {
                tracing::warn!(
                    "sound: cannot use {}: {e}; no audible warning",
                    wav_dir.display()
                );
                Box::new(NullSink)
            }
        },
        SoundKind::Device => match DeviceSink::find_player() {
            Some(player) => Box::new(DeviceSink::spawn(player)),
            None => {
                tracing::warn!(
                    "sound: no aplay, paplay or pw-play on PATH: NO AUDIBLE WARNING on this machine"
                );
                Box::new(NullSink)
            }
        },
    }
}

pub struct NullSink;

impl SoundSink for NullSink {
    fn play(&mut self, _state: AlertState) {}
    fn describe(&self) -> String {
        "null (silent)".into()
    }
}

/// Writes `NNNN-STATE.wav` (one cycle of the tone) for every WARNING or FAULT played.
pub struct WavFileSink {
    dir: PathBuf,
    played: u32,
}

impl WavFileSink {
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(WavFileSink {
            dir: dir.to_owned(),
            played: 0,
        })
    }

    /// The files written so far, in order.
    pub fn files(&self) -> Vec<PathBuf> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "wav"))
            .collect();
        files.sort();
        files
    }
}

impl SoundSink for WavFileSink {
    fn play(&mut self, state: AlertState) {
        if state == AlertState::Safe {
            return;
        }
        self.played += 1;
        let path = self
            .dir
            .join(format!("{:04}-{}.wav", self.played, state.name()));
        let bytes = tone::wav_bytes(&tone::pattern(state), tone::SAMPLE_RATE);
        if let Err(e) = std::fs::write(&path, bytes) {
            tracing::warn!("sound: cannot write {}: {e}", path.display());
        }
    }
    fn describe(&self) -> String {
        format!("wav files in {}", self.dir.display())
    }
}

/// A player program and its arguments; it reads a WAV file on standard input.
#[derive(Clone, Debug)]
pub struct Player {
    pub program: PathBuf,
    pub args: Vec<String>,
}

/// Plays the tones on the sound device from a background thread.
pub struct DeviceSink {
    player: Player,
    tx: Option<Sender<AlertState>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl DeviceSink {
    /// The first of aplay, paplay, pw-play on PATH.
    pub fn find_player() -> Option<Player> {
        let path = std::env::var_os("PATH")?;
        for (name, args) in [
            ("aplay", vec!["-q", "-"]),
            ("paplay", vec![]),
            ("pw-play", vec!["-"]),
        ] {
            if let Some(program) = std::env::split_paths(&path)
                .map(|d| d.join(name))
                .find(|p| p.is_file())
            {
                return Some(Player {
                    program,
                    args: args.into_iter().map(String::from).collect(),
                });
            }
        }
        None
    }

    pub fn spawn(player: Player) -> Self {
        let (tx, rx) = mpsc::channel();
        let thread_player = player.clone();
        let thread = std::thread::Builder::new()
            .name("alert-sound".into())
            .spawn(move || sound_loop(&thread_player, rx))
            .expect("spawning the sound thread");
        DeviceSink {
            player,
            tx: Some(tx),
            thread: Some(thread),
        }
    }
}

impl SoundSink for DeviceSink {
    fn play(&mut self, state: AlertState) {
        if let Some(tx) = &self.tx {
            // The thread only ends when the sink is dropped; a send error cannot be acted on.
            let _ = tx.send(state);
        }
    }
    fn describe(&self) -> String {
        format!("sound device via {}", self.player.program.display())
    }
}

impl Drop for DeviceSink {
    fn drop(&mut self) {
        self.tx.take(); // the thread sees the channel close, stops the player and ends
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Keep the current state's tone playing, one cycle per player run, until the state changes.
fn sound_loop(player: &Player, rx: Receiver<AlertState>) {
    let mut state = AlertState::Safe;
    let mut child: Option<Child> = None;
    let mut warned = false;
    loop {
        let next = if child.is_some() {
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok(s) => Some(s),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        } else if state == AlertState::Safe {
            match rx.recv() {
                Ok(s) => Some(s),
                Err(_) => break,
            }
        } else {
            match rx.try_recv() {
                Ok(s) => Some(s),
                Err(mpsc::TryRecvError::Empty) => None,
                Err(mpsc::TryRecvError::Disconnected) => break,
            }
        };
        if let Some(s) = next {
            if s != state {
                stop(&mut child);
                state = s;
            }
        }
        if let Some(c) = &mut child {
            if matches!(c.try_wait(), Ok(Some(_)) | Err(_)) {
                child = None;
            }
        }
        if child.is_none() && state != AlertState::Safe {
            match start(player, state) {
                Ok(c) => child = Some(c),
                Err(e) => {
                    if !warned {
                        tracing::warn!(
                            "sound: {} failed: {e}: NO AUDIBLE WARNING",
                            player.program.display()
                        );
                        warned = true;
                    }
                    // Do not spin on a broken player: wait for the next state change.
                    match rx.recv() {
                        Ok(s) => state = s,
                        Err(_) => break,
                    }
                }
            }
        }
    }
    stop(&mut child);
}

fn start(player: &Player, state: AlertState) -> std::io::Result<Child> {
    let mut child = Command::new(&player.program)
        .args(&player.args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let wav = tone::wav_bytes(&tone::pattern(state), tone::SAMPLE_RATE);
    let mut stdin = child.stdin.take().expect("stdin is piped");
    // One cycle is ~20 KB: within a pipe buffer's reach, written from this thread only.
    let written = stdin.write_all(&wav);
    drop(stdin);
    if let Err(e) = written {
        let _ = child.kill();
        let _ = child.wait();
        return Err(e);
    }
    Ok(child)
}

fn stop(child: &mut Option<Child>) {
    if let Some(mut c) = child.take() {
        let _ = c.kill();
        let _ = c.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn wav_sink_writes_distinct_tones() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = WavFileSink::create(&dir.path().join("sounds")).unwrap();
        sink.play(AlertState::Warning);
        sink.play(AlertState::Safe);
        sink.play(AlertState::Fault);
        let files = sink.files();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["0001-WARNING.wav", "0002-FAULT.wav"]);
        let warning = tone::parse_wav(&std::fs::read(&files[0]).unwrap()).unwrap();
        let fault = tone::parse_wav(&std::fs::read(&files[1]).unwrap()).unwrap();
        assert_eq!(warning.1, tone::pattern(AlertState::Warning));
        assert_eq!(fault.1, tone::pattern(AlertState::Fault));
        assert_ne!(warning.1, fault.1);
    }

    /// A real player process (sh appending its standard input to a file) stands in for aplay.
    #[test]
    fn device_sink_pipes_the_tone_to_the_player_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("played.raw");
        let player = Player {
            program: "/bin/sh".into(),
            args: vec!["-c".into(), format!("cat >> '{}'", out.display())],
        };
        let mut sink = DeviceSink::spawn(player);
        let t = Instant::now();
        sink.play(AlertState::Fault);
        assert!(
            t.elapsed() < Duration::from_millis(50),
            "play() must not block"
        );
        let one_cycle = tone::wav_bytes(&tone::pattern(AlertState::Fault), tone::SAMPLE_RATE);
        // The tone loops while the state lasts: wait for at least two cycles.
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::fs::metadata(&out).map_or(0, |m| m.len()) < 2 * one_cycle.len() as u64 {
            assert!(Instant::now() < deadline, "the player never got two cycles");
            std::thread::sleep(Duration::from_millis(10));
        }
        sink.play(AlertState::Safe);
        drop(sink); // joins the thread: the loop stopped
        let bytes = std::fs::read(&out).unwrap();
        let n = one_cycle.len();
        assert_eq!(&bytes[..n], &one_cycle[..]);
        assert_eq!(&bytes[n..2 * n], &one_cycle[..], "the tone repeats");
    }

    #[test]
    fn a_missing_player_does_not_take_the_loop_down() {
        let mut sink = DeviceSink::spawn(Player {
            program: "/nonexistent/aplay".into(),
            args: vec![],
        });
        sink.play(AlertState::Warning);
        sink.play(AlertState::Fault);
        sink.play(AlertState::Safe);
        drop(sink);
        assert_eq!(
            open(SoundKind::Null, Path::new("/")).describe(),
            "null (silent)"
        );
    }
}
