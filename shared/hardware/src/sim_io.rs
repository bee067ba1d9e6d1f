//! Socket reading shared by the simulated peers (Kortex and NDI servers).

use std::io::{ErrorKind, Read};
use std::net::TcpStream;

/// One read with the stream's read timeout: appends what arrived to `buf` and returns true,
/// returns true with nothing appended on a timeout (the caller re-checks its stop flag), and
/// false once the peer closed the connection or it failed.
pub(crate) fn read_into(stream: &mut TcpStream, chunk: &mut [u8], buf: &mut Vec<u8>) -> bool {
    match stream.read(chunk) {
        Ok(0) => false,
        Ok(n) => {
            buf.extend_from_slice(&chunk[..n]);
            true
        }
        Err(e) => matches!(
            e.kind(),
            ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
        ),
    }
}
