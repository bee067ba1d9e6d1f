//! Mesh clearance of two to four arms: for every pair of arms the two-arm computation of
//! [`MeshScene::clearance_in_frames`] (the same bounds, scan and queries) on the world-frame body
//! frames, with the minimum over the pairs. The world is arm 1's base frame, as in
//! [`clearance_kinematics::arms`]; each pair's `body_a` and `witness_a` are on its lower arm.
//! Everything on the per-sample path is in fixed arrays sized for [`MAX_ARMS`]: no allocation.
//!
//! Two paths: [`ArmsMeshScene::clearance`] computes every pair (what a per-pair report needs);
//! [`ArmsMeshScene::min_clearance`] only the minimum, culling the pairs that cannot beat the best
//! found so far by a cheap lower bound (the distance between the arms' bounding boxes, then the
//! body capsules), and says so per pair: [`PairMesh::Culled`] with the bound.

use crate::clearance::{body_ends, candidates, scan, BodyEnds, BoundLanes, MAX_BODIES};
use crate::frames::{dh_frames, BodyFrames, BODIES};
use crate::model::{ArmShapes, Bracelet, MeshScene, ToolShape};
use crate::MeshClearance;
use clearance_kinematics::{pair_count, pair_index, ArmsConfig, ArmsError, ArmsScene};
use clearance_kinematics::{MAX_ARMS, MAX_PAIRS, PAIRS};
use nalgebra::{Isometry3, Vector3};
use thiserror::Error;

#[derive(Debug, Error, Clone, Copy, PartialEq, Eq)]
pub enum ArmsMeshError {
    #[error(transparent)]
    Count(#[from] ArmsError),
    /// `arm` is 0-based; the message counts from 1.
    #[error("the body frames of arm {} are not finite", .arm + 1)]
    NotFinite { arm: usize },
}

/// Body frames of every arm in the world frame (the first `count` set).
pub type ArmsFrames = [BodyFrames; MAX_ARMS];

/// The shapes of every arm a scene may hold; a configuration's count says how many are used.
#[derive(Clone, Debug)]
pub struct ArmsMeshScene {
    pub arms: [ArmShapes; MAX_ARMS],
}

impl ArmsMeshScene {
    /// The arms of an N-arm kinematic scene (each arm's instrument, with the capsule radius of
    /// its tool link, as [`MeshScene::from_scene`]) with the given bracelets.
    pub fn from_scene(scene: &ArmsScene, bracelets: [Bracelet; MAX_ARMS]) -> Self {
        ArmsMeshScene {
            arms: std::array::from_fn(|k| {
                let tool = scene.tools[k].map(|t| ToolShape {
                    length: t.length,
                    radius: scene.radii[k].0[7],
                });
                ArmShapes::new(bracelets[k], tool)
            }),
        }
    }

    /// The two-arm scene's arms as arms 1 and 2; arms 3 and 4 as arm 2.
    pub fn from_two(scene: &MeshScene) -> Self {
        let [a, b] = &scene.arms;
        ArmsMeshScene {
            arms: [a.clone(), b.clone(), b.clone(), b.clone()],
        }
    }

    /// The two-arm scene of arms `i` and `j`.
    pub fn pair_scene(&self, i: usize, j: usize) -> MeshScene {
        MeshScene {
            arms: [self.arms[i].clone(), self.arms[j].clone()],
        }
    }

    /// Body frames of every arm of `config` in the world frame: arm 1's at the identity, as
    /// [`MeshScene::clearance`] places it, so that two arms are bit for bit the two-arm scene.
    pub fn frames(config: &ArmsConfig) -> ArmsFrames {
        let mut frames = [[Isometry3::identity(); BODIES]; MAX_ARMS];
        frames[0] = dh_frames(config.joints(0), &Isometry3::identity());
        for (k, f) in frames.iter_mut().enumerate().take(config.count()).skip(1) {
            *f = dh_frames(config.joints(k), &config.base(k).to_isometry());
        }
        frames
    }

    /// Every pair's mesh clearance and the minimum over the pairs; an error names an arm whose
    /// joints or base are not finite (a pair of it has no distance, and no minimum leaves it out).
    pub fn clearance(&self, config: &ArmsConfig) -> Result<ArmsMeshClearance, ArmsMeshError> {
        self.clearance_in_frames(&Self::frames(config)[..config.count()])
    }

    /// [`Self::clearance`] from the world-frame body frames of 2 to [`MAX_ARMS`] arms.
    pub fn clearance_in_frames(
        &self,
        frames: &[BodyFrames],
    ) -> Result<ArmsMeshClearance, ArmsMeshError> {
        let n = check_count(frames)?;
        let placed = self.place(frames);
        let mut out = ArmsMeshClearance::empty(n);
        for (p, &(i, j)) in PAIRS[..pair_count(n)].iter().enumerate() {
            let m = self.pair(&placed, frames, i, j, f64::INFINITY);
            if m.distance < out.min.distance {
                (out.min, out.closest) = (m, p);
            }
            out.pairs[p] = PairMesh::Computed(m);
        }
        Ok(out)
    }

