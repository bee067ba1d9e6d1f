//! `clearance distance` with joint velocities: the rate columns, against the library and against
//! central finite differences of the command's own distances.

use clearance_kinematics::{BasePose, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

fn names(prefix: &str) -> Vec<String> {
    (1..=2)
        .flat_map(|arm| (1..=7).map(move |j| format!("r{arm}_{prefix}{j}")))
        .collect()
}

fn header(extra: &[&str], velocities: bool) -> String {
    let mut h: Vec<String> = ["base_x", "base_y", "base_z", "base_yaw"]
        .map(String::from)
        .into();
    h.extend(extra.iter().map(|s| s.to_string()));
    h.extend(names("q"));
    if velocities {
        h.extend(names("dq"));
    }
    h.join(",")
}

/// A configuration of the uniform protocol and joint velocities up to the MoveIt hard limits.
fn random_motion(rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let mut c = vec![
        rng.gen_range(0.4..1.2),
        rng.gen_range(-0.4..0.4),
        rng.gen_range(-0.05..0.05),
        rng.gen_range(-PI..PI),
    ];
    let limits = [3.0, 2.0, 3.0, 2.3, 3.0, 1.9, 3.0];
    for _ in 0..2 {
        c.extend(limits.iter().map(|l| rng.gen_range(-l..*l)));
    }
    let dq = (0..14).map(|_| rng.gen_range(-1.16..1.16)).collect();
    (c, dq)
}

fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

fn run(input: &Path, output: &Path) -> Output {
    Command::new(BIN)
        .args(["distance", "-i", input.to_str().unwrap()])
        .args(["-o", output.to_str().unwrap()])
        .output()
        .unwrap()
}

fn table(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let h = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (h, rows)
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

#[test]
fn rates_equal_the_library_and_central_differences() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let h = 1e-6;
    let motions: Vec<_> = (0..400).map(|_| random_motion(&mut rng)).collect();
    // Each motion three times: at t = 0 with its velocities, and moved by -h and +h (the
    // velocity columns of those rows are the same; only their distances are used).
    let mut text = header(&[], true) + "\n";
    for (c, dq) in &motions {
        for t in [0.0, -h, h] {
            let mut moved = c.clone();
            for j in 0..14 {
                moved[4 + j] += dq[j] * t;
            }
            text += &format!("{},{}\n", join(&moved), join(dq));
        }
    }
    let input = dir.path().join("in.csv");
    std::fs::write(&input, text).unwrap();
    let out = dir.path().join("out.csv");
    let o = run(&input, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (head, rows) = table(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(
        head[32..],
        [
            "axis_distance_m",
            "surface_distance_m",
            "link_r1",
            "link_r2",
            "axis_distance_rate_m_s",
            "surface_distance_rate_m_s"
        ]
    );
    let (axis, rate, links) = (
        col(&head, "axis_distance_m"),
        col(&head, "axis_distance_rate_m_s"),
        (col(&head, "link_r1"), col(&head, "link_r2")),
    );
    let f = |r: &Vec<String>, i: usize| r[i].parse::<f64>().unwrap();
    let scene = Scene::default();
    let mut checked = 0;
    for (k, (c, dq)) in motions.iter().enumerate() {
        let (now, minus, plus) = (&rows[3 * k], &rows[3 * k + 1], &rows[3 * k + 2]);
        let base = BasePose::from_xyz_yaw(c[0], c[1], c[2], c[3]);
        let lib = scene.evaluate_rates(
            c[4..11].try_into().unwrap(),
            dq[..7].try_into().unwrap(),
            c[11..18].try_into().unwrap(),
            dq[7..].try_into().unwrap(),
            &base,
        );
        assert!((f(now, rate) - lib.axis_rate).abs() < 1e-9);
        assert!((f(now, rate + 1) - lib.surface_rate).abs() < 1e-9);
        // The central difference of the command's own distances, where the closest pair stays.
        let same = |r: &Vec<String>| r[links.0] == now[links.0] && r[links.1] == now[links.1];
        if same(minus) && same(plus) && f(now, axis) > 1e-3 {
            let fd = (f(plus, axis) - f(minus, axis)) / (2.0 * h);
            assert!(
                (fd - f(now, rate)).abs() < 1e-5,
                "row {k}: {} vs {fd}",
                f(now, rate)
            );
            checked += 1;
        }
    }
    assert!(checked > 300, "{checked}");
}

#[test]
fn full_base_rotation_rows_get_rates_too() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut text = header(&["base_roll", "base_pitch"], true) + "\n";
    let mut motions = Vec::new();
    for _ in 0..50 {
        let (c, dq) = random_motion(&mut rng);
        let (roll, pitch) = (rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
        text += &format!(
            "{},{roll},{pitch},{},{}\n",
            join(&c[..4]),
            join(&c[4..]),
            join(&dq)
        );
        motions.push((c, dq, roll, pitch));
    }
    let input = dir.path().join("in.csv");
    std::fs::write(&input, text).unwrap();
    let out = dir.path().join("out.csv");
    let o = run(&input, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (head, rows) = table(&std::fs::read_to_string(&out).unwrap());
    let rate = col(&head, "axis_distance_rate_m_s");
    for ((c, dq, roll, pitch), r) in motions.iter().zip(&rows) {
        let base = BasePose::from_xyz_rpy(c[0], c[1], c[2], *roll, *pitch, c[3]);
        let lib = Scene::default().evaluate_rates(
            c[4..11].try_into().unwrap(),
            dq[..7].try_into().unwrap(),
            c[11..18].try_into().unwrap(),
            dq[7..].try_into().unwrap(),
            &base,
        );
        assert_eq!(r[rate].parse::<f64>().unwrap(), lib.axis_rate);
    }
}

#[test]
fn bad_velocity_columns_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (c, dq) = random_motion(&mut rng);
    // One velocity column missing: the error names it.
    let full = header(&[], true);
    let partial = full.replace(",r2_dq3", "");
    let mut row_dq = dq.clone();
    row_dq.remove(9);
    let input = dir.path().join("partial.csv");
    std::fs::write(
        &input,
        format!("{partial}\n{},{}\n", join(&c), join(&row_dq)),
    )
    .unwrap();
    let out = dir.path().join("out.csv");
    let o = run(&input, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("r2_dq3"), "{err}");
    assert!(!out.exists(), "no partial output");
    // A NaN velocity: the error names the row and the column.
    let mut bad = dq.clone();
    bad[4] = f64::NAN;
    let input = dir.path().join("nan.csv");
    std::fs::write(&input, format!("{full}\n{},{}\n", join(&c), join(&bad))).unwrap();
    let o = run(&input, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("column \"r1_dq5\"") && err.contains("not a"),
        "{err}"
    );
}
