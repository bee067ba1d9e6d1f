//! The acquire stage's `kortex` backend: both arms' Kortex feedback ([`super::client`], one polling
//! thread per arm) and robot 2's base pose from the NDI tracker (Combined API thread, or a fixed
//! measured pose), combined into ArmState at the configured rate.
//!
//! Its section of the pipeline TOML (see config/cart.toml for a full example):
//! ```toml
//! [kortex]
//! rate_hz = 1000            # ArmState rate
//! # arm_max_age_ms            # not set: an arm reading older than the staleness limit,
//!                           # [alert] staleness_limit_ms, is not served ("The age of a sample")
//! [[kortex.arm]]            # robot 1, then robot 2 (crate::kortex::ArmConfig)
//! host = "192.168.1.10"
//! [[kortex.arm]]
//! host = "192.168.1.11"
//! [kortex.tracker]
//! mode = "capi"             # "capi" (NDI Combined API over TCP) or "fixed"
//! host = "192.168.1.20"
//! port = 8765
//! poll_hz = 60
//! timeout_ms = 100
//! max_age_ms = 50           # base pose staleness limit
//! calibration = [ { translation_m = [0, 0, 0.1], quaternion_wxyz = [1, 0, 0, 0] },
//!                 { translation_m = [0, 0, 0.1], quaternion_wxyz = [1, 0, 0, 0] } ]
//! # mode = "fixed": base2 = { xyz = [0.9, 0, 0], rpy = [0, 0, 3.14159] }
//! ```
//! Credentials: `credentials = { username, password }` per arm, else KORTEX_USERNAME /
//! KORTEX_PASSWORD; never logged.
//!
//! Permanent errors (an arm refusing the login, a host name that does not resolve, an arm or
//! tracker that does not speak the protocol) are set in every sample's `source_errors` while
//! they last (the supervisor shows them in Health, the status line in words) and are retried at
//! growing intervals up to `permanent_backoff_max_ms` (5 s). A tracker whose frame number
//! stops advancing gives no fresh pose: the held pose ages from the reply that first carried
//! that frame and goes stale after `max_age_ms`.
//!
//! The age of a sample: its `t_acquired_ns` is the time of its oldest arm reading (the moment
//! the request that reading answers was sent; a reply that arrives late carries data as old as
//! its request), not the moment the sample was composed. The alert judges every decision's age
//! from it against the one staleness limit (docs/alert.md), so a late arm reading is a counted
//! notice while the decision stays within the limit, and a FAULT (`stale_input`) once it is
//! older: never SAFE on data older than the limit, never a FAULT on data within it.
//! How long a reading is served at all is the staleness limit itself, read from its one home,
//! `[alert] staleness_limit_ms`: one older than it leaves its joints NaN (SOURCE_FAULT), and the
//! sample keeps the reading's time, so it is stale as well. A lower limit would turn a late
//! reading into a FAULT before the system is blind (the false alarm issue 14 forbids), a higher
//! one changes no decision but serves older joints to the observers; so `arm_max_age_ms`, which
//! once had to be set to the limit by hand, is derived: written with another value, it is an
//! error ([`KortexSection::with_staleness_limit`]).

use crate::kortex::{ArmClient, ArmConfig, ArmReading, ArmStats, KortexError, PermanentError};
use crate::ndi::tracked_base::TrackedBase;
/// The `[kortex.tracker]` table's schema (shared with `[ros2_source.tracker]`).
pub use crate::ndi::tracked_base::{TrackerConfig, TrackerMode, TrackerSetupError};
use clearance_messages::arm_state::source_error::{self, Device, Kind};
use clearance_messages::{reason, ArmState, RigidTransform, SourceKind};
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use thiserror::Error;

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct KortexSection {
    pub rate_hz: f64,
    /// The staleness limit ([`KortexSection::with_staleness_limit`]); None in a file that does
    /// not write it (the stage sets it from `[alert]`).
    pub arm_max_age_ms: Option<f64>,
    #[serde(rename = "arm")]
    pub arms: Vec<ArmConfig>,
    pub tracker: TrackerConfig,
}

