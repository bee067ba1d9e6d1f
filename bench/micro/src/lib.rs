//! Inputs shared by the microbenchmarks and the CLI throughput script: configurations drawn by
//! the uniform protocol of docs/gen3.md (each joint uniform in its range, robot 2's base uniform in
//! x 0.4..1.2 m, y -0.4..0.4 m, z -0.05..0.05 m, yaw -pi..pi).

use clearance_geometry::ArmChain;
use clearance_kinematics::{forward, ArmsConfig, BasePose, ConfigRow, JOINTS, JOINT_LIMITS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::{self, Write};

/// `n` configurations from `seed`.
pub fn uniform_configs(n: usize, seed: u64) -> Vec<ConfigRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| uniform_config(&mut rng)).collect()
}

/// What the kernel benchmarks time: configurations, robot 2's base poses, and both arms' chains.
pub struct KernelInputs {
    pub configs: Vec<ConfigRow>,
    pub bases: Vec<BasePose>,
    pub chains: Vec<(ArmChain, ArmChain)>,
}

/// `n` uniform configurations from `seed`, with their base poses and forward kinematics.
pub fn kernel_inputs(n: usize, seed: u64) -> KernelInputs {
    let configs = uniform_configs(n, seed);
    let bases: Vec<BasePose> = configs
        .iter()
        .map(|r| BasePose::from_xyz_yaw(r.base[0], r.base[1], r.base[2], r.base[3]))
        .collect();
    let chains = configs
        .iter()
        .zip(&bases)
        .map(|(r, b)| {
            (
                ArmChain::new(&forward(&r.q1, &BasePose::IDENTITY).points),
                ArmChain::new(&forward(&r.q2, b).points),
            )
        })
        .collect();
    KernelInputs {
        configs,
        bases,
        chains,
    }
}

pub fn uniform_config(rng: &mut impl Rng) -> ConfigRow {
    let mut joints = || -> [f64; JOINTS] {
        std::array::from_fn(|j| {
            let l = JOINT_LIMITS[j].unwrap_or(PI);
            rng.gen_range(-l..l)
        })
    };
    let (q1, q2) = (joints(), joints());
    ConfigRow {
        base: [
            rng.gen_range(0.4..1.2),
            rng.gen_range(-0.4..0.4),
            rng.gen_range(-0.05..0.05),
            rng.gen_range(-PI..PI),
        ],
        q1,
        q2,
    }
}

/// The CSV header of the configuration schema.
pub fn csv_header() -> String {
    let mut h: Vec<String> = ["base_x", "base_y", "base_z", "base_yaw"]
        .map(String::from)
        .into();
    for arm in 1..=2 {
        h.extend((1..=JOINTS).map(|j| format!("r{arm}_q{j}")));
    }
    h.join(",")
}

/// Writes `rows` configurations as CSV with 6 decimals (micrometres, microradians: finer
/// than the arm's sensors), the header first.
pub fn write_csv(mut w: impl Write, rows: usize, seed: u64) -> io::Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    writeln!(w, "{}", csv_header())?;
    let mut line = String::with_capacity(256);
    for _ in 0..rows {
        let c = uniform_config(&mut rng);
        line.clear();
        for (i, v) in c.base.iter().chain(&c.q1).chain(&c.q2).enumerate() {
            use std::fmt::Write as _;
            if i > 0 {
                line.push(',');
            }
            write!(line, "{v:.6}").expect("writing to a String");
        }
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// `n` configurations of `count` arms (2 to 4) from `seed`: every arm's joints uniform in their
/// ranges; arm 2's base by the uniform protocol; arms 3 and 4 likewise, turned by +90 and -90
/// degrees about arm 1's base (carts around one table, every pair within reach sometimes).
pub fn arms_configs(n: usize, count: usize, seed: u64) -> Vec<ArmsConfig> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| arms_row(&mut rng, count).1).collect()
}

/// One configuration of [`arms_configs`]: the bases (x, y, z, yaw) of arms 2..`count` and the
/// joints of every arm, in the N-arm CSV's column order, and the configuration.
pub fn arms_row(rng: &mut impl Rng, count: usize) -> (Vec<f64>, ArmsConfig) {
    let mut c = ArmsConfig::new(count).expect("2 to 4 arms");
    let (mut bases, mut joints) = (Vec::new(), Vec::new());
    for arm in 0..count {
        let r = uniform_config(rng);
        c.set_joints(arm, &r.q1);
        joints.extend(r.q1);
        if arm > 0 {
            let turn = [0.0, 0.0, FRAC_PI_2, -FRAC_PI_2][arm];
            let (s, co) = turn.sin_cos();
            let [x, y, z, yaw] = r.base;
            let b = [co * x - s * y, s * x + co * y, z, yaw + turn];
            c.set_base(arm, &BasePose::from_xyz_yaw(b[0], b[1], b[2], b[3]));
            bases.extend(b);
        }
    }
    bases.extend(joints);
    (bases, c)
}

/// The CSV header of `count` arms (3 or 4): `r{k}_base_x, _y, _z, _yaw` of arms 2..`count`,
/// then every arm's joints.
pub fn arms_csv_header(count: usize) -> String {
    let mut h: Vec<String> = Vec::new();
    for arm in 2..=count {
        h.extend(["x", "y", "z", "yaw"].map(|f| format!("r{arm}_base_{f}")));
    }
    for arm in 1..=count {
        h.extend((1..=JOINTS).map(|j| format!("r{arm}_q{j}")));
    }
    h.join(",")
}

/// Writes `rows` configurations of `count` arms ([`arms_configs`]' layout) as CSV with 6
/// decimals, the header first.
pub fn write_arms_csv(mut w: impl Write, rows: usize, seed: u64, count: usize) -> io::Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    writeln!(w, "{}", arms_csv_header(count))?;
    let mut line = String::with_capacity(512);
    for _ in 0..rows {
        let (values, _) = arms_row(&mut rng, count);
        line.clear();
        for (i, v) in values.iter().enumerate() {
            use std::fmt::Write as _;
            if i > 0 {
                line.push(',');
            }
            write!(line, "{v:.6}").expect("writing to a String");
        }
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}
