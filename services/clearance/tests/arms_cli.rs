//! The real `clearance` binary on CSV files of two to four arms (issue 24): the N-arm columns
//! equal the library's pairwise computation, bad N-arm headers and cells are named, and two-arm
//! files give exactly the output of the build before N-arm support (tests/data, made by it).

use clearance_geometry::LinkRadii;
use clearance_kinematics::{forward, pair_index, ArmsConfig, ArmsScene, BasePose, Tool, JOINTS};
use clearance_neural::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `cmd` from `input` to a file `out.csv` beside it; the output text on success.
fn run_file(dir: &Path, cmd: &str, input: &Path, extra: &[&str]) -> Result<String, String> {
    let output = dir.join("out.csv");
    let _ = std::fs::remove_file(&output);
    let mut args = vec![
        cmd,
        "--limits",
        "ignore",
        "-i",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = run(&args);
    if o.status.success() {
        Ok(std::fs::read_to_string(&output).unwrap())
    } else {
        // No output at all, complete or partial.
        assert!(!output.exists(), "output left behind: {}", stderr(&o));
        Err(stderr(&o))
    }
}

/// The header of `count` arms in the documented order: an id, every other arm's base, then the
/// joints of every arm. Arm 2's base is `base_*` or `r2_base_*`.
fn header(count: usize, r2_prefix: bool) -> Vec<String> {
    let mut h = vec!["id".to_string()];
    for arm in 2..=count {
        let prefix = if arm == 2 && !r2_prefix {
            "base_".to_string()
        } else {
            format!("r{arm}_base_")
        };
        h.extend(["x", "y", "z", "yaw"].map(|f| format!("{prefix}{f}")));
    }
    for arm in 1..=count {
        h.extend((1..=JOINTS).map(|j| format!("r{arm}_q{j}")));
    }
    h
}

/// Random rows of `count` arms around a table (bases on a 1.1 m circle, random yaw), as the
/// values in header order (id aside) and the configuration they mean.
fn random_rows(count: usize, rows: usize, seed: u64) -> Vec<(Vec<f64>, ArmsConfig)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let limits = [PI, 2.24, PI, 2.57, PI, 2.09, PI];
    (0..rows)
        .map(|_| {
            let mut v = Vec::new();
            let mut c = ArmsConfig::new(count).unwrap();
            for arm in 1..count {
                let angle = 2.0 * PI * arm as f64 / count as f64 + rng.gen_range(-0.3..0.3);
                let r = rng.gen_range(0.7..1.3);
                let b = [
                    r * angle.cos(),
                    r * angle.sin(),
                    rng.gen_range(-0.05..0.05),
                    rng.gen_range(-PI..PI),
                ];
                v.extend(b);
                c.set_base(arm, &BasePose::from_xyz_yaw(b[0], b[1], b[2], b[3]));
            }
            for arm in 0..count {
                let q: [f64; JOINTS] =
                    std::array::from_fn(|j| rng.gen_range(-limits[j]..limits[j]));
                v.extend(q);
                c.set_joints(arm, &q);
            }
            (v, c)
        })
        .collect()
}

fn csv(header: &[String], rows: &[(Vec<f64>, ArmsConfig)]) -> String {
    let mut text = header.join(",") + "\n";
    for (k, (v, _)) in rows.iter().enumerate() {
        let fields: Vec<String> = v.iter().map(|x| x.to_string()).collect();
        text += &format!("row{k},{}\n", fields.join(","));
    }
    text
}

/// Output rows as maps from column name to text; checks the input passes through unchanged.
fn table(input: &str, output: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = output.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    for (inp, out) in input.lines().skip(1).zip(output.lines().skip(1)) {
        assert!(out.starts_with(inp), "{out} does not start with {inp}");
    }
    assert_eq!(rows.len(), input.lines().count() - 1);
    (header, rows)
}

fn field<'a>(header: &[String], row: &'a [String], name: &str) -> &'a str {
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    &row[i]
}

fn num(header: &[String], row: &[String], name: &str) -> f64 {
    field(header, row, name).parse().unwrap()
}

fn pairs(count: usize) -> Vec<(usize, usize)> {
    (0..count)
        .flat_map(|i| (i + 1..count).map(move |j| (i, j)))
        .collect()
}

