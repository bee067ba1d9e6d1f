//! A disk that fills up, for real: the kernel refuses the writes past a file size limit
//! (RLIMIT_FSIZE: EFBIG, as a full disk refuses them with ENOSPC, partial writes included). The
//! writer never stops: the samples it cannot write are counted, the file is left readable up to
//! its last complete chunk, and a new file is tried every second.
//!
//! One test in this file: the limit is the whole test process's.

mod common;

use clearance_record::writer::RETRY;
use common::{every_sample_in_a_file_or_counted, feed, settings};
use std::sync::atomic::Ordering;
use std::time::Duration;

const LIMIT: u64 = 64 * 1024;

#[test]
fn a_full_disk_drops_and_counts_every_sample_it_cannot_write_and_the_writer_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    // SAFETY: plain syscalls; the limit applies to this test process only.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
        let mut lim: libc::rlimit = std::mem::zeroed();
        assert_eq!(libc::getrlimit(libc::RLIMIT_FSIZE, &mut lim), 0);
        lim.rlim_cur = LIMIT;
        assert_eq!(libc::setrlimit(libc::RLIMIT_FSIZE, &lim), 0);
    }
    // 2.5 s of samples (at least: each pause is a sleep): at least two tries of a new file.
    let n = 5000;
    let mut errors = std::collections::BTreeSet::new();
    let (report, progress) = feed(
        settings(dir.path(), 0, Duration::ZERO),
        n,
        Duration::from_micros(500),
        |_, p| {
            if p.failed.load(Ordering::Relaxed) {
                errors.insert(p.write_error.load(Ordering::Relaxed));
            }
        },
    );
    assert!(
        errors.contains(&(libc::EFBIG as u32)),
        "the failure and its OS error are in the counters: {errors:?}"
    );
    let dropped = report.dropped[0];
    assert!(dropped > 0, "nothing dropped: the limit was never reached");
    assert!(
        report.files.len() >= 2,
        "{} file(s): no new file after the failure ({RETRY:?})",
        report.files.len()
    );
    assert!(report.files.iter().all(|f| f.bytes <= LIMIT));
    assert!(
        report.files.iter().any(|f| !f.complete),
        "a file left by a failed write"
    );
    let seqs = every_sample_in_a_file_or_counted(&report, &progress, n);
    assert!(seqs.len() > 100, "{} written", seqs.len());
    // Nothing but the recording's files in the folder (a file begun without room is removed).
    let count = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(count, report.files.len());
    assert_eq!(
        progress.files.load(Ordering::Relaxed) as usize,
        report.files.len()
    );
}
