//! The acquire stage's `ros2` backend: every arm's `sensor_msgs/msg/JointState` (two to four
//! arms; one topic for several, or one per arm), joints matched by name, and every other arm's
//! base pose in arm 1's frame from the tf tree, the config or the NDI tracker (arm k's from
//! tool k relative to tool 1, the kortex backend's [`TrackedBase`]; any mix), combined into
//! ArmState (docs/ros2.md). One arm's silence, bad data or missing base makes that arm invalid
//! (`lost_arms`, so that the FAULT names it), never the others'.
//!
//! Event-driven: [`Ros2Source::next_sample`] waits for JointState and returns a sample as soon as
//! every arm's topic brought a new reading (one message per sample for the usual single
//! `/joint_states` of a dual-arm ros2_kortex launch), or after `idle_publish_ms` without one, so
//! that silence reaches the alert as ageing data (stale, then not served) and never as SAFE.
//!
//! The age of a sample is the kortex backend's rule (docs/hardware.md): its `t_acquired_ns` is
//! the time of its oldest arm reading, each reading dated by its header stamp (mapped from the
//! ROS clock, CLOCK_REALTIME, onto CLOCK_MONOTONIC) or by its arrival; a reading older than
//! `max_age_ms` (the staleness limit, derived from `[alert]`) is not served (its joints NaN,
//! SOURCE_FAULT), and the alert's staleness limit judges the rest.
//!
//! Bad input never passes as valid data: a message with arrays of different lengths, an arm's
//! joints only partly named, a stamp in the future, unset or before boot, or an arm published by
//! two writers at once is refused and that arm has no reading until a good message comes (its
//! joints NaN, SOURCE_FAULT); NaN and out-of-limit positions are served as they are and the
//! sample's own validation flags them. Each problem is logged once when it starts, and once
//! when its arm recovers.

use crate::context::{Context, Qos, Reader, Ros2Error};
use crate::msg::{JointState, TfMessage, TransformStamped};
use crate::tf::{TfError, TfTree};
use crate::time::{date, realtime_ns, Dated};
use clearance_config::stages::ros2::{
    BaseSource, Reliability, Ros2Arm, Ros2Base, Ros2SourceConfig, StampSource,
};
use clearance_hardware::base_pose::BaseInvalid;
use clearance_hardware::kortex::source::{compose_arms, Sourced};
use clearance_hardware::kortex::{ArmReading, ReadingSource};
use clearance_hardware::ndi::tracked_base::{TrackedBase, TrackerConfig, TrackerSetupError};
use clearance_kinematics::BasePose;
use clearance_messages::arm_state::source_error::Device;
use clearance_messages::limits::check_limits;
use clearance_messages::{monotonic_ns, reason, ArmState, RigidTransform, SourceKind, JOINTS};
use rustdds::mio1::{Events, Interest, Poll, Token};
use rustdds::GUID;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// One JointState topic and the arms it may carry.
struct JointTopic {
    name: String,
    reader: Reader<JointState>,
    arms: Vec<usize>,
    fresh: bool,
}

/// The newest reading of one arm and who sent it.
#[derive(Default)]
struct ArmHold {
    /// None: no reading, or the last message about this arm was refused.
    reading: Option<ArmReading>,
    /// The writer of the held reading, and another seen within the window (two publishers).
    writer: Option<(GUID, u64)>,
    other_writer: Option<(GUID, u64)>,
}

/// Problems being reported: each logged when it starts and when it ends (recovery). A problem
/// that comes back within [`QUIET`] of its recovery (a publisher flapping around a limit) is
/// counted, not logged again, so that the log says each problem once, not once per sample.
#[derive(Default)]
struct Problems {
    active: BTreeMap<String, bool>,
    recovered: BTreeMap<String, u64>,
    suppressed: u64,
}

const QUIET: u64 = 10_000_000_000;