impl Default for KortexSection {
    fn default() -> Self {
        KortexSection {
            rate_hz: 1000.0,
            arm_max_age_ms: None,
            arms: Vec::new(),
            tracker: TrackerConfig::default(),
        }
    }
}

#[derive(Debug, Error)]
pub enum KortexSetupError {
    #[error("[kortex] needs exactly two [[kortex.arm]] tables (robot 1, robot 2), found {0}")]
    ArmCount(usize),
    #[error("[kortex] rate_hz = {0} must be in (0, 1000]")]
    Rate(f64),
    #[error("[kortex.tracker] {0}")]
    Tracker(#[from] TrackerSetupError),
    #[error(
        "[kortex] arm_max_age_ms = {set}: the age limit of an arm reading is the staleness limit, \
         [alert] staleness_limit_ms = {limit}: remove the key (it is derived) or set the limit there"
    )]
    ArmMaxAge { set: f64, limit: u64 },
}

/// The newest reading of one arm, shared by its polling thread.
#[derive(Default)]
struct ArmSlot {
    reading: Option<ArmReading>,
    stats: ArmStats,
    permanent: Option<PermanentError>,
}

/// The running backend: threads poll the arms and the tracker; [`KortexSource::sample`] combines
/// their newest data into one ArmState.
pub struct KortexSource {
    arms: [Arc<Mutex<ArmSlot>>; 2],
    base: TrackedBase,
    arm_max_age_ns: u64,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    pub period: Duration,
}

/// The age limit of an arm reading where no staleness limit was given: the alert's default.
pub const DEFAULT_ARM_MAX_AGE_MS: f64 = 10.0;

impl KortexSection {
    /// The section with `arm_max_age_ms` set to the staleness limit (`[alert]
    /// staleness_limit_ms`, its one home); a file that writes another value is refused.
    pub fn with_staleness_limit(mut self, limit_ms: u64) -> Result<Self, KortexSetupError> {
        match self.arm_max_age_ms {
            Some(set) if set != limit_ms as f64 => Err(KortexSetupError::ArmMaxAge {
                set,
                limit: limit_ms,
            }),
            _ => {
                self.arm_max_age_ms = Some(limit_ms as f64);
                Ok(self)
            }
        }
    }

    /// What [`KortexSource::start`] refuses, checked without connecting to anything (the
    /// supervisor checks it at load, so that a wrong table is a config error, not a restart loop).
    pub fn check(&self) -> Result<(), KortexSetupError> {
        if self.arms.len() != 2 {
            return Err(KortexSetupError::ArmCount(self.arms.len()));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(KortexSetupError::Rate(self.rate_hz));
        }
        self.tracker.check()?;
        Ok(())
    }
}

impl KortexSource {
    pub fn start(cfg: &KortexSection) -> Result<Self, KortexSetupError> {
        cfg.check()?;
        if cfg.arms.len() != 2 {
            return Err(KortexSetupError::ArmCount(cfg.arms.len()));
        }
        if !(cfg.rate_hz > 0.0 && cfg.rate_hz <= 1000.0) {
            return Err(KortexSetupError::Rate(cfg.rate_hz));
        }
        let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let (base, tracker) = TrackedBase::start(&cfg.tracker, stop.clone())?;
        threads.extend(tracker);
        let arms = [(); 2].map(|_| Arc::new(Mutex::new(ArmSlot::default())));
        for (i, a) in cfg.arms.iter().enumerate() {
            let (slot, s, a) = (arms[i].clone(), stop.clone(), a.clone());
            threads.push(std::thread::spawn(move || arm_loop(a, period, slot, s)));
        }
        Ok(KortexSource {
            arms,
            base,
            arm_max_age_ns: (cfg.arm_max_age_ms.unwrap_or(DEFAULT_ARM_MAX_AGE_MS) * 1e6) as u64,
            stop,
            threads,
            period,
        })
    }

