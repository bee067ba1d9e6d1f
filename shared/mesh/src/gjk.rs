//! GJK distance between two support maps with an absolute tolerance, on parry's Voronoi simplex,
//! and EPA (parry's, with an absolute tolerance: [`crate::epa`]) for the penetration depth of
//! overlapping shapes.
//!
//! parry's own `gjk::closest_points` stops at a relative tolerance of about 5e-8, which on the
//! finely tessellated round hulls costs dozens of iterations, and after 100 iterations reports
//! "no intersection"; here the loop stops once the gap between its lower and upper bounds is
//! below [`TOLERANCE`] and returns the lower bound, so that it never overstates a clearance.

use crate::epa::{Epa, EpaSolver};
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d_f64::query::epa::EPA;
use parry3d_f64::query::gjk::{CSOPoint, VoronoiSimplex};
use parry3d_f64::shape::SupportMap;
use std::cell::{Cell, RefCell};

/// Absolute accuracy of a separation distance, metres.
pub const TOLERANCE: f64 = 1e-6;
const MAX_ITERATIONS: usize = 64;

/// Result of one query, points in the first shape's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Signed distance (negative: penetration depth) and the closest points.
    Closest(f64, Point3<f64>, Point3<f64>),
    /// Proven farther apart than the limit.
    Beyond,
}

/// Signed distance of `g2` placed at `pos12` in `g1`'s frame, or `Beyond` when provably
/// more than `limit` apart; the search starts along `towards_g2` (`g1`'s frame; the direction
/// between the shapes' origins when it is zero).
pub fn signed_distance(
    pos12: &Isometry3<f64>,
    g1: &dyn SupportMap,
    g2: &dyn SupportMap,
    limit: f64,
    towards_g2: &Vector3<f64>,
) -> Outcome {
    let mut simplex = VoronoiSimplex::new();
    let init = Unit::try_new(*towards_g2, 1e-12)
        .or_else(|| Unit::try_new(pos12.translation.vector, 1e-12))
        .unwrap_or(Vector3::x_axis());
    let first = CSOPoint::from_shapes(pos12, g1, g2, &init);
    simplex.reset(first);
    count(|c| c.gjk_queries += 1);
    // Every support point bounds the signed distance from below, penetration included: the
    // origin lies at most -lower inside the supporting half-space.
    let mut lower = -init.dot(&first.point.coords);
    if lower > limit {
        return Outcome::Beyond;
    }
    let mut proj = simplex.project_origin_and_reduce();
    for _ in 0..MAX_ITERATIONS {
        count(|c| c.gjk_iterations += 1);
        let Some((dir, upper)) = Unit::try_new_and_get(-proj.coords, 1e-12) else {
            return overlap(pos12, g1, g2, &simplex, lower, limit);
        };
        let support = CSOPoint::from_shapes(pos12, g1, g2, &dir);
        lower = lower.max(-dir.dot(&support.point.coords));
        if lower > limit {
            return Outcome::Beyond;
        }
        if upper - lower <= TOLERANCE || !simplex.add_point(support) {
            // The lower bound, not the simplex's distance: a clearance is never overstated.
            let (p1, p2) = witnesses(&simplex);
            return Outcome::Closest(lower.min(upper), p1, p2);
        }
        proj = simplex.project_origin_and_reduce();
        if simplex.dimension() == 3 {
            // The origin is inside the tetrahedron: the shapes overlap.
            return overlap(pos12, g1, g2, &simplex, lower, limit);
        }
    }
    let (p1, p2) = witnesses(&simplex);
    Outcome::Closest(lower, p1, p2)
}

thread_local! {
    /// EPA's buffers, grown once per thread and reused: no allocation per query after that.
    static SOLVER: RefCell<EpaSolver> = RefCell::new(EpaSolver::new());
    static PARRY_EPA: Cell<bool> = const { Cell::new(false) };
    static COUNTS: Cell<Counts> = const { Cell::new(Counts::ZERO) };
}