#[test]
fn distance_columns_equal_the_library_for_three_and_four_arms() {
    let dir = tempfile::tempdir().unwrap();
    let tools_scene = {
        let mut s = ArmsScene::default();
        s.tools[2] = Some(Tool { length: 0.3 });
        s.tools[0] = Some(Tool { length: 0.2 });
        s.radii[1] = LinkRadii::PAPER;
        s
    };
    let cases: [(ArmsScene, &[&str]); 2] = [
        (ArmsScene::default(), &[]),
        (
            tools_scene,
            &[
                "--tool3-length",
                "0.3",
                "--tool1-length",
                "0.2",
                "--radii2",
                "paper",
            ],
        ),
    ];
    for count in [3, 4] {
        for (scene, extra) in &cases {
            let rows = random_rows(count, 300, count as u64);
            let text = csv(&header(count, false), &rows);
            let input = dir.path().join("in.csv");
            std::fs::write(&input, &text).unwrap();
            let out = run_file(dir.path(), "distance", &input, extra).unwrap();
            let (h, got) = table(&text, &out);
            let expected_columns = 6 + pairs(count).len();
            assert_eq!(h.len(), header(count, false).len() + expected_columns);
            let mut closest_pairs = std::collections::BTreeSet::new();
            for (row, (_, config)) in got.iter().zip(&rows) {
                let r = scene.evaluate(config);
                let (i, j, axis) = r.min_axis();
                // Exact: the shortest text of a double reads back as that double.
                assert_eq!(num(&h, row, "axis_distance_m"), axis.distance);
                assert_eq!(
                    num(&h, row, "surface_distance_m"),
                    r.min_surface().2.distance
                );
                assert_eq!(field(&h, row, "closest_arm_a"), (i + 1).to_string());
                assert_eq!(field(&h, row, "closest_arm_b"), (j + 1).to_string());
                assert_eq!(field(&h, row, "link_a"), axis.link_a.to_string());
                assert_eq!(field(&h, row, "link_b"), axis.link_b.to_string());
                for (a, b) in pairs(count) {
                    let name = format!("axis_distance_{}_{}_m", a + 1, b + 1);
                    assert_eq!(num(&h, row, &name), r.pairs[pair_index(a, b)].axis.distance);
                }
                closest_pairs.insert((i, j));
            }
            // The layout makes more than one pair the closest: the columns are not one pair's.
            assert!(closest_pairs.len() > 1, "{closest_pairs:?}");
        }
    }
}

#[test]
fn fk_and_predict_cover_every_arm() {
    let dir = tempfile::tempdir().unwrap();
    let model = Model::load(clearance_neural::default_model_path()).unwrap();
    for count in [3, 4] {
        let rows = random_rows(count, 40, 10 + count as u64);
        let text = csv(&header(count, true), &rows);
        let input = dir.path().join("in.csv");
        std::fs::write(&input, &text).unwrap();

        let out = run_file(dir.path(), "fk", &input, &[]).unwrap();
        let (h, got) = table(&text, &out);
        assert_eq!(h.len(), header(count, true).len() + count * 8 * 3);
        for (row, (_, c)) in got.iter().zip(&rows) {
            for arm in 0..count {
                let pose = forward(c.joints(arm), c.base(arm));
                for (p, point) in pose.points.iter().enumerate() {
                    for (axis, v) in ["x", "y", "z"].iter().zip([point.x, point.y, point.z]) {
                        let name = format!("r{}_p{p}_{axis}", arm + 1);
                        assert_eq!(num(&h, row, &name), v, "{name}");
                    }
                }
            }
        }

        let out = run_file(dir.path(), "predict", &input, &[]).unwrap();
        let (h, got) = table(&text, &out);
        assert_eq!(h.len(), header(count, true).len() + 4 + pairs(count).len());
        let threshold = model.signature().safety_threshold_m;
        for (row, (_, c)) in got.iter().zip(&rows) {
            let mut best = (f64::INFINITY, 0, 0);
            for (i, j) in pairs(count) {
                // The two-arm model sees each pair from its lower arm.
                let expected = model
                    .predict(c.joints(i), c.joints(j), &c.relative_base(i, j))
                    .unwrap();
                let name = format!("predicted_distance_{}_{}_m", i + 1, j + 1);
                let got = num(&h, row, &name);
                assert!((got - expected).abs() < 1e-5, "{name}: {got} vs {expected}");
                if got < best.0 {
                    best = (got, i + 1, j + 1);
                }
            }
            assert_eq!(num(&h, row, "predicted_distance_m"), best.0);
            assert_eq!(
                field(&h, row, "neural_warning"),
                u8::from(best.0 < threshold).to_string()
            );
            assert_eq!(
                (
                    field(&h, row, "predicted_closest_arm_a"),
                    field(&h, row, "predicted_closest_arm_b")
                ),
                (best.1.to_string().as_str(), best.2.to_string().as_str())
            );
        }
    }
}

