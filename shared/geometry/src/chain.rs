//! Minimum distance between two arms, each a chain of line segments ("links") through its
//! model points, over every pair of links: the axis-to-axis distance of the seed paper and a
//! surface distance of capsules around the links.

use crate::real::{Lanes, Real};
use crate::segment::{closest_params_prepared, closest_points, direction, PreparedSegment};
use nalgebra::Point3;

/// Seven arm links plus an optional instrument (tool) segment.
pub const MAX_LINKS: usize = 8;

/// An arm as a chain of `links` segments through `links + 1` points; link `i` (1-based)
/// joins `points[i - 1]` and `points[i]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmChain {
    pub points: [Point3<f64>; MAX_LINKS + 1],
    pub links: usize,
}

impl ArmChain {
    /// A chain through `points` (2 to 9 of them).
    pub fn new(points: &[Point3<f64>]) -> Self {
        assert!(
            (2..=MAX_LINKS + 1).contains(&points.len()),
            "an arm chain has 2 to {} points, got {}",
            MAX_LINKS + 1,
            points.len()
        );
        let mut all = [Point3::origin(); MAX_LINKS + 1];
        all[..points.len()].copy_from_slice(points);
        ArmChain {
            points: all,
            links: points.len() - 1,
        }
    }
}

/// Capsule radius of each link (metres), link 1 first; entry 8 is the tool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkRadii(pub [f64; MAX_LINKS]);

impl LinkRadii {
    /// Enclosing radii of the ros_kortex Gen3 meshes (docs/gen3.md) mapped onto the DH segments:
    /// each segment takes the largest mesh it passes through. Link 1 spans base and shoulder,
    /// links 2-5 the half arms and forearm, links 6-7 the spherical wrist and bracelet.
    /// The tool defaults to a 5 mm laparoscopic instrument shaft.
    pub const GEN3: LinkRadii = LinkRadii([0.062, 0.063, 0.063, 0.063, 0.063, 0.054, 0.054, 0.005]);

    /// The seed paper's model: every link a 75 mm cylinder.
    pub const PAPER: LinkRadii = LinkRadii([0.075; MAX_LINKS]);
}

impl Default for LinkRadii {
    fn default() -> Self {
        Self::GEN3
    }
}

/// The closest pair of links and where they come closest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Metres; for a surface distance, negative when the capsules overlap (penetration depth).
    pub distance: f64,
    /// Link of the first arm, 1-based from the base (8 = tool).
    pub link_a: u8,
    /// Link of the second arm, 1-based from the base (8 = tool).
    pub link_b: u8,
    pub witness_a: Point3<f64>,
    pub witness_b: Point3<f64>,
}

/// Both distances between two arms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmDistance {
    /// Axis to axis, the paper's line-segment model.
    pub axis: Closest,
    /// Capsule surface to capsule surface.
    pub surface: Closest,
}

/// Result of the generic pair scan: minima and the flattened index `link_a * MAX_LINKS + link_b`
/// (0-based) of the pair that attains each, as a number so that it can live in a SIMD lane.
#[derive(Clone, Copy, Debug)]
pub struct PairScan<R> {
    pub axis_sq: R,
    pub axis_pair: R,
    pub surface: R,
    pub surface_pair: R,
}

/// Midpoint and half length of every link: a bounding sphere per link, so that the scans can
/// skip pairs whose spheres prove they cannot beat the best pair found so far.
/// A zero-length link (the Gen3's p5 = p6) is the end point of the link before it: it can never
/// come strictly closer than that link as long as its capsule is no wider, so scans skip it.
#[inline(always)]
pub(crate) fn redundant<R: Real>(segments: &[PreparedSegment<R>], i: usize, radii: &[f64]) -> bool {
    i > 0 && radii[i] <= radii[i - 1] && R::all_gt(R::splat(1e-300), segments[i].len_sq)
}

#[inline(always)]
pub(crate) fn prepare<R: Real>(
    p: &[[R; 3]],
) -> (
    [PreparedSegment<R>; MAX_LINKS],
    [[R; 3]; MAX_LINKS],
    [R; MAX_LINKS],
) {
    let half = R::splat(0.5);
    let mut segments = [PreparedSegment::new(p[0], p[0]); MAX_LINKS];
    let mut centres = [[R::splat(0.0); 3]; MAX_LINKS];
    let mut radii = [R::splat(0.0); MAX_LINKS];
    for i in 0..p.len() - 1 {
        let s = PreparedSegment::new(p[i], p[i + 1]);
        centres[i] = [
            (p[i][0] + p[i + 1][0]) * half,
            (p[i][1] + p[i + 1][1]) * half,
            (p[i][2] + p[i + 1][2]) * half,
        ];
        radii[i] = s.len_sq.sqrt() * half;
        segments[i] = s;
    }
    (segments, centres, radii)
}

