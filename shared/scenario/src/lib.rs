//! Deterministic scripted scenarios for the mock backend (config/scenarios/*.toml).
//!
//! A scenario is a start configuration and a list of segments played in order at `rate_hz`
//! (hold, smooth move, sinusoidal sweep, seeded random walk within joint and velocity limits,
//! the paper's ten configurations), optional seeded joint noise, and injected faults (NaN or
//! out-of-range joints, NaN joint velocities, a pause). The published joint velocities are the
//! exact derivatives of the clean trajectory (of each segment's formula; the random walk is
//! piecewise linear between samples and publishes the velocity of the step that led to the
//! sample). [`ScenarioRun`] yields the samples; it is a pure function of
//! the file, so tests compute the expected samples (and alerts) offline from the same code.
//! The acquire stage plays them, clearance-sim-gen3 plays one arm of them over the Kortex
//! protocol, and the supervisor checks a pipeline's scenario at load.

pub mod paper;

use crate::paper::PAPER_CONFIGURATIONS;
use clearance_kinematics::{wrap_angle, BasePose, JOINT_LIMITS};
use clearance_messages::{ArmState, RigidTransform, SourceKind, MAX_ARMS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

/// Joints of a two-arm scenario.
pub const JOINTS2: usize = 14;
/// Joints of the largest scenario (four arms).
pub const MAX_JOINTS: usize = MAX_ARMS * 7;
/// Joint vector of a run: the first `7 x arms` used.
type Q = [f64; MAX_JOINTS];

#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("scenario {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// An arm's base in arm 1's frame: position (m) and roll, pitch, yaw (rad).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl BaseSpec {
    pub fn pose(&self) -> BasePose {
        let [x, y, z] = self.xyz;
        let [r, p, yaw] = self.rpy;
        BasePose::from_xyz_rpy(x, y, z, r, p, yaw)
    }
}

/// One part of the script. Durations in seconds; joint indices 1..7 x arms (arm 1's, then arm
/// 2's, ...).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// Stay where the previous segment ended.
    Hold { duration_s: f64 },
    /// Move smoothly (cosine profile) to `to`.
    Move { to: Vec<f64>, duration_s: f64 },
    /// Add `amplitude_rad * sin(2 pi t / period_s)` to `joints`, starting and ending at rest.
    Sweep {
        joints: Vec<usize>,
        amplitude_rad: f64,
        period_s: f64,
        duration_s: f64,
    },
    /// Seeded random walk of all joints, speed at most `max_velocity` rad/s, limited joints kept
    /// inside 95 % of their range, continuous joints inside [-pi, pi].
    RandomWalk { max_velocity: f64, duration_s: f64 },
    /// The paper's ten configurations in order (wrapped into [-pi, pi)): move to each in
    /// `move_s`, hold it `hold_s`.
    Paper { move_s: f64, hold_s: f64 },
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Joint `joint` is NaN for `count` samples.
    Nan,
    /// Joint `joint` (a limited one: 2, 4, 6, 9, 11, 13) is 0.5 rad beyond its limit.
    OutOfRange,
    /// No sample for `duration_ms` before sample `at_seq` (a silent source).
    Pause,
    /// The velocity of joint `joint` is NaN for `count` samples (the angles stay valid).
    NanVelocity,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    pub at_seq: u64,
    #[serde(default = "one")]
    pub count: u64,
    #[serde(default = "two")]
    pub joint: usize,
    #[serde(default)]
    pub duration_ms: u64,
}

