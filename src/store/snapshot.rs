//! The database as an artifact: a consistent copy of a live database (`VACUUM INTO`) and its
//! content hash, written beside it as `FILE.sha256` in `sha256sum`'s format, so replicas can
//! fetch one file, check it, and say which one they serve. A snapshot is made so that serving
//! it (opening, loading, closing) does not change a byte of it.

use std::io::Read as _;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::{SqlitePool, StoreError};

/// Copies the database behind `pool` into `out` (which must not exist) as one self-contained
/// file, consistent even while writers go on, then hashes it and writes `out.sha256`.
/// Returns the hash (hex).
pub async fn snapshot(pool: &SqlitePool, out: &Path) -> Result<String, StoreError> {
    if out.exists() {
        return Err(StoreError::Io {
            path: out.into(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the snapshot file already exists (refusing to overwrite it)",
            ),
        });
    }
    let target = out.to_str().ok_or_else(|| StoreError::Io {
        path: out.into(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "path is not UTF-8"),
    })?;
    sqlx::query("VACUUM INTO ?")
        .bind(target)
        .execute(pool)
        .await?;
    // The copy comes out in rollback-journal mode; opening it once the way the server does
    // (WAL, migrations) makes every later open leave its bytes alone, so its hash holds.
    super::open(out).await?.close().await;
    let path = out.to_path_buf();
    let hash = super::blocking(move || file_sha256(&path))
        .await?
        .map_err(|source| StoreError::Io {
            path: out.into(),
            source,
        })?;
    let side = sidecar(out);
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned());
    std::fs::write(&side, format!("{hash}  {}\n", name.unwrap_or_default())).map_err(|source| {
        StoreError::Io {
            path: side.clone(),
            source,
        }
    })?;
    Ok(hash)
}

/// `FILE.sha256`, the hash file beside a snapshot.
pub fn sidecar(file: &Path) -> PathBuf {
    let mut s = file.as_os_str().to_owned();
    s.push(".sha256");
    PathBuf::from(s)
}

/// sha256 of a file's bytes, hex.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex::encode(h.finalize()))
}

/// The hash recorded in `FILE.sha256` beside `file`, if that file exists: its first word.
pub fn recorded_sha256(file: &Path) -> std::io::Result<Option<String>> {
    match std::fs::read_to_string(sidecar(file)) {
        Ok(s) => Ok(s.split_whitespace().next().map(str::to_ascii_lowercase)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_and_sidecars() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.db");
        std::fs::write(&f, b"abc").unwrap();
        assert_eq!(
            file_sha256(&f).unwrap(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(sidecar(&f), dir.path().join("a.db.sha256"));
        assert_eq!(recorded_sha256(&f).unwrap(), None);
        std::fs::write(sidecar(&f), "ABCD  a.db\n").unwrap();
        assert_eq!(recorded_sha256(&f).unwrap().as_deref(), Some("abcd"));
    }
}
