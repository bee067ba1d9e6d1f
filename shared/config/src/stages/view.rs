//! `[view]`: the operator page and the Foxglove endpoint (services/view).
//!
//! ```toml
//! [view]
//! bind = "127.0.0.1:8080"           # the operator page (loopback only by default: docs/view.md)
//! foxglove_bind = "127.0.0.1:8765"  # the Foxglove WebSocket endpoint; "" = off
//! frame_hz = 50                     # display rate (the pipeline runs at 1 kHz)
//! stale_ms = 300                    # no Alert for this long: the page says the feed stopped
//! max_clients = 64                  # page connections served at once; more are refused
//! ```

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

use crate::{Document, Invalid, Table};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ViewConfig {
    pub bind: String,
    pub foxglove_bind: String,
    pub frame_hz: f64,
    pub stale_ms: u64,
    pub max_clients: usize,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            bind: "127.0.0.1:8080".into(),
            foxglove_bind: "127.0.0.1:8765".into(),
            frame_hz: 50.0,
            stale_ms: 300,
            max_clients: 64,
        }
    }
}

impl ViewConfig {
    fn addr(key: &'static str, value: &str) -> Result<SocketAddr, Invalid> {
        value.parse().map_err(|_| {
            Invalid::new(
                key,
                format!("{value:?}: not an IP address and port, e.g. \"127.0.0.1:8080\""),
            )
        })
    }

    /// The page's address and the Foxglove endpoint's (None: off).
    pub fn check(&self) -> Result<(SocketAddr, Option<SocketAddr>), Invalid> {
        if !(self.frame_hz.is_finite() && (1.0..=200.0).contains(&self.frame_hz)) {
            return Err(Invalid::new(
                "frame_hz",
                format!("{}: must be between 1 and 200", self.frame_hz),
            ));
        }
        if self.stale_ms == 0 {
            return Err(Invalid::new("stale_ms", "0: must be at least 1"));
        }
        if self.max_clients == 0 {
            return Err(Invalid::new("max_clients", "0: must be at least 1"));
        }
        let page = Self::addr("bind", &self.bind)?;
        let foxglove = if self.foxglove_bind.is_empty() {
            None
        } else {
            Some(Self::addr("foxglove_bind", &self.foxglove_bind)?)
        };
        if foxglove == Some(page) {
            return Err(Invalid::new(
                "foxglove_bind",
                format!("{:?}: must differ from bind", self.foxglove_bind),
            ));
        }
        Ok((page, foxglove))
    }
}

impl Table for ViewConfig {
    const NAME: &'static str = "view";

    fn verify(&self, _doc: &Document) -> Result<(), Invalid> {
        self.check().map(|_| ())
    }
}
