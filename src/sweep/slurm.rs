//! `dac sweep PLAN --slurm [--dry-run]`: the whole grid as one Slurm array
//! job.
//!
//! The script `out/<plan>.sbatch` has one array index per cell (index = the
//! cell's position in the grid), `--cpus-per-task` from the plan and
//! `--requeue`. Index `i` looks at its run folder first: with `summary.json`
//! it exits at once, with a checkpoint it runs `dac train --resume`, else it
//! clears any partial start and runs the cell's `dac train`. So a requeued
//! or resubmitted array only does what is left. Output of `dac train` goes to
//! the cell's `train.log`; Slurm's own per-task file to `out/slurm/`.
//!
//! Without `--dry-run` the script is submitted with `sbatch --parsable`
//! (with `--array` narrowed to the unfinished cells) and the job id is
//! printed. Every path in the script is absolute and the binary is this one
//! (or `[slurm] dac`), so the compute nodes must see the same file system.

use std::ffi::OsString;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use super::{Plan, Status, shell_quote, this_exe};
use crate::atomic::write_atomic;

/// Where the script of `plan` is written.
pub fn script_path(plan: &Plan) -> PathBuf {
    plan.out.join(format!("{}.sbatch", plan.name))
}

fn utf8(p: &Path) -> Result<String> {
    p.to_str()
        .map(str::to_string)
        .with_context(|| format!("{}: Slurm scripts need UTF-8 paths", p.to_string_lossy()))
}

fn quoted_args(args: &[OsString]) -> Result<String> {
    let v: Result<Vec<String>> = args
        .iter()
        .map(|a| utf8(Path::new(a)).map(|s| shell_quote(&s)))
        .collect();
    Ok(v?.join(" "))
}

/// The array-job script of `plan`, running the binary `exe`.
pub fn script(plan: &Plan, exe: &Path) -> Result<String> {
    let n = plan.cells.len();
    if n == 0 {
        bail!("the plan has no cells to submit");
    }
    let logs = plan.out.join("slurm");
    let job = plan
        .slurm
        .job_name
        .clone()
        .unwrap_or_else(|| format!("dac-{}", plan.name));
    let mut s = String::new();
    writeln!(s, "#!/bin/bash")?;
    writeln!(
        s,
        "# Written by `dac sweep --slurm`: plan {}, {n} cells, one array index each.",
        plan.name
    )?;
    writeln!(
        s,
        "# Requeue-safe: a finished cell (summary.json) exits at once, one with a"
    )?;
    writeln!(
        s,
        "# checkpoint resumes, any other starts from the beginning."
    )?;
    writeln!(s, "#SBATCH --job-name={}", shell_quote(&job))?;
    writeln!(s, "#SBATCH --array=0-{}", n - 1)?;
    writeln!(s, "#SBATCH --ntasks=1")?;
    writeln!(s, "#SBATCH --cpus-per-task={}", plan.cpus_per_task)?;
    writeln!(s, "#SBATCH --output={}/%A_%a.out", utf8(&logs)?)?;
    writeln!(s, "#SBATCH --open-mode=append")?;
    writeln!(s, "#SBATCH --requeue")?;
    let o = &plan.slurm;
    for (flag, v) in [
        ("partition", &o.partition),
        ("time", &o.time),
        ("mem", &o.mem),
    ] {
        if let Some(v) = v {
            writeln!(s, "#SBATCH --{flag}={v}")?;
        }
    }
    for x in &o.extra {
        writeln!(s, "#SBATCH {x}")?;
    }
    writeln!(s, "set -euo pipefail")?;
    writeln!(s, "dac={}", shell_quote(&utf8(exe)?))?;
    writeln!(
        s,
        "cell=${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch (SLURM_ARRAY_TASK_ID is not set)}}"
    )?;
    writeln!(s, "case \"$cell\" in")?;
    for c in &plan.cells {
        writeln!(
            s,
            "  {}) run={}\n     args=({}) ;;",
            c.index,
            shell_quote(&utf8(&c.dir)?),
            quoted_args(&c.train_args(plan))?
        )?;
    }
    writeln!(
        s,
        "  *) echo \"no cell $cell in this sweep (0..{})\" >&2; exit 2 ;;",
        n - 1
    )?;
    writeln!(s, "esac")?;
    let resume = quoted_args(&[
        "--resume".into(),
        "--threads".into(),
        plan.threads.to_string().into(),
    ])?;
    write!(
        s,
        r#"mkdir -p "$run"
log="$run/train.log"
job="${{SLURM_ARRAY_JOB_ID:-?}}_${{SLURM_ARRAY_TASK_ID}} (restart ${{SLURM_RESTART_COUNT:-0}})"
if [ -f "$run/summary.json" ]; then
  echo "$run: finished, nothing to do" | tee -a "$log"
  exit 0
fi
if ls "$run"/checkpoints/step-*.json >/dev/null 2>&1; then
  echo "== dac sweep --slurm, job $job: resuming $run" | tee -a "$log"
  exec "$dac" train --out "$run" {resume} >>"$log" 2>&1
fi
echo "== dac sweep --slurm, job $job: starting $run" | tee -a "$log"
exec "$dac" "${{args[@]}}" >>"$log" 2>&1
"#
    )?;
    Ok(s)
}

/// `0-3,5,7-9`: the indices as Slurm's `--array` ranges.
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Writes the script (and each cell's `cell.toml`); unless `dry_run`,
/// submits the unfinished cells and prints the job id.
pub fn run(plan: &Plan, dry_run: bool) -> Result<()> {
    let exe = match &plan.slurm.dac {
        Some(p) => p.clone(),
        None => this_exe()?,
    };
    std::fs::create_dir_all(plan.out.join("slurm"))
        .with_context(|| format!("creating {}", plan.out.join("slurm").display()))?;
    for c in &plan.cells {
        c.prepare(plan)?;
    }
    let path = script_path(plan);
    write_atomic(&path, script(plan, &exe)?.as_bytes())?;
    let mut todo = Vec::new();
    for c in &plan.cells {
        if c.status()? != Status::Finished {
            todo.push(c.index);
        }
    }
    println!(
        "wrote {} ({} cells, {} unfinished)",
        path.display(),
        plan.cells.len(),
        todo.len()
    );
    if dry_run {
        println!("submit it with: sbatch {}", path.display());
        return Ok(());
    }
    if todo.is_empty() {
        println!("every cell has finished: nothing to submit");
        return Ok(());
    }
    let array = array_spec(&todo);
    let out = match Command::new("sbatch")
        .arg("--parsable")
        .arg(format!("--array={array}"))
        .arg(&path)
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
            "sbatch not found on PATH: --slurm needs a Slurm login node (--slurm --dry-run only writes {})",
            path.display()
        ),
        Err(e) => return Err(e).context("running sbatch"),
    };
    if !out.status.success() {
        bail!(
            "sbatch {} failed ({}): {}",
            path.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text.trim().split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch printed no job id: {:?}", text.trim());
    }
    println!(
        "submitted Slurm job {id}: {} cell{} (array {array}); `squeue -j {id}` follows it, \
         `dac report {}` makes the table when it is done",
        todo.len(),
        if todo.len() == 1 { "" } else { "s" },
        plan.out.display()
    );
    Ok(())
}
