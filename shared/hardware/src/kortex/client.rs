//! A Kortex API client without Kinova's SDK: a TCP session (CreateSession, KeepAlive when idle,
//! GetMeasuredJointAngles as the slow fallback) and a UDP session (its own CreateSession,
//! BaseCyclic.RefreshFeedback at up to 1 kHz) with per-request timeouts, counted losses and
//! reconnection ([`ArmClient`]).

use super::wire::{self, uid, DecodeError, DecodedFrame, FrameType, HeaderFields, JointFeedback};
use prost::Message;
use serde::Deserialize;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Environment variables that override the configured credentials.
pub const ENV_USERNAME: &str = "KORTEX_USERNAME";
pub const ENV_PASSWORD: &str = "KORTEX_PASSWORD";

/// Login of an arm. Debug never shows the password, and nothing in this crate logs either field.
#[derive(Clone, Deserialize, PartialEq, Eq)]
pub struct Credentials {
    pub username: String,
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("username", &"<redacted>")
            .field("password", &"<redacted>")
            .finish()
    }
}

impl Credentials {
    /// The configured credentials, each field overridden by KORTEX_USERNAME / KORTEX_PASSWORD
    /// when set; Kinova's factory default admin/admin when neither gives one.
    pub fn from_config_or_env(configured: Option<&Credentials>) -> Credentials {
        let username = std::env::var(ENV_USERNAME)
            .ok()
            .or_else(|| configured.map(|c| c.username.clone()))
            .unwrap_or_else(|| "admin".into());
        let password = std::env::var(ENV_PASSWORD)
            .ok()
            .or_else(|| configured.map(|c| c.password.clone()))
            .unwrap_or_else(|| "admin".into());
        Credentials { username, password }
    }
}

#[derive(Debug, Error)]
pub enum KortexError {
    #[error("{peer}: {op}: {source}")]
    Io {
        peer: SocketAddr,
        op: &'static str,
        source: std::io::Error,
    },
    #[error("{peer}: no response to {function:#x} within {timeout:?}")]
    Timeout {
        peer: SocketAddr,
        function: u32,
        timeout: Duration,
    },
    #[error("{peer}: malformed frame: {source}")]
    Decode {
        peer: SocketAddr,
        source: DecodeError,
    },
    #[error("{peer}: {function:#x} refused: error {code}, sub-error {sub_code}: {message}")]
    Remote {
        peer: SocketAddr,
        function: u32,
        code: u16,
        sub_code: u16,
        message: String,
    },
    #[error("cannot resolve arm address {0}")]
    Resolve(String),
    #[error("{0}: not connected (reconnecting)")]
    NotConnected(String),
}

/// An error that retrying does not cure: a distinct, visible state (docs/hardware.md), retried
/// at growing intervals up to `permanent_backoff_max_ms`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PermanentError {
    /// The arm refused the login: wrong user name or password.
    AuthRefused,
    /// The host name does not resolve.
    UnknownHost,
    /// The arm answers in a protocol version or with a command set we do not speak.
    WrongFirmware,
}

impl std::fmt::Display for PermanentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PermanentError::AuthRefused => "login refused (wrong credentials)",
            PermanentError::UnknownHost => "unknown host",
            PermanentError::WrongFirmware => "unsupported firmware (protocol mismatch)",
        })
    }
}

impl KortexError {
    /// A refusal of CreateSession: wrong credentials.
    pub fn is_auth_refused(&self) -> bool {
        self.permanent() == Some(PermanentError::AuthRefused)
    }

    /// The permanent kind of this error, if it is one.
    pub fn permanent(&self) -> Option<PermanentError> {
        match self {
            KortexError::Remote { code, .. }
                if u32::from(*code) == wire::error_code::UNSUPPORTED =>
            {
                Some(PermanentError::WrongFirmware)
            }
            KortexError::Remote { function, .. } if *function == uid::CREATE_SESSION => {
                Some(PermanentError::AuthRefused)
            }
            KortexError::Decode {
                source: DecodeError::Version(_),
                ..
            } => Some(PermanentError::WrongFirmware),
            KortexError::Resolve(_) => Some(PermanentError::UnknownHost),
            _ => None,
        }
    }
}

