//! Exact minimum distance between two line segments.
//!
//! Minimises Q(s, t) = |a(s) - b(t)|^2 over (s, t) in [0, 1]^2 with a(s) = a0 + s (a1 - a0)
//! and b(t) = b0 + t (b1 - b0). For clearly non-parallel segments, the clamped stationary
//! point followed by one exact coordinate step in t and one in s reaches the minimum (Lumelsky;
//! Ericson, Real-Time Collision Detection 5.1.9). For nearly parallel, parallel, collinear and
//! zero-length segments, where that stationary point is ill-conditioned or not unique, the
//! routine instead uses that Q is convex: its minimum is the stationary point or the clamped
//! minimiser along one of the four edges, and it keeps the best of these five feasible
//! candidates. Both paths are exact, so the distance is continuous across the switch. Every
//! branch is a select (or a branch taken by all SIMD lanes together) and every division is
//! guarded: finite input never yields NaN, and the same code runs on SIMD lanes.

use crate::real::Real;
use nalgebra::{Point3, Vector3};

/// Guards divisions by squared lengths; a segment shorter than ~1e-150 m is a point.
pub(crate) const TINY: f64 = 1e-300;

/// A segment prepared for many queries: start, direction, squared length and its guarded inverse.
#[derive(Clone, Copy, Debug)]
pub struct PreparedSegment<R> {
    pub start: [R; 3],
    pub dir: [R; 3],
    pub len_sq: R,
    pub inv_len_sq: R,
}

impl<R: Real> PreparedSegment<R> {
    #[inline(always)]
    pub fn new(p0: [R; 3], p1: [R; 3]) -> Self {
        let dir = sub(p1, p0);
        let len_sq = dot(dir, dir);
        PreparedSegment {
            start: p0,
            dir,
            len_sq,
            inv_len_sq: R::splat(1.0) / len_sq.max(R::splat(TINY)),
        }
    }
}

/// Parameters of the closest points and the squared distance between them.
#[inline(always)]
pub fn closest_params<R: Real>(a0: [R; 3], a1: [R; 3], b0: [R; 3], b1: [R; 3]) -> (R, R, R) {
    closest_params_prepared(&PreparedSegment::new(a0, a1), &PreparedSegment::new(b0, b1))
}

/// [`closest_params`] for prepared segments: the per-segment terms are computed once per link
/// instead of once per pair.
#[inline(always)]
pub fn closest_params_prepared<R: Real>(
    sa: &PreparedSegment<R>,
    sb: &PreparedSegment<R>,
) -> (R, R, R) {
    let (da, db) = (sa.dir, sb.dir);
    let r = sub(sa.start, sb.start);
    let (a, e) = (sa.len_sq, sb.len_sq);
    let (inv_a, inv_e) = (sa.inv_len_sq, sb.inv_len_sq);
    let b = dot(da, db);
    let c = dot(da, r);
    let f = dot(db, r);
    // Denominator a e - b^2 = a e sin^2(angle) >= 0; rounding can make it slightly negative.
    let denom = a * e - b * b;
    let d = if R::all_gt(denom, R::splat(WELL_CONDITIONED) * a * e) {
        // Clearly non-parallel in every lane: the stationary point in s, clamped, then the exact
        // minimiser in t, clamped, then in s (Lumelsky; Ericson 5.1.9) reaches the minimum.
        let s = ((b * f - c * e) / denom).clamp01();
        let t = ((b * s + f) * inv_e).clamp01();
        let s = ((b * t - c) * inv_a).clamp01();
        (s, t)
    } else {
        five_candidates(a, b, c, e, f, inv_a, inv_e, denom.max(R::splat(TINY)))
    };
    let (s, t) = d;
    // The distance itself from the vectors, not from the expanded quadratic: no cancellation.
    let d = sub(add(r, scale(da, s)), scale(db, t));
    (s, t, dot(d, d))
}

/// Below this value of sin^2 of the angle between the segments (about 0.06 degrees) or for a
/// zero-length segment, the stationary point is ill-conditioned or not unique and the
/// candidate method below decides.
pub(crate) const WELL_CONDITIONED: f64 = 1e-6;

/// Q(s, t) is convex: its minimum over the square is the stationary point or the clamped
/// minimiser along one of the four edges. Evaluate all five feasible candidates and keep the
/// best, which needs no case analysis and is exact for parallel and degenerate segments.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn five_candidates<R: Real>(a: R, b: R, c: R, e: R, f: R, inv_a: R, inv_e: R, denom: R) -> (R, R) {
    let inv_denom = R::splat(1.0) / denom;
    // Q up to the constant |r|^2, which does not change the choice.
    let q =
        |s: R, t: R| s * (a * s - R::splat(2.0) * (b * t - c)) + t * (e * t - R::splat(2.0) * f);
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
    let (mut s, mut t) = candidates[0];
    let mut best = q(s, t);
    for &(cs, ct) in &candidates[1..] {
        let v = q(cs, ct);
        s = R::select_lt(v, best, cs, s);
        t = R::select_lt(v, best, ct, t);
        best = v.min(best);
    }
    (s, t)
}

