//! The clearance-sim-ndi binary as a process: tracking over the Combined API, a missing tool,
//! CRC corruption, silence after a while, clean exit on SIGTERM.

use clearance_hardware::ndi::capi::{CapiClient, CapiError};
use clearance_hardware::ndi::PoseProblem;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn start(args: &[&str]) -> (Child, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_clearance-sim-ndi"))
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line.trim().strip_prefix("tcp=").unwrap().parse().unwrap();
    (child, addr)
}

fn terminate(mut child: Child) -> i32 {
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    child.wait().unwrap().code().unwrap_or(-1)
}

#[test]
fn tracks_reports_missing_tool_detects_crc_errors_and_goes_silent() {
    let (child, addr) = start(&[
        "--tool",
        "1,0,0,0,0,0,-1500",
        "--tool",
        "1,0,0,0,800,0,-1500",
        "--missing",
        "2",
        "--corrupt-every",
        "4",
        "--silent-after-s",
        "1.0",
    ]);
    let mut c = CapiClient::connect(addr, Duration::from_millis(200)).unwrap();
    c.start_tracking(&[None, None]).unwrap();
    let mut crc = 0;
    for _ in 0..8 {
        match c.bx() {
            Ok(bx) => {
                assert_eq!(bx.tools[0].pose.unwrap().t_mm, [0.0, 0.0, -1500.0]);
                assert_eq!(bx.tools[1].pose, Err(PoseProblem::Missing));
            }
            Err(CapiError::Crc { .. }) => crc += 1,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(crc, 2);
    std::thread::sleep(Duration::from_millis(1100));
    assert!(matches!(c.bx(), Err(CapiError::Timeout { .. })));
    assert_eq!(terminate(child), 0);
}

#[test]
fn bad_tool_argument_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_clearance-sim-ndi"))
        .args(["--tool", "1,0,0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("7 numbers"), "{err}");
}

#[test]
fn the_control_socket_silences_freezes_and_hides_the_tools() {
    use clearance_hardware::sim_control::send_command;
    let path = std::env::temp_dir().join(format!(
        "clearance-sim-ndi-faults-{}.sock",
        std::process::id()
    ));
    let (child, addr) = start(&["--control", path.to_str().unwrap()]);
    let mut c = CapiClient::connect(addr, Duration::from_millis(300)).unwrap();
    c.start_tracking(&[None, None]).unwrap();
    let first = c.bx().unwrap();
    assert!(first.tools.iter().all(|t| t.pose.is_ok()));

    let reply = send_command(&path, "freeze").unwrap();
    assert!(
        reply.starts_with("error freeze takes 1 argument"),
        "{reply}"
    );
    assert_eq!(send_command(&path, "freeze 600").unwrap(), "ok");
    let a = c.bx().unwrap();
    std::thread::sleep(Duration::from_millis(100)); // six frames at 60 Hz
    let b = c.bx().unwrap();
    assert_eq!(a, b, "frozen: the same frame number and poses");
    // After the freeze the frame number advances again.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while c.bx().unwrap().tools[0].frame == a.tools[0].frame {
        assert!(std::time::Instant::now() < deadline, "still frozen");
        std::thread::sleep(Duration::from_millis(20));
    }

    assert_eq!(send_command(&path, "out-of-volume 400").unwrap(), "ok");
    let bx = c.bx().unwrap();
    assert!(
        bx.tools
            .iter()
            .all(|t| t.pose == Err(PoseProblem::OutOfVolume)),
        "{bx:?}"
    );

    assert_eq!(send_command(&path, "silence 500").unwrap(), "ok");
    assert!(matches!(c.bx(), Err(CapiError::Timeout { .. })));
    // Silence over: a fresh session tracks again.
    std::thread::sleep(Duration::from_millis(500));
    let mut c = CapiClient::connect(addr, Duration::from_millis(300)).unwrap();
    c.start_tracking(&[None, None]).unwrap();
    assert!(c.bx().unwrap().tools.iter().all(|t| t.pose.is_ok()));

    assert_eq!(terminate(child), 0);
    assert!(!path.exists(), "the control socket is removed at exit");
}
