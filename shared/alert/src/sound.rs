//! The audible warning. [`SoundSink::play`] is told every change of the alarm signal (the
//! decision's priority, [`crate::priority`], and whether an unanswered WARNING escalated) and
//! must return at once: the alert loop never waits for audio.
//!
//! - [`NullSink`] is silent.
//! - [`WavFileSink`] writes one cycle of each signal played (its burst and the interburst
//!   silence, [`crate::tone`]) to a numbered WAV file (tests, machines without a sound device).
//! - [`DeviceSink`] runs a background thread that pipes the signal, in a loop while it lasts, to a
//!   player process (`aplay`, `paplay` or `pw-play`); [`open`] falls back to null with a warning
//!   where none is installed (Debian: `apt-get install alsa-utils` for aplay). A player that
//!   fails (no sound device) is reported once, with its own error, and tried again only at the
//!   next change of signal: the alert loop runs on either way.
//!
//! [`sound_test`] plays one burst of each priority, medium then high, in the foreground
//! (`clearance-alert --sound-test`).
//!
//! Every sink says whether it can sound through its [`Silence`]: the device sink tries its
//! player once at start-up with a few milliseconds of silence, so that a machine without a sound
//! device is known before the first alarm; the alert stage says it on the screen and in Alert.

use crate::config::SoundKind;
use crate::priority::AlarmPriority;
use crate::tone::{self, AlarmSignal};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Whether the audible warning can sound, and why not: learnt by the sink (at start-up, or when
/// its player fails), read by whoever must tell the operator. Reading it is one atomic load.
#[derive(Clone, Debug, Default)]
pub struct Silence(Arc<SilenceState>);

#[derive(Debug, Default)]
struct SilenceState {
    silent: AtomicBool,
    why: Mutex<Option<String>>,
}

impl Silence {
    /// A sink that knows from the start that it cannot sound.
    pub fn because(why: impl Into<String>) -> Silence {
        let s = Silence::default();
        s.set(why.into());
        s
    }

    /// No audible warning now.
    pub fn is_silent(&self) -> bool {
        self.0.silent.load(Ordering::Relaxed)
    }

    /// Why there is no audible warning (None while the sink can sound).
    pub fn why(&self) -> Option<String> {
        if !self.is_silent() {
            return None;
        }
        self.0.why.lock().map_or(None, |w| w.clone())
    }

    fn set(&self, why: String) {
        if let Ok(mut w) = self.0.why.lock() {
            *w = Some(why);
        }
        self.0.silent.store(true, Ordering::Relaxed);
    }

    fn clear(&self) {
        self.0.silent.store(false, Ordering::Relaxed);
    }
}

pub trait SoundSink: Send {
    /// The alarm signal is now `signal`: sound it (or stop, when silent). Never blocks.
    fn play(&mut self, signal: AlarmSignal);
    /// What this sink is, for the log.
    fn describe(&self) -> String;
    /// Whether it can sound (the null sink, chosen by the config, is not a silence to report).
    fn silence(&self) -> Silence {
        Silence::default()
    }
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
                Box::new(Unavailable(Silence::because(format!(
                    "cannot write the WAV files to {}: {e}",
                    wav_dir.display()
                ))))
            }
        },
        SoundKind::Device => match DeviceSink::find_player() {
            Some(player) => Box::new(DeviceSink::spawn_probed(player)),
            None => {
                tracing::warn!("sound: NO AUDIBLE WARNING: {NO_PLAYER}");
                Box::new(Unavailable(Silence::because(NO_PLAYER)))
            }
        },
    }
}

/// Why the device sink is silent where no player is installed, and what to do about it.
pub const NO_PLAYER: &str = "no aplay, paplay or pw-play on PATH \
    (Debian: `sudo apt-get install alsa-utils`, or `deploy/install.sh --apt`)";

