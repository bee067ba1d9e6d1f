//! RecordStatus: the recorder's own account of what it wrote, published a few times a second on
//! [`crate::services::RECORD_STATUS`] and read by the supervisor, which folds it into the
//! recorder's [`crate::StageHealth`] (`dropped`, `write_error`, the faults `NOT_RECORDING` and
//! `DROPPING`). Not a pipeline topic: no stage reads it, and it never reaches the alert.

use crate::topics::Topic;
use iceoryx2::prelude::*;

/// Room for this many topics in the per-topic counters (index = [`Topic::ALL`] order).
pub const RECORD_TOPICS: usize = 8;
const _: () = assert!(Topic::ALL.len() <= RECORD_TOPICS);

/// `RecordStatus::flags`.
pub mod record_flag {
    /// It cannot write now (disk full, I/O error, its directory cannot be created): every
    /// sample is dropped and counted until a new file can be written (tried every second).
    pub const WRITE_FAILED: u32 = 1 << 0;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::RecordStatus")]
pub struct RecordStatus {
    /// Publications from 1.
    pub seq: u64,
    /// CLOCK_MONOTONIC publish time, ns.
    pub t_ns: u64,
    /// The recorder's process id: the supervisor gives the status to the stage running it.
    pub pid: u32,
    /// [`record_flag`] bits.
    pub flags: u32,
    /// The OS error (errno) of the failed write while [`record_flag::WRITE_FAILED`]; 0 = none,
    /// or an error that is not the OS's.
    pub write_error: u32,
    /// Files begun so far, the current one included.
    pub files: u32,
    /// Bytes the kernel accepted so far, every file.
    pub bytes: u64,
    /// Per topic ([`Topic::ALL`] order): samples taken from the subscriber,
    pub received: [u64; RECORD_TOPICS],
    /// written (in a chunk the kernel accepted whole: readable after a crash),
    pub written: [u64; RECORD_TOPICS],
    /// dropped (its queue was full, or a write failed: received, never in a file),
    pub dropped: [u64; RECORD_TOPICS],
    /// and lost (seqs overwritten in the subscriber buffer before it read them).
    pub lost: [u64; RECORD_TOPICS],
}

impl RecordStatus {
    pub const EMPTY: RecordStatus = RecordStatus {
        seq: 0,
        t_ns: 0,
        pid: 0,
        flags: 0,
        write_error: 0,
        files: 0,
        bytes: 0,
        received: [0; RECORD_TOPICS],
        written: [0; RECORD_TOPICS],
        dropped: [0; RECORD_TOPICS],
        lost: [0; RECORD_TOPICS],
    };

    /// Samples of the pipeline it did not record: dropped plus lost, every topic.
    pub fn not_recorded(&self) -> u64 {
        self.dropped.iter().chain(&self.lost).sum()
    }

    /// Whether it cannot write now.
    pub fn write_failed(&self) -> bool {
        self.flags & record_flag::WRITE_FAILED != 0
    }

    /// The counters of `topic`: (received, written, dropped, lost).
    pub fn topic(&self, topic: Topic) -> (u64, u64, u64, u64) {
        let i = Topic::ALL.iter().position(|&t| t == topic).unwrap_or(0);
        (
            self.received[i],
            self.written[i],
            self.dropped[i],
            self.lost[i],
        )
    }
}
