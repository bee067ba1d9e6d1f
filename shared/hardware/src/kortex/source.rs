//! The acquire stage's `kortex` backend: every arm's Kortex feedback ([`super::client`], one
//! session and polling thread per arm) and the other arms' base poses from the NDI tracker (one
//! tool per cart, one Combined API thread) or from poses measured once, combined into ArmState
//! at the configured rate.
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
//! Three or four arms (and two, written the N-arm way) come from `[[arms]]` (docs/pipeline.md,
//! docs/hardware.md), one home per parameter ([`KortexSection::with_arms`]):
//! ```toml
//! [[arms]]
//! name = "camera"
//! kortex = "192.168.1.10"   # the arm's address: its one home (each used once)
//! [[arms]]
//! name = "left"
//! kortex = "192.168.1.11"
//! base = "ndi"              # its cart's tracker tool (tool 2), or "fixed" with base_xyz/base_rpy
//! [[arms]]
//! name = "right"
//! kortex = "192.168.1.12"
//! base = "ndi"              # tool 3
//! [[kortex.arm]]            # none, or one per [[arms]] entry in the same order: ports,
//! tcp_port = 10000          # credentials, timeouts; never `host` (it is [[arms]] kortex)
//! # ...
//! [kortex.tracker]          # with an arm on base = "ndi": one calibration (and rom) per arm,
//! calibration = [..3]       # tool k on arm k's cart, every base relative to tool 1
//! ```
//! A tool missing or out of the volume invalidates its arm's base alone (the FAULT names that
//! arm: `bad_arms`); tool 1's invalidates every measured base. An arm going silent, refusing the
//! login or reporting NaN invalidates that arm's joints alone, and the FAULT names it.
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
use clearance_config::{Arms, BaseSource, Document};
use clearance_kinematics::BasePose;
use clearance_messages::arm_state::source_error::{self, Device, Kind};
use clearance_messages::MAX_ARMS;
use clearance_messages::{reason, ArmState, RigidTransform, SourceKind, SourceTimes};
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
    /// The bases of arms 2.. as `[[arms]]` declares them ([`KortexSection::with_arms`]); empty
    /// in a two-arm file without `[[arms]]` (robot 2's base from `[kortex.tracker]`).
    #[serde(skip)]
    pub bases: Vec<ArmBase>,
}

/// Where the base of arm 2, 3 or 4 comes from (`[[arms]] base`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArmBase {
    /// Its cart's tracker tool (tool k for arm k).
    Ndi,
    /// Measured once: `base_xyz` / `base_rpy` in arm 1's base frame.
    Fixed(BasePose),
}

