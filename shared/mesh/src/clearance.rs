//! Mesh clearance between the two arms: the smallest signed distance over pairs of convex parts
//! (GJK for separated parts, EPA's penetration depth, negative, for overlapping ones), with the
//! closest bodies and witness points. The parts' enclosing capsules bound every pair from below;
//! pairs are tried in the order of their bounds and the scan stops at the first bound that is not
//! below the best distance found, so a configuration costs one to a few exact queries.

use crate::frames::{dh_frames, BodyFrames};
use crate::gjk::{signed_distance, Outcome};
use crate::model::{BodyShape, MeshScene, Part, PartShape};
use clearance_geometry::segment::{closest_params_prepared, PreparedSegment};
use clearance_geometry::{closest_points, Lanes, Real, SegmentClosest};
use clearance_kinematics::{BasePose, JOINTS};
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::shape::SupportMap;
use std::array::from_fn;

/// Most bodies per arm: eight and an instrument.
pub const MAX_BODIES: usize = 9;

/// The mesh clearance of one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshClearance {
    /// Metres, surface to surface; negative when two parts overlap (the penetration depth).
    pub distance: f64,
    /// Closest body of the first arm: 0 = base .. 7 = bracelet, 8 = tool.
    pub body_a: u8,
    /// Closest body of the second arm.
    pub body_b: u8,
    /// The closest points, in robot 1's base frame.
    pub witness_a: Point3<f64>,
    pub witness_b: Point3<f64>,
    /// Exact (GJK/EPA) pair queries this configuration needed.
    pub exact_queries: u8,
}

impl MeshClearance {
    /// The same result with another query count (results compare equal across code paths).
    pub fn with_queries(mut self, exact_queries: u8) -> Self {
        self.exact_queries = exact_queries;
        self
    }

    /// Nothing found (yet): no bodies, infinitely far.
    pub const NONE: MeshClearance = MeshClearance {
        distance: f64::INFINITY,
        body_a: 0,
        body_b: 0,
        witness_a: Point3::new(0.0, 0.0, 0.0),
        witness_b: Point3::new(0.0, 0.0, 0.0),
        exact_queries: 0,
    };
}

/// A pair of bodies and the capsule lower bound of their distance.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Candidate {
    /// Metres; the pair of bodies is no closer than this.
    pub(crate) bound: f64,
    a: u8,
    b: u8,
}

impl MeshScene {
    /// Mesh clearance of both arms at joint angles `q1`, `q2` with robot 2's base at `base2`.
    pub fn clearance(
        &self,
        q1: &[f64; JOINTS],
        q2: &[f64; JOINTS],
        base2: &BasePose,
    ) -> MeshClearance {
        let fa = dh_frames(q1, &Isometry3::identity());
        let fb = dh_frames(q2, &base2.to_isometry());
        self.clearance_in_frames(&fa, &fb)
    }

    /// Mesh clearance from the body frames of both arms.
    pub fn clearance_in_frames(&self, fa: &BodyFrames, fb: &BodyFrames) -> MeshClearance {
        let (ba, bb) = (&self.arms[0].bodies, &self.arms[1].bodies);
        let ea = body_ends(ba, fa);
        let lb = BoundLanes::new(bb, &body_ends(bb, fb));
        let (mut candidates, n) = candidates(ba, &ea, &lb, bb.len());
        scan(ba, fa, bb, fb, &mut candidates[..n], f64::INFINITY)
    }

    /// The same minimum without bounds or culling: every pair of parts queried (the reference
    /// for tests).
    pub fn clearance_all_pairs(&self, fa: &BodyFrames, fb: &BodyFrames) -> MeshClearance {
        let mut best = MeshClearance::NONE;
        for a in &self.arms[0].bodies {
            for b in &self.arms[1].bodies {
                for pa in &a.parts {
                    for pb in &b.parts {
                        best.exact_queries = best.exact_queries.saturating_add(1);
                        let (d, wa, wb) =
                            part_distance(pa, &fa[a.frame()], pb, &fb[b.frame()], f64::MAX)
                                .expect("no prediction limit");
                        if d < best.distance {
                            best = MeshClearance {
                                distance: d,
                                body_a: a.body,
                                body_b: b.body,
                                witness_a: wa,
                                witness_b: wb,
                                exact_queries: best.exact_queries,
                            };
                        }
                    }
                }
            }
        }
        best
    }
}

/// World-frame ends of every body's bound axis (the first `bodies.len()` set).
pub(crate) type BodyEnds = [[Point3<f64>; 2]; MAX_BODIES];

pub(crate) fn body_ends(bodies: &[BodyShape], frames: &BodyFrames) -> BodyEnds {
    let mut out = [[Point3::origin(); 2]; MAX_BODIES];
    for (o, b) in out.iter_mut().zip(bodies) {
        let f = &frames[b.frame()];
        *o = [f * b.bound.a, f * b.bound.b];
    }
    out
}

/// An arm's body bound axes side by side in SIMD lanes (the segment routine of the capsule
/// distance), padded by repeating the last body: the other arm of a pair is tested against it
/// one body at a time.
pub(crate) struct BoundLanes {
    segments: PreparedSegment<Lanes<MAX_BODIES>>,
    radii: Lanes<MAX_BODIES>,
}

