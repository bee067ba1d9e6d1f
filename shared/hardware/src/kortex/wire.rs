//! The Kortex API wire format (docs/hardware.md): the 12-byte TCP prefix, the Frame/Header/Error
//! envelope, header bit fields, function UIDs and the message subset this client uses, as
//! hand-written prost structs (unknown fields are skipped on decode).

use prost::Message;
use thiserror::Error;

/// Magic that starts every TCP frame prefix: "\x07xEtRoK\x07".
pub const TCP_MAGIC: [u8; 8] = [0x07, 0x78, 0x45, 0x74, 0x52, 0x6F, 0x4B, 0x07];
/// Magic plus the 4-byte big-endian frame length.
pub const TCP_PREFIX_LEN: usize = 12;
/// Largest frame we accept; a Feedback is well under 2 KiB, so anything larger is corruption.
pub const MAX_FRAME_LEN: usize = 64 * 1024;

/// Function UIDs: (service_id << 16) | function id.
pub mod uid {
    pub const CREATE_SESSION: u32 = 0x10001;
    pub const CLOSE_SESSION: u32 = 0x10002;
    pub const KEEP_ALIVE: u32 = 0x10003;
    pub const GET_MEASURED_JOINT_ANGLES: u32 = 0x2007E;
    pub const REFRESH: u32 = 0x30001;
    pub const REFRESH_COMMAND: u32 = 0x30002;
    pub const REFRESH_FEEDBACK: u32 = 0x30003;
    pub const REFRESH_CUSTOM_DATA: u32 = 0x30004;
}

/// Frame types (frame_info bits 27..24).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameType {
    Request = 1,
    Response = 3,
    Notification = 5,
    Ping = 7,
    Pong = 8,
}

impl FrameType {
    pub fn from_bits(v: u32) -> Option<Self> {
        Some(match v {
            1 => FrameType::Request,
            3 => FrameType::Response,
            5 => FrameType::Notification,
            7 => FrameType::Ping,
            8 => FrameType::Pong,
            _ => return None,
        })
    }
}

/// Kortex error codes we produce or interpret (Kinova.Api.ErrorCodes).
pub mod error_code {
    pub const NONE: u32 = 0;
    /// ERROR_DEVICE: the device refused the request.
    pub const DEVICE: u32 = 1;
    /// ERROR_INTERNAL.
    pub const INTERNAL: u32 = 2;
    /// ERROR_INVALID_PARAM.
    pub const INVALID_PARAM: u32 = 3;
    /// ERROR_UNSUPPORTED_METHOD (sub-codes say more).
    pub const UNSUPPORTED: u32 = 5;
    /// Sub-error: wrong credentials (SESSION_NOT_AUTHENTICATED-like).
    pub const SUB_NOT_AUTHENTICATED: u32 = 0x14;
    /// Sub-error: request outside a session.
    pub const SUB_NO_SESSION: u32 = 0x15;
}

#[derive(Clone, PartialEq, Message)]
pub struct Frame {
    #[prost(message, optional, tag = "1")]
    pub header: Option<Header>,
    #[prost(bytes = "vec", tag = "2")]
    pub payload: Vec<u8>,
}

#[derive(Clone, Copy, PartialEq, Message)]
pub struct Header {
    #[prost(fixed32, tag = "1")]
    pub frame_info: u32,
    #[prost(fixed32, tag = "2")]
    pub message_info: u32,
    #[prost(fixed32, tag = "3")]
    pub service_info: u32,
    #[prost(fixed32, tag = "4")]
    pub payload_info: u32,
}

#[derive(Clone, PartialEq, Message)]
pub struct Error {
    #[prost(uint32, tag = "1")]
    pub error_code: u32,
    #[prost(uint32, tag = "2")]
    pub error_sub_code: u32,
    #[prost(string, tag = "3")]
    pub error_sub_string: String,
}

#[derive(Clone, PartialEq, Message)]
pub struct CreateSessionInfo {
    #[prost(string, tag = "1")]
    pub username: String,
    #[prost(uint32, tag = "2")]
    pub session_inactivity_timeout: u32,
    #[prost(string, tag = "3")]
    pub password: String,
    #[prost(uint32, tag = "4")]
    pub connection_inactivity_timeout: u32,
}

