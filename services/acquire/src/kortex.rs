//! The `kortex` backend: both arms' Kortex feedback (clearance-hardware's ArmClient, one polling
//! thread per arm) and robot 2's base pose from the NDI tracker (Combined API thread, or a fixed
//! measured pose), combined into ArmState at the configured rate.
//!
//! Its section of the pipeline TOML (see config/cart.toml for a full example):
//! ```toml
//! [kortex]
//! rate_hz = 1000            # ArmState rate
//! arm_max_age_ms = 5        # an arm reading older than this makes the sample invalid
//! [[kortex.arm]]            # robot 1, then robot 2 (clearance_hardware::kortex::ArmConfig)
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

use crate::scenario::BaseSpec;
use clearance_hardware::base_pose::{BaseInvalid, BasePoseHold, Calibration};
use clearance_hardware::kortex::{ArmClient, ArmConfig, ArmReading, ArmStats};
use clearance_hardware::ndi::capi::{CapiClient, CapiError};
use clearance_kinematics::BasePose;
use clearance_messages::{reason, ArmState, RigidTransform, SourceKind};
use serde::Deserialize;
use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use thiserror::Error;

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct KortexSection {
    pub rate_hz: f64,
    pub arm_max_age_ms: f64,
    #[serde(rename = "arm")]
    pub arms: Vec<ArmConfig>,
    pub tracker: TrackerConfig,
}

