//! The status line on a real terminal: the real clearance-alert with its stdout on a pty of 80,
//! 120 and 200 columns, fed by this test over real shared memory. The line must fit the
//! terminal (never wrap: one column to spare), keep the state and its reasons first, and cut no
//! field; a machine without a sound player is said once on the screen and in every Alert.

use clearance_messages::alert::reason;
use clearance_messages::clearance::RATES_VALID;
use clearance_messages::geometry::VALID;
use clearance_messages::{
    monotonic_ns, services, Alert, Clearance, ClosestPair, NeuralClearance, Stamps,
};
use clearance_runtime::{create_node, Input, Isolation, Output};
use iceoryx2::prelude::*;
use std::fs::File;
use std::io::Read;
use std::os::fd::FromRawFd;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_clearance-alert");

/// A pty of `cols` columns: (master, slave).
fn pty(cols: u16) -> (File, File) {
    let (mut master, mut slave) = (-1, -1);
    let size = libc::winsize {
        ws_row: 24,
        ws_col: cols,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: openpty writes the two descriptors it opens; the size is only read.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            &size,
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: both descriptors were just opened and are owned by nothing else.
    unsafe { (File::from_raw_fd(master), File::from_raw_fd(slave)) }
}

/// A clearance sample closing in: WARNING (arms too close, approaching) with a prediction.
fn clearance(seq: u64) -> Clearance {
    let t = monotonic_ns();
    let pair = |d: f64| ClosestPair {
        distance_m: d,
        witness: [[0.0; 3]; 2],
        link: [4, 5],
        arms: [1, 2],
        _pad: [0; 4],
    };
    Clearance {
        seq,
        t_acquired_ns: t,
        stamps: Stamps {
            acquire_ns: t,
            fk_ns: t,
            distance_ns: t,
            ..Stamps::default()
        },
        axis: pair(0.183),
        surface: pair(0.033),
        flags: VALID | RATES_VALID,
        reason: 0,
        axis_rate_m_s: -0.52,
        surface_rate_m_s: -0.52,
        mesh: ClosestPair::NONE,
        pair_count: 0,
        bad_arms: 0,
        lagging_arms: 0,
        _pad_pairs: [0; 5],
        pairs: [clearance_messages::PairClearance::NONE; 6],
    }
}

/// What the alert drew on a terminal of `cols` columns, and the Alerts it published.
fn run_on_a_terminal(cols: u16) -> (String, Vec<Alert>) {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("alt{}c{cols}_", std::process::id());
    let root = format!("{}/", dir.path().join("iox").display());
    let config = dir.path().join("pipeline.toml");
    // Budgets far above any hiccup of a loaded machine: the line's width is under test here.
    std::fs::write(
        &config,
        format!(
            "[isolation]\nprefix = \"{prefix}\"\nroot = \"{root}\"\n\n[alert]\n\
             fault_hold_samples = 5\nstaleness_limit_ms = 3000\nanalytical_budget_us = 2000000\n\
             neural_budget_us = 2000000\nstatus = \"auto\"\nstatus_interval_ms = 50\n\
             sound = \"device\"\nevent_log = \"{}\"\n",
            dir.path().join("events.jsonl").display()
        ),
    )
    .unwrap();
    let iso = Isolation {
        prefix: Some(prefix.clone()),
        root: Some(root),
    };
    let node = create_node::<ipc::Service>("terminal_test", &iso.iox_config().unwrap()).unwrap();
    let clearance_out =
        Output::<ipc::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let neural_out =
        Output::<ipc::Service, NeuralClearance>::open(&node, services::NEURAL_CLEARANCE).unwrap();
    let alerts_in = Input::<ipc::Service, Alert>::open(&node, services::ALERT).unwrap();

    let (mut master, slave) = pty(cols);
    // No player on PATH: the machine without sound of the issue.
    let empty_path = dir.path().join("bin");
    std::fs::create_dir(&empty_path).unwrap();
    let mut child = Command::new(BIN)
        .arg("--config")
        .arg(&config)
        .env("PATH", &empty_path)
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .env_remove("CLEARANCE_RUN_DIR")
        .stdin(Stdio::null())
        .stdout(slave)
        .stderr(File::create(dir.path().join("stderr.txt")).unwrap())
        .spawn()
        .unwrap();
    let screen = Arc::new(Mutex::new(Vec::new()));
    let reader = {
        let screen = screen.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            // Ends with EIO once the alert, the only holder of the slave, has exited.
            while let Ok(n) = master.read(&mut buf) {
                if n == 0 {
                    break;
                }
                screen.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        })
    };
    let warning_lines = |screen: &[u8]| {
        String::from_utf8_lossy(screen)
            .split(['\r', '\n'])
            .filter(|l| l.starts_with("!! WARNING"))
            .count()
    };
    let mut alerts = Vec::new();
    let end = Instant::now() + Duration::from_secs(60);
    let mut seq = 1;
    while warning_lines(&screen.lock().unwrap()) < 3 {
        assert!(
            Instant::now() < end,
            "no WARNING lines within 60 s: {:?}; stderr: {}",
            String::from_utf8_lossy(&screen.lock().unwrap()),
            std::fs::read_to_string(dir.path().join("stderr.txt")).unwrap_or_default()
        );
        let c = clearance(seq);
        neural_out
            .publish(NeuralClearance {
                predicted_m: 0.25,
                flags: VALID,
                model_id: 1,
                ..NeuralClearance::invalid(seq, c.t_acquired_ns, c.stamps, 0)
            })
            .unwrap();
        clearance_out.publish(c).unwrap();
        seq += 1;
        alerts_in.drain(|a| alerts.push(*a)).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: kill(2) on the pid of our own, still unreaped child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    reader.join().unwrap();
    alerts_in.drain(|a| alerts.push(*a)).unwrap();
    let screen = String::from_utf8_lossy(&screen.lock().unwrap()).into_owned();
    (screen, alerts)
}

/// The lines drawn (redrawn in place: split at '\r'), without the padding over longer ones.
fn drawn(screen: &str) -> Vec<&str> {
    screen
        .split(['\r', '\n'])
        .map(str::trim_end)
        .filter(|l| !l.is_empty())
        .collect()
}

fn check(cols: u16, must_show: &[&str]) {
    let (screen, alerts) = run_on_a_terminal(cols);
    let lines = drawn(&screen);
    let notices: Vec<&&str> = lines
        .iter()
        .filter(|l| l.contains("NO AUDIBLE WARNING"))
        .collect();
    assert_eq!(notices.len(), 1, "the silence said once: {lines:#?}");
    assert!(
        notices[0].starts_with("NO AUDIBLE WARNING: no aplay, paplay or pw-play on PATH"),
        "{notices:?}"
    );
    assert!(
        alerts.iter().all(|a| a.reason & reason::NO_SOUND != 0) && !alerts.is_empty(),
        "every Alert says the silence"
    );
    let status: Vec<&&str> = lines
        .iter()
        .filter(|l| {
            // The priority's marks before the state: `!!!` high, `!!` medium.
            ["SAFE", "!! WARNING", "!!! WARNING", "!!! FAULT"]
                .iter()
                .any(|s| l.starts_with(s))
        })
        .collect();
    assert!(!status.is_empty(), "{lines:#?}");
    for line in &status {
        assert!(
            line.chars().count() < cols as usize,
            "{} characters on {cols} columns: {line}",
            line.chars().count()
        );
    }
    // The first WARNING line (the last, drawn at the exit, may cover an interval without
    // samples).
    let warning = status
        .iter()
        .find(|l| l.starts_with("!! WARNING"))
        .expect("a WARNING line");
    // The priority in words follows the state where the line has room for it.
    assert!(
        warning
            .replacen(" | medium priority", "", 1)
            .starts_with("!! WARNING  arms too close, approaching fast | axis 0.183 surf 0.033"),
        "{warning}"
    );
    for field in must_show {
        assert!(
            warning.contains(field),
            "{field:?} missing at {cols}: {warning}"
        );
    }
    // No field cut: the line ends with a whole group (its unit, or a count's last number).
    let last_group = warning.rsplit(" | ").next().unwrap();
    let whole = [" m", " s", " µs"].iter().any(|e| last_group.ends_with(e))
        || ((last_group.starts_with("W ") || last_group.starts_with("nn miss"))
            && last_group.contains(" late "));
    assert!(whole, "cut at {cols}: {warning}");
}

#[test]
fn the_status_line_fits_80_columns() {
    check(80, &["surf 0.033 m"]);
}

#[test]
fn the_status_line_fits_120_columns() {
    check(120, &["nn 0.250 ("]);
}

#[test]
fn the_status_line_fits_200_columns() {
    check(
        200,
        &[
            "!! WARNING  arms too close, approaching fast | medium priority | axis",
            "nn 0.250 (",
            "rate -0.52 m/s pred 0.100 m ttt 0.00 s",
            " Hz lat ",
        ],
    );
}