impl BoundLanes {
    pub(crate) fn new(bodies: &[BodyShape], ends: &BodyEnds) -> Self {
        let last = bodies.len() - 1;
        let lane_point = |end: usize| {
            [0, 1, 2].map(|c| Lanes::<MAX_BODIES>(from_fn(|l| ends[l.min(last)][end][c])))
        };
        BoundLanes {
            segments: PreparedSegment::new(lane_point(0), lane_point(1)),
            radii: Lanes(from_fn(|l| bodies[l.min(last)].bound.radius)),
        }
    }
}

/// Every body pair's capsule lower bound (the first `n` of the array, body `a` of the first
/// arm, `b` of the second).
pub(crate) fn candidates(
    ba: &[BodyShape],
    ea: &BodyEnds,
    lb: &BoundLanes,
    nb: usize,
) -> ([Candidate; MAX_BODIES * MAX_BODIES], usize) {
    let splat = |p: &Point3<f64>| [p.x, p.y, p.z].map(Lanes::splat);
    let mut candidates = [Candidate::default(); MAX_BODIES * MAX_BODIES];
    let mut n = 0;
    for (i, a) in ba.iter().enumerate() {
        let sa = PreparedSegment::new(splat(&ea[i][0]), splat(&ea[i][1]));
        let bound = closest_params_prepared(&sa, &lb.segments).2.sqrt()
            - lb.radii
            - Lanes::splat(a.bound.radius);
        for j in 0..nb {
            candidates[n] = Candidate {
                bound: bound.0[j],
                a: i as u8,
                b: j as u8,
            };
            n += 1;
        }
    }
    (candidates, n)
}

/// The smallest distance below `limit` over the body pairs `candidates` (shuffled): the pairs in
/// the order of their bounds, taken one at a time (a configuration needs a few: cheaper than
/// sorting all 81), until a bound is not below the best found. Nothing below `limit`: the
/// result's distance is `limit` (and the pair is no closer than that).
pub(crate) fn scan(
    ba: &[BodyShape],
    fa: &BodyFrames,
    bb: &[BodyShape],
    fb: &BodyFrames,
    candidates: &mut [Candidate],
    limit: f64,
) -> MeshClearance {
    let mut best = MeshClearance {
        distance: limit,
        ..MeshClearance::NONE
    };
    let mut len = candidates.len();
    while len > 0 {
        let k = (1..len).fold(0, |k, i| {
            if candidates[i].bound < candidates[k].bound {
                i
            } else {
                k
            }
        });
        let c = candidates[k];
        candidates.swap(k, len - 1);
        len -= 1;
        if c.bound >= best.distance {
            break;
        }
        let (a, b) = (&ba[c.a as usize], &bb[c.b as usize]);
        let (fa, fb) = (&fa[a.frame()], &fb[b.frame()]);
        for pa in &a.parts {
            for pb in &b.parts {
                let axis = bound_axes(pa, fa, pb, fb);
                if axis.distance - pa.bound.radius - pb.bound.radius >= best.distance {
                    continue;
                }
                best.exact_queries += 1;
                let hint = axis.on_b - axis.on_a;
                if let Some((d, wa, wb)) = part_distance_from(pa, fa, pb, fb, best.distance, &hint)
                {
                    if d < best.distance {
                        best.distance = d;
                        best.body_a = a.body;
                        best.body_b = b.body;
                        best.witness_a = wa;
                        best.witness_b = wb;
                    }
                }
            }
        }
    }
    best
}

/// Signed distance and witness points (world frame) of two parts placed at `fa` and `fb`, or
/// `None` when GJK proves the distance exceeds `limit`.
pub fn part_distance(
    a: &Part,
    fa: &Isometry3<f64>,
    b: &Part,
    fb: &Isometry3<f64>,
    limit: f64,
) -> Option<(f64, Point3<f64>, Point3<f64>)> {
    let axis = bound_axes(a, fa, b, fb);
    part_distance_from(a, fa, b, fb, limit, &(axis.on_b - axis.on_a))
}

/// The closest points of the axes of two parts' bound capsules, world frame.
fn bound_axes(a: &Part, fa: &Isometry3<f64>, b: &Part, fb: &Isometry3<f64>) -> SegmentClosest {
    closest_points(
        &(fa * a.bound.a),
        &(fa * a.bound.b),
        &(fb * b.bound.a),
        &(fb * b.bound.b),
    )
}

/// [`part_distance`] with GJK's first search direction, world frame, from `a` towards `b`:
/// the direction between the closest points of the parts' capsule axes, close to the
/// separating one, so that the first support point already bounds the pair.
fn part_distance_from(
    a: &Part,
    fa: &Isometry3<f64>,
    b: &Part,
    fb: &Isometry3<f64>,
    limit: f64,
    towards_b: &Vector3<f64>,
) -> Option<(f64, Point3<f64>, Point3<f64>)> {
    let pos12 = fa.inv_mul(fb);
    let init = fa.rotation.inverse_transform_vector(towards_b);
    with_support(&a.shape, |ga| {
        with_support(&b.shape, |gb| {
            match signed_distance(&pos12, ga, gb, limit, &init) {
                Outcome::Closest(d, p1, p2) => Some((d, fa * p1, fa * p2)),
                Outcome::Beyond => None,
            }
        })
    })
}

fn with_support<T>(shape: &PartShape, f: impl FnOnce(&dyn SupportMap) -> T) -> T {
    match shape {
        PartShape::Hull(h) => f(&h.query()),
        PartShape::Tool(c) => f(c),
    }
}