    pub fn stats(&self) -> [ArmStats; 2] {
        [0, 1].map(|i| self.arms[i].lock().expect("arm lock").stats)
    }

    /// The sample for `seq` at `now_ns` (CLOCK_MONOTONIC), the receive times of its sources
    /// (arm 1, arm 2, base; 0 = none) and its data's time, the `t_acquired_ns` to publish it
    /// with ([`compose_arms`]). Missing or too old data is never filled in: those fields stay
    /// NaN / invalid and the reason says SOURCE_FAULT.
    pub fn sample(&self, seq: u64, now_ns: u64) -> (ArmState, Sourced) {
        let mut s = ArmState::empty(seq, SourceKind::Kortex);
        let readings = [0, 1].map(|i| self.arms[i].lock().expect("arm lock").reading);
        let arms = compose_arms(&mut s, &readings, now_ns, self.arm_max_age_ns);
        let mut t = [arms.t_receive_ns[0], arms.t_receive_ns[1], 0];
        let mut fault = arms.fault;
        let (base, t_base) = self.base.at(now_ns);
        t[2] = t_base;
        let present = match base {
            Ok(p) => {
                s.bases[1] = RigidTransform::from(p);
                true
            }
            Err(_) => {
                fault = true;
                false
            }
        };
        s.t_source_ns = t[0];
        s.source_errors = self.source_errors();
        if fault || s.source_errors != 0 {
            s.reason |= reason::SOURCE_FAULT;
        }
        s.validate(present);
        (
            s,
            Sourced {
                t_sources_ns: t,
                t_data_ns: arms.t_data_ns,
            },
        )
    }

    /// The permanent errors of the arms and the tracker now ([`source_error`] bits).
    pub fn source_errors(&self) -> u32 {
        let mut bits = 0;
        for (i, slot) in self.arms.iter().enumerate() {
            if let Some(p) = slot.lock().expect("arm lock").permanent {
                bits |= source_error::bit(Device::arm(i), kind_of(p));
            }
        }
        bits | (self.base.error_bits() << (8 * Device::Tracker as u32))
    }
}

/// Where a sample's data came from and when.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sourced {
    /// Receive times of arm 1's and arm 2's reading and of the base pose (0 = none), for the
    /// recording's `t_arm1_ns`, `t_arm2_ns`, `t_base_ns`.
    pub t_sources_ns: [u64; 3],
    /// The time of the sample's data: its `t_acquired_ns` ([`compose_arms`]).
    pub t_data_ns: u64,
}

/// The arms' part of a sample, from their newest readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ComposedArms {
    /// An arm without a reading, or with one older than the served age: its joints are NaN.
    pub fault: bool,
    /// Receive times of the readings served (0 = none served).
    pub t_receive_ns: [u64; 2],
    /// The sample's data time: the request time of the older of the two newest readings (served
    /// or not: a reading too old to be served still dates the sample, so the alert sees it
    /// stale), at most `now_ns`; `now_ns` when an arm has never answered (the sample is invalid
    /// anyway).
    pub t_data_ns: u64,
}

