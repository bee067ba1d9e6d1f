use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RuntimeError {
    #[error("cannot read config file {path}: {source}")]
    ConfigRead {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    ConfigParse { path: PathBuf, message: String },
    #[error("config file {path}: section [{section}]: {message}")]
    ConfigSection {
        path: PathBuf,
        section: String,
        message: String,
    },
    /// A pipeline file's table or key is wrong (file, line, table, key and the closest name).
    #[error(transparent)]
    Config(Box<clearance_config::ConfigError>),
    #[error("isolation setting {what} = {value:?}: {message}")]
    Isolation {
        what: &'static str,
        value: String,
        message: String,
    },
    /// An iceoryx2 call failed; `what` says which.
    #[error("iceoryx2: {what}: {detail}")]
    Iox { what: String, detail: String },
    #[error("cannot install the Ctrl-C/SIGTERM handler: {0}")]
    Signal(String),
    #[error("stage {stage}: {message}")]
    Stage {
        stage: &'static str,
        message: String,
    },
}

impl From<clearance_config::ConfigError> for RuntimeError {
    fn from(e: clearance_config::ConfigError) -> Self {
        RuntimeError::Config(Box::new(e))
    }
}

/// Map an iceoryx2 error (they implement Debug) into [`RuntimeError::Iox`].
pub(crate) fn iox<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> RuntimeError {
    let what = what.into();
    move |e| RuntimeError::Iox {
        what,
        detail: format!("{e:?}"),
    }
}

/// [`iox`] for the per-sample calls: the message (`"{what} {name}"`) is built only when the call
/// failed, so that a sample costs no allocation.
pub(crate) fn iox_at<'a, E: std::fmt::Debug>(
    what: &'static str,
    name: &'a str,
) -> impl FnOnce(E) -> RuntimeError + 'a {
    move |e| RuntimeError::Iox {
        what: format!("{what} {name}"),
        detail: format!("{e:?}"),
    }
}
