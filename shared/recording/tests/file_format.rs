//! The file format without processes: write, read back, cut short, damage.

use clearance_messages::Payload;
use clearance_messages::{ArmState, SourceKind};
use clearance_recording::file::{FileOptions, McapFile};
use clearance_recording::read::{for_each_message, read_arm_states, Ending, ReadError};
use clearance_recording::summary::summarize;
use clearance_recording::topics::{topics, Recorded};
use std::path::Path;

fn sample(seq: u64) -> ArmState {
    let mut s = ArmState::empty(seq, SourceKind::Mock);
    // Two arms: 14 joints (the others are not recorded).
    s.q[..14].copy_from_slice(&std::array::from_fn::<f64, 14, _>(|j| {
        0.01 * seq as f64 + 0.1 * j as f64 / 3.0
    }));
    s.dq[..14].copy_from_slice(&[0.0; 14]);
    s.t_acquired_ns = 1_000_000 * seq;
    s.stamps.acquire_ns = 1_000_000 * seq + 5;
    s.validate(true);
    s
}

fn options() -> FileOptions {
    FileOptions {
        compress: true,
        chunk_bytes: 16 * 1024,
        attachments: vec![(
            "pipeline.toml".into(),
            "application/toml".into(),
            b"[record]\n".to_vec(),
        )],
        metadata: [("k".to_string(), "v".to_string())].into(),
        scene: true,
    }
}

/// Writes `n` ArmStates; `finish` false leaves the file as a kill -9 would (after a flush).
fn write(path: &Path, n: u64, finish: bool) {
    let mut f = McapFile::create(path, &topics(), &options()).unwrap();
    let mut buf = Vec::new();
    for seq in 1..=n {
        let s = sample(seq);
        s.to_json(&mut buf);
        f.write(0, seq, s.publish_ns(), &buf).unwrap();
    }
    f.flush(false).unwrap();
    if finish {
        f.finish().unwrap();
    } else {
        std::mem::forget(f);
    }
}

#[test]
fn round_trip_counts_and_replay_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    write(&path, 2000, true);
    let (samples, ending) = read_arm_states(&path).unwrap();
    assert_eq!(ending, Ending::Complete);
    assert_eq!(samples.len(), 2000);
    for (i, r) in samples.iter().enumerate() {
        let orig = sample(i as u64 + 1);
        let bits = |q: &[f64]| q[..14].iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.state.q), bits(&orig.q));
        assert_eq!(r.t_receive_ns, orig.t_acquired_ns);
        assert_eq!(r.state.flags, orig.flags);
    }
    let s = summarize(&path).unwrap();
    assert!(s.complete);
    assert_eq!(s.topics.len(), 1);
    assert_eq!(s.topics[0].messages, 2000);
    assert_eq!(
        (s.topics[0].first_seq, s.topics[0].last_seq),
        (Some(1), Some(2000))
    );
    assert_eq!(s.topics[0].missing_seqs, 0);
    assert_eq!(s.topics[0].log_time_reversals, 0);
    // A file that exists is never overwritten.
    assert!(McapFile::create(&path, &topics(), &options()).is_err());
}

/// Where each Chunk record ends (MCAP: 8 magic bytes, then records of opcode u8, length u64
/// LE, content; a Chunk is opcode 0x06).
fn chunk_ends(bytes: &[u8]) -> Vec<usize> {
    let mut ends = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let end = pos + 9 + len;
        if bytes[pos] == 0x06 && end <= bytes.len() {
            ends.push(end);
        }
        pos = end;
    }
    ends
}

#[test]
fn a_file_left_by_a_crash_reads_up_to_its_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash.mcap");
    write(&path, 3000, false);
    let (samples, ending) = read_arm_states(&path).unwrap();
    assert_eq!(ending, Ending::Truncated);
    assert_eq!(samples.len(), 3000, "everything flushed is readable");

    // Cut anywhere: never a panic, always a prefix of the samples, always "truncated", and
    // exactly the samples of the chunks before the cut (none of the chunk it cuts).
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    let ends = chunk_ends(&bytes);
    assert!(ends.len() > 10, "{} chunks", ends.len());
    let read_to = |len: usize| {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        read_arm_states(&cut)
    };
    let mut last = 0;
    for len in (0..bytes.len()).step_by(bytes.len() / 37 + 1) {
        match read_to(len) {
            Ok((s, e)) => {
                assert_eq!(e, Ending::Truncated, "cut at {len}");
                assert!(s.len() >= last, "cut at {len}");
                last = s.len();
                let whole = ends.iter().copied().filter(|&e| e <= len).max();
                if let Some(end) = whole.filter(|&e| e < len) {
                    let (before, _) = read_to(end).unwrap();
                    assert_eq!(
                        s.len(),
                        before.len(),
                        "cut at {len}: a message of a cut chunk"
                    );
                }
                for (i, r) in s.iter().enumerate() {
                    assert_eq!(r.state.seq, i as u64 + 1);
                }
            }
            Err(e) => {
                let m = e.to_string();
                assert!(m.contains("cut.mcap"), "{m}");
                assert!(len < 16, "cut at {len}: {m}");
            }
        }
    }
}

#[test]
fn damaged_and_foreign_files_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("good.mcap");
    write(&path, 3000, true);
    let mut bytes = std::fs::read(&path).unwrap();
    // 64 bytes in the middle of the chunk nearest the file's middle (its compressed records:
    // damage between two chunks, in a message index, is not read by a linear reader at all).
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a complete file");
    let chunk = summary
        .chunk_indexes
        .iter()
        .min_by_key(|c| {
            (c.chunk_start_offset + c.chunk_length / 2).abs_diff(bytes.len() as u64 / 2)
        })
        .expect("chunks");
    let mid = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    assert!(chunk.chunk_length > 1000, "{chunk:?}");
    for b in &mut bytes[mid - 32..mid + 32] {
        *b ^= 0x5a;
    }
    let bad = dir.path().join("damaged.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let e = read_arm_states(&bad).unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("damaged.mcap") && m.contains("damaged after"),
        "{m}"
    );
    assert!(
        matches!(e, ReadError::Damaged { .. } | ReadError::Message { .. }),
        "{e:?}"
    );

    // A flipped bit anywhere (a bad length field included) is an answer, never an abort.
    let good = std::fs::read(&path).unwrap();
    for k in 1..60 {
        let mut b = good.clone();
        let at = k * good.len() / 60;
        b[at] ^= 0x40;
        std::fs::write(&bad, &b).unwrap();
        let _ = read_arm_states(&bad);
    }

    let foreign = dir.path().join("notes.mcap");
    std::fs::write(&foreign, b"seq,t_receive_ns\n1,2\n").unwrap();
    let m = for_each_message(&foreign, |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("notes.mcap") && m.contains("not an MCAP file"),
        "{m}"
    );

    let missing = dir.path().join("missing.mcap");
    let m = summarize(&missing).unwrap_err().to_string();
    assert!(m.contains("missing.mcap"), "{m}");
}
