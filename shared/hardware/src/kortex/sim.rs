//! A simulated Gen3 that speaks the Kortex wire protocol on real sockets: sessions over TCP and
//! UDP (wrong credentials refused), KeepAlive, GetMeasuredJointAngles and RefreshFeedback from a
//! joint trajectory, with injectable loss, delay and jitter, and faults switched on for a while
//! at run time ([`SimFaults`]: the link dropped, replies delayed, logins refused, NaN joints;
//! the `--control` socket of clearance-sim-gen3). The library half of the clearance-sim-gen3
//! binary, also started as threads by tests.

use super::client::Credentials;
use super::wire::{self, error_code, uid, DecodedFrame, FrameType, HeaderFields};
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::io::{ErrorKind, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Joint angles (rad) and velocities (rad/s) of the simulated arm at time `t` since start.
pub trait Trajectory: Send + Sync + 'static {
    fn at(&self, t: Duration) -> ([f64; 7], [f64; 7]);
}

/// A fixed pose.
pub struct Still(pub [f64; 7]);

impl Trajectory for Still {
    fn at(&self, _t: Duration) -> ([f64; 7], [f64; 7]) {
        (self.0, [0.0; 7])
    }
}

/// Samples at a fixed rate (e.g. a mock scenario's arm): sample `i` from `i / rate_hz` on;
/// after the end the arm stands still at the last pose, with velocity 0.
pub struct Sampled {
    pub rate_hz: f64,
    pub samples: Vec<([f64; 7], [f64; 7])>,
}

impl Trajectory for Sampled {
    fn at(&self, t: Duration) -> ([f64; 7], [f64; 7]) {
        let i = (t.as_secs_f64() * self.rate_hz) as usize;
        match (self.samples.get(i), self.samples.last()) {
            (Some(s), _) => *s,
            // Held at the end: the last pose does not move (its velocity was that of a
            // trajectory still under way).
            (None, Some((q, _))) => (*q, [0.0; 7]),
            (None, None) => ([0.0; 7], [0.0; 7]),
        }
    }
}

/// What to inject on the UDP feedback path.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Impairments {
    /// Drop the response to every n-th RefreshFeedback request (0 = never): exact counts for tests.
    pub drop_every: u64,
    /// Drop each response with this probability (seeded).
    pub drop_probability: f64,
    /// Delay every response by this much ...
    pub delay: Duration,
    /// ... plus a uniform random extra in [0, jitter].
    pub jitter: Duration,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct SimConfig {
    pub bind: IpAddr,
    /// 0 = ephemeral.
    pub tcp_port: u16,
    /// 0 = ephemeral.
    pub udp_port: u16,
    pub credentials: Credentials,
    pub impairments: Impairments,
}

impl SimConfig {
    /// Loopback, ephemeral ports, admin/admin, no impairments.
    pub fn loopback() -> Self {
        SimConfig {
            bind: IpAddr::from([127, 0, 0, 1]),
            tcp_port: 0,
            udp_port: 0,
            credentials: Credentials {
                username: "admin".into(),
                password: "admin".into(),
            },
            impairments: Impairments::default(),
        }
    }
}

/// What the simulator saw and did.
#[derive(Debug, Default)]
pub struct SimCounters {
    pub sessions: AtomicU64,
    pub refused_logins: AtomicU64,
    pub feedback_requests: AtomicU64,
    pub feedback_dropped: AtomicU64,
    pub feedback_sent: AtomicU64,
    pub keepalives: AtomicU64,
    pub joint_angle_requests: AtomicU64,
    pub malformed: AtomicU64,
}

/// Faults switched on for a while, at run time (the `--control` commands of clearance-sim-gen3).
#[derive(Debug, Default)]
pub struct SimFaults {
    windows: Mutex<FaultWindows>,
}

#[derive(Debug, Default)]
struct FaultWindows {
    /// Every connection is closed and new ones refused until then.
    link_down_until: Option<Instant>,
    /// Bumped by each drop-link: a connection opened before it closes.
    link_drops: u64,
    /// Every reply delayed by `.0` until `.1`.
    delay: Option<(Duration, Instant)>,
    refuse_login_until: Option<Instant>,
    nan_until: Option<Instant>,
}

fn active(until: Option<Instant>, now: Instant) -> bool {
    until.is_some_and(|u| now < u)
}

impl SimFaults {
    fn windows(&self) -> std::sync::MutexGuard<'_, FaultWindows> {
        self.windows.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Close every client connection (TCP sessions and UDP sessions alike) and refuse new ones
    /// for `down`.
    pub fn drop_link(&self, down: Duration) {
        let mut w = self.windows();
        w.link_down_until = Some(Instant::now() + down);
        w.link_drops += 1;
    }

