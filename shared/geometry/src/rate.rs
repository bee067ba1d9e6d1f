//! Rate of change of the minimum distances, from the velocities of the chains' points.
//!
//! The minimum distance between two segments is `D = min over (s, t) of |a(s) - b(t)|`. Where the
//! minimiser (s*, t*) is unique and D > 0, D is differentiable and, by the envelope (Danskin)
//! theorem, its derivative is the partial derivative at the fixed minimiser: the relative
//! velocity of the two closest points along the witness direction,
//!
//!     dD/dt = n . (v_a(s*) - v_b(t*)),   n = (a(s*) - b(t*)) / D,
//!
//! with `v_a(s) = (1 - s) v_a0 + s v_a1` (a segment's points move linearly between its end
//! points' velocities). This holds whether (s*, t*) is interior or clamped to an end point. No
//! finite differences: the rate is exact for the model's points and velocities.
//!
//! Where the minimiser is not unique the distance has a kink, and the derivative from the right
//! (the one that says where the distance goes next) is the smallest of these partial derivatives
//! over the minimisers (Danskin). We report that one-sided rate, the most closing of the tied
//! candidates, which is also the conservative choice:
//! - **Parallel segments** (sin^2 of the angle below 1e-6, the distance kernel's own switch):
//!   the minimisers form a line; the rate is the smallest over the feasible candidates (the
//!   stationary point and the clamped minimiser along each of the four edges) whose distance is
//!   within [`TIE_M`] of the minimum.
//! - **A switching pair of links**: two link pairs within [`TIE_M`] of the minimum are tied; the
//!   rate is the smaller of their rates. Pairs that tie because they share a joint (the witness
//!   is the joint between two links) have the same closest points and the same rate.
//! - **Contact** (the axes touch, D below 1e-12 m): the witness direction is undefined and the
//!   rate is reported as 0 (the distance is already far below any warning threshold).
//!
//! The surface (capsule) distance is the axis distance of its pair minus the constant radii, so
//! its rate is the axis rate of the pair closest on the surface model (with the same tie rule).
//!
//! Like the distance kernels, the segment kernel is generic over [`Real`] (one configuration or
//! SIMD lanes of configurations); the single-configuration scan is vectorised across link pairs.

use crate::chain::{
    centre_distance_sq, closest_of_pair, prepare, redundant, squared_length, ArmDistance,
    LinkRadii, MAX_LINKS,
};
use crate::real::{Lanes, Real};
use crate::segment::{add, dot, scale, sub, PreparedSegment, TINY, WELL_CONDITIONED};

/// Distances within this of the minimum count as tied (metres): far above rounding (1e-16 m at
/// these sizes), far below anything physical (a tie this close moves the witness by under 1 um).
pub const TIE_M: f64 = 1e-12;

/// Below this squared axis distance (1e-12 m) the axes touch: no witness direction, rate 0.
const CONTACT_SQ: f64 = 1e-24;

/// How a segment moves: the velocity of its start point and the velocity of its end point
/// minus that of its start (m/s).
#[derive(Clone, Copy, Debug)]
pub struct SegmentMotion<R> {
    pub v0: [R; 3],
    pub dv: [R; 3],
}

impl<R: Real> SegmentMotion<R> {
    #[inline(always)]
    pub fn new(v0: [R; 3], v1: [R; 3]) -> Self {
        SegmentMotion {
            v0,
            dv: sub(v1, v0),
        }
    }
}

/// Squared distance and its rate at the fixed parameters (s, t).
#[inline(always)]
fn rate_at<R: Real>(
    sa: &PreparedSegment<R>,
    sb: &PreparedSegment<R>,
    ma: &SegmentMotion<R>,
    mb: &SegmentMotion<R>,
    s: R,
    t: R,
) -> (R, R) {
    let d = sub(
        add(sa.start, scale(sa.dir, s)),
        add(sb.start, scale(sb.dir, t)),
    );
    let v = sub(add(ma.v0, scale(ma.dv, s)), add(mb.v0, scale(mb.dv, t)));
    let d2 = dot(d, d);
    let contact = R::splat(CONTACT_SQ);
    let rate = dot(d, v) / d2.max(contact).sqrt();
    (d2, R::select_lt(d2, contact, R::splat(0.0), rate))
}