/// Fills the joints of `s` from the arms' newest readings at `now_ns`: a reading whose request
/// is at most `max_age_ns` old is served, an older one or none leaves that arm's joints NaN.
/// The sample is dated by its oldest reading, so that the decision's age is its oldest input's
/// age (the alert's staleness limit judges it; docs/hardware.md).
pub fn compose_arms(
    s: &mut ArmState,
    readings: &[Option<ArmReading>; 2],
    now_ns: u64,
    max_age_ns: u64,
) -> ComposedArms {
    let mut out = ComposedArms {
        fault: false,
        t_receive_ns: [0; 2],
        t_data_ns: now_ns,
    };
    let mut oldest = Some(now_ns);
    for (i, reading) in readings.iter().enumerate() {
        match reading {
            Some(r) => {
                oldest = oldest.map(|t| t.min(r.t_request_ns));
                if now_ns.saturating_sub(r.t_request_ns) <= max_age_ns {
                    s.q[7 * i..7 * i + 7].copy_from_slice(&r.q);
                    s.dq[7 * i..7 * i + 7].copy_from_slice(&r.dq);
                    out.t_receive_ns[i] = r.t_receive_ns;
                } else {
                    out.fault = true;
                    // The FAULT names the arm whose reading is too old.
                    s.lost_arms |= 1 << i;
                }
            }
            None => {
                out.fault = true;
                s.lost_arms |= 1 << i;
                oldest = None;
            }
        }
    }
    out.t_data_ns = oldest.unwrap_or(now_ns).max(1);
    out
}

fn kind_of(p: PermanentError) -> Kind {
    match p {
        PermanentError::AuthRefused => Kind::AuthRefused,
        PermanentError::UnknownHost => Kind::UnknownHost,
        PermanentError::WrongFirmware => Kind::WrongFirmware,
    }
}

