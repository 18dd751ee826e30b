//! `dac sweep PLAN --local N`: the cells on this machine, N at a time.
//!
//! Each worker takes the next unfinished cell and runs this same binary as
//! `dac train ... --threads T` (T = the plan's `threads`, 1 by default, so N
//! workers on N cores), with stdout and stderr appended to the cell's
//! `train.log`. Finished cells are skipped, cells with a checkpoint are
//! resumed, the others start from the beginning (`dac train` clears a run
//! that stopped before its first checkpoint). Failures do not stop the
//! other cells; they are listed at the end and make the command fail.
//!
//! The children die with the sweep: each is started with the kernel's
//! parent-death signal (`PR_SET_PDEATHSIG`, SIGTERM) from the worker
//! thread that waits for it, so a SIGTERM or SIGKILL to the sweep ends its
//! `dac train` children too. A cell whose folder is locked by a live
//! process ([`crate::runlock`], e.g. an orphan of a sweep started before
//! this rule) is not touched and is listed as failed, naming the pid.
//!
//! Two sweeps of one plan share the work: a worker claims a cell before
//! touching it (a `flock` on `OUT/.sweep-claims/<cell>`, held while its
//! child runs), so the second sweep never writes to a cell the first is
//! running, not even its log. A cell claimed elsewhere is left for last;
//! then the worker waits for the claim, and counts the cell as finished
//! if the other sweep finished it (else runs it itself).

use std::io::Write as _;
use std::os::unix::process::CommandExt as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};

use super::{Cell, Plan, Status, shell_line, this_exe};
use crate::train::Summary;

/// Runs the plan's unfinished cells with `workers` concurrent workers.
pub fn run(plan: &Plan, workers: usize) -> Result<()> {
    let exe = this_exe()?;
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("creating {}", plan.out.display()))?;
    // Check every started run against the plan before anything runs: a
    // started run with other settings stops the sweep; a cell whose folder
    // cannot be read (a damaged config.toml) fails alone.
    let mut unreadable: Vec<String> = Vec::new();
    for c in &plan.cells {
        if let Err(e) = c.prepare(plan) {
            if c.dir.join("config.toml").exists()
                && let Err(r) = crate::train::settings::read_config(&c.dir)
            {
                unreadable.push(format!("{}: {r:#}", c.name));
                continue;
            }
            return Err(e);
        }
    }
    let mut todo: Vec<(&Cell, Status)> = Vec::new();
    let (mut finished, mut resume) = (0, 0);
    for c in &plan.cells {
        if unreadable
            .iter()
            .any(|u| u.starts_with(&format!("{}: ", c.name)))
        {
            continue;
        }
        match c.status()? {
            Status::Finished => finished += 1,
            s => {
                resume += matches!(s, Status::Resume(_)) as usize;
                todo.push((c, s));
            }
        }
    }
    println!(
        "{} cells in {}: {finished} finished (skipped), {resume} to resume, {} to start; {} workers",
        plan.cells.len(),
        plan.out.display(),
        todo.len() - resume,
        workers.min(todo.len().max(1))
    );
    let next = AtomicUsize::new(0);
    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    // Cells another sweep had claimed, run (or found finished) last.
    let elsewhere: Mutex<Vec<(usize, &Cell)>> = Mutex::new(Vec::new());
    let total = todo.len();
    let claims = plan.out.join(CLAIMS);
    std::fs::create_dir_all(&claims).with_context(|| format!("creating {}", claims.display()))?;
    std::thread::scope(|scope| {
        for _ in 0..workers.min(total) {
            scope.spawn(|| {
                let report = |i: usize, cell: &Cell, outcome: Result<String>| match outcome {
                    Ok(msg) => println!("[{}/{total}] {}: {msg}", i + 1, cell.name),
                    Err(e) => {
                        println!("[{}/{total}] {}: FAILED", i + 1, cell.name);
                        failures
                            .lock()
                            .expect("no worker panics")
                            .push(format!("{}: {e:#}", cell.name));
                    }
                };
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(cell, _)) = todo.get(i) else {
                        break;
                    };
                    match Claim::try_take(&claims, cell) {
                        Ok(Some(claim)) => {
                            report(i, cell, claimed(&exe, plan, cell, i, total, &claim))
                        }
                        Ok(None) => {
                            println!(
                                "[{}/{total}] {}: run by another sweep; left for last",
                                i + 1,
                                cell.name
                            );
                            elsewhere.lock().expect("no worker panics").push((i, cell));
                        }
                        Err(e) => report(i, cell, Err(e)),
                    }
                }
                loop {
                    let Some((i, cell)) = elsewhere.lock().expect("no worker panics").pop() else {
                        break;
                    };
                    let outcome = Claim::wait(&claims, cell)
                        .and_then(|claim| claimed(&exe, plan, cell, i, total, &claim));
                    report(i, cell, outcome);
                }
            });
        }
    });
    let mut failures = failures.into_inner().expect("no worker panics");
    let total = total + unreadable.len();
    failures.extend(unreadable);
    if !failures.is_empty() {
        for f in &failures {
            eprintln!("failed: {f}");
        }
        bail!(
            "{} of {} cells failed (listed above; each log is the cell's train.log)",
            failures.len(),
            total
        );
    }
    println!(
        "all {} cells finished; `dac report {}` makes the table",
        plan.cells.len(),
        plan.out.display()
    );
    Ok(())
}

