//! The `[view]` table of the pipeline TOML.
//!
//! ```toml
//! [view]
//! bind = "127.0.0.1:8080"           # the operator page (loopback only by default: docs/view.md)
//! foxglove_bind = "127.0.0.1:8765"  # the Foxglove WebSocket endpoint; "" = off
//! frame_hz = 50                     # display rate (the pipeline runs at 1 kHz)
//! stale_ms = 300                    # no Alert for this long: the page says the feed stopped
//! max_clients = 64                  # page connections served at once; more are refused
//! ```
//!
//! The warning threshold shown on the plot is the alert stage's own (`[alert] warn_axis_m`), and
//! the capsule radii are the distance stage's (`[distance] radii` / `link_radii_m`), read from
//! the same file so that the picture matches what the pipeline computes.

use std::net::SocketAddr;
use std::path::Path;

use clearance_geometry::LinkRadii;

/// The table's schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::ViewConfig;

/// Everything wrong with the `[view]` table, named.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("[view] {0}")]
    Table(#[from] clearance_config::Invalid),
    #[error(transparent)]
    Runtime(#[from] clearance_runtime::RuntimeError),
    #[error("[distance]: {0}")]
    Radii(String),
    #[error("[alert]: {0}")]
    Alert(String),
}

/// What the view needs from the whole pipeline file.
#[derive(Clone, Debug)]
pub struct Settings {
    pub view: ViewConfig,
    pub page_addr: SocketAddr,
    /// None: the Foxglove endpoint is off.
    pub foxglove_addr: Option<SocketAddr>,
    pub radii: LinkRadii,
    pub warn_axis_m: f64,
    /// The distance stage's mesh bracelet (`[distance] bracelet`): the arms are drawn with it.
    pub bracelet: clearance_mesh::Bracelet,
}

impl Settings {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let view: ViewConfig = clearance_runtime::load_section(path, "view")?;
        let (page_addr, foxglove_addr) = view.check()?;
        let distance: clearance_config::stages::DistanceConfig =
            clearance_runtime::load_section(path, "distance")?;
        let radii = clearance_mesh::pipeline::link_radii(&distance).map_err(ConfigError::Radii)?;
        let warn_axis_m = warn_threshold(path)?;
        Ok(Settings {
            view,
            page_addr,
            foxglove_addr,
            radii,
            warn_axis_m,
            bracelet: clearance_mesh::pipeline::bracelet(distance.bracelet),
        })
    }
}

/// `[alert] warn_axis_m` (the alert's default when absent). Only this key is read: the view
/// must not fail on the alert table's other keys (the alert stage checks those).
fn warn_threshold(path: &Path) -> Result<f64, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| {
        clearance_runtime::RuntimeError::ConfigRead {
            path: path.to_owned(),
            source,
        }
    })?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| clearance_runtime::RuntimeError::ConfigParse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
    match table.get("alert").and_then(|a| a.get("warn_axis_m")) {
        None => Ok(clearance_alert::AlertConfig::default().warn_axis_m),
        Some(v) => v
            .as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| {
                ConfigError::Alert(format!("warn_axis_m = {v}: not a distance in metres > 0"))
            }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_errors_are_named() {
        let (page, fox) = ViewConfig::default().check().unwrap();
        assert_eq!(page.to_string(), "127.0.0.1:8080");
        assert_eq!(fox.unwrap().port(), 8765);
        let bad = ViewConfig {
            bind: "localhost".into(),
            ..ViewConfig::default()
        };
        let err = bad.check().unwrap_err().to_string();
        assert!(err.contains("bind") && err.contains("localhost"), "{err}");
        let off = ViewConfig {
            foxglove_bind: String::new(),
            ..ViewConfig::default()
        };
        assert_eq!(off.check().unwrap().1, None);
        let slow = ViewConfig {
            frame_hz: 0.0,
            ..ViewConfig::default()
        };
        assert!(slow.check().unwrap_err().to_string().contains("frame_hz"));
    }
}
