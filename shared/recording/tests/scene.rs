//! The derived 3D scene with the link meshes, written into an MCAP file as the recorder writes it
//! and read back by the independent reader (the Python `mcap` package, scripts/setup-test-python):
//! the scene channel's schema, its 30 Hz decimation, and per arm every convex part as a triangle
//! list whose vertices, placed by its pose, are the mesh display's at the DH frames.

use clearance_geometry::LinkRadii;
use clearance_kinematics::BasePose;
use clearance_mesh::{dh_frames, ArmDisplay, Bracelet};
use clearance_messages::geometry::VALID;
use clearance_messages::{ArmGeometry, Clearance, RigidTransform, Stamps};
use clearance_recording::file::{FileOptions, McapFile};
use clearance_recording::scene::{SceneBuilder, SCENE_DIRECTIONS};
use clearance_recording::topics::topics;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const MS: u64 = 1_000_000;

/// The joint angles of sample `seq` (both arms moving slowly).
fn joints(seq: u64) -> [f64; 14] {
    std::array::from_fn(|j| 0.3 - 0.07 * j as f64 + 1e-3 * seq as f64)
}

fn base2() -> BasePose {
    BasePose::from_xyz_yaw(1.0, 0.1, 0.0, 2.9)
}

fn geometry(seq: u64) -> ArmGeometry {
    let mut g = ArmGeometry::invalid(seq, seq * MS, Stamps::default(), 0);
    g.flags = VALID;
    g.joints[..14].copy_from_slice(&joints(seq));
    g.bases[1] = RigidTransform::from(base2());
    let bases = [Isometry3::identity(), base2().to_isometry()];
    for (arm, base) in bases.iter().enumerate() {
        let q: [f64; 7] = std::array::from_fn(|j| g.joints[7 * arm + j]);
        for (dst, f) in g.points[arm].iter_mut().zip(dh_frames(&q, base)) {
            let t = f.translation.vector;
            *dst = [t.x, t.y, t.z];
        }
        g.point_count[arm] = 8;
    }
    g
}

fn clearance(seq: u64) -> Clearance {
    let stamps = Stamps {
        distance_ns: seq * MS + 500_000,
        ..Stamps::default()
    };
    let mut c = Clearance::invalid(seq, seq * MS, stamps, 0);
    c.flags = VALID;
    c.axis.distance_m = 0.3;
    c.axis.link = [4, 5];
    c.axis.witness = [[0.3, 0.0, 0.5], [0.6, 0.0, 0.5]];
    c.surface.distance_m = 0.18;
    c
}

/// Every message of the scene channel, read by the Python `mcap` package: its schema name and
/// the messages' JSON and sizes.
fn python_scenes(file: &Path) -> Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let setup = Command::new(root.join("scripts/setup-test-python"))
        .output()
        .expect("run scripts/setup-test-python");
    assert!(
        setup.status.success(),
        "scripts/setup-test-python failed:\n{}",
        String::from_utf8_lossy(&setup.stderr)
    );
    let script = r#"
import json, sys
from mcap.reader import make_reader
out = {"schema": None, "messages": [], "sizes": []}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
        if channel.topic != "clearance/scene":
            continue
        out["schema"] = schema.name
        out["messages"].append(json.loads(message.data))
        out["sizes"].append(len(message.data))
json.dump(out, sys.stdout)
"#;
    let o = Command::new(root.join(".venv-test/bin/python"))
        .arg("-c")
        .arg(script)
        .arg(file)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the Python reader on {}:\n{}",
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("a number")
}

#[test]
fn the_scene_carries_the_link_meshes_and_the_python_reader_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.mcap");
    let options = FileOptions {
        compress: true,
        chunk_bytes: 1024 * 1024,
        attachments: Vec::new(),
        metadata: Default::default(),
        scene: true,
    };
    let mut file = McapFile::create(&path, &topics(), &options).unwrap();
    let mut scenes = SceneBuilder::new(LinkRadii::GEN3, 30.0).with_meshes(Bracelet::Vision);
    let mut json = Vec::new();
    let mut written = 0;
    // One second at 1 kHz.
    for seq in 1..=1000 {
        scenes.on_geometry(&geometry(seq));
        if let Some(t) = scenes.on_clearance(&clearance(seq), &mut json) {
            file.write_scene(seq, t, &json).unwrap();
            written += 1;
        }
    }
    file.finish().unwrap();
    let bytes = std::fs::metadata(&path).unwrap().len();

    let py = python_scenes(&path);
    assert_eq!(py["schema"], "foxglove.SceneUpdate");
    let messages = py["messages"].as_array().unwrap();
    assert_eq!(messages.len(), written);
    // 30 Hz over one second.
    assert!((29..=31).contains(&written), "{written} scenes");
    let sizes: Vec<u64> = py["sizes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    println!(
        "{written} scenes: {} bytes each (JSON), the file {bytes} bytes with lz4 chunks",
        sizes[0]
    );
    assert!(sizes.iter().all(|&s| s < 128 * 1024), "{sizes:?}");

    let display = ArmDisplay::new(Bracelet::Vision, SCENE_DIRECTIONS);
    let first = &messages[0];
    let seq: u64 = first["entities"][0]["metadata"][0]["value"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    let g = geometry(seq);
    let bases = [Isometry3::identity(), base2().to_isometry()];
    let entities = first["entities"].as_array().unwrap();
    assert_eq!(entities.len(), 3, "two arms and the closest pair");
    for (arm, e) in entities[..2].iter().enumerate() {
        assert_eq!(e["id"], format!("arm{}", arm + 1));
        assert_eq!(e["frame_id"], "robot1_base");
        let lists = e["triangles"].as_array().unwrap();
        assert_eq!(lists.len(), 13, "vision bracelets: 13 convex parts");
        assert!(
            e["cylinders"].as_array().unwrap().is_empty(),
            "no instrument"
        );
        let q: [f64; 7] = std::array::from_fn(|j| g.joints[7 * arm + j]);
        for (t, (part, pose)) in lists.iter().zip(display.posed(&q, &bases[arm])) {
            let points = t["points"].as_array().unwrap();
            let indices = t["indices"].as_array().unwrap();
            assert_eq!(points.len(), part.vertices.len());
            assert_eq!(indices.len(), 3 * part.triangles.len());
            assert!(indices
                .iter()
                .all(|i| (i.as_u64().unwrap() as usize) < points.len()));
            let p = &t["pose"];
            let placed = Isometry3::from_parts(
                Translation3::new(
                    f(&p["position"]["x"]),
                    f(&p["position"]["y"]),
                    f(&p["position"]["z"]),
                ),
                UnitQuaternion::from_quaternion(Quaternion::new(
                    f(&p["orientation"]["w"]),
                    f(&p["orientation"]["x"]),
                    f(&p["orientation"]["y"]),
                    f(&p["orientation"]["z"]),
                )),
            );
            for (v, want) in points.iter().zip(&part.vertices) {
                let got = placed * Point3::new(f(&v["x"]), f(&v["y"]), f(&v["z"]));
                assert!(
                    (got - pose * want).norm() < 1e-3,
                    "arm {arm} body {}",
                    part.body
                );
            }
        }
    }
    assert_eq!(entities[2]["id"], "closest_pair");
    assert_eq!(entities[2]["lines"].as_array().unwrap().len(), 1);
}