/// Timing of one session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionOptions {
    /// Per-request timeout of RefreshFeedback (a few ms; the arm answers in about 1-2 ms).
    pub request_timeout: Duration,
    /// Timeout of connecting and of TCP calls (CreateSession, KeepAlive, joint angles).
    pub call_timeout: Duration,
    pub session_inactivity_ms: u32,
    pub connection_inactivity_ms: u32,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions {
            request_timeout: Duration::from_millis(3),
            call_timeout: Duration::from_millis(500),
            session_inactivity_ms: 35_000,
            connection_inactivity_ms: 20_000,
        }
    }
}

/// Counters of one arm's traffic; every loss and every malformed frame shows here.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ArmStats {
    /// RefreshFeedback requests sent.
    pub requests: u64,
    /// Feedback received in time and decoded.
    pub feedback: u64,
    /// Requests without a response within the timeout (lost or late datagrams).
    pub timeouts: u64,
    /// Responses that arrived after their request had timed out (discarded).
    pub late: u64,
    /// Datagrams or frames that did not decode.
    pub decode_errors: u64,
    /// Error responses from the arm.
    pub remote_errors: u64,
    /// Successful (re)connections after the first.
    pub reconnects: u64,
    /// Failed connection attempts.
    pub connect_failures: u64,
    /// Samples read over TCP (GetMeasuredJointAngles) while UDP was down.
    pub fallback_reads: u64,
    pub keepalives: u64,
}

fn session_info(creds: &Credentials, opts: &SessionOptions) -> Vec<u8> {
    wire::CreateSessionInfo {
        username: creds.username.clone(),
        session_inactivity_timeout: opts.session_inactivity_ms,
        password: creds.password.clone(),
        connection_inactivity_timeout: opts.connection_inactivity_ms,
    }
    .encode_to_vec()
}

/// Check a response header: an error code means the payload is an Error.
fn check_response(peer: SocketAddr, f: DecodedFrame) -> Result<DecodedFrame, KortexError> {
    if f.header.error_code != 0 {
        let message = wire::decode_message::<wire::Error>("Error", &f.payload)
            .map(|e| e.error_sub_string)
            .unwrap_or_default();
        return Err(KortexError::Remote {
            peer,
            function: f.header.function_uid,
            code: f.header.error_code,
            sub_code: f.header.error_sub_code,
            message,
        });
    }
    Ok(f)
}

/// The TCP session (port 10000).
pub struct TcpSession {
    peer: SocketAddr,
    stream: TcpStream,
    session_id: u16,
    next_message: u16,
    last_sent: Instant,
    opts: SessionOptions,
}

impl TcpSession {
    pub fn connect(
        peer: SocketAddr,
        creds: &Credentials,
        opts: &SessionOptions,
    ) -> Result<Self, KortexError> {
        let io = |op| move |source| KortexError::Io { peer, op, source };
        let stream = TcpStream::connect_timeout(&peer, opts.call_timeout).map_err(io("connect"))?;
        stream.set_nodelay(true).map_err(io("set_nodelay"))?;
        stream
            .set_read_timeout(Some(opts.call_timeout))
            .map_err(io("set_read_timeout"))?;
        let mut s = TcpSession {
            peer,
            stream,
            session_id: 0,
            next_message: 1,
            last_sent: Instant::now(),
            opts: *opts,
        };
        let resp = s.call(uid::CREATE_SESSION, &session_info(creds, opts))?;
        s.session_id = resp.header.session_id;
        Ok(s)
    }

    pub fn session_id(&self) -> u16 {
        self.session_id
    }

    /// One request and its response (notifications in between are skipped). A timeout or a
    /// malformed frame leaves the stream unusable: the caller drops the session.
    fn call(&mut self, function: u32, payload: &[u8]) -> Result<DecodedFrame, KortexError> {
        let peer = self.peer;
        let id = self.next_message;
        self.next_message = self.next_message.wrapping_add(1).max(1);
        let h = HeaderFields::request(self.session_id, id, function, payload.len());
        self.stream
            .write_all(&wire::tcp_wrap(&wire::encode_frame(&h, payload)))
            .map_err(|source| KortexError::Io {
                peer,
                op: "send",
                source,
            })?;
        self.last_sent = Instant::now();
        let deadline = Instant::now() + self.opts.call_timeout;
        loop {
            let f = self.read_frame(function, deadline)?;
            if f.header.frame_type == FrameType::Response && f.header.message_id == id {
                return check_response(peer, f);
            }
        }
    }