/// The folder of the claims, under the plan's output root.
const CLAIMS: &str = ".sweep-claims";

/// A sweep worker's claim on a cell: a `flock` on `OUT/.sweep-claims/<cell>`
/// (the kernel's, so it goes with its process), holding the claimer's pid.
struct Claim {
    _file: std::fs::File,
}

impl Claim {
    fn open(claims: &Path, cell: &Cell) -> Result<std::fs::File> {
        let p = claims.join(&cell.name);
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .with_context(|| format!("opening {}", p.display()))
    }

    /// The claim, or `None` when another sweep holds it.
    fn try_take(claims: &Path, cell: &Cell) -> Result<Option<Claim>> {
        let file = Claim::open(claims, cell)?;
        match file.try_lock() {
            Ok(()) => Ok(Some(Claim { _file: file })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("claiming {}", cell.name))
            }
        }
    }

    /// The claim, waiting for another sweep to let it go.
    fn wait(claims: &Path, cell: &Cell) -> Result<Claim> {
        let file = Claim::open(claims, cell)?;
        file.lock()
            .with_context(|| format!("waiting for the claim on {}", cell.name))?;
        Ok(Claim { _file: file })
    }
}

/// Runs a claimed cell from where it stands now (another sweep may have
/// advanced or finished it since the plan was read).
fn claimed(
    exe: &Path,
    plan: &Plan,
    cell: &Cell,
    i: usize,
    total: usize,
    _claim: &Claim,
) -> Result<String> {
    let status = cell.status()?;
    if status == Status::Finished {
        return Ok("finished (by another sweep)".to_string());
    }
    let what = match status {
        Status::Resume(s) => format!("resuming from step {s}"),
        _ => "starting".to_string(),
    };
    println!("[{}/{total}] {}: {what}", i + 1, cell.name);
    run_cell(exe, plan, cell, status)
}

/// Runs one cell to its end; the message says how it ended.
fn run_cell(exe: &Path, plan: &Plan, cell: &Cell, status: Status) -> Result<String> {
    if let Some(pid) = crate::runlock::holder(&cell.dir)? {
        bail!(
            "{} is being written by another process (pid {pid}); not touched",
            cell.dir.display()
        );
    }
    let args = match status {
        Status::Resume(_) => cell.resume_args(plan),
        _ => cell.train_args(plan),
    };
    let log_path = cell.log_file();
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    writeln!(log, "== dac sweep --local: {}", shell_line(exe, &args))?;
    let parent = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(exe);
    cmd.args(&args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    // SAFETY: between fork and exec only async-signal-safe calls (prctl,
    // getppid, _exit).
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The sweep may have died before the signal was armed.
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let st = cmd
        .status()
        .with_context(|| format!("starting {}", exe.display()))?;
    if !st.success() {
        let text = std::fs::read_to_string(&log_path).unwrap_or_default();
        let last = text
            .lines()
            .rev()
            .find(|l| l.starts_with("error:"))
            .unwrap_or("(no error line)");
        bail!("dac train {st}: {last} (log {})", log_path.display());
    }
    let p = cell.dir.join("summary.json");
    let s: Summary = serde_json::from_str(
        &std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?,
    )
    .with_context(|| format!("{}: not a run summary", p.display()))?;
    Ok(format!(
        "finished: final score {:.1}, best {:.1} ({} steps)",
        s.final_score, s.best_score, s.steps
    ))
}
