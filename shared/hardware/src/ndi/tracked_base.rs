//! The arms' base poses from the NDI tracker (a Combined API thread polling one marker per
//! cart) or robot 2's from a pose measured once: the base source of the `kortex` backend
//! (`[kortex.tracker]`) and of the `ros2` backend with `base = "ndi"` (`[ros2_source.tracker]`),
//! one schema for both.
//!
//! Tool k is arm k's (the k-th calibration, the k-th rom, the k-th port handle): arm k's base
//! is measured relative to tool 1, arm 1's cart (the world). Two arms are two tools
//! ([`TrackedBase::start`]); three or four arms (`[[arms]]`, either backend) one per arm
//! ([`TrackedBase::start_tools`], checked by [`TrackerConfig::check_arms`]). A tool missing or out of the volume invalidates the base of
//! its arm alone (tool 1's: every measured base, as each is relative to it).
//!
//! ```toml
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
//! A tracker whose frame number stops advancing gives no fresh pose: the held pose ages from the
//! reply that first carried that frame and goes stale after `max_age_ms`. A permanent error (a
//! host name that does not resolve, a tracker that does not speak the protocol) is reported in
//! [`TrackedBase::error_bits`] while it lasts and retried at growing intervals up to
//! `permanent_backoff_max_ms`.

use crate::base_pose::{BaseInvalid, BasePoseHold, Calibration};
use crate::ndi::capi::{CapiClient, CapiError};
use clearance_kinematics::BasePose;
use clearance_messages::arm_state::source_error::Kind;
use clearance_scenario::BaseSpec;
use serde::Deserialize;
use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use thiserror::Error;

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
    /// After a permanent error (unknown host, unsupported firmware) the reconnection backs off
    /// from `reconnect_backoff_ms`, doubling, up to this.
    pub permanent_backoff_max_ms: u64,
    /// Marker-to-base calibration of each arm's tool (H_mk^bk): robot 1, robot 2, ...
    pub calibration: Vec<Calibration>,
    /// Passive tool definitions (.rom) uploaded with PVWR, one per tool in arm order; empty =
    /// none.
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
            permanent_backoff_max_ms: 5_000,
            calibration: Vec::new(),
            roms: Vec::new(),
            base2: None,
        }
    }
}

/// What [`TrackedBase::start`] refuses; the message names the key, the caller its table.
#[derive(Debug, Error)]
pub enum TrackerSetupError {
    #[error("mode = \"capi\" needs calibration = [robot 1, robot 2], found {0}")]
    Calibrations(usize),
    #[error(
        "mode = \"capi\" needs one calibration per arm (tool k on arm k's cart): {arms} arms, \
         found {found}"
    )]
    CalibrationsFor { arms: usize, found: usize },
    #[error("roms: one per tool in arm order: {arms} arms, found {found}")]
    RomCount { arms: usize, found: usize },
    #[error("calibration: {0}")]
    BadCalibration(String),
    #[error("mode = \"fixed\" needs base2 = {{ xyz = [..], rpy = [..] }}")]
    NoFixedBase,
    #[error(
        "mode = \"fixed\": with [[arms]] a measured base is the arm's own base = \"fixed\" \
         with base_xyz / base_rpy (one home)"
    )]
    FixedWithArms,
    #[error("rom {path}: {source}")]
    Rom {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl TrackerSetupError {
    /// The key of the tracker table the error is about.
    pub fn key(&self) -> &'static str {
        match self {
            TrackerSetupError::Calibrations(_)
            | TrackerSetupError::CalibrationsFor { .. }
            | TrackerSetupError::BadCalibration(_) => "calibration",
            TrackerSetupError::NoFixedBase => "base2",
            TrackerSetupError::FixedWithArms => "mode",
            TrackerSetupError::Rom { .. } | TrackerSetupError::RomCount { .. } => "roms",
        }
    }
}

impl TrackerConfig {
    /// What [`TrackedBase::start`] refuses, checked without connecting to anything.
    pub fn check(&self) -> Result<(), TrackerSetupError> {
        self.check_tools(2)
    }

    /// What [`TrackedBase::start_tools`] with `tools` tools refuses.
    pub fn check_tools(&self, tools: usize) -> Result<(), TrackerSetupError> {
        match self.mode {
            TrackerMode::Fixed if self.base2.is_none() => Err(TrackerSetupError::NoFixedBase),
            TrackerMode::Fixed => Ok(()),
            TrackerMode::Capi => {
                self.holds(tools)?;
                if tools != 2 && !self.roms.is_empty() && self.roms.len() != tools {
                    return Err(TrackerSetupError::RomCount {
                        arms: tools,
                        found: self.roms.len(),
                    });
                }
                match self.roms.iter().find(|p| !p.is_file()) {
                    Some(p) => Err(TrackerSetupError::Rom {
                        path: p.clone(),
                        source: std::io::ErrorKind::NotFound.into(),
                    }),
                    None => Ok(()),
                }
            }
        }
    }

