//! The operator page: a small HTTP/1.1 server for the embedded assets and a WebSocket that
//! pushes the display frames, on the tokio + tungstenite stack the Foxglove SDK already brings
//! (no second server stack in the binary).
//!
//! Read-only but for one control, by construction: GET only, fixed routes, anything a client
//! sends on the WebSocket is read and dropped; the one exception is `POST /pause`, the audio
//! pause button ([`Control`]), accepted only from the page itself: the request's `Host` must be
//! the page's own address (no DNS rebinding), its `Origin` the page's origin (no other site's
//! page), and it must carry the token embedded in this run's page (`X-Clearance-Token`; a
//! custom header, so that a cross-origin script cannot even send it without a preflight the
//! server never answers). Everything refused is answered 403 and logged. Bounded by construction: at most `max_clients` connections (more are
//! closed at once), a request head of at most 8 KiB read within 5 s, WebSocket messages from the
//! client of at most 4 KiB, and per client one pending frame: the frames go through a
//! `watch` channel that holds only the newest, so a client that reads slowly skips frames and a
//! client that stops reading is dropped after [`WRITE_TIMEOUT`]. Nothing here touches the
//! iceoryx2 side: the feed thread only replaces the newest frame.

use std::net::SocketAddr;
use std::sync::mpsc::SyncSender;
use std::sync::Arc;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Semaphore};
use tokio_tungstenite::tungstenite::protocol::{Role, WebSocketConfig};
use tokio_tungstenite::tungstenite::{handshake::derive_accept_key, Message, Utf8Bytes};
use tokio_tungstenite::WebSocketStream;

use crate::assets;

const MAX_HEAD: usize = 8 * 1024;
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// A frame not taken by the client's socket within this time ends the connection.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);

/// The newest frame (JSON), shared by every client.
pub type Frames = watch::Receiver<Utf8Bytes>;

/// The most a pause request's body may hold (the seconds, as decimal digits).
const MAX_PAUSE_BODY: usize = 64;

/// An accepted pause request, on its way to the view's iceoryx2 thread (which publishes it on
/// `clearance/alarm_pause`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PauseRequest {
    /// 0: the alert's configured pause.
    pub seconds: u32,
    pub peer: SocketAddr,
}

/// The page's one control: who may ask for an audio pause, and where the requests go.
pub struct Control {
    /// This run's token, embedded in the page it serves.
    token: String,
    /// `Host` values (and, with `http://`, `Origin` values) of the page itself.
    hosts: Vec<String>,
    /// The page with the token in it.
    index: String,
    requests: SyncSender<PauseRequest>,
}

impl Control {
    /// The control of a page served at `addr`, its requests going to `requests`, with a fresh
    /// random token.
    pub fn new(addr: SocketAddr, requests: SyncSender<PauseRequest>) -> std::io::Result<Self> {
        let mut bytes = [0u8; 16];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut bytes)?;
        let token: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let mut hosts = vec![addr.to_string()];
        if addr.ip().is_loopback() {
            hosts.push(format!("localhost:{}", addr.port()));
        }
        Ok(Control {
            index: assets::index(&token),
            token,
            hosts,
            requests,
        })
    }

    pub fn token(&self) -> &str {
        &self.token
    }

    /// Why `head` may not pause the audio, if it may not.
    fn refuse(&self, head: &Head) -> Option<&'static str> {
        let Some(host) = head
            .host
            .as_deref()
            .filter(|h| self.hosts.iter().any(|a| a == h))
        else {
            return Some("Host is not the page's own address");
        };
        match head.origin.as_deref() {
            None => return Some("no Origin"),
            Some(o) if o != format!("http://{host}") => return Some("Origin is another site"),
            Some(_) => {}
        }
        match head.token.as_deref() {
            None => Some("no token"),
            // Compared whole, in constant time for equal lengths.
            Some(t)
                if t.len() != self.token.len()
                    || t.bytes()
                        .zip(self.token.bytes())
                        .fold(0, |d, (a, b)| d | (a ^ b))
                        != 0 =>
            {
                Some("wrong token")
            }
            Some(_) => None,
        }
    }
}