/// Fold one candidate (distance `d`, rate `r`) into a running minimum: more than [`TIE_M`]
/// below the best, it replaces the rate; within [`TIE_M`] of it, it is a tie and the rate is
/// the smaller one. NaN candidates change nothing (as in the distance scans).
#[inline(always)]
fn fold_tie<R: Real>(best: &mut R, rate: &mut R, d: R, r: R) {
    let tie = R::splat(TIE_M);
    let tied = R::select_lt(d, *best + tie, r.min(*rate), *rate);
    *rate = R::select_lt(d, *best - tie, r, tied);
    *best = d.min(*best);
}

/// Squared minimum distance between two moving segments and its rate of change (the one-sided
/// rate where the minimiser is not unique; see the module docs).
#[inline(always)]
pub fn closest_rate_prepared<R: Real>(
    sa: &PreparedSegment<R>,
    sb: &PreparedSegment<R>,
    ma: &SegmentMotion<R>,
    mb: &SegmentMotion<R>,
) -> (R, R) {
    let (da, db) = (sa.dir, sb.dir);
    let r = sub(sa.start, sb.start);
    let (a, e) = (sa.len_sq, sb.len_sq);
    let (inv_a, inv_e) = (sa.inv_len_sq, sb.inv_len_sq);
    let b = dot(da, db);
    let c = dot(da, r);
    let f = dot(db, r);
    let denom = a * e - b * b;
    if R::all_gt(denom, R::splat(WELL_CONDITIONED) * a * e) {
        // The distance kernel's well-conditioned path: one minimiser.
        let s = ((b * f - c * e) / denom).clamp01();
        let t = ((b * s + f) * inv_e).clamp01();
        let s = ((b * t - c) * inv_a).clamp01();
        rate_at(sa, sb, ma, mb, s, t)
    } else {
        // Parallel, nearly parallel or zero-length: the five feasible candidates of the distance
        // kernel, each with its exact distance and rate; ties take the most closing rate.
        let inv_denom = R::splat(1.0) / denom.max(R::splat(TINY));
        let candidates = [
            (
                ((b * f - c * e) * inv_denom).clamp01(),
                ((a * f - b * c) * inv_denom).clamp01(),
            ),
            (R::splat(0.0), (f * inv_e).clamp01()),
            (R::splat(1.0), ((f + b) * inv_e).clamp01()),
            ((-c * inv_a).clamp01(), R::splat(0.0)),
            (((b - c) * inv_a).clamp01(), R::splat(1.0)),
        ];
        let mut best_sq = R::splat(f64::INFINITY);
        let mut best = R::splat(f64::INFINITY);
        let mut rate = R::splat(f64::INFINITY);
        for (s, t) in candidates {
            let (d2, r) = rate_at(sa, sb, ma, mb, s, t);
            best_sq = d2.min(best_sq);
            fold_tie(&mut best, &mut rate, d2.sqrt(), r);
        }
        (best_sq, rate)
    }
}

/// Squared minimum distance and its rate between segments `a0-a1` and `b0-b1` whose end points
/// move at `va0`, `va1`, `vb0`, `vb1`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn segment_distance_rate<R: Real>(
    a0: [R; 3],
    a1: [R; 3],
    b0: [R; 3],
    b1: [R; 3],
    va0: [R; 3],
    va1: [R; 3],
    vb0: [R; 3],
    vb1: [R; 3],
) -> (R, R) {
    closest_rate_prepared(
        &PreparedSegment::new(a0, a1),
        &PreparedSegment::new(b0, b1),
        &SegmentMotion::new(va0, va1),
        &SegmentMotion::new(vb0, vb1),
    )
}

/// Result of a scan with rates: the minima, their pairs (flattened `link_a * MAX_LINKS +
/// link_b`, 0-based, as numbers so that they live in SIMD lanes) and their rates (m/s).
#[derive(Clone, Copy, Debug)]
pub struct PairRateScan<R> {
    pub axis_sq: R,
    pub axis_pair: R,
    pub axis_rate: R,
    pub surface: R,
    pub surface_pair: R,
    pub surface_rate: R,
}

