//! The writer thread: takes samples from the queue, writes them as JSON into the current file,
//! derives the 3D scene, closes a chunk every `flush_ms` (and fsyncs it), and rotates to a new
//! file by size or age. All disk work of the recorder happens here, never on the receive loop.
//!
//! A write that fails (the disk is full, an I/O error, a directory that cannot be created) never
//! ends the recorder: the file is left as a crash leaves it (readable up to its last complete
//! chunk), and from then on every sample is dropped and counted until a new file can be begun,
//! tried every [`RETRY`]. A sample counts as written once the chunk holding it reached the
//! kernel whole ([`McapFile::chunks`]); the samples of a chunk that did not are counted dropped,
//! so that every sample received is either in a file or counted ([`Progress`]).

use crate::file::{next_path, FileError, FileOptions, McapFile};
use crate::scene::SceneBuilder;
use crate::topics::{Captured, TopicInfo};
use clearance_messages::RECORD_TOPICS;
use crossbeam::channel::{Receiver, RecvTimeoutError};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a recorder that cannot write tries a new file.
pub const RETRY: Duration = Duration::from_secs(1);

pub struct WriterSettings {
    pub dir: PathBuf,
    pub prefix: String,
    pub options: FileOptions,
    pub flush: Duration,
    pub fsync: bool,
    /// Rotate past this many bytes (0: never).
    pub max_bytes: u64,
    /// Rotate after this long (zero: never).
    pub max_age: Duration,
    pub scene: Option<SceneBuilder>,
}

/// One file the writer produced.
#[derive(Clone, Debug)]
pub struct WrittenFile {
    pub path: PathBuf,
    /// Bytes the kernel accepted.
    pub bytes: u64,
    /// Messages in it (in chunks that reached it whole), the scene's included.
    pub messages: u64,
    /// Finished with its summary and footer; false: left by a failed write, readable up to its
    /// last complete chunk.
    pub complete: bool,
}

#[derive(Clone, Debug, Default)]
pub struct WriterReport {
    pub files: Vec<WrittenFile>,
    /// Messages written per topic (index into the topics).
    pub written: Vec<u64>,
    /// Messages dropped per topic because a write failed (or no file could be begun).
    pub dropped: Vec<u64>,
    pub scenes: u64,
}

/// The writer's counters as they go, for the recorder's status (read by the receive loop).
#[derive(Debug, Default)]
pub struct Progress {
    /// Per topic (index into the topics): in a file,
    pub written: [AtomicU64; RECORD_TOPICS],
    /// dropped because a write failed.
    pub dropped: [AtomicU64; RECORD_TOPICS],
    /// Bytes the kernel accepted, every file.
    pub bytes: AtomicU64,
    /// Files begun.
    pub files: AtomicU32,
    /// It cannot write now.
    pub failed: AtomicBool,
    /// The OS error of the failure, 0 = none or not an OS error.
    pub write_error: AtomicU32,
}

struct Open {
    file: McapFile,
    opened: Instant,
    /// Messages of this file in chunks the kernel accepted.
    committed: u64,
}

struct State {
    settings: WriterSettings,
    topics: Vec<TopicInfo>,
    /// None: the last write failed; the next file is tried at `retry_at`.
    sink: Option<Open>,
    retry_at: Instant,
    /// The failure in force (logged when it starts and when it changes).
    failure: Option<String>,
    failed_since: Option<Instant>,
    /// Files begun so far; the next one's part number.
    parts: u32,
    previous: Option<PathBuf>,
    /// Per topic: written into the open chunk, not yet in the file.
    pending: Vec<u64>,
    pending_scenes: u64,
    /// Bytes of the files done with.
    done_bytes: u64,
    report: WriterReport,
    progress: Arc<Progress>,
    json: Vec<u8>,
    scene_json: Vec<u8>,
}

fn open(
    settings: &WriterSettings,
    topics: &[TopicInfo],
    part: u32,
    previous: Option<&PathBuf>,
) -> Result<McapFile, FileError> {
    std::fs::create_dir_all(&settings.dir).map_err(|source| FileError::Io {
        path: settings.dir.clone(),
        source,
    })?;
    let path = next_path(&settings.dir, &settings.prefix, part);
    let mut options = settings.options.clone();
    options.metadata.insert("part".into(), part.to_string());
    if let Some(p) = previous {
        options.metadata.insert(
            "previous_file".into(),
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        );
    }
    options.metadata.insert(
        "realtime_minus_monotonic_ns".into(),
        crate::clock::realtime_minus_monotonic_ns().to_string(),
    );
    let file = McapFile::create(&path, topics, &options)?;
    tracing::info!(file = %path.display(), part, "recording to a new file");
    Ok(file)
}