/// How often a bind that failed (the port in use, the address not yet up) is tried again.
pub const BIND_RETRY: Duration = Duration::from_secs(2);

/// Bind `addr`, retrying every [`BIND_RETRY`] while it fails: the view keeps running (and
/// shows in Health as alive) instead of exiting into a restart loop.
pub async fn bind_with_retry(addr: SocketAddr, what: &'static str) -> TcpListener {
    let mut warned = false;
    loop {
        match TcpListener::bind(addr).await {
            Ok(l) => {
                if warned {
                    tracing::info!(%addr, what, "bound at last");
                }
                return l;
            }
            Err(e) => {
                if !warned {
                    tracing::error!(%addr, what, error = %e, "cannot bind; retrying every 2 s");
                    warned = true;
                }
                tokio::time::sleep(BIND_RETRY).await;
            }
        }
    }
}

/// The environment variable that hands the view an open listening socket for the page (a file
/// descriptor number) instead of binding one: how `scripts/demo --ros2` serves the page on the
/// host's loopback while the pipeline runs in a private network namespace (a socket stays in the
/// namespace it was made in: docs/view.md).
pub const LISTEN_FD_ENV: &str = "CLEARANCE_VIEW_LISTEN_FD";

/// The page's listening socket handed over in [`LISTEN_FD_ENV`], if any: it must be a TCP socket
/// bound to `addr`, the configured address (anything else is an error naming both). Call it
/// first thing in the process, before it opens files of its own.
pub fn inherited_listener(addr: SocketAddr) -> anyhow::Result<Option<std::net::TcpListener>> {
    match std::env::var(LISTEN_FD_ENV) {
        Ok(text) => listener_from_fd(&text, addr).map(Some),
        Err(_) => Ok(None),
    }
}

/// The listening socket of descriptor `text` (a number), checked as [`inherited_listener`] says.
/// The descriptor is owned (closed on error) from here on.
fn listener_from_fd(text: &str, addr: SocketAddr) -> anyhow::Result<std::net::TcpListener> {
    use std::os::fd::{FromRawFd, RawFd};
    let fd: RawFd = text
        .trim()
        .parse()
        .ok()
        .filter(|fd| *fd > 2)
        .ok_or_else(|| {
            anyhow::anyhow!("{LISTEN_FD_ENV}={text:?}: not a descriptor number above 2")
        })?;
    // SAFETY: the launcher handed this descriptor to us for this purpose and nothing else in
    // this process has used it yet (we are called before any file is opened); a number that is
    // not an open TCP socket fails the checks below.
    let listener = unsafe { std::net::TcpListener::from_raw_fd(fd) };
    let bound = listener
        .local_addr()
        .map_err(|e| anyhow::anyhow!("{LISTEN_FD_ENV}={fd}: not a TCP socket ({e})"))?;
    if bound != addr {
        anyhow::bail!(
            "{LISTEN_FD_ENV}={fd}: the socket is bound to {bound}, [view] bind is {addr}"
        );
    }
    listener.set_nonblocking(true)?;
    Ok(listener)
}

/// Serve the page on `inherited` when given, else bind `addr` (retrying), until the runtime
/// stops.
pub async fn bind_and_serve(
    addr: SocketAddr,
    inherited: Option<std::net::TcpListener>,
    frames: Frames,
    max_clients: usize,
    control: Arc<Control>,
) {
    let listener = match inherited.map(TcpListener::from_std) {
        Some(Ok(l)) => l,
        Some(Err(e)) => {
            tracing::error!(%addr, error = %e, "the inherited page socket: unusable; binding");
            bind_with_retry(addr, "operator page").await
        }
        None => bind_with_retry(addr, "operator page").await,
    };
    tracing::info!(url = %format!("http://{addr}/"), "operator page");
    serve(listener, frames, max_clients, control).await
}

/// Serve the page on `listener` until the runtime stops.
pub async fn serve(
    listener: TcpListener,
    frames: Frames,
    max_clients: usize,
    control: Arc<Control>,
) {
    let slots = Arc::new(Semaphore::new(max_clients));
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                // Out of file descriptors and the like: wait instead of spinning.
                tracing::warn!(error = %e, "page: accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tracing::warn!(%peer, max_clients, "page: too many clients, connection refused");
            continue;
        };
        let frames = frames.clone();
        let control = control.clone();
        tokio::spawn(async move {
            let _slot = slot;
            if let Err(e) = connection(stream, peer, frames, &control).await {
                tracing::debug!(%peer, error = %e, "page: connection ended");
            }
        });
    }
}