#[derive(Clone, PartialEq, Message)]
pub struct Feedback {
    #[prost(fixed32, tag = "1")]
    pub frame_id: u32,
    #[prost(message, optional, tag = "2")]
    pub base: Option<BaseFeedback>,
    #[prost(message, repeated, tag = "3")]
    pub actuators: Vec<ActuatorFeedback>,
}

#[derive(Clone, Copy, PartialEq, Message)]
pub struct BaseFeedback {
    #[prost(float, tag = "13")]
    pub tool_pose_x: f32,
    #[prost(float, tag = "14")]
    pub tool_pose_y: f32,
    #[prost(float, tag = "15")]
    pub tool_pose_z: f32,
    #[prost(float, tag = "16")]
    pub tool_pose_theta_x: f32,
    #[prost(float, tag = "17")]
    pub tool_pose_theta_y: f32,
    #[prost(float, tag = "18")]
    pub tool_pose_theta_z: f32,
    #[prost(fixed32, tag = "31")]
    pub fault_bank_a: u32,
    #[prost(fixed32, tag = "32")]
    pub fault_bank_b: u32,
    #[prost(fixed32, tag = "33")]
    pub warning_bank_a: u32,
    #[prost(fixed32, tag = "34")]
    pub warning_bank_b: u32,
}

#[derive(Clone, Copy, PartialEq, Message)]
pub struct ActuatorFeedback {
    #[prost(fixed32, tag = "1")]
    pub command_id: u32,
    #[prost(fixed32, tag = "2")]
    pub status_flags: u32,
    /// Communication jitter, microseconds.
    #[prost(fixed32, tag = "3")]
    pub jitter_comm: u32,
    /// Degrees, [0, 360).
    #[prost(float, tag = "4")]
    pub position: f32,
    /// Degrees per second.
    #[prost(float, tag = "5")]
    pub velocity: f32,
    #[prost(float, tag = "6")]
    pub torque: f32,
    #[prost(float, tag = "7")]
    pub current_motor: f32,
    #[prost(float, tag = "8")]
    pub voltage: f32,
    #[prost(float, tag = "9")]
    pub temperature_motor: f32,
    #[prost(float, tag = "10")]
    pub temperature_core: f32,
    #[prost(fixed32, tag = "11")]
    pub fault_bank_a: u32,
    #[prost(fixed32, tag = "12")]
    pub fault_bank_b: u32,
    #[prost(fixed32, tag = "13")]
    pub warning_bank_a: u32,
    #[prost(fixed32, tag = "14")]
    pub warning_bank_b: u32,
}

#[derive(Clone, PartialEq, Message)]
pub struct JointAngles {
    #[prost(message, repeated, tag = "1")]
    pub joint_angles: Vec<JointAngle>,
}

#[derive(Clone, Copy, PartialEq, Message)]
pub struct JointAngle {
    #[prost(uint32, tag = "1")]
    pub joint_identifier: u32,
    /// Degrees.
    #[prost(float, tag = "2")]
    pub value: f32,
}

/// Why bytes from the wire are not a usable frame or message.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum DecodeError {
    #[error("TCP prefix: bad magic {0:02x?}")]
    BadMagic([u8; 8]),
    #[error("frame length {0} exceeds the limit {MAX_FRAME_LEN}")]
    TooLong(usize),
    #[error("truncated: {what} needs {need} bytes, {have} present")]
    Truncated {
        what: &'static str,
        need: usize,
        have: usize,
    },
    #[error("{what}: protobuf: {message}")]
    Protobuf { what: &'static str, message: String },
    #[error("frame without header")]
    NoHeader,
    #[error("unsupported header version {0}")]
    Version(u32),
    #[error("unknown frame type {0}")]
    FrameType(u32),
    #[error("payload length field {field} but payload has {actual} bytes")]
    PayloadLength { field: u32, actual: usize },
    #[error("feedback has {0} actuators, expected 7")]
    ActuatorCount(usize),
    #[error("joint angles: {0}")]
    JointAngles(String),
}

