//! The NDI Combined API over TCP (Vega, port 8765): commands with CRC16, text replies with their
//! CRC checked, ERRORxx surfaced, and the binary BX reply decoded (docs/hardware.md).

use super::{is_bad_float, MarkerPose, PoseProblem, ToolPose};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use thiserror::Error;

/// CRC-16 with polynomial x^16+x^15+x^2+1 as NDI computes it (reflected, initial value 0:
/// CRC-16/ARC).
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc: u16 = 0;
    for &b in data {
        crc ^= b as u16;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// "CMD:params" + CRC16 (4 hex digits) + CR.
pub fn encode_command(cmd: &str) -> Vec<u8> {
    format!("{cmd}{:04X}\r", crc16(cmd.as_bytes())).into_bytes()
}

/// BX reply start.
pub const BX_START: u16 = 0xA5C4;
/// Port status bit 6: out of volume; bit 7: partially out of volume.
pub const PORT_OUT_OF_VOLUME: u32 = 1 << 6;
pub const PORT_PARTIALLY_OUT_OF_VOLUME: u32 = 1 << 7;

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum CapiError {
    #[error("{0}: {1}")]
    Io(SocketAddr, String),
    #[error("{peer}: no reply to {command} within {timeout:?} (tracker silent)")]
    Timeout {
        peer: SocketAddr,
        command: String,
        timeout: Duration,
    },
    #[error("reply CRC mismatch: computed {computed:04X}, received {received:04X}")]
    Crc { computed: u16, received: u16 },
    #[error("tracker error reply ERROR{code} to {command}")]
    ErrorReply { command: String, code: String },
    #[error("malformed reply: {0}")]
    Malformed(String),
}

/// One tool in a BX reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BxTool {
    pub handle: u8,
    pub pose: ToolPose,
    pub port_status: u32,
    /// The tracker's frame counter (60 Hz on Vega ST/VT).
    pub frame: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct BxReply {
    pub tools: Vec<BxTool>,
    pub system_status: u16,
}

fn u16le(b: &[u8], at: usize) -> Result<u16, CapiError> {
    b.get(at..at + 2)
        .map(|s| u16::from_le_bytes([s[0], s[1]]))
        .ok_or_else(|| CapiError::Malformed(format!("truncated at byte {at}")))
}

fn u32le(b: &[u8], at: usize) -> Result<u32, CapiError> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or_else(|| CapiError::Malformed(format!("truncated at byte {at}")))
}

fn f32le(b: &[u8], at: usize) -> Result<f64, CapiError> {
    u32le(b, at).map(|v| f32::from_bits(v) as f64)
}

/// Total length of a BX reply from its 6-byte header (start, length, header CRC), or None when
/// fewer than 6 bytes are present.
pub fn bx_total_len(head: &[u8]) -> Option<Result<usize, CapiError>> {
    if head.len() < 6 {
        return None;
    }
    let check = || {
        let start = u16le(head, 0)?;
        if start != BX_START {
            return Err(CapiError::Malformed(format!(
                "BX start {start:04X}, expected A5C4"
            )));
        }
        let computed = crc16(&head[..4]);
        let received = u16le(head, 4)?;
        if computed != received {
            return Err(CapiError::Crc { computed, received });
        }
        Ok(6 + u16le(head, 2)? as usize + 2)
    };
    Some(check())
}

