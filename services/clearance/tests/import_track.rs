//! `clearance import-track` end to end: real files in, a recording out that the acquire crate's
//! reader accepts, and clear errors for a config without calibrations.

use clearance_recording::replay::read_recording;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

// Two tracker frames 17 ms apart (60 Hz): both markers seen, then robot 2's marker missing.
const TRACK: &str = "Tools,Port 0x01: b1,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,Port 0x02: b2,Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers\n\
2,Port 0x01: b1,1,100.000,0,OK,1,0,0,0,0,0,-1500,0.1,0,Port 0x02: b2,1,100.000,0,OK,1,0,0,0,800,100,-1500,0.1,0\n\
2,Port 0x01: b1,2,100.017,0,OK,1,0,0,0,0,0,-1500,0.1,0,Port 0x02: b2,2,100.017,0,Missing,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,-3.697314E28,0\n";

const CONFIG: &str = "[kortex.tracker]\nmax_age_ms = 50.0\ncalibration = [\n  { translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n  { translation_m = [0.0, 0.0, 0.0], quaternion_wxyz = [1.0, 0.0, 0.0, 0.0] },\n]\n";

fn joint_log(times: &[f64]) -> String {
    let mut s = String::from("t_s");
    for arm in 1..=2 {
        for j in 1..=7 {
            s += &format!(",r{arm}_q{j}");
        }
    }
    s += "\n";
    for (k, t) in times.iter().enumerate() {
        s += &format!("{t}");
        for _ in 0..14 {
            s += &format!(",{}", 0.1 * k as f64);
        }
        s += "\n";
    }
    s
}

struct Dir(PathBuf);
impl Dir {
    fn new(tag: &str) -> Dir {
        let d =
            std::env::temp_dir().join(format!("clearance-import-cli-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Dir(d)
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn import_track(track: &Path, joints: &Path, config: &Path, out: &Path) -> Output {
    Command::new(BIN)
        .args(["import-track", "--track"])
        .arg(track)
        .arg("--joints")
        .arg(joints)
        .arg("--config")
        .arg(config)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn track_export_and_joint_log_become_a_replayable_recording() {
    let dir = Dir::new("ok");
    let track = dir.file("track.csv", TRACK);
    let joints = dir.file("joints.csv", &joint_log(&[100.002, 100.010, 100.020]));
    let config = dir.file("cart.toml", CONFIG);
    let out = dir.0.join("session.rec.csv");
    let o = import_track(&track, &joints, &config, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("3 samples, 1 of them without a valid base pose"),
        "{stderr}"
    );
    let rec = read_recording(&out).unwrap();
    assert_eq!(rec.len(), 3);
    assert!(rec[0].state.is_valid() && rec[1].state.is_valid());
    // Robot 2's marker at (800, 100) mm in the tracker frame, both calibrations identity.
    assert!((rec[0].state.bases[1].position[0] - 0.8).abs() < 1e-9);
    assert!((rec[0].state.bases[1].position[1] - 0.1).abs() < 1e-9);
    assert!(
        !rec[2].state.is_valid(),
        "robot 2's marker is missing in the newest tracker frame"
    );
}

#[test]
fn an_mcap_output_is_the_same_recording() {
    let dir = Dir::new("mcap");
    let track = dir.file("track.csv", TRACK);
    let joints = dir.file("joints.csv", &joint_log(&[100.002, 100.010, 100.020]));
    let config = dir.file("cart.toml", CONFIG);
    let csv = dir.0.join("session.rec.csv");
    let mcap = dir.0.join("session.mcap");
    for out in [&csv, &mcap] {
        let o = import_track(&track, &joints, &config, out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(std::fs::read(&mcap).unwrap().starts_with(b"\x89MCAP0\r\n"));
    let (a, b) = (
        read_recording(&csv).unwrap(),
        read_recording(&mcap).unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        let (p, q) = (&x.state, &y.state);
        assert_eq!(p.q.map(f64::to_bits), q.q.map(f64::to_bits));
        assert_eq!(p.dq.map(f64::to_bits), q.dq.map(f64::to_bits));
        assert_eq!(
            (p.seq, p.t_source_ns, p.flags, p.reason),
            (q.seq, q.t_source_ns, q.flags, q.reason)
        );
        // Bit for bit: a missing base is NaN (empty CSV fields, JSON null) in both.
        let bits = |position: [f64; 3], axes: [[f64; 3]; 3]| {
            (
                position.map(f64::to_bits),
                axes.map(|c| c.map(f64::to_bits)),
            )
        };
        assert_eq!(
            bits(p.bases[1].position, p.bases[1].axes),
            bits(q.bases[1].position, q.bases[1].axes)
        );
        assert_eq!(x.t_receive_ns, y.t_receive_ns);
    }
    let o = Command::new(BIN)
        .args(["recording", "summary"])
        .arg(&mcap)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("clearance/arm_state") && text.contains("1..3"),
        "{text}"
    );
}

#[test]
fn a_config_without_calibrations_is_a_clear_error() {
    let dir = Dir::new("bad");
    let track = dir.file("track.csv", TRACK);
    let joints = dir.file("joints.csv", &joint_log(&[100.002]));
    let config = dir.file("demo.toml", "[acquire]\nbackend = \"mock\"\n");
    let out = dir.0.join("session.rec.csv");
    let o = import_track(&track, &joints, &config, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        stderr.contains("demo.toml: no [kortex.tracker] table"),
        "{stderr}"
    );
    assert!(!out.exists(), "no recording is written on error");
}