/// The decoded bit fields of a header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HeaderFields {
    pub frame_type: FrameType,
    pub device_id: u8,
    pub error_code: u16,
    pub error_sub_code: u16,
    pub session_id: u16,
    pub message_id: u16,
    pub service_version: u8,
    pub function_uid: u32,
    pub payload_len: u32,
}

impl HeaderFields {
    /// A request header (version 1, device 0) for `function_uid`.
    pub fn request(
        session_id: u16,
        message_id: u16,
        function_uid: u32,
        payload_len: usize,
    ) -> Self {
        HeaderFields {
            frame_type: FrameType::Request,
            device_id: 0,
            error_code: 0,
            error_sub_code: 0,
            session_id,
            message_id,
            service_version: 1,
            function_uid,
            payload_len: payload_len as u32,
        }
    }

    /// The response to `req`, with an error code (0 = success).
    pub fn response_to(
        req: &HeaderFields,
        session_id: u16,
        error: (u16, u16),
        payload_len: usize,
    ) -> Self {
        HeaderFields {
            frame_type: FrameType::Response,
            error_code: error.0,
            error_sub_code: error.1,
            session_id,
            payload_len: payload_len as u32,
            ..*req
        }
    }

    pub fn pack(&self) -> Header {
        Header {
            frame_info: (1 << 28)
                | ((self.frame_type as u32) << 24)
                | ((self.device_id as u32) << 16)
                | (((self.error_code as u32) & 0xF) << 12)
                | ((self.error_sub_code as u32) & 0xFFF),
            message_info: ((self.session_id as u32) << 16) | self.message_id as u32,
            service_info: ((self.service_version as u32 & 0xF) << 28)
                | (self.function_uid & 0x0FFF_FFFF),
            payload_info: self.payload_len & 0xFF_FFFF,
        }
    }

    pub fn unpack(h: &Header) -> Result<Self, DecodeError> {
        let version = h.frame_info >> 28;
        if version != 1 {
            return Err(DecodeError::Version(version));
        }
        let ft = (h.frame_info >> 24) & 0xF;
        Ok(HeaderFields {
            frame_type: FrameType::from_bits(ft).ok_or(DecodeError::FrameType(ft))?,
            device_id: (h.frame_info >> 16) as u8,
            error_code: ((h.frame_info >> 12) & 0xF) as u16,
            error_sub_code: (h.frame_info & 0xFFF) as u16,
            session_id: (h.message_info >> 16) as u16,
            message_id: h.message_info as u16,
            service_version: (h.service_info >> 28) as u8,
            function_uid: h.service_info & 0x0FFF_FFFF,
            payload_len: h.payload_info & 0xFF_FFFF,
        })
    }
}

/// A frame with its header decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFrame {
    pub header: HeaderFields,
    pub payload: Vec<u8>,
}

/// Serialize a frame (no TCP prefix: this is one UDP datagram).
pub fn encode_frame(header: &HeaderFields, payload: &[u8]) -> Vec<u8> {
    Frame {
        header: Some(header.pack()),
        payload: payload.to_vec(),
    }
    .encode_to_vec()
}

/// Prefix a serialized frame for TCP.
pub fn tcp_wrap(frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(TCP_PREFIX_LEN + frame.len());
    out.extend_from_slice(&TCP_MAGIC);
    out.extend_from_slice(&(frame.len() as u32).to_be_bytes());
    out.extend_from_slice(frame);
    out
}

/// Check a TCP prefix and return the length of the frame that follows.
pub fn parse_tcp_prefix(prefix: &[u8]) -> Result<usize, DecodeError> {
    if prefix.len() < TCP_PREFIX_LEN {
        return Err(DecodeError::Truncated {
            what: "TCP prefix",
            need: TCP_PREFIX_LEN,
            have: prefix.len(),
        });
    }
    let magic: [u8; 8] = prefix[..8].try_into().expect("8 bytes");
    if magic != TCP_MAGIC {
        return Err(DecodeError::BadMagic(magic));
    }
    let len = u32::from_be_bytes(prefix[8..12].try_into().expect("4 bytes")) as usize;
    if len > MAX_FRAME_LEN {
        return Err(DecodeError::TooLong(len));
    }
    Ok(len)
}

