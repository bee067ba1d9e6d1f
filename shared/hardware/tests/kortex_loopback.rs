//! The Kortex client against the simulated Gen3 on real loopback sockets.

use clearance_hardware::kortex::sim::{Impairments, SimConfig, SimGen3, Still};
use clearance_hardware::kortex::wire::{self, uid, HeaderFields};
use clearance_hardware::kortex::{
    ArmClient, ArmConfig, Credentials, KortexError, ReadingSource, SessionOptions,
};
use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

const POSE: [f64; 7] = [0.1, 0.26, -3.0, -2.27, 0.5, 0.96, 1.57];

fn sim(impairments: Impairments) -> SimGen3 {
    let cfg = SimConfig {
        impairments,
        ..SimConfig::loopback()
    };
    SimGen3::start(cfg, Arc::new(Still(POSE))).unwrap()
}

/// A client with a generous per-request timeout: on a loaded 2-core CI machine a 3 ms timeout
/// would turn scheduling hiccups into losses, and these tests count losses exactly.
fn client_for(s: &SimGen3, request_timeout_ms: u64) -> ArmClient {
    let mut cfg = ArmConfig::new("127.0.0.1", s.tcp_addr().port(), s.udp_addr().port());
    cfg.credentials = Some(Credentials {
        username: "admin".into(),
        password: "admin".into(),
    });
    cfg.request_timeout_us = request_timeout_ms * 1000;
    cfg.reconnect_backoff_ms = 20;
    ArmClient::new(cfg)
}

#[test]
fn session_setup_and_feedback_in_radians() {
    let s = sim(Impairments::default());
    let mut c = client_for(&s, 200);
    let r = c.poll().unwrap();
    assert_eq!(r.source, ReadingSource::Cyclic);
    for (j, want) in POSE.iter().enumerate() {
        assert!(
            (r.q[j] - want).abs() < 1e-5,
            "joint {j}: {} vs {want}",
            r.q[j]
        );
        assert_eq!(r.dq[j], 0.0);
    }
    assert_eq!(r.jitter_comm_us[3], 53);
    let f1 = r.frame_id.unwrap();
    let f2 = c.poll().unwrap().frame_id.unwrap();
    assert!(f2 > f1);
    assert_eq!(
        s.counters().sessions.load(Ordering::Relaxed),
        2,
        "one TCP and one UDP session"
    );
}

