//! The view (clearance-view) with the real pipeline under the supervisor: a real headless
//! Chromium on the operator page, a Foxglove WebSocket client, misbehaving clients, and the
//! proof that the view changes no alert decision (the alert log of a scripted run is the same
//! without the view, with it, and with it killed mid-run).
//!
//! Generous deadlines and budgets (as in pipeline.rs): these tests check what is shown and
//! decided, not how fast; figures measured on the way are printed, not asserted.

use std::collections::HashSet;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use clearance_e2e::browser::{http_get, screenshot_dir, Browser};
use clearance_e2e::{
    config_dir, read_event_log, read_log_events, HealthWatch, LoggedTransition, Pipeline, Run,
};
use clearance_messages::{services, Alert, AlertState, Clearance, Health};
use clearance_supervisor::iox;
use serde_json::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

struct Ports {
    page: SocketAddr,
    foxglove: SocketAddr,
}

impl Ports {
    fn new() -> Self {
        Ports {
            page: ([127, 0, 0, 1], free_port()).into(),
            foxglove: ([127, 0, 0, 1], free_port()).into(),
        }
    }
}

/// The mock approach (9 s) through fk, distance and alert (no neural estimate: the decisions
/// are deterministic), plus the view when `view` is set. `drain_ms`: how long the pipeline
/// runs on after the source stopped.
fn pipeline(run: &Run, ports: &Ports, view: bool, drain_ms: u64) -> String {
    let scenario = config_dir().join("scenarios/approach.toml");
    let acquire = format!(
        "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"exit\"",
        scenario.display()
    );
    let p = Pipeline::new(run, &acquire).drain_ms(drain_ms);
    if view {
        p.view(ports.page, ports.foxglove).render()
    } else {
        p.render()
    }
}

/// Polls the view's /frame.json until it answers; the frame.
fn wait_for_page(run: &Run, page: SocketAddr) -> Value {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok((200, body)) = http_get(page, "/frame.json") {
            return serde_json::from_str(&body).expect("frame JSON");
        }
        assert!(Instant::now() < end, "page never up\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn view_pid(health: &HealthWatch) -> (u32, u32) {
    let (h, _) = health
        .wait_for(Duration::from_secs(60), |h: &Health| {
            h.stage("view").is_some_and(|s| s.pid != 0)
        })
        .expect("view in Health");
    let s = h.stage("view").unwrap();
    (s.pid, s.restarts)
}

fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}

