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
//! The warning threshold shown on the plot is the alert stage's own (`[alert] warn_axis_m`, its
//! one home), and the capsule radii and the bracelet are the distance stage's (`[distance]`),
//! read from the same file so that the picture matches what the pipeline computes. Every table
//! is read strictly and verified, as its own stage reads it.

use std::net::SocketAddr;
use std::path::Path;

use clearance_config::Document;
use clearance_geometry::LinkRadii;

/// The table's schema is in clearance-config (the supervisor checks it at load too).
pub use clearance_config::stages::ViewConfig;

/// Everything wrong with the tables the view reads, named (file, line, table, key).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] clearance_config::ConfigError),
    #[error("[distance]: {0}")]
    Radii(String),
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
        let doc = Document::load(path)?;
        doc.check_tables(clearance_config::TABLES)?;
        Self::from_document(&doc)
    }

    pub fn from_document(doc: &Document) -> Result<Self, ConfigError> {
        let view: ViewConfig = doc.load_table()?;
        let (page_addr, foxglove_addr) = view.check().map_err(|e| doc.invalid("view", e))?;
        let distance: clearance_config::stages::DistanceConfig = doc.load_table()?;
        let radii = clearance_mesh::pipeline::link_radii(&distance).map_err(ConfigError::Radii)?;
        let warn_axis_m = clearance_config::check_alert(doc)?.warn_axis_m;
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

    fn settings(text: &str) -> Result<Settings, ConfigError> {
        Settings::from_document(&Document::parse(Path::new("p.toml"), text).unwrap())
    }

    /// `[alert]` is read as the alert reads it: strictly and validated, not one key by hand.
    #[test]
    fn the_threshold_is_the_alerts_read_strictly() {
        let s = settings("[alert]\nwarn_axis_m = 0.15\nclear_axis_m = 0.17\n").unwrap();
        assert_eq!(s.warn_axis_m, 0.15);
        assert_eq!(settings("").unwrap().warn_axis_m, 0.2);
        for (text, wanted) in [
            ("[alert]\nwarn_axs_m = 0.15\n", "did you mean `warn_axis_m`"),
            ("[alert]\nwarn_axis_m = 0.3\n", "clear_axis_m"),
            (
                "[alert]\nwarn_axis_m = \"x\"\n",
                "p.toml:2: [alert] warn_axis_m",
            ),
            ("[view]\nfram_hz = 5\n", "did you mean `frame_hz`"),
            ("[view]\n\nframe_hz = 0\n", "p.toml:3: [view] frame_hz"),
        ] {
            let e = settings(text).unwrap_err().to_string();
            assert!(e.contains(wanted), "{text}: {e}");
        }
    }
}