    /// Delay each reply by `by` for `duration`.
    pub fn delay(&self, by: Duration, duration: Duration) {
        self.windows().delay = Some((by, Instant::now() + duration));
    }

    /// Answer every login with the wrong-credentials error for `duration`.
    pub fn refuse_login(&self, duration: Duration) {
        self.windows().refuse_login_until = Some(Instant::now() + duration);
    }

    /// Report NaN joint positions for `duration`.
    pub fn nan(&self, duration: Duration) {
        self.windows().nan_until = Some(Instant::now() + duration);
    }

    pub fn link_down(&self) -> bool {
        active(self.windows().link_down_until, Instant::now())
    }

    pub fn link_drops(&self) -> u64 {
        self.windows().link_drops
    }

    /// The extra delay of a reply sent now.
    pub fn reply_delay(&self) -> Duration {
        match self.windows().delay {
            Some((by, until)) if Instant::now() < until => by,
            _ => Duration::ZERO,
        }
    }

    pub fn refusing_login(&self) -> bool {
        active(self.windows().refuse_login_until, Instant::now())
    }

    pub fn nan_joints(&self) -> bool {
        active(self.windows().nan_until, Instant::now())
    }

    /// One control command: `drop-link MS`, `delay MS DURATION_MS`, `refuse-login DURATION_MS`,
    /// `nan DURATION_MS`. The error names what was wrong.
    pub fn command(&self, line: &str) -> Result<(), String> {
        use crate::sim_control::{millis_args, words};
        let (name, args) = words(line);
        match name {
            "drop-link" => self.drop_link(millis_args(name, &args, 1)?[0]),
            "delay" => {
                let a = millis_args(name, &args, 2)?;
                self.delay(a[0], a[1]);
            }
            "refuse-login" => self.refuse_login(millis_args(name, &args, 1)?[0]),
            "nan" => self.nan(millis_args(name, &args, 1)?[0]),
            "" => return Err("empty command".into()),
            _ => {
                return Err(format!(
                    "unknown command {name:?} (drop-link MS, delay MS DURATION_MS, refuse-login DURATION_MS, nan DURATION_MS)"
                ))
            }
        }
        Ok(())
    }
}

/// A running simulated arm; stops (closing every socket) on [`SimGen3::stop`] or drop.
pub struct SimGen3 {
    tcp_addr: SocketAddr,
    udp_addr: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    counters: Arc<SimCounters>,
    faults: Arc<SimFaults>,
}

struct Shared {
    creds: Credentials,
    trajectory: Arc<dyn Trajectory>,
    start: Instant,
    frame_id: AtomicU64,
    next_session: AtomicU64,
    stop: Arc<AtomicBool>,
    counters: Arc<SimCounters>,
    faults: Arc<SimFaults>,
}

impl Shared {
    fn new_session(&self) -> u16 {
        self.counters.sessions.fetch_add(1, Ordering::Relaxed);
        (self.next_session.fetch_add(1, Ordering::Relaxed) % 0xFFFF + 1) as u16
    }

    fn login(&self, payload: &[u8]) -> bool {
        if self.faults.refusing_login() {
            return false;
        }
        match wire::decode_message::<wire::CreateSessionInfo>("CreateSessionInfo", payload) {
            Ok(i) => i.username == self.creds.username && i.password == self.creds.password,
            Err(_) => false,
        }
    }

    /// The trajectory now, NaN positions while the `nan` fault is on.
    fn joints(&self) -> ([f64; 7], [f64; 7]) {
        let (q, dq) = self.trajectory.at(self.start.elapsed());
        if self.faults.nan_joints() {
            return ([f64::NAN; 7], dq);
        }
        (q, dq)
    }

    fn feedback(&self) -> Vec<u8> {
        let (q, dq) = self.joints();
        let frame_id = self.frame_id.fetch_add(1, Ordering::Relaxed) as u32;
        wire::Feedback {
            frame_id,
            base: Some(wire::BaseFeedback::default()),
            actuators: (0..7)
                .map(|j| wire::ActuatorFeedback {
                    command_id: frame_id,
                    jitter_comm: 50 + j as u32,
                    position: wire::rad_to_deg_positive(q[j]),
                    velocity: dq[j].to_degrees() as f32,
                    temperature_core: 35.0,
                    ..Default::default()
                })
                .collect(),
        }
        .encode_to_vec()
    }

    fn joint_angles(&self) -> Vec<u8> {
        let (q, _) = self.joints();
        wire::JointAngles {
            joint_angles: (0..7)
                .map(|j| wire::JointAngle {
                    joint_identifier: j as u32,
                    value: wire::rad_to_deg_positive(q[j]),
                })
                .collect(),
        }
        .encode_to_vec()
    }
}