impl Problems {
    /// Raise problem `key` (per arm: "arm 1: ..."); logged only when it is new.
    fn raise(&mut self, key: String, message: impl FnOnce() -> String) {
        if self.active.contains_key(&key) {
            return;
        }
        let now = monotonic_ns();
        let quiet = self
            .recovered
            .get(&key)
            .is_some_and(|t| now.saturating_sub(*t) < QUIET);
        if quiet {
            self.suppressed += 1;
        } else {
            tracing::warn!(problem = %key, "ros2 input refused: {}", message());
        }
        self.active.insert(key, !quiet);
    }

    /// Clear the problems `which` selects, logging each recovery that was logged as a problem.
    fn clear(&mut self, which: impl Fn(&str) -> bool) {
        let gone: Vec<String> = self.active.keys().filter(|k| which(k)).cloned().collect();
        let now = monotonic_ns();
        for k in gone {
            if self.active.remove(&k) == Some(true) {
                tracing::info!(problem = %k, "ros2 input recovered");
            }
            self.recovered.insert(k, now);
        }
    }
}

/// Counts of one run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ros2Stats {
    pub messages: u64,
    pub refused: u64,
    pub idle_samples: u64,
    pub tf_messages: u64,
    /// Problems that came back soon after their recovery: counted, not logged again.
    pub repeated_problems: u64,
}

pub struct Ros2Source {
    cfg: Ros2SourceConfig,
    /// The arms, arm 1 first: topic, prefix, base frame, base source.
    plan: Vec<Ros2Arm>,
    /// Each arm's joint names, in joint order.
    names: Vec<Vec<String>>,
    topics: Vec<JointTopic>,
    tf: Option<[Reader<TfMessage>; 2]>,
    tree: TfTree,
    /// Each arm's measured base (base = "fixed"), None for the others.
    fixed_bases: Vec<Option<BasePose>>,
    /// base = "ndi": the tracker thread's pose, stopped and joined on drop.
    tracked: Option<(TrackedBase, Option<JoinHandle<()>>)>,
    stop: Arc<AtomicBool>,
    base_t_ns: u64,
    poll: Poll,
    events: Events,
    arms: Vec<ArmHold>,
    problems: Problems,
    last_sample_ns: u64,
    pub stats: Ros2Stats,
    // Keeps the participant (and its threads) alive as long as the readers.
    ctx: Context,
}

const TF_TOKEN: usize = 100;

/// Why a sample has no base pose: the tf tree's answer or the tracker's.
enum BaseProblem {
    Tf(TfError),
    Tracker(BaseInvalid),
}

impl BaseProblem {
    /// The key of its one log line (without changing figures such as an age).
    fn key(&self) -> String {
        match self {
            BaseProblem::Tf(e) => e.key(),
            BaseProblem::Tracker(BaseInvalid::Stale { .. }) => "tracker stale".into(),
            BaseProblem::Tracker(e) => format!("tracker {e}"),
        }
    }

    fn words(&self, base_frames: &[String]) -> String {
        match self {
            BaseProblem::Tf(e) => format!("{e} (base_frames {base_frames:?})"),
            BaseProblem::Tracker(e) => format!("{e} (NDI tracker)"),
        }
    }
}

fn dds_io(topic: &str, e: std::io::Error) -> Ros2Error {
    Ros2Error::Dds {
        topic: topic.to_owned(),
        what: "register with the poll",
        detail: e.to_string(),
    }
}

