//! The writer thread: takes samples from the queue, writes them as JSON into the current file,
//! derives the 3D scene, closes a chunk every `flush_ms` (and fsyncs it), and rotates to a new
//! file by size or age. All disk work of the recorder happens here, never on the receive loop.

use crate::file::{next_path, FileError, FileOptions, McapFile};
use crate::scene::SceneBuilder;
use crate::topics::{Captured, TopicInfo};
use crossbeam::channel::{Receiver, RecvTimeoutError};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
    pub bytes: u64,
    pub messages: u64,
}

#[derive(Clone, Debug, Default)]
pub struct WriterReport {
    pub files: Vec<WrittenFile>,
    /// Messages written per topic (index into the topics).
    pub written: Vec<u64>,
    pub scenes: u64,
}

struct State {
    settings: WriterSettings,
    topics: Vec<TopicInfo>,
    file: McapFile,
    opened: Instant,
    part: u32,
    report: WriterReport,
    json: Vec<u8>,
    scene_json: Vec<u8>,
}

fn open(
    settings: &WriterSettings,
    topics: &[TopicInfo],
    part: u32,
    previous: Option<&PathBuf>,
) -> Result<McapFile, FileError> {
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
    fn write(&mut self, c: &Captured) -> Result<(), FileError> {
        c.to_json(&mut self.json);
        let topic = c.topic();
        self.file
            .write(topic, c.seq(), c.publish_ns(), &self.json)?;
        self.report.written[topic] += 1;
        if let Some(scene) = &mut self.settings.scene {
            match c {
                Captured::ArmGeometry(g) => scene.on_geometry(g),
                Captured::Clearance(cl) => {
                    if let Some(t) = scene.on_clearance(cl, &mut self.scene_json) {
                        self.file.write_scene(cl.seq, t, &self.scene_json)?;
                        self.report.scenes += 1;
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn rotate_if_due(&mut self) -> Result<(), FileError> {
        let too_big = self.settings.max_bytes > 0 && self.file.size() >= self.settings.max_bytes;
        let too_old =
            !self.settings.max_age.is_zero() && self.opened.elapsed() >= self.settings.max_age;
        if !(too_big || too_old) {
            return Ok(());
        }
        self.part += 1;
        let old_path = self.file.path().to_owned();
        let next = open(&self.settings, &self.topics, self.part, Some(&old_path))?;
        let old = std::mem::replace(&mut self.file, next);
        self.opened = Instant::now();
        let messages = old.messages;
        let bytes = old.finish()?;
        tracing::info!(file = %old_path.display(), bytes, messages, "file finished (rotation)");
        self.report.files.push(WrittenFile {
            path: old_path,
            bytes,
            messages,
        });
        Ok(())
    }
}

/// Run until the queue's senders are gone (the receive loop stopped), then finish the file.
pub fn run(
    queue: Receiver<Captured>,
    topics: Vec<TopicInfo>,
    settings: WriterSettings,
) -> Result<WriterReport, FileError> {
    std::fs::create_dir_all(&settings.dir).map_err(|source| FileError::Io {
        path: settings.dir.clone(),
        source,
    })?;
    let file = open(&settings, &topics, 0, None)?;
    let mut st = State {
        report: WriterReport {
            written: vec![0; topics.len()],
            ..WriterReport::default()
        },
        topics,
        file,
        opened: Instant::now(),
        part: 0,
        json: Vec::with_capacity(4096),
        scene_json: Vec::with_capacity(8192),
        settings,
    };
    let mut next_flush = Instant::now() + st.settings.flush;
    loop {
        let timeout = next_flush.saturating_duration_since(Instant::now());
        match queue.recv_timeout(timeout) {
            Ok(c) => {
                st.write(&c)?;
                while Instant::now() < next_flush {
                    match queue.try_recv() {
                        Ok(c) => st.write(&c)?,
                        Err(_) => break,
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= next_flush {
            st.file.flush(st.settings.fsync)?;
            st.rotate_if_due()?;
            next_flush = Instant::now() + st.settings.flush;
        }
    }
    let path = st.file.path().to_owned();
    let messages = st.file.messages;
    let bytes = st.file.finish()?;
    tracing::info!(file = %path.display(), bytes, messages, "file finished");
    st.report.files.push(WrittenFile {
        path,
        bytes,
        messages,
    });
    Ok(st.report)
}