fn finish(run: &mut Run) -> Vec<LoggedTransition> {
    let code = run.wait_supervisor(Duration::from_secs(90)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let summary = run.summary().unwrap();
    for t in summary["topics"].as_array().unwrap() {
        assert_eq!(t["lost"], 0, "{summary:#}");
    }
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
    read_event_log(&run.dir.join("alert-events.jsonl")).unwrap()
}

/// The transitions up to the end of the scenario (the end-of-run silence is decided by a
/// deadline whose timing is not part of the comparison).
fn decided(log: &[LoggedTransition]) -> Vec<(u64, String, String, String)> {
    let last = log.iter().map(|t| t.seq).max().unwrap_or(0);
    log.iter()
        .filter(|t| !(t.source == "deadline" && t.seq == last))
        .map(|t| (t.seq, t.from.clone(), t.to.clone(), t.source.clone()))
        .collect()
}

const PAGE_STATE: &str = "(() => { const a = document.getElementById('axis'); \
     if (!a || !document.body) return null; \
     return JSON.stringify({state: document.body.dataset.state, axis: a.dataset.value || null, \
     text: a.textContent, reason: document.getElementById('reason').textContent}); })()";

/// The page's state, distance and reason; None while the page is still loading.
fn page_state(browser: &mut Browser) -> Option<Value> {
    let v = browser.eval(PAGE_STATE).unwrap();
    v.as_str().map(|s| serde_json::from_str(s).unwrap())
}

/// The reason of a FAULT the page showed after a WARNING, from its history of shown states.
fn fault_shown_after_warning(browser: &mut Browser) -> Option<String> {
    let v = browser
        .eval("JSON.stringify(window.clearanceShownStates || [])")
        .unwrap();
    let shown: Vec<Value> = serde_json::from_str(v.as_str().unwrap_or("[]")).unwrap_or_default();
    let warning = shown.iter().position(|s| s["state"] == "WARNING")?;
    shown[warning..]
        .iter()
        .find(|s| s["state"] == "FAULT")
        .map(|s| s["reason"].as_str().unwrap_or("").to_owned())
}

#[test]
fn the_page_shows_the_approach_then_fault_then_the_lost_pipeline() {
    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, pipeline(&run, &ports, true, 3000)).unwrap();
    run.start_supervisor().unwrap();
    wait_for_page(&run, ports.page);
    let node = iox::create_node("e2e-view", &run.iox_config()).unwrap();
    let alert = iox::watch::<Alert>(&node, services::ALERT).unwrap();
    // Every published distance, taken by a thread of its own every millisecond: the loop below
    // waits on the browser, and on a loaded machine its pauses would overflow a subscriber's
    // queue and make a shown distance look unpublished.
    let published = std::sync::Arc::new(std::sync::Mutex::new(HashSet::<u64>::new()));
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let collector = {
        let (published, done, cfg) = (published.clone(), done.clone(), run.iox_config());
        std::thread::spawn(move || {
            let node = iox::create_node("e2e-view-clearance", &cfg).unwrap();
            let clearance = iox::watch::<Clearance>(&node, services::CLEARANCE).unwrap();
            loop {
                let last = done.load(std::sync::atomic::Ordering::Relaxed);
                let mut set = published.lock().unwrap();
                while let Some(c) = clearance.subscriber.receive().unwrap() {
                    set.insert(c.axis.distance_m.to_bits());
                }
                drop(set);
                if last {
                    return;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let url = format!("http://{}/", ports.page);
    let mut browser = Browser::open(&url, &run.dir).unwrap();
    let shots = screenshot_dir();

    let mut shown: Vec<f64> = Vec::new();
    let mut seen_warning_at: Option<Instant> = None;
    let mut alert_warning_at: Option<Instant> = None;
    let mut approach_shot = false;
    let mut fault_after_warning = false;
    let end = Instant::now() + Duration::from_secs(90);
    while !fault_after_warning {
        assert!(
            Instant::now() < end,
            "no FAULT after WARNING\n{}",
            run.logs()
        );
        while let Some(a) = alert.subscriber.receive().unwrap() {
            if a.state() == AlertState::Warning && alert_warning_at.is_none() {
                alert_warning_at = Some(Instant::now());
            }
        }
        let Some(page) = page_state(&mut browser) else {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        if let Some(v) = page["axis"].as_str().and_then(|v| v.parse::<f64>().ok()) {
            shown.push(v);
        }
        match page["state"].as_str().unwrap() {
            "WARNING" => {
                let first = *seen_warning_at.get_or_insert_with(Instant::now);
                if !approach_shot && first.elapsed() > Duration::from_millis(300) {
                    browser
                        .screenshot(&shots.join("view-approach.png"))
                        .unwrap();
                    approach_shot = true;
                }
            }
            "FAULT" if seen_warning_at.is_some() => {
                fault_after_warning = true;
                assert!(
                    page["reason"].as_str().unwrap().contains("no fresh data"),
                    "{page}"
                );
                browser.screenshot(&shots.join("view-fault.png")).unwrap();
            }
            _ => {}
        }
        // A FAULT the page showed between two of these polls (a screenshot on a busy machine
        // takes seconds): the page's own history of what it showed.
        if !fault_after_warning && seen_warning_at.is_some() {
            if let Some(reason) = fault_shown_after_warning(&mut browser) {
                assert!(reason.contains("no fresh data"), "{reason}");
                println!("the FAULT was shown between two polls: no view-fault.png this run");
                fault_after_warning = true;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if let (Some(a), Some(p)) = (alert_warning_at, seen_warning_at) {
        println!(
            "WARNING on the Alert topic -> on the page: {:.0} ms (10 ms polling on both sides)",
            p.saturating_duration_since(a).as_secs_f64() * 1e3
        );
    }
    assert!(approach_shot, "the page never stayed in WARNING");
    // The distance shown is a distance the Clearance topic published, exactly.
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    collector.join().unwrap();
    let published = published.lock().unwrap();
    let distinct: HashSet<u64> = shown.iter().map(|v| v.to_bits()).collect();
    assert!(
        distinct.len() >= 10,
        "the distance hardly moved: {distinct:?}"
    );
    let strangers: Vec<f64> = shown
        .iter()
        .filter(|v| !published.contains(&v.to_bits()))
        .copied()
        .collect();
    assert!(
        strangers.is_empty(),
        "shown but never published: {strangers:?}"
    );

    // The run ends (drain_ms after the source stopped): the page must say it lost the pipeline.
    drop(alert);
    drop(node);
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    let stopped = Instant::now();
    let end = stopped + Duration::from_secs(30);
    loop {
        let page = page_state(&mut browser).expect("the page is loaded");
        if page["state"] == "NO DATA" {
            println!(
                "pipeline stopped -> page says NO DATA: {:.0} ms",
                stopped.elapsed().as_secs_f64() * 1e3
            );
            assert!(page["reason"].as_str().unwrap().contains("lost"), "{page}");
            browser.screenshot(&shots.join("view-lost.png")).unwrap();
            break;
        }
        assert!(Instant::now() < end, "the page still shows {page}");
        std::thread::sleep(Duration::from_millis(10));
    }
    println!("screenshots in {}", shots.display());
}

/// Reads Foxglove protocol messages until `f` returns Some.
fn foxglove_until<T>(
    ws: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    timeout: Duration,
    mut f: impl FnMut(&Message) -> Option<T>,
) -> T {
    let end = Instant::now() + timeout;
    loop {
        assert!(Instant::now() < end, "nothing matched within {timeout:?}");
        let msg = ws.read().expect("foxglove read");
        if let Some(v) = f(&msg) {
            return v;
        }
    }
}

#[test]
fn the_foxglove_endpoint_advertises_its_channels_and_the_messages_decode() {
    use foxglove::schemas::{FrameTransforms, SceneUpdate};
    use prost::Message as _;

    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, pipeline(&run, &ports, true, 300)).unwrap();
    run.start_supervisor().unwrap();
    wait_for_page(&run, ports.page);
    let mut request = format!("ws://{}", ports.foxglove)
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let end = Instant::now() + Duration::from_secs(30);
    let (mut ws, _) = loop {
        match tungstenite::connect(request.clone()) {
            Ok(c) => break c,
            Err(e) => {
                assert!(
                    Instant::now() < end,
                    "foxglove endpoint: {e}\n{}",
                    run.logs()
                );
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    }
    // serverInfo, then the advertised channels.
    let mut channels: Vec<Value> = Vec::new();
    let wanted = [
        ("/clearance/arms", "foxglove.SceneUpdate", "protobuf"),
        (
            "/clearance/closest_pair",
            "foxglove.SceneUpdate",
            "protobuf",
        ),
        ("/tf", "foxglove.FrameTransforms", "protobuf"),
        ("/clearance/distances", "clearance.Distances", "json"),
        ("/clearance/alert", "clearance.Alert", "json"),
        ("/clearance/health", "clearance.Health", "json"),
        ("/clearance/latency", "clearance.Latency", "json"),
    ];
    foxglove_until(&mut ws, Duration::from_secs(30), |m| {
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t).unwrap();
            if v["op"] == "advertise" {
                channels.extend(v["channels"].as_array().unwrap().iter().cloned());
            }
        }
        wanted
            .iter()
            .all(|(topic, _, _)| channels.iter().any(|c| c["topic"] == *topic))
            .then_some(())
    });
    let id_of = |topic: &str| -> u64 {
        let c = channels.iter().find(|c| c["topic"] == topic).unwrap();
        let (_, schema, encoding) = wanted.iter().find(|w| w.0 == topic).unwrap();
        assert_eq!(c["schemaName"], *schema, "{c}");
        assert_eq!(c["encoding"], *encoding, "{c}");
        c["id"].as_u64().unwrap()
    };
    let ids: Vec<u64> = wanted.iter().map(|w| id_of(w.0)).collect();
    let subscribe = serde_json::json!({"op": "subscribe", "subscriptions":
        ids.iter().enumerate().map(|(i, id)| serde_json::json!({"id": i as u32, "channelId": id})).collect::<Vec<_>>()});
    ws.send(Message::text(subscribe.to_string())).unwrap();

    // One decoded message of each channel (the arms once the approach is running).
    let mut got = [false; 7];
    foxglove_until(&mut ws, Duration::from_secs(60), |m| {
        let Message::Binary(b) = m else { return None };
        assert_eq!(b[0], 1, "message data opcode");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as usize;
        let payload = &b[13..];
        match sub {
            0 => {
                let s = SceneUpdate::decode(payload).unwrap();
                assert_eq!(s.entities.len(), 2);
                for e in &s.entities {
                    assert_eq!(e.frame_id, "robot1_base");
                    // The link meshes (vision bracelets, the default: 13 convex parts an arm),
                    // no instrument.
                    assert_eq!(e.triangles.len(), 13, "{}", e.id);
                    assert!(e.triangles.iter().all(|t| t.indices.len() >= 12), "{e:?}");
                }
            }
            1 => {
                let s = SceneUpdate::decode(payload).unwrap();
                assert_eq!(s.entities[0].id, "closest_pair");
                if let Some(l) = s.entities[0].lines.first() {
                    assert_eq!(l.points.len(), 2);
                }
            }
            2 => {
                let t = FrameTransforms::decode(payload).unwrap();
                assert!(t
                    .transforms
                    .iter()
                    .any(|t| t.child_frame_id == "robot2_base"));
            }
            3 => {
                let v: Value = serde_json::from_slice(payload).unwrap();
                assert_eq!(v["warn_m"], 0.2, "{v}");
                if v["axis_m"].is_null() {
                    return None; // before the first sample
                }
                assert!(v["axis_m"].is_number(), "{v}");
            }
            4 => {
                let v: Value = serde_json::from_slice(payload).unwrap();
                assert!(v["state"].is_string() && v["level"].is_number(), "{v}");
            }
            5 => {
                let v: Value = serde_json::from_slice(payload).unwrap();
                assert!(v["stages"].is_array(), "{v}");
            }
            6 => {
                let v: Value = serde_json::from_slice(payload).unwrap();
                assert!(v.get("end_to_end_us").is_some(), "{v}");
            }
            _ => panic!("unknown subscription {sub}"),
        }
        got[sub] = true;
        got.iter().all(|g| *g).then_some(())
    });
    drop(ws);
    finish(&mut run);
}

#[test]
fn bad_clients_leave_the_view_and_the_pipeline_alone() {
    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, pipeline(&run, &ports, true, 300)).unwrap();
    run.start_supervisor().unwrap();
    wait_for_page(&run, ports.page);
    let health = HealthWatch::open(&run).unwrap();
    let (pid, restarts) = view_pid(&health);
    let rss_before = rss_kib(pid);
    let ws_url = format!("ws://{}/ws", ports.page);

    // 50 page clients at once, each taking a frame, all kept open.
    let clients: Vec<_> = (0..50)
        .map(|_| {
            let (mut ws, _) = tungstenite::connect(ws_url.as_str()).expect("page client");
            let frame = ws.read().expect("a frame");
            assert!(frame.is_text());
            ws
        })
        .collect();
    // Clients that never read: their socket buffers fill, the view drops them.
    let stuck: Vec<_> = (0..5)
        .map(|_| {
            tungstenite::connect(ws_url.as_str())
                .expect("stuck client")
                .0
        })
        .collect();
    // Garbage: raw bytes instead of HTTP, a head that never ends, oversized and invalid
    // WebSocket messages, a silent connection, a POST.
    let mut junk = TcpStream::connect(ports.page).unwrap();
    let _ = junk.write_all(&[0xff; 64 * 1024]);
    let mut endless = TcpStream::connect(ports.page).unwrap();
    let _ = endless.write_all(b"GET / HTTP/1.1\r\nX: ");
    let _ = endless.write_all(&[b'a'; 16 * 1024]);
    let silent = TcpStream::connect(ports.page).unwrap();
    let (mut big, _) = tungstenite::connect(ws_url.as_str()).unwrap();
    let _ = big.send(Message::binary(vec![0u8; 1 << 20]));
    let (mut chatty, _) = tungstenite::connect(ws_url.as_str()).unwrap();
    for _ in 0..100 {
        let _ = chatty.send(Message::text("{\"op\":\"stop the arms\"}"));
    }
    let mut post = TcpStream::connect(ports.page).unwrap();
    post.write_all(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n")
        .unwrap();
    let mut answer = String::new();
    let _ = post.read_to_string(&mut answer);
    assert!(answer.starts_with("HTTP/1.1 405"), "{answer}");
    let (code, _) = http_get(ports.page, "/../../etc/passwd").unwrap();
    assert_eq!(code, 404);

    // Long enough for the stuck clients to be dropped (2 s write timeout).
    std::thread::sleep(Duration::from_secs(4));
    let (status, body) = http_get(ports.page, "/frame.json").expect("page still served");
    assert_eq!(status, 200);
    let frame: Value = serde_json::from_str(&body).unwrap();
    assert!(frame["state"].is_string());
    let rss_after = rss_kib(pid);
    println!("view RSS: {rss_before} kB before, {rss_after} kB with 50 clients and the bad ones");
    assert!(
        rss_after < rss_before + 128 * 1024,
        "{rss_before} kB -> {rss_after} kB"
    );
    assert_eq!(view_pid(&health), (pid, restarts), "the view restarted");
    drop((clients, stuck, junk, endless, silent, big, chatty));
    drop(health);
    let log = finish(&mut run);
    // The decisions were taken on samples, none by a deadline or Health before the end.
    let d = decided(&log);
    assert!(
        d.iter().all(|t| t.3 == "analytical"),
        "a decision not on a sample: {d:?}"
    );
    let summary = run.summary().unwrap();
    let view = summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "view")
        .cloned()
        .unwrap_or_default();
    assert_eq!(view["restarts"], 0, "{summary:#}");
}

#[test]
fn the_alert_log_is_the_same_without_the_view_with_it_and_with_it_killed() {
    let run_once = |view: bool, kill: bool| -> Vec<(u64, String, String, String)> {
        let ports = Ports::new();
        let mut run = Run::new("").unwrap();
        std::fs::write(&run.config, pipeline(&run, &ports, view, 300)).unwrap();
        run.start_supervisor().unwrap();
        if kill {
            let health = HealthWatch::open(&run).unwrap();
            let (pid, _) = view_pid(&health);
            // Mid-run: once the arms are close.
            let node = iox::create_node("e2e-kill", &run.iox_config()).unwrap();
            let alert = iox::watch::<Alert>(&node, services::ALERT).unwrap();
            let end = Instant::now() + Duration::from_secs(60);
            'wait: loop {
                while let Some(a) = alert.subscriber.receive().unwrap() {
                    if a.state() == AlertState::Warning {
                        break 'wait;
                    }
                }
                assert!(Instant::now() < end, "no WARNING\n{}", run.logs());
                std::thread::sleep(Duration::from_millis(5));
            }
            // SAFETY: plain syscall on the view's pid (a child of our supervisor).
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
            let (h, _) = health
                .wait_for(Duration::from_secs(30), |h: &Health| {
                    h.stage("view")
                        .is_some_and(|s| s.restarts >= 1 && s.pid != 0 && s.pid != pid)
                })
                .expect("the view restarted");
            assert!(h.stage("view").unwrap().is_observer());
        }
        let log = finish(&mut run);
        decided(&log)
    };
    let without = run_once(false, false);
    let with = run_once(true, false);
    let killed = run_once(true, true);
    assert!(
        without.iter().any(|t| t.2 == "WARNING"),
        "the scenario warns: {without:?}"
    );
    assert_eq!(without, with, "the view changed the alert log");
    assert_eq!(without, killed, "killing the view changed the alert log");
}

// ---- the alarm as IEC 60601-1-8 wants it: flashing by priority, the audio pause (issue 25) ----

/// The arms lean in on joint 2 (as in approach.toml: 0.2 rad far apart, 0.59 rad 0.2 m, 0.75 rad
/// nearly touching): SAFE for 4 s, then a WARNING held 30 s (0.61 rad, the capsule surfaces
/// still apart; long enough for the test's steps on a busy machine, where a screenshot takes
/// seconds), then contact (0.78 rad) for 2 s, then the source stops (FAULT).
// 200 Hz, not 1 kHz: the page's flashing and the pause are what is tested, and a pipeline that
// loses samples on a loaded machine (a 64-sample queue overflowing while a stage is descheduled)
// raises seq-gap FAULTs, whose high priority rightly ends the pause under test.
const ALARM_SCENARIO: &str = r#"name = "alarm"
rate_hz = 200
base2 = { xyz = [1.2, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }
start = [0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]

[[segment]]
kind = "hold"
duration_s = 4.0

[[segment]]
kind = "move"
to = [0.0, 0.61, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.61, 0.0, 0.0, 0.0, 0.0, 0.0]
duration_s = 1.5

[[segment]]
kind = "hold"
duration_s = 30.0

[[segment]]
kind = "move"
to = [0.0, 0.78, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.78, 0.0, 0.0, 0.0, 0.0, 0.0]
duration_s = 0.5

[[segment]]
kind = "hold"
duration_s = 2.0
"#;

/// A raw `POST /pause` with the given Origin and token; the status code.
fn post_pause(page: SocketAddr, origin: Option<&str>, token: Option<&str>) -> u16 {
    let mut s = TcpStream::connect(page).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut head = format!("POST /pause HTTP/1.1\r\nHost: {page}\r\nContent-Length: 0\r\n");
    if let Some(o) = origin {
        head.push_str(&format!("Origin: {o}\r\n"));
    }
    if let Some(t) = token {
        head.push_str(&format!("X-Clearance-Token: {t}\r\n"));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes()).unwrap();
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    answer
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status in {answer:?}"))
}

/// The token this run's page carries.
fn page_token(page: SocketAddr) -> String {
    let (code, body) = http_get(page, "/").unwrap();
    assert_eq!(code, 200);
    let mark = "name=\"clearance-pause-token\" content=\"";
    let start = body.find(mark).expect("the token in the page") + mark.len();
    body[start..start + 32].to_owned()
}

const START_SAMPLING: &str =
    "(() => { window.__flash = []; const b = document.getElementById('banner'); \
     window.__flashTimer = setInterval(() => window.__flash.push([performance.now(), \
     getComputedStyle(b).backgroundColor, \
     document.body.dataset.state + ':' + document.body.dataset.priority]), 10); return true; })()";

/// The banner's background colour sampled every 10 ms for `seconds` (page time ms, colour,
/// `STATE:priority` shown).
fn sample_banner(browser: &mut Browser, seconds: f64) -> Vec<(f64, String, String)> {
    browser.eval(START_SAMPLING).unwrap();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let v = browser
        .eval("(() => { clearInterval(window.__flashTimer); return JSON.stringify(window.__flash); })()")
        .unwrap();
    let rows: Vec<(f64, String, String)> = serde_json::from_str(v.as_str().unwrap()).unwrap();
    rows
}

/// The flashing frequency (Hz) of the samples showing `priority`: from the first to the last
/// change into the `bright` colour; None with fewer than three such changes.
fn flash_hz(samples: &[(f64, String, String)], priority: &str, bright: &str) -> Option<f64> {
    let ours: Vec<&(f64, String, String)> = samples
        .iter()
        .filter(|s| s.2.ends_with(&format!(":{priority}")))
        .collect();
    let rises: Vec<f64> = ours
        .windows(2)
        .filter(|w| w[0].1 != bright && w[1].1 == bright)
        .map(|w| w[1].0)
        .collect();
    (rises.len() >= 3)
        .then(|| (rises.len() - 1) as f64 / ((rises[rises.len() - 1] - rises[0]) / 1000.0))
}

/// The banner flashes at a rate within `hz`: sampled `seconds` on the page. On a machine so
/// busy that the page's own 10 ms sampler runs at a fraction of its rate (its median spacing
/// over 50 ms), rises cannot be timed: then the rate is the one the page's style asks of the
/// browser (1 / the banner's `animation-duration`), and the samples must still show both the
/// bright and the dark phase of `priority`, so that the banner did flash.
fn assert_flashes(
    browser: &mut Browser,
    seconds: f64,
    priority: &str,
    bright: &str,
    hz: std::ops::RangeInclusive<f64>,
) {
    let samples = sample_banner(browser, seconds);
    let mut spacing: Vec<f64> = samples.windows(2).map(|w| w[1].0 - w[0].0).collect();
    spacing.sort_by(f64::total_cmp);
    let median_ms = spacing
        .get(spacing.len() / 2)
        .copied()
        .unwrap_or(f64::INFINITY);
    let seen: HashSet<(&str, &str)> = samples
        .iter()
        .map(|s| (s.1.as_str(), s.2.as_str()))
        .collect();
    if median_ms <= 50.0 {
        let f = flash_hz(&samples, priority, bright).unwrap_or_else(|| {
            panic!(
                "the {priority} banner flashes: {} samples, {seen:?}",
                samples.len()
            )
        });
        println!("{priority} priority banner: {f:.2} Hz");
        assert!(hz.contains(&f), "{priority} flashes at {f:.2} Hz");
        return;
    }
    let v = browser
        .eval("getComputedStyle(document.getElementById('banner')).animationDuration")
        .unwrap();
    let duration = v
        .as_str()
        .unwrap_or("")
        .trim_end_matches('s')
        .parse::<f64>();
    let f = 1.0 / duration.unwrap_or_else(|_| panic!("animation-duration {v}"));
    let ours: Vec<&str> = samples
        .iter()
        .filter(|s| s.2.ends_with(&format!(":{priority}")))
        .map(|s| s.1.as_str())
        .collect();
    println!(
        "{priority} priority banner: {f:.2} Hz from its style (the page's sampler ran every \
         {median_ms:.0} ms: the machine is busy)"
    );
    assert!(hz.contains(&f), "{priority} flashes at {f:.2} Hz");
    assert!(
        ours.contains(&bright) && ours.iter().any(|c| *c != bright),
        "the {priority} banner never changed colour: {seen:?}"
    );
}

fn wav_names(run: &Run) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(run.dir.join("sounds"))
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// The page as IEC 60601-1-8 wants the alarm seen, and its audio pause, with the real pipeline:
/// the banner steady while SAFE, flashing yellow at 0.4-0.8 Hz for the WARNING (medium) and red
/// at 1.4-2.8 Hz for contact and the FAULT (high), measured from the page's computed style; pause
/// requests from another origin, without the token or with a wrong one refused and logged; the
/// page's own button pauses the sound (the alert's event log says so, with the page as the
/// requester; the page counts down), and contact sounds at once and ends the pause.
#[test]
fn the_banner_flashes_by_priority_and_the_page_pauses_the_audio() {
    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    let scenario = run.dir.join("alarm.toml");
    std::fs::write(&scenario, ALARM_SCENARIO).unwrap();
    let acquire = format!(
        "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"exit\"",
        scenario.display()
    );
    let text = Pipeline::new(&run, &acquire)
        .drain_ms(8000)
        .sound_wav()
        .view(ports.page, ports.foxglove)
        .render();
    std::fs::write(&run.config, text).unwrap();
    run.start_supervisor().unwrap();
    wait_for_page(&run, ports.page);
    let node = iox::create_node("e2e-alarm", &run.iox_config()).unwrap();
    let alert = iox::watch::<Alert>(&node, services::ALERT).unwrap();
    let url = format!("http://{}/", ports.page);
    let mut browser = Browser::open(&url, &run.dir).unwrap();
    let shots = screenshot_dir();
    let events = run.dir.join("alert-events.jsonl");
    let state = |browser: &mut Browser| -> (String, String) {
        // Before the page has loaded there is no body yet: no state.
        let v = browser
            .eval(
                "JSON.stringify(document.body \
                 ? [document.body.dataset.state, document.body.dataset.priority] : ['', ''])",
            )
            .unwrap();
        serde_json::from_str(v.as_str().unwrap_or("[\"\",\"\"]")).unwrap_or_default()
    };
    let wait_state = |browser: &mut Browser, want: &str, within: Duration| {
        let end = Instant::now() + within;
        while state(browser).0 != want {
            assert!(
                Instant::now() < end,
                "the page never showed {want}: {:?}\n{}",
                state(browser),
                run.logs()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };

    // SAFE: steady green.
    wait_state(&mut browser, "SAFE", Duration::from_secs(60));
    let safe = sample_banner(&mut browser, 1.5);
    let colours: HashSet<&str> = safe
        .iter()
        .filter(|s| s.2 == "SAFE:none")
        .map(|s| s.1.as_str())
        .collect();
    assert_eq!(colours.len(), 1, "SAFE is steady: {colours:?}");
    assert!(colours.contains("rgb(31, 122, 58)"), "{colours:?}");

    // Requests not from the page itself: refused (403) and logged.
    let token = page_token(ports.page);
    let own = format!("http://{}", ports.page);
    assert_eq!(
        post_pause(ports.page, Some("http://evil.example"), Some(&token)),
        403
    );
    assert_eq!(post_pause(ports.page, Some(&own), None), 403);
    assert_eq!(post_pause(ports.page, Some(&own), Some("0123abcd")), 403);
    assert_eq!(post_pause(ports.page, None, Some(&token)), 403);
    assert!(
        clearance_e2e::wait_until(Duration::from_secs(10), || {
            let logs = run.logs();
            [
                "Origin is another site",
                "no token",
                "wrong token",
                "no Origin",
            ]
            .iter()
            .all(|why| logs.contains("audio pause refused") && logs.contains(why))
        }),
        "the refusals are logged\n{}",
        run.logs()
    );

    // WARNING, medium priority: yellow, 0.4-0.8 Hz; it sounds.
    wait_state(&mut browser, "WARNING", Duration::from_secs(60));
    // At 0.625 Hz three rises take up to 4.8 s (two periods and the phase): sample 6 s.
    assert_flashes(&mut browser, 6.0, "medium", "rgb(242, 182, 0)", 0.4..=0.8);
    assert!(!wav_names(&run).is_empty(), "the WARNING sounds");
    assert!(
        read_log_events(&events)
            .unwrap()
            .iter()
            .all(|e| e["event"] == "escalated"),
        "nothing refused reached the alert"
    );

    // The page's own button: the alert pauses the sound (logged, the page as requester) and
    // the page counts the pause down.
    browser
        .eval("document.getElementById('pause').click()")
        .unwrap();
    let paused = Instant::now();
    let end = paused + Duration::from_secs(20);
    let pause_event = loop {
        let ev = read_log_events(&events).unwrap();
        if let Some(e) = ev.iter().find(|e| e["event"] == "audio_paused") {
            break e.clone();
        }
        assert!(
            Instant::now() < end,
            "no pause in the log: {ev:?}\n{}",
            run.logs()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        pause_event["requester"]
            .as_str()
            .unwrap()
            .starts_with("page 127.0.0.1:"),
        "{pause_event}"
    );
    assert_eq!(pause_event["priority"], "medium");
    let sounded_before = wav_names(&run);
    let end = Instant::now() + Duration::from_secs(10);
    let shown = loop {
        let v = browser
            .eval("document.getElementById('paused').hidden ? '' : document.getElementById('paused').textContent")
            .unwrap();
        let text = v.as_str().unwrap_or("").to_owned();
        if text.starts_with("AUDIO PAUSED") {
            break text;
        }
        assert!(
            Instant::now() < end,
            "the page shows no pause\n{}",
            run.logs()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // The 2-minute pause counts down from 2:00 (whole seconds, rounded up).
    assert!(
        shown.starts_with("AUDIO PAUSED 2:00") || shown.starts_with("AUDIO PAUSED 1:"),
        "{shown}"
    );
    browser.screenshot(&shots.join("view-paused.png")).unwrap();
    // The decision is untouched: still WARNING on the page and the Alert topic.
    assert_eq!(state(&mut browser).0, "WARNING");
    std::thread::sleep(Duration::from_secs(2));
    if state(&mut browser).0 == "WARNING" {
        assert_eq!(wav_names(&run), sounded_before, "paused, nothing sounds");
    }

    // Contact: high priority sounds at once, the pause ends; red, 1.4-2.8 Hz.
    let end = Instant::now() + Duration::from_secs(60);
    let high_at = 'high: loop {
        while let Some(a) = alert.subscriber.receive().unwrap() {
            if a.priority() == clearance_messages::alert::priority::HIGH {
                break 'high Instant::now();
            }
        }
        assert!(Instant::now() < end, "no contact\n{}", run.logs());
        std::thread::sleep(Duration::from_millis(2));
    };
    let end = high_at + Duration::from_secs(10);
    while !wav_names(&run)
        .last()
        .is_some_and(|w| w.ends_with("HIGH.wav"))
    {
        assert!(
            Instant::now() < end,
            "contact never sounded: {:?}",
            wav_names(&run)
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    println!(
        "contact on the Alert topic -> its HIGH signal written: {:.0} ms (2 ms polling)",
        high_at.elapsed().as_secs_f64() * 1e3
    );
    // The page follows the topic (later on a busy machine): sample once it shows high.
    let end = Instant::now() + Duration::from_secs(30);
    while state(&mut browser).1 != "high" {
        assert!(Instant::now() < end, "the page never showed high priority");
        std::thread::sleep(Duration::from_millis(20));
    }
    browser.screenshot(&shots.join("view-high.png")).unwrap();
    assert_flashes(&mut browser, 3.0, "high", "rgb(196, 22, 42)", 1.4..=2.8);

    drop(alert);
    drop(node);
    drop(browser);
    finish(&mut run);
    let ev = read_log_events(&events).unwrap();
    let ended: Vec<&Value> = ev
        .iter()
        .filter(|e| e["event"] == "audio_pause_ended")
        .collect();
    assert_eq!(ended.len(), 1, "{ev:?}");
    assert_eq!(ended[0]["why"], "contact", "{ev:?}");
    // Pausing changed no state: SAFE -> WARNING, then the FAULT of the end.
    let log = read_event_log(&events).unwrap();
    let states: Vec<&str> = log.iter().map(|t| t.to.as_str()).collect();
    assert!(
        states.starts_with(&["SAFE", "WARNING", "FAULT"]),
        "{states:?}"
    );
}

#[test]
fn the_page_is_served_on_an_inherited_socket_from_a_private_network_namespace() {
    // `scripts/demo --ros2`'s way: the pipeline in a network namespace of its own (loopback
    // only), the page's listening socket made here, in this namespace, and handed to the view
    // (CLEARANCE_VIEW_LISTEN_FD): a socket stays in the namespace it was made in, so the page
    // answers on this loopback. Had the view bound [view] bind itself, it would be inside, and
    // nobody would answer the socket here (wait_for_page would time out).
    use std::os::fd::AsRawFd;
    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    std::fs::write(&run.config, pipeline(&run, &ports, true, 1000)).unwrap();
    let listener = TcpListener::bind(ports.page).unwrap();
    let fd = listener.as_raw_fd();
    // Inherited by the children (Rust makes its descriptors close-on-exec).
    // SAFETY: plain fcntl on a descriptor we own.
    assert_eq!(unsafe { libc::fcntl(fd, libc::F_SETFD, 0) }, 0);
    let sup = run.supervisor_command().unwrap();
    let mut cmd = clearance_ros2::netns::command(std::path::Path::new(sup.get_program()));
    cmd.args(sup.get_args());
    for (k, v) in sup.get_envs() {
        if let Some(v) = v {
            cmd.env(k, v);
        }
    }
    cmd.env("CLEARANCE_VIEW_LISTEN_FD", fd.to_string())
        .stdout(std::fs::File::create(run.dir.join("stdout.txt")).unwrap())
        .stderr(std::fs::File::create(run.dir.join("stderr.txt")).unwrap());
    run.set_supervisor(
        cmd.spawn()
            .expect("unshare (util-linux; the tests run as root)"),
    );
    drop(listener); // the pipeline holds it now
    let frame = wait_for_page(&run, ports.page);
    assert!(frame.is_object(), "{frame}");
    let (code, page) = http_get(ports.page, "/").unwrap();
    assert_eq!(code, 200, "{page}");
    finish(&mut run);
    let logs = run.logs();
    assert!(
        logs.contains("the operator page on the inherited socket"),
        "{logs}"
    );
}

/// Per arm colour of the page (ARM_COLOURS), the scene's pixels drawn in it (a link's body is
/// drawn at 0.8 of its colour), and the links drawn per arm.
const SCENE_ARMS: &str = "(() => { const c = document.getElementById('scene'); \
     if (!c || typeof ARM_COLOURS === 'undefined') return null; \
     const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
     const want = ARM_COLOURS.map((h) => { const n = parseInt(h.slice(1), 16); \
       return [(n >> 16) & 255, (n >> 8) & 255, n & 255].map((v) => Math.round(Math.min(255, v * 0.8))); }); \
     const count = want.map(() => 0); \
     for (let i = 0; i < d.length; i += 4) want.forEach((w, k) => { \
       if (Math.abs(d[i] - w[0]) < 10 && Math.abs(d[i + 1] - w[1]) < 10 && Math.abs(d[i + 2] - w[2]) < 10) count[k]++; }); \
     const cells = [...document.querySelectorAll('#pairs td[data-pair]')].map((td) => ({ \
       pair: td.dataset.pair, value: td.dataset.value, cls: td.className, text: td.textContent })); \
     return JSON.stringify({ pixels: count, links: c.dataset.links || '', \
       matrix_hidden: document.getElementById('pairs-box').hidden, cells, \
       hint: document.getElementById('hint').textContent, \
       pair: document.getElementById('pair').textContent }); })()";

fn scene_arms(browser: &mut Browser) -> Option<Value> {
    let v = browser.eval(SCENE_ARMS).unwrap();
    v.as_str().map(|s| serde_json::from_str(s).unwrap())
}

/// Three arms (issue 24): the mock arms3_approach (arms 2 and 3 close in, the camera arm 1
/// stays clear) under the supervisor with the view. The page draws every arm in its own colour
/// (pixels of each arm's colour on the scene canvas), shows the pair matrix with the three
/// pairs (each a distance the page was sent, the closest pair starred, a pair below the
/// threshold marked), and the WARNING says which pair, in words.
#[test]
fn three_arms_are_all_drawn_and_the_pair_matrix_names_the_closest_pair() {
    let ports = Ports::new();
    let mut run = Run::new("").unwrap();
    let scenario = config_dir().join("scenarios/arms3_approach.toml");
    let acquire = format!(
        "backend = \"mock\"\nscenario = \"{}\"\nat_end = \"repeat\"",
        scenario.display()
    );
    let arms = "[[arms]]\nname = \"camera\"\n\n[[arms]]\nname = \"left\"\nbase = \"scenario\"\n\n\
                [[arms]]\nname = \"right\"\nbase = \"scenario\"\n";
    let text = Pipeline::new(&run, &acquire)
        .tables(arms)
        .view(ports.page, ports.foxglove)
        .render();
    std::fs::write(&run.config, text).unwrap();
    run.start_supervisor().unwrap();
    wait_for_page(&run, ports.page);
    let url = format!("http://{}/", ports.page);
    let mut browser = Browser::open(&url, &run.dir).unwrap();
    let shots = screenshot_dir();

    let mut clear: Option<Value> = None;
    let mut warning: Option<(Value, Value)> = None;
    let end = Instant::now() + Duration::from_secs(120);
    while clear.is_none() || warning.is_none() {
        assert!(
            Instant::now() < end,
            "clear {clear:?} warning {warning:?}\n{}",
            run.logs()
        );
        std::thread::sleep(Duration::from_millis(20));
        let (Some(page), Some(scene)) = (page_state(&mut browser), scene_arms(&mut browser)) else {
            continue;
        };
        if scene["links"].as_str().unwrap_or("").is_empty() {
            continue;
        }
        match page["state"].as_str().unwrap() {
            "SAFE" if clear.is_none() => {
                browser
                    .screenshot(&shots.join("view-3arms-safe.png"))
                    .unwrap();
                clear = Some(scene);
            }
            "WARNING" if warning.is_none() => {
                // The banner and the matrix come from frames a moment apart: take both again
                // until the matrix has caught up with the WARNING (the pair below threshold).
                let below = scene["cells"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|c| c["cls"].as_str().unwrap().contains("below"));
                if below {
                    browser
                        .screenshot(&shots.join("view-3arms-warning.png"))
                        .unwrap();
                    warning = Some((page, scene));
                }
            }
            _ => {}
        }
    }
    let clear = clear.unwrap();
    let (page, scene) = warning.unwrap();
    println!("three arms, clear: {clear}\nthree arms, WARNING: {page}\n{scene}");
    for s in [&clear, &scene] {
        // Every arm drawn: its links, and its colour on the canvas (arm 4's colour unused).
        let links: Vec<usize> = s["links"]
            .as_str()
            .unwrap()
            .split(',')
            .map(|n| n.parse().unwrap())
            .collect();
        assert_eq!(links.len(), 3, "{s}");
        assert!(links.iter().all(|n| *n >= 7), "{s}");
        let px: Vec<u64> = s["pixels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert!(
            px[..3].iter().all(|n| *n > 200),
            "every arm's colour drawn: {px:?}"
        );
        assert!(
            px[3] < px[..3].iter().min().unwrap() / 10,
            "no fourth arm: {px:?}"
        );
        assert_eq!(s["matrix_hidden"], false, "{s}");
        assert!(s["hint"].as_str().unwrap().contains("arm 3 teal"), "{s}");
        // The matrix: the three pairs, each once.
        let cells = s["cells"].as_array().unwrap();
        let mut pairs: Vec<&str> = cells.iter().map(|c| c["pair"].as_str().unwrap()).collect();
        pairs.sort();
        pairs.dedup();
        assert_eq!(pairs, ["1-2", "1-3", "2-3"], "{s}");
        assert_eq!(cells.len(), 3, "{s}");
        for c in cells {
            let v: f64 = c["value"].as_str().unwrap().parse().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v > -0.2 && v < 3.0, "{c}");
        }
        // Exactly one pair starred closest.
        let closest: Vec<&str> = cells
            .iter()
            .filter(|c| c["cls"].as_str().unwrap().contains("closest"))
            .map(|c| c["pair"].as_str().unwrap())
            .collect();
        assert_eq!(closest.len(), 1, "{s}");
    }
    // The camera arm stays clear: in the WARNING the closest and only pair below the threshold
    // is arms 2 and 3, and the banner names it.
    let cells = scene["cells"].as_array().unwrap();
    let marked = |what: &str| -> Vec<&str> {
        let mut v: Vec<&str> = cells
            .iter()
            .filter(|c| c["cls"].as_str().unwrap().contains(what))
            .map(|c| c["pair"].as_str().unwrap())
            .collect();
        v.dedup();
        v
    };
    assert_eq!(marked("closest"), ["2-3"], "{scene}");
    assert_eq!(marked("below"), ["2-3"], "{scene}");
    let reason = page["reason"].as_str().unwrap();
    assert!(reason.starts_with("arm 2 and arm 3, links "), "{page}");
    assert!(
        scene["pair"].as_str().unwrap().starts_with("arm 2 link "),
        "{scene}"
    );
    // Clear: nothing below the threshold.
    assert!(
        !clear["cells"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["cls"].as_str().unwrap().contains("below")),
        "{clear}"
    );
    drop(browser);
    run.signal_supervisor(libc::SIGINT);
    let code = run.wait_supervisor(Duration::from_secs(60)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    println!("screenshots in {}", shots.display());
}