impl Ros2Source {
    /// Subscribe on the domain of `ROS_DOMAIN_ID` for the arms of `plan` (arm 1 first:
    /// `clearance_config::stages::ros2::ros2_arms`); `cfg` must have passed its check, its
    /// `max_age_ms` derived from the staleness limit ([`Ros2SourceConfig::with_staleness_limit`]).
    pub fn start(cfg: &Ros2SourceConfig, plan: &[Ros2Arm]) -> Result<Self, Ros2Error> {
        let ctx = Context::from_env()?;
        let qos = match cfg.reliability {
            Reliability::Reliable => Qos::Reliable { depth: cfg.depth },
            Reliability::BestEffort => Qos::BestEffort { depth: cfg.depth },
        };
        let poll = Poll::new().map_err(|e| dds_io("", e))?;
        // One reader per topic, carrying every arm that names it.
        let mut topics: Vec<JointTopic> = Vec::new();
        for (arm, a) in plan.iter().enumerate() {
            if let Some(t) = topics.iter_mut().find(|t| t.name == a.topic) {
                t.arms.push(arm);
                continue;
            }
            let mut reader = ctx.reader::<JointState>(&a.topic, qos)?;
            poll.registry()
                .register(&mut reader, Token(topics.len()), Interest::READABLE)
                .map_err(|e| dds_io(&a.topic, e))?;
            topics.push(JointTopic {
                name: a.topic.clone(),
                reader,
                arms: vec![arm],
                fresh: false,
            });
        }
        let stop = Arc::new(AtomicBool::new(false));
        let mut tracked = None;
        let mut tf = None;
        if plan.iter().any(|a| a.base == Ros2Base::Tf) {
            // /tf as ROS 2 publishes it (reliable, volatile, depth 100), /tf_static latched.
            let mut dynamic = ctx.reader::<TfMessage>("/tf", Qos::Reliable { depth: 100 })?;
            let mut latched = ctx.reader::<TfMessage>("/tf_static", Qos::Latched)?;
            for (k, r) in [&mut dynamic, &mut latched].into_iter().enumerate() {
                poll.registry()
                    .register(r, Token(TF_TOKEN + k), Interest::READABLE)
                    .map_err(|e| dds_io("/tf", e))?;
            }
            tf = Some([dynamic, latched]);
        }
        if plan.iter().any(|a| a.base == Ros2Base::Ndi) {
            let table = cfg.tracker.clone().unwrap_or_default();
            let tracker: TrackerConfig = table
                .try_into()
                .map_err(|e: toml::de::Error| Ros2Error::Tracker(e.message().to_owned()))?;
            let tracker_error = |e: TrackerSetupError| Ros2Error::Tracker(e.to_string());
            // [ros2_source] base = "ndi" is robot 2's of a two-arm file (its tracker may be
            // "fixed"); with [[arms]] (where that key is refused) tool k is arm k's, as on the
            // kortex backend.
            if cfg.base != BaseSource::Ndi {
                tracker.check_arms(plan.len()).map_err(tracker_error)?;
            }
            let started = TrackedBase::start_tools(&tracker, plan.len(), stop.clone())
                .map_err(tracker_error)?;
            tracked = Some(started);
        }
        let fixed_bases = plan
            .iter()
            .map(|a| match &a.base {
                Ros2Base::Fixed(b) => {
                    let [x, y, z] = b.xyz;
                    let [r, p, yaw] = b.rpy;
                    Some(BasePose::from_xyz_rpy(x, y, z, r, p, yaw))
                }
                _ => None,
            })
            .collect();
        tracing::info!(
            domain_id = ctx.domain_id(),
            arms = plan.len(),
            topics = ?topics.iter().map(|t| (t.name.as_str(), &t.arms)).collect::<Vec<_>>(),
            bases = ?plan.iter().map(|a| &a.base).collect::<Vec<_>>(),
            "ros2 source subscribed"
        );
        Ok(Ros2Source {
            cfg: cfg.clone(),
            plan: plan.to_vec(),
            names: plan.iter().map(|a| a.joint_names(&cfg.joints)).collect(),
            topics,
            tf,
            tree: TfTree::default(),
            fixed_bases,
            tracked,
            stop,
            base_t_ns: 0,
            poll,
            events: Events::with_capacity(16),
            arms: plan.iter().map(|_| ArmHold::default()).collect(),
            problems: Problems::default(),
            last_sample_ns: monotonic_ns(),
            stats: Ros2Stats::default(),
            ctx,
        })
    }

    pub fn domain_id(&self) -> u16 {
        self.ctx.domain_id()
    }

