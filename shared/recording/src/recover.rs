//! `clearance recording recover IN -o OUT`: a complete, indexed copy of the readable part of a
//! recording that was cut short, for tools that need the summary section to seek. (Reading a
//! cut file needs no recovery: every reader here reads it up to the last complete chunk.)
//! Attachments and metadata are not copied.

use crate::read::ReadError;
use mcap::McapError;
use std::io::BufReader;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{path}: {detail}")]
    Write { path: String, detail: String },
}

/// Copy every readable message of `input` into the new file `output`; the number copied and
/// whether the input was cut short (a damaged record ends the copy like a cut).
pub fn recover(input: &Path, output: &Path) -> Result<(u64, bool), RecoverError> {
    let werr = |detail: String| RecoverError::Write {
        path: output.display().to_string(),
        detail,
    };
    let file = std::fs::File::open(input).map_err(|source| ReadError::Open {
        path: input.to_owned(),
        source,
    })?;
    let out = std::fs::File::options()
        .write(true)
        .create_new(true)
        .open(output)
        .map_err(|e| werr(e.to_string()))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .create(std::io::BufWriter::new(out))
        .map_err(|e| werr(e.to_string()))?;
    let options = crate::read::reader_options();
    let mut n = 0u64;
    let mut cut = false;
    for m in mcap::io::MessageReader::new_with_options(BufReader::new(file), options) {
        match m {
            Ok(m) => {
                writer.write(&m).map_err(|e| werr(e.to_string()))?;
                n += 1;
            }
            Err(McapError::BadMagic) if n == 0 => {
                let _ = std::fs::remove_file(output);
                return Err(ReadError::NotMcap {
                    path: input.to_owned(),
                }
                .into());
            }
            Err(_) => {
                cut = true;
                break;
            }
        }
    }
    writer.finish().map_err(|e| werr(e.to_string()))?;
    Ok((n, cut))
}