impl Drop for KortexSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn arm_loop(cfg: ArmConfig, period: Duration, slot: Arc<Mutex<ArmSlot>>, stop: Arc<AtomicBool>) {
    let host = cfg.host.clone();
    let mut client = ArmClient::new(cfg);
    let period_ns = period.as_nanos() as u64;
    let mut due = crate::monotonic_ns();
    let mut errors = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let result = client.poll();
        {
            let mut s = slot.lock().expect("arm lock");
            if let Ok(r) = &result {
                s.reading = Some(*r);
            }
            s.stats = client.stats();
            s.permanent = client.permanent_error();
        }
        if let Err(e) = result {
            errors += 1;
            // Rate-limited: a dead arm at 1 kHz must not flood the journal (the client logs
            // its own connection failures).
            if errors.is_power_of_two() && !matches!(e, KortexError::NotConnected(_)) {
                tracing::warn!(%host, errors, error = %e, "kortex poll failed");
            }
        }
        due += period_ns;
        let now = crate::monotonic_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        } else if now - due > 10 * period_ns {
            due = now; // long outage: do not burst to catch up
        }
    }
    client.close();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base_pose::Calibration;
    use crate::kortex::sim::{Impairments, SimConfig, SimGen3, Still};
    use crate::ndi::sim::{SimBehaviour, SimNdi, SimTool};
    use crate::ndi::MarkerPose;
    use clearance_messages::arm_state::flags;
    use clearance_scenario::BaseSpec;

    const Q1: [f64; 7] = [0.0, 0.3, 0.0, -2.0, 0.0, 0.9, 1.5];
    const Q2: [f64; 7] = [0.5, -0.3, 0.2, -1.8, 0.1, 0.7, 0.0];

    fn arm(s: &SimGen3) -> ArmConfig {
        let mut a = ArmConfig::new("127.0.0.1", s.tcp_addr().port(), s.udp_addr().port());
        a.request_timeout_us = 50_000;
        a.reconnect_backoff_ms = 20;
        a
    }

    fn tool(t_mm: [f64; 3]) -> SimTool {
        SimTool {
            pose: MarkerPose {
                q: [1.0, 0.0, 0.0, 0.0],
                t_mm,
                error_mm: 0.1,
            },
            missing: false,
            out_of_volume: false,
        }
    }

    fn wait_valid(src: &KortexSource) -> ArmState {
        for _ in 0..500 {
            let (s, _) = src.sample(1, crate::monotonic_ns());
            if s.is_valid() {
                return s;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("no valid sample: {:?}", src.stats());
    }

    #[test]
    fn two_simulated_arms_and_tracker_make_valid_arm_states_and_faults() {
        let a1 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q1))).unwrap();
        let a2 = SimGen3::start(
            SimConfig {
                impairments: Impairments::default(),
                ..SimConfig::loopback()
            },
            Arc::new(Still(Q2)),
        )
        .unwrap();
        let ndi = SimNdi::start(
            [127, 0, 0, 1].into(),
            0,
            SimBehaviour {
                tools: vec![tool([0.0, 0.0, -1500.0]), tool([900.0, 0.0, -1500.0])],
                rate_hz: 60.0,
                corrupt_every: 0,
                silent: false,
            },
        )
        .unwrap();
        let ident = Calibration {
            translation_m: [0.0; 3],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        };
        let cfg = KortexSection {
            rate_hz: 500.0,
            arm_max_age_ms: Some(50.0),
            arms: vec![arm(&a1), arm(&a2)],
            tracker: TrackerConfig {
                host: "127.0.0.1".into(),
                port: ndi.addr().port(),
                poll_hz: 60.0,
                max_age_ms: 100.0,
                calibration: vec![ident, ident],
                ..Default::default()
            },
        };
        let src = KortexSource::start(&cfg).unwrap();
        let s = wait_valid(&src);
        for j in 0..7 {
            assert!((s.q[j] - Q1[j]).abs() < 1e-5 && (s.q[7 + j] - Q2[j]).abs() < 1e-5);
        }
        assert!((s.bases[1].position[0] - 0.9).abs() < 1e-6);
        assert_eq!(s.flags & flags::USABLE, flags::USABLE);
        // Robot 2's marker disappears: the base is invalid, never the last good pose.
        ndi.update(|b| b.tools[1].missing = true);
        std::thread::sleep(Duration::from_millis(100));
        let (s, _) = src.sample(2, crate::monotonic_ns());
        assert!(!s.is_valid());
        assert!(s.reason & reason::BASE_INVALID != 0 && s.reason & reason::SOURCE_FAULT != 0);
        // Back, then robot 2's arm stops: its joints are missing.
        ndi.update(|b| b.tools[1].missing = false);
        wait_valid(&src);
        a2.stop();
        std::thread::sleep(Duration::from_millis(150));
        let (s, t) = src.sample(3, crate::monotonic_ns());
        assert!(!s.is_valid());
        assert!(
            s.q[7..14].iter().all(|v| v.is_nan()),
            "no stale joints served"
        );
        assert_eq!(t.t_sources_ns[1], 0);
        drop(src);
    }

    fn ident() -> Calibration {
        Calibration {
            translation_m: [0.0; 3],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }

    fn wait_for(src: &KortexSource, secs: u64, what: &str, ok: impl Fn(&ArmState) -> bool) {
        let deadline = std::time::Instant::now() + Duration::from_secs(secs);
        loop {
            let (s, _) = src.sample(1, crate::monotonic_ns());
            if ok(&s) {
                return;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "{what}: reason {}, source errors {:?}, stats {:?}",
                reason::describe(s.reason),
                source_error::describe(s.source_errors),
                src.stats()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_frozen_tracker_frame_goes_stale() {
        let a1 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q1))).unwrap();
        let a2 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q2))).unwrap();
        let ndi = SimNdi::start(
            [127, 0, 0, 1].into(),
            0,
            SimBehaviour {
                tools: vec![tool([0.0, 0.0, -1500.0]), tool([900.0, 0.0, -1500.0])],
                rate_hz: 60.0,
                corrupt_every: 0,
                silent: false,
            },
        )
        .unwrap();
        let cfg = KortexSection {
            rate_hz: 500.0,
            arm_max_age_ms: Some(50.0),
            arms: vec![arm(&a1), arm(&a2)],
            tracker: TrackerConfig {
                host: "127.0.0.1".into(),
                port: ndi.addr().port(),
                poll_hz: 100.0,
                max_age_ms: 60.0,
                calibration: vec![ident(), ident()],
                ..Default::default()
            },
        };
        let src = KortexSource::start(&cfg).unwrap();
        wait_valid(&src);
        // The tracker keeps answering, with the same frame number: not fresh data.
        ndi.faults().freeze(Duration::from_millis(1500));
        wait_for(&src, 10, "stale while frozen", |s| {
            !s.is_valid() && s.reason & reason::BASE_INVALID != 0
        });
        wait_for(&src, 20, "valid after the freeze", |s| s.is_valid());
    }

    #[test]
    fn permanent_errors_are_reported_and_retried_slowly() {
        let right = SimConfig {
            credentials: crate::kortex::Credentials {
                username: "admin".into(),
                password: "the-right-one".into(),
            },
            ..SimConfig::loopback()
        };
        let a1 = SimGen3::start(right, Arc::new(Still(Q1))).unwrap();
        let a2 = SimGen3::start(SimConfig::loopback(), Arc::new(Still(Q2))).unwrap();
        let mut wrong = arm(&a1);
        wrong.credentials = Some(crate::kortex::Credentials {
            username: "admin".into(),
            password: "admin".into(),
        });
        wrong.permanent_backoff_max_ms = 400;
        let cfg = KortexSection {
            rate_hz: 500.0,
            arm_max_age_ms: Some(50.0),
            arms: vec![wrong, arm(&a2)],
            tracker: TrackerConfig {
                host: "no-such-host.invalid".into(),
                reconnect_backoff_ms: 20,
                permanent_backoff_max_ms: 400,
                calibration: vec![ident(), ident()],
                ..Default::default()
            },
        };
        let src = KortexSource::start(&cfg).unwrap();
        let want = source_error::bit(Device::Arm1, Kind::AuthRefused)
            | source_error::bit(Device::Tracker, Kind::UnknownHost);
        wait_for(&src, 30, "both permanent errors", |s| {
            s.source_errors == want && !s.is_valid() && s.reason & reason::SOURCE_FAULT != 0
        });
        let text = source_error::describe(src.source_errors()).unwrap();
        assert!(
            text.contains("arm 1: login refused") && text.contains("tracker: unknown host"),
            "{text}"
        );
        // Backing off: from 20 ms doubling to 400 ms, not a login every 20 ms.
        let before = a1
            .counters()
            .refused_logins
            .load(std::sync::atomic::Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(2000));
        let during = a1
            .counters()
            .refused_logins
            .load(std::sync::atomic::Ordering::Relaxed)
            - before;
        assert!(
            (2..=8).contains(&during),
            "{during} logins in 2 s (every 400 ms once backed off)"
        );
        drop(src);
    }

    #[test]
    fn fixed_base_without_arms_is_never_valid() {
        let cfg = KortexSection {
            // Nothing listens on port 1: the arms never answer.
            arms: vec![ArmConfig::new("127.0.0.1", 1, 1); 2],
            tracker: TrackerConfig {
                mode: TrackerMode::Fixed,
                base2: Some(BaseSpec {
                    xyz: [1.2, 0.0, 0.0],
                    rpy: [0.0, 0.0, 0.0],
                }),
                ..Default::default()
            },
            ..Default::default()
        };
        let src = KortexSource::start(&cfg).unwrap();
        std::thread::sleep(Duration::from_millis(30));
        let (s, t) = src.sample(1, crate::monotonic_ns());
        assert!(!s.is_valid());
        assert!(s.flags & flags::BASE_VALID != 0 && s.flags & flags::JOINTS_VALID == 0);
        assert!(s.reason & reason::SOURCE_FAULT != 0);
        assert_eq!(t.t_sources_ns, [0, 0, 0]);
        assert!(src.stats()[0].connect_failures >= 1);
    }

    fn reading(q: [f64; 7], t_request_ms: u64, t_receive_ms: u64) -> ArmReading {
        ArmReading {
            q,
            dq: [0.0; 7],
            frame_id: Some(1),
            jitter_comm_us: [0; 7],
            t_receive_ns: t_receive_ms * 1_000_000,
            t_request_ns: t_request_ms * 1_000_000,
            source: crate::kortex::ReadingSource::Cyclic,
        }
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_sample_is_dated_by_its_oldest_arm_reading() {
        // At t = 100 ms: arm 1 answered a request of 99 ms, arm 2 a request of 93 ms whose
        // reply came late (at 99 ms): 7 ms old, within the 10 ms a reading is served.
        let mut s = ArmState::empty(1, SourceKind::Kortex);
        let r = [Some(reading(Q1, 99, 99)), Some(reading(Q2, 93, 99))];
        let c = compose_arms(&mut s, &r, 100 * MS, 10 * MS);
        assert!(!c.fault);
        assert_eq!(
            c.t_data_ns,
            93 * MS,
            "the older reading's request, not its arrival"
        );
        assert_eq!(c.t_receive_ns, [99 * MS, 99 * MS]);
        assert_eq!(&s.q[7..14], &Q2);
        s.validate(true);
        assert!(
            s.is_valid(),
            "a reading within the limit is data, not a fault"
        );
    }

    #[test]
    fn a_reading_older_than_the_served_age_is_not_served_and_still_dates_the_sample() {
        // Arm 2's newest reading was requested 12 ms ago: its joints are NaN, and the sample
        // carries that reading's time, so the alert sees it older than the staleness limit.
        let mut s = ArmState::empty(1, SourceKind::Kortex);
        let r = [Some(reading(Q1, 99, 99)), Some(reading(Q2, 88, 89))];
        let c = compose_arms(&mut s, &r, 100 * MS, 10 * MS);
        assert!(c.fault);
        assert_eq!(c.t_data_ns, 88 * MS);
        assert_eq!(c.t_receive_ns, [99 * MS, 0]);
        assert!(s.q[7..14].iter().all(|v| v.is_nan()), "never stale joints");
        assert_eq!(&s.q[..7], &Q1);
    }

    #[test]
    fn an_arm_that_never_answered_makes_an_invalid_sample_dated_now() {
        let mut s = ArmState::empty(1, SourceKind::Kortex);
        let c = compose_arms(
            &mut s,
            &[Some(reading(Q1, 99, 99)), None],
            100 * MS,
            10 * MS,
        );
        assert!(c.fault);
        assert_eq!(c.t_data_ns, 100 * MS);
        assert!(s.q[7..14].iter().all(|v| v.is_nan()));
        // A reading stamped after `now` (another thread's clock read) never dates the future.
        let c = compose_arms(
            &mut ArmState::empty(1, SourceKind::Kortex),
            &[Some(reading(Q1, 101, 101)), Some(reading(Q2, 100, 100))],
            100 * MS,
            10 * MS,
        );
        assert_eq!(c.t_data_ns, 100 * MS);
    }

    #[test]
    fn setup_errors_are_clear() {
        let e = KortexSource::start(&KortexSection::default())
            .err()
            .unwrap();
        assert!(e.to_string().contains("two [[kortex.arm]]"), "{e}");
        let cfg = KortexSection {
            arms: vec![ArmConfig::new("127.0.0.1", 1, 1); 2],
            ..Default::default()
        };
        let e = KortexSource::start(&cfg).err().unwrap();
        assert!(e.to_string().contains("calibration"), "{e}");
    }

    #[test]
    fn the_arm_age_limit_is_the_staleness_limit() {
        let derived = KortexSection::default().with_staleness_limit(25).unwrap();
        assert_eq!(derived.arm_max_age_ms, Some(25.0));
        let same = KortexSection {
            arm_max_age_ms: Some(25.0),
            ..Default::default()
        };
        assert_eq!(
            same.with_staleness_limit(25).unwrap().arm_max_age_ms,
            Some(25.0)
        );
        let other = KortexSection {
            arm_max_age_ms: Some(5.0),
            ..Default::default()
        };
        let e = other.with_staleness_limit(10).unwrap_err().to_string();
        assert!(
            e.contains("arm_max_age_ms = 5") && e.contains("staleness_limit_ms = 10"),
            "{e}"
        );
    }
}
