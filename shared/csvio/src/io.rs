//! Where rows come from and go to. A file output is written to a temporary file in the same
//! directory and renamed over the destination only when the whole command succeeded, so a
//! failed run never leaves a partial file that looks complete. Standard output cannot be taken
//! back: there a non-zero exit status means the stream is incomplete.

use crate::error::CsvError;
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// The input stream and its name for messages.
pub struct Input {
    pub(crate) name: String,
    pub(crate) reader: Box<dyn Read + Send>,
    /// Size in bytes when the input is a regular file (for the progress bar).
    pub(crate) size: Option<u64>,
}

impl Input {
    /// Opens a file, or standard input for `None` or `-`.
    pub fn open(path: Option<&Path>) -> Result<Input, CsvError> {
        match path {
            None => Ok(Self::stdin()),
            Some(p) if p == Path::new("-") => Ok(Self::stdin()),
            Some(p) => {
                let name = p.display().to_string();
                let file = File::open(p).map_err(|source| CsvError::Io {
                    file: name.clone(),
                    error: source,
                })?;
                let size = file
                    .metadata()
                    .ok()
                    .filter(|m| m.is_file())
                    .map(|m| m.len());
                Ok(Input {
                    name,
                    reader: Box::new(file),
                    size,
                })
            }
        }
    }

    pub fn stdin() -> Input {
        Input {
            name: "<stdin>".to_string(),
            reader: Box::new(io::stdin()),
            size: None,
        }
    }

    /// Any reader (tests, in-memory data).
    pub fn from_reader(name: impl Into<String>, reader: impl Read + Send + 'static) -> Input {
        Input {
            name: name.into(),
            reader: Box::new(reader),
            size: None,
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

enum Sink {
    /// Temporary file beside `dest`, renamed on commit, removed when dropped uncommitted.
    File {
        tmp: tempfile::NamedTempFile,
        dest: PathBuf,
    },
    Stream(Box<dyn Write + Send>),
}

/// The output stream and its name for messages.
pub struct Output {
    pub(crate) name: String,
    sink: Sink,
}

impl Output {
    /// Creates a file output, or standard output for `None` or `-`.
    pub fn create(path: Option<&Path>) -> Result<Output, CsvError> {
        let p = match path {
            None => return Ok(Self::stdout()),
            Some(p) if p == Path::new("-") => return Ok(Self::stdout()),
            Some(p) => p,
        };
        let name = p.display().to_string();
        if p.metadata().is_ok_and(|m| !m.is_file()) {
            // A device or pipe such as /dev/null: nothing to rename, write straight through.
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(p)
                .map_err(|source| CsvError::Io {
                    file: name.clone(),
                    error: source,
                })?;
            return Ok(Output {
                name,
                sink: Sink::Stream(Box::new(file)),
            });
        }
        let io_err = |source| CsvError::Io {
            file: name.clone(),
            error: source,
        };
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let file_name = p
            .file_name()
            .ok_or_else(|| io_err(io::Error::other("not a file name")))?;
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{}.", file_name.to_string_lossy()))
            .suffix(".partial")
            .tempfile_in(dir)
            .map_err(io_err)?;
        Ok(Output {
            name,
            sink: Sink::File {
                tmp,
                dest: p.to_path_buf(),
            },
        })
    }

    pub fn stdout() -> Output {
        Output {
            name: "<stdout>".to_string(),
            sink: Sink::Stream(Box::new(io::stdout())),
        }
    }

    /// Any writer (tests, in-memory data); committing only flushes it.
    pub fn to_writer(name: impl Into<String>, writer: impl Write + Send + 'static) -> Output {
        Output {
            name: name.into(),
            sink: Sink::Stream(Box::new(writer)),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub(crate) fn write_all(&mut self, bytes: &[u8]) -> Result<(), CsvError> {
        let r = match &mut self.sink {
            Sink::File { tmp, .. } => tmp.as_file_mut().write_all(bytes),
            Sink::Stream(w) => w.write_all(bytes),
        };
        r.map_err(|source| self.io_error(source))
    }

    fn io_error(&self, source: io::Error) -> CsvError {
        CsvError::Io {
            file: self.name.clone(),
            error: source,
        }
    }

    /// Makes the output final: flushes a stream, or renames the temporary file over
    /// the destination.
    pub(crate) fn commit(self) -> Result<(), CsvError> {
        let name = self.name;
        let err = |source| CsvError::Io {
            file: name.clone(),
            error: source,
        };
        match self.sink {
            Sink::Stream(mut w) => w.flush().map_err(err),
            Sink::File { tmp, dest } => {
                set_readable(tmp.path()).map_err(err)?;
                tmp.persist(&dest).map_err(|e| err(e.error))?;
                Ok(())
            }
        }
    }
}

/// Temporary files are created private (0600); a result file gets the usual 0644.
#[cfg(unix)]
fn set_readable(path: &Path) -> io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644))
}

#[cfg(not(unix))]
fn set_readable(_: &Path) -> io::Result<()> {
    Ok(())
}