    /// What the tracker of `[[arms]]` with `arms` arms refuses (both backends): mode = "capi"
    /// with one tool per arm ([`TrackerConfig::check_tools`]); never "fixed", whose `base2` is
    /// robot 2's of a two-arm file.
    pub fn check_arms(&self, arms: usize) -> Result<(), TrackerSetupError> {
        match self.mode {
            TrackerMode::Fixed => Err(TrackerSetupError::FixedWithArms),
            TrackerMode::Capi => self.check_tools(arms),
        }
    }

    /// One hold per arm after the first (arm k + 1's base from tools 1 and k + 1).
    fn holds(&self, tools: usize) -> Result<Vec<BasePoseHold>, TrackerSetupError> {
        if self.calibration.len() != tools {
            return Err(match tools {
                2 => TrackerSetupError::Calibrations(self.calibration.len()),
                _ => TrackerSetupError::CalibrationsFor {
                    arms: tools,
                    found: self.calibration.len(),
                },
            });
        }
        self.calibration[1..]
            .iter()
            .map(|c| {
                BasePoseHold::new(&self.calibration[0], c, self.max_age_ms)
                    .map_err(|e| TrackerSetupError::BadCalibration(e.to_string()))
            })
            .collect()
    }
}

enum Base {
    Fixed(BasePose),
    /// Arm k + 1's base is `holds[k - 1]`.
    Tracked(Arc<Mutex<Vec<BasePoseHold>>>),
}

/// The running base source: the fixed pose, or the tracker thread's held pose.
pub struct TrackedBase {
    base: Base,
    /// Receive time of the newest tracker frame (0 = none, or fixed).
    base_t_ns: Arc<Mutex<u64>>,
    /// The tracker's permanent error ([`Kind`] bits; 0 = none).
    error: Arc<Mutex<u32>>,
}

impl TrackedBase {
    /// Start the source: in `capi` mode a thread polls the tracker until `stop` is set (join the
    /// handle returned after setting it).
    pub fn start(
        cfg: &TrackerConfig,
        stop: Arc<AtomicBool>,
    ) -> Result<(Self, Option<JoinHandle<()>>), TrackerSetupError> {
        Self::start_tools(cfg, 2, stop)
    }

    /// [`TrackedBase::start`] with `tools` tools, one per arm (2 to 4; `capi` mode: the bases
    /// of arms 2..=tools, [`TrackedBase::base_of`]).
    pub fn start_tools(
        cfg: &TrackerConfig,
        tools: usize,
        stop: Arc<AtomicBool>,
    ) -> Result<(Self, Option<JoinHandle<()>>), TrackerSetupError> {
        let base_t_ns = Arc::new(Mutex::new(0u64));
        let error = Arc::new(Mutex::new(0u32));
        let (base, thread) = match cfg.mode {
            TrackerMode::Fixed => (
                Base::Fixed(
                    cfg.base2
                        .as_ref()
                        .ok_or(TrackerSetupError::NoFixedBase)?
                        .pose(),
                ),
                None,
            ),
            TrackerMode::Capi => {
                cfg.check_tools(tools)?;
                let hold = Arc::new(Mutex::new(cfg.holds(tools)?));
                let roms = if cfg.roms.is_empty() {
                    vec![None; tools]
                } else {
                    cfg.roms
                        .iter()
                        .map(|p| {
                            std::fs::read(p)
                                .map(Some)
                                .map_err(|source| TrackerSetupError::Rom {
                                    path: p.clone(),
                                    source,
                                })
                        })
                        .collect::<Result<_, _>>()?
                };
                let shared = TrackerShared {
                    hold: hold.clone(),
                    base_t_ns: base_t_ns.clone(),
                    error: error.clone(),
                };
                let cfg = cfg.clone();
                let thread = std::thread::spawn(move || tracker_loop(cfg, roms, shared, stop));
                (Base::Tracked(hold), Some(thread))
            }
        };
        Ok((
            TrackedBase {
                base,
                base_t_ns,
                error,
            },
            thread,
        ))
    }

    /// Robot 2's base at `now_ns` (or why there is none) and the receive time of the tracker
    /// frame it comes from (0 for a fixed pose or before the first frame).
    pub fn at(&self, now_ns: u64) -> (Result<BasePose, BaseInvalid>, u64) {
        self.base_of(1, now_ns)
    }

    /// Arm `arm`'s base (0-based, 1..tools; a fixed pose is robot 2's) at `now_ns`, as
    /// [`TrackedBase::at`]. Each arm's hold ages on its own: a frame without arm k's tool
    /// invalidates arm k's base alone.
    pub fn base_of(&self, arm: usize, now_ns: u64) -> (Result<BasePose, BaseInvalid>, u64) {
        match &self.base {
            Base::Fixed(p) => (Ok(*p), 0),
            Base::Tracked(holds) => {
                let t = *self.base_t_ns.lock().expect("base lock");
                let holds = holds.lock().expect("base lock");
                let pose = match arm.checked_sub(1).and_then(|k| holds.get(k)) {
                    Some(h) => h.at(now_ns),
                    None => Err(BaseInvalid::NoPoseYet),
                };
                (pose, t)
            }
        }
    }