fn error_response(req: &HeaderFields, session: u16, sub: u32, text: &str) -> Vec<u8> {
    let payload = wire::Error {
        error_code: error_code::DEVICE,
        error_sub_code: sub,
        error_sub_string: text.into(),
    }
    .encode_to_vec();
    let h = HeaderFields::response_to(
        req,
        session,
        (error_code::DEVICE as u16, sub as u16),
        payload.len(),
    );
    wire::encode_frame(&h, &payload)
}

fn ok_response(req: &HeaderFields, session: u16, payload: &[u8]) -> Vec<u8> {
    wire::encode_frame(
        &HeaderFields::response_to(req, session, (0, 0), payload.len()),
        payload,
    )
}

impl SimGen3 {
    pub fn start(cfg: SimConfig, trajectory: Arc<dyn Trajectory>) -> std::io::Result<Self> {
        let listener = TcpListener::bind((cfg.bind, cfg.tcp_port))?;
        listener.set_nonblocking(true)?;
        let udp = UdpSocket::bind((cfg.bind, cfg.udp_port))?;
        udp.set_read_timeout(Some(Duration::from_millis(20)))?;
        let tcp_addr = listener.local_addr()?;
        let udp_addr = udp.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(SimCounters::default());
        let faults = Arc::new(SimFaults::default());
        let shared = Arc::new(Shared {
            creds: cfg.credentials.clone(),
            trajectory,
            start: Instant::now(),
            frame_id: AtomicU64::new(1),
            next_session: AtomicU64::new(0),
            stop: stop.clone(),
            counters: counters.clone(),
            faults: faults.clone(),
        });
        let mut threads = Vec::new();
        let s = shared.clone();
        threads.push(std::thread::spawn(move || accept_loop(listener, s)));
        let s = shared.clone();
        let imp = cfg.impairments;
        threads.push(std::thread::spawn(move || udp_loop(udp, s, imp)));
        Ok(SimGen3 {
            tcp_addr,
            udp_addr,
            stop,
            threads,
            counters,
            faults,
        })
    }

    /// The faults to switch on while it runs.
    pub fn faults(&self) -> Arc<SimFaults> {
        self.faults.clone()
    }

    pub fn tcp_addr(&self) -> SocketAddr {
        self.tcp_addr
    }

    pub fn udp_addr(&self) -> SocketAddr {
        self.udp_addr
    }

    pub fn counters(&self) -> &SimCounters {
        &self.counters
    }

