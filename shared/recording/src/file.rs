//! One MCAP file: a channel per topic with its JSON Schema, the attachments and metadata, and
//! chunked, lz4-compressed messages.
//!
//! Crash safety: chunks are built in memory (the writer never seeks back to patch a chunk
//! header) and written whole, with [`McapFile::flush`] closing the open chunk on a short period.
//! After a kill -9 the file ends after the last complete chunk (or in the middle of the one
//! being written): any MCAP reader that tolerates a missing footer, ours included
//! ([`crate::read`]), reads every message up to there. With `fsync`, each flush is also on the
//! disk, so a power cut loses at most one flush period.

use crate::topics::TopicInfo;
use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use mcap::{Attachment, Compression, WriteOptions, Writer};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("recording {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("recording {path}: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
}

impl FileError {
    /// The OS error (errno) behind it, if it is one (28: no space left on the device).
    pub fn os_error(&self) -> Option<i32> {
        match self {
            FileError::Io { source, .. } => source.raw_os_error(),
            FileError::Mcap {
                source: mcap::McapError::Io(e),
                ..
            } => e.raw_os_error(),
            FileError::Mcap { .. } => None,
        }
    }
}

/// What the kernel accepted of a file so far, counted as the bytes pass: the bytes, and the
/// Chunk records that reached it whole (a reader reads their messages, also after a crash).
#[derive(Debug, Default)]
pub struct Accepted {
    bytes: AtomicU64,
    chunks: AtomicU64,
}

impl Accepted {
    pub fn bytes(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    pub fn chunks(&self) -> u64 {
        self.chunks.load(Ordering::Relaxed)
    }
}

/// The file under the MCAP writer: passes every write through and follows the record stream
/// (8 magic bytes, then records of opcode u8, length u64 LE, content) to count what was
/// accepted, so that a sample counts as written only once its chunk is in the file whole.
struct Tracked {
    file: File,
    accepted: Arc<Accepted>,
    /// Magic bytes still to pass.
    magic_left: usize,
    /// The record header being read (opcode + length).
    header: [u8; 9],
    header_len: usize,
    opcode: u8,
    content_left: u64,
    /// After the footer (the end magic follows): nothing more to follow.
    done: bool,
}

const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;

impl Tracked {
    fn new(file: File) -> Self {
        Tracked {
            file,
            accepted: Arc::default(),
            magic_left: mcap::MAGIC.len(),
            header: [0; 9],
            header_len: 0,
            opcode: 0,
            content_left: 0,
            done: false,
        }
    }

    fn follow(&mut self, mut bytes: &[u8]) {
        self.accepted
            .bytes
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        while !bytes.is_empty() && !self.done {
            if self.magic_left > 0 {
                let n = self.magic_left.min(bytes.len());
                self.magic_left -= n;
                bytes = &bytes[n..];
            } else if self.content_left > 0 {
                let n = self.content_left.min(bytes.len() as u64);
                self.content_left -= n;
                bytes = &bytes[n as usize..];
                if self.content_left == 0 {
                    self.record_done();
                }
            } else {
                let n = (9 - self.header_len).min(bytes.len());
                self.header[self.header_len..self.header_len + n].copy_from_slice(&bytes[..n]);
                self.header_len += n;
                bytes = &bytes[n..];
                if self.header_len == 9 {
                    self.header_len = 0;
                    self.opcode = self.header[0];
                    let mut len = [0u8; 8];
                    len.copy_from_slice(&self.header[1..]);
                    self.content_left = u64::from_le_bytes(len);
                    if self.content_left == 0 {
                        self.record_done();
                    }
                }
            }
        }
    }