/// The arm 1 vs arm 2 pair of an N-arm file is the two-arm computation, and the two-arm
/// pair's value is the same whichever the file's arm count.
#[test]
fn the_first_pair_of_three_arms_is_the_two_arm_pair() {
    let dir = tempfile::tempdir().unwrap();
    let rows = random_rows(3, 50, 7);
    let three = csv(&header(3, false), &rows);
    let input = dir.path().join("three.csv");
    std::fs::write(&input, &three).unwrap();
    let out3 = run_file(dir.path(), "distance", &input, &[]).unwrap();
    let (h3, got3) = table(&three, &out3);
    // The same rows without arm 3 (its base columns come after arm 2's, its joints last).
    let mut two = "id,base_x,base_y,base_z,base_yaw".to_string();
    for arm in 1..=2 {
        two += &(1..=7).map(|j| format!(",r{arm}_q{j}")).collect::<String>();
    }
    two += "\n";
    for (k, (v, _)) in rows.iter().enumerate() {
        let keep: Vec<String> = v[..4]
            .iter()
            .chain(&v[8..22])
            .map(|x| x.to_string())
            .collect();
        two += &format!("row{k},{}\n", keep.join(","));
    }
    std::fs::write(&input, &two).unwrap();
    let out2 = run_file(dir.path(), "distance", &input, &[]).unwrap();
    let (h2, got2) = table(&two, &out2);
    for (r3, r2) in got3.iter().zip(&got2) {
        // The CLI's two-arm path is the SIMD batch, the N-arm path the scalar scene: equal to
        // rounding (the library tests the scalar two-arm pair bit for bit).
        let a = num(&h3, r3, "axis_distance_1_2_m");
        let b = num(&h2, r2, "axis_distance_m");
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn two_arm_files_give_exactly_the_previous_output() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &[&str]); 5] = [
        ("distance", "two_arms.distance.csv", &[]),
        (
            "distance",
            "two_arms.distance_tools.csv",
            &["--tool1-length", "0.3", "--radii2", "paper"],
        ),
        ("fk", "two_arms.fk.csv", &[]),
        ("distance", "two_arms_rates.distance.csv", &[]),
        ("predict", "two_arms.predict.csv", &[]),
    ];
    for (cmd, expected, extra) in cases {
        let input = if expected.starts_with("two_arms_rates") {
            data("two_arms_rates.csv")
        } else {
            data("two_arms.csv")
        };
        let got = run_file(dir.path(), cmd, &input, extra).unwrap();
        let want = std::fs::read_to_string(data(expected)).unwrap();
        if cmd == "predict" {
            // The neural estimate runs in tract, whose kernels may differ per CPU: to 1e-6.
            for (g, w) in got.lines().zip(want.lines()).skip(1) {
                let (gv, wv): (Vec<&str>, Vec<&str>) =
                    (g.split(',').collect(), w.split(',').collect());
                assert_eq!(gv.len(), wv.len());
                assert_eq!(gv[..gv.len() - 2], wv[..wv.len() - 2]);
                let (a, b): (f64, f64) = (
                    gv[gv.len() - 2].parse().unwrap(),
                    wv[wv.len() - 2].parse().unwrap(),
                );
                assert!((a - b).abs() < 1e-6, "{a} vs {b}");
                assert_eq!(gv.last(), wv.last());
            }
            assert_eq!(got.lines().next(), want.lines().next());
            assert_eq!(got.lines().count(), want.lines().count());
        } else {
            assert_eq!(got, want, "{cmd} {expected}");
        }
    }
    // Arm 2's base named like the other arms' gives the same appended columns.
    let text = std::fs::read_to_string(data("two_arms.csv")).unwrap();
    let (head, body) = text.split_once('\n').unwrap();
    let renamed = format!("{}\n{body}", head.replace("base_", "r2_base_"));
    let input = dir.path().join("r2.csv");
    std::fs::write(&input, &renamed).unwrap();
    let got = run_file(dir.path(), "distance", &input, &[]).unwrap();
    let want = std::fs::read_to_string(data("two_arms.distance.csv")).unwrap();
    for (g, w) in got.lines().zip(want.lines()).skip(1) {
        assert_eq!(g, w);
    }
    assert_eq!(got.lines().count(), want.lines().count());
}