    /// Wait for the next sample (module docs) and compose it: the sample for `seq` and where its
    /// data came from, as the kortex backend's [`Sourced`].
    pub fn next_sample(&mut self, seq: u64) -> Result<(ArmState, Sourced), Ros2Error> {
        let idle_ns = self.cfg.idle_publish_ms * 1_000_000;
        loop {
            self.drain();
            let now = monotonic_ns();
            if self.topics.iter().all(|t| t.fresh) {
                break;
            }
            let due = self.last_sample_ns + idle_ns;
            if now >= due {
                self.stats.idle_samples += 1;
                break;
            }
            let wait = Duration::from_nanos(due - now);
            if let Err(e) = self.poll.poll(&mut self.events, Some(wait)) {
                if e.kind() != std::io::ErrorKind::Interrupted {
                    return Err(dds_io("", e));
                }
            }
        }
        for t in &mut self.topics {
            t.fresh = false;
        }
        let now = monotonic_ns();
        self.last_sample_ns = now;
        self.stats.repeated_problems = self.problems.suppressed;
        Ok(self.compose(seq, now))
    }

    /// Take the tf messages waiting, then JointState until every topic brought one: at most one
    /// per topic, so that each message becomes a sample of its own (the rest wait in the reader's
    /// history for the next call).
    fn drain(&mut self) {
        self.drain_tf();
        for k in 0..self.topics.len() {
            while !self.topics[k].fresh {
                let taken = self.topics[k].reader.take_next_sample();
                let sample = match taken {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => {
                        let topic = self.topics[k].name.clone();
                        self.stats.refused += 1;
                        self.problems.raise(format!("{topic}: undecodable"), || {
                            format!("{topic}: a message that is not a sensor_msgs/msg/JointState: {e:?}")
                        });
                        continue;
                    }
                };
                let writer = sample.sample_info().writer_guid();
                let msg = sample.into_value();
                self.on_joint_state(k, &msg, writer);
            }
        }
    }

    fn drain_tf(&mut self) {
        if let Some(readers) = &mut self.tf {
            let real = realtime_ns();
            let mono = monotonic_ns();
            let tolerance = (self.cfg.future_tolerance_ms * 1e6) as u64;
            let mut msgs = Vec::new();
            for (k, r) in readers.iter_mut().enumerate() {
                while let Ok(Some(s)) = r.take_next_sample() {
                    msgs.push((k == 1, s.into_value()));
                }
            }
            for (is_static, m) in msgs {
                self.stats.tf_messages += 1;
                let refused = self.tree.insert(&m, is_static, |t: &TransformStamped| {
                    match date(&t.header.stamp, real, mono, tolerance) {
                        Dated::At(t) => t,
                        // An unset or odd stamp on /tf: as old as can be (stale at once).
                        Dated::Future(_) | Dated::Unset => 0,
                    }
                });
                for r in refused {
                    self.problems.raise(format!("tf {}", r.child), || {
                        format!("tf transform of {:?} refused: {}", r.child, r.why)
                    });
                }
                self.base_t_ns = mono;
            }
        }
    }

