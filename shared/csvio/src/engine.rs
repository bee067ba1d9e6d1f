//! The streaming pipeline: a reader thread cuts the input into chunks at line ends, worker
//! threads process chunks in parallel, and the calling thread writes the results in input
//! order. A fixed pool of chunk buffers bounds memory whatever the input size.

use crate::error::CsvError;
use crate::header::Header;
use crate::io::{Input, Output};
use crate::progress::Progress;
use crate::record::{Chunk, Context, RowOutput};
use crossbeam::channel::{bounded, Receiver, Sender};
use std::collections::BTreeMap;
use std::io::{ErrorKind, Read};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Per-chunk results folded in input order (counts, metrics, first rows of a kind).
pub trait Summary: Default + Send + 'static {
    /// Adds the summary of the chunk that follows `self` in the input.
    fn merge(&mut self, later: Self);
}

impl Summary for () {
    fn merge(&mut self, _: ()) {}
}

/// What a command does with a chunk of rows.
pub trait Processor: Sync {
    /// Working memory each worker thread keeps between chunks.
    type Scratch: Default + Send;
    type Summary: Summary;

    /// Reads `chunk`, writes its output rows to `out` (one per data line, in order, for a
    /// transform) and returns the first error of the chunk, if any.
    fn process(
        &self,
        chunk: &Chunk<'_>,
        scratch: &mut Self::Scratch,
        out: &mut RowOutput,
        summary: &mut Self::Summary,
    ) -> Result<(), CsvError>;
}

/// Tuning of the pipeline.
#[derive(Clone, Debug)]
pub struct Options {
    /// Target chunk size in bytes; a chunk always ends at a line end.
    pub chunk_bytes: usize,
    /// Worker threads.
    pub workers: usize,
    /// Show a progress bar on stderr for inputs of at least `progress_min_bytes` (only when
    /// stderr is a terminal).
    pub progress: bool,
    pub progress_min_bytes: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            chunk_bytes: 1 << 20,
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            progress: true,
            progress_min_bytes: 16 << 20,
        }
    }
}

/// Totals of a finished run.
#[derive(Debug)]
pub struct Report<S> {
    /// Lines after the header (blank lines included).
    pub lines: u64,
    /// Bytes of input read.
    pub bytes: u64,
    pub summary: S,
}

/// An input whose header has been read.
pub struct CsvReader {
    input: Input,
    header: Header,
    header_text: Vec<u8>,
    /// Bytes read past the header line.
    pending: Vec<u8>,
}

