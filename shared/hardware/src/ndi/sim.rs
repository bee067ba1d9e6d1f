//! A simulated NDI position sensor speaking the Combined API on a real TCP socket: INIT .. TSTART,
//! BX with configurable tool poses, a missing tool, out of volume, CRC corruption and silence
//! (switchable while it runs). The library half of clearance-sim-ndi, also used by tests.

use super::capi::{crc16, encode_bx, BxReply, BxTool, PORT_PARTIALLY_OUT_OF_VOLUME};
use super::{MarkerPose, PoseProblem};
use std::io::{ErrorKind, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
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
    /// Corrupt the body CRC of every n-th BX reply (0 = never).
    pub corrupt_every: u64,
    /// Stop answering BX (the connection stays open).
    pub silent: bool,
}

pub struct SimNdi {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    behaviour: Arc<Mutex<SimBehaviour>>,
    bx_served: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl SimNdi {
    /// Listen on `bind:port` (0 = ephemeral).
    pub fn start(bind: IpAddr, port: u16, behaviour: SimBehaviour) -> std::io::Result<Self> {
        let listener = TcpListener::bind((bind, port))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let behaviour = Arc::new(Mutex::new(behaviour));
        let bx_served = Arc::new(AtomicU64::new(0));
        let (s, b, n) = (stop.clone(), behaviour.clone(), bx_served.clone());
        let thread = std::thread::spawn(move || accept_loop(listener, s, b, n));
        Ok(SimNdi {
            addr,
            stop,
            behaviour,
            bx_served,
            thread: Some(thread),
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn update(&self, f: impl FnOnce(&mut SimBehaviour)) {
        f(&mut self.behaviour.lock().expect("sim-ndi lock"));
    }

    pub fn bx_served(&self) -> u64 {
        self.bx_served.load(Ordering::Relaxed)
    }

    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }
}

impl Drop for SimNdi {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn accept_loop(
    listener: TcpListener,
    stop: Arc<AtomicBool>,
    b: Arc<Mutex<SimBehaviour>>,
    n: Arc<AtomicU64>,
) {
    let start = Instant::now();
    let mut conns = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (s, b, n) = (stop.clone(), b.clone(), n.clone());
                conns.push(std::thread::spawn(move || serve(stream, s, b, n, start)));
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

fn text(reply: &str) -> Vec<u8> {
    format!("{reply}{:04X}\r", crc16(reply.as_bytes())).into_bytes()
}

/// Split "CMD:params<CRC>" (CRC checked) or "CMD params" into (command, params).
fn parse_command(line: &str) -> Result<(String, String), &'static str> {
    if let Some((cmd, rest)) = line.split_once(':') {
        if rest.len() < 4 {
            return Err("04");
        }
        let (params, crc) = rest.split_at(rest.len() - 4);
        let want = crc16(format!("{cmd}:{params}").as_bytes());
        if u16::from_str_radix(crc, 16) != Ok(want) {
            return Err("04"); // ERROR04: bad CRC
        }
        Ok((cmd.to_string(), params.to_string()))
    } else {
        let (cmd, params) = line.split_once(' ').unwrap_or((line, ""));
        Ok((cmd.to_string(), params.to_string()))
    }
}

fn serve(
    mut stream: TcpStream,
    stop: Arc<AtomicBool>,
    b: Arc<Mutex<SimBehaviour>>,
    served: Arc<AtomicU64>,
    start: Instant,
) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
    let _ = stream.set_nodelay(true);
    let mut buf = Vec::new();
    let mut chunk = [0u8; 1024];
    let mut next_handle = 1u8;
    let mut tracking = false;
    let mut n_bx = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if !crate::sim_io::read_into(&mut stream, &mut chunk, &mut buf) {
            return;
        }
        while let Some(cr) = buf.iter().position(|&c| c == b'\r') {
            let line: Vec<u8> = buf.drain(..=cr).collect();
            let line = String::from_utf8_lossy(&line[..line.len() - 1]).to_string();
            let reply = match parse_command(&line) {
                Err(code) => text(&format!("ERROR{code}")),
                Ok((cmd, _params)) => match cmd.as_str() {
                    "INIT" => {
                        next_handle = 1;
                        tracking = false;
                        text("OKAY")
                    }
                    "PHRQ" => {
                        let h = next_handle;
                        next_handle = next_handle.wrapping_add(1);
                        text(&format!("{h:02X}"))
                    }
                    "PVWR" | "PINIT" | "PENA" | "BEEP" => text("OKAY"),
                    "TSTART" => {
                        tracking = true;
                        text("OKAY")
                    }
                    "TSTOP" => {
                        tracking = false;
                        text("OKAY")
                    }
                    "BX" if !tracking => text("ERROR0C"), // not in tracking mode
                    "BX" => {
                        let beh = b.lock().expect("sim-ndi lock").clone();
                        if beh.silent {
                            continue;
                        }
                        n_bx += 1;
                        let frame = (start.elapsed().as_secs_f64() * beh.rate_hz) as u32;
                        let handles = (next_handle.saturating_sub(1) as usize).min(beh.tools.len());
                        let tools = beh.tools[..handles]
                            .iter()
                            .enumerate()
                            .map(|(i, t)| BxTool {
                                handle: i as u8 + 1,
                                pose: if t.missing {
                                    Err(PoseProblem::Missing)
                                } else {
                                    Ok(t.pose)
                                },
                                port_status: 0x31
                                    | if t.out_of_volume {
                                        PORT_PARTIALLY_OUT_OF_VOLUME
                                    } else {
                                        0
                                    },
                                frame,
                            })
                            .collect();
                        let mut bytes = encode_bx(&BxReply {
                            tools,
                            system_status: 0,
                        });
                        if beh.corrupt_every > 0 && n_bx.is_multiple_of(beh.corrupt_every) {
                            let last = bytes.len() - 1;
                            bytes[last] ^= 0xFF;
                        }
                        served.fetch_add(1, Ordering::Relaxed);
                        bytes
                    }
                    _ => text("ERROR01"), // invalid command
                },
            };
            if stream.write_all(&reply).is_err() {
                return;
            }
        }
    }
}