#[inline(always)]
pub(crate) fn centre_distance_sq<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Axis-only scan over all link pairs: the smallest squared distance and its pair.
#[inline(always)]
pub fn scan_axis<R: Real>(a: &[[R; 3]], b: &[[R; 3]]) -> (R, R) {
    let (sa, ca, ha) = prepare(a);
    let (sb, cb, hb) = prepare(b);
    let mut best_sq = R::splat(f64::INFINITY);
    let mut best = R::splat(f64::INFINITY);
    let mut pair = R::splat(0.0);
    let none = [0.0; MAX_LINKS];
    // Distal links first: they are usually the closest, which tightens the bound early.
    for i in (0..a.len() - 1).rev() {
        if redundant(&sa, i, &none) {
            continue;
        }
        for j in (0..b.len() - 1).rev() {
            if redundant(&sb, j, &none) {
                continue;
            }
            // The spheres' gap is a lower bound of the pair's distance: skip when it exceeds
            // the best distance in every lane (strictly, so no closer pair is ever skipped).
            let reach = best + ha[i] + hb[j];
            if R::all_gt(centre_distance_sq(ca[i], cb[j]), reach * reach) {
                continue;
            }
            let d2 = closest_params_prepared(&sa[i], &sb[j]).2;
            let id = R::splat((i * MAX_LINKS + j) as f64);
            pair = R::select_lt(d2, best_sq, id, pair);
            best_sq = d2.min(best_sq);
            best = best_sq.sqrt();
        }
    }
    (best_sq, pair)
}

/// Axis and surface scan over all link pairs. `a` and `b` are the chains' points; the radii are
/// per link.
#[inline(always)]
pub fn scan_pairs<R: Real>(a: &[[R; 3]], b: &[[R; 3]], ra: &[f64], rb: &[f64]) -> PairScan<R> {
    let (sa, ca, ha) = prepare(a);
    let (sb, cb, hb) = prepare(b);
    let zero = R::splat(0.0);
    let mut axis_sq = R::splat(f64::INFINITY);
    let mut axis = R::splat(f64::INFINITY);
    let mut axis_pair = zero;
    let mut surface = R::splat(f64::INFINITY);
    let mut surface_pair = zero;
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
            let axis_reach = axis + ha[i] + hb[j];
            let surface_reach = (surface + capsules + ha[i] + hb[j]).max(zero);
            if R::all_gt(centres, axis_reach * axis_reach)
                && R::all_gt(centres, surface_reach * surface_reach)
            {
                continue;
            }
            let d2 = closest_params_prepared(&sa[i], &sb[j]).2;
            let id = R::splat((i * MAX_LINKS + j) as f64);
            axis_pair = R::select_lt(d2, axis_sq, id, axis_pair);
            axis_sq = d2.min(axis_sq);
            let d = d2.sqrt();
            axis = d.min(axis);
            let ds = d - capsules;
            surface_pair = R::select_lt(ds, surface, id, surface_pair);
            surface = ds.min(surface);
        }
    }
    PairScan {
        axis_sq,
        axis_pair,
        surface,
        surface_pair,
    }
}

/// Lanes of the single-configuration scan: one link of the first arm against up to 8 links of
/// the second at once.
type PairLanes = Lanes<MAX_LINKS>;