impl CsvReader {
    /// Reads the header row of `input`.
    pub fn open(mut input: Input) -> Result<CsvReader, CsvError> {
        let mut buf = Vec::new();
        let mut block = vec![0u8; 64 << 10];
        let end = loop {
            if let Some(n) = memchr::memchr(b'\n', &buf) {
                break n;
            }
            let n = read_some(&mut input, &mut block)?;
            if n == 0 {
                break buf.len();
            }
            buf.extend_from_slice(&block[..n]);
        };
        if buf.is_empty() {
            return Err(CsvError::NoHeader { file: input.name });
        }
        let pending = buf.get(end + 1..).unwrap_or_default().to_vec();
        buf.truncate(end);
        if buf.ends_with(b"\r") {
            buf.pop();
        }
        let header = Header::parse(&input.name, &buf)?;
        Ok(CsvReader {
            input,
            header,
            header_text: buf,
            pending,
        })
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Passes every row through `processor` into `output`, whose header is the input header
    /// followed by `appended`. On success the output is committed; on error it is abandoned
    /// (a file output is removed) and the first error in input order is returned.
    pub fn transform<P: Processor, S: AsRef<str>>(
        self,
        mut output: Output,
        appended: &[S],
        processor: &P,
        options: &Options,
    ) -> Result<Report<P::Summary>, CsvError> {
        for name in appended {
            if self.header.contains(name.as_ref()) {
                return Err(CsvError::AppendedColumnExists {
                    file: self.input.name.clone(),
                    column: name.as_ref().to_string(),
                });
            }
        }
        let mut head = self.header_text.clone();
        for name in appended {
            head.push(b',');
            head.extend_from_slice(name.as_ref().as_bytes());
        }
        head.push(b'\n');
        output.write_all(&head)?;
        let report = self.run(Some(&mut output), processor, options)?;
        output.commit()?;
        Ok(report)
    }

    /// Runs `processor` over every row without writing rows anywhere (metrics, checks).
    pub fn scan<P: Processor>(
        self,
        processor: &P,
        options: &Options,
    ) -> Result<Report<P::Summary>, CsvError> {
        self.run(None, processor, options)
    }

    fn run<P: Processor>(
        self,
        mut output: Option<&mut Output>,
        processor: &P,
        options: &Options,
    ) -> Result<Report<P::Summary>, CsvError> {
        let workers = options.workers.max(1);
        let ctx = Arc::new(Context {
            file: self.input.name.clone(),
            names: self.header.names().to_vec(),
        });
        let progress = Progress::new(
            options.progress && self.input.size.unwrap_or(0) >= options.progress_min_bytes,
            self.input.size.unwrap_or(0),
        );
        progress.add(self.header_text.len() as u64 + 1);

        // Buffers in flight: each worker busy with one and one waiting, plus one being read
        // and one being written.
        let slots = 2 * workers + 2;
        let (pool_tx, pool_rx) = bounded::<Slot>(slots);
        for _ in 0..slots {
            pool_tx.send(Slot::default()).expect("pool has room");
        }
        let (work_tx, work_rx) = bounded::<Slot>(slots);
        let (done_tx, done_rx) = bounded::<Done<P::Summary>>(slots);
        let cancel = Arc::new(AtomicBool::new(false));
        // Dropped by the writer when it stops: wakes workers waiting for a chunk that a reader
        // blocked on a pipe may never send.
        let (stop_tx, stop_rx) = bounded::<()>(0);

        // The reader owns the input and is not joined on error: it may be blocked on a pipe.
        let reader = {
            let cutter = Cutter {
                input: self.input,
                carry: self.pending,
                chunk_bytes: options.chunk_bytes.max(1),
                next_row: 2,
                eof: false,
            };
            let done_tx = done_tx.clone();
            let cancel = cancel.clone();
            let progress = progress.clone();
            std::thread::Builder::new()
                .name("csv-reader".into())
                .spawn(move || cutter.run(pool_rx, work_tx, done_tx, &cancel, &progress))
                .map_err(|source| CsvError::Io {
                    file: ctx.file.clone(),
                    error: source,
                })?
        };

        let result = std::thread::scope(|scope| {
            for _ in 0..workers {
                let (work_rx, done_tx, stop_rx, ctx, cancel) = (
                    work_rx.clone(),
                    done_tx.clone(),
                    stop_rx.clone(),
                    &ctx,
                    &cancel,
                );
                scope.spawn(move || work(processor, ctx, work_rx, stop_rx, done_tx, cancel));
            }
            drop((work_rx, done_tx, stop_rx));
            let r = write_in_order(done_rx, pool_tx, &mut output);
            if r.is_err() {
                cancel.store(true, Ordering::Relaxed);
            }
            drop(stop_tx);
            r
        });
        let (lines, summary) = result?;
        let bytes = reader.join().expect("reader thread panicked");
        progress.finish();
        Ok(Report {
            lines,
            bytes,
            summary,
        })
    }
}

/// One chunk buffer and its output.
#[derive(Default)]
struct Slot {
    seq: u64,
    first_row: u64,
    lines: u64,
    input: Vec<u8>,
    output: Vec<u8>,
}

struct Done<S> {
    seq: u64,
    result: Result<(Slot, S), CsvError>,
}

/// Cuts the input into chunks of whole lines.
struct Cutter {
    input: Input,
    /// Start of the next chunk: the partial line after the previous chunk's last line end.
    carry: Vec<u8>,
    chunk_bytes: usize,
    next_row: u64,
    eof: bool,
}

impl Cutter {
    fn run<S>(
        mut self,
        pool: Receiver<Slot>,
        work: Sender<Slot>,
        done: Sender<Done<S>>,
        cancel: &AtomicBool,
        progress: &Progress,
    ) -> u64 {
        let mut bytes = 0;
        let mut seq = 0;
        while let Ok(mut slot) = pool.recv() {
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            match self.fill(&mut slot.input) {
                Ok(n) => {
                    bytes += n as u64;
                    progress.add(n as u64);
                    if slot.input.is_empty() {
                        break;
                    }
                }
                Err(e) => {
                    let _ = done.send(Done {
                        seq,
                        result: Err(e),
                    });
                    break;
                }
            }
            slot.seq = seq;
            seq += 1;
            slot.first_row = self.next_row;
            let mut lines = memchr::memchr_iter(b'\n', &slot.input).count() as u64;
            if !slot.input.ends_with(b"\n") {
                lines += 1; // last line of the file without a line end
            }
            slot.lines = lines;
            self.next_row += lines;
            if work.send(slot).is_err() {
                break;
            }
        }
        bytes
    }

