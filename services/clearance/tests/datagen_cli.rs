//! The real `clearance datagen` (issue 24): two arms write exactly the files of the build before
//! N-arm support (tests/data/datagen_two, made by it), three and four arms write every pair's
//! labels equal to the library's N-arm scenes (capsule and mesh) and the minimum over the pairs,
//! and bad arm options are refused with what is wrong.

use clearance_dataset::npy::read_f64;
use clearance_dataset::{arms_config, arms_row_len};
use clearance_kinematics::{pair_count, pair_index, ArmsScene, MAX_ARMS};
use clearance_mesh::{ArmsMeshScene, Bracelet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

fn datagen(out: &Path, extra: &[&str]) -> Output {
    Command::new(BIN)
        .args(["datagen", "--no-progress", "-o", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap()
}

fn ok(o: Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The data of a uint8 .npy file (the writer's version 1 header).
fn read_u8(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert!(std::str::from_utf8(&bytes[10..10 + len])
        .unwrap()
        .contains("'|u1'"));
    bytes[10 + len..].to_vec()
}

fn f64s(dir: &Path, name: &str) -> (Vec<usize>, Vec<f64>) {
    read_f64(&dir.join(name)).unwrap()
}

fn metadata(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metadata.json")).unwrap()).unwrap()
}

#[test]
fn two_arms_write_exactly_the_files_of_the_build_before() {
    let reference = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/datagen_two");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("two");
    // The reference's command (see its metadata); --arms 2 is the default.
    let args = [
        "--rows",
        "300",
        "--seed",
        "5",
        "--near-share",
        "0.2",
        "--encodings",
        "sincos8",
        "--geometry",
        "mesh",
        "--threads",
        "2",
    ];
    for extra in [&[][..], &["--arms", "2"][..]] {
        let _ = std::fs::remove_dir_all(&out);
        ok(datagen(&out, &[&args[..], extra].concat()));
        let mut names: Vec<String> = std::fs::read_dir(&reference)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        let mut ours: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        ours.sort();
        assert_eq!(names, ours);
        for name in &names {
            let (a, b) = (
                std::fs::read(reference.join(name)).unwrap(),
                std::fs::read(out.join(name)).unwrap(),
            );
            if name == "metadata.json" {
                // Byte for byte but the run time.
                let strip = |t: &[u8]| -> String {
                    String::from_utf8(t.to_vec())
                        .unwrap()
                        .lines()
                        .filter(|l| !l.trim_start().starts_with("\"seconds\""))
                        .collect::<Vec<_>>()
                        .join("\n")
                };
                assert_eq!(strip(&a), strip(&b));
            } else {
                assert!(a == b, "{name} differs from the build before");
            }
        }
    }
}

#[test]
fn three_and_four_arms_label_every_pair_as_the_library_does() {
    let dir = tempfile::tempdir().unwrap();
    let scene = ArmsScene::default();
    let mesh = ArmsMeshScene::from_scene(&scene, [Bracelet::NoVision; MAX_ARMS]);
    for count in 3..=MAX_ARMS {
        let out = dir.path().join(format!("arms{count}"));
        let rows = 400;
        ok(datagen(
            &out,
            &[
                "--arms",
                &count.to_string(),
                "--rows",
                &rows.to_string(),
                "--seed",
                "9",
                "--near-share",
                "0.25",
                "--geometry",
                "mesh",
                "--bracelet",
                "no-vision",
                "--threads",
                "2",
            ],
        ));
        let meta = metadata(&out);
        let cols = arms_row_len(count);
        let names: Vec<&str> = meta["input_columns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(names.len(), cols);
        assert_eq!(
            &names[..5],
            [
                "r2_base_x",
                "r2_base_y",
                "r2_base_z",
                "r2_base_yaw",
                "r3_base_x"
            ]
        );
        assert_eq!(names[4 * (count - 1)], "r1_q1");
        assert_eq!(*names.last().unwrap(), format!("r{count}_q7"));
        assert_eq!(meta["arms"], count);
        let pair_names = meta["pair_axis_columns"].as_array().unwrap();
        assert_eq!(pair_names.len(), pair_count(count));
        assert_eq!(pair_names[0], "axis_distance_1_2_m");
        assert_eq!(pair_names[1], "axis_distance_1_3_m");
        assert_eq!(meta["pair_surface_columns"][0], "surface_distance_1_2_m");
        assert!(
            !out.join("features_fkpoints48+sampled49.npy").exists(),
            "no features for N arms"
        );
        let (shape, inputs) = f64s(&out, "inputs.npy");
        assert_eq!(shape, [rows, cols]);
        let (_, axis) = f64s(&out, "axis_distance.npy");
        let (_, surface) = f64s(&out, "surface_distance.npy");
        let (pshape, pair_axis) = f64s(&out, "pair_axis_distance.npy");
        assert_eq!(pshape, [rows, pair_count(count)]);
        let (_, pair_surface) = f64s(&out, "pair_surface_distance.npy");
        let (_, mesh_min) = f64s(&out, "mesh_distance.npy");
        let (mshape, mesh_pairs) = f64s(&out, "mesh_pair_distance.npy");
        assert_eq!(mshape, [rows, pair_count(count)]);
        let links = read_u8(&out.join("closest_links.npy"));
        let arms = read_u8(&out.join("closest_arms.npy"));
        let bodies = read_u8(&out.join("mesh_bodies.npy"));
        let mesh_arms = read_u8(&out.join("mesh_closest_arms.npy"));
        let lex: Vec<(usize, usize)> = (0..count)
            .flat_map(|i| (i + 1..count).map(move |j| (i, j)))
            .collect();
        let mut near = 0;
        let mut closest_seen = vec![false; pair_count(count)];
        for r in 0..rows {
            let row = &inputs[r * cols..][..cols];
            for arm in 1..count {
                let b = &row[4 * (arm - 1)..];
                // Every base drawn like robot 2's: the protocol's box.
                assert!((0.4..1.2).contains(&b[0]) && (-0.4..0.4).contains(&b[1]));
                assert!((-0.05..0.05).contains(&b[2]));
            }
            let c = arms_config(count, row);
            let e = scene.evaluate(&c);
            let (i, j, min) = e.min_axis();
            assert_eq!(axis[r], min.distance, "row {r}");
            assert_eq!(surface[r], e.min_surface().2.distance);
            assert_eq!(&links[2 * r..2 * r + 2], [min.link_a, min.link_b]);
            assert_eq!(&arms[2 * r..2 * r + 2], [i as u8 + 1, j as u8 + 1]);
            closest_seen[pair_index(i, j)] = true;
            near += usize::from(min.distance < 0.25);
            let m = mesh.clearance(&c).unwrap();
            let (mi, mj, mmin) = m.min();
            assert_eq!(mesh_min[r], mmin.distance);
            assert_eq!(&bodies[2 * r..2 * r + 2], [mmin.body_a, mmin.body_b]);
            assert_eq!(&mesh_arms[2 * r..2 * r + 2], [mi as u8 + 1, mj as u8 + 1]);
            for (k, &(a, b)) in lex.iter().enumerate() {
                let p = pair_index(a, b);
                let at = r * lex.len() + k;
                assert_eq!(pair_axis[at], e.pairs[p].axis.distance);
                assert_eq!(pair_surface[at], e.pairs[p].surface.distance);
                assert_eq!(mesh_pairs[at], m.pairs[p].lower_bound());
            }
        }
        // The near share conditions the minimum: at least the 25 % drawn below 0.25 m.
        assert!(near >= rows / 4, "{near} of {rows}");
        assert_eq!(meta["near_rows"], rows / 4);
        assert!(closest_seen.iter().all(|s| *s), "{closest_seen:?}");
        // One thread or two: the same rows.
        let again = dir.path().join(format!("arms{count}_1"));
        ok(datagen(
            &again,
            &[
                "--arms",
                &count.to_string(),
                "--rows",
                &rows.to_string(),
                "--seed",
                "9",
                "--near-share",
                "0.25",
                "--threads",
                "1",
            ],
        ));
        assert_eq!(f64s(&again, "inputs.npy").1, inputs);
        assert_eq!(f64s(&again, "pair_axis_distance.npy").1, pair_axis);
    }
}

#[test]
fn bad_arm_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    for (args, want) in [
        (
            &["--arms", "5"][..],
            "--arms 5: clearance takes 2 to 4 arms",
        ),
        (
            &["--arms", "1"][..],
            "--arms 1: clearance takes 2 to 4 arms",
        ),
        (
            &["--arms", "3", "--encodings", "sincos8"][..],
            "the feature encodings are two-arm",
        ),
    ] {
        let o = datagen(&out, &[args, &["--rows", "10"]].concat());
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!out.exists(), "nothing written");
    }
}
