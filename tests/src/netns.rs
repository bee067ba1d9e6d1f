//! A private network namespace for the tests that run DDS (tests/tests/ros2.rs): no discovery or
//! data packet of a test may leave loopback or reach the machine's real interface.
//!
//! [`inside_private_netns`] re-executes the calling test (this test binary, filtered to its own
//! name) under `unshare -n` with only loopback up, multicast on and a 224.0.0.0/4 route to it,
//! and reports the child's result; inside, it checks that loopback is the only interface and lets
//! the test body run. Every process the body starts (the pipeline, the Python Cyclone DDS peer)
//! inherits the namespace. iceoryx2's shared memory and Unix sockets work there as ever.

use std::process::Command;

const INSIDE: &str = "CLEARANCE_TEST_NETNS";

/// The namespace set-up, then the command: `unshare -n bash -c SETUP bash CMD ARGS...`.
const SETUP: &str = "set -e; ip link set lo up; ip link set lo multicast on; \
     ip route add 224.0.0.0/4 dev lo; exec \"$@\"";

/// Whether the caller runs inside the test's private namespace (then it runs the test body).
/// Outside, it runs test `name` of this binary in a fresh namespace, panics if that fails, and
/// returns false (the caller returns: the body ran in the child).
pub fn inside_private_netns(name: &str) -> bool {
    if std::env::var_os(INSIDE).is_some() {
        // /proc/net/dev is this network namespace's (sysfs would still show the host's).
        let interfaces: Vec<String> = std::fs::read_to_string("/proc/self/net/dev")
            .expect("/proc/self/net/dev")
            .lines()
            .skip(2)
            .filter_map(|l| l.split(':').next().map(|n| n.trim().to_owned()))
            .collect();
        assert_eq!(
            interfaces,
            ["lo"],
            "the private network namespace must have loopback only"
        );
        return true;
    }
    let exe = std::env::current_exe().expect("the test binary");
    let out = Command::new("unshare")
        .args(["-n", "bash", "-c", SETUP, "bash"])
        .arg(exe)
        .args(["--exact", name, "--nocapture", "--test-threads", "1"])
        .env(INSIDE, "1")
        .output()
        .expect("run unshare (util-linux; the tests run as root)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "{name} in its private network namespace failed ({}):\n{text}",
        out.status
    );
    // The child ran the test, not zero tests (a wrong name would pass silently).
    assert!(
        text.contains("1 passed"),
        "{name}: the child did not run the test:\n{text}"
    );
    false
}
