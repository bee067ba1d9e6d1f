//! `clearance-alert --sound-test`: both priorities' signals through the configured sink, then exit.

use clearance_alert::tone;
use clearance_alert::{AlarmPriority, AlarmSignal};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_clearance-alert");

#[test]
fn sound_test_writes_the_medium_then_the_high_priority_signal_with_the_wav_sink() {
    let dir = tempfile::tempdir().unwrap();
    let sounds = dir.path().join("sounds");
    let out = Command::new(BIN)
        .args(["--sound", "wav", "--sound-test", "--sound-dir"])
        .arg(&sounds)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("medium priority (WARNING): wrote"),
        "{stdout}"
    );
    assert!(
        stdout.contains("high priority (FAULT, contact): wrote"),
        "{stdout}"
    );
    let medium = std::fs::read(sounds.join("0001-MEDIUM.wav")).unwrap();
    let high = std::fs::read(sounds.join("0002-HIGH.wav")).unwrap();
    assert_eq!(
        tone::parse_wav(&medium).unwrap().1,
        tone::cycle(AlarmSignal::of(AlarmPriority::Medium))
    );
    assert_eq!(
        tone::parse_wav(&high).unwrap().1,
        tone::cycle(AlarmSignal::of(AlarmPriority::High))
    );
}

/// Without a usable device (aplay's "audio open error" on a machine without sound) the test
/// fails with the player's own reason.
#[test]
fn sound_test_says_why_the_device_is_silent() {
    let dir = tempfile::tempdir().unwrap();
    let aplay = dir.path().join("aplay");
    std::fs::write(
        &aplay,
        "#!/bin/sh\ncat > /dev/null\necho 'aplay: main:831: audio open error: No such file or directory' >&2\nexit 1\n",
    )
    .unwrap();
    let mut perms = std::fs::metadata(&aplay).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&aplay, perms).unwrap();
    let out = Command::new(BIN)
        .args(["--sound", "device", "--sound-test"])
        .env("PATH", format!("{}:/usr/bin:/bin", dir.path().display()))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("NO AUDIBLE WARNING"), "{stderr}");
    assert!(stderr.contains("audio open error"), "{stderr}");

    // No player at all: the message says how to install one.
    let empty = tempfile::tempdir().unwrap();
    let out = Command::new(BIN)
        .args(["--sound", "device", "--sound-test"])
        .env("PATH", empty.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("alsa-utils"), "{stderr}");
}
