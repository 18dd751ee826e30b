//! `dac sweep --slurm` against a real one-node Slurm cluster on localhost
//! (started by scripts/slurm-up.sh, which scripts/test.sh runs first): a
//! sweep of tiny runs is submitted as one array job, runs to the end,
//! `dac report` aggregates it, and a resubmission only runs what is left.
//!
//! Under CI=true the test fails when the cluster is not up; elsewhere it
//! skips with the reason.

use crate::support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use dac::report::Stats;
use dac::sweep::{Plan, Status};
use support::*;

/// `Ok` when the node answers and can run jobs, else why not.
fn cluster_up() -> Result<(), String> {
    let o = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .map_err(|e| {
            format!("sinfo cannot run ({e}); install slurm-wlm (scripts/setup.sh --tests)")
        })?;
    if !o.status.success() {
        return Err(format!(
            "sinfo failed: {} (start the cluster with scripts/slurm-up.sh)",
            text(&o.stderr).trim()
        ));
    }
    let states = text(&o.stdout);
    let usable = ["idle", "mixed", "allocated", "completing"];
    if states.lines().any(|s| usable.contains(&s.trim())) {
        Ok(())
    } else {
        Err(format!("no usable node, sinfo says {:?}", states.trim()))
    }
}

/// The job id of `dac sweep --slurm`'s output.
fn job_id(out: &str) -> String {
    let rest = out
        .split("submitted Slurm job ")
        .nth(1)
        .unwrap_or_else(|| panic!("no job id in {out}"));
    rest.split(':').next().unwrap().to_string()
}

/// Waits until the job has left the queue.
fn wait_for(id: &str, limit: Duration) {
    let start = Instant::now();
    loop {
        let o = Command::new("squeue")
            .args(["-h", "-j", id, "-o", "%i %T"])
            .output()
            .unwrap();
        // squeue fails with "Invalid job id" once the job is purged.
        if !o.status.success() || text(&o.stdout).trim().is_empty() {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "job {id} still queued after {limit:?}: {}",
            text(&o.stdout)
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn slurm_array_job_runs_the_sweep_and_report_aggregates_it() {
    if let Err(why) = cluster_up() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("CI=true but the Slurm cluster is not up: {why}");
        }
        eprintln!("skipping the Slurm test: {why}");
        return;
    }
    let d = dir("sweep_slurm", "e2e");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let plan_path = d.join("tiny.toml");
    std::fs::write(
        &plan_path,
        format!(
            "out = \"{}\"\ndatasets = [\"{}\"]\nseeds = 2\nsteps = 200\neval_every = 100\n\
             eval_episodes = 2\nlog_every = 50\ncpus_per_task = 1\n[slurm]\ntime = \"0:10:00\"\n\
             [dac]\n{SMALL_DAC}rho = [0, 1.5]\n",
            d.join("runs").display(),
            data.display()
        ),
    )
    .unwrap();
    let p = plan_path.to_str().unwrap();
    let plan = Plan::from_file(&plan_path).unwrap();
    assert_eq!(plan.cells.len(), 4);

    let out = ok(&dac(&["sweep", p, "--slurm"], &[]));
    assert!(out.contains("4 cells (array 0-3)"), "{out}");
    let id = job_id(&out);
    wait_for(&id, Duration::from_secs(600));
    for c in &plan.cells {
        assert_eq!(
            c.status().unwrap(),
            Status::Finished,
            "{}: {}",
            c.name,
            std::fs::read_to_string(c.log_file()).unwrap_or_default()
        );
        let slurm_log = plan.out.join("slurm").join(format!("{id}_{}.out", c.index));
        assert!(read(&slurm_log).contains(&format!("starting {}", c.dir.display())));
        assert!(read(&c.log_file()).contains("trained 200 steps"));
    }

    // The report: one row, a column per rho, 2 seeds each, means and sample
    // deviations of the runs' own summaries.
    ok(&dac(&["report", plan.out.to_str().unwrap()], &[]));
    let csv = read(&plan.out.join("report.csv"));
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(
        csv.lines().next().unwrap(),
        "dataset,rho,seeds,final_mean,final_std,best_mean,best_std,unfinished,paper"
    );
    assert_eq!(rows.len(), 2, "{csv}");
    for (row, rho) in rows.iter().zip(["0", "1.5"]) {
        assert_eq!(&row[..3], &["hopper-medium-replay-v2", rho, "2"]);
        let runs: Vec<_> = plan
            .cells
            .iter()
            .filter(|c| c.name.contains(&format!("rho={rho}__")))
            .map(|c| summary(&c.dir))
            .collect();
        let fin = Stats::of(&runs.iter().map(|s| s.final_score).collect::<Vec<_>>());
        let best = Stats::of(&runs.iter().map(|s| s.best_score).collect::<Vec<_>>());
        let got: Vec<f64> = row[3..7].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(got, [fin.mean, fin.std, best.mean, best.std]);
    }
    let md = read(&plan.out.join("report.md"));
    assert!(
        md.contains("| final (rho=0) | best (rho=0) | seeds (rho=0) |"),
        "{md}"
    );

    // Resubmitting: only the cell without a summary goes into the array, and
    // it resumes from its checkpoint.
    let c3 = &plan.cells[3];
    std::fs::remove_file(c3.dir.join("summary.json")).unwrap();
    let out = ok(&dac(&["sweep", p, "--slurm"], &[]));
    assert!(out.contains("1 cell (array 3)"), "{out}");
    wait_for(&job_id(&out), Duration::from_secs(300));
    assert_eq!(c3.status().unwrap(), Status::Finished);
    assert!(read(&c3.log_file()).contains("resuming"));
    let out = ok(&dac(&["sweep", p, "--slurm"], &[]));
    assert!(out.contains("nothing to submit"), "{out}");
}