impl Default for KortexSection {
    fn default() -> Self {
        KortexSection {
            rate_hz: 1000.0,
            arm_max_age_ms: None,
            arms: Vec::new(),
            tracker: TrackerConfig::default(),
            bases: Vec::new(),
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
    #[error(
        "{tables} [[kortex.arm]] tables for {arms} [[arms]] entries: none (every arm on the \
         defaults) or one per arm, in the [[arms]] order"
    )]
    ArmTables { tables: usize, arms: usize },
    #[error(
        "[[kortex.arm]] {arm} writes host: with [[arms]] the address of arm {arm} is its \
         [[arms]] kortex (one home): remove host here"
    )]
    HostTwice { arm: usize },
    #[error("arm {arm} has no address: [[kortex.arm]] host (or [[arms]] kortex)")]
    NoHost { arm: usize },
    #[error(
        "arm {arm}: base = \"{base}\" is not a base of the kortex backend (\"ndi\" or \"fixed\")"
    )]
    Base { arm: usize, base: &'static str },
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
    /// One per arm, 2 to 4.
    arms: Vec<Arc<Mutex<ArmSlot>>>,
    /// None when no arm's base is measured by the tracker (every one fixed in `[[arms]]`).
    base: Option<TrackedBase>,
    /// `[[arms]]` bases of arms 2.. (empty: two arms, robot 2's base from `base`).
    bases: Vec<ArmBase>,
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

    /// Arms carried: two without `[[arms]]`, else its count.
    pub fn arm_count(&self) -> usize {
        if self.bases.is_empty() {
            2
        } else {
            self.bases.len() + 1
        }
    }

    /// The section for the arms `[[arms]]` declares (`doc` is the pipeline file, for the
    /// `[[kortex.arm]]` keys as written): each arm's address is its `[[arms]] kortex`, the
    /// k-th `[[kortex.arm]]` (none, or one per arm) carries the rest of arm k's connection,
    /// and each base is `[[arms]] base` ("ndi": its cart's tracker tool; "fixed": base_xyz /
    /// base_rpy). A file without `[[arms]]` is returned as it is (two `[[kortex.arm]]` with
    /// their hosts, robot 2's base from `[kortex.tracker]`).
    pub fn with_arms(mut self, arms: &Arms, doc: &Document) -> Result<Self, KortexSetupError> {
        if !arms.declared {
            return Ok(self);
        }
        let n = arms.count();
        let written: Vec<bool> = doc
            .get("kortex")
            .and_then(|k| k.get("arm"))
            .and_then(|a| a.as_array())
            .map(|a| {
                a.iter()
                    .map(|t| t.as_table().is_some_and(|t| t.contains_key("host")))
                    .collect()
            })
            .unwrap_or_default();
        if let Some(k) = written.iter().position(|w| *w) {
            return Err(KortexSetupError::HostTwice { arm: k + 1 });
        }
        if self.arms.is_empty() {
            self.arms = vec![ArmConfig::new("", 10000, 10001); n];
        } else if self.arms.len() != n {
            return Err(KortexSetupError::ArmTables {
                tables: self.arms.len(),
                arms: n,
            });
        }
        if self.tracker.mode == TrackerMode::Fixed {
            return Err(TrackerSetupError::FixedWithArms.into());
        }
        for (k, (a, e)) in self.arms.iter_mut().zip(&arms.arms).enumerate() {
            a.host = e.kortex.clone().unwrap_or_default();
            if a.host.is_empty() {
                return Err(KortexSetupError::NoHost { arm: k + 1 });
            }
        }
        self.bases = arms.arms[1..]
            .iter()
            .enumerate()
            .map(|(k, e)| match e.base {
                Some(BaseSource::Fixed) => Ok(ArmBase::Fixed(
                    clearance_scenario::BaseSpec {
                        xyz: e.base_xyz.unwrap_or_default(),
                        rpy: e.base_rpy.unwrap_or_default(),
                    }
                    .pose(),
                )),
                Some(BaseSource::Ndi) => Ok(ArmBase::Ndi),
                other => Err(KortexSetupError::Base {
                    arm: k + 2,
                    base: other.map_or("none", BaseSource::name),
                }),
            })
            .collect::<Result<_, _>>()?;
        Ok(self)
    }

    /// What [`KortexSource::start`] refuses, checked without connecting to anything (the
    /// supervisor checks it at load, so that a wrong table is a config error, not a restart loop).
    pub fn check(&self) -> Result<(), KortexSetupError> {
        let n = self.arm_count();
        if self.bases.is_empty() && self.arms.len() != 2 {
            return Err(KortexSetupError::ArmCount(self.arms.len()));
        }
        if self.arms.len() != n {
            return Err(KortexSetupError::ArmTables {
                tables: self.arms.len(),
                arms: n,
            });
        }
        if let Some(k) = self.arms.iter().position(|a| a.host.trim().is_empty()) {
            return Err(KortexSetupError::NoHost { arm: k + 1 });
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(KortexSetupError::Rate(self.rate_hz));
        }
        if self.bases.is_empty() {
            self.tracker.check()?;
        } else if self.bases.contains(&ArmBase::Ndi) {
            self.tracker.check_arms(n)?;
        }
        Ok(())
    }
}