fn one() -> u64 {
    1
}
fn two() -> usize {
    2
}
fn default_rate() -> f64 {
    1000.0
}
fn two_arms() -> usize {
    2
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    #[serde(default)]
    pub seed: u64,
    /// Arms, 2 to 4 (default 2): `start` and every move's `to` hold 7 joints per arm.
    #[serde(default = "two_arms")]
    pub arms: usize,
    /// Arm 2's base in arm 1's frame.
    pub base2: BaseSpec,
    /// Arm 3's base (three or four arms).
    #[serde(default)]
    pub base3: Option<BaseSpec>,
    /// Arm 4's base (four arms).
    #[serde(default)]
    pub base4: Option<BaseSpec>,
    pub start: Vec<f64>,
    /// Uniform noise of +/- this amplitude on every published joint angle (not on velocities).
    #[serde(default)]
    pub noise_rad: f64,
    #[serde(rename = "segment")]
    pub segments: Vec<Segment>,
    #[serde(default, rename = "fault")]
    pub faults: Vec<Fault>,
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and check; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let invalid = |message: String| ScenarioError::Invalid {
            path: path.to_owned(),
            message,
        };
        let s: Scenario = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        s.check().map_err(invalid)?;
        Ok(s)
    }

    fn check(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100_000.0) {
            return Err(format!("rate_hz = {} must be in (0, 100000]", self.rate_hz));
        }
        if self.segments.is_empty() {
            return Err("no [[segment]]".into());
        }
        let finite = |what: &str, v: &[f64]| match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(format!("{what}[{i}] = {} is not finite", v[i])),
            None => Ok(()),
        };
        finite("start", &self.start)?;
        finite("base2.xyz", &self.base2.xyz)?;
        finite("base2.rpy", &self.base2.rpy)?;
        if !(2..=MAX_ARMS).contains(&self.arms) {
            return Err(format!("arms = {} must be 2 to {MAX_ARMS}", self.arms));
        }
        let joints = self.joints();
        for (k, (name, base)) in [("base3", &self.base3), ("base4", &self.base4)]
            .into_iter()
            .enumerate()
        {
            match (k + 3 <= self.arms, base) {
                (true, None) => return Err(format!("arms = {} needs {name}", self.arms)),
                (false, Some(_)) => {
                    return Err(format!("{name} is for arm {}: arms = {}", k + 3, self.arms))
                }
                (_, Some(b)) => {
                    finite(&format!("{name}.xyz"), &b.xyz)?;
                    finite(&format!("{name}.rpy"), &b.rpy)?;
                }
                _ => {}
            }
        }
        if self.start.len() != joints {
            return Err(format!(
                "start has {} joints: {} arms need {joints}",
                self.start.len(),
                self.arms
            ));
        }
        if !(self.noise_rad.is_finite() && self.noise_rad >= 0.0) {
            return Err(format!("noise_rad = {} must be >= 0", self.noise_rad));
        }
        for (i, seg) in self.segments.iter().enumerate() {
            let at = |m: String| format!("segment {} ({seg:?}): {m}", i + 1);
            let positive = |name: &str, v: f64| {
                if v.is_finite() && v > 0.0 {
                    Ok(())
                } else {
                    Err(at(format!("{name} = {v} must be > 0")))
                }
            };
            match seg {
                Segment::Hold { duration_s } => positive("duration_s", *duration_s)?,
                Segment::Move { to, duration_s } => {
                    positive("duration_s", *duration_s)?;
                    finite("to", to).map_err(at)?;
                    if to.len() != joints {
                        return Err(at(format!(
                            "to has {} joints: {} arms need {joints}",
                            to.len(),
                            self.arms
                        )));
                    }
                }
                Segment::Sweep {
                    joints: joints_of,
                    amplitude_rad,
                    period_s,
                    duration_s,
                } => {
                    positive("duration_s", *duration_s)?;
                    positive("period_s", *period_s)?;
                    finite("amplitude_rad", &[*amplitude_rad]).map_err(at)?;
                    if let Some(j) = joints_of.iter().find(|&&j| !(1..=joints).contains(&j)) {
                        return Err(at(format!("joint {j} is not in 1..{joints}")));
                    }
                }
                Segment::RandomWalk {
                    max_velocity,
                    duration_s,
                } => {
                    positive("duration_s", *duration_s)?;
                    positive("max_velocity", *max_velocity)?;
                }
                Segment::Paper { move_s, hold_s } => {
                    positive("move_s", *move_s)?;
                    positive("hold_s", *hold_s)?;
                }
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            let at = |m: String| format!("fault {} ({f:?}): {m}", i + 1);
            if f.at_seq == 0 {
                return Err(at("at_seq starts at 1".into()));
            }
            if !(1..=joints).contains(&f.joint) {
                return Err(at(format!("joint {} is not in 1..{joints}", f.joint)));
            }
            if f.kind == FaultKind::OutOfRange && JOINT_LIMITS[(f.joint - 1) % 7].is_none() {
                return Err(at(format!(
                    "joint {} is continuous; out_of_range needs 2, 4, 6, 9, 11 or 13",
                    f.joint
                )));
            }
            if f.kind == FaultKind::Pause && f.duration_ms == 0 {
                return Err(at("pause needs duration_ms > 0".into()));
            }
        }
        Ok(())
    }

    /// The segments with `paper` expanded into moves and holds.
    fn expanded(&self) -> Vec<Segment> {
        let mut out = Vec::new();
        for seg in &self.segments {
            match seg {
                Segment::Paper { move_s, hold_s } => {
                    for conf in PAPER_CONFIGURATIONS {
                        // The paper's pairs on arms 1 and 2; further arms hold where they are.
                        let mut to = conf.map(wrap_angle).to_vec();
                        to.resize(self.joints(), f64::NAN);
                        out.push(Segment::Move {
                            to,
                            duration_s: *move_s,
                        });
                        out.push(Segment::Hold {
                            duration_s: *hold_s,
                        });
                    }
                }
                other => out.push(other.clone()),
            }
        }
        out
    }

    fn samples(&self, duration_s: f64) -> u64 {
        ((duration_s * self.rate_hz).round() as u64).max(1)
    }

    /// Joints of every arm: 7 x `arms`.
    pub fn joints(&self) -> usize {
        7 * self.arms
    }

    /// Every arm's base in arm 1's frame (arm 1's the identity; the first `arms` set).
    pub fn bases(&self) -> [RigidTransform; MAX_ARMS] {
        let mut out = [RigidTransform::IDENTITY; MAX_ARMS];
        out[1] = RigidTransform::from(self.base2.pose());
        for (k, b) in [(2, &self.base3), (3, &self.base4)] {
            if let Some(b) = b {
                out[k] = RigidTransform::from(b.pose());
            }
        }
        out
    }

    /// Number of samples of one run.
    pub fn len(&self) -> u64 {
        self.expanded()
            .iter()
            .map(|s| self.samples(duration(s)))
            .sum()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.rate_hz)
    }

    /// Play the scenario; the first sample gets `first_seq` (1 for a fresh source).
    pub fn run(&self, first_seq: u64) -> ScenarioRun {
        ScenarioRun::new(self, first_seq)
    }

    /// The pause to make before sample `seq` (of a run that started at seq 1).
    pub fn pause_before(&self, seq: u64) -> Option<Duration> {
        self.faults
            .iter()
            .find(|f| f.kind == FaultKind::Pause && f.at_seq == seq)
            .map(|f| Duration::from_millis(f.duration_ms))
    }
}