/// What the queries of this thread did since the last [`take_counts`]: the profile of the
/// cost (benchmarks; a counter increment per iteration, nothing else).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Counts {
    pub gjk_queries: u64,
    pub gjk_iterations: u64,
    pub epa_queries: u64,
    pub epa_iterations: u64,
}

impl Counts {
    const ZERO: Counts = Counts {
        gjk_queries: 0,
        gjk_iterations: 0,
        epa_queries: 0,
        epa_iterations: 0,
    };
}

/// The counts of this thread since the last call, reset.
pub fn take_counts() -> Counts {
    COUNTS.with(|c| c.replace(Counts::ZERO))
}

pub(crate) fn count(f: impl FnOnce(&mut Counts)) {
    COUNTS.with(|c| {
        let mut v = c.get();
        f(&mut v);
        c.set(v);
    });
}

/// Runs `f` with parry's own EPA for the overlapping case, as before [`crate::epa`] (its
/// tolerance of 100 machine epsilons, its lower bound of the depth, contact reported on
/// failure): the reference of the comparisons in tests and benchmarks.
pub fn with_parry_epa<T>(f: impl FnOnce() -> T) -> T {
    struct Reset(bool);
    impl Drop for Reset {
        fn drop(&mut self) {
            PARRY_EPA.with(|p| p.set(self.0));
        }
    }
    let _reset = Reset(PARRY_EPA.with(|p| p.replace(true)));
    f()
}

fn parry_overlap(
    pos12: &Isometry3<f64>,
    g1: &dyn SupportMap,
    g2: &dyn SupportMap,
    simplex: &VoronoiSimplex,
) -> Outcome {
    match EPA::new().closest_points(pos12, g1, g2, simplex) {
        Some((p1, p2, normal)) => Outcome::Closest((p2 - p1).dot(&normal), p1, p2),
        None => {
            let (p1, p2) = witnesses(simplex);
            Outcome::Closest(0.0, p1, p2)
        }
    }
}

/// The overlapping case: minus EPA's upper bound of the penetration depth, or GJK's lower
/// bound of the signed distance, whichever is larger (both bound it from below); `Beyond`
/// once EPA proves the pair no closer than `limit`.
fn overlap(
    pos12: &Isometry3<f64>,
    g1: &dyn SupportMap,
    g2: &dyn SupportMap,
    simplex: &VoronoiSimplex,
    lower: f64,
    limit: f64,
) -> Outcome {
    if PARRY_EPA.with(|p| p.get()) {
        return parry_overlap(pos12, g1, g2, simplex);
    }
    if lower >= limit {
        return Outcome::Beyond;
    }
    let epa = SOLVER.with(|e| match e.try_borrow_mut() {
        Ok(mut e) => e.depth(pos12, g1, g2, simplex, -limit),
        // Re-entered on this thread (cannot happen: nothing here calls back): a fresh one.
        Err(_) => EpaSolver::new().depth(pos12, g1, g2, simplex, -limit),
    });
    match epa {
        // Both bound the signed distance from below (lower is -inf when GJK had no bound yet).
        Epa::Depth(depth, p1, p2) => Outcome::Closest((-depth).max(lower.min(0.0)), p1, p2),
        Epa::Beyond => Outcome::Beyond,
        // EPA gives up only on touching, degenerate contacts: GJK's bound, at most contact
        // (contact when GJK has no bound yet: the origin was its very first support point).
        Epa::Failed => {
            let (p1, p2) = witnesses(simplex);
            let d = if lower.is_finite() {
                lower.min(0.0)
            } else {
                0.0
            };
            Outcome::Closest(d, p1, p2)
        }
    }
}

fn witnesses(simplex: &VoronoiSimplex) -> (Point3<f64>, Point3<f64>) {
    let (mut p1, mut p2) = (Point3::origin(), Point3::origin());
    for i in 0..simplex.dimension() + 1 {
        let c = simplex.proj_coord(i);
        let pt = simplex.point(i);
        p1 += pt.orig1.coords * c;
        p2 += pt.orig2.coords * c;
    }
    (p1, p2)
}