impl KortexSource {
    pub fn start(cfg: &KortexSection) -> Result<Self, KortexSetupError> {
        cfg.check()?;
        let n = cfg.arm_count();
        let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let base = if cfg.bases.is_empty() {
            Some(TrackedBase::start(&cfg.tracker, stop.clone())?)
        } else if cfg.bases.contains(&ArmBase::Ndi) {
            Some(TrackedBase::start_tools(&cfg.tracker, n, stop.clone())?)
        } else {
            None
        };
        let base = base.map(|(base, tracker)| {
            threads.extend(tracker);
            base
        });
        // One session and polling thread per arm: a silent arm delays no other.
        let arms: Vec<_> = (0..n)
            .map(|_| Arc::new(Mutex::new(ArmSlot::default())))
            .collect();
        for (i, a) in cfg.arms.iter().enumerate() {
            let (slot, s, a) = (arms[i].clone(), stop.clone(), a.clone());
            threads.push(std::thread::spawn(move || arm_loop(a, period, slot, s)));
        }
        Ok(KortexSource {
            arms,
            base,
            bases: cfg.bases.clone(),
            arm_max_age_ns: (cfg.arm_max_age_ms.unwrap_or(DEFAULT_ARM_MAX_AGE_MS) * 1e6) as u64,
            stop,
            threads,
            period,
        })
    }

    /// Each arm's counters (arm order; 2 to 4).
    pub fn stats(&self) -> Vec<ArmStats> {
        self.arms
            .iter()
            .map(|a| a.lock().expect("arm lock").stats)
            .collect()
    }

    /// The sample for `seq` at `now_ns` (CLOCK_MONOTONIC), the receive times of its sources
    /// (every arm, the base; 0 = none) and its data's time, the `t_acquired_ns` to publish it
    /// with ([`compose_arms`]). Missing or too old data is never filled in: those fields stay
    /// NaN / invalid and the reason says SOURCE_FAULT; with `[[arms]]` an invalid base is that
    /// arm's (NaN, so that `bad_arms` names it).
    pub fn sample(&self, seq: u64, now_ns: u64) -> (ArmState, Sourced) {
        let n = self.arms.len();
        let mut s = ArmState::empty_of(seq, SourceKind::Kortex, n);
        let mut readings = [None; MAX_ARMS];
        for (r, slot) in readings.iter_mut().zip(&self.arms) {
            *r = slot.lock().expect("arm lock").reading;
        }
        let arms = compose_arms(&mut s, &readings[..n], now_ns, self.arm_max_age_ns);
        let mut t = SourceTimes {
            arms: arms.t_receive_ns,
            base: 0,
        };
        let mut fault = arms.fault;
        let present = if self.bases.is_empty() {
            let (base, t_base) = self
                .base
                .as_ref()
                .expect("two arms: a base source")
                .at(now_ns);
            t.base = t_base;
            match base {
                Ok(p) => {
                    s.bases[1] = RigidTransform::from(p);
                    true
                }
                Err(_) => {
                    fault = true;
                    false
                }
            }
        } else {
            for (k, b) in self.bases.iter().enumerate() {
                let arm = k + 1;
                let pose = match b {
                    ArmBase::Fixed(p) => Ok(*p),
                    ArmBase::Ndi => {
                        let (pose, t_base) = self
                            .base
                            .as_ref()
                            .expect("an ndi base: the tracker")
                            .base_of(arm, now_ns);
                        t.base = t_base;
                        pose
                    }
                };
                s.bases[arm] = match pose {
                    Ok(p) => RigidTransform::from(p),
                    Err(_) => {
                        // Never the last good pose: NaN; and the arm's data is lost, which
                        // names it (`lost_arms`, kept by every consumer's revalidation).
                        fault = true;
                        s.lost_arms |= 1 << arm;
                        RigidTransform {
                            position: [f64::NAN; 3],
                            axes: [[f64::NAN; 3]; 3],
                        }
                    }
                };
            }
            true
        };
        s.t_source_ns = t.arms[0];
        s.source_errors = self.source_errors();
        if fault || s.source_errors != 0 {
            s.reason |= reason::SOURCE_FAULT;
        }
        s.validate(present);
        (
            s,
            Sourced {
                t_sources: t,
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
        let tracker = self.base.as_ref().map_or(0, TrackedBase::error_bits);
        bits | (tracker << Device::Tracker.shift())
    }
}

/// Where a sample's data came from and when.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sourced {
    /// Receive times of every arm's reading and of the base pose (0 = none), for the
    /// recording's `t_arm{k}_ns` and `t_base_ns`.
    pub t_sources: SourceTimes,
    /// The time of the sample's data: its `t_acquired_ns` ([`compose_arms`]).
    pub t_data_ns: u64,
}

/// The arms' part of a sample, from their newest readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ComposedArms {
    /// An arm without a reading, or with one older than the served age: its joints are NaN.
    pub fault: bool,
    /// Receive times of the readings served, arm order (0 = none served or no such arm).
    pub t_receive_ns: [u64; MAX_ARMS],
    /// The sample's data time: the request time of the older of the two newest readings (served
    /// or not: a reading too old to be served still dates the sample, so the alert sees it
    /// stale), at most `now_ns`; `now_ns` when an arm has never answered (the sample is invalid
    /// anyway).
    pub t_data_ns: u64,
}

