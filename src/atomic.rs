//! Atomic file writes: the new contents go to a temporary file in the
//! target's folder, which is synced and renamed over the target, then the
//! folder is synced. A reader sees the old file or the new one, never a
//! part, and a killed writer leaves at most a stray temporary file.
//!
//! Append-only logs (a run's CSV files, its TensorBoard events) are the
//! other kind: a checkpoint records their length, and a resumed run cuts
//! them back to it ([`reopen_cut`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The temporary name of `path` for this process: `.NAME.tmpPID` in the
/// same folder (a rename never crosses file systems).
fn temp_path(path: &Path) -> Result<(PathBuf, PathBuf)> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let name = path.file_name().context("a file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    Ok((dir, tmp))
}

/// Opens the append-only file `path` for appending after cutting it to
/// `len` bytes, the length a checkpoint recorded (what was written after
/// that checkpoint is dropped); a file shorter than that is an error.
pub fn reopen_cut(path: &Path, len: u64) -> Result<std::fs::File> {
    use std::io::{Seek, SeekFrom};
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let have = file.metadata()?.len();
    if have < len {
        anyhow::bail!(
            "{}: {have} bytes, shorter than the {len} recorded in the checkpoint",
            path.display()
        );
    }
    file.set_len(len)?;
    file.seek(SeekFrom::End(0))?;
    Ok(file)
}

/// Writes `path` atomically with `write`, which gets the temporary file's
/// path and must leave the whole contents there (writers that open the
/// file themselves, such as HDF5's, use this).
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let (dir, tmp) = temp_path(path)?;
    finish_atomic(path, &dir, &tmp, write)
}

/// [`write_atomic_with`] with a temporary name that keeps `path`'s
/// extension (`.NAME.tmpPID.png`), for writers that pick the format from
/// it (the PNG figures).
pub fn write_atomic_keeping_extension(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let (dir, tmp) = temp_path(path)?;
    let tmp = match path.extension() {
        Some(e) => tmp.with_file_name(format!(
            "{}.{}",
            tmp.file_name().expect("a name").to_string_lossy(),
            e.to_string_lossy()
        )),
        None => tmp,
    };
    finish_atomic(path, &dir, &tmp, write)
}

fn finish_atomic(
    path: &Path,
    dir: &Path,
    tmp: &Path,
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let tmp = tmp.to_path_buf();
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_or_abort(path, bytes, false)
}

/// [`write_atomic`], or, with `abort_midway` (a test hook simulating a
/// kill), half the bytes written to the temporary file and the process
/// aborted before the rename.
pub fn write_atomic_or_abort(path: &Path, bytes: &[u8], abort_midway: bool) -> Result<()> {
    use std::io::Write;
    write_atomic_with(path, |tmp| {
        let mut f =
            std::fs::File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
        if abort_midway {
            f.write_all(&bytes[..bytes.len() / 2])?;
            f.sync_all()?;
            eprintln!("fault injection: aborting while writing {}", path.display());
            std::process::abort();
        }
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))
    })
}