    /// The minimum over the pairs only: the pairs in the order of a cheap lower bound (the
    /// distance between the arms' bounding boxes), each scanned only while its bound is below
    /// the best distance so far and then only for something closer. The minimum, its pair,
    /// bodies and witnesses are [`Self::clearance`]'s (ties between pairs of one distance
    /// aside); a pair that was not the closest may be [`PairMesh::Culled`].
    pub fn min_clearance(&self, config: &ArmsConfig) -> Result<ArmsMeshClearance, ArmsMeshError> {
        self.min_clearance_in_frames(&Self::frames(config)[..config.count()])
    }

    /// [`Self::min_clearance`] from the world-frame body frames of 2 to [`MAX_ARMS`] arms.
    pub fn min_clearance_in_frames(
        &self,
        frames: &[BodyFrames],
    ) -> Result<ArmsMeshClearance, ArmsMeshError> {
        let n = check_count(frames)?;
        let placed = self.place(frames);
        let pairs = pair_count(n);
        let mut bounds = [(f64::INFINITY, 0); MAX_PAIRS];
        for (p, &(i, j)) in PAIRS[..pairs].iter().enumerate() {
            bounds[p] = (placed[i].bbox.distance(&placed[j].bbox), p);
        }
        // Closest boxes first; on equal bounds the lower pair first, as the full path's order.
        bounds[..pairs].sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut out = ArmsMeshClearance::empty(n);
        for &(bound, p) in &bounds[..pairs] {
            let (i, j) = PAIRS[p];
            let limit = out.min.distance;
            if bound >= limit {
                out.pairs[p] = PairMesh::Culled { lower_bound: bound };
                continue;
            }
            let m = self.pair(&placed, frames, i, j, limit);
            if m.distance < limit {
                (out.min, out.closest) = (m, p);
                out.pairs[p] = PairMesh::Computed(m);
            } else {
                // No part pair below the limit: the pair is at least that far apart.
                out.pairs[p] = PairMesh::Culled {
                    lower_bound: m.distance.max(bound),
                };
            }
        }
        Ok(out)
    }

    /// What every pair an arm is in reuses: its body bounds in the world.
    fn place(&self, frames: &[BodyFrames]) -> [Placed; MAX_ARMS] {
        let mut placed = [Placed::EMPTY; MAX_ARMS];
        for ((p, shapes), f) in placed.iter_mut().zip(&self.arms).zip(frames) {
            let bodies = &shapes.bodies;
            let ends = body_ends(bodies, f);
            *p = Placed {
                lanes: Some(BoundLanes::new(bodies, &ends)),
                bbox: BoundingBox::of(bodies.iter().zip(&ends).map(|(b, e)| (e, b.bound.radius))),
                ends,
            };
        }
        placed
    }

    /// The two-arm scan of arms `i < j` below `limit` ([`MeshScene::clearance_in_frames`] with
    /// an infinite limit).
    fn pair(
        &self,
        placed: &[Placed; MAX_ARMS],
        frames: &[BodyFrames],
        i: usize,
        j: usize,
        limit: f64,
    ) -> MeshClearance {
        let (ba, bb) = (&self.arms[i].bodies, &self.arms[j].bodies);
        let lanes = placed[j].lanes.as_ref().expect("placed arm");
        let (mut c, n) = candidates(ba, &placed[i].ends, lanes, bb.len());
        scan(ba, &frames[i], bb, &frames[j], &mut c[..n], limit)
    }
}

/// The arm count, checked, and every frame finite (a NaN would make its pairs' bounds and
/// distances never compare below anything, so the minimum would silently leave the arm out).
fn check_count(frames: &[BodyFrames]) -> Result<usize, ArmsMeshError> {
    if !(2..=MAX_ARMS).contains(&frames.len()) {
        return Err(ArmsError::Count(frames.len()).into());
    }
    for (arm, f) in frames.iter().enumerate() {
        let finite = f.iter().all(|b| {
            b.translation.vector.iter().all(|v| v.is_finite())
                && b.rotation.coords.iter().all(|v| v.is_finite())
        });
        if !finite {
            return Err(ArmsMeshError::NotFinite { arm });
        }
    }
    Ok(frames.len())
}

/// One arm's body bounds in the world frame.
struct Placed {
    ends: BodyEnds,
    lanes: Option<BoundLanes>,
    bbox: BoundingBox,
}

impl Placed {
    const EMPTY: Placed = Placed {
        ends: [[nalgebra::Point3::new(0.0, 0.0, 0.0); 2]; MAX_BODIES],
        lanes: None,
        bbox: BoundingBox::EMPTY,
    };
}

/// An axis-aligned box around every body capsule of an arm (each body's parts lie in its
/// capsule): the signed distance of two boxes bounds the arms' mesh distance from below.
#[derive(Clone, Copy, Debug)]
struct BoundingBox {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl BoundingBox {
    const EMPTY: BoundingBox = BoundingBox {
        lo: Vector3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY),
        hi: Vector3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
    };

