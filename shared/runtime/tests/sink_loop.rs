//! The sink loop in one process over local::Service: inputs woken with and without a deadline
//! and polled ones, seq counts, deadlines, the tick, shutdown (by request and by signal).

mod common;
use clearance_messages::{monotonic_ns, services, ArmState, Clearance, Health, SourceKind, Stamps};
use clearance_runtime::{
    create_node, run_sink, InputStats, Inputs, Output, RuntimeError, Shutdown, SinkInput,
    SinkSummary,
};
use common::isolated_config;
use iceoryx2::prelude::*;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::time::Duration;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Got {
    Clearance(u64),
    Missed,
    Health(u64),
    Polled(u64),
}

type Outcome = (SinkSummary, InputStats, InputStats);

/// A sink of Clearance (deadline `deadline`), Health (woken, no deadline) and ArmState (polled
/// on the tick), reporting what it takes on `tx`; stats of Clearance and ArmState at the end.
fn spawn_sink(
    cfg: &iceoryx2::config::Config,
    deadline: Duration,
    shutdown: &Shutdown,
    tx: Sender<Got>,
) -> std::thread::JoinHandle<Result<Outcome, RuntimeError>> {
    let (cfg, shutdown) = (cfg.clone(), shutdown.clone());
    std::thread::spawn(move || {
        let node = create_node::<local::Service>("test_sink", &cfg)?;
        let clearance = SinkInput::<local::Service, Clearance>::with_deadline(&node, deadline)?;
        let health = SinkInput::<local::Service, Health>::woken(&node)?;
        let arm = SinkInput::<local::Service, ArmState>::polled(&node)?;
        let inputs = Inputs::new().with(&clearance).with(&health).with(&arm);
        let send = |g| tx.send(g).unwrap();
        let summary = run_sink(
            "test",
            inputs,
            Duration::from_millis(5),
            &shutdown,
            |wake| {
                if clearance.due() {
                    clearance.drain(|c| send(Got::Clearance(c.seq)))?;
                }
                if clearance.missed() {
                    send(Got::Missed);
                }
                if health.due() {
                    health.drain(|h| send(Got::Health(h.seq)))?;
                }
                if wake.tick {
                    arm.receive_pending(|a| send(Got::Polled(a.seq)))?;
                }
                Ok::<(), RuntimeError>(())
            },
        )?;
        Ok((summary, clearance.stats(), arm.stats()))
    })
}

fn clearance(seq: u64) -> Clearance {
    Clearance::invalid(seq, monotonic_ns(), Stamps::default(), 0)
}

/// The next report other than a missed deadline, within 5 s.
fn next_taken(rx: &Receiver<Got>) -> Got {
    loop {
        match rx.recv_timeout(Duration::from_secs(5)).expect("a report") {
            Got::Missed => continue,
            g => return g,
        }
    }
}

fn wait_for_missed(rx: &Receiver<Got>) {
    loop {
        if rx
            .recv_timeout(Duration::from_secs(5))
            .expect("a missed deadline")
            == Got::Missed
        {
            return;
        }
    }
}

#[test]
fn a_sink_takes_every_input_counts_gaps_sees_its_deadline_and_stops() {
    let cfg = isolated_config("sk");
    let shutdown = Shutdown::new();
    let (tx, rx) = channel();
    // Longer than the re-arm check: the loop reads the clock on its silent checks.
    let worker = spawn_sink(&cfg, Duration::from_millis(30), &shutdown, tx);
    let node = create_node::<local::Service>("test_driver", &cfg).unwrap();
    let c_out = Output::<local::Service, Clearance>::open(&node, services::CLEARANCE).unwrap();
    let h_out = Output::<local::Service, Health>::open(&node, services::HEALTH).unwrap();
    let a_out = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let wait = Duration::from_secs(5);
    assert!(c_out.wait_for_subscribers(1, wait));
    assert!(h_out.wait_for_subscribers(1, wait));
    assert!(a_out.wait_for_subscribers(1, wait));

    // Woken: each sample as it comes, a gap (4 and 5 never sent) counted.
    for seq in [1, 2, 3, 6] {
        c_out.publish(clearance(seq)).unwrap();
        assert_eq!(next_taken(&rx), Got::Clearance(seq));
    }
    // Woken without a deadline.
    let mut h = Health::EMPTY;
    h.seq = 1;
    h_out.publish(h).unwrap();
    assert_eq!(next_taken(&rx), Got::Health(1));
    // Polled: read on the tick, never waking the sink.
    a_out.publish(ArmState::empty(1, SourceKind::Mock)).unwrap();
    a_out.publish(ArmState::empty(2, SourceKind::Mock)).unwrap();
    assert_eq!(next_taken(&rx), Got::Polled(1));
    assert_eq!(next_taken(&rx), Got::Polled(2));
    // Clearance silent: its deadline is missed (30 ms; seen within 5 s).
    wait_for_missed(&rx);
    // And a sample after the silence is taken as before.
    c_out.publish(clearance(7)).unwrap();
    assert_eq!(next_taken(&rx), Got::Clearance(7));

    shutdown.request();
    let (summary, c, a) = worker.join().unwrap().unwrap();
    assert_eq!((c.received, c.seq_gaps, c.lost, c.last_seq), (5, 1, 2, 7));
    assert!(c.deadline_misses >= 1, "{c:?}");
    assert_eq!((a.received, a.lost), (2, 0));
    assert!(
        summary.ticks > 0 && summary.wakeups >= summary.ticks,
        "{summary:?}"
    );
}

#[test]
fn a_deadline_within_the_rearm_check_is_missed_on_every_silent_check() {
    let cfg = isolated_config("sk");
    let shutdown = Shutdown::new();
    let (tx, rx) = channel();
    let worker = spawn_sink(&cfg, Duration::from_millis(1), &shutdown, tx);
    for _ in 0..3 {
        wait_for_missed(&rx);
    }
    shutdown.request();
    let (_, c, _) = worker.join().unwrap().unwrap();
    assert!(c.deadline_misses >= 3, "{c:?}");
    assert_eq!(c.received, 0);
}

#[test]
fn a_sink_stops_on_sigterm() {
    let cfg = isolated_config("sk");
    // The only test of this binary that installs the handler.
    let shutdown = Shutdown::on_signals().unwrap();
    let (tx, rx) = channel();
    let worker = spawn_sink(&cfg, Duration::from_millis(30), &shutdown, tx);
    // Running: its deadline is missed.
    wait_for_missed(&rx);
    // SAFETY: a signal to this process, whose handler (ctrlc) only sets the flag.
    assert_eq!(unsafe { libc::kill(libc::getpid(), libc::SIGTERM) }, 0);
    let (summary, _, _) = worker.join().unwrap().unwrap();
    assert!(shutdown.requested());
    assert!(summary.ticks > 0, "{summary:?}");
}