    fn read_frame(
        &mut self,
        function: u32,
        deadline: Instant,
    ) -> Result<DecodedFrame, KortexError> {
        let mut prefix = [0u8; wire::TCP_PREFIX_LEN];
        self.read_exact_by(&mut prefix, function, deadline)?;
        let len = wire::parse_tcp_prefix(&prefix).map_err(|source| KortexError::Decode {
            peer: self.peer,
            source,
        })?;
        let mut body = vec![0u8; len];
        self.read_exact_by(&mut body, function, deadline)?;
        wire::decode_frame(&body).map_err(|source| KortexError::Decode {
            peer: self.peer,
            source,
        })
    }

    fn read_exact_by(
        &mut self,
        buf: &mut [u8],
        function: u32,
        deadline: Instant,
    ) -> Result<(), KortexError> {
        let peer = self.peer;
        let mut done = 0;
        while done < buf.len() {
            match self.stream.read(&mut buf[done..]) {
                Ok(0) => {
                    return Err(KortexError::Io {
                        peer,
                        op: "receive",
                        source: ErrorKind::UnexpectedEof.into(),
                    })
                }
                Ok(n) => done += n,
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                Err(source) => {
                    return Err(KortexError::Io {
                        peer,
                        op: "receive",
                        source,
                    })
                }
            }
            if done < buf.len() && Instant::now() >= deadline {
                return Err(KortexError::Timeout {
                    peer,
                    function,
                    timeout: self.opts.call_timeout,
                });
            }
        }
        Ok(())
    }

    /// Send KeepAlive when no request went out for `idle` (Kinova's client: 150 ms). Returns
    /// whether one was sent.
    pub fn keep_alive_if_idle(&mut self, idle: Duration) -> Result<bool, KortexError> {
        if self.last_sent.elapsed() < idle {
            return Ok(false);
        }
        self.call(uid::KEEP_ALIVE, &[])?;
        Ok(true)
    }

    /// Base.GetMeasuredJointAngles: the slow (~40 Hz) fallback, rad in (-pi, pi].
    pub fn joint_angles(&mut self) -> Result<[f64; 7], KortexError> {
        let f = self.call(uid::GET_MEASURED_JOINT_ANGLES, &[])?;
        wire::decode_joint_angles(&f.payload).map_err(|source| KortexError::Decode {
            peer: self.peer,
            source,
        })
    }

    /// CloseSession, best effort.
    pub fn close(mut self) {
        let _ = self.call(uid::CLOSE_SESSION, &[]);
    }
}

/// The UDP session (port 10001) for BaseCyclic.
pub struct UdpSession {
    peer: SocketAddr,
    socket: UdpSocket,
    session_id: u16,
    next_message: u16,
    opts: SessionOptions,
    buf: Vec<u8>,
}

