//! The sampling protocol: joint ranges, robot 2's base box and the near-collision share.

use clearance_kinematics::{ConfigRow, JOINTS, JOINT_LIMITS};
use rand::Rng;
use serde::Serialize;
use std::f64::consts::PI;

/// A half-open interval [lo, hi).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
}

impl Range {
    pub const fn new(lo: f64, hi: f64) -> Self {
        Range { lo, hi }
    }

    fn sample(self, rng: &mut impl Rng) -> f64 {
        if self.hi > self.lo {
            rng.gen_range(self.lo..self.hi)
        } else {
            self.lo
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Protocol {
    pub name: String,
    /// Range of each joint (both arms): the Gen3 limits, [-pi, pi) for continuous joints.
    pub joints: [Range; JOINTS],
    pub base_x: Range,
    pub base_y: Range,
    pub base_z: Range,
    pub base_yaw: Range,
    /// Share of samples drawn from the protocol conditioned on an axis distance below
    /// `near_below_m` (targeted near-collision sampling); the rest is the plain protocol.
    pub near_share: f64,
    pub near_below_m: f64,
}

impl Protocol {
    /// docs/gen3.md's uniform protocol, the held-out evaluation protocol.
    pub fn uniform() -> Self {
        Protocol {
            name: "uniform".into(),
            joints: JOINT_LIMITS.map(|l| match l {
                Some(limit) => Range::new(-limit, limit),
                None => Range::new(-PI, PI),
            }),
            base_x: Range::new(0.4, 1.2),
            base_y: Range::new(-0.4, 0.4),
            base_z: Range::new(-0.05, 0.05),
            base_yaw: Range::new(-PI, PI),
            near_share: 0.0,
            near_below_m: 0.25,
        }
    }

    /// Checks ranges and shares; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let named = [
            ("base_x", self.base_x),
            ("base_y", self.base_y),
            ("base_z", self.base_z),
            ("base_yaw", self.base_yaw),
        ];
        let joints = self.joints.iter().enumerate().map(|(i, r)| (i, *r));
        for (name, r) in named
            .iter()
            .map(|(n, r)| (n.to_string(), *r))
            .chain(joints.map(|(i, r)| (format!("joint {}", i + 1), r)))
        {
            if !(r.lo.is_finite() && r.hi.is_finite() && r.lo <= r.hi) {
                return Err(format!(
                    "{name} range [{}, {}) is empty or not finite",
                    r.lo, r.hi
                ));
            }
        }
        if !(0.0..1.0).contains(&self.near_share) {
            return Err(format!("near share {} must be in [0, 1)", self.near_share));
        }
        if !(self.near_below_m > 0.0 && self.near_below_m.is_finite()) {
            return Err(format!(
                "near distance {} m must be positive",
                self.near_below_m
            ));
        }
        Ok(())
    }

    /// One configuration of the plain protocol.
    pub fn sample(&self, rng: &mut impl Rng) -> ConfigRow {
        ConfigRow {
            base: [
                self.base_x.sample(rng),
                self.base_y.sample(rng),
                self.base_z.sample(rng),
                self.base_yaw.sample(rng),
            ],
            q1: std::array::from_fn(|j| self.joints[j].sample(rng)),
            q2: std::array::from_fn(|j| self.joints[j].sample(rng)),
        }
    }

    /// One configuration of `count` arms as an input row (`generate::arms_row_len` values):
    /// the base of every arm from the second drawn like robot 2's (x, y, z, yaw from the base
    /// box, each arm independently), then every arm's joints.
    pub fn sample_arms(&self, rng: &mut impl Rng, count: usize) -> Vec<f64> {
        let mut row = Vec::with_capacity(4 * (count - 1) + JOINTS * count);
        for _ in 1..count {
            for r in [self.base_x, self.base_y, self.base_z, self.base_yaw] {
                row.push(r.sample(rng));
            }
        }
        for _ in 0..count {
            row.extend(self.joints.iter().map(|r| r.sample(rng)));
        }
        row
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn uniform_samples_stay_in_range() {
        let p = Protocol::uniform();
        p.validate().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..1000 {
            let row = p.sample(&mut rng);
            assert!((0.4..1.2).contains(&row.base[0]));
            assert!((-0.05..0.05).contains(&row.base[2]));
            assert!(row.q1[1].abs() <= 2.24 && row.q2[3].abs() <= 2.57 && row.q2[5].abs() <= 2.09);
        }
    }

    #[test]
    fn invalid_protocols_are_named() {
        let mut p = Protocol::uniform();
        p.base_y = Range::new(0.5, 0.1);
        assert!(p.validate().unwrap_err().contains("base_y"));
        let mut p = Protocol::uniform();
        p.near_share = 1.0;
        assert!(p.validate().unwrap_err().contains("near share"));
    }
}
