//! Rotation by size and by age: the writer thread fed like the receive loop feeds it; every
//! file complete and readable on its own, every sample in exactly one file, in order.

mod common;

use clearance_record::read::{read_arm_states, Ending};
use common::{feed, settings};
use std::path::Path;
use std::time::Duration;

/// Feeds `n` ArmStates, `pause` apart, and returns the seqs of every file, in file order.
fn record(dir: &Path, n: u64, pause: Duration, max_bytes: u64, max_age: Duration) -> Vec<Vec<u64>> {
    let (report, _) = feed(settings(dir, max_bytes, max_age), n, pause, |_, _| {});
    let written: u64 = report.written.iter().sum();
    assert_eq!(written, n, "every sample written");
    report
        .files
        .iter()
        .map(|f| {
            let (samples, ending) = read_arm_states(&f.path).unwrap();
            assert_eq!(
                ending,
                Ending::Complete,
                "{} is not complete",
                f.path.display()
            );
            assert_eq!(samples.len() as u64, f.messages);
            samples.iter().map(|s| s.state.seq).collect()
        })
        .collect()
}

#[test]
fn rotation_by_size_keeps_every_sample_once_and_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let files = record(
        dir.path(),
        20_000,
        Duration::ZERO,
        256 * 1024,
        Duration::ZERO,
    );
    assert!(files.len() >= 3, "{} files: no rotation", files.len());
    let all: Vec<u64> = files.concat();
    assert_eq!(all, (1..=20_000).collect::<Vec<_>>());
    let count = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(count, files.len(), "one file per part, nothing else");
}

#[test]
fn rotation_by_age_starts_a_new_file_after_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    // 400 samples 1 ms apart (at least 0.4 s) with files of at most 100 ms.
    let files = record(
        dir.path(),
        400,
        Duration::from_millis(1),
        0,
        Duration::from_millis(100),
    );
    assert!(files.len() >= 3, "{} files: no rotation", files.len());
    assert_eq!(files.concat(), (1..=400).collect::<Vec<_>>());
}