    /// Fills `buf` with the carried partial line and whole lines up to about `chunk_bytes`;
    /// returns the number of bytes read from the input. An empty buffer means the end.
    fn fill(&mut self, buf: &mut Vec<u8>) -> Result<usize, CsvError> {
        buf.clear();
        buf.append(&mut self.carry);
        let mut read = 0;
        let mut searched = 0;
        loop {
            if buf.len() >= self.chunk_bytes || self.eof {
                if self.eof {
                    return Ok(read);
                }
                if let Some(n) = memchr::memrchr(b'\n', &buf[searched..]) {
                    let cut = searched + n + 1;
                    self.carry.extend_from_slice(&buf[cut..]);
                    buf.truncate(cut);
                    return Ok(read);
                }
                // One line longer than a chunk: keep reading until it ends.
                searched = buf.len();
            }
            let start = buf.len();
            let want = self.chunk_bytes.saturating_sub(start).max(64 << 10);
            buf.resize(start + want, 0);
            let n = match read_some(&mut self.input, &mut buf[start..]) {
                Ok(n) => n,
                Err(e) => {
                    buf.truncate(start);
                    return Err(e);
                }
            };
            buf.truncate(start + n);
            read += n;
            if n == 0 {
                self.eof = true;
            }
        }
    }
}

fn read_some(input: &mut Input, buf: &mut [u8]) -> Result<usize, CsvError> {
    loop {
        match input.reader.read(buf) {
            Ok(n) => return Ok(n),
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(source) => {
                return Err(CsvError::Io {
                    file: input.name.clone(),
                    error: source,
                })
            }
        }
    }
}

fn work<P: Processor>(
    processor: &P,
    ctx: &Arc<Context>,
    work: Receiver<Slot>,
    stop: Receiver<()>,
    done: Sender<Done<P::Summary>>,
    cancel: &AtomicBool,
) {
    let mut scratch = P::Scratch::default();
    loop {
        let mut slot = crossbeam::channel::select! {
            recv(work) -> slot => match slot {
                Ok(slot) => slot,
                Err(_) => return,
            },
            recv(stop) -> _ => return,
        };
        if cancel.load(Ordering::Relaxed) {
            return;
        }
        let chunk = Chunk {
            ctx,
            text: &slot.input,
            first_row: slot.first_row,
        };
        let mut out = RowOutput {
            buf: std::mem::take(&mut slot.output),
        };
        out.buf.clear();
        let mut summary = P::Summary::default();
        let result = processor.process(&chunk, &mut scratch, &mut out, &mut summary);
        slot.output = out.buf;
        let seq = slot.seq;
        let result = result.map(|()| (slot, summary));
        if done.send(Done { seq, result }).is_err() {
            return;
        }
    }
}

/// Writes finished chunks in input order and returns their buffers to the pool.
fn write_in_order<S: Summary>(
    done: Receiver<Done<S>>,
    pool: Sender<Slot>,
    output: &mut Option<&mut Output>,
) -> Result<(u64, S), CsvError> {
    let mut next = 0;
    let mut waiting = BTreeMap::new();
    let mut total = S::default();
    let mut lines = 0;
    for d in done {
        waiting.insert(d.seq, d.result);
        while let Some(result) = waiting.remove(&next) {
            let (slot, summary) = result?;
            if let Some(out) = output.as_mut() {
                out.write_all(&slot.output)?;
            }
            total.merge(summary);
            lines += slot.lines;
            next += 1;
            // The reader may have finished; then the buffer is simply dropped.
            let _ = pool.send(slot);
        }
    }
    // Every sender is gone: the reader reached the end (or failed, which arrives in order).
    debug_assert!(waiting.is_empty());
    Ok((lines, total))
}
