//! What the writer tests share: a sample, the writer's settings, and feeding the writer thread
//! like the receive loop does.

#![allow(dead_code)] // each test file uses its part

use clearance_messages::{ArmState, SourceKind};
use clearance_record::file::FileOptions;
use clearance_record::topics::{topics, Captured};
use clearance_record::writer::{run_with, Progress, WriterReport, WriterSettings};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

pub fn sample(seq: u64) -> ArmState {
    let mut s = ArmState::empty(seq, SourceKind::Mock);
    s.q = std::array::from_fn(|j| 0.001 * seq as f64 + 0.1 * j as f64);
    s.dq = [0.0; 28];
    s.t_acquired_ns = 1_000_000 * seq;
    s.stamps.acquire_ns = 1_000_000 * seq + 5;
    s.validate(true);
    s
}

/// 16 KiB lz4 chunks, closed every 5 ms, no fsync, no scene.
pub fn settings(dir: &Path, max_bytes: u64, max_age: Duration) -> WriterSettings {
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

/// Feeds ArmStates 1..=n, `pause` apart, to a writer thread with `settings`; `between(seq, its
/// counters)` runs after each. The writer's report and its counters.
pub fn feed(
    settings: WriterSettings,
    n: u64,
    pause: Duration,
    mut between: impl FnMut(u64, &Progress),
) -> (WriterReport, Arc<Progress>) {
    let (tx, rx) = crossbeam::channel::bounded(4096);
    let progress = Arc::new(Progress::default());
    let writer = std::thread::spawn({
        let progress = progress.clone();
        move || run_with(rx, topics(), settings, progress)
    });
    for seq in 1..=n {
        tx.send(Captured::ArmState(sample(seq))).unwrap();
        between(seq, &progress);
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
    }
    drop(tx);
    (writer.join().unwrap(), progress)
}

/// The seqs in the report's files (read back, cut files up to their last chunk), checked: none
/// twice, in order, and with the dropped ones exactly the samples fed (1..=n), so that no
/// sample is lost without being counted; the writer's counters agree with its report.
pub fn every_sample_in_a_file_or_counted(
    report: &WriterReport,
    progress: &Progress,
    n: u64,
) -> Vec<u64> {
    use std::sync::atomic::Ordering;
    let mut seqs = Vec::new();
    for f in &report.files {
        let (samples, _) =
            clearance_record::read::read_arm_states(&f.path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(samples.len() as u64, f.messages, "{}", f.path.display());
        seqs.extend(samples.iter().map(|s| s.state.seq));
    }
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order, none twice");
    let (written, dropped) = (report.written[0], report.dropped[0]);
    assert_eq!(seqs.len() as u64, written, "written = what the files hold");
    assert_eq!(
        written + dropped,
        n,
        "every sample written or counted dropped"
    );
    assert_eq!(progress.written[0].load(Ordering::Relaxed), written);
    assert_eq!(progress.dropped[0].load(Ordering::Relaxed), dropped);
    seqs
}
