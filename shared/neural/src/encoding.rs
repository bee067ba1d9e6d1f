//! Feature encodings of one two-arm configuration: the single definition of the network inputs.
//! `clearance datagen` writes these features for training, so the Python script never
//! re-implements them; inputs come from joint angles, base pose and forward kinematics only,
//! never from the distance computation (the network stays an independent estimate).

use crate::error::NeuralError;
use clearance_kinematics::gen3::fk_kernel;
use clearance_kinematics::{BasePose, JOINTS, POINTS};

/// Largest feature vector of any encoding.
pub const MAX_FEATURES: usize = 97;

/// Raw columns of one configuration, in the CSV order of docs/architecture.md:
/// base_x, base_y, base_z, base_yaw, r1_q1..r1_q7, r2_q1..r2_q7.
pub const RAW_COLUMNS: usize = 4 + 2 * JOINTS;

/// One configuration as the network sees it before encoding.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawInput<'a> {
    pub q1: &'a [f64; JOINTS],
    pub q2: &'a [f64; JOINTS],
    pub base: &'a BasePose,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// The paper's input: sin and cos of joints 1-4 of each arm (16). Blind to the base pose.
    SinCos8,
    /// sin and cos of all 14 joints, then base x, y, z, sin yaw, cos yaw (33).
    SinCos14Base,
    /// The 16 FK model points p0..p7 of robot 1 then robot 2, x, y, z each, robot 1 frame (48).
    FkPoints48,
    /// FkPoints48, then the 49 distances between link midpoints (robot 1 link i, robot 2 link j,
    /// row-major): a cheap proxy, not the segment distances themselves (97).
    FkPoints48Mid49,
    /// FkPoints48, then per link pair (row-major) the smallest of the 25 distances between 5
    /// points spaced evenly along each link (ends included): a sampled proxy that overestimates
    /// the segment distance by up to a few centimetres; no closest-point solving (97).
    FkPoints48Sampled49,
}

/// Points sampled along each link by [`Encoding::FkPoints48Sampled49`].
pub const LINK_SAMPLES: usize = 5;

