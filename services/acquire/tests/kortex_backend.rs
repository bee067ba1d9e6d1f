//! clearance-acquire with the `kortex` backend as a process, against two simulated Gen3 arms and
//! a simulated NDI tracker on loopback: it records valid samples with both arms' joints and the
//! tracked base, marks the samples without a base pose invalid, and exits cleanly on SIGTERM.

use clearance_hardware::kortex::sim::{SimConfig, SimGen3, Still};
use clearance_hardware::ndi::sim::{SimBehaviour, SimNdi, SimTool};
use clearance_hardware::ndi::MarkerPose;
use clearance_recording::read_recording;
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

const Q1: [f64; 7] = [0.0, 0.3, 0.0, -2.0, 0.0, 0.9, 1.5];
const Q2: [f64; 7] = [0.5, -0.3, 0.2, -1.8, 0.1, 0.7, 0.0];

fn tool(q: [f64; 4], t_mm: [f64; 3]) -> SimTool {
    SimTool {
        pose: MarkerPose {
            q,
            t_mm,
            error_mm: 0.1,
        },
        missing: false,
        out_of_volume: false,
    }
}

#[test]
fn kortex_backend_records_real_protocol_samples_and_faults() {
    let a1 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q1))).unwrap();
    let a2 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q2))).unwrap();
    // Robot 2's base 1.2 m along x, turned 180 degrees about z.
    let ndi = SimNdi::start(
        [127, 0, 0, 1].into(),
        0,
        SimBehaviour {
            tools: vec![
                tool([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1500.0]),
                tool([0.0, 0.0, 0.0, 1.0], [1200.0, 0.0, -1500.0]),
            ],
            rate_hz: 60.0,
            corrupt_every: 0,
            silent: false,
        },
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("clearance-kortex-backend-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let iso = clearance_runtime::Isolation {
        prefix: Some(format!("kb{}_", std::process::id())),
        root: Some(format!("{}/", dir.join("iox").display())),
    };
    // Removes the run's iceoryx2 files also when the test fails.
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso);
    let record = dir.join("session.csv");
    let arm = |s: &SimGen3| {
        format!(
            "[[kortex.arm]]\nhost = \"127.0.0.1\"\ntcp_port = {}\nudp_port = {}\nrequest_timeout_us = 50000\ncredentials = {{ username = \"admin\", password = \"admin\" }}\n",
            s.tcp_addr().port(),
            s.udp_addr().port()
        )
    };
    let config = format!(
        "[isolation]\nprefix = \"kb{pid}_\"\nroot = \"{root}/\"\n\n[acquire]\nbackend = \"kortex\"\nrecord = \"{record}\"\n\n[alert]\nstaleness_limit_ms = 50\n\n\
         [kortex]\nrate_hz = 500\n{a1}{a2}\n[kortex.tracker]\nmode = \"capi\"\nhost = \"127.0.0.1\"\nport = {port}\n\
         max_age_ms = 100\ncalibration = [ {{ translation_m = [0, 0, 0], quaternion_wxyz = [1, 0, 0, 0] }}, {{ translation_m = [0, 0, 0], quaternion_wxyz = [1, 0, 0, 0] }} ]\n",
        pid = std::process::id(),
        root = dir.join("iox").display(),
        record = record.display(),
        a1 = arm(&a1),
        a2 = arm(&a2),
        port = ndi.addr().port(),
    );
    let config_path = dir.join("pipeline.toml");
    std::fs::write(&config_path, config).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_clearance-acquire"))
        .arg("--config")
        .arg(&config_path)
        .env_remove("KORTEX_USERNAME")
        .env_remove("KORTEX_PASSWORD")
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    ndi.update(|b| b.tools[1].missing = true);
    std::thread::sleep(Duration::from_millis(300));
    ndi.update(|b| b.tools[1].missing = false);
    std::thread::sleep(Duration::from_millis(500));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    assert_eq!(child.wait().unwrap().code(), Some(0));

    let rows = read_recording(&record).unwrap();
    assert!(
        rows.len() > 400,
        "{} samples in 1.8 s at 500 Hz",
        rows.len()
    );
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.state.seq, k as u64 + 1, "consecutive seq");
    }
    let valid: Vec<_> = rows.iter().filter(|r| r.state.is_valid()).collect();
    let invalid = rows.len() - valid.len();
    // The missing marker (300 ms at 500 Hz, plus the start-up before the first feedback).
    assert!(invalid >= 100, "{invalid} invalid samples");
    assert!(valid.len() >= 300, "{} valid samples", valid.len());
    for r in &valid {
        for j in 0..7 {
            assert!((r.state.q[j] - Q1[j]).abs() < 1e-5 && (r.state.q[7 + j] - Q2[j]).abs() < 1e-5);
        }
        assert!((r.state.bases[1].position[0] - 1.2).abs() < 1e-6);
        // Robot 2's x axis points back at robot 1.
        assert!((r.state.bases[1].axes[0][0] + 1.0).abs() < 1e-6);
        let t = r.t_sources;
        assert!(t.arms[..2].iter().all(|&t| t > 0) && t.base > 0, "{t:?}");
    }
    // After the marker came back, samples are valid again.
    assert!(rows.last().unwrap().state.is_valid());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_refused_login_is_reported_backs_off_and_never_shows_the_password() {
    use clearance_hardware::kortex::Credentials;
    const SECRET: &str = "s3cret-WRONG-7319";
    let right = SimConfig {
        credentials: Credentials {
            username: "admin".into(),
            password: "the-right-one".into(),
        },
        ..SimConfig::loopback()
    };
    let a1 = SimGen3::start(right, Arc::new(Still(Q1))).unwrap();
    let a2 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q2))).unwrap();
    let dir = std::env::temp_dir().join(format!("clearance-kortex-refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let iso = clearance_runtime::Isolation {
        prefix: Some(format!("kr{}_", std::process::id())),
        root: Some(format!("{}/", dir.join("iox").display())),
    };
    let _cleanup = clearance_runtime::config::RemoveOnDrop(iso);
    let arm = |s: &SimGen3, password: &str| {
        format!(
            "[[kortex.arm]]\nhost = \"127.0.0.1\"\ntcp_port = {}\nudp_port = {}\nrequest_timeout_us = 50000\nreconnect_backoff_ms = 50\npermanent_backoff_max_ms = 800\ncredentials = {{ username = \"admin\", password = \"{password}\" }}\n",
            s.tcp_addr().port(),
            s.udp_addr().port()
        )
    };
    let config = format!(
        "[isolation]\nprefix = \"kr{pid}_\"\nroot = \"{root}/\"\n\n[acquire]\nbackend = \"kortex\"\n\n[alert]\nstaleness_limit_ms = 50\n\n\
         [kortex]\nrate_hz = 200\n{a1}{a2}\n[kortex.tracker]\nmode = \"fixed\"\nbase2 = {{ xyz = [1.2, 0, 0], rpy = [0, 0, 3.14159] }}\n",
        pid = std::process::id(),
        root = dir.join("iox").display(),
        a1 = arm(&a1, SECRET),
        a2 = arm(&a2, "admin"),
    );
    let config_path = dir.join("pipeline.toml");
    std::fs::write(&config_path, config).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_clearance-acquire"))
        .arg("--config")
        .arg(&config_path)
        .env("RUST_LOG", "debug")
        .env_remove("KORTEX_USERNAME")
        .env_remove("KORTEX_PASSWORD")
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let refused = || {
        a1.counters()
            .refused_logins
            .load(std::sync::atomic::Ordering::Relaxed)
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while refused() == 0 {
        assert!(std::time::Instant::now() < deadline, "no login attempt");
        std::thread::sleep(Duration::from_millis(20));
    }
    let first = refused();
    std::thread::sleep(Duration::from_millis(3000));
    let in_3s = refused() - first;
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let log =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert!(
        !log.contains(SECRET),
        "the password is in the output:\n{log}"
    );
    assert!(log.contains("refuses us permanently"), "{log}");
    assert!(log.contains("login refused"), "{log}");
    // 50 ms doubling to 800 ms: a handful of logins in 3 s, not one every 50 ms (60).
    assert!((2..=10).contains(&in_3s), "{in_3s} logins in 3 s");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_kortex_configuration_debug_never_shows_a_password() {
    let section: clearance_hardware::kortex::source::KortexSection = toml::from_str(
        "[[arm]]\nhost = \"10.0.0.1\"\ncredentials = { username = \"u\", password = \"pw-9931\" }\n",
    )
    .unwrap();
    let debug = format!("{section:?} {:?}", section.arms[0]);
    assert!(!debug.contains("pw-9931"), "{debug}");
    assert!(debug.contains("<redacted>"), "{debug}");
}