/// The request head: method, path and the headers that matter here.
#[derive(Debug, Default)]
struct Head {
    method: String,
    path: String,
    upgrade_websocket: bool,
    websocket_key: Option<String>,
    host: Option<String>,
    origin: Option<String>,
    token: Option<String>,
    content_length: usize,
    /// What came after the head in the same reads (the start of the body).
    body: Vec<u8>,
}

fn parse_head(buf: &[u8]) -> Result<Option<Head>, httparse::Error> {
    let mut headers = [httparse::EMPTY_HEADER; 48];
    let mut req = httparse::Request::new(&mut headers);
    match req.parse(buf)? {
        httparse::Status::Partial => Ok(None),
        httparse::Status::Complete(len) => {
            let mut head = Head {
                method: req.method.unwrap_or("").to_owned(),
                path: req.path.unwrap_or("").to_owned(),
                body: buf[len..].to_vec(),
                ..Head::default()
            };
            for h in req.headers.iter() {
                let value = || Some(String::from_utf8_lossy(h.value).trim().to_owned());
                if h.name.eq_ignore_ascii_case("upgrade") {
                    head.upgrade_websocket =
                        String::from_utf8_lossy(h.value).eq_ignore_ascii_case("websocket");
                } else if h.name.eq_ignore_ascii_case("sec-websocket-key") {
                    head.websocket_key = value();
                } else if h.name.eq_ignore_ascii_case("host") {
                    head.host = value();
                } else if h.name.eq_ignore_ascii_case("origin") {
                    head.origin = value();
                } else if h.name.eq_ignore_ascii_case("x-clearance-token") {
                    head.token = value();
                } else if h.name.eq_ignore_ascii_case("content-length") {
                    // Unparsable is too long: refused below.
                    head.content_length =
                        value().and_then(|v| v.parse().ok()).unwrap_or(usize::MAX);
                }
            }
            Ok(Some(head))
        }
    }
}

async fn read_head(stream: &mut TcpStream) -> anyhow::Result<Head> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            anyhow::bail!("closed before a complete request");
        }
        buf.extend_from_slice(&chunk[..n]);
        match parse_head(&buf) {
            Ok(Some(head)) => return Ok(head),
            Ok(None) if buf.len() < MAX_HEAD => {}
            Ok(None) => anyhow::bail!("request head over {MAX_HEAD} bytes"),
            Err(e) => anyhow::bail!("bad request: {e}"),
        }
    }
}

async fn respond(
    stream: &mut TcpStream,
    status: &str,
    content_type: &str,
    body: &[u8],
) -> anyhow::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\
         Content-Security-Policy: default-src 'self'; img-src 'self' data:\r\n\
         Connection: close\r\n\r\n",
        body.len()
    );
    tokio::time::timeout(WRITE_TIMEOUT, async {
        stream.write_all(head.as_bytes()).await?;
        stream.write_all(body).await?;
        stream.shutdown().await
    })
    .await??;
    Ok(())
}

