//! iceoryx2 0.10 can lose a listener's wake-up for good, and `Input::drain` re-arms it.
//!
//! An event's listener has a notification state in shared memory beside its Unix datagram
//! socket: a notifier sends a datagram only when the state was not NOTIFIED yet, and the listener
//! resets the state to IDLE *before* it empties its socket. A notification sent in between leaves
//! the state NOTIFIED with its datagram already taken: from then on every notify() returns Ok
//! without sending, the socket never becomes readable, and a WaitSet never wakes for that
//! listener again, until somebody calls try_wait on it. Seen once in a 10-minute 1 kHz run on the
//! 2-vCPU VM (the alert stage blind for 285 s while distance published every sample): so every
//! stage drains its main input also on its deadline and tick wake-ups (docs/pipeline.md).
//!
//! The race is reproduced here by taking the datagram out of the listener's socket by hand.

mod common;
use clearance_messages::{
    monotonic_ns, services, ArmState, Clearance, SourceKind, Stage as StageId,
};
use clearance_runtime::{
    create_node, run_sink, run_stage, Input, Inputs, Output, Shutdown, SinkInput, Stage,
    StageSettings,
};
use common::isolated_config;
use iceoryx2::prelude::*;
use std::sync::mpsc::channel;
use std::sync::Mutex;
use std::time::Duration;

/// The tests take datagrams out of this process's sockets: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Takes one datagram out of the listener's socket without touching its state: what the
/// listener's own emptying does when a notification races it.
fn steal_the_datagram(input: &Input<ipc::Service, ArmState>) -> bool {
    // SAFETY: the descriptor stays the listener's; it is only read from.
    steal_from(unsafe { input.listener().file_descriptor().native_handle() })
}

fn steal_from(fd: i32) -> bool {
    let mut buf = [0u8; 16];
    // SAFETY: recv writes at most buf.len() bytes into buf.
    let n = unsafe { libc::recv(fd, buf.as_mut_ptr().cast(), buf.len(), libc::MSG_DONTWAIT) };
    n > 0
}

/// Whether the WaitSet wakes for the listener within `timeout`.
fn wakes(
    ws: &WaitSet<ipc::Service>,
    guard: &WaitSetGuard<ipc::Service>,
    timeout: Duration,
) -> bool {
    let mut woke = false;
    ws.wait_and_process_once_with_timeout(
        |id| {
            woke |= id.has_event_from(guard);
            CallbackProgression::Continue
        },
        timeout,
    )
    .unwrap();
    woke
}

#[test]
fn a_lost_wake_up_is_permanent_until_the_input_is_drained() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = isolated_config("lw");
    let node = create_node::<ipc::Service>("lost_wakeup", &cfg).unwrap();
    let input = Input::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let output = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let guard = ws.attach_notification(input.listener()).unwrap();
    let sample = |seq| ArmState::empty(seq, SourceKind::Mock);
    let wait = Duration::from_millis(100);

    // The normal case: a sample wakes the WaitSet, a drain takes it.
    output.publish(sample(1)).unwrap();
    assert!(wakes(&ws, &guard, wait));
    assert_eq!(input.drain(|_| {}).unwrap(), 1);

    // The race: the state says NOTIFIED, the datagram is gone.
    output.publish(sample(2)).unwrap();
    assert!(
        steal_the_datagram(&input),
        "the notification sent a datagram"
    );
    assert!(!wakes(&ws, &guard, wait));
    // Every later sample is published and notified (Ok), and still nothing wakes the WaitSet:
    // a stage that reads its input only when woken is blind from here on.
    for seq in 3..=5 {
        output.publish(sample(seq)).unwrap();
    }
    assert!(
        !wakes(&ws, &guard, wait),
        "iceoryx2 no longer loses the wake-up: update the docs"
    );

    // A drain on any other wake-up (a deadline, a tick) takes every waiting sample and re-arms
    // the listener: the next sample wakes the WaitSet again.
    let mut seqs = Vec::new();
    assert_eq!(input.drain(|s| seqs.push(s.seq)).unwrap(), 4);
    assert_eq!(seqs, [2, 3, 4, 5]);
    output.publish(sample(6)).unwrap();
    assert!(wakes(&ws, &guard, wait));
    assert_eq!(input.drain(|_| {}).unwrap(), 1);
}

/// A stage that passes each sample on (as an invalid Clearance of the same seq).
struct PassOn;

impl Stage for PassOn {
    type In = ArmState;
    type Out = Clearance;
    const STAGE: StageId = StageId::Distance;
    const INPUT: &'static str = services::ARM_STATE;
    const OUTPUT: &'static str = services::CLEARANCE;

    fn process(&mut self, s: &ArmState) -> Clearance {
        Clearance::invalid(s.seq, s.t_acquired_ns, s.stamps, s.reason)
    }
}

/// Every socket of this process gives up one waiting datagram; how many did.
fn steal_from_every_socket() -> usize {
    let mut stolen = 0;
    for entry in std::fs::read_dir("/proc/self/fd").unwrap().flatten() {
        let Ok(fd) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let is_socket = std::fs::read_link(entry.path())
            .map(|l| l.to_string_lossy().starts_with("socket:"))
            .unwrap_or(false);
        if is_socket && steal_from(fd) {
            stolen += 1;
        }
    }
    stolen
}