impl State {
    /// Begin the next file; on failure the writer stays failed (and retries later).
    fn begin_file(&mut self) -> bool {
        match open(
            &self.settings,
            &self.topics,
            self.parts,
            self.previous.as_ref(),
        ) {
            Ok(file) => {
                self.parts += 1;
                self.progress.files.store(self.parts, Ordering::Relaxed);
                self.sink = Some(Open {
                    file,
                    opened: Instant::now(),
                    committed: 0,
                });
                if let Some(since) = self.failed_since.take() {
                    let dropped: u64 = self.report.dropped.iter().sum();
                    tracing::warn!(
                        after_s = since.elapsed().as_secs_f64(),
                        dropped_so_far = dropped,
                        "recording again"
                    );
                }
                self.failure = None;
                self.progress.failed.store(false, Ordering::Relaxed);
                self.progress.write_error.store(0, Ordering::Relaxed);
                self.publish_bytes();
                true
            }
            Err(e) => {
                self.fail(e);
                false
            }
        }
    }

    fn publish_bytes(&self) {
        let current = self.sink.as_ref().map_or(0, |o| o.file.size());
        self.progress
            .bytes
            .store(self.done_bytes + current, Ordering::Relaxed);
    }

    /// The open chunk reached the file: its samples are written.
    fn commit(&mut self) {
        let mut n = self.pending_scenes;
        for (i, p) in self.pending.iter_mut().enumerate() {
            if *p > 0 {
                self.report.written[i] += *p;
                self.progress.written[i].fetch_add(*p, Ordering::Relaxed);
                n += *p;
                *p = 0;
            }
        }
        self.report.scenes += self.pending_scenes;
        self.pending_scenes = 0;
        if let Some(o) = &mut self.sink {
            o.committed += n;
        }
        self.publish_bytes();
    }

    fn drop_one(&mut self, topic: usize) {
        self.report.dropped[topic] += 1;
        self.progress.dropped[topic].fetch_add(1, Ordering::Relaxed);
    }

    /// A write failed: the open chunk's samples are dropped, the file is left as a crash
    /// leaves it, and every sample is dropped until the next file can be begun.
    fn fail(&mut self, e: FileError) {
        for i in 0..self.pending.len() {
            let p = std::mem::take(&mut self.pending[i]);
            self.report.dropped[i] += p;
            self.progress.dropped[i].fetch_add(p, Ordering::Relaxed);
        }
        self.pending_scenes = 0;
        if let Some(o) = self.sink.take() {
            let path = o.file.path().to_owned();
            let bytes = o.file.size();
            self.done_bytes += bytes;
            self.report.files.push(WrittenFile {
                path: path.clone(),
                bytes,
                messages: o.committed,
                complete: false,
            });
            self.previous = Some(path);
            // Dropping it tries its summary once more; a failed writer writes nothing.
            drop(o);
        }
        self.progress
            .write_error
            .store(e.os_error().unwrap_or(0) as u32, Ordering::Relaxed);
        self.progress.failed.store(true, Ordering::Relaxed);
        let text = e.to_string();
        if self.failure.is_none() {
            tracing::error!(
                error = %text,
                "cannot write the recording: every sample is dropped and counted until a new file can be written (tried every second)"
            );
        } else if self.failure.as_deref() != Some(text.as_str()) {
            tracing::warn!(error = %text, "still cannot write the recording");
        }
        self.failure = Some(text);
        self.failed_since.get_or_insert_with(Instant::now);
        self.retry_at = Instant::now() + RETRY;
        self.publish_bytes();
    }

    fn write(&mut self, c: &Captured) {
        let topic = c.topic();
        let Some(o) = &mut self.sink else {
            self.drop_one(topic);
            return;
        };
        c.to_json(&mut self.json);
        let before = o.file.chunks();
        let r = o.file.write(topic, c.seq(), c.publish_ns(), &self.json);
        // A chunk finished by this call holds every sample before this one.
        let chunk_done = o.file.chunks() > before;
        if chunk_done {
            self.commit();
        }
        if let Err(e) = r {
            self.fail(e);
            self.drop_one(topic);
            return;
        }
        self.pending[topic] += 1;
        let Some(scene) = &mut self.settings.scene else {
            return;
        };
        let t = match c {
            Captured::ArmGeometry(g) => {
                scene.on_geometry(g);
                None
            }
            Captured::Clearance(cl) => scene
                .on_clearance(cl, &mut self.scene_json)
                .map(|t| (cl.seq, t)),
            _ => None,
        };
        let Some((seq, t)) = t else {
            return;
        };
        let Some(o) = &mut self.sink else {
            return;
        };
        let before = o.file.chunks();
        let r = o.file.write_scene(seq, t, &self.scene_json);
        if o.file.chunks() > before {
            self.commit();
        }
        match r {
            Ok(()) => self.pending_scenes += 1,
            Err(e) => self.fail(e),
        }
    }