/// Squared minimum distance between segments `a0-a1` and `b0-b1`.
#[inline(always)]
pub fn segment_distance_sq<R: Real>(a0: [R; 3], a1: [R; 3], b0: [R; 3], b1: [R; 3]) -> R {
    closest_params(a0, a1, b0, b1).2
}

/// Closest points of two segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentClosest {
    pub distance: f64,
    /// Parameter of the closest point on the first segment, in [0, 1].
    pub s: f64,
    /// Parameter of the closest point on the second segment, in [0, 1].
    pub t: f64,
    pub on_a: Point3<f64>,
    pub on_b: Point3<f64>,
}

/// Minimum distance and witness points between segments `a0-a1` and `b0-b1`.
pub fn closest_points(
    a0: &Point3<f64>,
    a1: &Point3<f64>,
    b0: &Point3<f64>,
    b1: &Point3<f64>,
) -> SegmentClosest {
    let arr = |p: &Point3<f64>| [p.x, p.y, p.z];
    let (s, t, d2) = closest_params(arr(a0), arr(a1), arr(b0), arr(b1));
    SegmentClosest {
        distance: d2.sqrt(),
        s,
        t,
        on_a: a0 + (a1 - a0) * s,
        on_b: b0 + (b1 - b0) * t,
    }
}

