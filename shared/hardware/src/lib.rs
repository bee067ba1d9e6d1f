//! Hardware protocols for the `kortex` acquire backend, without vendor SDKs:
//! - [`kortex`]: the Kortex API wire format and a TCP + UDP client for Kinova Gen3 arms, plus a
//!   simulated arm ([`kortex::sim`]) speaking the same protocol on real sockets, and the acquire
//!   stage's Kortex source with its `[kortex]` table ([`kortex::source`]);
//! - [`ndi`]: NDI Track CSV import and a Combined API (TCP) client for the optical tracker,
//!   plus a simulated position sensor ([`ndi::sim`]);
//! - [`base_pose`]: robot 2's base in robot 1's frame from the tracked markers, held for the
//!   1 kHz joint samples with a staleness limit;
//! - [`sim_control`]: the simulators' fault-control socket (`--control PATH`).
//!
//! Every decoder returns a typed error on malformed input and never panics (see the
//! `fuzz_decoders` test and fuzz/).

pub mod base_pose;
pub mod fuzz_entry;
pub mod kortex;
pub mod ndi;
pub mod sim_control;
mod sim_io;

/// CLOCK_MONOTONIC in nanoseconds (the clock of every receive time in this crate, the same
/// clock as `clearance_messages::monotonic_ns`).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
