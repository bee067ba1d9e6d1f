//! Reading a recording back: a streaming pass over the messages in file order (mcap's own
//! linear reader, chunk CRCs checked), telling a complete file from one that was cut short (the
//! recorder was killed or the machine lost power: every message up to the last complete chunk is
//! read) and from one that is damaged (an error naming the file and what is wrong).

use clearance_messages::{services, ArmState};
use mcap::sans_io::LinearReaderOptions;
use mcap::McapError;
use std::io::BufReader;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("recording {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("recording {path}: not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap { path: PathBuf },
    #[error("recording {path}: damaged after {messages} readable messages: {detail}")]
    Damaged {
        path: PathBuf,
        messages: u64,
        detail: String,
    },
    #[error("recording {path}: message {index} on {topic}: {detail}")]
    Message {
        path: PathBuf,
        index: u64,
        topic: String,
        detail: String,
    },
    #[error("recording {path}: no {topic} channel (channels: {channels})")]
    NoChannel {
        path: PathBuf,
        topic: String,
        channels: String,
    },
}

/// How the file ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// Footer and end magic present: the recorder finished the file.
    Complete,
    /// Cut short (no footer): everything before the cut was read.
    Truncated,
}

impl Ending {
    pub fn describe(self) -> &'static str {
        match self {
            Ending::Complete => "complete",
            Ending::Truncated => "truncated: the recorder did not finish this file (killed or power lost); read up to the last complete chunk",
        }
    }
}

/// Largest record or (de)compressed chunk we accept: ours are about 1 MiB. Without a limit a
/// damaged length field makes the reader try to allocate it (an abort, not an error).
pub const RECORD_LIMIT: usize = 256 << 20;

/// The reader's options everywhere: chunk CRCs checked before any message of the chunk is
/// handed out (a chunk cut short by a crash or a full disk gives none of its messages: only
/// whole, checked chunks are read), record sizes bounded.
pub fn reader_options() -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(RECORD_LIMIT)
}

/// One message handed to the caller.
pub struct Msg<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    pub log_time: u64,
    pub data: &'a [u8],
}

/// Call `f` for every message in file order. `f`'s error (a message it cannot use) stops the
/// pass and is returned naming the message.
pub fn for_each_message(
    path: &Path,
    mut f: impl FnMut(&Msg) -> Result<(), String>,
) -> Result<Ending, ReadError> {
    let file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: path.to_owned(),
        source,
    })?;
    let options = crate::read::reader_options();
    let reader =
        mcap::io::MessageReader::new_with_options(BufReader::with_capacity(1 << 20, file), options);
    let mut n = 0u64;
    for m in reader {
        match m {
            Ok(m) => {
                let msg = Msg {
                    topic: &m.channel.topic,
                    schema_name: m.channel.schema.as_ref().map_or("", |s| s.name.as_str()),
                    log_time: m.log_time,
                    data: &m.data,
                };
                f(&msg).map_err(|detail| ReadError::Message {
                    path: path.to_owned(),
                    index: n + 1,
                    topic: m.channel.topic.clone(),
                    detail,
                })?;
                n += 1;
            }
            Err(McapError::UnexpectedEof) => return Ok(Ending::Truncated),
            Err(McapError::BadMagic) if n == 0 => {
                return Err(ReadError::NotMcap {
                    path: path.to_owned(),
                })
            }
            Err(e) => {
                return Err(ReadError::Damaged {
                    path: path.to_owned(),
                    messages: n,
                    detail: describe(&e),
                })
            }
        }
    }
    Ok(Ending::Complete)
}

fn describe(e: &McapError) -> String {
    match e {
        McapError::BadChunkCrc { .. } => {
            format!("{e}: a chunk's bytes changed after it was written")
        }
        McapError::Parse(inner) => format!("a record cannot be parsed ({inner})"),
        McapError::Io(inner) => format!("{e}: {inner}"),
        _ => e.to_string(),
    }
}

/// One ArmState of a recording, as the replay backend publishes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplaySample {
    /// Source `replay`, validity recomputed from the data, SOURCE_FAULT kept.
    pub state: ArmState,
    /// The recorded acquisition time (CLOCK_MONOTONIC of the recording machine), ns.
    pub t_receive_ns: u64,
}

/// The ArmState channel of a recording, in order, for the replay backend. A truncated file
/// gives what it holds (and says so in the returned [`Ending`]).
pub fn read_arm_states(path: &Path) -> Result<(Vec<ReplaySample>, Ending), ReadError> {
    let mut out = Vec::new();
    let mut topics: Vec<String> = Vec::new();
    let mut last_seq = 0u64;
    let ending = for_each_message(path, |m| {
        if m.topic != services::ARM_STATE {
            if !topics.iter().any(|t| t == m.topic) {
                topics.push(m.topic.to_owned());
            }
            return Ok(());
        }
        let s: crate::json::ArmStateIn =
            serde_json::from_slice(m.data).map_err(|e| format!("not an ArmState: {e}"))?;
        if s.seq <= last_seq {
            return Err(format!(
                "seq {} does not follow {last_seq} (the source restarted within this recording)",
                s.seq
            ));
        }
        last_seq = s.seq;
        out.push(ReplaySample {
            state: s.to_replayed()?,
            t_receive_ns: s.t_acquired_ns,
        });
        Ok(())
    })?;
    if out.is_empty() && ending == Ending::Complete {
        return Err(ReadError::NoChannel {
            path: path.to_owned(),
            topic: services::ARM_STATE.into(),
            channels: if topics.is_empty() {
                "none".into()
            } else {
                topics.join(", ")
            },
        });
    }
    Ok((out, ending))
}

/// `seq` of one of our JSON messages without parsing the rest (they all start with it);
/// a full parse otherwise. None: the message has no seq (the scene).
pub fn seq_of(data: &[u8]) -> Option<u64> {
    const KEY: &[u8] = b"{\"seq\":";
    if let Some(rest) = data.strip_prefix(KEY) {
        let digits = rest.iter().take_while(|b| b.is_ascii_digit()).count();
        if digits > 0 {
            return std::str::from_utf8(&rest[..digits]).ok()?.parse().ok();
        }
    }
    serde_json::from_slice::<serde_json::Value>(data)
        .ok()?
        .get("seq")?
        .as_u64()
}