/// Expects `text` to fail under every command; returns distance's message.
fn fails(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("bad.csv");
    std::fs::write(&input, text).unwrap();
    let mut first = None;
    for cmd in ["distance", "fk", "predict"] {
        let e = run_file(dir.path(), cmd, &input, &[]).unwrap_err();
        assert!(e.contains("bad.csv"), "{cmd}: {e}");
        first.get_or_insert(e);
    }
    first.unwrap()
}

fn drop_column(count: usize, column: &str) -> String {
    let h = header(count, false);
    let at = h.iter().position(|n| n == column).unwrap();
    let rows = random_rows(count, 5, 1);
    let mut text = String::new();
    for line in csv(&h, &rows).lines() {
        let mut f: Vec<&str> = line.split(',').collect();
        f.remove(at);
        text += &f.join(",");
        text += "\n";
    }
    text
}

#[test]
fn bad_n_arm_input_names_file_row_and_column_and_leaves_no_output() {
    // A missing joint column of arm 3.
    let e = fails(&drop_column(3, "r3_q5"));
    assert!(e.contains("row 1, column \"r3_q5\": missing"), "{e}");
    // A base column of a fourth arm without its joints.
    let mut h = header(3, false);
    h.insert(1, "r4_base_x".into());
    let rows: Vec<_> = random_rows(3, 3, 2)
        .into_iter()
        .map(|(mut v, c)| {
            v.insert(0, 0.5);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h, &rows));
    assert!(
        e.contains("row 1, column \"r4_base_y\": missing: arm 4 needs"),
        "{e}"
    );
    assert!(e.contains("r4_base_x"), "{e}");
    // A fourth arm's whole base, no joints.
    let mut h = header(3, false);
    h.extend(["x", "y", "z", "yaw"].map(|f| format!("r4_base_{f}")));
    let rows: Vec<_> = random_rows(3, 3, 2)
        .into_iter()
        .map(|(mut v, c)| {
            v.extend([1.0, 0.5, 0.0, 0.3]);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h, &rows));
    assert!(
        e.contains("row 1, column \"r4_q1\": missing: arm 4 needs"),
        "{e}"
    );
    // Arm 3 missing while arm 4 is there.
    let h4 = header(4, false);
    let e = fails(&{
        let keep: Vec<usize> = (0..h4.len())
            .filter(|&i| !h4[i].starts_with("r3_"))
            .collect();
        csv(&h4, &random_rows(4, 3, 3))
            .lines()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",") + "\n"
            })
            .collect::<String>()
    });
    assert!(
        e.contains("row 1, column \"r3_base_x\": missing: the file has arms up to 4"),
        "{e}"
    );
    // Five arms.
    let mut h5 = header(4, false);
    h5.push("r5_q1".into());
    let rows: Vec<_> = random_rows(4, 3, 4)
        .into_iter()
        .map(|(mut v, c)| {
            v.push(0.1);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h5, &rows));
    assert!(
        e.contains("row 1, column \"r5_q1\": arm 5: clearance takes arms 1 to 4"),
        "{e}"
    );
    // One arm.
    let h1: Vec<String> = (1..=7).map(|j| format!("r1_q{j}")).collect();
    let e = fails(&format!("{}\n{}\n", h1.join(","), ["0.1"; 7].join(",")));
    assert!(
        e.contains("row 1, column \"r2_q1\": missing: the file has one arm"),
        "{e}"
    );
    // Arm 1 has no base.
    let mut h = header(3, false);
    h.push("r1_base_x".into());
    let rows: Vec<_> = random_rows(3, 2, 5)
        .into_iter()
        .map(|(mut v, c)| {
            v.push(0.0);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h, &rows));
    assert!(
        e.contains("column \"r1_base_x\": arm 1's base is the world frame"),
        "{e}"
    );
    // An empty r3_q5 cell in the last row: nothing is written, the row and column are named.
    let h = header(3, false);
    let rows = random_rows(3, 2000, 6);
    let mut text = csv(&h, &rows);
    let at = h.iter().position(|n| n == "r3_q5").unwrap();
    let last: Vec<String> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect();
    let mut broken = last.clone();
    broken[at] = String::new();
    text =
        text.trim_end().rsplit_once('\n').unwrap().0.to_string() + "\n" + &broken.join(",") + "\n";
    let e = fails(&text);
    assert!(
        e.contains("row 2001, column \"r3_q5\": empty cell, expected a number"),
        "{e}"
    );
    // A joint velocity of an arm the file does not have (a fourth of three).
    let mut h = header(3, false);
    h.push("r4_dq3".into());
    let rows: Vec<_> = random_rows(3, 2, 8)
        .into_iter()
        .map(|(mut v, c)| {
            v.push(0.0);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h, &rows));
    assert!(
        e.contains(
            "row 1, column \"r4_dq3\": a joint velocity of arm 4, but the file has arms 1 to 3"
        ),
        "{e}"
    );
    // The same in a two-arm file.
    let e = fails(&format!("{},r3_dq1\n", TWO_ARM_HEADER));
    assert!(
        e.contains("column \"r3_dq1\": a joint velocity of arm 3"),
        "{e}"
    );
    // Velocities of some arms only: every arm needs all seven.
    let mut h = header(3, false);
    h.extend(velocity_names(3).into_iter().filter(|n| n != "r3_dq5"));
    let rows: Vec<_> = random_rows(3, 2, 8)
        .into_iter()
        .map(|(mut v, c)| {
            v.extend([0.1; 20]);
            (v, c)
        })
        .collect();
    let e = fails(&csv(&h, &rows));
    assert!(
        e.contains("row 1, column \"r3_dq5\": missing: the file has joint velocities"),
        "{e}"
    );
}