/// Single-configuration scan, vectorised across link pairs instead of across configurations:
/// each link of `a` is tested against all links of `b` in one lane-parallel closest-point query.
/// Redundant zero-length links are replaced by a copy of a real link so that they neither cost
/// the slow parallel-segment path nor change the result.
#[inline(always)]
fn scan_single(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    ra: &[f64],
    rb: &[f64],
    surface_too: bool,
) -> PairScan<f64> {
    // Links of b that matter, padded by repeating the last one (a duplicate changes no minimum).
    let mut lane_link = [0usize; MAX_LINKS];
    let mut n = 0;
    for j in 0..b.len() - 1 {
        let len_sq = squared_length(b[j], b[j + 1]);
        if !(j > 0 && rb[j] <= rb[j - 1] && len_sq < 1e-300) {
            lane_link[n] = j;
            n += 1;
        }
    }
    for l in n..MAX_LINKS {
        lane_link[l] = lane_link[n - 1];
    }
    let gather = |k: usize, c: usize| Lanes(std::array::from_fn(|l| b[lane_link[l] + k][c]));
    let sb = PreparedSegment::new(
        [gather(0, 0), gather(0, 1), gather(0, 2)],
        [gather(1, 0), gather(1, 1), gather(1, 2)],
    );
    let rb_lanes = Lanes(std::array::from_fn(|l| rb[lane_link[l]]));
    let ids = Lanes(std::array::from_fn(|l| lane_link[l] as f64));

    let mut axis_sq = PairLanes::splat(f64::INFINITY);
    let mut axis_pair = PairLanes::splat(0.0);
    let mut surface = PairLanes::splat(f64::INFINITY);
    let mut surface_pair = PairLanes::splat(0.0);
    for i in 0..a.len() - 1 {
        if i > 0 && ra[i] <= ra[i - 1] && squared_length(a[i], a[i + 1]) < 1e-300 {
            continue;
        }
        let splat = |p: [f64; 3]| {
            [
                PairLanes::splat(p[0]),
                PairLanes::splat(p[1]),
                PairLanes::splat(p[2]),
            ]
        };
        let sa = PreparedSegment::new(splat(a[i]), splat(a[i + 1]));
        let d2 = closest_params_prepared(&sa, &sb).2;
        let id = PairLanes::splat((i * MAX_LINKS) as f64) + ids;
        axis_pair = PairLanes::select_lt(d2, axis_sq, id, axis_pair);
        axis_sq = d2.min(axis_sq);
        if surface_too {
            let ds = d2.sqrt() - (PairLanes::splat(ra[i]) + rb_lanes);
            surface_pair = PairLanes::select_lt(ds, surface, id, surface_pair);
            surface = ds.min(surface);
        }
    }
    // Horizontal minimum over the lanes; ties go to the lowest pair index for determinism.
    let pick = |v: PairLanes, id: PairLanes| {
        let mut best = (v.0[0], id.0[0]);
        for l in 1..MAX_LINKS {
            if v.0[l] < best.0 || (v.0[l] == best.0 && id.0[l] < best.1) {
                best = (v.0[l], id.0[l]);
            }
        }
        best
    };
    let (axis_sq, axis_pair) = pick(axis_sq, axis_pair);
    let (surface, surface_pair) = pick(surface, surface_pair);
    PairScan {
        axis_sq,
        axis_pair,
        surface,
        surface_pair,
    }
}