    fn record_done(&mut self) {
        match self.opcode {
            OP_CHUNK => {
                self.accepted.chunks.fetch_add(1, Ordering::Relaxed);
            }
            OP_FOOTER => self.done = true,
            _ => {}
        }
    }
}

impl Write for Tracked {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.follow(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// What every file of a run carries besides the messages.
#[derive(Clone, Debug, Default)]
pub struct FileOptions {
    /// lz4 when true, uncompressed chunks otherwise.
    pub compress: bool,
    /// Target uncompressed chunk size, bytes.
    pub chunk_bytes: u64,
    /// (name, media type, bytes), e.g. the pipeline config and the model card.
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// One metadata record named "clearance".
    pub metadata: BTreeMap<String, String>,
    /// Add the derived 3D scene channel.
    pub scene: bool,
}

pub struct McapFile {
    path: PathBuf,
    writer: Writer<NoSeek<Tracked>>,
    /// A second handle on the file for fsync.
    handle: File,
    accepted: Arc<Accepted>,
    channels: Vec<u16>,
    scene_channel: Option<u16>,
    pub messages: u64,
}

impl McapFile {
    /// Create `path` (never overwriting: an existing file is an error) with one channel per
    /// topic, in order. A file this call created but could not write its start into (the disk
    /// is full) is removed again.
    pub fn create(
        path: &Path,
        topics: &[TopicInfo],
        opts: &FileOptions,
    ) -> Result<Self, FileError> {
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|source| FileError::Io {
                path: path.to_owned(),
                source,
            })?;
        let created = Self::start(path, file, topics, opts);
        if created.is_err() {
            let _ = std::fs::remove_file(path);
        }
        created
    }

    fn start(
        path: &Path,
        file: File,
        topics: &[TopicInfo],
        opts: &FileOptions,
    ) -> Result<Self, FileError> {
        let io = |source| FileError::Io {
            path: path.to_owned(),
            source,
        };
        let mc = |source| FileError::Mcap {
            path: path.to_owned(),
            source,
        };
        let handle = file.try_clone().map_err(io)?;
        let tracked = Tracked::new(file);
        let accepted = tracked.accepted.clone();
        let options = WriteOptions::new()
            .compression(opts.compress.then_some(Compression::Lz4))
            .chunk_size(Some(opts.chunk_bytes.max(4096)))
            .disable_seeking(true)
            .profile("")
            .library(format!("clearance-record {}", env!("CARGO_PKG_VERSION")));
        let mut writer = options.create(NoSeek::new(tracked)).map_err(mc)?;
        let mut channels = Vec::with_capacity(topics.len());
        for t in topics {
            let schema = writer
                .add_schema(t.schema_name, "jsonschema", t.schema.as_bytes())
                .map_err(mc)?;
            channels.push(
                writer
                    .add_channel(schema, t.service, "json", &BTreeMap::new())
                    .map_err(mc)?,
            );
        }
        let scene_channel = if opts.scene {
            let schema = writer
                .add_schema(
                    crate::scene::SCHEMA_NAME,
                    "jsonschema",
                    crate::scene::schema().as_bytes(),
                )
                .map_err(mc)?;
            Some(
                writer
                    .add_channel(schema, crate::topics::SCENE_TOPIC, "json", &BTreeMap::new())
                    .map_err(mc)?,
            )
        } else {
            None
        };
        let now = crate::clock::realtime_ns();
        for (name, media_type, data) in &opts.attachments {
            writer
                .attach(&Attachment {
                    log_time: 0,
                    create_time: now,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: std::borrow::Cow::Borrowed(data),
                })
                .map_err(mc)?;
        }
        if !opts.metadata.is_empty() {
            writer
                .write_metadata(&Metadata {
                    name: "clearance".into(),
                    metadata: opts.metadata.clone(),
                })
                .map_err(mc)?;
        }
        // Header, schemas and channels on disk before the first message.
        writer.flush().map_err(mc)?;
        Ok(McapFile {
            path: path.to_owned(),
            writer,
            handle,
            accepted,
            channels,
            scene_channel,
            messages: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Append one message of topic `topic` (index into the topics given to `create`).
    pub fn write(
        &mut self,
        topic: usize,
        seq: u64,
        t_ns: u64,
        data: &[u8],
    ) -> Result<(), FileError> {
        let channel_id = self.channels[topic];
        self.write_channel(channel_id, seq, t_ns, data)
    }

    /// Append one message to the scene channel (ignored when the file has none).
    pub fn write_scene(&mut self, seq: u64, t_ns: u64, data: &[u8]) -> Result<(), FileError> {
        match self.scene_channel {
            Some(id) => self.write_channel(id, seq, t_ns, data),
            None => Ok(()),
        }
    }

    fn write_channel(
        &mut self,
        channel_id: u16,
        seq: u64,
        t_ns: u64,
        data: &[u8],
    ) -> Result<(), FileError> {
        let header = MessageHeader {
            channel_id,
            // MCAP's sequence is 32 bits; the full seq is in the message itself.
            sequence: seq as u32,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.messages += 1;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| FileError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Close the open chunk and hand it to the kernel; with `fsync`, also to the disk.
    pub fn flush(&mut self, fsync: bool) -> Result<(), FileError> {
        self.writer.flush().map_err(|source| FileError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        if fsync {
            self.handle.sync_data().map_err(|source| FileError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        Ok(())
    }

    /// Bytes the kernel accepted so far (the open chunk is not counted).
    pub fn size(&self) -> u64 {
        self.accepted.bytes()
    }

    /// Chunk records the kernel accepted whole so far. A call that made it grow put every
    /// message written before that call's own into the file.
    pub fn chunks(&self) -> u64 {
        self.accepted.chunks()
    }

    /// What the kernel accepted of this file, also once it is finished or dropped.
    pub fn accepted(&self) -> Arc<Accepted> {
        self.accepted.clone()
    }

    /// Write the summary and footer: a complete, indexed file.
    pub fn finish(mut self) -> Result<u64, FileError> {
        let mc = |source| FileError::Mcap {
            path: self.path.clone(),
            source,
        };
        self.writer.finish().map_err(mc)?;
        self.handle.sync_data().map_err(|source| FileError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.size())
    }
}

/// A new file name in `dir`: `<prefix>-<UTC date>T<time>Z-<part>.mcap`, never one that exists.
pub fn next_path(dir: &Path, prefix: &str, part: u32) -> PathBuf {
    let stamp = crate::clock::utc_stamp(crate::clock::realtime_ns());
    let base = format!("{prefix}-{stamp}-{part:03}");
    let mut p = dir.join(format!("{base}.mcap"));
    let mut n = 1;
    while p.exists() {
        p = dir.join(format!("{base}.{n}.mcap"));
        n += 1;
    }
    p
}

/// A recording of ArmState alone (`clearance-acquire --record FILE.mcap`, `clearance
/// import-track -o FILE.mcap`): the same channel, schema and JSON as the recorder's, so the
/// replay backend and the offline tools read both alike. Replaces an existing file at `path`.
pub struct ArmStateWriter {
    file: McapFile,
    json: Vec<u8>,
}

impl ArmStateWriter {
    pub fn create(path: &Path) -> Result<Self, FileError> {
        match std::fs::remove_file(path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(FileError::Io {
                    path: path.to_owned(),
                    source,
                })
            }
        }
        let topics: Vec<TopicInfo> = crate::topics::topics()
            .into_iter()
            .filter(|t| t.service == clearance_messages::services::ARM_STATE)
            .collect();
        let options = FileOptions {
            compress: true,
            chunk_bytes: 1 << 20,
            ..FileOptions::default()
        };
        Ok(ArmStateWriter {
            file: McapFile::create(path, &topics, &options)?,
            json: Vec::with_capacity(2048),
        })
    }

    /// Append one sample; its log time is its acquire stamp (else its acquisition time).
    pub fn write(&mut self, s: &clearance_messages::ArmState) -> Result<(), FileError> {
        crate::json::arm_state(s, &mut self.json);
        let t = if s.stamps.acquire_ns != 0 {
            s.stamps.acquire_ns
        } else {
            s.t_acquired_ns
        };
        self.file.write(0, s.seq, t, &self.json)
    }

    pub fn finish(self) -> Result<(), FileError> {
        self.file.finish().map(|_| ())
    }
}

/// Whether `path` starts with the MCAP magic bytes (false when it cannot be read).
pub fn is_mcap(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map(|()| magic == mcap::MAGIC)
        .unwrap_or(false)
}