/// Decode a complete BX reply: header, both CRCs, every handle.
pub fn decode_bx(b: &[u8]) -> Result<BxReply, CapiError> {
    let total = bx_total_len(b)
        .ok_or_else(|| CapiError::Malformed(format!("BX reply of {} bytes", b.len())))??;
    if b.len() != total {
        return Err(CapiError::Malformed(format!(
            "BX reply of {} bytes, header says {total}",
            b.len()
        )));
    }
    let body = &b[6..total - 2];
    let computed = crc16(body);
    let received = u16le(b, total - 2)?;
    if computed != received {
        return Err(CapiError::Crc { computed, received });
    }
    let n = *body
        .first()
        .ok_or_else(|| CapiError::Malformed("BX body empty".into()))? as usize;
    let mut at = 1;
    let mut tools = Vec::with_capacity(n);
    for _ in 0..n {
        let handle = *body
            .get(at)
            .ok_or_else(|| CapiError::Malformed(format!("truncated at byte {at}")))?;
        let status = *body
            .get(at + 1)
            .ok_or_else(|| CapiError::Malformed(format!("truncated at byte {}", at + 1)))?;
        at += 2;
        let mut pose = match status {
            0x01 => {
                let mut v = [0.0; 8];
                for (k, slot) in v.iter_mut().enumerate() {
                    *slot = f32le(body, at + 4 * k)?;
                }
                at += 32;
                if v.iter().any(|x| is_bad_float(*x)) {
                    Err(PoseProblem::Missing)
                } else {
                    Ok(MarkerPose {
                        q: [v[0], v[1], v[2], v[3]],
                        t_mm: [v[4], v[5], v[6]],
                        error_mm: v[7],
                    })
                }
            }
            0x02 => Err(PoseProblem::Missing),
            0x04 => {
                tools.push(BxTool {
                    handle,
                    pose: Err(PoseProblem::Disabled),
                    port_status: 0,
                    frame: 0,
                });
                continue;
            }
            s => {
                return Err(CapiError::Malformed(format!(
                    "handle {handle:02X}: unknown status {s:02X}"
                )))
            }
        };
        let port_status = u32le(body, at)?;
        let frame = u32le(body, at + 4)?;
        at += 8;
        if port_status & (PORT_OUT_OF_VOLUME | PORT_PARTIALLY_OUT_OF_VOLUME) != 0 {
            pose = Err(PoseProblem::OutOfVolume);
        }
        tools.push(BxTool {
            handle,
            pose,
            port_status,
            frame,
        });
    }
    let system_status = u16le(body, at)?;
    if at + 2 != body.len() {
        return Err(CapiError::Malformed(format!(
            "{} trailing bytes in BX body",
            body.len() - at - 2
        )));
    }
    Ok(BxReply {
        tools,
        system_status,
    })
}

/// Encode a BX reply (for the simulator and tests).
pub fn encode_bx(reply: &BxReply) -> Vec<u8> {
    let mut body = vec![reply.tools.len() as u8];
    for t in &reply.tools {
        body.push(t.handle);
        match t.pose {
            Err(PoseProblem::Disabled) => {
                body.push(0x04);
                continue;
            }
            Ok(p) => {
                body.push(0x01);
                for v in p.q.iter().chain(&p.t_mm).chain([&p.error_mm]) {
                    body.extend_from_slice(&(*v as f32).to_le_bytes());
                }
            }
            Err(_) => body.push(0x02),
        }
        body.extend_from_slice(&t.port_status.to_le_bytes());
        body.extend_from_slice(&t.frame.to_le_bytes());
    }
    body.extend_from_slice(&reply.system_status.to_le_bytes());
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&BX_START.to_le_bytes());
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    let hcrc = crc16(&out);
    out.extend_from_slice(&hcrc.to_le_bytes());
    let bcrc = crc16(&body);
    out.extend_from_slice(&body);
    out.extend_from_slice(&bcrc.to_le_bytes());
    out
}

/// A fixed-point field of a TX reply: sign and `digits` digits of `v * scale`.
fn tx_number(v: f64, scale: f64, digits: usize) -> String {
    let max = 10f64.powi(digits as i32) - 1.0;
    let n = (v * scale).round().clamp(-max, max);
    let sign = if n < 0.0 { '-' } else { '+' };
    format!("{sign}{:0digits$}", n.abs() as u64)
}