    fn on_joint_state(&mut self, topic: usize, msg: &JointState, writer: GUID) {
        self.stats.messages += 1;
        let t_receive = monotonic_ns();
        let name = self.topics[topic].name.clone();
        let n = msg.name.len();
        if msg.position.len() != n || !(msg.velocity.is_empty() || msg.velocity.len() == n) {
            self.refuse_topic(topic, "lengths", || {
                format!(
                    "{name}: arrays of different lengths (name {n}, position {}, velocity {}): message refused",
                    msg.position.len(),
                    msg.velocity.len()
                )
            });
            return;
        }
        let t_data = match self.cfg.stamp {
            StampSource::Arrival => t_receive,
            StampSource::Header => {
                let tolerance = (self.cfg.future_tolerance_ms * 1e6) as u64;
                match date(&msg.header.stamp, realtime_ns(), t_receive, tolerance) {
                    Dated::At(t) => t,
                    Dated::Future(ahead) => {
                        let tolerance_ms = self.cfg.future_tolerance_ms;
                        self.refuse_topic(topic, "future stamp", || {
                            format!(
                                "{name}: header stamp {:.1} ms in the future (tolerance {} ms; are the clocks synchronised?): message refused",
                                ahead as f64 / 1e6,
                                tolerance_ms
                            )
                        });
                        return;
                    }
                    Dated::Unset => {
                        self.refuse_topic(topic, "unset stamp", || {
                            format!("{name}: header stamp {}.{:09} is unset or before this machine booted (set [ros2_source] stamp = \"arrival\" for a publisher that does not stamp): message refused", msg.header.stamp.sec, msg.header.stamp.nanosec)
                        });
                        return;
                    }
                }
            }
        };
        let max_age_ms = self.cfg.max_age_ms();
        let max_age_ns = (max_age_ms * 1e6) as u64;
        let age_ns = t_receive.saturating_sub(t_data);
        if age_ns > max_age_ns {
            self.refuse_topic(topic, "old stamp", || {
                format!(
                    "{name}: header stamp {:.1} ms old on arrival, older than max_age_ms {max_age_ms} (a late publisher, or unsynchronised clocks): message refused",
                    age_ns as f64 / 1e6
                )
            });
            return;
        }
        let window = self.cfg.publisher_window_ms * 1_000_000;
        for arm in self.topics[topic].arms.clone() {
            let idx: Vec<Option<usize>> = self.names[arm]
                .iter()
                .map(|j| msg.name.iter().position(|m| m == j))
                .collect();
            let found = idx.iter().filter(|i| i.is_some()).count();
            if found == 0 {
                continue; // a message about the other arm (or other joints)
            }
            self.topics[topic].fresh = true;
            let label = format!("arm {}", arm + 1);
            if found < JOINTS {
                let missing: Vec<&str> = self.names[arm]
                    .iter()
                    .zip(&idx)
                    .filter(|(_, i)| i.is_none())
                    .map(|(n, _)| n.as_str())
                    .collect();
                self.stats.refused += 1;
                self.arms[arm].reading = None;
                self.problems.raise(format!("{label}: missing joints"), || {
                    format!("{label} on {name}: joints {missing:?} missing from the JointState: arm refused")
                });
                continue;
            }
            // Two writers of one arm: which one is the arm? Refuse both while it lasts.
            let hold = &mut self.arms[arm];
            match hold.writer {
                Some((w, _)) if w != writer => hold.other_writer = Some((w, t_receive)),
                _ => {}
            }
            hold.writer = Some((writer, t_receive));
            let conflict = hold
                .other_writer
                .is_some_and(|(w, t)| w != writer && t_receive.saturating_sub(t) <= window);
            if conflict {
                self.stats.refused += 1;
                hold.reading = None;
                self.problems.raise(format!("{label}: two publishers"), || {
                    format!("{label} on {name}: published by two writers at once (two drivers or a replay beside the robot?): arm refused")
                });
                continue;
            }
            hold.other_writer = None;
            let mut q = [f64::NAN; JOINTS];
            let mut dq = [f64::NAN; JOINTS];
            for (j, i) in idx.iter().enumerate() {
                let i = i.expect("all found");
                q[j] = msg.position[i];
                if !msg.velocity.is_empty() {
                    dq[j] = msg.velocity[i];
                }
            }
            hold.reading = Some(ArmReading {
                q,
                dq,
                frame_id: None,
                jitter_comm_us: [0; JOINTS],
                t_receive_ns: t_receive,
                // The time the data is of: compose_arms judges its age by this.
                t_request_ns: t_data,
                source: ReadingSource::Cyclic,
            });
            let limits = check_limits(&q);
            // NaN and out of limits are two problems (each logged once on its own).
            let limits_key = match &limits {
                Err(clearance_messages::limits::LimitViolation::NotFinite { .. }) => {
                    format!("{label}: not finite")
                }
                _ => format!("{label}: limits"),
            };
            let arm_prefix = format!("{label}: ");
            let topic_prefix = format!("{name}: ");
            let keep = limits.is_err();
            self.problems.clear(|k| {
                (k.starts_with(&arm_prefix) && !(keep && k == limits_key))
                    || k.starts_with(&topic_prefix)
            });
            if let Err(e) = limits {
                // Served as it is: the sample's validation flags it (never SAFE).
                self.problems.raise(limits_key, || {
                    format!("{label} on {name}: {e} (joint names {:?})", self.names[arm])
                });
            }
        }
    }

