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
    let tmp = with_extension_of(&tmp, path);
    finish_atomic(path, &dir, &tmp, write)
}

/// [`write_atomic_keeping_extension`] for a file that must not exist yet:
/// the finished temporary file is linked to `path`, which fails (and
/// leaves whatever is there alone) if `path` appeared meanwhile, e.g.
/// written by a second process; the temporary file is removed either way.
pub fn write_new_keeping_extension(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let (dir, tmp) = temp_path(path)?;
    let tmp = with_extension_of(&tmp, path);
    finish(path, &dir, &tmp, write, Commit::New)
}

/// `tmp` with `path`'s extension appended (`.NAME.tmpPID.EXT`).
fn with_extension_of(tmp: &Path, path: &Path) -> PathBuf {
    match path.extension() {
        Some(e) => tmp.with_file_name(format!(
            "{}.{}",
            tmp.file_name().expect("a name").to_string_lossy(),
            e.to_string_lossy()
        )),
        None => tmp.to_path_buf(),
    }
}

/// The temporary files [`write_atomic_keeping_extension`] and
/// [`write_new_keeping_extension`] would use for `path`, left behind by
/// processes that no longer run (a `kill -9` mid-write): `.NAME.tmpPID`
/// and `.NAME.tmpPID.EXT` in `path`'s folder whose PID is not a live
/// process. Removes them and returns how many there were.
pub fn remove_dead_temporaries(path: &Path) -> Result<usize> {
    let (dir, _) = temp_path(path)?;
    let name = path.file_name().context("a file name")?.to_string_lossy();
    let prefix = format!(".{name}.tmp");
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(0);
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let f = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = f.strip_prefix(&prefix) else {
            continue;
        };
        let pid = rest.strip_suffix(ext.as_str()).unwrap_or(rest);
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        let alive = pid != std::process::id() && Path::new(&format!("/proc/{pid}")).exists();
        if !alive && e.file_type().is_ok_and(|t| t.is_file()) {
            std::fs::remove_file(e.path())
                .with_context(|| format!("removing the leftover {}", e.path().display()))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// How a finished temporary file takes its place.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Commit {
    /// Renamed over whatever is there.
    Replace,
    /// Linked to a name that must not exist.
    New,
}

fn finish_atomic(
    path: &Path,
    dir: &Path,
    tmp: &Path,
    write: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    finish(path, dir, tmp, write, Commit::Replace)
}

fn finish(
    path: &Path,
    dir: &Path,
    tmp: &Path,
    write: impl FnOnce(&Path) -> Result<()>,
    commit: Commit,
) -> Result<()> {
    let tmp = tmp.to_path_buf();
    let placed = write(&tmp)
        .and_then(|()| {
            std::fs::File::open(&tmp)
                .and_then(|f| f.sync_all())
                .with_context(|| format!("syncing {}", tmp.display()))
        })
        .and_then(|()| match commit {
            Commit::Replace => std::fs::rename(&tmp, path)
                .with_context(|| format!("renaming {} to {}", tmp.display(), path.display())),
            Commit::New => match std::fs::hard_link(&tmp, path) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(anyhow::anyhow!(
                    "{} appeared while this was being written (a second writer?); it is left as \
                     it is",
                    path.display()
                )),
                Err(e) => Err(e)
                    .with_context(|| format!("linking {} to {}", tmp.display(), path.display())),
            },
        });
    if placed.is_err() || commit == Commit::New {
        let _ = std::fs::remove_file(&tmp);
    }
    placed?;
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
        // Errors name the file being written, not its temporary.
        let mut f = std::fs::File::create(tmp)
            .with_context(|| format!("creating {} (as {})", path.display(), tmp.display()))?;
        if abort_midway {
            f.write_all(&bytes[..bytes.len() / 2])?;
            f.sync_all()?;
            eprintln!("fault injection: aborting while writing {}", path.display());
            std::process::abort();
        }
        f.write_all(bytes)
            .with_context(|| format!("writing {}", path.display()))
    })
}
