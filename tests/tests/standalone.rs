//! A stage run on its own (no supervisor) and stopped with Ctrl-C leaves nothing of iceoryx2
//! behind: no `*.global_mgmt` file in /dev/shm, no file under the isolation root
//! (clearance_runtime::leftovers).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use clearance_e2e::wait_until;

/// Every /dev/shm entry of `prefix` and every file below `root`.
fn leftovers(prefix: &str, root: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default();
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    walk(root, &mut found);
    found
}

fn run_alone_then_sigint(binary: &str, table: &str) {
    let prefix = format!("alone{}{}_", std::process::id(), binary.len());
    let dir = std::env::temp_dir().join(format!("clearance-{prefix}"));
    let root = dir.join("iox");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("pipeline.toml");
    std::fs::write(
        &config,
        format!(
            "[isolation]\nprefix = \"{prefix}\"\nroot = \"{}\"\n\n{table}\n",
            root.display()
        ),
    )
    .unwrap();
    let mut child = Command::new(clearance_e2e::binary(binary).unwrap())
        .arg("--config")
        .arg(&config)
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .stderr(std::fs::File::create(dir.join("stderr.txt")).unwrap())
        .spawn()
        .unwrap();
    let log = || std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
    // Up once its node's files exist (the global management segment among them).
    assert!(
        wait_until(Duration::from_secs(20), || !leftovers(&prefix, &root)
            .is_empty()),
        "{binary} never created its node\n{}",
        log()
    );
    // SAFETY: plain syscall on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let end = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < end,
            "{binary} did not stop on SIGINT\n{}",
            log()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{binary}: {status:?}\n{}", log());
    let left = leftovers(&prefix, &root);
    for f in left.iter().filter(|f| f.starts_with("/dev/shm")) {
        let _ = std::fs::remove_file(f); // leave nothing, even when failing
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(left.is_empty(), "{binary} left behind: {left:?}");
}

#[test]
fn a_stage_run_alone_and_stopped_with_sigint_leaves_nothing() {
    run_alone_then_sigint("clearance-fk", "");
    let scenario = clearance_e2e::config_dir().join("scenarios/approach.toml");
    run_alone_then_sigint(
        "clearance-acquire",
        &format!(
            "[acquire]\nbackend = \"mock\"\nscenario = \"{}\"\nat_end = \"idle\"",
            scenario.display()
        ),
    );
}