    /// Refuse a whole message of `topic`: its arms have no reading until a good one.
    fn refuse_topic(&mut self, topic: usize, what: &str, message: impl FnOnce() -> String) {
        self.stats.refused += 1;
        self.topics[topic].fresh = true;
        for arm in self.topics[topic].arms.clone() {
            self.arms[arm].reading = None;
        }
        let key = format!("{}: {what}", self.topics[topic].name);
        self.problems.raise(key, message);
    }

    /// The sample for `seq` at `now_ns` from the held readings and the bases.
    fn compose(&mut self, seq: u64, now_ns: u64) -> (ArmState, Sourced) {
        let n = self.plan.len();
        let mut s = ArmState::empty_of(seq, SourceKind::Ros2, n);
        let readings: Vec<Option<ArmReading>> = self.arms.iter().map(|h| h.reading).collect();
        let max_age_ns = (self.cfg.max_age_ms() * 1e6) as u64;
        let arms = compose_arms(&mut s, &readings, now_ns, max_age_ns);
        for (i, r) in readings.iter().enumerate() {
            let label = format!("arm {}", i + 1);
            match r {
                Some(r) if now_ns.saturating_sub(r.t_request_ns) > max_age_ns => {
                    let age = now_ns.saturating_sub(r.t_request_ns) as f64 / 1e6;
                    self.problems.raise(format!("{label}: silent"), || {
                        format!("{label}: newest JointState is {age:.1} ms old (max_age_ms {}): not served", self.cfg.max_age_ms())
                    });
                }
                None if !self.problems.active.keys().any(|k| {
                    k.starts_with(&format!("{label}: "))
                        || self
                            .topics
                            .iter()
                            .any(|t| t.arms.contains(&i) && k.starts_with(&format!("{}: ", t.name)))
                }) =>
                {
                    // Its own key: "none yet" at start-up recovering must not make a later
                    // silence a repeat (counted, not logged) within the quiet time.
                    self.problems.raise(format!("{label}: no reading"), || {
                        format!(
                            "{label}: no usable JointState with its joints {:?} (none yet, or the last was refused)",
                            self.names[i]
                        )
                    });
                }
                _ => {}
            }
        }
        // Every other arm's base in arm 1's frame; one that fails makes that arm invalid.
        let mut present = true;
        for k in 1..n {
            let base = match &self.plan[k].base {
                Ros2Base::Fixed(_) | Ros2Base::World => {
                    Ok(self.fixed_bases[k].unwrap_or(BasePose::IDENTITY))
                }
                Ros2Base::Ndi => match &self.tracked {
                    Some((tracked, _)) => {
                        // Tool k + 1 relative to tool 1: arm k + 1's own (a hidden tool is
                        // its arm's alone).
                        let (pose, t) = tracked.base_of(k, now_ns);
                        self.base_t_ns = t;
                        s.source_errors = tracked.error_bits() << (8 * Device::Tracker as u32);
                        pose.map_err(BaseProblem::Tracker)
                    }
                    None => Err(BaseProblem::Tracker(BaseInvalid::NoPoseYet)),
                },
                Ros2Base::Tf => {
                    let (a, b) = (&self.plan[0].base_frame, &self.plan[k].base_frame);
                    let max = (self.cfg.tf_max_age_ms * 1e6) as u64;
                    self.tree
                        .lookup(a, b, now_ns, max)
                        .map(|iso| BasePose::from_isometry(&iso))
                        .map_err(BaseProblem::Tf)
                }
            };
            let prefix = format!("base {}: ", k + 1);
            match base {
                Ok(p) => {
                    self.problems.clear(|key| key.starts_with(&prefix));
                    s.bases[k] = RigidTransform::from(p);
                }
                Err(e) => {
                    // Keyed by its reason (not its age): a base that fails otherwise is a new
                    // problem.
                    let key = format!("{prefix}{}", e.key());
                    self.problems
                        .clear(|p| p.starts_with(&prefix) && p != key.as_str());
                    let frames = [
                        self.plan[0].base_frame.clone(),
                        self.plan[k].base_frame.clone(),
                    ];
                    self.problems.raise(key, || {
                        format!("robot {}'s base: {}", k + 1, e.words(&frames))
                    });
                    // The FAULT names the arm whose base is missing; never the last good
                    // pose (NaN, as the kortex backend's).
                    s.lost_arms |= 1 << k;
                    s.bases[k] = RigidTransform {
                        position: [f64::NAN; 3],
                        axes: [[f64::NAN; 3]; 3],
                    };
                    present = false;
                }
            }
        }
        s.t_source_ns = arms.t_receive_ns[0];
        if arms.fault || !present || s.source_errors != 0 {
            s.reason |= reason::SOURCE_FAULT;
        }
        s.validate(present);
        (
            s,
            Sourced {
                t_sources: clearance_messages::SourceTimes {
                    arms: arms.t_receive_ns,
                    base: self.base_t_ns,
                },
                t_data_ns: arms.t_data_ns,
            },
        )
    }
}