#[inline(always)]
fn motions<R: Real>(v: &[[R; 3]]) -> [SegmentMotion<R>; MAX_LINKS] {
    let mut out = [SegmentMotion::new(v[0], v[0]); MAX_LINKS];
    for i in 0..v.len() - 1 {
        out[i] = SegmentMotion::new(v[i], v[i + 1]);
    }
    out
}

/// Axis and surface scan over all link pairs with the rates of both minima: the generic form
/// (one configuration per lane) used by the batch kernels. `va` and `vb` are the velocities of
/// the chains' points `a` and `b`.
#[inline(always)]
pub fn scan_pairs_rates<R: Real>(
    a: &[[R; 3]],
    va: &[[R; 3]],
    b: &[[R; 3]],
    vb: &[[R; 3]],
    ra: &[f64],
    rb: &[f64],
) -> PairRateScan<R> {
    let (sa, ca, ha) = prepare(a);
    let (sb, cb, hb) = prepare(b);
    let (ma, mb) = (motions(va), motions(vb));
    let zero = R::splat(0.0);
    let inf = R::splat(f64::INFINITY);
    let (mut axis_sq, mut axis, mut axis_pair, mut axis_rate) = (inf, inf, zero, inf);
    let (mut surface, mut surface_pair, mut surface_rate) = (inf, zero, inf);
    for i in (0..a.len() - 1).rev() {
        if redundant(&sa, i, ra) {
            continue;
        }
        for j in (0..b.len() - 1).rev() {
            if redundant(&sb, j, rb) {
                continue;
            }
            let capsules = R::splat(ra[i] + rb[j]);
            let centres = centre_distance_sq(ca[i], cb[j]);
            // The spheres' bound of the distance scans: a pair tied with the minimum is never
            // skipped (the bound is strict).
            let axis_reach = axis + ha[i] + hb[j];
            let surface_reach = (surface + capsules + ha[i] + hb[j]).max(zero);
            if R::all_gt(centres, axis_reach * axis_reach)
                && R::all_gt(centres, surface_reach * surface_reach)
            {
                continue;
            }
            let (d2, rate) = closest_rate_prepared(&sa[i], &sb[j], &ma[i], &mb[j]);
            let id = R::splat((i * MAX_LINKS + j) as f64);
            axis_pair = R::select_lt(d2, axis_sq, id, axis_pair);
            axis_sq = d2.min(axis_sq);
            let d = d2.sqrt();
            fold_tie(&mut axis, &mut axis_rate, d, rate);
            let ds = d - capsules;
            surface_pair = R::select_lt(ds, surface, id, surface_pair);
            fold_tie(&mut surface, &mut surface_rate, ds, rate);
        }
    }
    PairRateScan {
        axis_sq,
        axis_pair,
        axis_rate,
        surface,
        surface_pair,
        surface_rate,
    }
}

type PairLanes = Lanes<MAX_LINKS>;