impl UdpSession {
    /// Create the UDP session (CreateSession over UDP, retried: the datagram may be lost).
    pub fn connect(
        peer: SocketAddr,
        creds: &Credentials,
        opts: &SessionOptions,
        stats: &mut ArmStats,
    ) -> Result<Self, KortexError> {
        let io = |op| move |source| KortexError::Io { peer, op, source };
        let local: SocketAddr = if peer.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        }
        .parse()
        .expect("literal");
        let socket = UdpSocket::bind(local).map_err(io("bind"))?;
        socket.connect(peer).map_err(io("connect"))?;
        let mut s = UdpSession {
            peer,
            socket,
            session_id: 0,
            next_message: 1,
            opts: *opts,
            buf: vec![0u8; wire::MAX_FRAME_LEN + 1],
        };
        let info = session_info(creds, opts);
        let mut last = None;
        for _ in 0..3 {
            match s.request(uid::CREATE_SESSION, &info, opts.call_timeout, stats) {
                Ok(f) => {
                    s.session_id = f.header.session_id;
                    return Ok(s);
                }
                Err(e @ KortexError::Timeout { .. }) => last = Some(e),
                Err(e) => return Err(e),
            }
        }
        Err(last.expect("three attempts"))
    }

    pub fn session_id(&self) -> u16 {
        self.session_id
    }

    fn request(
        &mut self,
        function: u32,
        payload: &[u8],
        timeout: Duration,
        stats: &mut ArmStats,
    ) -> Result<DecodedFrame, KortexError> {
        let peer = self.peer;
        let id = self.next_message;
        self.next_message = self.next_message.wrapping_add(1).max(1);
        let h = HeaderFields::request(self.session_id, id, function, payload.len());
        self.socket
            .send(&wire::encode_frame(&h, payload))
            .map_err(|source| KortexError::Io {
                peer,
                op: "send",
                source,
            })?;
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(KortexError::Timeout {
                    peer,
                    function,
                    timeout,
                });
            }
            self.socket
                .set_read_timeout(Some(left))
                .map_err(|source| KortexError::Io {
                    peer,
                    op: "set_read_timeout",
                    source,
                })?;
            let n = match self.socket.recv(&mut self.buf) {
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) =>
                {
                    continue
                }
                Err(source) => {
                    return Err(KortexError::Io {
                        peer,
                        op: "receive",
                        source,
                    })
                }
            };
            let f = match wire::decode_frame(&self.buf[..n]) {
                Ok(f) => f,
                Err(source) => return Err(KortexError::Decode { peer, source }),
            };
            if f.header.frame_type != FrameType::Response || f.header.message_id != id {
                // The answer to an earlier, timed-out request: counted and dropped.
                stats.late += 1;
                continue;
            }
            return check_response(peer, f);
        }
    }

    /// BaseCyclic.RefreshFeedback with the per-request timeout.
    pub fn refresh_feedback(&mut self, stats: &mut ArmStats) -> Result<JointFeedback, KortexError> {
        let timeout = self.opts.request_timeout;
        let f = self.request(uid::REFRESH_FEEDBACK, &[], timeout, stats)?;
        wire::decode_feedback(&f.payload).map_err(|source| KortexError::Decode {
            peer: self.peer,
            source,
        })
    }
}

/// Where an arm and how to talk to it (the `[[kortex.arm]]` tables of the config).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Host name or IP (Kinova's default 192.168.1.10). Required in a two-arm file; with
    /// `[[arms]]` it is the arm's `kortex` there and not written here (one home).
    #[serde(default)]
    pub host: String,
    #[serde(default = "default_tcp_port")]
    pub tcp_port: u16,
    #[serde(default = "default_udp_port")]
    pub udp_port: u16,
    /// Optional: else KORTEX_USERNAME / KORTEX_PASSWORD, else admin/admin.
    #[serde(default)]
    pub credentials: Option<Credentials>,
    #[serde(default = "default_request_timeout_us")]
    pub request_timeout_us: u64,
    #[serde(default = "default_call_timeout_ms")]
    pub call_timeout_ms: u64,
    /// UDP is reconnected after this many consecutive timeouts (ros_kortex gives up after 3).
    #[serde(default = "default_max_timeouts")]
    pub max_consecutive_timeouts: u32,
    #[serde(default = "default_keepalive_ms")]
    pub keepalive_idle_ms: u64,
    #[serde(default = "default_backoff_ms")]
    pub reconnect_backoff_ms: u64,
    #[serde(default = "default_session_inactivity")]
    pub session_inactivity_ms: u32,
    #[serde(default = "default_connection_inactivity")]
    pub connection_inactivity_ms: u32,
    /// After a permanent error (login refused, unknown host, wrong firmware) the retries back
    /// off from `reconnect_backoff_ms`, doubling, up to this (a wrong password is not tried
    /// again every 200 ms).
    #[serde(default = "default_permanent_backoff_max_ms")]
    pub permanent_backoff_max_ms: u64,
}

fn default_tcp_port() -> u16 {
    10000
}
fn default_udp_port() -> u16 {
    10001
}
fn default_request_timeout_us() -> u64 {
    3000
}
fn default_call_timeout_ms() -> u64 {
    500
}
fn default_max_timeouts() -> u32 {
    3
}
fn default_keepalive_ms() -> u64 {
    150
}
fn default_backoff_ms() -> u64 {
    200
}
fn default_session_inactivity() -> u32 {
    35_000
}
fn default_connection_inactivity() -> u32 {
    20_000
}
fn default_permanent_backoff_max_ms() -> u64 {
    5_000
}