/// `POST /pause`: the page's audio pause button.
async fn pause(
    stream: &mut TcpStream,
    peer: SocketAddr,
    mut head: Head,
    control: &Control,
) -> anyhow::Result<()> {
    if let Some(why) = control.refuse(&head) {
        tracing::warn!(
            %peer,
            host = head.host.as_deref().unwrap_or(""),
            origin = head.origin.as_deref().unwrap_or(""),
            why,
            "page: audio pause refused"
        );
        let body = format!("audio pause refused: {why}\n");
        return respond(stream, "403 Forbidden", "text/plain", body.as_bytes()).await;
    }
    if head.content_length > MAX_PAUSE_BODY {
        return respond(stream, "413 Payload Too Large", "text/plain", b"too long\n").await;
    }
    while head.body.len() < head.content_length {
        let mut chunk = [0u8; MAX_PAUSE_BODY];
        let n = tokio::time::timeout(HEAD_TIMEOUT, stream.read(&mut chunk)).await??;
        if n == 0 {
            anyhow::bail!("closed before the body");
        }
        head.body.extend_from_slice(&chunk[..n]);
    }
    let text = String::from_utf8_lossy(&head.body[..head.content_length.min(head.body.len())]);
    let seconds = match text.trim() {
        "" => Some(0),
        t => t.parse::<u32>().ok(),
    };
    let Some(seconds) = seconds else {
        return respond(
            stream,
            "400 Bad Request",
            "text/plain",
            b"the body is the pause in seconds (or empty)\n",
        )
        .await;
    };
    match control.requests.try_send(PauseRequest { seconds, peer }) {
        Ok(()) => {
            tracing::info!(%peer, seconds, "page: audio pause asked");
            respond(stream, "202 Accepted", "text/plain", b"audio pause asked\n").await
        }
        Err(_) => {
            respond(
                stream,
                "503 Service Unavailable",
                "text/plain",
                b"busy: try again\n",
            )
            .await
        }
    }
}

async fn connection(
    mut stream: TcpStream,
    peer: SocketAddr,
    frames: Frames,
    control: &Control,
) -> anyhow::Result<()> {
    let _ = stream.set_nodelay(true);
    let head = match tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut stream)).await {
        Ok(Ok(h)) => h,
        Ok(Err(e)) => {
            let _ = respond(
                &mut stream,
                "400 Bad Request",
                "text/plain",
                b"bad request\n",
            )
            .await;
            return Err(e);
        }
        Err(_) => anyhow::bail!("no request within {HEAD_TIMEOUT:?}"),
    };
    let path = head.path.split('?').next().unwrap_or("").to_owned();
    if head.method == "POST" && path == "/pause" {
        return pause(&mut stream, peer, head, control).await;
    }
    if head.method != "GET" {
        return respond(
            &mut stream,
            "405 Method Not Allowed",
            "text/plain",
            b"this page is read-only (but for POST /pause)\n",
        )
        .await;
    }
    let path = path.as_str();
    if path == "/" || path == "/index.html" {
        let page = control.index.as_bytes();
        return respond(&mut stream, "200 OK", "text/html; charset=utf-8", page).await;
    }
    if path == "/ws" {
        return match (head.upgrade_websocket, head.websocket_key) {
            (true, Some(key)) => websocket(stream, peer, &key, frames).await,
            _ => {
                respond(
                    &mut stream,
                    "400 Bad Request",
                    "text/plain",
                    b"expected a WebSocket upgrade\n",
                )
                .await
            }
        };
    }
    if path == "/frame.json" {
        let frame = frames.borrow().clone();
        return respond(&mut stream, "200 OK", "application/json", frame.as_bytes()).await;
    }
    match assets::get(path) {
        Some((content_type, body)) => respond(&mut stream, "200 OK", content_type, body).await,
        None => respond(&mut stream, "404 Not Found", "text/plain", b"not found\n").await,
    }
}

fn ws_config() -> WebSocketConfig {
    WebSocketConfig::default()
        .read_buffer_size(4 * 1024)
        .write_buffer_size(0)
        .max_write_buffer_size(256 * 1024)
        .max_message_size(Some(4 * 1024))
        .max_frame_size(Some(4 * 1024))
}