/// Single-configuration scan with rates, vectorised across the links of `b` like the distance
/// scan (each link of `a` against up to 8 links of `b` in one lane-parallel query).
fn scan_single_rates(
    a: &[[f64; 3]],
    va: &[[f64; 3]],
    b: &[[f64; 3]],
    vb: &[[f64; 3]],
    ra: &[f64],
    rb: &[f64],
) -> PairRateScan<f64> {
    // Links of b that matter, padded by repeating the last one (a duplicate changes no minimum).
    let mut lane_link = [0usize; MAX_LINKS];
    let mut n = 0;
    for j in 0..b.len() - 1 {
        if !(j > 0 && rb[j] <= rb[j - 1] && squared_length(b[j], b[j + 1]) < 1e-300) {
            lane_link[n] = j;
            n += 1;
        }
    }
    for l in n..MAX_LINKS {
        lane_link[l] = lane_link[n - 1];
    }
    let gather = |p: &[[f64; 3]], k: usize| -> [PairLanes; 3] {
        std::array::from_fn(|c| Lanes(std::array::from_fn(|l| p[lane_link[l] + k][c])))
    };
    let sb = PreparedSegment::new(gather(b, 0), gather(b, 1));
    let mb = SegmentMotion::new(gather(vb, 0), gather(vb, 1));
    let rb_lanes = Lanes(std::array::from_fn(|l| rb[lane_link[l]]));
    let ids = Lanes(std::array::from_fn(|l| lane_link[l] as f64));

    let inf = PairLanes::splat(f64::INFINITY);
    let zero = PairLanes::splat(0.0);
    let (mut axis_sq, mut axis, mut axis_pair, mut axis_rate) = (inf, inf, zero, inf);
    let (mut surface, mut surface_pair, mut surface_rate) = (inf, zero, inf);
    let splat = |p: [f64; 3]| p.map(PairLanes::splat);
    for i in 0..a.len() - 1 {
        if i > 0 && ra[i] <= ra[i - 1] && squared_length(a[i], a[i + 1]) < 1e-300 {
            continue;
        }
        let sa = PreparedSegment::new(splat(a[i]), splat(a[i + 1]));
        let ma = SegmentMotion::new(splat(va[i]), splat(va[i + 1]));
        let (d2, rate) = closest_rate_prepared(&sa, &sb, &ma, &mb);
        let id = PairLanes::splat((i * MAX_LINKS) as f64) + ids;
        axis_pair = PairLanes::select_lt(d2, axis_sq, id, axis_pair);
        axis_sq = d2.min(axis_sq);
        let d = d2.sqrt();
        fold_tie(&mut axis, &mut axis_rate, d, rate);
        let ds = d - (PairLanes::splat(ra[i]) + rb_lanes);
        surface_pair = PairLanes::select_lt(ds, surface, id, surface_pair);
        fold_tie(&mut surface, &mut surface_rate, ds, rate);
    }
    // Horizontal minimum; ties go to the lowest pair index (as the distance scan), and the rate
    // is the most closing of the lanes tied with the minimum.
    let pick = |v: PairLanes, id: PairLanes| {
        let mut best = (v.0[0], id.0[0]);
        for l in 1..MAX_LINKS {
            if v.0[l] < best.0 || (v.0[l] == best.0 && id.0[l] < best.1) {
                best = (v.0[l], id.0[l]);
            }
        }
        best
    };
    let tied_rate = |v: PairLanes, r: PairLanes, best: f64| {
        let mut rate = f64::INFINITY;
        for l in 0..MAX_LINKS {
            if v.0[l] <= best + TIE_M {
                rate = rate.min(r.0[l]);
            }
        }
        rate
    };
    let (best_sq, axis_pair) = pick(axis_sq, axis_pair);
    let (best_surface, surface_pair) = pick(surface, surface_pair);
    PairRateScan {
        axis_sq: best_sq,
        axis_pair,
        axis_rate: tied_rate(axis, axis_rate, best_sq.sqrt()),
        surface: best_surface,
        surface_pair,
        surface_rate: tied_rate(surface, surface_rate, best_surface),
    }
}

/// Both distances between two arms and the rate of each (m/s; negative = closing).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmDistanceRate {
    pub distance: ArmDistance,
    /// d/dt of the axis-to-axis minimum distance.
    pub axis_rate: f64,
    /// d/dt of the capsule surface minimum distance.
    pub surface_rate: f64,
}