fn duration(s: &Segment) -> f64 {
    match s {
        Segment::Hold { duration_s }
        | Segment::Move { duration_s, .. }
        | Segment::Sweep { duration_s, .. }
        | Segment::RandomWalk { duration_s, .. } => *duration_s,
        Segment::Paper { .. } => unreachable!("expanded before use"),
    }
}

/// Bound of joint `j` (0-based) for the random walk.
fn walk_bound(j: usize) -> f64 {
    JOINT_LIMITS[j % 7].map_or(PI, |l| 0.95 * l)
}

/// Which of a scenario's arms a pipeline's arms play (`[[arms]] mock_arm`), and the bases set
/// in the config (`base = "fixed"`) instead of the scenario's: the mock backend's samples for a
/// pipeline of `count` arms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmMap {
    count: usize,
    /// Scenario arm (0-based) of each pipeline arm.
    from: [usize; MAX_ARMS],
    /// Every pipeline arm's base in its arm 1's frame.
    bases: [RigidTransform; MAX_ARMS],
    identity: bool,
}

impl ArmMap {
    /// The map of `mock_arms` (1-based scenario arm per pipeline arm, 2 to 4 of them) with the
    /// `fixed` bases (per pipeline arm; arm 1's is ignored: it is the world), checked against
    /// the scenario: an error names the arm it cannot play.
    pub fn new(
        scenario: &Scenario,
        mock_arms: &[usize],
        fixed: &[Option<BasePose>],
    ) -> Result<Self, String> {
        let count = mock_arms.len();
        if !(2..=MAX_ARMS).contains(&count) {
            return Err(format!("{count} arms: a pipeline carries 2 to {MAX_ARMS}"));
        }
        let mut from = [0; MAX_ARMS];
        for (k, &m) in mock_arms.iter().enumerate() {
            if !(1..=scenario.arms).contains(&m) {
                return Err(format!(
                    "arm {} plays scenario arm {m}, but scenario {:?} has {} arms",
                    k + 1,
                    scenario.name,
                    scenario.arms
                ));
            }
            from[k] = m - 1;
        }
        let world = scenario.bases();
        let origin = BasePose::from(world[from[0]]).to_isometry().inverse();
        let mut bases = [RigidTransform::IDENTITY; MAX_ARMS];
        for k in 1..count {
            bases[k] = match fixed.get(k).copied().flatten() {
                Some(b) => RigidTransform::from(b),
                None => {
                    let b = BasePose::from(world[from[k]]).to_isometry();
                    RigidTransform::from(BasePose::from_isometry(&(origin * b)))
                }
            };
        }
        let identity = count == scenario.arms
            && (0..count).all(|k| from[k] == k)
            && fixed.iter().skip(1).all(Option::is_none);
        Ok(ArmMap {
            count,
            from,
            bases,
            identity,
        })
    }