/// Decode one frame (a UDP datagram, or a TCP frame without its prefix).
pub fn decode_frame(bytes: &[u8]) -> Result<DecodedFrame, DecodeError> {
    if bytes.len() > MAX_FRAME_LEN {
        return Err(DecodeError::TooLong(bytes.len()));
    }
    let frame = Frame::decode(bytes).map_err(|e| DecodeError::Protobuf {
        what: "Frame",
        message: e.to_string(),
    })?;
    let header = HeaderFields::unpack(&frame.header.ok_or(DecodeError::NoHeader)?)?;
    if header.payload_len as usize != frame.payload.len() {
        return Err(DecodeError::PayloadLength {
            field: header.payload_len,
            actual: frame.payload.len(),
        });
    }
    Ok(DecodedFrame {
        header,
        payload: frame.payload,
    })
}

/// Decode a TCP byte stream chunk that holds exactly one prefixed frame.
pub fn decode_tcp_frame(bytes: &[u8]) -> Result<DecodedFrame, DecodeError> {
    let len = parse_tcp_prefix(bytes)?;
    let body = &bytes[TCP_PREFIX_LEN..];
    if body.len() != len {
        return Err(DecodeError::Truncated {
            what: "TCP frame",
            need: len,
            have: body.len(),
        });
    }
    decode_frame(body)
}

pub fn decode_message<M: Message + Default>(
    what: &'static str,
    bytes: &[u8],
) -> Result<M, DecodeError> {
    M::decode(bytes).map_err(|e| DecodeError::Protobuf {
        what,
        message: e.to_string(),
    })
}

/// The seven joints of one arm from a Feedback: angles in rad wrapped to (-pi, pi], velocities
/// in rad/s, and the per-actuator communication jitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointFeedback {
    pub frame_id: u32,
    pub q: [f64; 7],
    pub dq: [f64; 7],
    pub jitter_comm_us: [u32; 7],
}

/// Degrees (the arm reports [0, 360)) to radians in (-pi, pi], the kinematics' convention.
pub fn deg_to_rad_wrapped(deg: f32) -> f64 {
    clearance_kinematics::wrap_angle((deg as f64).to_radians())
}

pub fn decode_feedback(bytes: &[u8]) -> Result<JointFeedback, DecodeError> {
    let fb: Feedback = decode_message("BaseCyclic.Feedback", bytes)?;
    if fb.actuators.len() != 7 {
        return Err(DecodeError::ActuatorCount(fb.actuators.len()));
    }
    let a = &fb.actuators;
    Ok(JointFeedback {
        frame_id: fb.frame_id,
        q: std::array::from_fn(|j| deg_to_rad_wrapped(a[j].position)),
        dq: std::array::from_fn(|j| (a[j].velocity as f64).to_radians()),
        jitter_comm_us: std::array::from_fn(|j| a[j].jitter_comm),
    })
}

/// Joint angles (rad, wrapped) from a Base.JointAngles, ordered by joint_identifier (0- or
/// 1-based, as long as the seven identifiers are consecutive).
pub fn decode_joint_angles(bytes: &[u8]) -> Result<[f64; 7], DecodeError> {
    let ja: JointAngles = decode_message("Base.JointAngles", bytes)?;
    if ja.joint_angles.len() != 7 {
        return Err(DecodeError::JointAngles(format!(
            "{} joints, expected 7",
            ja.joint_angles.len()
        )));
    }
    let first = ja
        .joint_angles
        .iter()
        .map(|j| j.joint_identifier)
        .min()
        .unwrap_or(0);
    let mut q = [f64::NAN; 7];
    for j in &ja.joint_angles {
        let i = j.joint_identifier.wrapping_sub(first) as usize;
        if i >= 7 || !q[i].is_nan() {
            return Err(DecodeError::JointAngles(format!(
                "joint identifiers not 7 consecutive values (got {})",
                j.joint_identifier
            )));
        }
        q[i] = deg_to_rad_wrapped(j.value);
    }
    Ok(q)
}