/// Axis and surface distances between two chains given as point arrays, with the rate of each
/// from the velocities `va`, `vb` of the same points (one velocity per point).
pub fn arm_distance_rate_points(
    a: &[[f64; 3]],
    va: &[[f64; 3]],
    b: &[[f64; 3]],
    vb: &[[f64; 3]],
    ra: &LinkRadii,
    rb: &LinkRadii,
) -> ArmDistanceRate {
    assert!(
        va.len() == a.len() && vb.len() == b.len(),
        "one velocity per chain point ({} and {} points, {} and {} velocities)",
        a.len(),
        b.len(),
        va.len(),
        vb.len()
    );
    let scan = scan_single_rates(a, va, b, vb, &ra.0, &rb.0);
    ArmDistanceRate {
        distance: ArmDistance {
            axis: closest_of_pair(a, b, scan.axis_pair, None),
            surface: closest_of_pair(a, b, scan.surface_pair, Some((ra, rb))),
        },
        axis_rate: scan.axis_rate,
        surface_rate: scan.surface_rate,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chain::arm_distance_points;
    use crate::segment::closest_points;
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    type V3 = [f64; 3];

    fn moved(p: V3, v: V3, t: f64) -> V3 {
        [p[0] + v[0] * t, p[1] + v[1] * t, p[2] + v[2] * t]
    }

    fn seg_distance(a0: V3, a1: V3, b0: V3, b1: V3) -> f64 {
        let p = |c: V3| Point3::new(c[0], c[1], c[2]);
        closest_points(&p(a0), &p(a1), &p(b0), &p(b1)).distance
    }

    /// The exact distance of the segments moved for `t` seconds.
    fn distance_at(p: &[V3; 4], v: &[V3; 4], t: f64) -> f64 {
        seg_distance(
            moved(p[0], v[0], t),
            moved(p[1], v[1], t),
            moved(p[2], v[2], t),
            moved(p[3], v[3], t),
        )
    }

    fn rate(p: &[V3; 4], v: &[V3; 4]) -> (f64, f64) {
        let (d2, r) = segment_distance_rate(p[0], p[1], p[2], p[3], v[0], v[1], v[2], v[3]);
        (d2.sqrt(), r)
    }

    fn random_v3(rng: &mut ChaCha8Rng, k: f64) -> V3 {
        std::array::from_fn(|_| rng.gen_range(-k..k))
    }

    #[test]
    fn segment_rate_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let h = 1e-6;
        let mut checked = 0;
        for _ in 0..20_000 {
            let p: [V3; 4] = std::array::from_fn(|_| random_v3(&mut rng, 1.0));
            let v: [V3; 4] = std::array::from_fn(|_| random_v3(&mut rng, 1.0));
            let (d, r) = rate(&p, &v);
            if d < 1e-3 {
                continue;
            }
            let fd = (distance_at(&p, &v, h) - distance_at(&p, &v, -h)) / (2.0 * h);
            // The central difference is exact to O(h^2) where the distance is smooth; a
            // minimiser crossing a clamp boundary within +-h leaves a kink in the second
            // derivative only, still O(h).
            assert!(
                (fd - r).abs() < 1e-5,
                "rate {r} vs central difference {fd} at {p:?} {v:?}"
            );
            checked += 1;
        }
        assert!(checked > 19_000, "{checked}");
    }

    #[test]
    fn approach_along_the_witness_and_rigid_motion() {
        // Crossing segments 2 m apart, the upper one falling towards the lower at 0.5 m/s.
        let p = [[-1., 0., 0.], [1., 0., 0.], [0., -1., 2.], [0., 1., 2.]];
        let fall = [0.0, 0.0, -0.5];
        let (d, r) = rate(&p, &[[0.0; 3], [0.0; 3], fall, fall]);
        assert!(
            (d - 2.0).abs() < 1e-15 && (r + 0.5).abs() < 1e-15,
            "{d} {r}"
        );
        // Rising away: +0.5.
        let rise = [0.0, 0.0, 0.5];
        let (_, r) = rate(&p, &[[0.0; 3], [0.0; 3], rise, rise]);
        assert!((r - 0.5).abs() < 1e-15, "{r}");
        // Both moving together (a rigid translation): rate 0.
        let (_, r) = rate(&p, &[fall; 4]);
        assert!(r.abs() < 1e-15);
        // A rigid rotation about z of both segments: the distance does not change.
        let w = 0.7;
        let v: [V3; 4] = p.map(|q| [-w * q[1], w * q[0], 0.0]);
        let (_, r) = rate(&p, &v);
        assert!(r.abs() < 1e-12, "{r}");
    }

    #[test]
    fn parallel_segments_take_the_one_sided_rate() {
        // Parallel, 1 m apart; b's start falls at 1 m/s, its end stays: for t > 0 the distance
        // is 1 - t (at b's start), for t < 0 it stays 1 (at b's end). The rate from the right
        // is -1, the most closing over the tied minimisers.
        let p = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [1., 1., 0.]];
        let v = [[0.0; 3], [0.0; 3], [0., -1., 0.], [0.0; 3]];
        let (d, r) = rate(&p, &v);
        assert!((d - 1.0).abs() < 1e-15);
        assert!((r + 1.0).abs() < 1e-12, "{r}");
        let h = 1e-6;
        let forward = (distance_at(&p, &v, h) - d) / h;
        assert!((forward - r).abs() < 1e-6, "{forward}");
        // Anti-parallel and disjoint along the common direction: end point to end point.
        let p = [[0., 0., 0.], [1., 0., 0.], [4., 1., 0.], [3., 1., 0.]];
        let v = [[0.0; 3], [0.3, 0.0, 0.0], [0.0; 3], [-0.2, 0.0, 0.0]];
        let (d, r) = rate(&p, &v);
        assert!((d - 5f64.sqrt()).abs() < 1e-15);
        let fd = (distance_at(&p, &v, h) - distance_at(&p, &v, -h)) / (2.0 * h);
        assert!((fd - r).abs() < 1e-6, "{r} vs {fd}");
        // Parallel and translating together sideways: every minimiser agrees.
        let p = [[0., 0., 0.], [2., 0., 0.], [1., 1., 0.], [3., 1., 0.]];
        let v = [[0., 0.2, 0.], [0., 0.2, 0.], [0., -0.3, 0.], [0., -0.3, 0.]];
        let (_, r) = rate(&p, &v);
        assert!((r + 0.5).abs() < 1e-12, "{r}");
    }

    #[test]
    fn degenerate_segments() {
        let h = 1e-6;
        // Point to segment and segment to point (zero-length segments, as the Gen3's p5 = p6).
        for p in [
            [[0., 1., 0.], [0., 1., 0.], [-1., 0., 0.], [1., 0., 0.]],
            [[-1., 0., 0.], [1., 0., 0.], [3., 0.5, 0.], [3., 0.5, 0.]],
            [[1., 2., 3.], [1., 2., 3.], [1., 2., 5.], [1., 2., 5.]],
        ] {
            // A point stays a point (both ends at one velocity, as the Gen3's p5 and p6).
            let v = [
                [0.1, -0.2, 0.3],
                [0.1, -0.2, 0.3],
                [-0.4, 0.2, 0.1],
                [-0.4, 0.2, 0.1],
            ];
            let (d, r) = rate(&p, &v);
            assert!(d > 0.5 && r.is_finite());
            let fd = (distance_at(&p, &v, h) - distance_at(&p, &v, -h)) / (2.0 * h);
            assert!((fd - r).abs() < 1e-6, "{r} vs {fd} at {p:?}");
        }
        // A point whose ends move apart becomes a segment: every point of it is a minimiser at
        // t = 0, and the rate is the one-sided one from the right (the most closing end).
        let p = [[-1., 0., 0.], [1., 0., 0.], [3., 0.5, 0.], [3., 0.5, 0.]];
        let v = [[0.0; 3], [0.0; 3], [-0.4, 0.2, 0.1], [0.3, 0.1, -0.2]];
        let (d, r) = rate(&p, &v);
        let forward = (distance_at(&p, &v, h) - d) / h;
        assert!(
            (forward - r).abs() < 1e-5,
            "{r} vs forward difference {forward}"
        );
        // Contact: the axes cross; no direction, rate 0, never NaN.
        let p = [[-1., 0., 0.], [1., 0., 0.], [0., -1., 0.], [0., 1., 0.]];
        let (d, r) = rate(&p, &[[0., 0., 1.], [0.; 3], [0.; 3], [0.; 3]]);
        assert_eq!((d, r), (0.0, 0.0));
        // Collinear overlapping.
        let p = [[0., 0., 0.], [4., 0., 0.], [1., 0., 0.], [2., 0., 0.]];
        let (d, r) = rate(&p, &[[0., 1., 0.]; 4]);
        assert_eq!((d, r), (0.0, 0.0));
    }

    fn random_chain(rng: &mut ChaCha8Rng, n: usize, offset: V3) -> Vec<V3> {
        let mut pts = vec![offset];
        for _ in 1..n {
            let last = *pts.last().unwrap();
            let step = random_v3(rng, 0.3);
            pts.push([last[0] + step[0], last[1] + step[1], last[2] + step[2]]);
        }
        pts
    }

    /// How far the second-closest pair is from the closest, on the axis and on the surface
    /// model; pairs with the same closest points as the closest pair (links that share the
    /// witness joint) are the same candidate and do not count.
    fn switch_gaps(a: &[V3], b: &[V3], radii: &LinkRadii) -> (f64, f64) {
        let p = |c: V3| Point3::new(c[0], c[1], c[2]);
        let mut pairs = Vec::new();
        for i in 0..a.len() - 1 {
            for j in 0..b.len() - 1 {
                let c = closest_points(&p(a[i]), &p(a[i + 1]), &p(b[j]), &p(b[j + 1]));
                pairs.push((c, c.distance - radii.0[i] - radii.0[j]));
            }
        }
        let gap = |key: &dyn Fn(&(crate::SegmentClosest, f64)) -> f64| {
            let best = pairs
                .iter()
                .min_by(|x, y| key(x).total_cmp(&key(y)))
                .unwrap();
            let same = |c: &crate::SegmentClosest| {
                (c.on_a - best.0.on_a).norm() < 1e-9 && (c.on_b - best.0.on_b).norm() < 1e-9
            };
            let second = pairs
                .iter()
                .filter(|x| !same(&x.0))
                .map(key)
                .fold(f64::INFINITY, f64::min);
            second - key(best)
        };
        (gap(&|x| x.0.distance), gap(&|x| x.1))
    }

    #[test]
    fn chain_rates_match_central_differences_and_the_distance_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let h = 1e-6;
        let (mut axis_checked, mut surface_checked) = (0, 0);
        let radii = LinkRadii([0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]);
        for _ in 0..3000 {
            let a = random_chain(&mut rng, 8, [0.0; 3]);
            let b = random_chain(&mut rng, 8, [0.4, 0.1, 0.0]);
            let va: Vec<V3> = (0..8).map(|_| random_v3(&mut rng, 1.0)).collect();
            let vb: Vec<V3> = (0..8).map(|_| random_v3(&mut rng, 1.0)).collect();
            let r = arm_distance_rate_points(&a, &va, &b, &vb, &radii, &radii);
            let plain = arm_distance_points(&a, &b, &radii, &radii);
            assert!((r.distance.axis.distance - plain.axis.distance).abs() < 1e-12);
            assert!((r.distance.surface.distance - plain.surface.distance).abs() < 1e-12);
            let at = |pts: &[V3], v: &[V3], t: f64| -> Vec<V3> {
                pts.iter().zip(v).map(|(p, v)| moved(*p, *v, t)).collect()
            };
            let d = |t: f64| arm_distance_points(&at(&a, &va, t), &at(&b, &vb, t), &radii, &radii);
            let (plus, minus) = (d(h), d(-h));
            // Where the closest pair cannot switch within +-h (the second candidate is further
            // away than the distance can change in h), the minimum is one pair's distance,
            // differentiable where that pair is not in contact.
            let (axis_gap, surface_gap) = switch_gaps(&a, &b, &radii);
            if axis_gap > 1e-4 && r.distance.axis.distance > 1e-3 {
                let fd = (plus.axis.distance - minus.axis.distance) / (2.0 * h);
                assert!(
                    (fd - r.axis_rate).abs() < 1e-5,
                    "axis rate {} vs {fd}",
                    r.axis_rate
                );
                axis_checked += 1;
            }
            if surface_gap > 1e-4 && r.distance.axis.distance > 1e-3 {
                let fd = (plus.surface.distance - minus.surface.distance) / (2.0 * h);
                assert!(
                    (fd - r.surface_rate).abs() < 1e-5,
                    "surface rate {} vs {fd}",
                    r.surface_rate
                );
                surface_checked += 1;
            }
        }
        assert!(
            axis_checked > 2500 && surface_checked > 2500,
            "{axis_checked} {surface_checked}"
        );
    }

    #[test]
    fn switching_pair_takes_the_most_closing_rate() {
        // Two parallel-in-plane links of b equidistant from a's single link: a tie. One pair
        // approaches at 0.2 m/s, the other recedes: the rate is -0.2 (from the right).
        let a = [[0., 0., 0.], [1., 0., 0.]];
        let b = [[0.2, 0.5, 1.0], [0.5, 0.5, 0.0], [0.8, 0.5, 1.0]];
        // Links of b: b0-b1 and b1-b2 meet at b1 (0.5 m from a): both pairs tie through the
        // shared joint, with the same closest points and the same rate, that of b1.
        let va = [[0.0; 3]; 2];
        let vb = [[0., 0., 0.], [0., -0.2, 0.], [0., 0., 0.]];
        let r = arm_distance_rate_points(&a, &va, &b, &vb, &LinkRadii::PAPER, &LinkRadii::PAPER);
        assert!((r.distance.axis.distance - 0.5).abs() < 1e-12);
        assert!((r.axis_rate + 0.2).abs() < 1e-12, "{}", r.axis_rate);
        // A genuine tie between different links: two separate segments of a at the same
        // distance from b's point-like link, one approaching, one receding.
        let a2 = [[-1., 0., 0.], [1., 0., 0.], [1., 0., 1.0], [-1., 0., 1.0]];
        let b2 = [[0., -1., 0.5], [0., 1., 0.5]];
        let va2 = [[0., 0., 0.1], [0., 0., 0.1], [0., 0., 0.], [0., 0., 0.]];
        let vb2 = [[0.0; 3]; 2];
        let r =
            arm_distance_rate_points(&a2, &va2, &b2, &vb2, &LinkRadii::PAPER, &LinkRadii::PAPER);
        // Link 1 of a (z = 0) rises towards b (z = 0.5) at 0.1 m/s; link 3 (z = 1) is still.
        assert!((r.distance.axis.distance - 0.5).abs() < 1e-12);
        assert!((r.axis_rate + 0.1).abs() < 1e-12, "{}", r.axis_rate);
        // The same with the velocities reversed: link 1 recedes, link 3 is still: rate 0.
        let va3 = va2.map(|v| v.map(|x| -x));
        let r =
            arm_distance_rate_points(&a2, &va3, &b2, &vb2, &LinkRadii::PAPER, &LinkRadii::PAPER);
        assert!(r.axis_rate.abs() < 1e-12, "{}", r.axis_rate);
    }

    /// Points and velocities of two chains.
    type Motion = (Vec<V3>, Vec<V3>, Vec<V3>, Vec<V3>);

    #[test]
    fn lanes_scan_equals_the_single_configuration_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        const L: usize = 8;
        for _ in 0..300 {
            let chains: Vec<_> = (0..L)
                .map(|_| {
                    let a = random_chain(&mut rng, 8, [0.0; 3]);
                    let b = random_chain(&mut rng, 9, [0.4, 0.1, 0.0]);
                    let va: Vec<V3> = (0..8).map(|_| random_v3(&mut rng, 1.0)).collect();
                    let vb: Vec<V3> = (0..9).map(|_| random_v3(&mut rng, 1.0)).collect();
                    (a, va, b, vb)
                })
                .collect();
            // Point k of every configuration's chain, lane l holding configuration l.
            let lanes = |pick: fn(&Motion) -> &Vec<V3>, n: usize| {
                (0..n)
                    .map(|k| {
                        std::array::from_fn(|c| {
                            Lanes::<L>(std::array::from_fn(|l| pick(&chains[l])[k][c]))
                        })
                    })
                    .collect::<Vec<[Lanes<L>; 3]>>()
            };
            let a = lanes(|x| &x.0, 8);
            let va = lanes(|x| &x.1, 8);
            let b = lanes(|x| &x.2, 9);
            let vb = lanes(|x| &x.3, 9);
            let radii = LinkRadii::GEN3.0;
            let scan = scan_pairs_rates(&a, &va, &b, &vb, &radii, &radii);
            for (l, (a, va, b, vb)) in chains.iter().enumerate() {
                let one =
                    arm_distance_rate_points(a, va, b, vb, &LinkRadii::GEN3, &LinkRadii::GEN3);
                assert!((scan.axis_sq.0[l].sqrt() - one.distance.axis.distance).abs() < 1e-12);
                assert!((scan.surface.0[l] - one.distance.surface.distance).abs() < 1e-12);
                assert!((scan.axis_rate.0[l] - one.axis_rate).abs() < 1e-12);
                assert!((scan.surface_rate.0[l] - one.surface_rate).abs() < 1e-12);
            }
        }
    }
}
