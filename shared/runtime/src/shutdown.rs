//! Shutdown flag set by SIGINT/SIGTERM (ctrlc with its termination feature). iceoryx2's own
//! signal handling is disabled, so the WaitSet loops see the flag on their interval tick.

use crate::error::RuntimeError;
use crate::Result;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Clone, Debug, Default)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// A flag nobody sets but [`Shutdown::request`] (tests, embedded use).
    pub fn new() -> Self {
        Self::default()
    }

    /// A flag set on SIGINT or SIGTERM. Call once per process.
    pub fn on_signals() -> Result<Self> {
        let flag = Self::new();
        let f = flag.clone();
        ctrlc::set_handler(move || f.request()).map_err(|e| RuntimeError::Signal(e.to_string()))?;
        Ok(flag)
    }

    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    pub fn requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}