const TWO_ARM_HEADER: &str = "base_x,base_y,base_z,base_yaw,r1_q1,r1_q2,r1_q3,r1_q4,r1_q5,r1_q6,r1_q7,r2_q1,r2_q2,r2_q3,r2_q4,r2_q5,r2_q6,r2_q7";

/// r1_dq1 .. r{count}_dq7.
fn velocity_names(count: usize) -> Vec<String> {
    (1..=count)
        .flat_map(|arm| (1..=JOINTS).map(move |j| format!("r{arm}_dq{j}")))
        .collect()
}

#[test]
fn joint_velocities_of_every_arm_give_every_pairs_rate_as_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let scene = ArmsScene::default();
    for count in [3, 4] {
        let mut h = header(count, count == 4);
        h.extend(velocity_names(count));
        let rows: Vec<(Vec<f64>, ArmsConfig, [[f64; JOINTS]; 4])> = random_rows(count, 200, 40)
            .into_iter()
            .map(|(mut v, c)| {
                let mut dq = [[0.0; JOINTS]; 4];
                for q in dq.iter_mut().take(count) {
                    *q = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
                    v.extend(*q);
                }
                (v, c, dq)
            })
            .collect();
        let plain: Vec<(Vec<f64>, ArmsConfig)> =
            rows.iter().map(|(v, c, _)| (v.clone(), *c)).collect();
        let text = csv(&h, &plain);
        let input = dir.path().join("in.csv");
        std::fs::write(&input, &text).unwrap();
        let out = run_file(dir.path(), "distance", &input, &[]).unwrap();
        let (oh, got) = table(&text, &out);
        let added = 6 + pairs(count).len() + 2 + pairs(count).len();
        assert_eq!(oh.len(), h.len() + added);
        assert_eq!(
            oh[h.len() + 6 + pairs(count).len()],
            "axis_distance_rate_m_s"
        );
        let mut closing = 0;
        for (row, (_, config, dq)) in got.iter().zip(&rows) {
            let r = scene.evaluate_rates(config, dq);
            let (ca, cs) = (&r.pairs[r.closest_axis], &r.pairs[r.closest_surface]);
            assert_eq!(num(&oh, row, "axis_distance_m"), ca.distance.axis.distance);
            assert_eq!(
                num(&oh, row, "surface_distance_m"),
                cs.distance.surface.distance
            );
            assert_eq!(num(&oh, row, "axis_distance_rate_m_s"), ca.axis_rate);
            assert_eq!(num(&oh, row, "surface_distance_rate_m_s"), cs.surface_rate);
            for (a, b) in pairs(count) {
                let p = &r.pairs[pair_index(a, b)];
                let name = format!("axis_distance_{}_{}_m", a + 1, b + 1);
                assert_eq!(num(&oh, row, &name), p.distance.axis.distance);
                let name = format!("axis_distance_rate_{}_{}_m_s", a + 1, b + 1);
                assert_eq!(num(&oh, row, &name), p.axis_rate);
                // The rate is every arm's, not zero: the columns were read.
                closing += usize::from(p.axis_rate < 0.0);
            }
            // The distances are evaluate's to rounding.
            let e = scene.evaluate(config);
            assert!((e.min_axis().2.distance - ca.distance.axis.distance).abs() < 1e-12);
        }
        assert!(closing > 50, "{closing}");
        // fk and predict take the same file (the velocities pass through).
        for cmd in ["fk", "predict"] {
            let out = run_file(dir.path(), cmd, &input, &[]).unwrap();
            table(&text, &out);
        }
    }
}