/// Radians to the arm's degrees in [0, 360).
pub fn rad_to_deg_positive(rad: f64) -> f32 {
    let d = rad.to_degrees().rem_euclid(360.0);
    // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
    if d >= 360.0 {
        0.0
    } else {
        d as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refresh_feedback_request_matches_the_reference_bytes() {
        let h = HeaderFields::request(1, 2, uid::REFRESH_FEEDBACK, 0);
        let bytes = encode_frame(&h, &[]);
        let expected = [
            0x0a, 0x0f, 0x0d, 0x00, 0x00, 0x00, 0x11, 0x15, 0x02, 0x00, 0x01, 0x00, 0x1d, 0x03,
            0x00, 0x03, 0x10,
        ];
        assert_eq!(bytes, expected);
        let back = decode_frame(&expected).unwrap();
        assert_eq!(back.header, h);
    }

    #[test]
    fn header_bit_fields_round_trip() {
        let req = HeaderFields::request(0xBEEF, 0xFFFF, uid::GET_MEASURED_JOINT_ANGLES, 5);
        let resp = HeaderFields::response_to(&req, 0x1234, (3, 0xABC), 7);
        let back = HeaderFields::unpack(&resp.pack()).unwrap();
        assert_eq!(back, resp);
        assert_eq!(back.function_uid, 0x2007E);
        assert_eq!(back.error_code, 3);
        assert_eq!(back.error_sub_code, 0xABC);
    }

    #[test]
    fn tcp_prefix_checks_magic_and_length() {
        let framed = tcp_wrap(&encode_frame(
            &HeaderFields::request(1, 1, uid::KEEP_ALIVE, 0),
            &[],
        ));
        assert!(decode_tcp_frame(&framed).is_ok());
        let mut bad = framed.clone();
        bad[3] ^= 1;
        assert!(matches!(
            decode_tcp_frame(&bad),
            Err(DecodeError::BadMagic(_))
        ));
        assert!(matches!(
            decode_tcp_frame(&framed[..framed.len() - 1]),
            Err(DecodeError::Truncated { .. })
        ));
        let mut huge = framed;
        huge[8..12].copy_from_slice(&(1u32 << 30).to_be_bytes());
        assert!(matches!(
            decode_tcp_frame(&huge),
            Err(DecodeError::TooLong(_))
        ));
    }

    #[test]
    fn feedback_degrees_become_wrapped_radians() {
        let fb = Feedback {
            frame_id: 42,
            base: Some(BaseFeedback::default()),
            actuators: (0..7)
                .map(|j| ActuatorFeedback {
                    position: [0.0, 90.0, 180.0, 270.0, 359.5, 45.0, 315.0][j],
                    velocity: 180.0,
                    jitter_comm: j as u32,
                    ..Default::default()
                })
                .collect(),
        };
        let j = decode_feedback(&fb.encode_to_vec()).unwrap();
        assert_eq!(j.frame_id, 42);
        let pi = std::f64::consts::PI;
        assert!((j.q[1] - pi / 2.0).abs() < 1e-6);
        assert!((j.q[2].abs() - pi).abs() < 1e-6);
        assert!((j.q[3] + pi / 2.0).abs() < 1e-6);
        assert!((j.q[4] + 0.5f64.to_radians()).abs() < 1e-6);
        assert!((j.dq[0] - pi).abs() < 1e-6);
        assert_eq!(j.jitter_comm_us[6], 6);
        assert!((rad_to_deg_positive(-pi / 2.0) - 270.0).abs() < 1e-4);
    }

    #[test]
    fn wrong_actuator_count_and_wrong_payload_length_are_errors() {
        let fb = Feedback {
            frame_id: 1,
            base: None,
            actuators: vec![ActuatorFeedback::default(); 6],
        };
        assert_eq!(
            decode_feedback(&fb.encode_to_vec()),
            Err(DecodeError::ActuatorCount(6))
        );
        let mut h = HeaderFields::request(1, 1, uid::REFRESH_FEEDBACK, 0);
        h.payload_len = 3;
        assert!(matches!(
            decode_frame(&encode_frame(&h, &[])),
            Err(DecodeError::PayloadLength { .. })
        ));
    }
}