    /// The scenario's arms as they are (a file without `[[arms]]`: the scenario must then have
    /// two).
    pub fn all(scenario: &Scenario) -> Self {
        let mut from = [0; MAX_ARMS];
        for (k, f) in from.iter_mut().enumerate() {
            *f = k;
        }
        ArmMap {
            count: scenario.arms,
            from,
            bases: scenario.bases(),
            identity: true,
        }
    }

    pub fn count(&self) -> usize {
        self.count
    }

    /// The pipeline's sample of a scenario sample (validated again).
    pub fn apply(&self, s: &ArmState) -> ArmState {
        if self.identity {
            return *s;
        }
        let mut out = *s;
        out.arm_count = self.count as u8;
        out.q = [f64::NAN; MAX_JOINTS];
        out.dq = [f64::NAN; MAX_JOINTS];
        for k in 0..self.count {
            let (dst, src) = (7 * k..7 * k + 7, 7 * self.from[k]..7 * self.from[k] + 7);
            out.q[dst.clone()].copy_from_slice(&s.q[src.clone()]);
            out.dq[dst].copy_from_slice(&s.dq[src]);
        }
        out.bases = self.bases;
        out.validate(true);
        out
    }
}

/// The samples of one run of a scenario, in order.
pub struct ScenarioRun {
    segments: Vec<Segment>,
    rate_hz: f64,
    arms: usize,
    bases: [RigidTransform; MAX_ARMS],
    noise_rad: f64,
    faults: Vec<Fault>,
    first_seq: u64,
    seq: u64,
    seg: usize,
    k: u64,
    n: u64,
    seg_start: Q,
    q: Q,
    velocity: Q,
    walk_rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
}

