//! The tf tree as `/tf` and `/tf_static` give it: each frame's newest transform from its parent,
//! and the transform between two frames through their common ancestor (`world`, or one of them).

use crate::msg::{TfMessage, TransformStamped};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;

/// One edge of the tree: a frame's pose in its parent frame.
#[derive(Clone, Debug)]
struct Edge {
    parent: String,
    pose: Isometry3<f64>,
    /// CLOCK_MONOTONIC of the transform (its stamp, or its arrival); static edges never age.
    t_ns: u64,
    is_static: bool,
}

/// Why two frames have no transform now.
#[derive(Clone, Debug, PartialEq)]
pub enum TfError {
    /// The frame is not in the tree (no transform names it as child or parent).
    UnknownFrame(String),
    /// Both frames are in the tree but in parts that do not join.
    NotConnected(String, String),
    /// A dynamic transform on the path is older than the limit (child frame, age in ms).
    Stale(String, f64),
    /// A loop in the parent links (a bad publisher).
    Loop(String),
}

impl TfError {
    /// What the error is about, without its changing figures (a stale edge's age): the key of
    /// its one log line, so that an ageing transform is one problem, not one per sample.
    pub fn key(&self) -> String {
        match self {
            TfError::UnknownFrame(x) => format!("unknown frame {x}"),
            TfError::NotConnected(a, b) => format!("not connected {a} {b}"),
            TfError::Stale(x, _) => format!("stale {x}"),
            TfError::Loop(x) => format!("loop {x}"),
        }
    }
}

impl std::fmt::Display for TfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TfError::UnknownFrame(x) => write!(f, "frame {x:?} is not in the tf tree"),
            TfError::NotConnected(a, b) => {
                write!(
                    f,
                    "frames {a:?} and {b:?} have no common parent in the tf tree"
                )
            }
            TfError::Stale(x, ms) => write!(f, "the transform of {x:?} is {ms:.0} ms old"),
            TfError::Loop(x) => write!(f, "the tf tree has a loop through {x:?}"),
        }
    }
}

/// A transform of a TFMessage that cannot be used (its child frame and why).
#[derive(Clone, Debug, PartialEq)]
pub struct Refused {
    pub child: String,
    pub why: &'static str,
}

/// An ancestor frame, the pose of the frame looked up in it, and the first stale edge between.
type Ancestor = (String, Isometry3<f64>, Option<TfError>);

#[derive(Default)]
pub struct TfTree {
    edges: HashMap<String, Edge>,
}

/// A transform as an isometry; None when it is not finite or its quaternion is not a rotation.
pub fn isometry(t: &TransformStamped) -> Option<Isometry3<f64>> {
    let (v, r) = (t.transform.translation, t.transform.rotation);
    let all = [v.x, v.y, v.z, r.x, r.y, r.z, r.w];
    if all.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let q = Quaternion::new(r.w, r.x, r.y, r.z);
    if (q.norm() - 1.0).abs() > 1e-3 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(v.x, v.y, v.z),
        UnitQuaternion::from_quaternion(q),
    ))
}

impl TfTree {
    /// Take the transforms of one message; `t_ns` dates each one by its stamp (the caller's
    /// clock mapping). Returns those refused.
    pub fn insert(
        &mut self,
        msg: &TfMessage,
        is_static: bool,
        mut t_ns: impl FnMut(&TransformStamped) -> u64,
    ) -> Vec<Refused> {
        let mut refused = Vec::new();
        for t in &msg.transforms {
            let child = t.child_frame_id.trim_start_matches('/');
            let parent = t.header.frame_id.trim_start_matches('/');
            if child.is_empty() || parent.is_empty() || child == parent {
                refused.push(Refused {
                    child: child.to_owned(),
                    why: "empty or equal frame ids",
                });
                continue;
            }
            let Some(pose) = isometry(t) else {
                refused.push(Refused {
                    child: child.to_owned(),
                    why: "not finite or not a unit quaternion",
                });
                continue;
            };
            self.edges.insert(
                child.to_owned(),
                Edge {
                    parent: parent.to_owned(),
                    pose,
                    t_ns: t_ns(t),
                    is_static,
                },
            );
        }
        refused
    }