impl Default for KortexSection {
    fn default() -> Self {
        KortexSection {
            rate_hz: 1000.0,
            arm_max_age_ms: 5.0,
            arms: Vec::new(),
            tracker: TrackerConfig::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TrackerMode {
    #[default]
    Capi,
    Fixed,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    pub mode: TrackerMode,
    pub host: String,
    pub port: u16,
    pub poll_hz: f64,
    pub timeout_ms: u64,
    pub max_age_ms: f64,
    pub reconnect_backoff_ms: u64,
    /// Marker-to-base calibration of robot 1 and robot 2 (H_mk^bk).
    pub calibration: Vec<Calibration>,
    /// Passive tool definitions (.rom) uploaded with PVWR, robot 1 then robot 2; empty = none.
    pub roms: Vec<PathBuf>,
    /// mode = "fixed": robot 2's base in robot 1's frame, measured once.
    pub base2: Option<BaseSpec>,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            mode: TrackerMode::Capi,
            host: "192.168.1.20".into(),
            port: 8765,
            poll_hz: 60.0,
            timeout_ms: 100,
            max_age_ms: 50.0,
            reconnect_backoff_ms: 500,
            calibration: Vec::new(),
            roms: Vec::new(),
            base2: None,
        }
    }
}

#[derive(Debug, Error)]
pub enum KortexSetupError {
    #[error("[kortex] needs exactly two [[kortex.arm]] tables (robot 1, robot 2), found {0}")]
    ArmCount(usize),
    #[error("[kortex] rate_hz = {0} must be in (0, 1000]")]
    Rate(f64),
    #[error("[kortex.tracker] mode = \"capi\" needs calibration = [robot 1, robot 2], found {0}")]
    Calibrations(usize),
    #[error("[kortex.tracker] calibration: {0}")]
    BadCalibration(String),
    #[error("[kortex.tracker] mode = \"fixed\" needs base2 = {{ xyz = [..], rpy = [..] }}")]
    NoFixedBase,
    #[error("[kortex.tracker] rom {path}: {source}")]
    Rom {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The newest reading of one arm, shared by its polling thread.
#[derive(Default)]
struct ArmSlot {
    reading: Option<ArmReading>,
    stats: ArmStats,
}

enum Base {
    Fixed(BasePose),
    Tracked(Arc<Mutex<BasePoseHold>>),
}

/// The running backend: threads poll the arms and the tracker; [`KortexSource::sample`] combines
/// their newest data into one ArmState.
pub struct KortexSource {
    arms: [Arc<Mutex<ArmSlot>>; 2],
    base: Base,
    base_t_ns: Arc<Mutex<u64>>,
    arm_max_age_ns: u64,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    pub period: Duration,
}

impl KortexSource {
    pub fn start(cfg: &KortexSection) -> Result<Self, KortexSetupError> {
        if cfg.arms.len() != 2 {
            return Err(KortexSetupError::ArmCount(cfg.arms.len()));
        }
        if !(cfg.rate_hz > 0.0 && cfg.rate_hz <= 1000.0) {
            return Err(KortexSetupError::Rate(cfg.rate_hz));
        }
        let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let base_t_ns = Arc::new(Mutex::new(0u64));
        let base = match cfg.tracker.mode {
            TrackerMode::Fixed => Base::Fixed(
                cfg.tracker
                    .base2
                    .as_ref()
                    .ok_or(KortexSetupError::NoFixedBase)?
                    .pose(),
            ),
            TrackerMode::Capi => {
                let t = &cfg.tracker;
                if t.calibration.len() != 2 {
                    return Err(KortexSetupError::Calibrations(t.calibration.len()));
                }
                let hold = BasePoseHold::new(&t.calibration[0], &t.calibration[1], t.max_age_ms)
                    .map_err(|e| KortexSetupError::BadCalibration(e.to_string()))?;
                let roms = if t.roms.is_empty() {
                    vec![None, None]
                } else {
                    t.roms
                        .iter()
                        .map(|p| {
                            std::fs::read(p)
                                .map(Some)
                                .map_err(|source| KortexSetupError::Rom {
                                    path: p.clone(),
                                    source,
                                })
                        })
                        .collect::<Result<_, _>>()?
                };
                let hold = Arc::new(Mutex::new(hold));
                let (h, s, tt, t2) = (hold.clone(), stop.clone(), base_t_ns.clone(), t.clone());
                threads.push(std::thread::spawn(move || tracker_loop(t2, roms, h, tt, s)));
                Base::Tracked(hold)
            }
        };
        let arms = [(); 2].map(|_| Arc::new(Mutex::new(ArmSlot::default())));
        for (i, a) in cfg.arms.iter().enumerate() {
            let (slot, s, a) = (arms[i].clone(), stop.clone(), a.clone());
            threads.push(std::thread::spawn(move || arm_loop(a, period, slot, s)));
        }
        Ok(KortexSource {
            arms,
            base,
            base_t_ns,
            arm_max_age_ns: (cfg.arm_max_age_ms * 1e6) as u64,
            stop,
            threads,
            period,
        })
    }

    pub fn stats(&self) -> [ArmStats; 2] {
        [0, 1].map(|i| self.arms[i].lock().expect("arm lock").stats)
    }

    /// The sample for `seq` at `now_ns` (CLOCK_MONOTONIC) and the receive times of its sources
    /// (arm 1, arm 2, base; 0 = none). Missing or stale data is never filled in: those fields
    /// stay NaN / invalid and the reason says SOURCE_FAULT.
    pub fn sample(&self, seq: u64, now_ns: u64) -> (ArmState, [u64; 3]) {
        let mut s = ArmState::empty(seq, SourceKind::Kortex);
        let mut t = [0u64; 3];
        let mut fault = false;
        for (i, (slot, t_arm)) in self.arms.iter().zip(t.iter_mut()).enumerate() {
            let reading = slot.lock().expect("arm lock").reading;
            match reading {
                Some(r) if now_ns.saturating_sub(r.t_receive_ns) <= self.arm_max_age_ns => {
                    s.q[7 * i..7 * i + 7].copy_from_slice(&r.q);
                    s.dq[7 * i..7 * i + 7].copy_from_slice(&r.dq);
                    *t_arm = r.t_receive_ns;
                }
                _ => fault = true,
            }
        }
        let base: Result<BasePose, BaseInvalid> = match &self.base {
            Base::Fixed(p) => Ok(*p),
            Base::Tracked(hold) => {
                t[2] = *self.base_t_ns.lock().expect("base lock");
                hold.lock().expect("base lock").at(now_ns)
            }
        };
        let present = match base {
            Ok(p) => {
                s.base2 = RigidTransform::from_base_pose(&p);
                true
            }
            Err(_) => {
                fault = true;
                false
            }
        };
        s.t_source_ns = t[0];
        if fault {
            s.reason |= reason::SOURCE_FAULT;
        }
        s.validate(present);
        (s, t)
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
    let mut due = clearance_hardware::monotonic_ns();
    let mut errors = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let result = client.poll();
        {
            let mut s = slot.lock().expect("arm lock");
            if let Ok(r) = &result {
                s.reading = Some(*r);
            }
            s.stats = client.stats();
        }
        if let Err(e) = result {
            errors += 1;
            // Rate-limited: a dead arm at 1 kHz must not flood the journal.
            if errors.is_power_of_two() {
                tracing::warn!(%host, errors, error = %e, "kortex poll failed");
            }
        }
        due += period_ns;
        let now = clearance_hardware::monotonic_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        } else if now - due > 10 * period_ns {
            due = now; // long outage: do not burst to catch up
        }
    }
    client.close();
}

fn tracker_loop(
    cfg: TrackerConfig,
    roms: Vec<Option<Vec<u8>>>,
    hold: Arc<Mutex<BasePoseHold>>,
    base_t_ns: Arc<Mutex<u64>>,
    stop: Arc<AtomicBool>,
) {
    let period = Duration::from_secs_f64(1.0 / cfg.poll_hz.clamp(1.0, 1000.0));
    let timeout = Duration::from_millis(cfg.timeout_ms);
    let mut crc_errors = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let addr = (cfg.host.as_str(), cfg.port)
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next());
        let session = addr
            .ok_or_else(|| {
                CapiError::Malformed(format!("cannot resolve {}:{}", cfg.host, cfg.port))
            })
            .and_then(|a| CapiClient::connect(a, timeout))
            .and_then(|mut c| c.start_tracking(&roms).map(|_| c));
        let mut client = match session {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "tracker connect failed");
                std::thread::sleep(Duration::from_millis(cfg.reconnect_backoff_ms));
                continue;
            }
        };
        tracing::info!(host = %cfg.host, "tracker tracking");
        while !stop.load(Ordering::Relaxed) {
            match client.bx() {
                Ok(bx) if bx.tools.len() >= 2 => {
                    let t = clearance_hardware::monotonic_ns();
                    hold.lock()
                        .expect("base lock")
                        .update(t, &bx.tools[0].pose, &bx.tools[1].pose);
                    *base_t_ns.lock().expect("base lock") = t;
                }
                Ok(bx) => tracing::warn!(
                    tools = bx.tools.len(),
                    "tracker reports fewer than two tools"
                ),
                // A corrupt reply is dropped; the held pose goes stale if they continue.
                Err(CapiError::Crc { .. }) => {
                    crc_errors += 1;
                    if crc_errors.is_power_of_two() {
                        tracing::warn!(crc_errors, "tracker reply CRC errors");
                    }
                }
                Err(e) => {
                    tracing::warn!(error = %e, "tracker lost; reconnecting");
                    break;
                }
            }
            std::thread::sleep(period);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_hardware::kortex::sim::{Impairments, SimConfig, SimGen3, Still};
    use clearance_hardware::ndi::sim::{SimBehaviour, SimNdi, SimTool};
    use clearance_hardware::ndi::MarkerPose;
    use clearance_messages::arm_state::flags;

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
            let (s, _) = src.sample(1, clearance_hardware::monotonic_ns());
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
            arm_max_age_ms: 50.0,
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
        assert!((s.base2.position[0] - 0.9).abs() < 1e-6);
        assert_eq!(s.flags & flags::USABLE, flags::USABLE);
        // Robot 2's marker disappears: the base is invalid, never the last good pose.
        ndi.update(|b| b.tools[1].missing = true);
        std::thread::sleep(Duration::from_millis(100));
        let (s, _) = src.sample(2, clearance_hardware::monotonic_ns());
        assert!(!s.is_valid());
        assert!(s.reason & reason::BASE_INVALID != 0 && s.reason & reason::SOURCE_FAULT != 0);
        // Back, then robot 2's arm stops: its joints are missing.
        ndi.update(|b| b.tools[1].missing = false);
        wait_valid(&src);
        a2.stop();
        std::thread::sleep(Duration::from_millis(150));
        let (s, t) = src.sample(3, clearance_hardware::monotonic_ns());
        assert!(!s.is_valid());
        assert!(
            s.q[7..].iter().all(|v| v.is_nan()),
            "no stale joints served"
        );
        assert_eq!(t[1], 0);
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
        let (s, t) = src.sample(1, clearance_hardware::monotonic_ns());
        assert!(!s.is_valid());
        assert!(s.flags & flags::BASE_VALID != 0 && s.flags & flags::JOINTS_VALID == 0);
        assert!(s.reason & reason::SOURCE_FAULT != 0);
        assert_eq!(t, [0, 0, 0]);
        assert!(src.stats()[0].connect_failures >= 1);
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
}