/// Fills the joints of `s` from the arms' newest readings at `now_ns` (arm order, 2 to 4): a
/// reading whose request is at most `max_age_ns` old is served, an older one or none leaves that
/// arm's joints NaN and names it in `lost_arms`. The sample is dated by its oldest reading, so
/// that the decision's age is its oldest input's age (the alert's staleness limit judges it;
/// docs/hardware.md).
pub fn compose_arms(
    s: &mut ArmState,
    readings: &[Option<ArmReading>],
    now_ns: u64,
    max_age_ns: u64,
) -> ComposedArms {
    let mut out = ComposedArms {
        fault: false,
        t_receive_ns: [0; MAX_ARMS],
        t_data_ns: now_ns,
    };
    let mut oldest = Some(now_ns);
    for (i, reading) in readings.iter().take(MAX_ARMS).enumerate() {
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
    s.lagging_arms = lagging_arms(readings, max_age_ns) & !s.lost_arms;
    out
}

/// The arms whose reading lags the newest one's by more than half `max_age_ns` (bit k = arm
/// k + 1): the arm to name when the sample, dated by its oldest reading, is stale at the alert
/// before it is too old to serve here. A machine stall delays every arm alike and names none.
fn lagging_arms(readings: &[Option<ArmReading>], max_age_ns: u64) -> u8 {
    let requests = readings
        .iter()
        .take(MAX_ARMS)
        .flatten()
        .map(|r| r.t_request_ns);
    let Some(newest) = requests.max() else {
        return 0;
    };
    let mut bits = 0;
    for (i, r) in readings.iter().take(MAX_ARMS).enumerate() {
        if r.is_some_and(|r| newest - r.t_request_ns > max_age_ns / 2) {
            bits |= 1 << i;
        }
    }
    bits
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
            bases: Vec::new(),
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
        assert_eq!(t.t_sources.arms[1], 0);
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
            bases: Vec::new(),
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
            bases: Vec::new(),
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
        assert_eq!(t.t_sources, SourceTimes::default());
        assert!(src.stats()[0].connect_failures >= 1);
    }

    const Q3: [f64; 7] = [-0.4, 0.2, -0.1, -1.6, 0.0, 0.8, 0.3];

    /// A simulated arm on its own loopback address (each arm's address is used once).
    fn sim_at(host: u8, q: [f64; 7], password: &str) -> SimGen3 {
        let cfg = SimConfig {
            bind: [127, 0, 0, host].into(),
            credentials: crate::kortex::Credentials {
                username: "admin".into(),
                password: password.into(),
            },
            ..SimConfig::loopback()
        };
        SimGen3::start(cfg, Arc::new(Still(q))).unwrap()
    }

    /// The `[kortex]` section of a pipeline file with `[[arms]]` (`arms` the entries'
    /// extra keys, `tables` the `[[kortex.arm]]` tables, `tracker` the tracker's keys).
    fn n_arm_section(
        arms: &[&str],
        tables: &[String],
        tracker: &str,
    ) -> Result<KortexSection, KortexSetupError> {
        let mut text = String::from("[acquire]\nbackend = \"kortex\"\n");
        for (k, a) in arms.iter().enumerate() {
            text.push_str(&format!("\n[[arms]]\nname = \"arm{}\"\n{a}\n", k + 1));
        }
        text.push_str("\n[kortex]\nrate_hz = 500\narm_max_age_ms = 50\n");
        for t in tables {
            text.push_str(&format!("\n[[kortex.arm]]\n{t}\n"));
        }
        text.push_str(&format!("\n[kortex.tracker]\n{tracker}\n"));
        let doc = Document::parse(std::path::Path::new("p.toml"), text).unwrap();
        let arms = clearance_config::load_arms(&doc).unwrap();
        let section: KortexSection = doc.table("kortex").unwrap();
        let section = section.with_arms(&arms, &doc)?;
        section.check()?;
        Ok(section)
    }

    fn ports(s: &SimGen3) -> String {
        format!(
            "tcp_port = {}\nudp_port = {}\nrequest_timeout_us = 50000\nreconnect_backoff_ms = 20\npermanent_backoff_max_ms = 400",
            s.tcp_addr().port(),
            s.udp_addr().port()
        )
    }

    const IDENT: &str = "{ translation_m = [0, 0, 0], quaternion_wxyz = [1, 0, 0, 0] }";

    #[test]
    fn three_simulated_arms_and_three_tools_one_arm_invalid_at_a_time() {
        let sims = [
            sim_at(1, Q1, "admin"),
            sim_at(2, Q2, "admin"),
            sim_at(3, Q3, "admin"),
        ];
        // Tool 3 on arm 3's cart 0.9 m along y, turned 90 degrees about z.
        let mut turned = tool([0.0, 900.0, -1500.0]);
        turned.pose.q = [0.5f64.sqrt(), 0.0, 0.0, 0.5f64.sqrt()];
        let ndi = SimNdi::start(
            [127, 0, 0, 1].into(),
            0,
            SimBehaviour {
                tools: vec![
                    tool([0.0, 0.0, -1500.0]),
                    tool([900.0, 0.0, -1500.0]),
                    turned,
                ],
                rate_hz: 60.0,
                corrupt_every: 0,
                silent: false,
            },
        )
        .unwrap();
        let cfg = n_arm_section(
            &[
                "kortex = \"127.0.0.1\"",
                "kortex = \"127.0.0.2\"\nbase = \"ndi\"",
                "kortex = \"127.0.0.3\"\nbase = \"ndi\"",
            ],
            &sims.iter().map(ports).collect::<Vec<_>>(),
            &format!(
                "host = \"127.0.0.1\"\nport = {}\npoll_hz = 60\nmax_age_ms = 100\ncalibration = [{IDENT}, {IDENT}, {IDENT}]",
                ndi.addr().port()
            ),
        )
        .unwrap();
        assert_eq!(cfg.arm_count(), 3);
        let src = KortexSource::start(&cfg).unwrap();
        let s = wait_valid(&src);
        assert_eq!(s.arms(), 3);
        for (k, q) in [Q1, Q2, Q3].iter().enumerate() {
            for (j, want) in q.iter().enumerate() {
                assert!(
                    (s.q[7 * k + j] - want).abs() < 1e-5,
                    "arm {} joint {j}",
                    k + 1
                );
            }
        }
        let b2 = s.bases[1];
        assert!((b2.position[0] - 0.9).abs() < 1e-6 && b2.position[1].abs() < 1e-6);
        let b3 = s.bases[2];
        assert!(b3.position[0].abs() < 1e-6 && (b3.position[1] - 0.9).abs() < 1e-6);
        // Arm 3's x axis is arm 1's y axis (turned 90 degrees about z).
        assert!((b3.axes[0][1] - 1.0).abs() < 1e-6, "{b3:?}");
        assert_eq!((s.bad_arms, s.source_errors), (0, 0));
        let (_, t) = src.sample(2, crate::monotonic_ns());
        assert!(
            t.t_sources.arms[..3].iter().all(|&t| t > 0) && t.t_sources.base > 0,
            "every arm's receive time, arm 3's too: {t:?}"
        );

        // Arm 3's tool disappears: arm 3's base alone is invalid, and named.
        ndi.update(|b| b.tools[2].missing = true);
        wait_for(&src, 10, "arm 3's base invalid", |s| {
            !s.is_valid() && s.bad_arms == 0b100 && s.reason & reason::BASE_INVALID != 0
        });
        let (s, _) = src.sample(2, crate::monotonic_ns());
        assert!(s.bases[1].is_rigid(), "arm 2's base stays measured");
        assert!(!s.bases[2].is_rigid(), "never the last good pose");
        assert_eq!(
            s.revalidated().bad_arms,
            0b100,
            "named after fk's revalidation too"
        );
        ndi.update(|b| b.tools[2].missing = false);
        wait_valid(&src);
        // Arm 2's tool out of the volume: arm 2 named.
        ndi.update(|b| b.tools[1].out_of_volume = true);
        wait_for(&src, 10, "arm 2's base invalid", |s| s.bad_arms == 0b010);
        ndi.update(|b| b.tools[1].out_of_volume = false);
        wait_valid(&src);

        // Arm 3 goes silent: its joints alone are missing, and it is named.
        sims[2].faults().command("drop-link 1500").unwrap();
        wait_for(&src, 10, "arm 3 silent", |s| {
            !s.is_valid() && s.bad_arms == 0b100 && s.lost_arms == 0b100
        });
        let (s, t) = src.sample(3, crate::monotonic_ns());
        assert!(
            s.q[14..21].iter().all(|v| v.is_nan()),
            "no stale joints served"
        );
        assert!(s.q[..14].iter().all(|v| v.is_finite()));
        assert!(t.t_sources.arms[0] > 0 && t.t_sources.arms[1] > 0);
        assert_eq!(t.t_sources.arms[2], 0, "arm 3's reading is not served");
        wait_for(&src, 20, "arm 3 back", |s| s.is_valid());
        // Arm 2 reports NaN: arm 2 named.
        sims[1].faults().command("nan 1500").unwrap();
        wait_for(&src, 10, "arm 2 NaN", |s| {
            !s.is_valid() && s.bad_arms == 0b010
        });
        drop(src);
    }

    #[test]
    fn a_fixed_base_beside_a_tracked_one_and_a_refused_login_names_its_arm() {
        let sims = [
            sim_at(1, Q1, "admin"),
            sim_at(2, Q2, "admin"),
            sim_at(3, Q3, "the-right-one"),
        ];
        let ndi = SimNdi::start(
            [127, 0, 0, 1].into(),
            0,
            SimBehaviour {
                // Three tools, the third unused: arm 3's base is measured once.
                tools: vec![
                    tool([0.0, 0.0, -1500.0]),
                    tool([900.0, 0.0, -1500.0]),
                    tool([0.0, 0.0, 0.0]),
                ],
                rate_hz: 60.0,
                corrupt_every: 0,
                silent: false,
            },
        )
        .unwrap();
        let cfg = n_arm_section(
            &[
                "kortex = \"127.0.0.1\"",
                "kortex = \"127.0.0.2\"\nbase = \"ndi\"",
                "kortex = \"127.0.0.3\"\nbase = \"fixed\"\nbase_xyz = [0.0, -1.1, 0.0]",
            ],
            &sims.iter().map(ports).collect::<Vec<_>>(),
            &format!(
                "host = \"127.0.0.1\"\nport = {}\nmax_age_ms = 100\nreconnect_backoff_ms = 20\ncalibration = [{IDENT}, {IDENT}, {IDENT}]",
                ndi.addr().port()
            ),
        )
        .unwrap();
        let src = KortexSource::start(&cfg).unwrap();
        // Arm 3 refuses admin/admin: a permanent error of arm 3, arm 3 named, arms 1 and 2 served.
        wait_for(&src, 30, "arm 3's login refused", |s| {
            s.source_errors == source_error::bit(Device::Arm3, Kind::AuthRefused)
                && s.bad_arms == 0b100
                && s.q[..14].iter().all(|v| v.is_finite())
                && s.bases[1].is_rigid()
        });
        let (s, _) = src.sample(1, crate::monotonic_ns());
        assert!(
            (s.bases[2].position[1] + 1.1).abs() < 1e-9,
            "{:?}",
            s.bases[2]
        );
        assert_eq!(
            source_error::describe(s.source_errors).unwrap(),
            "arm 3: login refused (check the credentials)"
        );
    }

    #[test]
    fn n_arm_config_errors_name_what_is_wrong() {
        let arms = [
            "kortex = \"10.0.0.1\"",
            "kortex = \"10.0.0.2\"\nbase = \"ndi\"",
            "kortex = \"10.0.0.3\"\nbase = \"ndi\"",
        ];
        let three = format!("calibration = [{IDENT}, {IDENT}, {IDENT}]");
        // No [[kortex.arm]]: every arm on the defaults, at its [[arms]] address.
        let ok = n_arm_section(&arms, &[], &three).unwrap();
        assert_eq!(ok.arms.len(), 3);
        assert_eq!(
            (ok.arms[2].host.as_str(), ok.arms[2].tcp_port),
            ("10.0.0.3", 10000)
        );
        let e = n_arm_section(
            &arms,
            &["tcp_port = 1".into(), "tcp_port = 2".into()],
            &three,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("2 [[kortex.arm]] tables for 3 [[arms]] entries"),
            "{e}"
        );
        let e = n_arm_section(
            &arms,
            &[String::new(), "host = \"10.0.0.2\"".into(), String::new()],
            &three,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("[[kortex.arm]] 2 writes host") && e.contains("one home"),
            "{e}"
        );
        let e = n_arm_section(&arms, &[], &format!("calibration = [{IDENT}, {IDENT}]"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("one calibration per arm") && e.contains("3 arms, found 2"),
            "{e}"
        );
        let e = n_arm_section(&arms, &[], "mode = \"fixed\"\nbase2 = { xyz = [1, 0, 0] }")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("mode = \"fixed\"") && e.contains("base = \"fixed\""),
            "{e}"
        );
        // Every base fixed: no tracker needed.
        let fixed = [
            arms[0],
            "kortex = \"10.0.0.2\"\nbase = \"fixed\"\nbase_xyz = [1, 0, 0]",
            "kortex = \"10.0.0.3\"\nbase = \"fixed\"\nbase_xyz = [0, 1, 0]",
        ];
        let ok = n_arm_section(&fixed, &[], "").unwrap();
        assert!(!ok.bases.contains(&ArmBase::Ndi));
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
        assert_eq!(c.t_receive_ns[..2], [99 * MS, 99 * MS]);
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
        assert_eq!(c.t_receive_ns[..2], [99 * MS, 0]);
        assert!(s.q[7..14].iter().all(|v| v.is_nan()), "never stale joints");
        assert_eq!(&s.q[..7], &Q1);
    }

    #[test]
    fn an_arm_far_behind_the_others_is_named_lagging_a_stall_of_all_names_none() {
        // Arm 3's newest reading is 6 ms behind the others': still served (within 10 ms), and
        // named, so that the FAULT of a sample stale at the alert names it.
        let mut s = ArmState::empty_of(1, SourceKind::Kortex, 3);
        let q3 = [0.0; 7];
        let r = [
            Some(reading(Q1, 99, 99)),
            Some(reading(Q2, 98, 99)),
            Some(reading(q3, 93, 93)),
        ];
        let c = compose_arms(&mut s, &r, 100 * MS, 10 * MS);
        assert!(!c.fault);
        assert_eq!((s.lagging_arms, s.lost_arms), (0b100, 0));
        // The machine stalled: every reading 8 ms old alike, no arm to blame.
        let mut s = ArmState::empty_of(1, SourceKind::Kortex, 3);
        let r = [
            Some(reading(Q1, 92, 92)),
            Some(reading(Q2, 92, 92)),
            Some(reading(q3, 91, 92)),
        ];
        compose_arms(&mut s, &r, 100 * MS, 10 * MS);
        assert_eq!(s.lagging_arms, 0);
        // Too old to serve: lost, not lagging.
        let mut s = ArmState::empty_of(1, SourceKind::Kortex, 3);
        let r = [
            Some(reading(Q1, 99, 99)),
            Some(reading(Q2, 99, 99)),
            Some(reading(q3, 85, 85)),
        ];
        compose_arms(&mut s, &r, 100 * MS, 10 * MS);
        assert_eq!((s.lagging_arms, s.lost_arms), (0, 0b100));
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