#[test]
fn one_kilohertz_feedback_without_loss() {
    let s = sim(Impairments::default());
    let mut c = client_for(&s, 200);
    let start = Instant::now();
    let mut last_frame = 0;
    for k in 1..=1000u32 {
        let r = c.poll().unwrap();
        let f = r.frame_id.unwrap();
        assert!(f > last_frame, "frame ids increase");
        last_frame = f;
        // Absolute deadlines: 1 ms period.
        let due = start + Duration::from_millis(k as u64);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
    let st = c.stats();
    assert_eq!(
        (st.requests, st.feedback, st.timeouts, st.late),
        (1000, 1000, 0, 0)
    );
    // TCP idles during a second of cyclic polling: KeepAlive every 150 ms keeps it open.
    assert!(st.keepalives >= 4, "{st:?}");
    assert_eq!(
        s.counters().keepalives.load(Ordering::Relaxed),
        st.keepalives
    );
}

#[test]
fn injected_loss_gives_exact_timeout_counts() {
    let s = sim(Impairments {
        drop_every: 10,
        ..Default::default()
    });
    // 100 ms: far beyond any scheduling delay, so only the injected drops time out.
    let mut c = client_for(&s, 100);
    let mut lost = 0;
    for _ in 0..200 {
        match c.poll() {
            Ok(_) => {}
            Err(KortexError::Timeout { .. }) => lost += 1,
            Err(e) => panic!("{e}"),
        }
    }
    let st = c.stats();
    assert_eq!(lost, 20);
    assert_eq!((st.requests, st.feedback, st.timeouts), (200, 180, 20));
    assert_eq!(st.reconnects, 0, "isolated losses are tolerated");
    assert_eq!(s.counters().feedback_dropped.load(Ordering::Relaxed), 20);
}

#[test]
fn injected_delay_times_out_counts_late_answers_and_falls_back_to_tcp() {
    let s = sim(Impairments {
        delay: Duration::from_millis(40),
        ..Default::default()
    });
    let mut c = client_for(&s, 10);
    // Three consecutive timeouts (the default limit) drop the UDP session ...
    for _ in 0..3 {
        assert!(matches!(c.poll(), Err(KortexError::Timeout { .. })));
    }
    assert!(!c.is_cyclic());
    // ... and the arm is read over TCP until UDP is back.
    let r = c.poll().unwrap();
    assert_eq!(r.source, ReadingSource::TcpFallback);
    assert!((r.q[2] - POSE[2]).abs() < 1e-5);
    assert!(
        r.dq.iter().all(|v| v.is_nan()),
        "the fallback has no velocities"
    );
    let st = c.stats();
    assert_eq!(st.timeouts, 3);
    assert_eq!(st.fallback_reads, 1);
    // Answers that come after their request timed out are discarded and counted; the UDP
    // session's own CreateSession waits long enough to skip nothing.
    assert!(st.late <= 3, "{st:?}");
}

#[test]
fn wrong_credentials_are_refused() {
    let mut cfg = SimConfig::loopback();
    cfg.credentials.password = "s3cret".into();
    let s = SimGen3::start(cfg, Arc::new(Still(POSE))).unwrap();
    let mut c = client_for(&s, 50);
    let e = c.poll().unwrap_err();
    assert!(e.is_auth_refused(), "{e}");
    assert!(
        !e.to_string().contains("admin"),
        "no credentials in errors: {e}"
    );
    assert!(s.counters().refused_logins.load(Ordering::Relaxed) >= 1);
    assert_eq!(s.counters().sessions.load(Ordering::Relaxed), 0);
    let creds = Credentials {
        username: "u".into(),
        password: "topsecret".into(),
    };
    assert!(!format!("{creds:?}").contains("topsecret"));
}

#[test]
fn reconnects_after_the_simulator_restarts() {
    let s = sim(Impairments::default());
    let (tcp, udp) = (s.tcp_addr(), s.udp_addr());
    let mut c = client_for(&s, 20);
    c.poll().unwrap();
    s.stop();
    // The arm is gone: errors, never a reading.
    let mut errors = 0;
    for _ in 0..20 {
        if c.poll().is_err() {
            errors += 1;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(errors, 20);
    let cfg = SimConfig {
        tcp_port: tcp.port(),
        udp_port: udp.port(),
        ..SimConfig::loopback()
    };
    let s2 = SimGen3::start(cfg, Arc::new(Still(POSE))).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    let reading = loop {
        if let Ok(r) = c.poll() {
            if r.source == ReadingSource::Cyclic {
                break r;
            }
        }
        assert!(
            Instant::now() < deadline,
            "no reconnection: {:?}",
            c.stats()
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!((reading.q[0] - POSE[0]).abs() < 1e-5);
    assert!(c.stats().reconnects >= 1, "{:?}", c.stats());
    drop(s2);
}

#[test]
fn malformed_datagrams_are_typed_errors() {
    // A fake arm: a correct CreateSession answer, then garbage for every feedback request.
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let t = std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        let garbage: [&[u8]; 3] = [
            &[0x0a, 0x0f, 0x0d, 0x00], // truncated header
            &[0xff; 9],                // not protobuf
            &wire::encode_frame(&HeaderFields::request(1, 2, uid::REFRESH_FEEDBACK, 0), &[])[..16], // cut
        ];
        for k in 0..4 {
            let (n, from) = server.recv_from(&mut buf).unwrap();
            let req = wire::decode_frame(&buf[..n]).unwrap().header;
            let reply = if k == 0 {
                wire::encode_frame(&HeaderFields::response_to(&req, 7, (0, 0), 0), &[])
            } else {
                garbage[k - 1].to_vec()
            };
            server.send_to(&reply, from).unwrap();
        }
    });
    let mut stats = Default::default();
    let opts = SessionOptions {
        request_timeout: Duration::from_millis(500),
        ..Default::default()
    };
    let creds = Credentials {
        username: "admin".into(),
        password: "admin".into(),
    };
    let mut udp =
        clearance_hardware::kortex::client::UdpSession::connect(addr, &creds, &opts, &mut stats)
            .unwrap();
    assert_eq!(udp.session_id(), 7);
    for _ in 0..3 {
        let e = udp.refresh_feedback(&mut stats).unwrap_err();
        assert!(matches!(e, KortexError::Decode { .. }), "{e}");
    }
    t.join().unwrap();
}
