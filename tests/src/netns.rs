//! A private network namespace for the tests that run DDS (tests/tests/ros2.rs): no discovery or
//! data packet of a test may leave loopback or reach the machine's real interface.
//!
//! [`inside_private_netns`] re-executes the calling test (this test binary, filtered to its own
//! name) in a namespace of `clearance_ros2::netns` (loopback only, multicast on, a 224.0.0.0/4
//! route to it) and reports the child's result; inside, it checks that loopback is the only
//! interface and lets the test body run. Every process the body starts (the pipeline, the Python
//! Cyclone DDS peer) inherits the namespace.

use clearance_ros2::netns;

/// Whether the caller runs inside the test's private namespace (then it runs the test body).
/// Outside, it runs test `name` of this binary in a fresh namespace, panics if that fails, and
/// returns false (the caller returns: the body ran in the child).
pub fn inside_private_netns(name: &str) -> bool {
    if netns::marked_inside() {
        assert_eq!(
            netns::interfaces().expect("/proc/self/net/dev"),
            ["lo"],
            "the private network namespace must have loopback only"
        );
        return true;
    }
    let exe = std::env::current_exe().expect("the test binary");
    let out = netns::command(&exe)
        .args(["--exact", name, "--nocapture", "--test-threads", "1"])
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