impl Encoding {
    pub const ALL: [Encoding; 5] = [
        Encoding::SinCos8,
        Encoding::SinCos14Base,
        Encoding::FkPoints48,
        Encoding::FkPoints48Mid49,
        Encoding::FkPoints48Sampled49,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Encoding::SinCos8 => "sincos8",
            Encoding::SinCos14Base => "sincos14+base",
            Encoding::FkPoints48 => "fkpoints48",
            Encoding::FkPoints48Mid49 => "fkpoints48+mid49",
            Encoding::FkPoints48Sampled49 => "fkpoints48+sampled49",
        }
    }

    pub fn parse(name: &str) -> Result<Self, NeuralError> {
        Self::ALL
            .into_iter()
            .find(|e| e.name() == name)
            .ok_or_else(|| NeuralError::UnknownEncoding(name.to_string()))
    }

    /// Number of features.
    pub fn features(self) -> usize {
        match self {
            Encoding::SinCos8 => 16,
            Encoding::SinCos14Base => 33,
            Encoding::FkPoints48 => 48,
            Encoding::FkPoints48Mid49 | Encoding::FkPoints48Sampled49 => 97,
        }
    }

    /// Whether the encoding sees robot 2's base pose.
    pub fn sees_base(self) -> bool {
        !matches!(self, Encoding::SinCos8)
    }

    /// Writes the features of `input` into `out[..self.features()]`. Rejects non-finite inputs.
    pub fn encode(self, input: RawInput<'_>, out: &mut [f32]) -> Result<(), NeuralError> {
        check_finite(input)?;
        let out = &mut out[..self.features()];
        match self {
            Encoding::SinCos8 => {
                for (k, q) in input.q1[..4].iter().chain(&input.q2[..4]).enumerate() {
                    let (s, c) = q.sin_cos();
                    out[2 * k] = s as f32;
                    out[2 * k + 1] = c as f32;
                }
            }
            Encoding::SinCos14Base => {
                for (k, q) in input.q1.iter().chain(input.q2).enumerate() {
                    let (s, c) = q.sin_cos();
                    out[2 * k] = s as f32;
                    out[2 * k + 1] = c as f32;
                }
                let base = input.base;
                let yaw = base_yaw(base);
                out[28] = base.position[0] as f32;
                out[29] = base.position[1] as f32;
                out[30] = base.position[2] as f32;
                out[31] = yaw.sin() as f32;
                out[32] = yaw.cos() as f32;
            }
            Encoding::FkPoints48 | Encoding::FkPoints48Mid49 | Encoding::FkPoints48Sampled49 => {
                let (a, b) = arm_points(input);
                for (k, p) in a.iter().chain(&b).enumerate() {
                    for d in 0..3 {
                        out[3 * k + d] = p[d] as f32;
                    }
                }
                if self == Encoding::FkPoints48Mid49 {
                    let mid = |pts: &[[f64; 3]; POINTS], i: usize| {
                        std::array::from_fn::<f64, 3, _>(|d| 0.5 * (pts[i][d] + pts[i + 1][d]))
                    };
                    for i in 0..JOINTS {
                        let ma = mid(&a, i);
                        for j in 0..JOINTS {
                            let mb = mid(&b, j);
                            let d2: f64 = (0..3).map(|d| (ma[d] - mb[d]).powi(2)).sum();
                            out[48 + JOINTS * i + j] = d2.sqrt() as f32;
                        }
                    }
                }
                if self == Encoding::FkPoints48Sampled49 {
                    let (sa, sb) = (link_samples(&a), link_samples(&b));
                    for i in 0..JOINTS {
                        for j in 0..JOINTS {
                            let mut best = f64::INFINITY;
                            for pa in &sa[i] {
                                for pb in &sb[j] {
                                    let d2: f64 = (0..3).map(|d| (pa[d] - pb[d]).powi(2)).sum();
                                    best = best.min(d2);
                                }
                            }
                            out[48 + JOINTS * i + j] = best.sqrt() as f32;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Encodes a raw row in the CSV order (`RAW_COLUMNS` numbers, see [`RAW_COLUMNS`]).
    pub fn encode_row(self, row: &[f64; RAW_COLUMNS], out: &mut [f32]) -> Result<(), NeuralError> {
        let (base, q1, q2) = split_row(row);
        self.encode(
            RawInput {
                q1: &q1,
                q2: &q2,
                base: &base,
            },
            out,
        )
    }
}

impl std::fmt::Display for Encoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Base pose and joint angles of a raw row in the CSV order.
pub fn split_row(row: &[f64; RAW_COLUMNS]) -> (BasePose, [f64; JOINTS], [f64; JOINTS]) {
    let base = BasePose::from_xyz_yaw(row[0], row[1], row[2], row[3]);
    let q1 = std::array::from_fn(|j| row[4 + j]);
    let q2 = std::array::from_fn(|j| row[4 + JOINTS + j]);
    (base, q1, q2)
}

/// Yaw of a base pose about robot 1's z axis.
fn base_yaw(base: &BasePose) -> f64 {
    base.axes[0][1].atan2(base.axes[0][0])
}

fn arm_points(input: RawInput<'_>) -> ([[f64; 3]; POINTS], [[f64; 3]; POINTS]) {
    let (a, _) = fk_kernel(input.q1, [0.0; 3], BasePose::IDENTITY.axes);
    let (b, _) = fk_kernel(input.q2, input.base.position, input.base.axes);
    (a, b)
}

/// [`LINK_SAMPLES`] points spaced evenly along each of the 7 links of one arm, ends included.
fn link_samples(pts: &[[f64; 3]; POINTS]) -> [[[f64; 3]; LINK_SAMPLES]; JOINTS] {
    std::array::from_fn(|i| {
        std::array::from_fn(|k| {
            let t = k as f64 / (LINK_SAMPLES - 1) as f64;
            std::array::from_fn(|d| pts[i][d] + t * (pts[i + 1][d] - pts[i][d]))
        })
    })
}

fn check_finite(input: RawInput<'_>) -> Result<(), NeuralError> {
    let joints = input
        .q1
        .iter()
        .map(|&v| ("r1", v))
        .chain(input.q2.iter().map(|&v| ("r2", v)));
    for (k, (arm, value)) in joints.enumerate() {
        if !value.is_finite() {
            return Err(NeuralError::InvalidInput {
                field: format!("{arm}_q{}", k % JOINTS + 1),
                value,
            });
        }
    }
    let base = input.base;
    let base_values = base.position.iter().chain(base.axes.iter().flatten());
    for (k, &value) in base_values.enumerate() {
        if !value.is_finite() {
            let field = if k < 3 {
                ["base_x", "base_y", "base_z"][k].to_string()
            } else {
                format!("base rotation element {}", k - 3)
            };
            return Err(NeuralError::InvalidInput { field, value });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_kinematics::forward;

    const Q1: [f64; 7] = [0.3, -1.0, 2.0, 1.2, -0.4, 0.9, 3.0];
    const Q2: [f64; 7] = [-2.0, 0.5, 0.1, -1.9, 1.4, -0.2, 0.0];

    fn input(base: &BasePose) -> RawInput<'_> {
        RawInput {
            q1: &Q1,
            q2: &Q2,
            base,
        }
    }

    #[test]
    fn names_round_trip_and_lengths_fit() {
        for e in Encoding::ALL {
            assert_eq!(Encoding::parse(e.name()).unwrap(), e);
            assert!(e.features() <= MAX_FEATURES);
        }
        assert!(matches!(
            Encoding::parse("fkpoints"),
            Err(NeuralError::UnknownEncoding(_))
        ));
    }

    #[test]
    fn fk_points_match_forward_kinematics() {
        let base = BasePose::from_xyz_yaw(0.8, -0.2, 0.03, 2.5);
        let mut out = [0f32; MAX_FEATURES];
        Encoding::FkPoints48Mid49
            .encode(input(&base), &mut out)
            .unwrap();
        let a = forward(&Q1, &BasePose::IDENTITY);
        let b = forward(&Q2, &base);
        for (k, p) in a.points.iter().chain(&b.points).enumerate() {
            for d in 0..3 {
                assert!((out[3 * k + d] as f64 - p[d]).abs() < 1e-6);
            }
        }
        // Midpoint distance of robot 1 link 3 and robot 2 link 5.
        let ma = (a.points[2].coords + a.points[3].coords) * 0.5;
        let mb = (b.points[4].coords + b.points[5].coords) * 0.5;
        assert!((out[48 + 7 * 2 + 4] as f64 - (ma - mb).norm()).abs() < 1e-6);
    }

    #[test]
    fn sampled_proxy_bounds_the_segment_distance_from_above() {
        use clearance_geometry::segment::segment_distance_sq;
        let base = BasePose::from_xyz_yaw(0.8, -0.2, 0.03, 2.5);
        let mut out = [0f32; MAX_FEATURES];
        Encoding::FkPoints48Sampled49
            .encode(input(&base), &mut out)
            .unwrap();
        let a = forward(&Q1, &BasePose::IDENTITY);
        let b = forward(&Q2, &base);
        for i in 0..JOINTS {
            for j in 0..JOINTS {
                let p = |v: &nalgebra::Point3<f64>| [v.x, v.y, v.z];
                let exact = segment_distance_sq(
                    p(&a.points[i]),
                    p(&a.points[i + 1]),
                    p(&b.points[j]),
                    p(&b.points[j + 1]),
                )
                .sqrt();
                let proxy = out[48 + JOINTS * i + j] as f64;
                let len =
                    (a.points[i + 1] - a.points[i]).norm() + (b.points[j + 1] - b.points[j]).norm();
                assert!(proxy >= exact - 1e-6, "pair {i},{j}: {proxy} < {exact}");
                assert!(
                    proxy <= exact + len / 4.0 + 1e-6,
                    "pair {i},{j}: {proxy} vs {exact}"
                );
            }
        }
        // The link ends are samples: link 1 of robot 1 starts at p0.
        let d00 = (a.points[0] - b.points[0]).norm();
        assert!(out[48] as f64 <= d00 + 1e-6);
    }

    #[test]
    fn sincos_layout() {
        let base = BasePose::from_xyz_yaw(0.8, -0.2, 0.03, 2.5);
        let mut out = [0f32; MAX_FEATURES];
        Encoding::SinCos14Base
            .encode(input(&base), &mut out)
            .unwrap();
        assert_eq!(out[2 * 8], (Q2[1].sin()) as f32);
        assert_eq!(out[2 * 8 + 1], (Q2[1].cos()) as f32);
        assert!((out[31] - 2.5f32.sin()).abs() < 1e-6 && (out[32] - 2.5f32.cos()).abs() < 1e-6);
        assert_eq!(out[28..31], [0.8, -0.2, 0.03]);
        Encoding::SinCos8.encode(input(&base), &mut out).unwrap();
        assert_eq!(out[8], Q2[0].sin() as f32);
        assert_eq!(out[15], Q2[3].cos() as f32);
    }

    #[test]
    fn encode_row_uses_csv_order() {
        let mut row = [0.0; RAW_COLUMNS];
        row[..4].copy_from_slice(&[0.8, -0.2, 0.03, 2.5]);
        row[4..11].copy_from_slice(&Q1);
        row[11..].copy_from_slice(&Q2);
        let base = BasePose::from_xyz_yaw(0.8, -0.2, 0.03, 2.5);
        let (mut a, mut b) = ([0f32; MAX_FEATURES], [0f32; MAX_FEATURES]);
        Encoding::FkPoints48.encode_row(&row, &mut a).unwrap();
        Encoding::FkPoints48.encode(input(&base), &mut b).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn non_finite_input_is_named() {
        let base = BasePose::IDENTITY;
        let mut q2 = Q2;
        q2[5] = f64::NAN;
        let mut out = [0f32; MAX_FEATURES];
        let err = Encoding::FkPoints48
            .encode(
                RawInput {
                    q1: &Q1,
                    q2: &q2,
                    base: &base,
                },
                &mut out,
            )
            .unwrap_err();
        assert!(err.to_string().contains("r2_q6"), "{err}");
        let mut base = BasePose::IDENTITY;
        base.position[1] = f64::INFINITY;
        let err = Encoding::SinCos8
            .encode(input(&base), &mut out)
            .unwrap_err();
        assert!(err.to_string().contains("base_y"), "{err}");
    }
}