    /// Blocks until stopped by [`SimGen3::stop_flag`] (the binary's SIGTERM path).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for SimGen3 {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: TcpListener, s: Arc<Shared>) {
    let mut conns = Vec::new();
    while !s.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) if s.faults.link_down() => {
                // The link is down: the connection is refused (closed at once).
                let _ = stream.shutdown(std::net::Shutdown::Both);
            }
            Ok((stream, _)) => {
                let s = s.clone();
                conns.push(std::thread::spawn(move || serve_tcp(stream, s)));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(e) => {
                tracing::warn!(error = %e, "sim-gen3 accept");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    for c in conns {
        let _ = c.join();
    }
}

/// Take one complete prefixed frame off the front of `buf`, if there is one.
fn take_tcp_frame(buf: &mut Vec<u8>) -> Option<Result<DecodedFrame, wire::DecodeError>> {
    if buf.len() < wire::TCP_PREFIX_LEN {
        return None;
    }
    let len = match wire::parse_tcp_prefix(buf) {
        Ok(len) => len,
        Err(e) => return Some(Err(e)),
    };
    if buf.len() < wire::TCP_PREFIX_LEN + len {
        return None;
    }
    let frame: Vec<u8> = buf
        .drain(..wire::TCP_PREFIX_LEN + len)
        .skip(wire::TCP_PREFIX_LEN)
        .collect();
    Some(wire::decode_frame(&frame))
}

fn serve_tcp(mut stream: TcpStream, s: Arc<Shared>) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
    let _ = stream.set_nodelay(true);
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let mut session: Option<u16> = None;
    let generation = s.faults.link_drops();
    while !s.stop.load(Ordering::Relaxed) {
        if s.faults.link_drops() != generation {
            break; // drop-link: this connection is cut
        }
        if !crate::sim_io::read_into(&mut stream, &mut chunk, &mut buf) {
            return;
        }
        while let Some(frame) = take_tcp_frame(&mut buf) {
            let Ok(f) = frame else {
                // A corrupt stream cannot be resynchronised: close it, as the arm does.
                s.counters.malformed.fetch_add(1, Ordering::Relaxed);
                return;
            };
            let Some(reply) = handle(&s, &f, &mut session, true) else {
                continue;
            };
            let delay = s.faults.reply_delay();
            if !delay.is_zero() {
                std::thread::sleep(delay);
            }
            if stream.write_all(&wire::tcp_wrap(&reply)).is_err() {
                return;
            }
        }
    }
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

/// The response to one request (None: no response, e.g. to a response frame).
fn handle(s: &Shared, f: &DecodedFrame, session: &mut Option<u16>, tcp: bool) -> Option<Vec<u8>> {
    let h = &f.header;
    if h.frame_type != FrameType::Request {
        return None;
    }
    if h.function_uid == uid::CREATE_SESSION {
        if !s.login(&f.payload) {
            s.counters.refused_logins.fetch_add(1, Ordering::Relaxed);
            return Some(error_response(
                h,
                0,
                error_code::SUB_NOT_AUTHENTICATED,
                "session not authenticated",
            ));
        }
        let id = s.new_session();
        *session = Some(id);
        return Some(ok_response(h, id, &[]));
    }
    let Some(id) = *session else {
        return Some(error_response(
            h,
            0,
            error_code::SUB_NO_SESSION,
            "no session",
        ));
    };
    match (h.function_uid, tcp) {
        (uid::KEEP_ALIVE, _) => {
            s.counters.keepalives.fetch_add(1, Ordering::Relaxed);
            Some(ok_response(h, id, &[]))
        }
        (uid::CLOSE_SESSION, _) => {
            *session = None;
            Some(ok_response(h, id, &[]))
        }
        (uid::GET_MEASURED_JOINT_ANGLES, true) => {
            s.counters
                .joint_angle_requests
                .fetch_add(1, Ordering::Relaxed);
            Some(ok_response(h, id, &s.joint_angles()))
        }
        (uid::REFRESH_FEEDBACK, false) => {
            s.counters.feedback_requests.fetch_add(1, Ordering::Relaxed);
            Some(ok_response(h, id, &s.feedback()))
        }
        _ => Some(error_response(h, id, 0, "unsupported method")),
    }
}

fn udp_loop(socket: UdpSocket, s: Arc<Shared>, imp: Impairments) {
    let mut sessions: HashMap<SocketAddr, u16> = HashMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(imp.seed);
    let mut buf = vec![0u8; wire::MAX_FRAME_LEN];
    // Delayed responses go through a sender thread so that the receive loop never sleeps
    // (static impairments, or a `delay` fault switched on at run time).
    let delayed = {
        let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>, SocketAddr)>();
        let out = socket.try_clone().expect("clone UDP socket");
        let handle = std::thread::spawn(move || {
            for (due, bytes, to) in rx {
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
                let _ = out.send_to(&bytes, to);
            }
        });
        (tx, handle)
    };
    let mut n_feedback = 0u64;
    let mut generation = s.faults.link_drops();
    while !s.stop.load(Ordering::Relaxed) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(_) => continue,
        };
        if s.faults.link_drops() != generation {
            generation = s.faults.link_drops();
            sessions.clear(); // drop-link: every UDP session is gone too
        }
        if s.faults.link_down() {
            continue;
        }
        let Ok(f) = wire::decode_frame(&buf[..n]) else {
            s.counters.malformed.fetch_add(1, Ordering::Relaxed);
            continue;
        };
        let mut session = sessions.get(&from).copied();
        let Some(reply) = handle(&s, &f, &mut session, false) else {
            continue;
        };
        match session {
            Some(id) => sessions.insert(from, id),
            None => sessions.remove(&from),
        };
        if f.header.function_uid == uid::REFRESH_FEEDBACK && session.is_some() {
            n_feedback += 1;
            let every = imp.drop_every > 0 && n_feedback.is_multiple_of(imp.drop_every);
            if every || (imp.drop_probability > 0.0 && rng.gen_bool(imp.drop_probability.min(1.0)))
            {
                s.counters.feedback_dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        }
        let jitter = if imp.jitter.is_zero() {
            Duration::ZERO
        } else {
            imp.jitter.mul_f64(rng.gen::<f64>())
        };
        let delay = imp.delay + jitter + s.faults.reply_delay();
        if delay.is_zero() {
            let _ = socket.send_to(&reply, from);
        } else {
            let _ = delayed.0.send((Instant::now() + delay, reply, from));
        }
        if f.header.function_uid == uid::REFRESH_FEEDBACK && session.is_some() {
            s.counters.feedback_sent.fetch_add(1, Ordering::Relaxed);
        }
    }
    let (tx, handle) = delayed;
    drop(tx);
    let _ = handle.join();
}