async fn websocket(
    mut stream: TcpStream,
    peer: SocketAddr,
    key: &str,
    mut frames: Frames,
) -> anyhow::Result<()> {
    let accept = derive_accept_key(key.as_bytes());
    let response = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Accept: {accept}\r\n\r\n"
    );
    tokio::time::timeout(WRITE_TIMEOUT, stream.write_all(response.as_bytes())).await??;
    let mut ws = WebSocketStream::from_raw_socket(stream, Role::Server, Some(ws_config())).await;
    tracing::debug!(%peer, "page: client connected");
    // The newest frame at once, then every new one.
    frames.mark_changed();
    loop {
        tokio::select! {
            incoming = ws.next() => match incoming {
                // Read-only page: whatever the client sends is dropped; pings are answered
                // by tungstenite on the next write.
                Some(Ok(Message::Close(_))) | None => return Ok(()),
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e.into()),
            },
            changed = frames.changed() => {
                if changed.is_err() {
                    let _ = ws.close(None).await;
                    return Ok(());
                }
                let frame = frames.borrow_and_update().clone();
                match tokio::time::timeout(WRITE_TIMEOUT, ws.send(Message::Text(frame))).await {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => return Err(e.into()),
                    Err(_) => anyhow::bail!("client took no frame for {WRITE_TIMEOUT:?}: dropped"),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_inherited_page_socket_must_be_a_tcp_socket_bound_to_the_page_address() {
        use std::os::fd::IntoRawFd;
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        let fd = l.into_raw_fd();
        let ok = listener_from_fd(&fd.to_string(), addr).unwrap();
        assert_eq!(ok.local_addr().unwrap(), addr);
        drop(ok);
        let other = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let fd = other.into_raw_fd();
        let e = listener_from_fd(&fd.to_string(), addr)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bound to") && e.contains(&addr.to_string()),
            "{e}"
        );
        let file = std::fs::File::open("/proc/self/status")
            .unwrap()
            .into_raw_fd();
        let e = listener_from_fd(&file.to_string(), addr)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a TCP socket"), "{e}");
        for bad in ["", "two", "1", "-4"] {
            let e = listener_from_fd(bad, addr).unwrap_err().to_string();
            assert!(e.contains(LISTEN_FD_ENV), "{bad:?}: {e}");
        }
    }

    #[test]
    fn heads_parse_and_partial_heads_wait() {
        let h = parse_head(
            b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: WebSocket\r\nSec-WebSocket-Key: abc \r\n\r\n",
        )
        .unwrap()
        .unwrap();
        assert_eq!((h.method.as_str(), h.path.as_str()), ("GET", "/ws"));
        assert!(h.upgrade_websocket);
        assert_eq!(h.websocket_key.as_deref(), Some("abc"));
        assert!(parse_head(b"GET / HTTP/1.1\r\nHost").unwrap().is_none());
        assert!(parse_head(b"\x00\x01garbage\r\n\r\n").is_err());
    }

    #[test]
    fn a_pause_comes_only_from_the_page_itself() {
        let (tx, _rx) = std::sync::mpsc::sync_channel(4);
        let c = Control::new("127.0.0.1:8080".parse().unwrap(), tx).unwrap();
        assert_eq!(c.token().len(), 32);
        assert!(c.index.contains(c.token()));
        let head = |host: &str, origin: Option<&str>, token: Option<&str>| Head {
            host: Some(host.into()),
            origin: origin.map(Into::into),
            token: token.map(Into::into),
            ..Head::default()
        };
        let t = c.token().to_owned();
        let ok = Some("http://127.0.0.1:8080");
        assert_eq!(c.refuse(&head("127.0.0.1:8080", ok, Some(&t))), None);
        assert_eq!(
            c.refuse(&head(
                "localhost:8080",
                Some("http://localhost:8080"),
                Some(&t)
            )),
            None
        );
        assert_eq!(
            c.refuse(&head(
                "127.0.0.1:8080",
                Some("http://evil.example"),
                Some(&t)
            )),
            Some("Origin is another site")
        );
        assert_eq!(
            c.refuse(&head("127.0.0.1:8080", None, Some(&t))),
            Some("no Origin")
        );
        assert_eq!(
            c.refuse(&head("127.0.0.1:8080", ok, None)),
            Some("no token")
        );
        assert_eq!(
            c.refuse(&head("127.0.0.1:8080", ok, Some("00"))),
            Some("wrong token")
        );
        // DNS rebinding: the attacker's name for our address.
        assert_eq!(
            c.refuse(&head(
                "evil.example:8080",
                Some("http://evil.example:8080"),
                Some(&t)
            )),
            Some("Host is not the page's own address")
        );
        let other = Control::new(
            "127.0.0.1:8080".parse().unwrap(),
            std::sync::mpsc::sync_channel(1).0,
        )
        .unwrap();
        assert_ne!(other.token(), c.token(), "a token per run");
    }
}
