//! One writer per run folder: an advisory lock on `DIR/.lock`, held for
//! the life of the process that writes the folder (`dac train`, `dac
//! collect`, a `dac sweep` cell's child).
//!
//! The lock is the kernel's `flock` on an open file (std's `File::lock`), so
//! it goes away with its process however that ends (exit, panic, SIGKILL):
//! a lock left by a dead process is simply taken by the next one. The file
//! holds the holder's pid, for the message the next writer gets. A second
//! writer fails at once with a one-line error naming that pid; it never
//! waits.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read as _, Seek as _, SeekFrom, Write as _};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The lock file's name inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// A held run-folder lock; released when dropped (or when the process
/// ends).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    path: PathBuf,
}

impl RunLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Takes the lock of run folder `dir` (created if missing) for `what`
/// (`dac train`, ...). Fails if another process holds it, naming its pid.
pub fn acquire(dir: &Path, what: &str) -> Result<RunLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("opening the lock file {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let holder = read_pid(&mut file);
            let holder = holder.trim();
            let who = if holder.is_empty() {
                "another process (its pid is not written yet)".to_string()
            } else {
                format!("another process (pid {holder})")
            };
            bail!(
                "{} is being written by {who}: one writer per run folder; wait for it to end or \
                 stop it, then run {what} again",
                dir.display()
            );
        }
        Err(TryLockError::Error(e)) => {
            bail!("{}: cannot lock the run folder: {e}", path.display())
        }
    }
    file.set_len(0)
        .and_then(|()| file.seek(SeekFrom::Start(0)).map(|_| ()))
        .and_then(|()| writeln!(file, "{}", std::process::id()))
        .and_then(|()| file.flush())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(RunLock { _file: file, path })
}

/// The pid holding `dir`'s lock, if a live process holds it (the lock is
/// taken and released again to find out). `None` when nobody does or the
/// folder has no lock file.
pub fn holder(dir: &Path) -> Result<Option<String>> {
    let path = dir.join(LOCK_FILE);
    let mut file = match OpenOptions::new().read(true).write(true).open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("opening {}", path.display())),
    };
    match file.try_lock() {
        Ok(()) => {
            let _ = file.unlock();
            Ok(None)
        }
        Err(TryLockError::WouldBlock) => {
            let s = read_pid(&mut file);
            Ok(Some(if s.trim().is_empty() {
                "unknown".into()
            } else {
                s.trim().to_string()
            }))
        }
        Err(TryLockError::Error(e)) => bail!("{}: cannot test the lock: {e}", path.display()),
    }
}

/// The holder's pid as written in the lock file. A holder writes it right
/// after taking the lock, so an empty file is read again for up to about
/// 0.2 s (two processes started in the same instant meet in that gap).
fn read_pid(file: &mut File) -> String {
    for _ in 0..20 {
        let mut s = String::new();
        if file.seek(SeekFrom::Start(0)).is_ok() && file.read_to_string(&mut s).is_ok() {
            let t = s.trim();
            if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
                return t.to_string();
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    String::new()
}
