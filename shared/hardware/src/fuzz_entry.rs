//! The decoder entry points that the cargo-fuzz targets (fuzz/) and the stable bounded fuzz test
//! (tests/fuzz_decoders.rs) drive with arbitrary bytes. Each must return, never panic.

use crate::kortex::wire;
use crate::ndi::{capi, csv};
use std::path::Path;

/// Everything a Kortex datagram or TCP frame goes through: frame, prefix and both payloads.
/// Returns whether the bytes were a frame.
pub fn kortex_frame(data: &[u8]) -> bool {
    let frame = wire::decode_tcp_frame(data).or_else(|_| wire::decode_frame(data));
    match frame {
        Ok(f) => {
            let _ = wire::decode_feedback(&f.payload);
            let _ = wire::decode_joint_angles(&f.payload);
            let _ = wire::decode_message::<wire::Error>("Error", &f.payload);
            let _ =
                wire::decode_message::<wire::CreateSessionInfo>("CreateSessionInfo", &f.payload);
            true
        }
        Err(_) => false,
    }
}

/// A BX reply and a text reply. Returns whether the bytes were a BX reply.
pub fn bx(data: &[u8]) -> bool {
    let _ = capi::bx_total_len(data);
    let _ = capi::check_text_reply("BX", data);
    capi::decode_bx(data).is_ok()
}

/// An NDI Track CSV export (header and rows). Returns whether it parsed.
pub fn ndi_csv(data: &[u8]) -> bool {
    match std::str::from_utf8(data) {
        Ok(text) => csv::parse_track_csv(Path::new("fuzz.csv"), text).is_ok(),
        Err(_) => false,
    }
}
