//! The source loop in one process over local::Service: due times, stamps, the end, shutdown.

mod common;
use clearance_messages::{monotonic_ns, services, ArmState, SourceKind, Stamps};
use clearance_runtime::{
    create_node, run_source, Input, Output, RuntimeError, Shutdown, Source, SourceSummary,
};
use common::isolated_config;
use iceoryx2::prelude::*;
use std::time::Duration;

/// `n` samples (None: endless) every `period_ns`, each recorded once published.
struct Paced {
    n: Option<u64>,
    seq: u64,
    start_ns: u64,
    period_ns: u64,
    published: Vec<u64>,
}

impl Paced {
    fn new(n: Option<u64>, period_ns: u64) -> Self {
        Paced {
            n,
            seq: 0,
            start_ns: monotonic_ns(),
            period_ns,
            published: Vec::new(),
        }
    }
}

impl Source for Paced {
    type Out = ArmState;
    type Error = RuntimeError;

    fn next_due(&mut self, _now_ns: u64) -> Option<u64> {
        if self.n.is_some_and(|n| self.seq >= n) {
            return None;
        }
        Some(self.start_ns + self.seq * self.period_ns)
    }

    fn sample(&mut self, now_ns: u64) -> Result<ArmState, RuntimeError> {
        self.seq += 1;
        let mut s = ArmState::empty(self.seq, SourceKind::Mock);
        s.t_acquired_ns = now_ns;
        // Whatever a recording carried: the runtime leaves only the source's own stamp.
        s.stamps.alert_ns = 1;
        Ok(s)
    }

    fn published(&mut self, s: &ArmState) -> Result<(), RuntimeError> {
        self.published.push(s.seq);
        Ok(())
    }
}

#[test]
fn a_paced_source_publishes_each_sample_when_due_with_its_stamp_and_ends() {
    let cfg = isolated_config("so");
    let node = create_node::<local::Service>("test_source", &cfg).unwrap();
    let input = Input::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let out = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
    let mut source = Paced::new(Some(5), 2_000_000);
    let t0 = monotonic_ns();
    let summary = run_source(&out, &mut source, &Shutdown::new()).unwrap();
    let took = monotonic_ns() - t0;
    assert_eq!(
        summary,
        SourceSummary {
            published: 5,
            stopped: false
        }
    );
    assert_eq!(source.published, [1, 2, 3, 4, 5]);
    // The last sample was due 4 periods after the first (never early).
    assert!(took >= 8_000_000, "{took} ns");
    let mut last_t = 0;
    for seq in 1..=5 {
        let s = input.recv_timeout(Duration::from_secs(1)).unwrap().unwrap();
        assert_eq!(s.seq, seq);
        assert!(s.stamps.acquire_ns >= s.t_acquired_ns && s.t_acquired_ns > last_t);
        assert_eq!(
            s.stamps,
            Stamps {
                acquire_ns: s.stamps.acquire_ns,
                ..Stamps::default()
            }
        );
        last_t = s.t_acquired_ns;
    }
}

#[test]
fn an_endless_source_stops_on_shutdown() {
    let cfg = isolated_config("so");
    let shutdown = Shutdown::new();
    let sd = shutdown.clone();
    let worker = std::thread::spawn(move || {
        let node = create_node::<local::Service>("test_source", &cfg).unwrap();
        let out = Output::<local::Service, ArmState>::open(&node, services::ARM_STATE).unwrap();
        let mut source = Paced::new(None, 1_000_000);
        run_source(&out, &mut source, &sd).map(|s| (s, source.published.len() as u64))
    });
    std::thread::sleep(Duration::from_millis(50));
    shutdown.request();
    let (summary, recorded) = worker.join().unwrap().unwrap();
    assert!(summary.stopped);
    assert!(summary.published > 0);
    assert_eq!(summary.published, recorded);
}
