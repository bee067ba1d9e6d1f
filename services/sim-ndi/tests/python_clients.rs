//! Real third-party Combined API clients against the clearance-sim-ndi process: PlusToolkit's
//! `ndicapi` (its Python module `ndicapy`, the C library inside) and
//! `scikit-surgerynditracker`, from the PyPI packages that scripts/setup-test-python installs in
//! `.venv-test` (tests/python/ndi_clients.py drives them). They must track through the
//! simulator as through a Polaris Vega: PHSR, VER, TX, BX and BX2 answered in the Vega's
//! dialect, its state machine and error codes.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct Sim {
    child: Child,
    port: u16,
}

impl Sim {
    fn start(args: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_clearance-sim-ndi"))
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr: std::net::SocketAddr = line.trim().strip_prefix("tcp=").unwrap().parse().unwrap();
        Sim {
            child,
            port: addr.port(),
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Two .rom files (the content is not interpreted by the simulator; ndicapi uploads 1 KiB of
/// each with PVWR) in a folder removed at the end.
struct Roms {
    dir: PathBuf,
}

impl Roms {
    fn new() -> Roms {
        let dir = std::env::temp_dir().join(format!("clearance-ndi-roms-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (i, name) in ["marker1.rom", "marker2.rom"].iter().enumerate() {
            let bytes: Vec<u8> = (0..752u32).map(|k| (k * 7 + i as u32) as u8).collect();
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        Roms { dir }
    }

    fn paths(&self) -> [String; 2] {
        ["marker1.rom", "marker2.rom"].map(|n| self.dir.join(n).display().to_string())
    }
}

impl Drop for Roms {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn setup_python() {
    let setup = Command::new(root().join("scripts/setup-test-python"))
        .output()
        .expect("run scripts/setup-test-python");
    assert!(
        setup.status.success(),
        "scripts/setup-test-python failed:\n{}",
        String::from_utf8_lossy(&setup.stderr)
    );
}

/// Run one client session (tests/python/ndi_clients.py) against the simulator on `port`.
fn client(mode: &str, port: u16, roms: &Roms) -> Value {
    let [r1, r2] = roms.paths();
    let o = Command::new(root().join(".venv-test/bin/python"))
        .arg(root().join("tests/python/ndi_clients.py"))
        .args([mode, "127.0.0.1", &port.to_string(), &r1, &r2])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "ndi_clients.py {mode}:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "ndi_clients.py {mode} printed no JSON ({e}):\n{}",
            String::from_utf8_lossy(&o.stdout)
        )
    })
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a list of numbers: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn close(got: &[f64], want: &[f64], tol: f64) -> bool {
    got.len() == want.len() && got.iter().zip(want).all(|(a, b)| (a - b).abs() <= tol)
}

/// Tool 1 at (10, -20, -1500) mm, unrotated; tool 2 at (800, 5, -1400) mm, turned 90 degrees
/// about z. Error 0.15 mm (the simulator's).
const TOOL1: [f64; 8] = [1.0, 0.0, 0.0, 0.0, 10.0, -20.0, -1500.0, 0.15];
const TOOL2: [f64; 8] = [
    std::f64::consts::FRAC_1_SQRT_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_1_SQRT_2,
    800.0,
    5.0,
    -1400.0,
    0.15,
];
const TOOLS: [&str; 4] = [
    "--tool",
    "1,0,0,0,10,-20,-1500",
    "--tool",
    "0.70710678,0,0,0.70710678,800,5,-1400",
];

#[test]
fn ndicapi_and_scikit_surgery_track_through_the_simulator() {
    setup_python();
    let roms = Roms::new();
    let sim = Sim::start(&TOOLS);

    // PlusToolkit ndicapi, command by command.
    let py = client("ndicapi", sim.port, &roms);
    let err = |k: &str| py["errors"][k].as_u64().unwrap_or(u64::MAX);
    assert_eq!(err("phrq_before_init"), 0x10, "{py}");
    assert_eq!(py["init"][1], 0, "{py}");
    assert!(py["ver0"].as_str().unwrap().contains("Freeze Tag:"), "{py}");
    assert_eq!(err("tx_before_tstart"), 0x0C, "{py}");
    assert_eq!(py["phsr_to_free"], 0);
    assert_eq!(py["handles"], serde_json::json!([1, 2]));
    assert_eq!(err("pena_before_pinit"), 0x0E, "{py}");
    assert_eq!(py["phsr_not_initialized"], serde_json::json!([1, 2]));
    assert_eq!(py["phsr_not_enabled"], serde_json::json!([1, 2]));
    assert_eq!(py["phsr_enabled"], 2);
    assert_eq!(err("tstart"), 0);
    assert_eq!(err("pinit_while_tracking"), 0x0C, "{py}");
    let bx = py["bx"].as_array().unwrap();
    let mut last_frame = 0.0;
    for (k, f) in bx.iter().enumerate() {
        assert_eq!(f["error"], 0, "BX {k}: {f}");
        assert!(close(&numbers(&f["transforms"][0]), &TOOL1, 1e-4), "{f}");
        assert!(close(&numbers(&f["transforms"][1]), &TOOL2, 1e-4), "{f}");
        let frames = numbers(&f["frames"]);
        assert_eq!(frames[0], frames[1], "one frame number per frame");
        assert!(frames[0] > last_frame || k == 0, "frames advance: {py}");
        last_frame = frames[0];
    }
    let tx = &py["tx"];
    assert_eq!(tx["error"], 0, "{tx}");
    // TX's fixed point: 1e-4 for the quaternion and the error, 0.01 mm for the position.
    assert!(close(&numbers(&tx["transforms"][0]), &TOOL1, 0.011), "{tx}");
    assert!(close(&numbers(&tx["transforms"][1]), &TOOL2, 0.011), "{tx}");
    assert!(numbers(&tx["frames"])[0] >= last_frame, "{tx}");
    assert_eq!(
        err("bx2"),
        0,
        "BX2 framing and CRC as ndicapi checks them: {py}"
    );
    assert_eq!(err("tstop"), 0);

    // scikit-surgerynditracker, through its own NDITracker class: BX with this firmware.
    let sk = client("sksurgery", sim.port, &roms);
    assert_eq!(sk["capture"], "BX:0801", "{sk}");
    check_sksurgery_frames(&sk, true);

    // A firmware scikit-surgerynditracker reads with TX, and robot 2's marker not seen.
    let old = Sim::start(&[
        TOOLS[0],
        TOOLS[1],
        TOOLS[2],
        TOOLS[3],
        "--freeze-tag",
        "Polaris Vega 008",
        "--missing",
        "2",
    ]);
    let sk = client("sksurgery", old.port, &roms);
    assert_eq!(sk["capture"], "TX:0801", "{sk}");
    check_sksurgery_frames(&sk, false);
}

/// Four frames of NDITracker.get_frame(): both handles, advancing frame numbers, tool 1's
/// pose (quaternion then translation), tool 2's when `tool2_seen` (else NaN, as the library
/// reports a missing tool).
fn check_sksurgery_frames(sk: &Value, tool2_seen: bool) {
    assert_eq!(sk["tools"], serde_json::json!([1, 2]), "{sk}");
    let frames = sk["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 4);
    let first = numbers(&frames[0]["frames"])[0];
    let last = numbers(&frames[3]["frames"])[0];
    assert!(last > first, "frame numbers advance: {sk}");
    for f in frames {
        assert_eq!(f["handles"], serde_json::json!([1, 2]), "{f}");
        let t1 = numbers(&f["tracking"][0]);
        assert!(close(&t1, &TOOL1[..7], 0.011), "tool 1: {f}");
        let t2 = numbers(&f["tracking"][1]);
        if tool2_seen {
            assert!(close(&t2, &TOOL2[..7], 0.011), "tool 2: {f}");
        } else {
            assert!(t2.iter().all(|v| v.is_nan()), "tool 2 missing: {f}");
        }
    }
}