/// The text of a TX reply (reply option 0x0001, transforms and status) without its CRC:
/// the handle count, then per handle its number, the transform (Q0..Qz x 10000 in 6
/// characters, Tx..Tz mm x 100 in 7, the error x 10000 in 6) or MISSING, the port status and
/// the frame number (8 hex digits each) and a line feed; then the system status.
pub fn encode_tx(tools: &[BxTool], system_status: u16) -> String {
    let mut r = format!("{:02X}", tools.len());
    for t in tools {
        r += &format!("{:02X}", t.handle);
        match t.pose {
            Ok(p) => {
                for q in p.q {
                    r += &tx_number(q, 10_000.0, 5);
                }
                for x in p.t_mm {
                    r += &tx_number(x, 100.0, 6);
                }
                r += &tx_number(p.error_mm, 10_000.0, 5);
            }
            Err(PoseProblem::Disabled) => r += "DISABLED",
            Err(_) => r += "MISSING",
        }
        r += &format!("{:08X}{:08X}\n", t.port_status, t.frame);
    }
    r += &format!("{system_status:04X}");
    r
}

/// BX2 (General Binary Format) component types.
const GBF_FRAME: u16 = 0x0001;
const GBF_6D: u16 = 0x0002;
/// BX2 6D tool status: bit 8 transform missing; the low byte an error code.
pub const BX2_MISSING: u16 = 0x0100;
pub const BX2_OUT_OF_VOLUME: u16 = 0x0009;
pub const BX2_TOOL_MISSING: u16 = 0x001F;

/// One BX2 reply: the frame number and the 6D data of each tool.
#[derive(Clone, Debug, PartialEq)]
pub struct Bx2Reply {
    pub frame: u32,
    pub tools: Vec<BxTool>,
}

fn gbf_component(kind: u16, item_count: u32, items: &[u8]) -> Vec<u8> {
    let mut c = Vec::with_capacity(12 + items.len());
    c.extend_from_slice(&kind.to_le_bytes());
    c.extend_from_slice(&(12 + items.len() as u32).to_le_bytes());
    c.extend_from_slice(&0u16.to_le_bytes()); // item option
    c.extend_from_slice(&item_count.to_le_bytes());
    c.extend_from_slice(items);
    c
}

fn gbf(components: &[Vec<u8>]) -> Vec<u8> {
    let mut g = Vec::new();
    g.extend_from_slice(&1u16.to_le_bytes()); // GBF version
    g.extend_from_slice(&(components.len() as u16).to_le_bytes());
    for c in components {
        g.extend_from_slice(c);
    }
    g
}

/// A BX2 reply as a Vega sends it (as PlusToolkit/ndicapi parses it): the BX header (A5C4,
/// length, header CRC), a GBF holding one passive frame component (type, sequence index,
/// status, frame number, timestamp) whose payload is a GBF with the 6D component (per tool: a
/// u16 handle, a u16 status, and unless missing 8 x f32 Q0..Qz, Tx..Tz, error), then the CRC.
pub fn encode_bx2(frame: u32, timestamp: Duration, six_d: bool, tools: &[BxTool]) -> Vec<u8> {
    let mut items = Vec::new();
    for t in tools {
        items.extend_from_slice(&u16::from(t.handle).to_le_bytes());
        match t.pose {
            Ok(p) => {
                let status = if t.port_status & PORT_PARTIALLY_OUT_OF_VOLUME != 0 {
                    0x0003 // partially out of the characterised volume
                } else {
                    0
                };
                items.extend_from_slice(&u16::to_le_bytes(status));
                for v in p.q.iter().chain(&p.t_mm).chain([&p.error_mm]) {
                    items.extend_from_slice(&(*v as f32).to_le_bytes());
                }
            }
            Err(PoseProblem::OutOfVolume) => {
                items.extend_from_slice(&(BX2_MISSING | BX2_OUT_OF_VOLUME).to_le_bytes())
            }
            Err(_) => items.extend_from_slice(&(BX2_MISSING | BX2_TOOL_MISSING).to_le_bytes()),
        }
    }
    let inner = if six_d {
        gbf(&[gbf_component(GBF_6D, tools.len() as u32, &items)])
    } else {
        gbf(&[])
    };
    let mut frame_item = vec![2u8, 0u8]; // passive frame, sequence index 0
    frame_item.extend_from_slice(&0u16.to_le_bytes()); // frame status
    frame_item.extend_from_slice(&frame.to_le_bytes());
    frame_item.extend_from_slice(&(timestamp.as_secs() as u32).to_le_bytes());
    frame_item.extend_from_slice(&timestamp.subsec_nanos().to_le_bytes());
    frame_item.extend_from_slice(&inner);
    let body = gbf(&[gbf_component(GBF_FRAME, 1, &frame_item)]);
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&BX_START.to_le_bytes());
    out.extend_from_slice(&(body.len() as u16).to_le_bytes());
    let hcrc = crc16(&out);
    out.extend_from_slice(&hcrc.to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc16(&body).to_le_bytes());
    out
}