#[inline(always)]
pub(crate) fn sub<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub(crate) fn add<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub(crate) fn scale<R: Real>(a: [R; 3], k: R) -> [R; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
pub(crate) fn dot<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Unit vector from `from` to `to`, or zero when they coincide.
pub(crate) fn direction(from: &Point3<f64>, to: &Point3<f64>) -> Vector3<f64> {
    let v = to - from;
    let n = v.norm();
    if n > 0.0 {
        v / n
    } else {
        Vector3::zeros()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    fn point_segment(q: &Point3<f64>, s0: &Point3<f64>, s1: &Point3<f64>) -> f64 {
        let d = s1 - s0;
        let l2 = d.norm_squared();
        let t = if l2 > 0.0 {
            ((q - s0).dot(&d) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (q - (s0 + d * t)).norm()
    }

    /// Dense sampling of both segments (every sample measured exactly against the other
    /// segment): an independent upper bound on the minimum.
    fn brute_force(a0: &Point3<f64>, a1: &Point3<f64>, b0: &Point3<f64>, b1: &Point3<f64>) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let u = i as f64 / n as f64;
            best = best.min(point_segment(&(a0 + (a1 - a0) * u), b0, b1));
            best = best.min(point_segment(&(b0 + (b1 - b0) * u), a0, a1));
        }
        best
    }

    /// Independent exact reference: the distance from a(u) to segment b is convex in u, so a
    /// ternary search over u converges to the true minimum.
    fn convex_search(
        a0: &Point3<f64>,
        a1: &Point3<f64>,
        b0: &Point3<f64>,
        b1: &Point3<f64>,
    ) -> f64 {
        let f = |u: f64| point_segment(&(a0 + (a1 - a0) * u), b0, b1);
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..200 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if f(m1) <= f(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
    }

    #[test]
    fn crossing_segments() {
        let c = closest_points(
            &p(-1., 0., 0.),
            &p(1., 0., 0.),
            &p(0., -1., 2.),
            &p(0., 1., 2.),
        );
        assert!((c.distance - 2.0).abs() < 1e-15);
        assert!((c.on_a - p(0., 0., 0.)).norm() < 1e-15);
        assert!((c.on_b - p(0., 0., 2.)).norm() < 1e-15);
    }

    #[test]
    fn parallel_overlapping_and_disjoint() {
        let c = closest_points(
            &p(0., 0., 0.),
            &p(2., 0., 0.),
            &p(1., 1., 0.),
            &p(3., 1., 0.),
        );
        assert!((c.distance - 1.0).abs() < 1e-15);
        // Disjoint along the common direction: endpoint to endpoint.
        let c = closest_points(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(3., 1., 0.),
            &p(4., 1., 0.),
        );
        assert!((c.distance - 5f64.sqrt()).abs() < 1e-15);
        // Anti-parallel.
        let c = closest_points(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(4., 1., 0.),
            &p(3., 1., 0.),
        );
        assert!((c.distance - 5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn collinear() {
        let c = closest_points(
            &p(0., 0., 0.),
            &p(1., 0., 0.),
            &p(3., 0., 0.),
            &p(5., 0., 0.),
        );
        assert!((c.distance - 2.0).abs() < 1e-15);
        let c = closest_points(
            &p(0., 0., 0.),
            &p(4., 0., 0.),
            &p(1., 0., 0.),
            &p(2., 0., 0.),
        );
        assert_eq!(c.distance, 0.0);
    }

    #[test]
    fn zero_length_segments() {
        // Point to segment.
        let c = closest_points(
            &p(0., 1., 0.),
            &p(0., 1., 0.),
            &p(-1., 0., 0.),
            &p(1., 0., 0.),
        );
        assert!((c.distance - 1.0).abs() < 1e-15);
        // Segment to point.
        let c = closest_points(
            &p(-1., 0., 0.),
            &p(1., 0., 0.),
            &p(3., 0., 0.),
            &p(3., 0., 0.),
        );
        assert!((c.distance - 2.0).abs() < 1e-15);
        // Point to point.
        let c = closest_points(
            &p(1., 2., 3.),
            &p(1., 2., 3.),
            &p(1., 2., 5.),
            &p(1., 2., 5.),
        );
        assert!((c.distance - 2.0).abs() < 1e-15);
        assert!(c.s.is_finite() && c.t.is_finite());
    }

    #[test]
    fn nearly_parallel_is_continuous() {
        // Rotate the second segment through parallel: the distance must move smoothly.
        let mut last = None;
        for k in -2000..=2000 {
            let angle = k as f64 * 1e-9;
            let b1 = p(2.0, 1.0 + 2.0 * angle.sin(), 0.0);
            let d = closest_points(&p(0., 0., 0.), &p(2., 0., 0.), &p(0., 1., 0.), &b1).distance;
            assert!(d.is_finite());
            if let Some(prev) = last {
                let step: f64 = d - prev;
                assert!(step.abs() < 1e-8, "jump {step:e} at angle {angle:e}");
            }
            last = Some(d);
        }
    }

    #[test]
    fn agrees_with_parry_segment_distance() {
        use parry3d_f64::query;
        use parry3d_f64::shape::Segment;
        let iso = nalgebra::Isometry3::identity();
        let a = Segment::new(p(0.1, -0.3, 0.2), p(0.9, 0.4, -0.1));
        let b = Segment::new(p(-0.2, 0.5, 0.7), p(0.6, -0.2, 0.3));
        let reference = query::distance(&iso, &a, &iso, &b).unwrap();
        let ours = closest_points(&a.a, &a.b, &b.a, &b.b).distance;
        assert!(
            (ours - reference).abs() < 1e-12,
            "{ours} vs parry {reference}"
        );
    }

    fn coord() -> impl Strategy<Value = f64> {
        -1.0f64..1.0
    }
    fn point() -> impl Strategy<Value = Point3<f64>> {
        (coord(), coord(), coord()).prop_map(|(x, y, z)| p(x, y, z))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn matches_brute_force(a0 in point(), a1 in point(), b0 in point(), b1 in point()) {
            let c = closest_points(&a0, &a1, &b0, &b1);
            let brute = brute_force(&a0, &a1, &b0, &b1);
            let reference = convex_search(&a0, &a1, &b0, &b1);
            // Exact never exceeds any sample, is within the sampling step of the samples and
            // agrees with the independent convex search.
            prop_assert!(c.distance <= brute + 1e-12, "{} > brute {}", c.distance, brute);
            prop_assert!(brute - c.distance < 0.02, "{} vs brute {}", c.distance, brute);
            prop_assert!((reference - c.distance).abs() < 1e-9, "{} vs search {}", c.distance, reference);
            // Witness points lie on the segments and realise the distance.
            prop_assert!(((c.on_a - c.on_b).norm() - c.distance).abs() < 1e-12);
        }

        #[test]
        fn symmetric(a0 in point(), a1 in point(), b0 in point(), b1 in point()) {
            let ab = closest_points(&a0, &a1, &b0, &b1).distance;
            let ba = closest_points(&b0, &b1, &a0, &a1).distance;
            let reversed = closest_points(&a1, &a0, &b1, &b0).distance;
            prop_assert!((ab - ba).abs() < 1e-12);
            prop_assert!((ab - reversed).abs() < 1e-12);
        }

        #[test]
        fn degenerate_parallel_pairs(a0 in point(), dir in point(), off in point(), k in -2.0f64..2.0, len in 0.0f64..1.5) {
            // b is a (possibly zero-length) segment along the same direction as a.
            let a1 = a0 + dir.coords;
            let b0 = off;
            let b1 = off + dir.coords * k * len;
            let c = closest_points(&a0, &a1, &b0, &b1);
            prop_assert!(c.distance.is_finite());
            prop_assert!(c.distance <= brute_force(&a0, &a1, &b0, &b1) + 1e-12);
            prop_assert!((convex_search(&a0, &a1, &b0, &b1) - c.distance).abs() < 1e-9);
        }
    }
}