    fn of<'a>(capsules: impl Iterator<Item = (&'a [nalgebra::Point3<f64>; 2], f64)>) -> Self {
        let mut b = BoundingBox::EMPTY;
        for (ends, r) in capsules {
            for e in ends {
                b.lo = b.lo.inf(&e.coords.add_scalar(-r));
                b.hi = b.hi.sup(&e.coords.add_scalar(r));
            }
        }
        b
    }

    /// The signed distance between two boxes: apart, the Euclidean gap; overlapping, minus the
    /// overlap along the axis that overlaps least (the boxes' penetration depth, which bounds
    /// that of anything inside them, as the mesh distance is signed).
    fn distance(&self, other: &BoundingBox) -> f64 {
        let gap: [f64; 3] =
            std::array::from_fn(|k| (other.lo[k] - self.hi[k]).max(self.lo[k] - other.hi[k]));
        if gap.iter().all(|g| *g < 0.0) {
            return gap[0].max(gap[1]).max(gap[2]);
        }
        gap.iter().map(|g| g.max(0.0).powi(2)).sum::<f64>().sqrt()
    }
}

/// One pair's mesh clearance, or why it was not computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PairMesh {
    Computed(MeshClearance),
    /// Skipped by the minimum-only path: it could not beat the minimum; its mesh distance is at
    /// least `lower_bound` metres.
    Culled {
        lower_bound: f64,
    },
}

impl PairMesh {
    /// The clearance, when computed.
    pub fn computed(&self) -> Option<&MeshClearance> {
        match self {
            PairMesh::Computed(m) => Some(m),
            PairMesh::Culled { .. } => None,
        }
    }

    /// The pair's distance if computed, else the bound it is known to be at least.
    pub fn lower_bound(&self) -> f64 {
        match self {
            PairMesh::Computed(m) => m.distance,
            PairMesh::Culled { lower_bound } => *lower_bound,
        }
    }
}

/// The mesh clearance of every pair of 2 to [`MAX_ARMS`] arms and the minimum over the pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmsMeshClearance {
    count: usize,
    /// Per pair of [`PAIRS`] (the first `pair_count(count)` are set; the others are
    /// [`MeshClearance::NONE`]): bodies and witnesses in the world frame, `body_a` and
    /// `witness_a` on the pair's lower arm.
    pub pairs: [PairMesh; MAX_PAIRS],
    /// Index into [`PAIRS`] of the closest pair (ties: the lower index on the full path).
    pub closest: usize,
    /// The closest pair's clearance (always computed).
    pub min: MeshClearance,
}

impl ArmsMeshClearance {
    fn empty(count: usize) -> Self {
        ArmsMeshClearance {
            count,
            pairs: [PairMesh::Computed(MeshClearance::NONE); MAX_PAIRS],
            closest: 0,
            min: MeshClearance::NONE,
        }
    }

    pub fn count(&self) -> usize {
        self.count
    }

    pub fn pair_count(&self) -> usize {
        pair_count(self.count)
    }

    /// The pair of arms `i < j` (0-based).
    pub fn pair(&self, i: usize, j: usize) -> &PairMesh {
        assert!(j < self.count, "arm {j} of {}", self.count);
        &self.pairs[pair_index(i, j)]
    }

    /// The smallest mesh distance over all pairs, with its arms (0-based).
    pub fn min(&self) -> (usize, usize, &MeshClearance) {
        let (i, j) = PAIRS[self.closest];
        (i, j, &self.min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_distance() {
        let b = |lo: [f64; 3], hi: [f64; 3]| BoundingBox {
            lo: Vector3::from(lo),
            hi: Vector3::from(hi),
        };
        let a = b([0.0; 3], [1.0; 3]);
        assert_eq!(a.distance(&b([2.0, 0.0, 0.0], [3.0, 1.0, 1.0])), 1.0);
        assert_eq!(a.distance(&b([0.5; 3], [2.0; 3])), -0.5);
        assert_eq!(a.distance(&b([0.5, 0.75, 0.0], [2.0, 2.0, 1.0])), -0.25);
        assert_eq!(a.distance(&b([1.0, 0.0, 0.0], [2.0, 1.0, 1.0])), 0.0);
        assert_eq!(a.distance(&b([4.0, 5.0, 0.0], [5.0, 6.0, 1.0])), 5.0);
    }
}
