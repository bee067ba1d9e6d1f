//! A folder the recorder cannot create (its parent is a file: refused to root too): the writer
//! starts all the same, counts every sample as dropped, and records from the moment the folder
//! can be made (tried every second).

mod common;

use common::{every_sample_in_a_file_or_counted, feed, settings};
use std::sync::atomic::Ordering;
use std::time::Duration;

#[test]
fn a_folder_that_cannot_be_made_drops_and_counts_until_it_can() {
    let tmp = tempfile::tempdir().unwrap();
    let parent = tmp.path().join("not-a-folder");
    std::fs::write(&parent, b"a file where the folder's parent should be").unwrap();
    let dir = parent.join("recordings");
    let n = 3000;
    let mut failed_before_the_fix = None;
    let mut fixed = false;
    let (report, progress) = feed(
        settings(&dir, 0, Duration::ZERO),
        n,
        Duration::from_micros(500),
        |seq, p| {
            if !fixed && p.failed.load(Ordering::Relaxed) {
                failed_before_the_fix = Some(p.write_error.load(Ordering::Relaxed));
            }
            // A quarter in: the folder can be made from now on.
            if seq == n / 4 && !fixed {
                std::fs::remove_file(&parent).unwrap();
                fixed = true;
            }
        },
    );
    assert_eq!(failed_before_the_fix, Some(libc::ENOTDIR as u32));
    assert!(!progress.failed.load(Ordering::Relaxed), "writing again");
    assert_eq!(report.files.len(), 1);
    assert!(report.files[0].complete);
    assert!(report.dropped[0] > 0, "{:?}", report.dropped);
    let seqs = every_sample_in_a_file_or_counted(&report, &progress, n);
    // What was dropped is the start; from the first sample it could write, every one.
    let first = seqs[0];
    assert_eq!(seqs, (first..=n).collect::<Vec<_>>());
    assert_eq!(report.dropped[0], first - 1);
}
