//! Set-up shared by the runtime's integration tests.

use clearance_runtime::{config::unique_suffix, Isolation};

/// An iceoryx2 config under a prefix of this test's own (`tag` + a unique suffix).
pub fn isolated_config(tag: &str) -> iceoryx2::config::Config {
    Isolation {
        prefix: Some(format!("{tag}{}_", unique_suffix())),
        root: None,
    }
    .iox_config()
    .unwrap()
}