/// Why `--sound-test` could not sound a tone.
#[derive(Debug, thiserror::Error)]
pub enum SoundTestError {
    #[error("sound = null: nothing to play (choose --sound device or --sound wav)")]
    NullSink,
    #[error("NO AUDIBLE WARNING: {NO_PLAYER}")]
    NoPlayer,
    #[error("NO AUDIBLE WARNING: {0}")]
    PlayerFailed(String),
    #[error("cannot write the WAV files to {dir}: {source}")]
    Wav {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// The signals `--sound-test` plays, with what each means.
const TEST_SIGNALS: [(AlarmSignal, &str); 2] = [
    (
        AlarmSignal::of(AlarmPriority::Medium),
        "medium priority (WARNING)",
    ),
    (
        AlarmSignal::of(AlarmPriority::High),
        "high priority (FAULT, contact)",
    ),
];

/// Plays one burst of the medium priority signal, then one of the high, through the sink
/// `kind` names, waiting for each to finish; returns one line per signal saying where it went.
pub fn sound_test(kind: SoundKind, wav_dir: &Path) -> Result<Vec<String>, SoundTestError> {
    match kind {
        SoundKind::Null => Err(SoundTestError::NullSink),
        SoundKind::Wav => {
            let wav_error = |source| SoundTestError::Wav {
                dir: wav_dir.to_owned(),
                source,
            };
            let mut sink = WavFileSink::create(wav_dir).map_err(wav_error)?;
            let mut lines = Vec::new();
            for (signal, meaning) in TEST_SIGNALS {
                let path = sink.write(signal).map_err(wav_error)?;
                lines.push(format!("{meaning}: wrote {}", path.display()));
            }
            Ok(lines)
        }
        SoundKind::Device => {
            let player = DeviceSink::find_player().ok_or(SoundTestError::NoPlayer)?;
            let mut lines = Vec::new();
            for (signal, meaning) in TEST_SIGNALS {
                let mut playing = start(&player, &tone::burst(signal))
                    .map_err(|e| SoundTestError::PlayerFailed(spawn_failure(&player, &e)))?;
                let status = playing.child.wait().map_err(|e| {
                    SoundTestError::PlayerFailed(format!("{}: {e}", player.program.display()))
                })?;
                if !status.success() {
                    return Err(SoundTestError::PlayerFailed(
                        playing.failure(&player, status),
                    ));
                }
                lines.push(format!(
                    "{meaning}: played via {}",
                    player.program.display()
                ));
            }
            Ok(lines)
        }
    }
}

pub struct NullSink;

/// The sink asked for cannot sound: silent, and says why.
pub struct Unavailable(Silence);

impl SoundSink for Unavailable {
    fn play(&mut self, _signal: AlarmSignal) {}
    fn describe(&self) -> String {
        format!(
            "none, NO AUDIBLE WARNING: {}",
            self.0.why().unwrap_or_default()
        )
    }
    fn silence(&self) -> Silence {
        self.0.clone()
    }
}

impl SoundSink for NullSink {
    fn play(&mut self, _signal: AlarmSignal) {}
    fn describe(&self) -> String {
        "null (silent)".into()
    }
}

/// Writes `NNNN-SIGNAL.wav` (one cycle: burst and interburst silence) for every signal played.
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

impl WavFileSink {
    /// Writes the next numbered file with one cycle of `signal`; returns its path.
    fn write(&mut self, signal: AlarmSignal) -> std::io::Result<PathBuf> {
        self.played += 1;
        let path = self
            .dir
            .join(format!("{:04}-{}.wav", self.played, signal.name()));
        let bytes = tone::wav_bytes(&tone::cycle(signal), tone::SAMPLE_RATE);
        std::fs::write(&path, bytes)?;
        Ok(path)
    }
}

impl SoundSink for WavFileSink {
    fn play(&mut self, signal: AlarmSignal) {
        if signal.is_silent() {
            return;
        }
        if let Err(e) = self.write(signal) {
            tracing::warn!("sound: cannot write to {}: {e}", self.dir.display());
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

/// Plays the signals on the sound device from a background thread.
pub struct DeviceSink {
    player: Player,
    tx: Option<Sender<AlarmSignal>>,
    thread: Option<std::thread::JoinHandle<()>>,
    silence: Silence,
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

    /// The sink, first playing nothing: its player is run at the first signal to sound.
    pub fn spawn(player: Player) -> Self {
        Self::launch(player, false)
    }

    /// The sink, trying its player at once with a few milliseconds of silence (from its own
    /// thread), so that [`SoundSink::silence`] knows a machine without a sound device from the
    /// start rather than at the first alarm.
    pub fn spawn_probed(player: Player) -> Self {
        Self::launch(player, true)
    }

    fn launch(player: Player, probe: bool) -> Self {
        let (tx, rx) = mpsc::channel();
        let thread_player = player.clone();
        let silence = Silence::default();
        let thread_silence = silence.clone();
        let thread = std::thread::Builder::new()
            .name("alert-sound".into())
            .spawn(move || {
                let mut failures = FailureReport::new(thread_silence);
                if probe {
                    if let Err(why) = try_player(&thread_player) {
                        failures.report(&why);
                    }
                }
                sound_loop(&thread_player, rx, failures)
            })
            .expect("spawning the sound thread");
        DeviceSink {
            player,
            tx: Some(tx),
            thread: Some(thread),
            silence,
        }
    }
}

impl SoundSink for DeviceSink {
    fn play(&mut self, signal: AlarmSignal) {
        if let Some(tx) = &self.tx {
            // The thread only ends when the sink is dropped; a send error cannot be acted on.
            let _ = tx.send(signal);
        }
    }
    fn describe(&self) -> String {
        format!("sound device via {}", self.player.program.display())
    }
    fn silence(&self) -> Silence {
        self.silence.clone()
    }
}

/// The player, given 20 ms of silence: Err(why) when it cannot sound (no device). A player
/// still running after 2 s is taken to work (it is stopped).
fn try_player(player: &Player) -> Result<(), String> {
    let silence = [0; tone::SAMPLE_RATE as usize / 50];
    let mut playing = start(player, &silence).map_err(|e| spawn_failure(player, &e))?;
    let end = Instant::now() + Duration::from_secs(2);
    loop {
        match playing.child.try_wait() {
            Ok(Some(status)) if status.success() => return Ok(()),
            Ok(Some(status)) => return Err(playing.failure(player, status)),
            Ok(None) if Instant::now() < end => std::thread::sleep(Duration::from_millis(10)),
            Ok(None) => {
                stop(&mut Some(playing));
                return Ok(());
            }
            Err(e) => return Err(format!("{}: {e}", player.program.display())),
        }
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

/// Keep the current signal playing, one cycle (burst and interburst silence) per player run,
/// until it changes; a new signal (a higher priority among them) sounds at once.
fn sound_loop(player: &Player, rx: Receiver<AlarmSignal>, mut failures: FailureReport) {
    let mut state = AlarmSignal::SILENT;
    let mut playing: Option<Playing> = None;
    loop {
        let next = if playing.is_some() {
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok(s) => Some(s),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        } else if state.is_silent() {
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
                stop(&mut playing);
                state = s;
            }
        }
        let failed = match playing.as_mut().map(|p| p.child.try_wait()) {
            None | Some(Ok(None)) => None,
            Some(Ok(Some(status))) => {
                let finished = playing.take().expect("checked above");
                if status.success() {
                    failures.sounded();
                }
                (!status.success()).then(|| finished.failure(player, status))
            }
            Some(Err(e)) => {
                stop(&mut playing);
                Some(format!("{}: {e}", player.program.display()))
            }
        };
        let failed = failed.or_else(|| {
            if playing.is_some() || state.is_silent() {
                return None;
            }
            match start(player, &tone::cycle(state)) {
                Ok(p) => {
                    playing = Some(p);
                    None
                }
                Err(e) => Some(spawn_failure(player, &e)),
            }
        });
        if let Some(why) = failed {
            failures.report(&why);
            // Do not respawn a failing player at loop speed: wait for the next signal.
            match rx.recv() {
                Ok(s) => state = s,
                Err(_) => break,
            }
        }
    }
    stop(&mut playing);
}

/// One warning for the first failure of the player, the later ones at debug: a machine without
/// a sound device would otherwise log at every change of signal. Each failure makes the sink
/// silent ([`Silence`]) until the player sounds again.
struct FailureReport {
    warned: bool,
    silence: Silence,
}

impl FailureReport {
    fn new(silence: Silence) -> Self {
        FailureReport {
            warned: false,
            silence,
        }
    }

    fn report(&mut self, why: &str) {
        self.silence.set(why.to_owned());
        if self.warned {
            tracing::debug!("sound: the player failed again: {why}");
        } else {
            tracing::warn!("sound: NO AUDIBLE WARNING: {why}");
            self.warned = true;
        }
    }

    /// The player played a signal's cycle to its end.
    fn sounded(&mut self) {
        self.silence.clear();
    }
}

/// A running player and what it writes to stderr (read by a thread of its own, so that a player
/// that leaves a daemon holding the pipe cannot block the sound loop).
struct Playing {
    child: Child,
    stderr: Receiver<String>,
}

impl Playing {
    /// The player's exit status and the last line of its error output, for the log.
    fn failure(self, player: &Player, status: ExitStatus) -> String {
        let output = self
            .stderr
            .recv_timeout(Duration::from_millis(500))
            .unwrap_or_default();
        let last_line = output.lines().rev().map(str::trim).find(|l| !l.is_empty());
        match last_line {
            Some(line) => format!("{} failed ({status}): {line}", player.program.display()),
            None => format!("{} failed ({status})", player.program.display()),
        }
    }
}

fn spawn_failure(player: &Player, e: &std::io::Error) -> String {
    format!("cannot run {}: {e}", player.program.display())
}

/// Runs the player on `pcm` (one cycle, or one burst for the sound test). The WAV is written
/// from a thread of its own: a cycle with its interburst silence is larger than a pipe buffer,
/// and the player takes it in real time.
fn start(player: &Player, pcm: &[i16]) -> std::io::Result<Playing> {
    let mut child = Command::new(&player.program)
        .args(&player.args)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()?;
    let mut stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = mpsc::sync_channel(1);
    let reader = std::thread::Builder::new()
        .name("alert-sound-err".into())
        .spawn(move || {
            let mut text = String::new();
            // Bounded: only the last line is reported.
            let _ = (&mut stderr).take(64 * 1024).read_to_string(&mut text);
            let _ = tx.send(text);
        });
    if let Err(e) = reader {
        let _ = child.kill();
        let _ = child.wait();
        return Err(e);
    }
    let wav = tone::wav_bytes(pcm, tone::SAMPLE_RATE);
    let mut stdin = child.stdin.take().expect("stdin is piped");
    // A player that exits (no device, or stopped for a new signal) closes the pipe: the write
    // ends with a broken pipe, and the player's exit status says why.
    let writer = std::thread::Builder::new()
        .name("alert-sound-out".into())
        .spawn(move || {
            let _ = stdin.write_all(&wav);
        });
    let playing = Playing { child, stderr: rx };
    match writer {
        Err(e) => {
            let mut playing = Some(playing);
            stop(&mut playing);
            Err(e)
        }
        Ok(_) => Ok(playing),
    }
}

fn stop(playing: &mut Option<Playing>) {
    if let Some(mut p) = playing.take() {
        let _ = p.child.kill();
        let _ = p.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    const MEDIUM: AlarmSignal = AlarmSignal::of(AlarmPriority::Medium);
    const HIGH: AlarmSignal = AlarmSignal::of(AlarmPriority::High);

    #[test]
    fn wav_sink_writes_distinct_signals() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = WavFileSink::create(&dir.path().join("sounds")).unwrap();
        sink.play(MEDIUM);
        sink.play(AlarmSignal::SILENT);
        sink.play(HIGH);
        let files = sink.files();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["0001-MEDIUM.wav", "0002-HIGH.wav"]);
        let warning = tone::parse_wav(&std::fs::read(&files[0]).unwrap()).unwrap();
        let fault = tone::parse_wav(&std::fs::read(&files[1]).unwrap()).unwrap();
        assert_eq!(warning.1, tone::cycle(MEDIUM));
        assert_eq!(fault.1, tone::cycle(HIGH));
        assert_ne!(warning.1, fault.1);
    }

    /// A real player process (sh appending its standard input to a file) stands in for aplay.
    #[test]
    fn device_sink_pipes_the_signal_to_the_player_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("played.raw");
        let player = Player {
            program: "/bin/sh".into(),
            args: vec!["-c".into(), format!("cat >> '{}'", out.display())],
        };
        let mut sink = DeviceSink::spawn(player);
        let t = Instant::now();
        sink.play(HIGH);
        // A blocking play() would wait for the looping tone forever; 2 s only guards against
        // that without depending on how busy the machine is.
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "play() must not block"
        );
        let one_cycle = tone::wav_bytes(&tone::cycle(HIGH), tone::SAMPLE_RATE);
        // The signal loops while it lasts: wait for at least two cycles.
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::fs::metadata(&out).map_or(0, |m| m.len()) < 2 * one_cycle.len() as u64 {
            assert!(Instant::now() < deadline, "the player never got two cycles");
            std::thread::sleep(Duration::from_millis(10));
        }
        sink.play(AlarmSignal::SILENT);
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
        sink.play(MEDIUM);
        sink.play(HIGH);
        sink.play(AlarmSignal::SILENT);
        drop(sink);
        assert_eq!(
            open(SoundKind::Null, Path::new("/")).describe(),
            "null (silent)"
        );
    }

    /// A player that cannot open a device (like aplay on a machine without sound) is run once
    /// per state change, not respawned in a loop, and its own error is what the report says.
    #[test]
    fn a_failing_player_is_retried_only_at_the_next_signal() {
        let dir = tempfile::tempdir().unwrap();
        let runs = dir.path().join("runs");
        let player = Player {
            program: "/bin/sh".into(),
            args: vec![
                "-c".into(),
                format!(
                    "cat > /dev/null; echo run >> '{}'; echo 'ALSA lib: noise' >&2; \
                     echo 'aplay: main:831: audio open error: No such file or directory' >&2; exit 1",
                    runs.display()
                ),
            ],
        };
        let count = || {
            std::fs::read_to_string(&runs)
                .map(|t| t.lines().count())
                .unwrap_or(0)
        };
        let wait_for = |n: usize| {
            let deadline = Instant::now() + Duration::from_secs(20);
            while count() < n {
                assert!(
                    Instant::now() < deadline,
                    "the player ran {} times",
                    count()
                );
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        let mut sink = DeviceSink::spawn(player.clone());
        sink.play(MEDIUM);
        wait_for(1);
        // A respawning loop would have run it dozens of times in this while.
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(count(), 1, "a failed player is not respawned at once");
        sink.play(HIGH);
        wait_for(2);
        drop(sink);
        assert_eq!(count(), 2);

        let playing = start(&player, &tone::cycle(MEDIUM)).unwrap();
        let mut playing = playing;
        let status = playing.child.wait().unwrap();
        let why = playing.failure(&player, status);
        assert!(
            why.ends_with("aplay: main:831: audio open error: No such file or directory"),
            "{why}"
        );
        assert!(why.contains("exit status: 1"), "{why}");
    }

    /// Waits (bounded, for a loaded machine) until `silence` reads `silent`.
    fn wait_silence(silence: &Silence, silent: bool) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while silence.is_silent() != silent {
            assert!(Instant::now() < deadline, "silence stayed {}", !silent);
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// A machine without a sound device is known at start-up, with the player's own words, and
    /// a player that sounds again lifts the silence.
    #[test]
    fn the_start_up_probe_finds_a_player_that_cannot_sound() {
        let dir = tempfile::tempdir().unwrap();
        let broken = dir.path().join("broken");
        let player = Player {
            program: "/bin/sh".into(),
            args: vec![
                "-c".into(),
                format!(
                    "cat > /dev/null; if [ -e '{}' ]; then \
                     echo 'aplay: main:831: audio open error: No such file or directory' >&2; \
                     exit 1; fi",
                    broken.display()
                ),
            ],
        };
        std::fs::write(&broken, "").unwrap();
        let mut sink = DeviceSink::spawn_probed(player.clone());
        let silence = sink.silence();
        wait_silence(&silence, true);
        assert!(
            silence
                .why()
                .unwrap()
                .ends_with("audio open error: No such file or directory"),
            "{:?}",
            silence.why()
        );
        // The device is back: the next cycle to sound to its end lifts the silence.
        std::fs::remove_file(&broken).unwrap();
        sink.play(MEDIUM);
        wait_silence(&silence, false);
        assert_eq!(silence.why(), None);
        drop(sink);

        let working = DeviceSink::spawn_probed(Player {
            program: "/bin/sh".into(),
            args: vec!["-c".into(), "cat > /dev/null".into()],
        });
        let silence = working.silence();
        drop(working); // joins the thread: the probe has run
        assert!(!silence.is_silent());
        let none = Unavailable(Silence::because(NO_PLAYER));
        assert!(none.silence().is_silent());
        assert!(none.describe().contains("NO AUDIBLE WARNING: no aplay"));
        assert!(!open(SoundKind::Null, Path::new("/")).silence().is_silent());
    }

    #[test]
    fn sound_test_writes_both_signals_with_the_wav_sink() {
        let dir = tempfile::tempdir().unwrap();
        let lines = sound_test(SoundKind::Wav, dir.path()).unwrap();
        assert_eq!(lines.len(), 2);
        assert!(
            lines[0].starts_with("medium priority (WARNING): wrote "),
            "{lines:?}"
        );
        assert!(
            lines[1].starts_with("high priority (FAULT, contact): wrote "),
            "{lines:?}"
        );
        let sink = WavFileSink::create(dir.path()).unwrap();
        let tones: Vec<Vec<i16>> = sink
            .files()
            .iter()
            .map(|f| tone::parse_wav(&std::fs::read(f).unwrap()).unwrap().1)
            .collect();
        assert_eq!(tones, [tone::cycle(MEDIUM), tone::cycle(HIGH)]);
        assert!(matches!(
            sound_test(SoundKind::Null, dir.path()),
            Err(SoundTestError::NullSink)
        ));
    }
}