/// Decode a BX2 reply (both CRCs checked): the first frame component's number and 6D tools.
pub fn decode_bx2(b: &[u8]) -> Result<Bx2Reply, CapiError> {
    let total = bx_total_len(b)
        .ok_or_else(|| CapiError::Malformed(format!("BX2 reply of {} bytes", b.len())))??;
    if b.len() != total {
        return Err(CapiError::Malformed(format!(
            "BX2 reply of {} bytes, header says {total}",
            b.len()
        )));
    }
    let body = &b[6..total - 2];
    let computed = crc16(body);
    let received = u16le(b, total - 2)?;
    if computed != received {
        return Err(CapiError::Crc { computed, received });
    }
    let mut reply = Bx2Reply {
        frame: 0,
        tools: Vec::new(),
    };
    let mut found_frame = false;
    decode_gbf(body, 0, &mut reply, &mut found_frame)?;
    if !found_frame {
        return Err(CapiError::Malformed(
            "BX2 reply without a frame component".into(),
        ));
    }
    Ok(reply)
}

fn decode_gbf(
    g: &[u8],
    depth: u8,
    reply: &mut Bx2Reply,
    found_frame: &mut bool,
) -> Result<(), CapiError> {
    if depth > 2 {
        return Err(CapiError::Malformed(
            "BX2 components nested too deep".into(),
        ));
    }
    let count = u16le(g, 2)? as usize;
    let mut at = 4;
    for _ in 0..count {
        let kind = u16le(g, at)?;
        let size = u32le(g, at + 2)? as usize;
        let items = u32le(g, at + 8)? as usize;
        let end = at
            .checked_add(size)
            .filter(|&e| size >= 12 && e <= g.len())
            .ok_or_else(|| CapiError::Malformed(format!("BX2 component of {size} bytes")))?;
        let data = &g[at + 12..end];
        match kind {
            GBF_FRAME if !*found_frame && items >= 1 => {
                *found_frame = true;
                reply.frame = u32le(data, 4)?;
                decode_gbf(data.get(16..).unwrap_or(&[]), depth + 1, reply, found_frame)?;
            }
            GBF_6D => {
                let mut k = 0;
                for _ in 0..items {
                    let handle = u16le(data, k)?;
                    let status = u16le(data, k + 2)?;
                    k += 4;
                    let pose = if status & BX2_MISSING != 0 {
                        if status & 0xFF == BX2_OUT_OF_VOLUME {
                            Err(PoseProblem::OutOfVolume)
                        } else {
                            Err(PoseProblem::Missing)
                        }
                    } else {
                        let mut v = [0.0; 8];
                        for (j, slot) in v.iter_mut().enumerate() {
                            *slot = f32le(data, k + 4 * j)?;
                        }
                        k += 32;
                        if v.iter().any(|x| is_bad_float(*x)) {
                            Err(PoseProblem::Missing)
                        } else if status & 0xFF == 0x0003 {
                            Err(PoseProblem::OutOfVolume)
                        } else {
                            Ok(MarkerPose {
                                q: [v[0], v[1], v[2], v[3]],
                                t_mm: [v[4], v[5], v[6]],
                                error_mm: v[7],
                            })
                        }
                    };
                    reply.tools.push(BxTool {
                        handle: handle as u8,
                        pose,
                        port_status: u32::from(status),
                        frame: reply.frame,
                    });
                }
            }
            _ => {}
        }
        at = end;
    }
    Ok(())
}

