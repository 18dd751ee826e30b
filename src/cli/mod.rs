//! What the `dac` subcommands do, kept out of `src/bin` so tests can call it.

use anyhow::{Context, Result};

/// A thread pool of `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let n = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(n >= 1, "--threads must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .context("starting the thread pool")
}

/// Writes a file atomically: a temporary file in the same directory,
/// fsync, rename over the target, fsync of the directory. A reader sees the
/// old file or the new one, never a part.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    write_atomic_or_abort(path, bytes, false)
}

/// [`write_atomic`], or, with `abort_midway` (a test hook simulating a
/// kill), half the bytes written to the temporary file and the process
/// aborted before the rename.
pub fn write_atomic_or_abort(
    path: &std::path::Path,
    bytes: &[u8],
    abort_midway: bool,
) -> Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = path.file_name().context("a file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    if abort_midway {
        f.write_all(&bytes[..bytes.len() / 2])?;
        f.sync_all()?;
        eprintln!("fault injection: aborting while writing {}", path.display());
        std::process::abort();
    }
    f.write_all(bytes)
        .with_context(|| format!("writing {}", tmp.display()))?;
    f.sync_all()
        .with_context(|| format!("syncing {}", tmp.display()))?;
    drop(f);
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}
