//! The layering of the workspace (issue 22): the services stand on shared/ alone. No
//! `services/*` crate depends on another `services/*` crate (normal, dev or build dependency:
//! what two services share is a library under shared/), and `shared/messages`, the payloads every
//! process exchanges, depends on no other crate of the workspace. Read from `cargo metadata`, so a
//! new edge in any Cargo.toml fails here, named.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace folder a path lies in: `services/view`, `shared/messages`, `tests`, ...
fn member_dir(root: &Path, path: &Path) -> Option<String> {
    let rel = path.strip_prefix(root).ok()?;
    let mut parts = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned());
    let first = parts.next()?;
    Some(match parts.next() {
        Some(second) if first == "services" || first == "shared" => format!("{first}/{second}"),
        _ => first,
    })
}

/// Every forbidden edge of `metadata` (`cargo metadata --format-version 1 --no-deps`), as
/// "services/a -> services/b (dev)".
fn forbidden_edges(metadata: &Value) -> Vec<String> {
    let root = PathBuf::from(metadata["workspace_root"].as_str().expect("workspace_root"));
    let mut edges = Vec::new();
    for package in metadata["packages"].as_array().expect("packages") {
        let manifest = Path::new(package["manifest_path"].as_str().expect("manifest_path"));
        let Some(from) = member_dir(&root, manifest.parent().expect("manifest folder")) else {
            continue;
        };
        for dep in package["dependencies"].as_array().expect("dependencies") {
            // Only the workspace's own crates have a path.
            let Some(path) = dep["path"].as_str() else {
                continue;
            };
            let Some(to) = member_dir(&root, Path::new(path)) else {
                continue;
            };
            let service_to_service = from.starts_with("services/") && to.starts_with("services/");
            let messages_on_a_library = from == "shared/messages" && to != from;
            if service_to_service || messages_on_a_library {
                let kind = dep["kind"].as_str().unwrap_or("normal");
                edges.push(format!("{from} -> {to} ({kind})"));
            }
        }
    }
    edges.sort();
    edges
}

#[test]
fn services_stand_on_shared_alone() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| env!("CARGO").to_owned());
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let out = Command::new(&cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .arg("--manifest-path")
        .arg(&manifest)
        .output()
        .unwrap_or_else(|e| panic!("{cargo} metadata: {e}"));
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let metadata: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
    assert!(
        metadata["packages"].as_array().expect("packages").len() > 20,
        "cargo metadata listed the workspace's packages"
    );
    let edges = forbidden_edges(&metadata);
    assert!(
        edges.is_empty(),
        "a service may depend only on shared/ libraries and shared/messages on none; move what \
         they share into shared/:\n  {}",
        edges.join("\n  ")
    );
}

#[test]
fn the_check_names_every_forbidden_edge() {
    let package = |dir: &str, deps: &[(&str, &str)]| {
        let deps: Vec<Value> = deps
            .iter()
            .map(|(path, kind)| {
                let kind = (*kind != "normal").then_some(*kind);
                serde_json::json!({ "path": format!("/w/{path}"), "kind": kind })
            })
            .collect();
        serde_json::json!({ "manifest_path": format!("/w/{dir}/Cargo.toml"), "dependencies": deps })
    };
    let metadata = serde_json::json!({
        "workspace_root": "/w",
        "packages": [
            package("services/view", &[("shared/mesh", "normal"), ("services/distance", "normal")]),
            package("services/infer", &[("services/fk", "dev")]),
            package("shared/messages", &[("shared/kinematics", "normal")]),
            package("shared/mesh", &[("shared/messages", "normal")]),
            package("tests", &[("services/fk", "normal")]),
        ],
    });
    assert_eq!(
        forbidden_edges(&metadata),
        [
            "services/infer -> services/fk (dev)",
            "services/view -> services/distance (normal)",
            "shared/messages -> shared/kinematics (normal)",
        ]
    );
}