/// Check a text reply ("<reply><CRC16 hex4>", CR removed) and return the reply text.
pub fn check_text_reply(command: &str, line: &[u8]) -> Result<String, CapiError> {
    let text =
        std::str::from_utf8(line).map_err(|_| CapiError::Malformed("reply is not text".into()))?;
    if text.len() < 4 || !text.is_char_boundary(text.len() - 4) {
        return Err(CapiError::Malformed(format!(
            "reply {text:?} too short for a CRC"
        )));
    }
    let (body, crc) = text.split_at(text.len() - 4);
    let received = u16::from_str_radix(crc, 16)
        .map_err(|_| CapiError::Malformed(format!("reply CRC {crc:?} is not hex")))?;
    let computed = crc16(body.as_bytes());
    if computed != received {
        return Err(CapiError::Crc { computed, received });
    }
    if let Some(code) = body.strip_prefix("ERROR") {
        return Err(CapiError::ErrorReply {
            command: command.into(),
            code: code.into(),
        });
    }
    Ok(body.to_string())
}

/// A Combined API session over TCP.
pub struct CapiClient {
    peer: SocketAddr,
    stream: TcpStream,
    timeout: Duration,
    buf: Vec<u8>,
    /// Tool handles in the order PHRQ assigned them.
    pub handles: Vec<u8>,
}

impl CapiClient {
    pub fn connect(peer: SocketAddr, timeout: Duration) -> Result<Self, CapiError> {
        let io = |e: std::io::Error| CapiError::Io(peer, e.to_string());
        let stream = TcpStream::connect_timeout(&peer, timeout).map_err(io)?;
        stream.set_nodelay(true).map_err(io)?;
        stream
            .set_read_timeout(Some(Duration::from_millis(5)))
            .map_err(io)?;
        Ok(CapiClient {
            peer,
            stream,
            timeout,
            buf: Vec::new(),
            handles: Vec::new(),
        })
    }

    fn send(&mut self, cmd: &str) -> Result<(), CapiError> {
        self.stream
            .write_all(&encode_command(cmd))
            .map_err(|e| CapiError::Io(self.peer, e.to_string()))
    }

    fn fill(&mut self, cmd: &str, deadline: Instant) -> Result<(), CapiError> {
        if Instant::now() >= deadline {
            return Err(CapiError::Timeout {
                peer: self.peer,
                command: cmd.into(),
                timeout: self.timeout,
            });
        }
        let mut chunk = [0u8; 4096];
        match self.stream.read(&mut chunk) {
            Ok(0) => Err(CapiError::Io(self.peer, "connection closed".into())),
            Ok(n) => {
                self.buf.extend_from_slice(&chunk[..n]);
                Ok(())
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                Ok(())
            }
            Err(e) => Err(CapiError::Io(self.peer, e.to_string())),
        }
    }

