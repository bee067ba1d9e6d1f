//! The real `clearance` binary on real files and pipes.

use clearance_kinematics::{forward, BasePose, Scene, Tool};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

fn header() -> String {
    let mut h = vec!["base_x", "base_y", "base_z", "base_yaw"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for arm in 1..=2 {
        h.extend((1..=7).map(|j| format!("r{arm}_q{j}")));
    }
    h.join(",")
}

/// One random configuration by the uniform protocol of docs/gen3.md, as 18 values.
fn random_config(rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut v = vec![
        rng.gen_range(0.4..1.2),
        rng.gen_range(-0.4..0.4),
        rng.gen_range(-0.05..0.05),
        rng.gen_range(-PI..PI),
    ];
    let limits = [PI, 2.24, PI, 2.57, PI, 2.09, PI];
    for _ in 0..2 {
        v.extend(limits.iter().map(|l| rng.gen_range(-l..*l)));
    }
    v
}

fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

fn random_csv(rows: usize, seed: u64) -> (String, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let configs: Vec<_> = (0..rows).map(|_| random_config(&mut rng)).collect();
    let mut text = header() + "\n";
    for c in &configs {
        text += &join(c);
        text += "\n";
    }
    (text, configs)
}

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Dir {
        Dir(tempfile::tempdir().unwrap())
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.path().join(name)
    }
    fn names(&self) -> Vec<String> {
        let mut v: Vec<_> = std::fs::read_dir(self.0.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn run_file(cmd: &str, input: &Path, output: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        cmd,
        "-i",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ];
    args.extend(extra);
    run(&args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `distance` on `text`, expects failure, and returns stderr; checks that no output file
/// (complete or partial) was left behind.
fn fails(text: &str) -> (String, PathBuf) {
    let dir = Dir::new();
    let input = dir.file("bad.csv", text);
    let output = dir.path("out.csv");
    let o = run_file("distance", &input, &output, &[]);
    assert!(!o.status.success(), "expected failure");
    assert_eq!(dir.names(), ["bad.csv"], "output left behind");
    (stderr(&o), input)
}

fn good_row() -> String {
    join(&random_config(&mut ChaCha8Rng::seed_from_u64(1)))
}

/// The header with one column renamed.
fn header_with(from: &str, to: &str) -> String {
    header().replace(from, to)
}

#[test]
fn missing_column_names_file_and_column() {
    let h = header_with(",r2_q7", "");
    let row = good_row();
    let row = &row[..row.rfind(',').unwrap()];
    let (err, input) = fails(&format!("{h}\n{row}\n"));
    assert!(err.contains(&input.display().to_string()), "{err}");
    assert!(err.contains("missing column \"r2_q7\""), "{err}");
    assert!(err.contains("the header has: base_x,"), "{err}");
    // r1_q7 is a column of its own (and the other arm's): never the suggestion for r2_q7.
    assert!(!err.contains("did you mean"), "{err}");
}

#[test]
fn a_semicolon_separated_file_is_told_so() {
    let text = format!(
        "{}
{}
",
        header(),
        good_row()
    )
    .replace(',', ";");
    let (err, _) = fails(&text);
    assert!(
        err.contains(
            "missing column \"base_x\" (the file seems to use ';' as separator; clearance expects ',')"
        ),
        "{err}"
    );
}

#[test]
fn misnamed_column_suggests_the_close_name() {
    let (err, _) = fails(&format!(
        "{}\n{}\n",
        header_with("r1_q3", "R1-q3"),
        good_row()
    ));
    assert!(
        err.contains("missing column \"r1_q3\" (did you mean \"R1-q3\"?)"),
        "{err}"
    );
}

/// A row whose field `field` (0-based, in schema order) is replaced by `text`.
fn bad_cell(field: usize, text: &str) -> String {
    let mut cells: Vec<String> = good_row().split(',').map(String::from).collect();
    cells[field] = text.to_string();
    format!("{}\n{}\n{}\n", header(), good_row(), cells.join(","))
}

#[test]
fn bad_cells_name_file_row_column_and_text() {
    for (field, text, column, problem) in [
        (5, "abc", "r1_q2", "\"abc\" is not a number"),
        (0, "1.0.0", "base_x", "\"1.0.0\" is not a number"),
        (17, "NaN", "r2_q7", "\"NaN\" is not a finite number"),
        (3, "inf", "base_yaw", "\"inf\" is not a finite number"),
        (
            10,
            "-Infinity",
            "r1_q7",
            "\"-Infinity\" is not a finite number",
        ),
        (8, "", "r1_q5", "empty cell, expected a number"),
    ] {
        let (err, input) = fails(&bad_cell(field, text));
        let want = format!(
            "error: {}, row 3, column \"{column}\": {problem}",
            input.display()
        );
        assert!(err.contains(&want), "got {err}\nwant {want}");
    }
}

#[test]
fn short_row_names_the_first_missing_column() {
    let row = good_row();
    let short: Vec<&str> = row.split(',').take(12).collect();
    let (err, _) = fails(&format!(
        "{}\n{row}\n{row}\n{}\n",
        header(),
        short.join(",")
    ));
    assert!(err.contains("row 4, column \"r2_q2\""), "{err}");
    assert!(err.contains("the row ends after 12 fields"), "{err}");
}

#[test]
fn unclosed_quote_is_rejected_clearly() {
    let (err, _) = fails(&format!("note,{}\n\"open,{}\n", header(), good_row()));
    assert!(err.contains("row 2, column \"note\""), "{err}");
    assert!(err.contains("spanning lines are not supported"), "{err}");
}

#[test]
fn an_error_keeps_the_previous_output_file() {
    let dir = Dir::new();
    let (good, _) = random_csv(10, 2);
    let input = dir.file("in.csv", &good);
    let output = dir.path("out.csv");
    assert!(run_file("distance", &input, &output, &[]).status.success());
    let before = std::fs::read(&output).unwrap();
    dir.file(
        "in.csv",
        &format!("{good}{}", bad_cell(4, "x").lines().last().unwrap()),
    );
    let o = run_file("distance", &input, &output, &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("row 12, column \"r1_q1\""),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(&output).unwrap(), before);
    assert_eq!(dir.names(), ["in.csv", "out.csv"]);
}

/// Parses an output CSV into its header and rows of fields.
fn table(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

#[test]
fn distance_equals_the_scalar_library() {
    let dir = Dir::new();
    let (text, configs) = random_csv(500, 3);
    let input = dir.file("in.csv", &text);
    for (tools, extra) in [
        ([None, None], vec![]),
        (
            [Some(Tool { length: 0.2 }), Some(Tool { length: 0.3 })],
            vec!["--tool1-length", "0.2", "--tool2-length", "0.3"],
        ),
    ] {
        let out = dir.path("out.csv");
        let o = run_file("distance", &input, &out, &extra);
        assert!(o.status.success(), "{}", stderr(&o));
        let (h, rows) = table(&std::fs::read_to_string(&out).unwrap());
        assert_eq!(h[..18].join(","), header());
        assert_eq!(
            h[18..],
            [
                "axis_distance_m",
                "surface_distance_m",
                "link_r1",
                "link_r2"
            ]
        );
        assert_eq!(rows.len(), configs.len());
        let scene = Scene {
            tools,
            ..Scene::default()
        };
        let mut tool_pairs = 0;
        for (c, r) in configs.iter().zip(&rows) {
            assert_eq!(r[..18].join(","), join(c), "pass-through");
            let base = BasePose::from_xyz_yaw(c[0], c[1], c[2], c[3]);
            let d = scene
                .evaluate(
                    c[4..11].try_into().unwrap(),
                    c[11..18].try_into().unwrap(),
                    &base,
                )
                .distance;
            let axis: f64 = r[18].parse().unwrap();
            let surface: f64 = r[19].parse().unwrap();
            assert!(
                (axis - d.axis.distance).abs() < 1e-12,
                "{axis} vs {:?}",
                d.axis
            );
            assert!((surface - d.surface.distance).abs() < 1e-12);
            let links: (u8, u8) = (r[20].parse().unwrap(), r[21].parse().unwrap());
            // Adjacent links share a joint: on a tie the pair may differ, never the distance.
            if links != (d.axis.link_a, d.axis.link_b) {
                assert!(links.0 > 0 && links.0 <= 8 && links.1 > 0 && links.1 <= 8);
            }
            tool_pairs += usize::from(links.0 == 8 || links.1 == 8);
        }
        assert_eq!(tool_pairs > 0, tools[0].is_some(), "tool links reported");
    }
}

#[test]
fn fk_equals_the_library() {
    let dir = Dir::new();
    let (text, configs) = random_csv(200, 4);
    let input = dir.file("in.csv", &text);
    let out = dir.path("fk.csv");
    let o = run_file("fk", &input, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = table(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(h.len(), 18 + 48);
    assert_eq!(h[18], "r1_p0_x");
    assert_eq!(h[65], "r2_p7_z");
    for (c, r) in configs.iter().zip(&rows) {
        let base = BasePose::from_xyz_yaw(c[0], c[1], c[2], c[3]);
        let arms = [
            forward(c[4..11].try_into().unwrap(), &BasePose::IDENTITY),
            forward(c[11..18].try_into().unwrap(), &base),
        ];
        for (arm, pose) in arms.iter().enumerate() {
            for (p, point) in pose.points.iter().enumerate() {
                for (axis, v) in ["x", "y", "z"].iter().zip(point.iter()) {
                    let got: f64 = r[col(&h, &format!("r{}_p{p}_{axis}", arm + 1))]
                        .parse()
                        .unwrap();
                    assert_eq!(got, *v, "exact round trip through the CSV text");
                }
            }
        }
    }
}

#[test]
fn roll_and_pitch_columns_rotate_robot_2() {
    let dir = Dir::new();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut text = format!("{},base_roll,base_pitch\n", header());
    let mut configs = vec![];
    for _ in 0..50 {
        let mut c = random_config(&mut rng);
        c.push(rng.gen_range(-0.3..0.3));
        c.push(rng.gen_range(-0.3..0.3));
        text += &format!("{}\n", join(&c));
        configs.push(c);
    }
    let input = dir.file("in.csv", &text);
    let out = dir.path("out.csv");
    let o = run_file("distance", &input, &out, &["--radii", "paper"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, rows) = table(&std::fs::read_to_string(&out).unwrap());
    let scene = Scene {
        radii: [clearance_geometry::LinkRadii::PAPER; 2],
        ..Scene::default()
    };
    for (c, r) in configs.iter().zip(&rows) {
        let base = BasePose::from_xyz_rpy(c[0], c[1], c[2], c[18], c[19], c[3]);
        let d = scene
            .evaluate(
                c[4..11].try_into().unwrap(),
                c[11..18].try_into().unwrap(),
                &base,
            )
            .distance;
        assert_eq!(r[20].parse::<f64>().unwrap(), d.axis.distance);
        assert_eq!(r[21].parse::<f64>().unwrap(), d.surface.distance);
    }
}

#[test]
fn stdin_to_stdout_streams_and_matches_file_mode() {
    let dir = Dir::new();
    let (text, _) = random_csv(3000, 6);
    let input = dir.file("in.csv", &text);
    let out = dir.path("out.csv");
    assert!(run_file("distance", &input, &out, &[]).status.success());
    let mut child = Command::new(BIN)
        .arg("distance")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        // In small pieces, as a producer on a pipe would write.
        for piece in text.as_bytes().chunks(1000) {
            stdin.write_all(piece).unwrap();
        }
    });
    let o = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(o.stdout, std::fs::read(&out).unwrap());
}

#[test]
fn bad_input_on_stdin_fails_with_stdin_named() {
    let text = bad_cell(6, "x");
    let mut child = Command::new(BIN)
        .args(["fk"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("<stdin>, row 3, column \"r1_q3\": \"x\" is not a number"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn extra_and_quoted_columns_pass_through_unchanged() {
    let dir = Dir::new();
    let row = good_row();
    let text = format!(
        "\"label, with comma\",{},note\r\n\"a \"\"quoted\"\" one, here\",{row},\"x,y\"\n  \nplain,{row},\n",
        header()
    );
    let input = dir.file("in.csv", &text);
    let out = dir.path("out.csv");
    let o = run_file("distance", &input, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = got.lines().collect();
    assert_eq!(lines.len(), 3, "blank line skipped: {got}");
    assert_eq!(
        lines[0],
        format!(
            "\"label, with comma\",{},note,axis_distance_m,surface_distance_m,link_r1,link_r2",
            header()
        )
    );
    assert!(
        lines[1].starts_with(&format!("\"a \"\"quoted\"\" one, here\",{row},\"x,y\",")),
        "{}",
        lines[1]
    );
    assert!(
        lines[2].starts_with(&format!("plain,{row},,")),
        "{}",
        lines[2]
    );
    // Both rows hold the same configuration.
    let tail = |l: &str| l.rsplitn(5, ',').take(4).collect::<Vec<_>>().join(",");
    assert_eq!(tail(lines[1]), tail(lines[2]));
}

#[test]
fn a_file_of_many_chunks_comes_out_complete_and_in_order() {
    // About 4 MB: four chunks of the 1 MiB default, on two worker threads.
    let dir = Dir::new();
    let (text, _) = random_csv(15_000, 7);
    let mut numbered = String::from("seq,");
    for (i, line) in text.lines().enumerate() {
        if i > 0 {
            numbered += &format!("{i},");
        }
        numbered += line;
        numbered += "\n";
    }
    assert!(numbered.len() > 3 << 20);
    let input = dir.file("big.csv", &numbered);
    let out = dir.path("out.csv");
    let o = run_file("distance", &input, &out, &["--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got = std::fs::read_to_string(&out).unwrap();
    let mut n = 0;
    for (i, (line, src)) in got
        .lines()
        .skip(1)
        .zip(numbered.lines().skip(1))
        .enumerate()
    {
        assert!(line.starts_with(&format!("{src},")), "row {i} out of order");
        n += 1;
    }
    assert_eq!(n, 15_000);
    assert_eq!(got.lines().count(), 15_001);
}

#[test]
fn limits_warn_error_and_ignore() {
    let dir = Dir::new();
    let mut cells: Vec<String> = good_row().split(',').map(String::from).collect();
    cells[9] = "2.2".into(); // r1_q6, limit 2.09
    let text = format!("{}\n{}\n{}\n", header(), good_row(), cells.join(","));
    let input = dir.file("in.csv", &text);
    let out = dir.path("out.csv");
    let o = run_file("distance", &input, &out, &[]);
    assert!(o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("1 rows have joints outside their limits"),
        "{err}"
    );
    assert!(
        err.contains("row 3, column r1_q6: joint 6 is 2.2000 rad"),
        "{err}"
    );
    assert!(err.contains("by 0.1100 rad"), "{err}");
    let o = run_file("distance", &input, &out, &["--limits", "ignore"]);
    assert!(o.status.success());
    assert_eq!(stderr(&o), "");
    std::fs::remove_file(&out).unwrap();
    let o = run_file("fk", &input, &out, &["--limits", "error"]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("row 3, column \"r1_q6\": joint 6"), "{err}");
    assert!(err.contains("by 0.1100 rad"), "{err}");
    assert_eq!(dir.names(), ["in.csv"]);
}

#[test]
fn predict_warns_about_joint_limits_like_distance() {
    let dir = Dir::new();
    let mut cells: Vec<String> = good_row().split(',').map(String::from).collect();
    cells[9] = "2.2".into(); // r1_q6, limit 2.09
    let text = format!("{}\n{}\n{}\n", header(), good_row(), cells.join(","));
    let input = dir.file("in.csv", &text);
    let out = dir.path("out.csv");
    let o = run_file("predict", &input, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("1 rows have joints outside their limits"),
        "{err}"
    );
    assert!(
        err.contains("row 3, column r1_q6: joint 6 is 2.2000 rad"),
        "{err}"
    );
    std::fs::remove_file(&out).unwrap();
    let o = run_file("predict", &input, &out, &["--limits", "error"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("row 3, column \"r1_q6\": joint 6"),
        "{}",
        stderr(&o)
    );
    assert_eq!(dir.names(), ["in.csv"]);
}

#[test]
fn paper_configurations_example_runs() {
    let example =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/paper_configurations.csv");
    let o = run(&[
        "distance",
        "-i",
        example.to_str().unwrap(),
        "--radii",
        "paper",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout.clone()).unwrap();
    let (h, rows) = table(&text);
    assert_eq!(rows.len(), 10);
    let axis = col(&h, "axis_distance_m");
    for r in &rows {
        let d: f64 = r[axis].parse().unwrap();
        assert!(d > 0.0 && d < 1.0, "{d}");
    }
    // Configuration 1 has robot 1's joint 6 at 2.10 rad, just past the 2.09 rad limit.
    assert!(
        stderr(&o).contains("column r1_q6: joint 6 is 2.1000 rad"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_options_fail_clearly() {
    let o = run(&["distance", "-i", "/nonexistent/in.csv"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("/nonexistent/in.csv"), "{}", stderr(&o));
    let o = run(&["distance", "--radii", "0.1,0.2", "-i", "/dev/null"]);
    assert!(
        stderr(&o).contains("--radii: 2 values given, expected 8"),
        "{}",
        stderr(&o)
    );
    let o = run(&["fk", "-i", "/dev/null"]);
    assert!(
        stderr(&o).contains("/dev/null: the input is empty"),
        "{}",
        stderr(&o)
    );
}