#[test]
fn mesh_columns_of_three_and_four_arms_equal_the_library() {
    use clearance_mesh::{ArmsMeshScene, Bracelet};
    let dir = tempfile::tempdir().unwrap();
    let mut scene = ArmsScene::default();
    scene.tools[1] = Some(Tool { length: 0.25 });
    let mesh = ArmsMeshScene::from_scene(&scene, [Bracelet::NoVision; 4]);
    for count in [3, 4] {
        // Fewer rows than the axis test: a mesh row costs every pair's GJK/EPA.
        let rows = random_rows(count, 60, 40 + count as u64);
        let text = csv(&header(count, false), &rows);
        let input = dir.path().join("in.csv");
        std::fs::write(&input, &text).unwrap();
        let extra = [
            "--geometry",
            "mesh",
            "--bracelet",
            "no-vision",
            "--tool2-length",
            "0.25",
        ];
        let out = run_file(dir.path(), "distance", &input, &extra).unwrap();
        let (h, got) = table(&text, &out);
        let n_pairs = pairs(count).len();
        // The axis columns first, unchanged; then the mesh minimum, its arms and bodies, and
        // every pair's mesh clearance.
        assert_eq!(
            h.len(),
            header(count, false).len() + 6 + n_pairs + 5 + n_pairs
        );
        let axis_only = run_file(dir.path(), "distance", &input, &extra[2..]).unwrap();
        let mut closest = std::collections::BTreeSet::new();
        for ((row, (_, config)), plain) in got.iter().zip(&rows).zip(axis_only.lines().skip(1)) {
            assert!(
                row.join(",").starts_with(plain),
                "the axis columns as without mesh"
            );
            let m = mesh.clearance(config).unwrap();
            let (i, j, min) = m.min();
            assert_eq!(num(&h, row, "mesh_distance_m"), min.distance);
            assert_eq!(field(&h, row, "mesh_closest_arm_a"), (i + 1).to_string());
            assert_eq!(field(&h, row, "mesh_closest_arm_b"), (j + 1).to_string());
            assert_eq!(field(&h, row, "mesh_link_a"), min.body_a.to_string());
            assert_eq!(field(&h, row, "mesh_link_b"), min.body_b.to_string());
            for (a, b) in pairs(count) {
                let name = format!("mesh_distance_{}_{}_m", a + 1, b + 1);
                let want = m
                    .pair(a, b)
                    .computed()
                    .expect("every pair computed")
                    .distance;
                assert_eq!(num(&h, row, &name), want, "{name}");
                // Each pair is the two-arm computation of that pair.
                let base = config.relative_base(a, b);
                let two = mesh.pair_scene(a, b);
                let alone = two.clearance(config.joints(a), config.joints(b), &base);
                // (to the queries' accuracy: GJK's tolerance, EPA's relative one on a depth)
                let tolerance = 2.0 * clearance_mesh::gjk::TOLERANCE
                    + (-want).max(0.0) * clearance_mesh::epa::RELATIVE_TOLERANCE * 1.1;
                assert!(
                    (alone.distance - want).abs() <= tolerance,
                    "{name}: {alone:?} vs {want}"
                );
            }
            closest.insert((i, j));
        }
        assert!(
            closest.len() > 1,
            "more than one pair the closest: {closest:?}"
        );
    }
}
