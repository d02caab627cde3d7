//! The BVH format: a reader that never panics and names the line of every error, and a writer
//! that round-trips.
//!
//! Accepted: any channel order per joint, position channels on any joint, `End Site`, CRLF and
//! tabs, exponent notation, gzip-compressed files (`.bvh.gz`, recognised by their magic bytes).
//! Position channels give a joint's local translation (they replace its offset, as the usual
//! exporters mean them); rotation channels compose left to right in the order the file lists them,
//! in degrees.

mod error;
mod reader;
mod writer;

pub use error::{BvhError, BvhErrorKind};
pub use reader::{parse, parse_str};
pub use writer::{euler_angles, standard_layout, to_string, write};

use std::path::{Path, PathBuf};

use super::clip::Clip;

/// Most bytes a gzip file may inflate to (a guard against decompression bombs).
pub const MAX_INFLATED_BYTES: u64 = 2 << 30;

/// A BVH file could not be read: the path, and the I/O or format error.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Format { path: PathBuf, source: BvhError },
}

impl LoadError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            LoadError::Io { path, .. } | LoadError::Format { path, .. } => path,
        }
    }
}

/// Reads and parses a BVH (or gzip-compressed BVH) file, in the file's own units.
pub fn read_file(path: impl AsRef<Path>) -> Result<Clip, LoadError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LoadError::Io {
        path: path.into(),
        source,
    })?;
    parse(&bytes).map_err(|source| LoadError::Format {
        path: path.into(),
        source,
    })
}

#[cfg(test)]
mod tests;
