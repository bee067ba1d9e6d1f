//! What iceoryx2 leaves per isolation prefix once every node of it is gone, removed by the last
//! process out.
//!
//! Why it is left: every node opens (or creates) the prefix's global management segment, a
//! persistent shared-memory counter (`/dev/shm/<prefix>node.<version>.global_mgmt`) that no
//! process owns, so iceoryx2 never removes it: it cannot know that no other process of the
//! prefix is about to use it. The supervisor removed it at the end of its runs; a stage run on its
//! own (`clearance-acquire --config ...`, stopped with Ctrl-C) left one per prefix, and the empty
//! folders of the root path with it.
//!
//! The fix: every node made by [`crate::create_node`] registers its config here, and when the
//! process exits (after `main` returned and its nodes were dropped, or `std::process::exit`)
//! the segment and the empty root folders are removed, if no node of the prefix is left (alive
//! or dead: a dead node's resources are the supervisor's to clean). The default prefix is never
//! touched: other programs share it.

use std::sync::{Mutex, Once};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;

type Remover = fn(&Config) -> bool;

static REGISTERED: Mutex<Vec<(Config, Remover)>> = Mutex::new(Vec::new());
static AT_EXIT: Once = Once::new();

/// Remove `cfg`'s per-prefix leftovers when this process exits.
pub(crate) fn remove_at_exit<S: IoxService>(cfg: &Config) {
    if is_default_prefix(cfg) {
        return;
    }
    AT_EXIT.call_once(|| {
        // SAFETY: registers a plain extern "C" function without arguments.
        unsafe { libc::atexit(at_exit) };
    });
    if let Ok(mut list) = REGISTERED.lock() {
        let same = |c: &Config| {
            c.global.prefix == cfg.global.prefix && c.global.root_path() == cfg.global.root_path()
        };
        if !list.iter().any(|(c, _)| same(c)) {
            list.push((cfg.clone(), remove_if_last::<S>));
        }
    }
}

extern "C" fn at_exit() {
    let list = match REGISTERED.lock() {
        Ok(mut l) => std::mem::take(&mut *l),
        Err(_) => return,
    };
    for (cfg, remove) in list {
        // No panic may cross the C boundary.
        let _ = std::panic::catch_unwind(|| remove(&cfg));
    }
}

fn is_default_prefix(cfg: &Config) -> bool {
    cfg.global.prefix == Config::default().global.prefix
}

/// When no node of `cfg`'s prefix exists: removes its global management segment and the empty
/// folders of its root path; returns whether it did.
pub fn remove_if_last<S: IoxService>(cfg: &Config) -> bool {
    if is_default_prefix(cfg) {
        return false;
    }
    let mut nodes = 0;
    if Node::<S>::list(cfg, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .is_err()
        || nodes > 0
    {
        return false;
    }
    // SAFETY: no node of this prefix exists (checked just above), so no process uses the
    // segment; one starting right now would open or create it again.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<S>(cfg) };
    // The empty folders of a root of the run's own (the default root is shared: others of
    // other prefixes may be creating theirs right now).
    if cfg.global.root_path() != Config::default().global.root_path() {
        if let Ok(root) = std::str::from_utf8(cfg.global.root_path().as_bytes()) {
            remove_empty_dirs(std::path::Path::new(root));
        }
    }
    true
}

/// Removes `dir` and its subfolders where they are empty (files are left where they are).
fn remove_empty_dirs(dir: &std::path::Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                remove_empty_dirs(&e.path());
            }
        }
    }
    let _ = std::fs::remove_dir(dir); // fails, and is left, when not empty
}