#[test]
fn a_stage_whose_wake_up_was_lost_takes_its_input_within_the_rearm_check() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = isolated_config("lw");
    let shutdown = Shutdown::new();
    // An input deadline far beyond the wait below: only the re-arm check can take the sample.
    let settings = StageSettings {
        input_deadline_ms: 10_000,
        tick_ms: 10_000,
        health_stage: String::new(),
    };
    let node = create_node::<ipc::Service>("rearm_driver", &cfg).unwrap();
    let out = Input::<ipc::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let arm = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    // A second publisher on the same service that sends without notifying: its sample waits in
    // the stage's queue with nothing to wake the stage, the state a lost wake-up leaves (the
    // stage's own drain re-arms its listener each time, so the race inside iceoryx2's try_wait
    // cannot be staged from outside; its outcome can).
    let silent =
        clearance_runtime::ipc::pubsub::<ipc::Service, ArmState>(&node, services::ARM_STATE)
            .unwrap()
            .publisher_builder()
            .create()
            .unwrap();
    let (cfg2, sd2) = (cfg.clone(), shutdown.clone());
    let worker = std::thread::spawn(move || {
        let node = create_node::<ipc::Service>("rearm_stage", &cfg2).unwrap();
        run_stage(&node, &mut PassOn, &settings, &sd2)
    });
    assert!(arm.wait_for_subscribers(1, Duration::from_secs(10)));
    let sample = |seq| {
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.t_acquired_ns = monotonic_ns();
        s
    };
    let wait = Duration::from_secs(5);

    // The normal case: a notified sample wakes the stage.
    arm.publish(sample(1)).unwrap();
    assert_eq!(out.recv_timeout(wait).unwrap().map(|c| c.seq), Some(1));
    // Let the stage settle in its wait, woken by nothing.
    std::thread::sleep(Duration::from_millis(50));
    // 2 without its wake-up: the re-arm check drains the silent input within 2 ms, long before
    // the 10 s input deadline, which was all that drained it before the check.
    silent.send_copy(sample(2)).unwrap();
    let t0 = std::time::Instant::now();
    let got = out
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .map(|c| c.seq);
    let took = t0.elapsed();
    assert_eq!(got, Some(2), "the stage did not take 2 within 5 s");
    assert!(
        took < Duration::from_secs(2),
        "2 came after {took:?}: only the input deadline took it"
    );
    // The listener still works: 3, notified, wakes the stage.
    arm.publish(sample(3)).unwrap();
    assert_eq!(out.recv_timeout(wait).unwrap().map(|c| c.seq), Some(3));
    shutdown.request();
    let summary = worker.join().unwrap().unwrap();
    assert_eq!(
        (
            summary.received,
            summary.taken_on_rearm,
            summary.deadline_misses
        ),
        (3, 1, 0),
        "{summary:?}"
    );
}

#[test]
fn a_sink_whose_wake_up_was_lost_takes_its_input_within_the_rearm_check() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = isolated_config("lw");
    let shutdown = Shutdown::new();
    let node = create_node::<ipc::Service>("rearm_driver", &cfg).unwrap();
    let arm = Output::<ipc::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let (held_tx, held) = channel();
    let (go, go_rx) = channel::<()>();
    let (got_tx, got) = channel();
    let (cfg2, sd2) = (cfg.clone(), shutdown.clone());
    let worker = std::thread::spawn(move || {
        let node = create_node::<ipc::Service>("rearm_sink", &cfg2).unwrap();
        // A deadline far beyond the wait below, and a tick as long: only the re-arm check can
        // take the sample.
        let input =
            SinkInput::<ipc::Service, ArmState>::with_deadline(&node, Duration::from_secs(10))
                .unwrap();
        let inputs = Inputs::new().with(&input);
        run_sink("rearm", inputs, Duration::from_secs(10), &sd2, |_| {
            let mut hold = false;
            if input.due() {
                input.drain(|s| {
                    hold |= s.seq == 1;
                    got_tx.send(s.seq).unwrap();
                })?;
            }
            // Held after the drain of 1: its listener is re-armed (IDLE), and the sink waits
            // on nothing while held.
            if hold {
                held_tx.send(()).unwrap();
                go_rx.recv().unwrap();
            }
            Ok::<(), clearance_runtime::RuntimeError>(())
        })
        .map(|_| input.stats())
    });
    assert!(arm.wait_for_subscribers(1, Duration::from_secs(10)));
    let sample = |seq| {
        let mut s = ArmState::empty(seq, SourceKind::Mock);
        s.t_acquired_ns = monotonic_ns();
        s
    };
    let wait = Duration::from_secs(5);

    arm.publish(sample(1)).unwrap();
    assert_eq!(got.recv_timeout(wait).unwrap(), 1);
    held.recv_timeout(wait).unwrap();
    // 2 sends a datagram (the state was IDLE), taken from the sink's socket before it sees it:
    // the race's outcome. The state says NOTIFIED, the socket is empty, 2 waits unseen.
    arm.publish(sample(2)).unwrap();
    assert_eq!(
        steal_from_every_socket(),
        1,
        "the sink's listener had the datagram"
    );
    let t0 = std::time::Instant::now();
    go.send(()).unwrap();
    // Nothing wakes the sink for 2; the re-arm check drains the silent input within 2 ms, long
    // before the 10 s deadline and tick, which were all that drained it without the check.
    assert_eq!(
        got.recv_timeout(wait).unwrap(),
        2,
        "the sink did not take 2"
    );
    let took = t0.elapsed();
    assert!(
        took < Duration::from_secs(2),
        "2 came after {took:?}: only the deadline took it"
    );
    // The listener is re-armed: 3 wakes the sink.
    arm.publish(sample(3)).unwrap();
    assert_eq!(got.recv_timeout(wait).unwrap(), 3);
    shutdown.request();
    let stats = worker.join().unwrap().unwrap();
    assert_eq!(
        (stats.received, stats.taken_on_rearm, stats.deadline_misses),
        (3, 1, 0),
        "{stats:?}"
    );
}
