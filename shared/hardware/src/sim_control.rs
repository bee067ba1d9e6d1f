//! The simulators' fault-control socket (`--control PATH` of clearance-sim-gen3 and
//! clearance-sim-ndi): a UNIX stream socket; each line a client writes is one command, answered
//! `ok\n` or `error <why>\n`. The commands themselves belong to each simulator
//! ([`crate::kortex::sim::SimFaults::command`], [`crate::ndi::sim::NdiFaults::command`]); this
//! module only serves the socket. Fault injection for the soak (scripts/soak) and the tests.

use std::io::{ErrorKind, Read, Write};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// A command handler: `Ok(())` is answered `ok`, `Err(why)` is answered `error <why>`.
pub type Handler = dyn Fn(&str) -> Result<(), String> + Send + Sync + 'static;

/// Longest command line accepted (a longer one is answered with an error and dropped).
const MAX_LINE: usize = 256;

/// The listening control socket; removes its file when dropped.
pub struct ControlServer {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ControlServer {
    /// Listen on `path`. A socket file left there by an earlier run is replaced; any other file
    /// is an error (it is not ours to delete).
    pub fn start(path: &Path, handler: Arc<Handler>) -> std::io::Result<Self> {
        if let Ok(meta) = std::fs::symlink_metadata(path) {
            if meta.file_type().is_socket() {
                std::fs::remove_file(path)?;
            } else {
                return Err(std::io::Error::new(
                    ErrorKind::AlreadyExists,
                    format!("{}: exists and is not a socket", path.display()),
                ));
            }
        }
        let listener = UnixListener::bind(path)?;
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || accept_loop(listener, s, handler));
        Ok(ControlServer {
            path: path.to_owned(),
            stop,
            thread: Some(thread),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A simulator's `--control PATH` option: the socket serving `command` on `path`, None
    /// without the option; an error names the option and the path.
    pub fn for_option(
        path: Option<&Path>,
        command: impl Fn(&str) -> Result<(), String> + Send + Sync + 'static,
    ) -> std::io::Result<Option<Self>> {
        let Some(path) = path else {
            return Ok(None);
        };
        Self::start(path, Arc::new(command)).map(Some).map_err(|e| {
            std::io::Error::new(e.kind(), format!("--control {}: {e}", path.display()))
        })
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Waits until `listener` has a connection to accept or `timeout` passed (poll(2): a client is
/// accepted the moment it connects, not at the next turn of a sleep).
fn wait_readable(listener: &UnixListener, timeout: Duration) {
    use std::os::fd::AsRawFd;
    let mut fd = libc::pollfd {
        fd: listener.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one pollfd we own, for the duration of the call.
    unsafe {
        libc::poll(&mut fd, 1, timeout.as_millis() as libc::c_int);
    }
}

fn accept_loop(listener: UnixListener, stop: Arc<AtomicBool>, handler: Arc<Handler>) {
    let mut conns = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (s, h) = (stop.clone(), handler.clone());
                conns.push(std::thread::spawn(move || serve(stream, s, h)));
            }
            // Until the next client, at most 20 ms (the stop flag's latency). A sleep of 5 ms
            // here made a fault land up to 5 ms after its command was sent: the soak measured
            // 1.3-5.0 ms from sending a command to its answer, and charged it to the pipeline's
            // detection (docs/soak.md).
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                wait_readable(&listener, Duration::from_millis(20))
            }
            Err(e) => {
                tracing::warn!(error = %e, "control socket accept");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        conns.retain(|c: &JoinHandle<()>| !c.is_finished());
    }
    for c in conns {
        let _ = c.join();
    }
}

fn serve(mut stream: UnixStream, stop: Arc<AtomicBool>, handler: Arc<Handler>) {
    // The accepted stream inherits nothing from the non-blocking listener on Linux, but say so.
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
    let mut buf = Vec::new();
    let mut chunk = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        match stream.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            Err(_) => return,
        }
        while let Some(nl) = buf.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = buf.drain(..=nl).collect();
            let reply = answer(&line[..line.len() - 1], handler.as_ref());
            if stream.write_all(reply.as_bytes()).is_err() {
                return;
            }
        }
        if buf.len() > MAX_LINE {
            buf.clear();
            if stream
                .write_all(format!("error line longer than {MAX_LINE} bytes\n").as_bytes())
                .is_err()
            {
                return;
            }
        }
    }
}

fn answer(line: &[u8], handler: &Handler) -> String {
    let Ok(text) = std::str::from_utf8(line) else {
        return "error the command is not UTF-8\n".into();
    };
    let text = text.trim();
    match handler(text) {
        Ok(()) => {
            tracing::info!(command = text, "fault control");
            "ok\n".into()
        }
        Err(why) => format!("error {}\n", why.replace('\n', " ")),
    }
}

/// Split a command line into its name and arguments.
pub fn words(line: &str) -> (&str, Vec<&str>) {
    let mut it = line.split_whitespace();
    let name = it.next().unwrap_or("");
    (name, it.collect())
}

/// The arguments of `name` as milliseconds, exactly `n` of them.
pub fn millis_args(name: &str, args: &[&str], n: usize) -> Result<Vec<Duration>, String> {
    if args.len() != n {
        return Err(format!(
            "{name} takes {n} argument{} in ms, got {}",
            if n == 1 { "" } else { "s" },
            args.len()
        ));
    }
    args.iter()
        .map(|a| {
            a.parse::<u64>()
                .map(Duration::from_millis)
                .map_err(|_| format!("{name}: {a:?} is not a whole number of ms"))
        })
        .collect()
}

/// One command sent to a control socket and its answer line (without the newline): a client
/// for tests and tools.
pub fn send_command(path: &Path, command: &str) -> std::io::Result<String> {
    let mut stream = UnixStream::connect(path)?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    stream.write_all(format!("{command}\n").as_bytes())?;
    let mut reply = Vec::new();
    let mut byte = [0u8; 1];
    loop {
        match stream.read(&mut byte)? {
            0 => break,
            _ if byte[0] == b'\n' => break,
            _ => reply.push(byte[0]),
        }
    }
    Ok(String::from_utf8_lossy(&reply).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader};
    use std::sync::Mutex;

    fn temp_socket(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("clearance-ctl-{tag}-{}.sock", std::process::id()))
    }

