//! `clearance distance --geometry mesh` on a real file: the mesh columns match the library, and
//! the capsule columns are unchanged.

use clearance_kinematics::BasePose;
use clearance_mesh::{Bracelet, MeshScene};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_clearance");

fn run(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn mesh_geometry_adds_the_mesh_columns() {
    let root = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/paper_configurations.csv"
    );
    let capsule = run(&["distance", "-i", root]);
    let mesh = run(&[
        "distance",
        "-i",
        root,
        "--geometry",
        "mesh",
        "--bracelet",
        "no-vision",
    ]);
    let (ch, mh) = (
        capsule.lines().next().unwrap(),
        mesh.lines().next().unwrap(),
    );
    assert_eq!(
        mh,
        format!("{ch},mesh_distance_m,mesh_link_r1,mesh_link_r2")
    );
    let names: Vec<&str> = mh.split(',').collect();
    let col = |n: &str| names.iter().position(|c| *c == n).unwrap();
    let scene = MeshScene::from_scene(&Default::default(), [Bracelet::NoVision; 2]);
    let mut rows = 0;
    for (c, m) in capsule.lines().zip(mesh.lines()).skip(1) {
        assert!(m.starts_with(c), "capsule columns unchanged");
        let v: Vec<&str> = m.split(',').collect();
        let f = |n: &str| v[col(n)].parse::<f64>().unwrap();
        let q = |arm: u8| std::array::from_fn(|j| f(&format!("r{arm}_q{}", j + 1)));
        let base = BasePose::from_xyz_yaw(f("base_x"), f("base_y"), f("base_z"), f("base_yaw"));
        let expected = scene.clearance(&q(1), &q(2), &base);
        assert!((f("mesh_distance_m") - expected.distance).abs() < 1e-9);
        assert_eq!(v[col("mesh_link_r1")], expected.body_a.to_string());
        assert_eq!(v[col("mesh_link_r2")], expected.body_b.to_string());
        // The hulls lie inside the capsules' reach: never farther apart than the axes.
        assert!(f("mesh_distance_m") < f("axis_distance_m"));
        rows += 1;
    }
    assert_eq!(rows, 10);
}
