//! A private network namespace for DDS that must never leave this machine's loopback (the ROS 2
//! tests and the ROS 2 latency bench): `unshare -n` with only loopback up, multicast on and a
//! 224.0.0.0/4 route to it, so that no discovery or data packet reaches a real interface.
//! It needs root (or CAP_SYS_ADMIN). iceoryx2's shared memory and Unix sockets work there as ever.

use std::path::Path;
use std::process::Command;

/// Set in the environment of a process started by [`command`] (it runs inside).
pub const INSIDE: &str = "CLEARANCE_PRIVATE_NETNS";

/// The namespace set-up, then the command: `unshare -n bash -c SETUP bash PROGRAM ARGS...`.
pub const SETUP: &str = "set -e; ip link set lo up; ip link set lo multicast on; \
     ip route add 224.0.0.0/4 dev lo; exec \"$@\"";

/// `program` to be run in a fresh private network namespace (add its arguments), marked with
/// [`INSIDE`].
pub fn command(program: &Path) -> Command {
    let mut c = Command::new("unshare");
    c.args(["-n", "bash", "-c", SETUP, "bash"])
        .arg(program)
        .env(INSIDE, "1");
    c
}

/// Whether this process was started by [`command`].
pub fn marked_inside() -> bool {
    std::env::var_os(INSIDE).is_some()
}

/// The interfaces of this process's network namespace (/proc/self/net/dev is the namespace's
/// own; sysfs would still show the host's).
pub fn interfaces() -> std::io::Result<Vec<String>> {
    Ok(std::fs::read_to_string("/proc/self/net/dev")?
        .lines()
        .skip(2)
        .filter_map(|l| l.split(':').next().map(|n| n.trim().to_owned()))
        .collect())
}

/// Whether loopback is this namespace's only interface.
pub fn loopback_only() -> bool {
    interfaces().is_ok_and(|i| i == ["lo"])
}