impl Drop for Ros2Source {
    /// Stops the tracker thread (base = "ndi") and waits for it.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some((_, Some(thread))) = self.tracked.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(q0: f64, t_ns: u64) -> ArmReading {
        ArmReading {
            q: [q0; JOINTS],
            dq: [0.0; JOINTS],
            frame_id: None,
            jitter_comm_us: [0; JOINTS],
            t_receive_ns: t_ns + 1,
            t_request_ns: t_ns,
            source: ReadingSource::Cyclic,
        }
    }

    #[test]
    fn one_arm_silent_or_missing_is_that_arm_lost_and_the_others_served() {
        let now = 1_000_000_000;
        let max_age = 10_000_000;
        // Three arms, arm 3's newest reading 20 ms old: arm 3 lost, NaN; arms 1 and 2 served.
        let mut s = ArmState::empty_of(1, SourceKind::Ros2, 3);
        let r = [
            Some(reading(0.1, now - 1_000_000)),
            Some(reading(0.2, now - 2_000_000)),
            Some(reading(0.3, now - 20_000_000)),
        ];
        let c = compose_arms(&mut s, &r, now, max_age);
        assert!(c.fault);
        assert_eq!(s.lost_arms, 0b100);
        assert_eq!((s.joints_of(0)[0], s.joints_of(1)[0]), (0.1, 0.2));
        assert!(s.joints_of(2).iter().all(|v| v.is_nan()));
        // The data's time is the oldest reading's, served or not (the sample ages with it).
        assert_eq!(c.t_data_ns, now - 20_000_000);
        assert_eq!(c.t_receive_ns[..3], [now - 999_999, now - 1_999_999, 0]);
        s.validate(true);
        assert_eq!(s.bad_arms, 0b100);
        assert!(!s.is_valid());
        // Four arms, arm 2 without any reading: arm 2 lost; the time is now's.
        let mut s = ArmState::empty_of(1, SourceKind::Ros2, 4);
        let r = [
            Some(reading(0.1, now)),
            None,
            Some(reading(0.3, now)),
            Some(reading(0.4, now)),
        ];
        let c = compose_arms(&mut s, &r, now, max_age);
        assert!(c.fault);
        assert_eq!((s.lost_arms, c.t_data_ns), (0b10, now));
        assert_eq!(s.joints_of(3)[6], 0.4);
        // Every arm fresh: nothing lost, the oldest reading dates the sample.
        let mut s = ArmState::empty_of(1, SourceKind::Ros2, 3);
        let r = [
            Some(reading(0.1, now - 3)),
            Some(reading(0.2, now - 5)),
            Some(reading(0.3, now - 4)),
        ];
        let c = compose_arms(&mut s, &r, now, max_age);
        assert!(!c.fault);
        assert_eq!((s.lost_arms, c.t_data_ns), (0, now - 5));
        s.validate(true);
        assert!(s.is_valid(), "{s:?}");
    }
}