impl ScenarioRun {
    fn new(s: &Scenario, first_seq: u64) -> Self {
        let segments = s.expanded();
        let n = s.samples(duration(&segments[0]));
        let mut start = [0.0; MAX_JOINTS];
        start[..s.joints()].copy_from_slice(&s.start);
        ScenarioRun {
            rate_hz: s.rate_hz,
            arms: s.arms,
            bases: s.bases(),
            noise_rad: s.noise_rad,
            faults: s.faults.clone(),
            first_seq,
            seq: first_seq,
            seg: 0,
            k: 0,
            n,
            seg_start: start,
            q: start,
            velocity: [0.0; MAX_JOINTS],
            walk_rng: ChaCha8Rng::seed_from_u64(s.seed),
            noise_rng: ChaCha8Rng::seed_from_u64(s.seed ^ 0x006e_6f69_7365),
            segments,
        }
    }

    /// Clean joint angles of the current sample of the current segment and their exact time
    /// derivatives (rad/s).
    fn step(&mut self) -> (Q, Q) {
        let joints = 7 * self.arms;
        let dt = 1.0 / self.rate_hz;
        let s = (self.k + 1) as f64 / self.n as f64;
        match &self.segments[self.seg] {
            Segment::Hold { .. } => (self.seg_start, [0.0; MAX_JOINTS]),
            Segment::Move { to, .. } => {
                // w(s) = (1 - cos(pi s)) / 2 over the segment's n samples, s = (k + 1) / n.
                let w = 0.5 - 0.5 * (PI * s).cos();
                let dw_dt = 0.5 * PI * (PI * s).sin() * self.rate_hz / self.n as f64;
                // A NaN target (the paper's moves of arms 3 and 4) holds that joint.
                let delta: Q = std::array::from_fn(|j| {
                    to.get(j)
                        .filter(|t| t.is_finite())
                        .map_or(0.0, |t| t - self.seg_start[j])
                });
                (
                    std::array::from_fn(|j| self.seg_start[j] + delta[j] * w),
                    std::array::from_fn(|j| delta[j] * dw_dt),
                )
            }
            Segment::Sweep {
                joints,
                amplitude_rad,
                period_s,
                ..
            } => {
                let t = (self.k + 1) as f64 * dt;
                let omega = 2.0 * PI / period_s;
                let mut q = self.seg_start;
                let mut dq = [0.0; MAX_JOINTS];
                for &j in joints {
                    q[j - 1] += amplitude_rad * (omega * t).sin();
                    dq[j - 1] += amplitude_rad * omega * (omega * t).cos();
                }
                (q, dq)
            }
            Segment::RandomWalk { max_velocity, .. } => {
                let vmax = *max_velocity;
                let mut q = self.q;
                let mut dq = [0.0; MAX_JOINTS];
                for (j, qj) in q.iter_mut().enumerate().take(joints) {
                    let dv = self.walk_rng.gen_range(-1.0..=1.0) * vmax * 0.02;
                    let mut v = (self.velocity[j] + dv).clamp(-vmax, vmax);
                    let bound = walk_bound(j);
                    let mut next = *qj + v * dt;
                    if next.abs() > bound {
                        v = -v;
                        next = *qj + v * dt;
                    }
                    self.velocity[j] = v;
                    let next = next.clamp(-bound, bound);
                    // Linear between samples: the velocity of the step actually taken.
                    dq[j] = (next - *qj) * self.rate_hz;
                    *qj = next;
                }
                (q, dq)
            }
            Segment::Paper { .. } => unreachable!("expanded before use"),
        }
    }

    fn apply_faults(&self, seq: u64, q: &mut Q, dq: &mut Q) {
        let rel = seq - self.first_seq + 1;
        for f in &self.faults {
            if rel < f.at_seq || rel >= f.at_seq + f.count {
                continue;
            }
            let j = f.joint - 1;
            match f.kind {
                FaultKind::Nan => q[j] = f64::NAN,
                FaultKind::OutOfRange => {
                    q[j] = JOINT_LIMITS[j % 7].expect("checked at load") + 0.5;
                }
                FaultKind::NanVelocity => dq[j] = f64::NAN,
                FaultKind::Pause => {}
            }
        }
    }
}