impl ArmConfig {
    /// Defaults for `host` with the given ports.
    pub fn new(host: &str, tcp_port: u16, udp_port: u16) -> Self {
        ArmConfig {
            host: host.into(),
            tcp_port,
            udp_port,
            credentials: None,
            request_timeout_us: default_request_timeout_us(),
            call_timeout_ms: default_call_timeout_ms(),
            max_consecutive_timeouts: default_max_timeouts(),
            keepalive_idle_ms: default_keepalive_ms(),
            reconnect_backoff_ms: default_backoff_ms(),
            session_inactivity_ms: default_session_inactivity(),
            connection_inactivity_ms: default_connection_inactivity(),
            permanent_backoff_max_ms: default_permanent_backoff_max_ms(),
        }
    }

    pub fn options(&self) -> SessionOptions {
        SessionOptions {
            request_timeout: Duration::from_micros(self.request_timeout_us),
            call_timeout: Duration::from_millis(self.call_timeout_ms),
            session_inactivity_ms: self.session_inactivity_ms,
            connection_inactivity_ms: self.connection_inactivity_ms,
        }
    }

    fn resolve(&self, port: u16) -> Result<SocketAddr, KortexError> {
        (self.host.as_str(), port)
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .ok_or_else(|| KortexError::Resolve(format!("{}:{port}", self.host)))
    }
}

/// Where a reading came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadingSource {
    /// BaseCyclic.RefreshFeedback over UDP.
    Cyclic,
    /// Base.GetMeasuredJointAngles over TCP (no velocities).
    TcpFallback,
}

/// One joint sample of one arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmReading {
    /// rad, (-pi, pi].
    pub q: [f64; 7],
    /// rad/s; NaN from the TCP fallback, which has none.
    pub dq: [f64; 7],
    /// Feedback.frame_id (cyclic only).
    pub frame_id: Option<u32>,
    /// Per-actuator communication jitter, µs (cyclic only, else 0).
    pub jitter_comm_us: [u32; 7],
    /// CLOCK_MONOTONIC when the response arrived.
    pub t_receive_ns: u64,
    /// CLOCK_MONOTONIC when the request this reading answers was sent. The arm measured the
    /// reading no earlier than its last control cycle before the request arrived, so this is the
    /// reading's time for judging its age: a reply that is late (a slow link, a busy arm) carries
    /// data as old as its request, however fresh its arrival.
    pub t_request_ns: u64,
    pub source: ReadingSource,
}

/// One arm: both sessions, polled by the acquire loop, reconnecting on its own.
pub struct ArmClient {
    cfg: ArmConfig,
    creds: Credentials,
    tcp: Option<TcpSession>,
    udp: Option<UdpSession>,
    stats: ArmStats,
    consecutive_timeouts: u32,
    next_attempt: Instant,
    connected_once: bool,
    /// Connection attempts failed in a row, and the permanent error of the last one.
    failed_attempts: u32,
    permanent: Option<PermanentError>,
}

impl ArmClient {
    /// Does not connect yet: the first [`ArmClient::poll`] does.
    pub fn new(cfg: ArmConfig) -> Self {
        let creds = Credentials::from_config_or_env(cfg.credentials.as_ref());
        ArmClient {
            cfg,
            creds,
            tcp: None,
            udp: None,
            stats: ArmStats::default(),
            consecutive_timeouts: 0,
            next_attempt: Instant::now(),
            connected_once: false,
            failed_attempts: 0,
            permanent: None,
        }
    }

    /// The permanent error the last connection attempt ended with (None once connected).
    pub fn permanent_error(&self) -> Option<PermanentError> {
        self.permanent
    }

    /// The wait before the next attempt after `failed` attempts failed in a row: the backoff,
    /// doubling after a permanent error up to `permanent_backoff_max_ms`.
    fn retry_delay(&self, failed: u32, permanent: bool) -> Duration {
        let base = self.cfg.reconnect_backoff_ms.max(1);
        let ms = if permanent {
            let doubled = base.saturating_mul(1u64 << failed.saturating_sub(1).min(20));
            doubled.min(self.cfg.permanent_backoff_max_ms.max(base))
        } else {
            base
        };
        Duration::from_millis(ms)
    }