    /// The tracker's permanent error now ([`Kind`] bits; 0 = none).
    pub fn error_bits(&self) -> u32 {
        *self.error.lock().expect("tracker lock")
    }
}

/// What the tracker thread shares with the sampling side.
struct TrackerShared {
    hold: Arc<Mutex<Vec<BasePoseHold>>>,
    /// Receive time of the newest tracker frame (the first reply carrying its frame number).
    base_t_ns: Arc<Mutex<u64>>,
    /// Permanent error ([`Kind`] bits, 0 = none).
    error: Arc<Mutex<u32>>,
}

/// Why a tracker session could not start, when retrying will not cure it.
fn tracker_permanent(e: &CapiError) -> Option<Kind> {
    match e {
        // ERROR01: the command is unknown to this firmware (not the Combined API we speak).
        CapiError::ErrorReply { code, .. } if code == "01" => Some(Kind::WrongFirmware),
        _ => None,
    }
}

fn tracker_loop(
    cfg: TrackerConfig,
    roms: Vec<Option<Vec<u8>>>,
    shared: TrackerShared,
    stop: Arc<AtomicBool>,
) {
    let period = Duration::from_secs_f64(1.0 / cfg.poll_hz.clamp(1.0, 1000.0));
    let timeout = Duration::from_millis(cfg.timeout_ms);
    let max_age_ns = (cfg.max_age_ms * 1e6) as u64;
    let mut crc_errors = 0u64;
    let mut failed_attempts = 0u32;
    // The frame numbers of the newest new frame, kept across reconnections: a tracker that
    // answers with the same frame number has measured nothing new.
    let tools = roms.len();
    let mut last_frames: Option<Vec<u32>> = None;
    let mut frozen_logged = false;
    let set_error = |bits: u32| *shared.error.lock().expect("tracker lock") = bits;
    while !stop.load(Ordering::Relaxed) {
        let addr = (cfg.host.as_str(), cfg.port)
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next());
        let session = match addr {
            None => Err((
                format!("cannot resolve {}:{}", cfg.host, cfg.port),
                Some(Kind::UnknownHost),
            )),
            Some(a) => CapiClient::connect(a, timeout)
                .and_then(|mut c| c.start_tracking(&roms).map(|_| c))
                .map_err(|e| (e.to_string(), tracker_permanent(&e))),
        };
        let mut client = match session {
            Ok(c) => c,
            Err((error, permanent)) => {
                failed_attempts = failed_attempts.saturating_add(1);
                let mut backoff = cfg.reconnect_backoff_ms.max(1);
                if let Some(kind) = permanent {
                    let doubled =
                        backoff.saturating_mul(1u64 << failed_attempts.saturating_sub(1).min(20));
                    backoff = doubled.min(cfg.permanent_backoff_max_ms.max(backoff));
                    let before = *shared.error.lock().expect("tracker lock");
                    set_error(kind as u32);
                    if before != kind as u32 {
                        tracing::error!(host = %cfg.host, %error, retry_in_ms = backoff, "tracker refuses us permanently: {}", kind.words());
                    }
                } else {
                    set_error(0);
                }
                if failed_attempts.is_power_of_two() {
                    tracing::warn!(%error, attempts = failed_attempts, retry_in_ms = backoff, "tracker connect failed");
                }
                sleep_unless_stopped(Duration::from_millis(backoff), &stop);
                continue;
            }
        };
        failed_attempts = 0;
        set_error(0);
        tracing::info!(host = %cfg.host, "tracker tracking");
        let mut last_new_ns = crate::monotonic_ns();
        while !stop.load(Ordering::Relaxed) {
            match client.bx() {
                Ok(bx) if bx.tools.len() >= tools => {
                    let t = crate::monotonic_ns();
                    let frames: Vec<u32> = bx.tools[..tools].iter().map(|x| x.frame).collect();
                    if last_frames.as_ref() != Some(&frames) {
                        last_new_ns = t;
                        frozen_logged = false;
                        // Every arm's base from the same frame: tool 1 and tool k.
                        let mut holds = shared.hold.lock().expect("base lock");
                        for (k, hold) in holds.iter_mut().enumerate() {
                            hold.update_robot(
                                t,
                                &bx.tools[0].pose,
                                &bx.tools[k + 1].pose,
                                (k + 2) as u8,
                            );
                        }
                        drop(holds);
                        *shared.base_t_ns.lock().expect("base lock") = t;
                        last_frames = Some(frames);
                    } else if !frozen_logged && t.saturating_sub(last_new_ns) > max_age_ns {
                        frozen_logged = true;
                        tracing::warn!(
                            frame = frames[0],
                            "tracker frame number not advancing: the base pose is stale"
                        );
                    }
                }
                Ok(bx) => tracing::warn!(
                    tools = bx.tools.len(),
                    wanted = tools,
                    "tracker reports fewer tools than arms"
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

/// Sleep for `d`, waking early when `stop` is set (a long backoff must not delay the exit).
fn sleep_unless_stopped(d: Duration, stop: &AtomicBool) {
    let end = std::time::Instant::now() + d;
    while !stop.load(Ordering::Relaxed) {
        let left = end.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
    }
}