    fn known(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// The ancestors of `frame`, nearest first (itself included, at identity), each with the
    /// pose of `frame` in it and the first stale edge met on the way up.
    fn chain(&self, frame: &str, now_ns: u64, max_age_ns: u64) -> Result<Vec<Ancestor>, TfError> {
        let mut out = vec![(frame.to_owned(), Isometry3::identity(), None)];
        let mut pose = Isometry3::identity();
        let mut cur = frame.to_owned();
        let mut stale: Option<TfError> = None;
        while let Some(e) = self.edges.get(&cur) {
            if out.len() > 64 || out.iter().any(|(f, _, _)| *f == e.parent) {
                return Err(TfError::Loop(cur));
            }
            let age = now_ns.saturating_sub(e.t_ns);
            if !e.is_static && age > max_age_ns && stale.is_none() {
                stale = Some(TfError::Stale(cur.clone(), age as f64 / 1e6));
            }
            pose = e.pose * pose;
            cur = e.parent.clone();
            out.push((cur.clone(), pose, stale.clone()));
        }
        Ok(out)
    }

    /// The pose of frame `b` in frame `a` at `now_ns`, through their nearest common ancestor.
    pub fn lookup(
        &self,
        a: &str,
        b: &str,
        now_ns: u64,
        max_age_ns: u64,
    ) -> Result<Isometry3<f64>, TfError> {
        for f in [a, b] {
            if !self.known(f) {
                return Err(TfError::UnknownFrame(f.to_owned()));
            }
        }
        let ca = self.chain(a, now_ns, max_age_ns)?;
        let cb = self.chain(b, now_ns, max_age_ns)?;
        for (fa, pa, sa) in &ca {
            if let Some((_, pb, sb)) = cb.iter().find(|(fb, _, _)| fb == fa) {
                if let Some(e) = sa.clone().or_else(|| sb.clone()) {
                    return Err(e);
                }
                // pa: a in ancestor; pb: b in ancestor -> b in a.
                return Ok(pa.inverse() * pb);
            }
        }
        Err(TfError::NotConnected(a.to_owned(), b.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Quaternion as Q, Transform, Vector3};

    fn tf(parent: &str, child: &str, xyz: [f64; 3], yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header {
                frame_id: parent.into(),
                ..Default::default()
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 {
                    x: xyz[0],
                    y: xyz[1],
                    z: xyz[2],
                },
                rotation: Q {
                    x: 0.0,
                    y: 0.0,
                    z: (yaw / 2.0).sin(),
                    w: (yaw / 2.0).cos(),
                },
            },
        }
    }

    #[test]
    fn two_bases_join_through_world() {
        let mut tree = TfTree::default();
        let msg = TfMessage {
            transforms: vec![
                tf("world", "arm_1_base_link", [0.0, -0.45, 0.0], 0.0),
                tf(
                    "world",
                    "arm_2_base_link",
                    [0.0, 0.45, 0.0],
                    std::f64::consts::PI,
                ),
            ],
        };
        assert!(tree.insert(&msg, true, |_| 0).is_empty());
        let p = tree
            .lookup("arm_1_base_link", "arm_2_base_link", 1_000_000_000, 1)
            .unwrap();
        assert!((p.translation.vector - nalgebra::Vector3::new(0.0, 0.9, 0.0)).norm() < 1e-12);
        assert!((p.rotation.angle() - std::f64::consts::PI).abs() < 1e-9);
        // One base the parent of the other.
        let mut tree = TfTree::default();
        tree.insert(
            &TfMessage {
                transforms: vec![tf(
                    "arm_1_base_link",
                    "arm_2_base_link",
                    [0.9, 0.0, 0.0],
                    0.0,
                )],
            },
            true,
            |_| 0,
        );
        let p = tree
            .lookup("arm_1_base_link", "arm_2_base_link", 0, 0)
            .unwrap();
        assert!((p.translation.x - 0.9).abs() < 1e-12);
    }

    #[test]
    fn unknown_disjoint_stale_and_bad_transforms_are_named() {
        let mut tree = TfTree::default();
        let refused = tree.insert(
            &TfMessage {
                transforms: vec![
                    tf("world", "arm_1_base_link", [0.0; 3], 0.0),
                    tf("table", "arm_2_base_link", [0.0; 3], 0.0),
                    tf("world", "bad", [f64::NAN, 0.0, 0.0], 0.0),
                ],
            },
            false,
            |_| 1_000,
        );
        assert_eq!(refused.len(), 1);
        assert_eq!(
            tree.lookup("arm_1_base_link", "nowhere", 2_000, 10_000),
            Err(TfError::UnknownFrame("nowhere".into()))
        );
        assert!(matches!(
            tree.lookup("arm_1_base_link", "arm_2_base_link", 2_000, 10_000),
            Err(TfError::NotConnected(..))
        ));
        tree.insert(
            &TfMessage {
                transforms: vec![tf("world", "arm_2_base_link", [0.9, 0.0, 0.0], 0.0)],
            },
            false,
            |_| 1_000,
        );
        assert!(tree
            .lookup("arm_1_base_link", "arm_2_base_link", 2_000, 10_000)
            .is_ok());
        assert!(matches!(
            tree.lookup("arm_1_base_link", "arm_2_base_link", 1_000_000_000, 10_000),
            Err(TfError::Stale(..))
        ));
    }
}