    /// Send a text command and return its checked reply.
    pub fn command(&mut self, cmd: &str) -> Result<String, CapiError> {
        self.buf.clear();
        self.send(cmd)?;
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Some(cr) = self.buf.iter().position(|&b| b == b'\r') {
                let line: Vec<u8> = self.buf.drain(..=cr).collect();
                return check_text_reply(cmd, &line[..line.len() - 1]);
            }
            self.fill(cmd, deadline)?;
        }
    }

    /// INIT, then PHRQ / PINIT / PENA (dynamic tracking) for each of `tools` passive tools
    /// (their .rom data uploaded with PVWR when given), then TSTART.
    pub fn start_tracking(&mut self, roms: &[Option<Vec<u8>>]) -> Result<(), CapiError> {
        self.command("INIT:")?;
        self.handles.clear();
        for rom in roms {
            let reply = self.command("PHRQ:*********1****")?;
            let handle = reply
                .get(..2)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| CapiError::Malformed(format!("PHRQ reply {reply:?}")))?;
            if let Some(rom) = rom {
                for (k, chunk) in rom.chunks(64).enumerate() {
                    let mut hex: String = chunk.iter().map(|b| format!("{b:02X}")).collect();
                    hex.extend(std::iter::repeat_n('0', 128 - hex.len()));
                    self.command(&format!("PVWR:{handle:02X}{:04X}{hex}", k * 64))?;
                }
            }
            self.command(&format!("PINIT:{handle:02X}"))?;
            self.command(&format!("PENA:{handle:02X}D"))?;
            self.handles.push(handle);
        }
        self.command("TSTART:")?;
        Ok(())
    }

    /// One BX frame (transforms of all enabled tools).
    pub fn bx(&mut self) -> Result<BxReply, CapiError> {
        const CMD: &str = "BX:0801";
        self.buf.clear();
        self.send(CMD)?;
        let deadline = Instant::now() + self.timeout;
        loop {
            if self.buf.starts_with(b"ERROR") {
                if let Some(cr) = self.buf.iter().position(|&b| b == b'\r') {
                    let line: Vec<u8> = self.buf.drain(..=cr).collect();
                    return check_text_reply(CMD, &line[..line.len() - 1])
                        .and_then(|r| Err(CapiError::Malformed(r)));
                }
            } else if let Some(total) = bx_total_len(&self.buf) {
                let total = total?;
                if self.buf.len() >= total {
                    let reply: Vec<u8> = self.buf.drain(..total).collect();
                    return decode_bx(&reply);
                }
            }
            self.fill(CMD, deadline)?;
        }
    }

    pub fn stop_tracking(&mut self) -> Result<(), CapiError> {
        self.command("TSTOP:").map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc16_is_the_ndi_polynomial() {
        // CRC-16/ARC check value.
        assert_eq!(crc16(b"123456789"), 0xBB3D);
        assert_eq!(
            encode_command("INIT:"),
            format!("INIT:{:04X}\r", crc16(b"INIT:")).into_bytes()
        );
    }

    #[test]
    fn bx_round_trip_with_missing_out_of_volume_and_disabled() {
        let pose = MarkerPose {
            q: [1.0, 0.0, 0.0, 0.0],
            t_mm: [10.0, -20.0, -1500.0],
            error_mm: 0.25,
        };
        let reply = BxReply {
            tools: vec![
                BxTool {
                    handle: 1,
                    pose: Ok(pose),
                    port_status: 0x31,
                    frame: 77,
                },
                BxTool {
                    handle: 2,
                    pose: Err(PoseProblem::Missing),
                    port_status: 0x01,
                    frame: 77,
                },
                BxTool {
                    handle: 3,
                    pose: Ok(pose),
                    port_status: PORT_PARTIALLY_OUT_OF_VOLUME,
                    frame: 77,
                },
                BxTool {
                    handle: 4,
                    pose: Err(PoseProblem::Disabled),
                    port_status: 0,
                    frame: 0,
                },
            ],
            system_status: 0,
        };
        let bytes = encode_bx(&reply);
        let back = decode_bx(&bytes).unwrap();
        assert_eq!(back.tools[0], reply.tools[0]);
        assert_eq!(back.tools[1].pose, Err(PoseProblem::Missing));
        assert_eq!(back.tools[2].pose, Err(PoseProblem::OutOfVolume));
        assert_eq!(back.tools[3].pose, Err(PoseProblem::Disabled));
        let mut corrupt = bytes.clone();
        corrupt[10] ^= 0x40;
        assert!(matches!(decode_bx(&corrupt), Err(CapiError::Crc { .. })));
        assert!(decode_bx(&bytes[..bytes.len() - 1]).is_err());
    }

    #[test]
    fn text_replies_check_crc_and_surface_errors() {
        let ok = format!("OKAY{:04X}", crc16(b"OKAY"));
        assert_eq!(check_text_reply("INIT:", ok.as_bytes()).unwrap(), "OKAY");
        let err = format!("ERROR0D{:04X}", crc16(b"ERROR0D"));
        assert_eq!(
            check_text_reply("PINIT:01", err.as_bytes()),
            Err(CapiError::ErrorReply {
                command: "PINIT:01".into(),
                code: "0D".into()
            })
        );
        assert!(matches!(
            check_text_reply("INIT:", b"OKAY0000"),
            Err(CapiError::Crc { .. })
        ));
    }
}