#[inline(always)]
pub(crate) fn squared_length(p: [f64; 3], q: [f64; 3]) -> f64 {
    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

fn as_arrays(chain: &ArmChain) -> ([[f64; 3]; MAX_LINKS + 1], usize) {
    let mut out = [[0.0; 3]; MAX_LINKS + 1];
    for (o, p) in out.iter_mut().zip(&chain.points) {
        *o = [p.x, p.y, p.z];
    }
    (out, chain.links + 1)
}

pub(crate) fn closest_of_pair(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    pair: f64,
    inflate: Option<(&LinkRadii, &LinkRadii)>,
) -> Closest {
    let pair = pair as usize;
    let (i, j) = (pair / MAX_LINKS, pair % MAX_LINKS);
    let p = |c: [f64; 3]| Point3::new(c[0], c[1], c[2]);
    let c = closest_points(&p(a[i]), &p(a[i + 1]), &p(b[j]), &p(b[j + 1]));
    let (mut wa, mut wb, mut distance) = (c.on_a, c.on_b, c.distance);
    if let Some((ra, rb)) = inflate {
        // Witnesses move from the axes to the capsule surfaces along the connecting line.
        let n = direction(&c.on_a, &c.on_b);
        wa += n * ra.0[i];
        wb -= n * rb.0[j];
        distance -= ra.0[i] + rb.0[j];
    }
    Closest {
        distance,
        link_a: (i + 1) as u8,
        link_b: (j + 1) as u8,
        witness_a: wa,
        witness_b: wb,
    }
}

/// Axis-to-axis minimum distance between two chains given as point arrays (2 to 9 points each).
pub fn axis_distance_points(a: &[[f64; 3]], b: &[[f64; 3]]) -> Closest {
    let none = [0.0; MAX_LINKS];
    let scan = scan_single(a, b, &none, &none, false);
    closest_of_pair(a, b, scan.axis_pair, None)
}

/// Axis-to-axis and capsule surface distances between two chains given as point arrays.
pub fn arm_distance_points(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    ra: &LinkRadii,
    rb: &LinkRadii,
) -> ArmDistance {
    let scan = scan_single(a, b, &ra.0, &rb.0, true);
    ArmDistance {
        axis: closest_of_pair(a, b, scan.axis_pair, None),
        surface: closest_of_pair(a, b, scan.surface_pair, Some((ra, rb))),
    }
}

/// Axis-to-axis minimum distance between two arms, with the closest links and witness points.
pub fn axis_distance(a: &ArmChain, b: &ArmChain) -> Closest {
    let (pa, na) = as_arrays(a);
    let (pb, nb) = as_arrays(b);
    axis_distance_points(&pa[..na], &pb[..nb])
}

/// Axis-to-axis and capsule surface distances between two arms.
pub fn arm_distance(a: &ArmChain, b: &ArmChain, ra: &LinkRadii, rb: &LinkRadii) -> ArmDistance {
    let (pa, na) = as_arrays(a);
    let (pb, nb) = as_arrays(b);
    arm_distance_points(&pa[..na], &pb[..nb], ra, rb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_chain(rng: &mut ChaCha8Rng, n: usize, offset: Vector3<f64>) -> ArmChain {
        let mut pts = vec![Point3::from(offset)];
        for _ in 1..n {
            let step = Vector3::new(
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.3..0.3),
            );
            let last = *pts.last().unwrap();
            pts.push(last + step);
        }
        ArmChain::new(&pts)
    }

    /// Reference: every pair through the scalar closest-point routine, no shared scan code.
    fn reference(a: &ArmChain, b: &ArmChain, ra: &LinkRadii, rb: &LinkRadii) -> (f64, f64) {
        let mut axis = f64::INFINITY;
        let mut surface = f64::INFINITY;
        for i in 0..a.links {
            for j in 0..b.links {
                let d = closest_points(
                    &a.points[i],
                    &a.points[i + 1],
                    &b.points[j],
                    &b.points[j + 1],
                )
                .distance;
                axis = axis.min(d);
                surface = surface.min(d - ra.0[i] - rb.0[j]);
            }
        }
        (axis, surface)
    }

    #[test]
    fn matches_pairwise_reference_and_witnesses_are_consistent() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let a = random_chain(&mut rng, 8, Vector3::zeros());
            let b = random_chain(&mut rng, 8, Vector3::new(0.4, 0.1, 0.0));
            let d = arm_distance(&a, &b, &LinkRadii::GEN3, &LinkRadii::GEN3);
            let (axis, surface) = reference(&a, &b, &LinkRadii::GEN3, &LinkRadii::GEN3);
            assert!((d.axis.distance - axis).abs() < 1e-12);
            assert!((d.surface.distance - surface).abs() < 1e-12);
            assert!(((d.axis.witness_a - d.axis.witness_b).norm() - axis).abs() < 1e-12);
            if d.surface.distance > 0.0 {
                let gap = (d.surface.witness_a - d.surface.witness_b).norm();
                assert!((gap - d.surface.distance).abs() < 1e-9);
            }
            assert!((1..=7).contains(&d.axis.link_a) && (1..=7).contains(&d.axis.link_b));
            assert_eq!(axis_distance(&a, &b).distance, d.axis.distance);
        }
    }

    #[test]
    fn symmetric_and_rigidly_invariant() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..500 {
            let a = random_chain(&mut rng, 8, Vector3::zeros());
            let b = random_chain(&mut rng, 8, Vector3::new(0.5, 0.0, 0.0));
            let ab = arm_distance(&a, &b, &LinkRadii::GEN3, &LinkRadii::PAPER);
            let ba = arm_distance(&b, &a, &LinkRadii::PAPER, &LinkRadii::GEN3);
            assert!((ab.axis.distance - ba.axis.distance).abs() < 1e-12);
            assert!((ab.surface.distance - ba.surface.distance).abs() < 1e-12);

            let motion = Isometry3::from_parts(
                Translation3::new(
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-2.0..2.0),
                ),
                UnitQuaternion::from_euler_angles(
                    rng.gen_range(-3.0..3.0),
                    rng.gen_range(-1.5..1.5),
                    rng.gen_range(-3.0..3.0),
                ),
            );
            let moved = |c: &ArmChain| {
                let pts: Vec<_> = c.points[..=c.links].iter().map(|p| motion * p).collect();
                ArmChain::new(&pts)
            };
            let m = arm_distance(&moved(&a), &moved(&b), &LinkRadii::GEN3, &LinkRadii::PAPER);
            assert!((m.axis.distance - ab.axis.distance).abs() < 1e-12);
            assert!((m.surface.distance - ab.surface.distance).abs() < 1e-12);
        }
    }

    #[test]
    fn zero_length_link_is_handled() {
        // p5 = p6 as in the Gen3 model.
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 0.3),
            Point3::new(0.0, -0.01, 0.3),
            Point3::new(0.0, -0.01, 0.7),
            Point3::new(0.0, -0.02, 0.7),
            Point3::new(0.0, -0.02, 1.0),
            Point3::new(0.0, -0.02, 1.0),
            Point3::new(0.0, -0.02, 1.2),
        ];
        let a = ArmChain::new(&pts);
        let b = ArmChain::new(&pts.map(|p| p + Vector3::new(0.5, 0.0, 0.0)));
        let d = arm_distance(&a, &b, &LinkRadii::PAPER, &LinkRadii::PAPER);
        assert!((d.axis.distance - 0.5).abs() < 1e-12);
        assert!((d.surface.distance - 0.35).abs() < 1e-12);
    }
}
