//! One writer per run folder: an advisory lock on the folder itself, held
//! for the life of the process that writes it (`dac train`, `dac collect`,
//! a `dac sweep` cell's child).
//!
//! The lock is the kernel's `flock` on an open handle of the directory
//! (std's `File::lock`), so it goes away with its process however that
//! ends (exit, panic, SIGKILL): a lock left by a dead process is simply
//! taken by the next one. Locking the directory rather than a file in it
//! means no file can be deleted to let a second writer in (`rm DIR/.lock`
//! changes nothing). `DIR/.lock` holds the holder's pid, for the message
//! the next writer gets. A second writer fails at once with a one-line
//! error naming that pid; it never waits.
//!
//! Under the lock, [`acquire`] also refuses a folder that holds another
//! tool's run ([`RUN_MARKS`]): a train run and a collect run never share
//! a folder.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The lock file's name inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// A held run-folder lock; released when dropped (or when the process
/// ends).
#[derive(Debug)]
pub struct RunLock {
    _dir: File,
    path: PathBuf,
}

impl RunLock {
    /// The file naming the holder's pid.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The files that mark a folder as holding a tool's run: `dac train`'s
/// settings and checkpoints, `dac collect`'s checkpoint and report, `dac
/// bandit`'s results.
pub const RUN_MARKS: [(&str, &[&str]); 3] = [
    ("dac train", &["config.toml", "checkpoints"]),
    ("dac collect", &["checkpoint.safetensors", "collect.json"]),
    ("dac bandit", &["bandit.json"]),
];

/// Fails if `dir` holds the run of a tool other than `what` (a name of
/// [`RUN_MARKS`]), naming the file that shows it.
pub fn refuse_other_run(dir: &Path, what: &str) -> Result<()> {
    for (tool, marks) in RUN_MARKS {
        if tool == what {
            continue;
        }
        if let Some(m) = marks.iter().find(|m| dir.join(m).exists()) {
            bail!(
                "{} holds a {tool} run ({m} is there): {what} keeps its run in a folder of its \
                 own; choose another --out",
                dir.display()
            );
        }
    }
    Ok(())
}

/// Takes the lock of run folder `dir` (created if missing) for `what`
/// (`dac train`, `dac collect`). Fails if another writer holds it, naming
/// its pid, or if the folder holds another tool's run
/// ([`refuse_other_run`]).
pub fn acquire(dir: &Path, what: &str) -> Result<RunLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let handle = File::open(dir).with_context(|| format!("opening {}", dir.display()))?;
    let path = dir.join(LOCK_FILE);
    match handle.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            bail!(
                "{} is being written by {}: one writer per run folder; wait for it to end or \
                 stop it, then run {what} again",
                dir.display(),
                describe(&read_pid(&path))
            );
        }
        Err(TryLockError::Error(e)) => {
            bail!("{}: cannot lock the run folder: {e}", dir.display())
        }
    }
    refuse_other_run(dir, what)?;
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(file, "{}", std::process::id())
        .and_then(|()| file.flush())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(RunLock { _dir: handle, path })
}

/// The holder named by `pid` (as [`read_pid`] gives it), for a message.
fn describe(pid: &str) -> String {
    if pid.is_empty() {
        "another process (its pid is not written)".to_string()
    } else if pid == std::process::id().to_string() {
        "another run in this same process".to_string()
    } else {
        format!("another process (pid {pid})")
    }
}

/// The pid holding `dir`'s lock, if a live process holds it (the lock is
/// taken and released again to find out). `None` when nobody does or the
/// folder does not exist.
pub fn holder(dir: &Path) -> Result<Option<String>> {
    let handle = match File::open(dir) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("opening {}", dir.display())),
    };
    match handle.try_lock() {
        Ok(()) => {
            let _ = handle.unlock();
            Ok(None)
        }
        Err(TryLockError::WouldBlock) => {
            let s = read_pid(&dir.join(LOCK_FILE));
            Ok(Some(if s.is_empty() { "unknown".into() } else { s }))
        }
        Err(TryLockError::Error(e)) => bail!("{}: cannot test the lock: {e}", dir.display()),
    }
}

/// The holder's pid as written in the lock file. A holder writes it right
/// after taking the lock, so a missing or empty file is read again for up
/// to about 0.2 s (two processes started in the same instant meet in that
/// gap); empty if it never shows.
fn read_pid(path: &Path) -> String {
    for _ in 0..20 {
        if let Ok(s) = std::fs::read_to_string(path) {
            let t = s.trim();
            if !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()) {
                return t.to_string();
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    String::new()
}