    pub fn stats(&self) -> ArmStats {
        self.stats
    }

    pub fn is_cyclic(&self) -> bool {
        self.udp.is_some()
    }

    pub fn host(&self) -> &str {
        &self.cfg.host
    }

    /// Open whatever session is missing (both when the TCP one is gone). Errors keep the
    /// backoff so that a dead arm costs one attempt per backoff period.
    pub fn connect(&mut self) -> Result<(), KortexError> {
        let opts = self.cfg.options();
        let result: Result<(), KortexError> = (|| {
            if self.tcp.is_none() {
                self.udp = None;
                let addr = self.cfg.resolve(self.cfg.tcp_port)?;
                self.tcp = Some(TcpSession::connect(addr, &self.creds, &opts)?);
            }
            if self.udp.is_none() {
                let addr = self.cfg.resolve(self.cfg.udp_port)?;
                self.udp = Some(UdpSession::connect(
                    addr,
                    &self.creds,
                    &opts,
                    &mut self.stats,
                )?);
                self.consecutive_timeouts = 0;
            }
            Ok(())
        })();
        match &result {
            Ok(()) => {
                if self.connected_once {
                    self.stats.reconnects += 1;
                }
                self.connected_once = true;
                if let Some(p) = self.permanent.take() {
                    tracing::info!(host = %self.cfg.host, was = %p, "kortex arm accepts us again");
                }
                self.failed_attempts = 0;
                tracing::info!(host = %self.cfg.host, "kortex sessions up");
            }
            Err(e) => {
                self.stats.connect_failures += 1;
                self.failed_attempts = self.failed_attempts.saturating_add(1);
                let permanent = e.permanent();
                let delay = self.retry_delay(self.failed_attempts, permanent.is_some());
                self.next_attempt = Instant::now() + delay;
                let newly = permanent.is_some() && permanent != self.permanent;
                self.permanent = permanent;
                // Rate-limited: the first failure, each new permanent error, then at powers of
                // two; the error text never holds the credentials.
                if newly {
                    tracing::error!(
                        host = %self.cfg.host,
                        error = %e,
                        retry_in_ms = delay.as_millis() as u64,
                        "kortex arm refuses us permanently: {}",
                        permanent.expect("permanent")
                    );
                } else if self.failed_attempts.is_power_of_two() {
                    tracing::warn!(
                        host = %self.cfg.host,
                        error = %e,
                        attempts = self.failed_attempts,
                        retry_in_ms = delay.as_millis() as u64,
                        "kortex connect failed"
                    );
                }
            }
        }
        result
    }

    /// One sample: RefreshFeedback over UDP; while UDP is down, GetMeasuredJointAngles over
    /// TCP. Every error is counted in [`ArmClient::stats`] and the failing session is dropped
    /// for reconnection when it is unusable.
    pub fn poll(&mut self) -> Result<ArmReading, KortexError> {
        if (self.tcp.is_none() || self.udp.is_none()) && Instant::now() >= self.next_attempt {
            if let Err(e) = self.connect() {
                // A failed UDP session still leaves the TCP fallback below.
                if self.tcp.is_none() {
                    return Err(e);
                }
            }
        }
        if let Some(tcp) = self.tcp.as_mut() {
            match tcp.keep_alive_if_idle(Duration::from_millis(self.cfg.keepalive_idle_ms)) {
                Ok(sent) => self.stats.keepalives += u64::from(sent),
                Err(e) => {
                    self.drop_tcp(&e);
                    return Err(e);
                }
            }
        }
        if let Some(udp) = self.udp.as_mut() {
            self.stats.requests += 1;
            let t_request_ns = crate::monotonic_ns();
            return match udp.refresh_feedback(&mut self.stats) {
                Ok(fb) => {
                    self.stats.feedback += 1;
                    self.consecutive_timeouts = 0;
                    Ok(ArmReading {
                        q: fb.q,
                        dq: fb.dq,
                        frame_id: Some(fb.frame_id),
                        jitter_comm_us: fb.jitter_comm_us,
                        t_receive_ns: crate::monotonic_ns(),
                        t_request_ns,
                        source: ReadingSource::Cyclic,
                    })
                }
                Err(e) => {
                    self.count(&e);
                    let unusable = match &e {
                        KortexError::Timeout { .. } => {
                            self.consecutive_timeouts += 1;
                            self.consecutive_timeouts >= self.cfg.max_consecutive_timeouts
                        }
                        KortexError::Io { .. } => true,
                        KortexError::Remote { sub_code, .. } => {
                            *sub_code == wire::error_code::SUB_NO_SESSION as u16
                        }
                        _ => false,
                    };
                    if unusable {
                        tracing::warn!(host = %self.cfg.host, error = %e, "kortex UDP session dropped");
                        self.udp = None;
                        self.next_attempt =
                            Instant::now() + Duration::from_millis(self.cfg.reconnect_backoff_ms);
                    }
                    Err(e)
                }
            };
        }
        let Some(tcp) = self.tcp.as_mut() else {
            return Err(KortexError::NotConnected(self.cfg.host.clone()));
        };
        let t_request_ns = crate::monotonic_ns();
        match tcp.joint_angles() {
            Ok(q) => {
                self.stats.fallback_reads += 1;
                Ok(ArmReading {
                    q,
                    dq: [f64::NAN; 7],
                    frame_id: None,
                    jitter_comm_us: [0; 7],
                    t_receive_ns: crate::monotonic_ns(),
                    t_request_ns,
                    source: ReadingSource::TcpFallback,
                })
            }
            Err(e) => {
                self.count(&e);
                self.drop_tcp(&e);
                Err(e)
            }
        }
    }

