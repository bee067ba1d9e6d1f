//! Rotation by size and by age: the writer thread fed like the receive loop feeds it; every
//! file complete and readable on its own, every sample in exactly one file, in order.

use clearance_messages::{ArmState, SourceKind};
use clearance_record::file::FileOptions;
use clearance_record::read::{read_arm_states, Ending};
use clearance_record::topics::{topics, Captured};
use clearance_record::writer::{run, WriterSettings};
use std::path::Path;
use std::time::Duration;

fn sample(seq: u64) -> ArmState {
    let mut s = ArmState::empty(seq, SourceKind::Mock);
    s.q = std::array::from_fn(|j| 0.001 * seq as f64 + 0.1 * j as f64);
    s.dq = [0.0; 14];
    s.t_acquired_ns = 1_000_000 * seq;
    s.stamps.acquire_ns = 1_000_000 * seq + 5;
    s.validate(true);
    s
}

fn settings(dir: &Path, max_bytes: u64, max_age: Duration) -> WriterSettings {
    WriterSettings {
        dir: dir.to_owned(),
        prefix: "rotation".into(),
        options: FileOptions {
            compress: true,
            chunk_bytes: 16 * 1024,
            attachments: Vec::new(),
            metadata: Default::default(),
            scene: false,
        },
        flush: Duration::from_millis(5),
        fsync: false,
        max_bytes,
        max_age,
        scene: None,
    }
}

/// Feeds `n` ArmStates, `pause` apart, and returns the seqs of every file, in file order.
fn record(dir: &Path, n: u64, pause: Duration, max_bytes: u64, max_age: Duration) -> Vec<Vec<u64>> {
    let (tx, rx) = crossbeam::channel::bounded(4096);
    let writer = std::thread::spawn({
        let s = settings(dir, max_bytes, max_age);
        move || run(rx, topics(), s)
    });
    for seq in 1..=n {
        tx.send(Captured::ArmState(sample(seq))).unwrap();
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
    }
    drop(tx);
    let report = writer.join().unwrap().unwrap();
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