impl Iterator for ScenarioRun {
    type Item = ArmState;

    fn next(&mut self) -> Option<ArmState> {
        if self.seg >= self.segments.len() {
            return None;
        }
        let (clean, mut dq) = self.step();
        self.q = clean;
        let mut state = ArmState::empty_of(self.seq, SourceKind::Mock, self.arms);
        state.bases = self.bases;
        let mut q = clean;
        if self.noise_rad > 0.0 {
            for v in q.iter_mut().take(7 * self.arms) {
                *v += self.noise_rng.gen_range(-self.noise_rad..=self.noise_rad);
            }
        }
        self.apply_faults(self.seq, &mut q, &mut dq);
        // The scenario's arms only: the slots past them stay NaN, as every source leaves them.
        let used = 7 * self.arms;
        state.q[..used].copy_from_slice(&q[..used]);
        state.dq[..used].copy_from_slice(&dq[..used]);
        state.validate(true);

        self.seq += 1;
        self.k += 1;
        if self.k == self.n {
            self.seg += 1;
            self.k = 0;
            self.seg_start = self.q;
            if let Some(next) = self.segments.get(self.seg) {
                self.n = ((duration(next) * self.rate_hz).round() as u64).max(1);
            }
        }
        Some(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_messages::reason;

    const TEXT: &str = r#"
name = "t"
rate_hz = 100
seed = 7
base2 = { xyz = [1.2, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }
start = [0,0,0,0,0,0,0, 0,0,0,0,0,0,0]
[[segment]]
kind = "move"
to = [0,1,0,0,0,0,0, 0,1,0,0,0,0,0]
duration_s = 1.0
[[segment]]
kind = "hold"
duration_s = 0.5
[[segment]]
kind = "random_walk"
max_velocity = 1.0
duration_s = 2.0
[[fault]]
kind = "nan"
at_seq = 10
count = 2
joint = 3
[[fault]]
kind = "out_of_range"
at_seq = 20
joint = 13
[[fault]]
kind = "pause"
at_seq = 30
duration_ms = 250
"#;

    fn scenario() -> Scenario {
        Scenario::parse(TEXT, Path::new("t.toml")).unwrap()
    }

    #[test]
    fn deterministic_lengths_moves_and_faults() {
        let s = scenario();
        assert_eq!(s.len(), 100 + 50 + 200);
        let a: Vec<ArmState> = s.run(1).collect();
        let b: Vec<ArmState> = s.run(1).collect();
        assert_eq!(a.len(), 350);
        // Bitwise identical (NaN != NaN, so compare bits).
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.q.map(f64::to_bits), y.q.map(f64::to_bits));
        }
        assert_eq!(a[0].seq, 1);
        assert!(a.windows(2).all(|w| w[1].seq == w[0].seq + 1));
        // The move ends exactly at its target, the hold stays there.
        assert!((a[99].q[1] - 1.0).abs() < 1e-12 && (a[149].q[8] - 1.0).abs() < 1e-12);
        assert!(a[50].dq[1] > 0.0 && a[120].dq[1] == 0.0);
        // Faults at their seq only.
        assert!(a[8].is_valid());
        assert!(!a[9].is_valid() && !a[10].is_valid() && a[11].is_valid());
        assert_eq!(a[9].reason, reason::JOINTS_NOT_FINITE);
        assert_eq!(a[19].reason, reason::JOINTS_OUT_OF_LIMITS);
        assert_eq!(s.pause_before(30), Some(Duration::from_millis(250)));
        assert_eq!(s.pause_before(31), None);
        // The walk stays within limits and the velocity bound.
        for w in a[150..].windows(2) {
            assert!(w[1].is_valid());
            for j in 0..14 {
                assert!((w[1].q[j] - w[0].q[j]).abs() <= 1.0 / 100.0 + 1e-12);
            }
        }
        // A later run continues the seq.
        assert_eq!(s.run(351).next().unwrap().seq, 351);
    }

    /// Moves and sweeps at 10 kHz: the published velocity is the derivative of the published
    /// angles (central difference of the neighbouring samples, exact to O(dt^2)); the random
    /// walk publishes exactly the slope of its last step.
    #[test]
    fn velocities_are_the_derivatives_of_the_trajectory() {
        let text = r#"
name = "d"
rate_hz = 10000
seed = 3
base2 = { xyz = [1.2, 0.0, 0.0] }
start = [0,0.2,0,0,0,0,0, 0,0.2,0,0,0,0,0]
[[segment]]
kind = "move"
to = [0.5,0.75,-0.3,0.2,0,0.1,0, 0,0.75,0,-0.4,0,0,0.9]
duration_s = 1.0
[[segment]]
kind = "sweep"
joints = [1, 4, 12]
amplitude_rad = 0.3
period_s = 0.5
duration_s = 1.0
[[segment]]
kind = "random_walk"
max_velocity = 0.8
duration_s = 0.5
[[segment]]
kind = "hold"
duration_s = 0.1
[[fault]]
kind = "nan_velocity"
at_seq = 100
count = 3
joint = 9
"#;
        let s = Scenario::parse(text, Path::new("d.toml")).unwrap();
        let a: Vec<ArmState> = s.run(1).collect();
        let rate = 10_000.0;
        let mut checked = 0;
        for k in 1..20_000 - 1 {
            // Within one segment (the move is samples 0..10000, the sweep 10000..20000).
            if k == 9_999 || k == 10_000 || (97..=104).contains(&k) {
                continue;
            }
            for j in 0..14 {
                let fd = (a[k + 1].q[j] - a[k - 1].q[j]) * rate / 2.0;
                assert!(
                    (fd - a[k].dq[j]).abs() < 1e-5,
                    "sample {k} joint {j}: {} vs {fd}",
                    a[k].dq[j]
                );
            }
            checked += 1;
        }
        assert!(checked > 19_000);
        for k in 20_000..25_000 {
            for j in 0..14 {
                assert_eq!(a[k].dq[j], (a[k].q[j] - a[k - 1].q[j]) * rate);
            }
        }
        assert!(
            a[25_050].dq[..14].iter().all(|v| *v == 0.0),
            "a hold is at rest"
        );
        // The velocity fault: NaN velocity, valid angles, VELOCITIES_INVALID only.
        assert!(a[99].dq[8].is_nan() && a[101].dq[8].is_nan() && !a[102].dq[8].is_nan());
        assert!(a[99].is_valid());
        assert_eq!(a[99].reason, reason::VELOCITIES_INVALID);
    }

    #[test]
    fn errors_name_the_problem() {
        let bad = TEXT.replace("joint = 13", "joint = 12");
        let e = Scenario::parse(&bad, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.toml") && e.contains("joint 12 is continuous"),
            "{e}"
        );
        let bad = TEXT.replace("duration_s = 0.5", "duration_s = -1");
        let e = Scenario::parse(&bad, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("segment 2") && e.contains("duration_s = -1"),
            "{e}"
        );
        let bad = TEXT.replace("kind = \"hold\"", "kind = \"jump\"");
        let e = Scenario::parse(&bad, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("jump"), "{e}");
    }

    #[test]
    fn noise_is_seeded_and_bounded() {
        let text = TEXT.replace("seed = 7", "seed = 7\nnoise_rad = 0.01");
        let s = Scenario::parse(&text, Path::new("n.toml")).unwrap();
        let clean: Vec<ArmState> = scenario().run(1).take(100).collect();
        let noisy: Vec<ArmState> = s.run(1).take(100).collect();
        let again: Vec<ArmState> = s.run(1).take(100).collect();
        let mut differs = false;
        for ((c, n), a) in clean.iter().zip(&noisy).zip(&again) {
            for j in [0, 1, 4, 8] {
                assert!((c.q[j] - n.q[j]).abs() <= 0.01);
                differs |= c.q[j] != n.q[j];
            }
            assert_eq!(n.q[1].to_bits(), a.q[1].to_bits());
        }
        assert!(differs);
    }

    #[test]
    fn three_arms_play_and_map() {
        let text = r#"
name = "three"
rate_hz = 100
arms = 3
base2 = { xyz = [1.2, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }
base3 = { xyz = [1.2, 1.2, 0.0], rpy = [0.0, 0.0, -1.5707963267948966] }
start = [0,0.2,0,0,0,0,0, 0,0.2,0,0,0,0,0, 0,0.2,0,0,0,0,0]
[[segment]]
kind = "move"
to = [0,0.2,0,0,0,0,0, 0,0.2,0,0,0,0,0, 0,0.7,0,0,0,0,0]
duration_s = 1.0
[[fault]]
kind = "nan"
at_seq = 10
joint = 17
"#;
        let s = Scenario::parse(text, Path::new("3.toml")).unwrap();
        let a: Vec<ArmState> = s.run(1).collect();
        assert_eq!(a[0].arms(), 3);
        assert!((a[99].q[15] - 0.7).abs() < 1e-12 && a[50].dq[15] > 0.0);
        assert_eq!(a[0].bases[2].position, [1.2, 1.2, 0.0]);
        assert!(a[0].is_valid() && !a[9].is_valid());
        assert_eq!(a[9].bad_arms, 0b100, "arm 3's NaN names arm 3");
        // Arm 4's slots, unused, are NaN as every other source leaves them (never zeros).
        assert!(a[0].q[21..]
            .iter()
            .chain(&a[0].dq[21..])
            .all(|v| v.is_nan()));
        // Arms 1 and 3 as a two-arm pipeline: arm 3's base seen from arm 1, its joints.
        let map = ArmMap::new(&s, &[1, 3], &[None, None]).unwrap();
        let two = map.apply(&a[99]);
        assert_eq!(two.arms(), 2);
        assert_eq!(two.q2(), a[99].joints_of(2));
        assert!(two.q[14..].iter().all(|v| v.is_nan()), "unused slots NaN");
        assert_eq!(two.bases[1].position, [1.2, 1.2, 0.0]);
        // Arms 2 and 3: arm 3's base in arm 2's frame (arm 2 faces -x: (1.2, 1.2) is 1.2 m to
        // its right).
        let map = ArmMap::new(&s, &[2, 3], &[None, None]).unwrap();
        let p = map.apply(&a[0]).bases[1].position;
        assert!(p[0].abs() < 1e-12 && (p[1] + 1.2).abs() < 1e-12, "{p:?}");
        let fixed = BasePose::from_xyz_yaw(0.0, 2.0, 0.0, 0.0);
        let map = ArmMap::new(&s, &[1, 2, 3], &[None, None, Some(fixed)]).unwrap();
        assert_eq!(map.apply(&a[0]).bases[2].position, [0.0, 2.0, 0.0]);
        let e = ArmMap::new(&s, &[1, 2, 3, 4], &[]).unwrap_err();
        assert!(
            e.contains("arm 4 plays scenario arm 4") && e.contains("has 3 arms"),
            "{e}"
        );
        // Errors: the joints of the arm count, every base, joint indices within the arms.
        for (from, to, want) in [
            ("arms = 3", "arms = 5", "arms = 5 must be 2 to 4"),
            ("base3 = {", "base5 = {", "unknown field `base5`"),
            ("arms = 3\n", "arms = 4\n", "arms = 4 needs base4"),
            (
                ", 0,0.7,0,0,0,0,0]",
                "]",
                "to has 14 joints: 3 arms need 21",
            ),
            ("joint = 17", "joint = 22", "joint 22 is not in 1..21"),
        ] {
            let e = Scenario::parse(&text.replace(from, to), Path::new("3.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{from} -> {to}: {e}");
        }
    }
}
