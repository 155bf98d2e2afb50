//! Output that appears whole or not at all: a file is written to a
//! temporary name in its folder and renamed; a folder is built under a hidden
//! staging name beside it and moved into place once complete. An interrupted
//! run leaves either the old output or the new one, never half of one.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so readers see either the old file or the whole new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = readable_temp_file(dir).map_err(|e| Error::write(path, e))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(|e| Error::write(path, e))?;
    tmp.persist(path).map_err(|e| Error::write(path, e.error))?;
    Ok(())
}

/// Starts writing a new output folder `out`, which must not exist: returns a
/// hidden staging folder beside it, to be moved into place by
/// [`publish_folder`] once complete, so an interrupted run leaves no
/// half-written `out` (the staging folder is removed if dropped).
pub fn stage_folder(out: &Path) -> Result<tempfile::TempDir> {
    if out.exists() {
        return Err(Error::Config(format!(
            "{} already exists: choose a new folder or remove it",
            out.display()
        )));
    }
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
    tempfile::Builder::new()
        .prefix(".posebench-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))
}

/// Moves a complete staging folder from [`stage_folder`] to `out`.
pub fn publish_folder(staging: tempfile::TempDir, out: &Path) -> Result<()> {
    let kept = staging.keep();
    std::fs::rename(&kept, out).map_err(|e| Error::write(out, e))
}

/// A temporary file in `dir` that, once renamed, is readable like any
/// other output (`rw-r--r--` on Unix, not the temporary file's private mode).
pub fn readable_temp_file(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir)
}
