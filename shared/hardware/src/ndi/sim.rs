//! A simulated NDI Polaris Vega speaking the Combined API on a real TCP socket, in the dialect
//! real clients use (PlusToolkit/ndicapi, scikit-surgerynditracker, our own
//! [`super::capi::CapiClient`]): INIT, VER, PHSR, PHRQ, PHF, PVWR, PINIT, PENA, PDIS, TSTART,
//! TSTOP, BX, TX and BX2, with the state machine a Vega enforces (nothing but INIT and VER
//! before INIT, tool set-up only outside tracking, PINIT before PENA, a tool reported only once
//! enabled, frames only while tracking) and its ERRORxx codes (docs/hardware.md lists them).
//! Configurable tool poses, a missing tool, out of volume, CRC corruption, and faults switched
//! on for a while at run time ([`NdiFaults`]: silence, a frozen frame, out of volume). The
//! library half of clearance-sim-ndi, also used by tests.

use super::capi::{
    crc16, encode_bx, encode_bx2, encode_tx, BxReply, BxTool, PORT_OUT_OF_VOLUME,
    PORT_PARTIALLY_OUT_OF_VOLUME,
};
use super::{MarkerPose, PoseProblem};
use std::io::{ErrorKind, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One simulated tool (marker).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimTool {
    pub pose: MarkerPose,
    pub missing: bool,
    pub out_of_volume: bool,
}

/// What the sensor does; change it while running with [`SimNdi::update`].
#[derive(Clone, Debug, PartialEq)]
pub struct SimBehaviour {
    pub tools: Vec<SimTool>,
    /// Frame counter rate (Vega ST/VT: 60 Hz).
    pub rate_hz: f64,
    /// Corrupt the CRC of every n-th frame reply (BX, TX, BX2; 0 = never).
    pub corrupt_every: u64,
    /// Answer nothing at all (the connection stays open).
    pub silent: bool,
}

/// The `Freeze Tag` line of the simulator's `VER:0` reply unless told otherwise. It is not one
/// of the firmware versions scikit-surgerynditracker polls with TX, so that client uses BX;
/// "Polaris Vega 008" makes it use TX.
pub const DEFAULT_FREEZE_TAG: &str = "Polaris Vega 009.002";

/// The Vega's error codes the simulator answers with (`ERRORxx`).
pub mod error {
    pub const INVALID_COMMAND: u8 = 0x01;
    pub const COMMAND_TOO_SHORT: u8 = 0x03;
    pub const BAD_CRC: u8 = 0x04;
    pub const WRONG_PARAMETER_COUNT: u8 = 0x07;
    pub const INVALID_PORT_HANDLE: u8 = 0x08;
    pub const INVALID_PRIORITY: u8 = 0x09;
    pub const INVALID_IN_MODE: u8 = 0x0C;
    pub const PORT_NOT_INITIALIZED: u8 = 0x0E;
    pub const NOT_INITIALIZED: u8 = 0x10;
    pub const PARAMETER_OUT_OF_RANGE: u8 = 0x23;
}

/// Port status bits as PHSR, BX and TX report them.
const PORT_OCCUPIED: u32 = 0x01;
const PORT_INITIALIZED: u32 = 0x10;
const PORT_ENABLED: u32 = 0x20;

struct Shared {
    behaviour: Mutex<SimBehaviour>,
    faults: Mutex<Windows>,
    stop: Arc<AtomicBool>,
    frames_served: AtomicU64,
    start: Instant,
    freeze_tag: String,
}

#[derive(Default)]
struct Windows {
    silent_until: Option<Instant>,
    /// Until then every frame reply carries this frame number and these tools.
    frozen: Option<(Instant, u32, Vec<SimTool>)>,
    out_of_volume_until: Option<Instant>,
    /// Tool (0-based) reported missing until then: one cart's marker hidden.
    missing_until: Vec<(usize, Instant)>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    fn frame_now(&self, rate_hz: f64) -> u32 {
        (self.start.elapsed().as_secs_f64() * rate_hz) as u32
    }

    fn silent(&self) -> bool {
        let now = Instant::now();
        lock(&self.behaviour).silent || lock(&self.faults).silent_until.is_some_and(|u| now < u)
    }
}

/// Faults switched on for a while at run time (the `--control` commands of clearance-sim-ndi).
#[derive(Clone)]
pub struct NdiFaults(Arc<Shared>);

impl NdiFaults {
    /// Answer nothing, to any command, for `d`.
    pub fn silence(&self, d: Duration) {
        lock(&self.0.faults).silent_until = Some(Instant::now() + d);
    }

    /// Keep the frame number and every tool's pose as they are now for `d`.
    pub fn freeze(&self, d: Duration) {
        let (frame, tools) = {
            let b = lock(&self.0.behaviour);
            (self.0.frame_now(b.rate_hz), b.tools.clone())
        };
        lock(&self.0.faults).frozen = Some((Instant::now() + d, frame, tools));
    }

    /// Report every tool out of the measurement volume (no transform) for `d`.
    pub fn out_of_volume(&self, d: Duration) {
        lock(&self.0.faults).out_of_volume_until = Some(Instant::now() + d);
    }

    /// Report tool `tool` (1-based, the `--tool` order) missing for `d`, the others as they are.
    pub fn missing(&self, tool: usize, d: Duration) {
        let mut w = lock(&self.0.faults);
        w.missing_until.retain(|(t, _)| *t + 1 != tool);
        w.missing_until
            .push((tool.saturating_sub(1), Instant::now() + d));
    }

    /// One control command: `silence MS`, `freeze MS`, `out-of-volume MS`, `missing TOOL MS`.
    pub fn command(&self, line: &str) -> Result<(), String> {
        use crate::sim_control::{millis_args, words};
        let (name, args) = words(line);
        match name {
            "silence" => self.silence(millis_args(name, &args, 1)?[0]),
            "freeze" => self.freeze(millis_args(name, &args, 1)?[0]),
            "out-of-volume" => self.out_of_volume(millis_args(name, &args, 1)?[0]),
            "missing" => {
                let tool = args
                    .first()
                    .and_then(|t| t.parse::<usize>().ok())
                    .filter(|t| *t >= 1)
                    .ok_or_else(|| "missing TOOL MS: TOOL is a tool number from 1".to_owned())?;
                self.missing(tool, millis_args(name, &args[1..], 1)?[0]);
            }
            "" => return Err("empty command".into()),
            _ => {
                return Err(format!(
                    "unknown command {name:?} (silence MS, freeze MS, out-of-volume MS, missing TOOL MS)"
                ))
            }
        }
        Ok(())
    }
}

pub struct SimNdi {
    addr: SocketAddr,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl SimNdi {
    /// Listen on `bind:port` (0 = ephemeral).
    pub fn start(bind: IpAddr, port: u16, behaviour: SimBehaviour) -> std::io::Result<Self> {
        Self::start_with_firmware(bind, port, behaviour, DEFAULT_FREEZE_TAG)
    }

    /// [`SimNdi::start`] with the `Freeze Tag` its `VER:0` reply names.
    pub fn start_with_firmware(
        bind: IpAddr,
        port: u16,
        behaviour: SimBehaviour,
        freeze_tag: &str,
    ) -> std::io::Result<Self> {
        let listener = TcpListener::bind((bind, port))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            behaviour: Mutex::new(behaviour),
            faults: Mutex::new(Windows::default()),
            stop: Arc::new(AtomicBool::new(false)),
            frames_served: AtomicU64::new(0),
            start: Instant::now(),
            freeze_tag: freeze_tag.to_string(),
        });
        let s = shared.clone();
        let thread = std::thread::spawn(move || accept_loop(listener, s));
        Ok(SimNdi {
            addr,
            shared,
            thread: Some(thread),
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn update(&self, f: impl FnOnce(&mut SimBehaviour)) {
        f(&mut lock(&self.shared.behaviour));
    }

    /// Frame replies (BX, TX, BX2) sent so far.
    pub fn bx_served(&self) -> u64 {
        self.shared.frames_served.load(Ordering::Relaxed)
    }

    pub fn faults(&self) -> NdiFaults {
        NdiFaults(self.shared.clone())
    }

    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.shared.stop.clone()
    }
}

impl Drop for SimNdi {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn accept_loop(listener: TcpListener, s: Arc<Shared>) {
    let mut conns = Vec::new();
    while !s.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let s = s.clone();
                conns.push(std::thread::spawn(move || serve(stream, s)));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    for c in conns {
        let _ = c.join();
    }
}

/// A text reply with its CRC and CR.
fn text(reply: &str) -> Vec<u8> {
    format!("{reply}{:04X}\r", crc16(reply.as_bytes())).into_bytes()
}

fn error_reply(code: u8) -> Vec<u8> {
    text(&format!("ERROR{code:02X}"))
}

/// Split "CMD:params<CRC>" (CRC checked) or "CMD params" into (command, params).
fn parse_command(line: &str) -> Result<(String, String), u8> {
    let name_end = line
        .find(|c: char| !c.is_ascii_alphanumeric())
        .unwrap_or(line.len());
    let (cmd, rest) = line.split_at(name_end);
    if let Some(rest) = rest.strip_prefix(':') {
        if rest.len() < 4 || !rest.is_char_boundary(rest.len() - 4) {
            return Err(error::BAD_CRC);
        }
        let (params, crc) = rest.split_at(rest.len() - 4);
        let want = crc16(format!("{cmd}:{params}").as_bytes());
        if u16::from_str_radix(crc, 16) != Ok(want) {
            return Err(error::BAD_CRC);
        }
        Ok((cmd.to_string(), params.to_string()))
    } else {
        Ok((cmd.to_string(), rest.trim_start().to_string()))
    }
}

/// One port handle of a connection.
#[derive(Clone, Debug)]
struct Handle {
    id: u8,
    /// Which simulated tool it tracks (allocation order; beyond the tools: never seen).
    tool: usize,
    initialized: bool,
    enabled: bool,
}

/// The Vega's state as one client sees it.
#[derive(Default)]
struct Device {
    initialized: bool,
    tracking: bool,
    handles: Vec<Handle>,
    next_handle: u8,
    frames: u64,
}

fn hex_u8(s: &str) -> Option<u8> {
    (s.len() == 2)
        .then(|| u8::from_str_radix(s, 16).ok())
        .flatten()
}

/// The reply-option word of BX and TX ("0801"); none = 0x0001 (transforms and status).
fn reply_option(params: &str) -> Result<u16, u8> {
    if params.is_empty() {
        return Ok(0x0001);
    }
    let v = (params.len() == 4)
        .then(|| u16::from_str_radix(params, 16).ok())
        .flatten()
        .ok_or(error::PARAMETER_OUT_OF_RANGE)?;
    // Transforms and status (0x0001), with or without "not normally reported" (0x0800): the
    // other reply options (markers, strays, additional information) are not simulated.
    if v & 0x0001 == 0 || v & !0x0801 != 0 {
        return Err(error::PARAMETER_OUT_OF_RANGE);
    }
    Ok(v)
}

/// BX2 options: "--6d=tools" (the default) or "--6d=none", the others only as none (or
/// buttons for --1d).
fn bx2_wants_6d(params: &str) -> Result<bool, u8> {
    let mut six_d = true;
    for opt in params.split_whitespace() {
        let (key, value) = opt
            .strip_prefix("--")
            .and_then(|o| o.split_once('='))
            .ok_or(error::PARAMETER_OUT_OF_RANGE)?;
        match (key, value) {
            ("6d", "tools") => six_d = true,
            ("6d", "none") => six_d = false,
            ("3d" | "2d" | "sensor", "none") | ("1d", "none" | "buttons") => {}
            _ => return Err(error::PARAMETER_OUT_OF_RANGE),
        }
    }
    Ok(six_d)
}

impl Device {
    fn handle_mut(&mut self, params: &str) -> Result<&mut Handle, u8> {
        let id = params
            .get(..2)
            .and_then(hex_u8)
            .ok_or(error::INVALID_PORT_HANDLE)?;
        self.handles
            .iter_mut()
            .find(|h| h.id == id)
            .ok_or(error::INVALID_PORT_HANDLE)
    }

    /// Tool set-up is refused while tracking.
    fn setup(&self) -> Result<(), u8> {
        if self.tracking {
            Err(error::INVALID_IN_MODE)
        } else {
            Ok(())
        }
    }

    fn phsr(&self, params: &str) -> Result<Vec<u8>, u8> {
        let kind = if params.is_empty() {
            0
        } else {
            hex_u8(params).ok_or(error::PARAMETER_OUT_OF_RANGE)?
        };
        let listed: Vec<&Handle> = self
            .handles
            .iter()
            .filter(|h| match kind {
                0 => true,
                1 => false, // nothing waits to be freed: handles are freed at once
                2 => !h.initialized,
                3 => h.initialized && !h.enabled,
                4 => h.enabled,
                _ => false,
            })
            .collect();
        if kind > 4 {
            return Err(error::PARAMETER_OUT_OF_RANGE);
        }
        let mut r = format!("{:02X}", listed.len());
        for h in listed {
            let mut status = PORT_OCCUPIED;
            if h.initialized {
                status |= PORT_INITIALIZED;
            }
            if h.enabled {
                status |= PORT_ENABLED;
            }
            r += &format!("{:02X}{status:03X}", h.id);
        }
        Ok(text(&r))
    }

    /// The enabled tools of one frame, with the faults applied.
    fn frame(&self, s: &Shared) -> (u32, Vec<BxTool>) {
        let now = Instant::now();
        let (rate, mut tools) = {
            let b = lock(&s.behaviour);
            (b.rate_hz, b.tools.clone())
        };
        let mut frame = s.frame_now(rate);
        let out_of_volume;
        let hidden: Vec<usize>;
        {
            let w = lock(&s.faults);
            if let Some((until, f, frozen)) = &w.frozen {
                if now < *until {
                    frame = *f;
                    tools = frozen.clone();
                }
            }
            out_of_volume = w.out_of_volume_until.is_some_and(|u| now < u);
            hidden = w
                .missing_until
                .iter()
                .filter(|(_, u)| now < *u)
                .map(|(t, _)| *t)
                .collect();
        }
        let reported = self
            .handles
            .iter()
            .filter(|h| h.enabled)
            .map(|h| {
                let tool = tools.get(h.tool);
                let mut port_status = PORT_OCCUPIED | PORT_INITIALIZED | PORT_ENABLED;
                let pose = match tool {
                    _ if out_of_volume => {
                        port_status |= PORT_OUT_OF_VOLUME;
                        Err(PoseProblem::OutOfVolume)
                    }
                    _ if hidden.contains(&h.tool) => Err(PoseProblem::Missing),
                    Some(t) if !t.missing => {
                        if t.out_of_volume {
                            port_status |= PORT_PARTIALLY_OUT_OF_VOLUME;
                        }
                        Ok(t.pose)
                    }
                    _ => Err(PoseProblem::Missing),
                };
                BxTool {
                    handle: h.id,
                    pose,
                    port_status,
                    frame,
                }
            })
            .collect();
        (frame, reported)
    }

    /// The reply to one command line (an ERRORxx reply when it is refused).
    fn reply(&mut self, s: &Shared, line: &str) -> Vec<u8> {
        match self.try_reply(s, line) {
            Ok(r) => r,
            Err(code) => error_reply(code),
        }
    }

    fn try_reply(&mut self, s: &Shared, line: &str) -> Result<Vec<u8>, u8> {
        let (cmd, params) = parse_command(line)?;
        let cmd = cmd.to_ascii_uppercase();
        let known = matches!(
            cmd.as_str(),
            "INIT"
                | "VER"
                | "BEEP"
                | "PHSR"
                | "PHRQ"
                | "PHF"
                | "PVWR"
                | "PINIT"
                | "PENA"
                | "PDIS"
                | "TSTART"
                | "TSTOP"
                | "BX"
                | "TX"
                | "BX2"
        );
        if !known {
            return Err(error::INVALID_COMMAND);
        }
        if !self.initialized && !matches!(cmd.as_str(), "INIT" | "VER" | "BEEP") {
            return Err(error::NOT_INITIALIZED);
        }
        match cmd.as_str() {
            "INIT" => {
                *self = Device {
                    initialized: true,
                    next_handle: 1,
                    ..Device::default()
                };
                Ok(text("OKAY"))
            }
            "VER" => {
                let n: u8 = if params.is_empty() {
                    0
                } else {
                    params.parse().map_err(|_| error::PARAMETER_OUT_OF_RANGE)?
                };
                let reply = match n {
                    0 => format!(
                        "Polaris Vega Control Firmware\nNorthern Digital Inc. (simulated by clearance-sim-ndi)\nFreeze Tag: {}\nFreeze Date: 01/01/2020\n",
                        s.freeze_tag
                    ),
                    4 => format!("Combined Firmware Revision: {}\n", s.freeze_tag),
                    1..=8 => "Polaris Vega (simulated)\n".to_string(),
                    _ => return Err(error::PARAMETER_OUT_OF_RANGE),
                };
                Ok(text(&reply))
            }
            "BEEP" => Ok(text("1")),
            "PHSR" => self.phsr(&params),
            "PHRQ" => {
                self.setup()?;
                if params.len() != 14 {
                    return Err(error::WRONG_PARAMETER_COUNT);
                }
                let id = self.next_handle;
                self.next_handle = self.next_handle.wrapping_add(1).max(1);
                let tool = self.handles.len();
                self.handles.push(Handle {
                    id,
                    tool,
                    initialized: false,
                    enabled: false,
                });
                Ok(text(&format!("{id:02X}")))
            }
            "PHF" => {
                self.setup()?;
                let id = self.handle_mut(&params)?.id;
                self.handles.retain(|h| h.id != id);
                Ok(text("OKAY"))
            }
            "PVWR" => {
                self.setup()?;
                // handle (2 hex), start address (4 hex, a multiple of 64 below 1 KiB), 64 bytes
                // as 128 hex digits.
                if params.len() != 2 + 4 + 128 {
                    return Err(error::COMMAND_TOO_SHORT);
                }
                let address = u16::from_str_radix(&params[2..6], 16)
                    .map_err(|_| error::PARAMETER_OUT_OF_RANGE)?;
                if address % 64 != 0
                    || address >= 1024
                    || !params[6..].bytes().all(|b| b.is_ascii_hexdigit())
                {
                    return Err(error::PARAMETER_OUT_OF_RANGE);
                }
                self.handle_mut(&params)?;
                Ok(text("OKAY"))
            }
            "PINIT" => {
                self.setup()?;
                self.handle_mut(&params)?.initialized = true;
                Ok(text("OKAY"))
            }
            "PENA" => {
                self.setup()?;
                let priority = params.get(2..).unwrap_or("");
                if !matches!(priority, "S" | "D" | "B" | "s" | "d" | "b") {
                    return Err(error::INVALID_PRIORITY);
                }
                let h = self.handle_mut(&params)?;
                if !h.initialized {
                    return Err(error::PORT_NOT_INITIALIZED);
                }
                h.enabled = true;
                Ok(text("OKAY"))
            }
            "PDIS" => {
                self.setup()?;
                self.handle_mut(&params)?.enabled = false;
                Ok(text("OKAY"))
            }
            "TSTART" => {
                self.setup()?;
                self.tracking = true;
                Ok(text("OKAY"))
            }
            "TSTOP" => {
                self.tracking = false;
                Ok(text("OKAY"))
            }
            frame_cmd => {
                if !self.tracking {
                    return Err(error::INVALID_IN_MODE);
                }
                let mut bytes = match frame_cmd {
                    "BX" => {
                        reply_option(&params)?;
                        let (_, tools) = self.frame(s);
                        encode_bx(&BxReply {
                            tools,
                            system_status: 0,
                        })
                    }
                    "TX" => {
                        reply_option(&params)?;
                        let (_, tools) = self.frame(s);
                        text(&encode_tx(&tools, 0))
                    }
                    _ => {
                        let six_d = bx2_wants_6d(&params)?;
                        let (frame, tools) = self.frame(s);
                        let tools = if six_d { tools } else { Vec::new() };
                        let since_start = s.start.elapsed();
                        encode_bx2(frame, since_start, six_d, &tools)
                    }
                };
                self.frames += 1;
                let every = lock(&s.behaviour).corrupt_every;
                if every > 0 && self.frames.is_multiple_of(every) {
                    corrupt_crc(&mut bytes);
                }
                s.frames_served.fetch_add(1, Ordering::Relaxed);
                Ok(bytes)
            }
        }
    }
}

/// Spoil a reply's CRC: the last byte of a binary reply, the CRC digits of a text one.
fn corrupt_crc(bytes: &mut [u8]) {
    let n = bytes.len();
    if bytes.last() == Some(&b'\r') && n >= 5 {
        // Text: swap the first CRC digit for another hex digit.
        let d = &mut bytes[n - 5];
        *d = if *d == b'0' { b'1' } else { b'0' };
    } else if n > 0 {
        bytes[n - 1] ^= 0xFF;
    }
}

fn serve(mut stream: TcpStream, s: Arc<Shared>) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
    let _ = stream.set_nodelay(true);
    let mut buf = Vec::new();
    let mut chunk = [0u8; 1024];
    let mut device = Device::default();
    while !s.stop.load(Ordering::Relaxed) {
        if !crate::sim_io::read_into(&mut stream, &mut chunk, &mut buf) {
            return;
        }
        while let Some(cr) = buf.iter().position(|&c| c == b'\r') {
            let line: Vec<u8> = buf.drain(..=cr).collect();
            if s.silent() {
                continue;
            }
            let line = String::from_utf8_lossy(&line[..line.len() - 1]).to_string();
            let reply = device.reply(&s, &line);
            if stream.write_all(&reply).is_err() {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ndi::capi::{check_text_reply, decode_bx, decode_bx2, encode_command};

    fn shared(tools: Vec<SimTool>) -> Shared {
        Shared {
            behaviour: Mutex::new(SimBehaviour {
                tools,
                rate_hz: 60.0,
                corrupt_every: 0,
                silent: false,
            }),
            faults: Mutex::new(Windows::default()),
            stop: Arc::new(AtomicBool::new(false)),
            frames_served: AtomicU64::new(0),
            start: Instant::now(),
            freeze_tag: DEFAULT_FREEZE_TAG.into(),
        }
    }

    fn tool(x: f64) -> SimTool {
        SimTool {
            pose: MarkerPose {
                q: [1.0, 0.0, 0.0, 0.0],
                t_mm: [x, 0.0, -1500.0],
                error_mm: 0.15,
            },
            missing: false,
            out_of_volume: false,
        }
    }

    /// The raw reply to one command sent as a client sends it (with its CRC).
    fn send(d: &mut Device, s: &Shared, cmd: &str) -> Vec<u8> {
        let bytes = encode_command(cmd);
        let line = std::str::from_utf8(&bytes[..bytes.len() - 1]).unwrap();
        d.reply(s, line)
    }

    /// [`send`] and the checked text reply.
    fn say(d: &mut Device, s: &Shared, cmd: &str) -> Result<String, String> {
        let reply = send(d, s, cmd);
        check_text_reply(cmd, &reply[..reply.len() - 1]).map_err(|e| e.to_string())
    }

    #[test]
    fn the_vega_state_machine_is_enforced() {
        let s = shared(vec![tool(0.0), tool(800.0)]);
        let mut d = Device::default();
        // Before INIT only INIT and VER are answered.
        assert!(say(&mut d, &s, "PHRQ:*********1****")
            .unwrap_err()
            .contains("ERROR10"));
        assert!(say(&mut d, &s, "VER:0")
            .unwrap()
            .contains("Freeze Tag: Polaris Vega"));
        assert_eq!(say(&mut d, &s, "INIT:").unwrap(), "OKAY");
        assert!(say(&mut d, &s, "BX:0801").unwrap_err().contains("ERROR0C"));
        assert_eq!(say(&mut d, &s, "PHSR:01").unwrap(), "00");
        assert_eq!(say(&mut d, &s, "PHRQ:*********1****").unwrap(), "01");
        assert_eq!(say(&mut d, &s, "PHRQ:*********1****").unwrap(), "02");
        assert_eq!(say(&mut d, &s, "PHSR:02").unwrap(), "020100102001");
        // PENA before PINIT, an unknown handle, a bad priority.
        assert!(say(&mut d, &s, "PENA:01D").unwrap_err().contains("ERROR0E"));
        assert!(say(&mut d, &s, "PINIT:07").unwrap_err().contains("ERROR08"));
        assert_eq!(say(&mut d, &s, "PINIT:01").unwrap(), "OKAY");
        assert!(say(&mut d, &s, "PENA:01X").unwrap_err().contains("ERROR09"));
        assert_eq!(say(&mut d, &s, "PENA:01D").unwrap(), "OKAY");
        assert_eq!(say(&mut d, &s, "PHSR:03").unwrap(), "00");
        assert_eq!(say(&mut d, &s, "PHSR:04").unwrap(), "0101031");
        assert_eq!(say(&mut d, &s, "TSTART:").unwrap(), "OKAY");
        // Set-up is refused while tracking; only the enabled tool is reported.
        assert!(say(&mut d, &s, "PINIT:02").unwrap_err().contains("ERROR0C"));
        let bx = decode_bx(&send(&mut d, &s, "BX:0801")).unwrap();
        assert_eq!(bx.tools.len(), 1);
        assert_eq!(bx.tools[0].handle, 1);
        assert!(bx.tools[0].pose.is_ok());
        let tx = say(&mut d, &s, "TX:0801").unwrap();
        assert!(tx.starts_with("0101+10000+00000+00000+00000+000000+000000-150000+01500"));
        assert!(say(&mut d, &s, "BX:1000").unwrap_err().contains("ERROR23"));
        assert!(say(&mut d, &s, "FOO:").unwrap_err().contains("ERROR01"));
        let reply = d.reply(&s, "INIT:0000");
        assert_eq!(reply, error_reply(error::BAD_CRC));
        let bx2 = decode_bx2(&send(&mut d, &s, "BX2:--6d=tools")).unwrap();
        assert_eq!(bx2.tools.len(), 1);
        assert_eq!(bx2.tools[0].pose, bx.tools[0].pose);
        assert_eq!(s.frames_served.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn faults_freeze_the_frame_and_hide_the_tools() {
        let s = Arc::new(shared(vec![tool(0.0), tool(800.0)]));
        let faults = NdiFaults(s.clone());
        let mut d = Device::default();
        for c in [
            "INIT:",
            "PHRQ:*********1****",
            "PHRQ:*********1****",
            "PINIT:01",
            "PINIT:02",
            "PENA:01D",
            "PENA:02D",
            "TSTART:",
        ] {
            say(&mut d, &s, c).unwrap();
        }
        faults.command("freeze 10000").unwrap();
        let first = decode_bx(&send(&mut d, &s, "BX:0801")).unwrap();
        std::thread::sleep(Duration::from_millis(40));
        let later = decode_bx(&send(&mut d, &s, "BX:0801")).unwrap();
        assert_eq!(first, later, "frozen: the same frame number and poses");
        faults.command("out-of-volume 10000").unwrap();
        let oov = decode_bx(&send(&mut d, &s, "BX:0801")).unwrap();
        assert!(oov
            .tools
            .iter()
            .all(|t| t.pose == Err(PoseProblem::OutOfVolume)));
        assert!(faults.command("freeze").unwrap_err().contains("1 argument"));
        assert!(faults.command("melt 5").unwrap_err().contains("unknown"));
        faults.command("silence 10000").unwrap();
        assert!(s.silent());
    }
}