    fn count(&mut self, e: &KortexError) {
        match e {
            KortexError::Timeout { .. } => self.stats.timeouts += 1,
            KortexError::Decode { .. } => self.stats.decode_errors += 1,
            KortexError::Remote { .. } => self.stats.remote_errors += 1,
            _ => {}
        }
    }

    fn drop_tcp(&mut self, e: &KortexError) {
        tracing::warn!(host = %self.cfg.host, error = %e, "kortex TCP session dropped");
        self.tcp = None;
        self.udp = None;
        self.next_attempt = Instant::now() + Duration::from_millis(self.cfg.reconnect_backoff_ms);
    }

    /// CloseSession on TCP, best effort.
    pub fn close(mut self) {
        self.udp = None;
        if let Some(t) = self.tcp.take() {
            t.close();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permanent_errors_are_told_apart_from_transient_ones() {
        let peer: SocketAddr = "127.0.0.1:10000".parse().unwrap();
        let remote = |function, code| KortexError::Remote {
            peer,
            function,
            code,
            sub_code: 0,
            message: String::new(),
        };
        assert_eq!(
            remote(uid::CREATE_SESSION, wire::error_code::DEVICE as u16).permanent(),
            Some(PermanentError::AuthRefused)
        );
        assert_eq!(
            remote(uid::REFRESH_FEEDBACK, wire::error_code::UNSUPPORTED as u16).permanent(),
            Some(PermanentError::WrongFirmware)
        );
        let version = KortexError::Decode {
            peer,
            source: DecodeError::Version(2),
        };
        assert_eq!(version.permanent(), Some(PermanentError::WrongFirmware));
        assert_eq!(
            KortexError::Resolve("arm-1.invalid:10000".into()).permanent(),
            Some(PermanentError::UnknownHost)
        );
        let timeout = KortexError::Timeout {
            peer,
            function: uid::REFRESH_FEEDBACK,
            timeout: Duration::from_millis(3),
        };
        assert_eq!(timeout.permanent(), None);
        assert_eq!(
            remote(uid::REFRESH_FEEDBACK, wire::error_code::DEVICE as u16).permanent(),
            None
        );
    }

    #[test]
    fn permanent_errors_back_off_doubling_to_the_limit() {
        let mut cfg = ArmConfig::new("127.0.0.1", 1, 1);
        cfg.reconnect_backoff_ms = 200;
        cfg.permanent_backoff_max_ms = 5_000;
        let c = ArmClient::new(cfg);
        let ms = |n, p| c.retry_delay(n, p).as_millis() as u64;
        assert_eq!((ms(1, false), ms(7, false)), (200, 200));
        assert_eq!(
            [1, 2, 3, 4, 5, 6, 40].map(|n| ms(n, true)),
            [200, 400, 800, 1600, 3200, 5000, 5000]
        );
    }
}