    /// The flush period: close the open chunk (and fsync), rotate when due; or, failed, try
    /// the next file when its time has come.
    fn flush(&mut self) {
        if self.sink.is_none() {
            if Instant::now() >= self.retry_at {
                self.begin_file();
            }
        } else if self.close_chunk(self.settings.fsync) {
            self.rotate_if_due();
        }
    }

    /// Write the open chunk into the file (and fsync); whether that worked.
    fn close_chunk(&mut self, fsync: bool) -> bool {
        let Some(o) = &mut self.sink else {
            return false;
        };
        let before = o.file.chunks();
        let r = o.file.flush(fsync);
        if o.file.chunks() > before {
            self.commit();
        }
        match r {
            Ok(()) => true,
            Err(e) => {
                self.fail(e);
                false
            }
        }
    }

    fn rotate_if_due(&mut self) {
        let Some(o) = &self.sink else {
            return;
        };
        let too_big = self.settings.max_bytes > 0 && o.file.size() >= self.settings.max_bytes;
        let too_old =
            !self.settings.max_age.is_zero() && o.opened.elapsed() >= self.settings.max_age;
        if !(too_big || too_old) {
            return;
        }
        let old_path = o.file.path().to_owned();
        // The next file first: if it cannot be begun, the current one goes on (nothing lost).
        let next = match open(&self.settings, &self.topics, self.parts, Some(&old_path)) {
            Ok(f) => f,
            Err(e) => {
                tracing::warn!(error = %e, "cannot begin the next file: the current one goes on");
                return;
            }
        };
        self.parts += 1;
        self.progress.files.store(self.parts, Ordering::Relaxed);
        let old = self.sink.replace(Open {
            file: next,
            opened: Instant::now(),
            committed: 0,
        });
        if let Some(old) = old {
            // Just flushed: nothing is pending; finishing adds the summary and footer.
            self.finish_file(old);
        }
        self.previous = Some(old_path);
        self.publish_bytes();
    }

    /// Summary and footer of a file whose samples are all in complete chunks.
    fn finish_file(&mut self, o: Open) {
        let path = o.file.path().to_owned();
        let accepted = o.file.accepted();
        let messages = o.committed;
        let complete = match o.file.finish() {
            Ok(_) => true,
            Err(e) => {
                tracing::warn!(error = %e, "cannot finish the file: it reads like one cut by a crash, up to its last chunk");
                false
            }
        };
        let bytes = accepted.bytes();
        self.done_bytes += bytes;
        tracing::info!(file = %path.display(), bytes, messages, complete, "file finished");
        self.report.files.push(WrittenFile {
            path,
            bytes,
            messages,
            complete,
        });
    }

    /// The end: the open chunk and the file finished.
    fn finish(mut self) -> WriterReport {
        if self.close_chunk(false) {
            if let Some(o) = self.sink.take() {
                self.finish_file(o);
            }
        }
        self.publish_bytes();
        self.report
    }
}

/// Run until the queue's senders are gone (the receive loop stopped), then finish the file.
pub fn run(
    queue: Receiver<Captured>,
    topics: Vec<TopicInfo>,
    settings: WriterSettings,
) -> WriterReport {
    run_with(queue, topics, settings, Arc::default())
}

/// [`run`], with its counters in `progress` as it goes.
pub fn run_with(
    queue: Receiver<Captured>,
    topics: Vec<TopicInfo>,
    settings: WriterSettings,
    progress: Arc<Progress>,
) -> WriterReport {
    assert!(
        topics.len() <= RECORD_TOPICS,
        "more topics than RecordStatus holds"
    );
    let n = topics.len();
    let mut st = State {
        report: WriterReport {
            written: vec![0; n],
            dropped: vec![0; n],
            ..WriterReport::default()
        },
        pending: vec![0; n],
        pending_scenes: 0,
        topics,
        sink: None,
        retry_at: Instant::now(),
        failure: None,
        failed_since: None,
        parts: 0,
        previous: None,
        done_bytes: 0,
        progress,
        json: Vec::with_capacity(4096),
        scene_json: Vec::with_capacity(8192),
        settings,
    };
    st.begin_file();
    let mut next_flush = Instant::now() + st.settings.flush;
    loop {
        let timeout = next_flush.saturating_duration_since(Instant::now());
        match queue.recv_timeout(timeout) {
            Ok(c) => {
                st.write(&c);
                while Instant::now() < next_flush {
                    match queue.try_recv() {
                        Ok(c) => st.write(&c),
                        Err(_) => break,
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= next_flush {
            st.flush();
            next_flush = Instant::now() + st.settings.flush;
        }
    }
    st.finish()
}
