//! Logging: tracing-subscriber to stderr, filter from RUST_LOG (default `info`), and iceoryx2's
//! own logger raised to warnings (its default is info, chatty at every port creation).

use tracing_subscriber::EnvFilter;

/// Initialise logging once; later calls are no-ops.
pub fn init(stage: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    tracing::debug!(stage, "logging initialised");
}