    #[test]
    fn answers_each_line_ok_or_error_and_removes_its_socket() {
        let path = temp_socket("unit");
        let seen = Arc::new(Mutex::new(Vec::<String>::new()));
        let s = seen.clone();
        let handler: Arc<Handler> = Arc::new(move |line: &str| {
            let (name, args) = words(line);
            match name {
                "pause" => {
                    let ms = millis_args(name, &args, 1)?;
                    s.lock().unwrap().push(format!("pause {:?}", ms[0]));
                    Ok(())
                }
                _ => Err(format!("unknown command {name:?}")),
            }
        });
        let server = ControlServer::start(&path, handler).unwrap();
        // One connection, several commands, one answer line each, in order.
        let mut stream = UnixStream::connect(&path).unwrap();
        stream
            .write_all(b"pause 250\nbogus 1\npause x\npause\n")
            .unwrap();
        let mut lines = BufReader::new(stream.try_clone().unwrap()).lines();
        assert_eq!(lines.next().unwrap().unwrap(), "ok");
        assert_eq!(
            lines.next().unwrap().unwrap(),
            "error unknown command \"bogus\""
        );
        assert_eq!(
            lines.next().unwrap().unwrap(),
            "error pause: \"x\" is not a whole number of ms"
        );
        assert_eq!(
            lines.next().unwrap().unwrap(),
            "error pause takes 1 argument in ms, got 0"
        );
        drop(stream);
        assert_eq!(send_command(&path, "pause 5").unwrap(), "ok");
        assert_eq!(
            *seen.lock().unwrap(),
            vec!["pause 250ms".to_string(), "pause 5ms".to_string()]
        );
        drop(server);
        assert!(!path.exists(), "the socket file is removed");
    }

    #[test]
    fn a_stale_socket_is_replaced_and_a_regular_file_refused() {
        let path = temp_socket("stale");
        drop(UnixListener::bind(&path).unwrap()); // leaves the file behind
        assert!(path.exists());
        let ok: Arc<Handler> = Arc::new(|_: &str| Ok(()));
        let server = ControlServer::start(&path, ok.clone()).unwrap();
        assert_eq!(send_command(&path, "anything").unwrap(), "ok");
        drop(server);
        std::fs::write(&path, b"not a socket").unwrap();
        let e = ControlServer::start(&path, ok).err().unwrap();
        assert!(e.to_string().contains("not a socket"), "{e}");
        std::fs::remove_file(&path).unwrap();
    }
}
