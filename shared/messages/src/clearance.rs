//! Clearance: the analytical minimum distance between the arms (distance's output): the minimum
//! over every pair of arms at the top (what two-arm consumers read), and every pair's own.

use crate::geometry::VALID;
use crate::stamps::Stamps;
use crate::MAX_PAIRS;
use iceoryx2::prelude::*;

/// The closest pair of links and the distance between them.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::ClosestPair")]
pub struct ClosestPair {
    /// Metres; axis: between link axes, surface: between capsules (negative = penetration).
    pub distance_m: f64,
    /// Closest point on the pair's lower arm's link and on its other arm's link, arm 1's frame,
    /// metres.
    pub witness: [[f64; 3]; 2],
    /// 1-based link of the lower arm and of the other arm (8 = tool); 0 = none.
    pub link: [u8; 2],
    /// 1-based numbers of the pair's two arms, the lower first (`[1, 2]` for two arms); 0 = none.
    pub arms: [u8; 2],
    pub _pad: [u8; 4],
}

impl ClosestPair {
    pub const NONE: ClosestPair = ClosestPair {
        distance_m: f64::NAN,
        witness: [[f64::NAN; 3]; 2],
        link: [0; 2],
        arms: [0; 2],
        _pad: [0; 4],
    };
}

/// One pair of arms' clearance: what the top of [`Clearance`] carries for the closest pair.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::PairClearance")]
pub struct PairClearance {
    pub axis: ClosestPair,
    pub surface: ClosestPair,
    /// Only with [`MESH_VALID`] on the Clearance.
    pub mesh: ClosestPair,
    /// d/dt of this pair's `axis.distance_m` (m/s); only with [`RATES_VALID`].
    pub axis_rate_m_s: f64,
    /// d/dt of this pair's `surface.distance_m` (m/s); only with [`RATES_VALID`].
    pub surface_rate_m_s: f64,
}

impl PairClearance {
    pub const NONE: PairClearance = PairClearance {
        axis: ClosestPair::NONE,
        surface: ClosestPair::NONE,
        mesh: ClosestPair::NONE,
        axis_rate_m_s: f64::NAN,
        surface_rate_m_s: f64::NAN,
    };
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::Clearance")]
pub struct Clearance {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Axis-to-axis (the paper's line-segment model): the minimum over every pair, `arms`
    /// naming the pair.
    pub axis: ClosestPair,
    /// Capsule surfaces with per-link radii: the minimum over every pair.
    pub surface: ClosestPair,
    /// [`VALID`] when both distances are exact results of valid geometry.
    pub flags: u32,
    /// [`crate::reason`] bits.
    pub reason: u32,
    /// d/dt of `axis.distance_m` for its closest pair (m/s, negative = closing; the one-sided
    /// rate, the most closing, where the pair switches: docs/prediction.md); only with
    /// [`RATES_VALID`].
    pub axis_rate_m_s: f64,
    /// d/dt of `surface.distance_m` for its closest pair (m/s); only with [`RATES_VALID`].
    pub surface_rate_m_s: f64,
    /// Mesh surface clearance: between the convex hulls of the Gen3 link meshes (negative =
    /// penetration depth), witnesses in robot 1's frame; `link` holds the closest *bodies*,
    /// 0 = base .. 7 = bracelet, 8 = tool (docs/geometry.md). Only with [`MESH_VALID`] (the
    /// distance stage's opt-in `[distance] mesh = true`).
    pub mesh: ClosestPair,
    /// Pairs carried in `pairs`: 1 for two arms, 3 for three, 6 for four (0 on an invalid
    /// sample that carries none).
    pub pair_count: u8,
    /// The ArmGeometry's `bad_arms` (bit k: arm k + 1 invalid or lost).
    pub bad_arms: u8,
    /// The ArmGeometry's `lagging_arms` (the arms a `stale_input` FAULT names).
    pub lagging_arms: u8,
    pub _pad_pairs: [u8; 5],
    /// Every pair's clearance in [`crate::PAIRS`] order, the first `pair_count` set; the top
    /// fields are the minimum over them (axis, surface and mesh each their own minimum, the
    /// rates those of the pair that gives it).
    pub pairs: [PairClearance; MAX_PAIRS],
}

/// Clearance: both rates are exact results of valid point velocities.
pub const RATES_VALID: u32 = 1 << 1;
/// Clearance: `mesh` is the mesh clearance of this sample's geometry.
pub const MESH_VALID: u32 = 1 << 2;

impl Clearance {
    pub fn invalid(seq: u64, t_acquired_ns: u64, stamps: Stamps, reason: u32) -> Self {
        Clearance {
            seq,
            t_acquired_ns,
            stamps,
            axis: ClosestPair::NONE,
            surface: ClosestPair::NONE,
            flags: 0,
            reason,
            axis_rate_m_s: f64::NAN,
            surface_rate_m_s: f64::NAN,
            mesh: ClosestPair::NONE,
            pair_count: 0,
            bad_arms: 0,
            lagging_arms: 0,
            _pad_pairs: [0; 5],
            pairs: [PairClearance::NONE; MAX_PAIRS],
        }
    }

    /// The pairs this sample carries.
    pub fn pairs(&self) -> &[PairClearance] {
        &self.pairs[..(self.pair_count as usize).min(MAX_PAIRS)]
    }

    pub fn is_valid(&self) -> bool {
        self.flags & VALID != 0 && self.reason & crate::reason::BLOCKING == 0
    }

    /// The rates of a valid sample, if they are there and finite.
    pub fn rates(&self) -> Option<(f64, f64)> {
        let ok = self.is_valid()
            && self.flags & RATES_VALID != 0
            && self.axis_rate_m_s.is_finite()
            && self.surface_rate_m_s.is_finite();
        ok.then_some((self.axis_rate_m_s, self.surface_rate_m_s))
    }

    /// The mesh clearance of a valid sample, if it carries one (finite).
    pub fn mesh(&self) -> Option<&ClosestPair> {
        let ok =
            self.is_valid() && self.flags & MESH_VALID != 0 && self.mesh.distance_m.is_finite();
        ok.then_some(&self.mesh)
    }
}
