//! `dac sweep PLAN --local N`: the cells on this machine, N at a time.
//!
//! Each worker takes the next unfinished cell and runs this same binary as
//! `dac train ... --threads T` (T = the plan's `threads`, 1 by default, so N
//! workers on N cores), with stdout and stderr appended to the cell's
//! `train.log`. Finished cells are skipped, cells with a checkpoint are
//! resumed, the others start from the beginning (a run that stopped before
//! its first checkpoint is cleared first). Failures do not stop the other
//! cells; they are listed at the end and make the command fail.

use std::io::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};

use super::{Cell, Plan, Status, shell_line, this_exe};
use crate::train::Summary;

/// The files of a run that started but wrote no checkpoint yet; removed
/// before it starts again.
pub const RESTART_FILES: [&str; 4] = ["config.toml", "metrics.csv", "eval.csv", "curve.png"];

/// Runs the plan's unfinished cells with `workers` concurrent workers.
pub fn run(plan: &Plan, workers: usize) -> Result<()> {
    let exe = this_exe()?;
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("creating {}", plan.out.display()))?;
    // Check every started run against the plan before anything runs.
    for c in &plan.cells {
        c.prepare(plan)?;
    }
    let mut todo: Vec<(&Cell, Status)> = Vec::new();
    let (mut finished, mut resume) = (0, 0);
    for c in &plan.cells {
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
    let total = todo.len();
    std::thread::scope(|scope| {
        for _ in 0..workers.min(total) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(cell, status)) = todo.get(i) else {
                        break;
                    };
                    let what = match status {
                        Status::Resume(s) => format!("resuming from step {s}"),
                        _ => "starting".to_string(),
                    };
                    println!("[{}/{total}] {}: {what}", i + 1, cell.name);
                    match run_cell(&exe, plan, cell, status) {
                        Ok(msg) => println!("[{}/{total}] {}: {msg}", i + 1, cell.name),
                        Err(e) => {
                            println!("[{}/{total}] {}: FAILED", i + 1, cell.name);
                            failures
                                .lock()
                                .expect("no worker panics")
                                .push(format!("{}: {e:#}", cell.name));
                        }
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().expect("no worker panics");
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

/// Runs one cell to its end; the message says how it ended.
fn run_cell(exe: &Path, plan: &Plan, cell: &Cell, status: Status) -> Result<String> {
    let args = match status {
        Status::Resume(_) => cell.resume_args(plan),
        _ => {
            for f in RESTART_FILES {
                let p = cell.dir.join(f);
                if p.exists() {
                    std::fs::remove_file(&p)
                        .with_context(|| format!("removing {}", p.display()))?;
                }
            }
            cell.train_args(plan)
        }
    };
    let log_path = cell.log_file();
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    writeln!(log, "== dac sweep --local: {}", shell_line(exe, &args))?;
    let st = Command::new(exe)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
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
