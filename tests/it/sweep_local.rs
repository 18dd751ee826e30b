//! `dac sweep`: plan parsing and grid expansion (order, folder names, the
//! shipped locomotion plan), bad plans, the local executor end to end on
//! tiny runs (skip finished, resume from a checkpoint, restart a run with
//! none, failures reported) and the Slurm script's own skip/resume logic
//! run by bash without a cluster.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use dac::sweep::{Plan, Status, slurm};
use dac::train::settings::{RunConfig, read_config};
use support::*;

fn write_plan_text(d: &Path, body: &str) -> PathBuf {
    let p = d.join("plan.toml");
    std::fs::write(&p, body).unwrap();
    p
}

fn names(plan: &Plan) -> Vec<String> {
    plan.cells.iter().map(|c| c.name.clone()).collect()
}

#[test]
fn grid_expands_datasets_presets_settings_and_seeds_in_order() {
    let d = dir("sweep_local", "grid");
    for f in [
        "hopper-medium-v2.hdf5",
        "hopper-medium-replay-v2.hdf5",
        "notes.txt",
    ] {
        std::fs::write(d.join(f), b"x").unwrap();
    }
    let text = format!(
        r#"
out = "{out}"
data_dir = "{d}"
datasets = ["hopper-*-v2.hdf5"]
seeds = [4, 2]
steps = 300
[dac]
rho = [0, 1.5]
q_target = ["lcb", "min"]
hidden = 32
"#,
        out = d.join("runs").display(),
        d = d.display()
    );
    let plan = Plan::parse(&text, "grid").unwrap();
    assert!(plan.missing.is_empty(), "{:?}", plan.missing);
    // 2 datasets (sorted) x q_target x rho (keys alphabetical) x 2 seeds.
    assert_eq!(plan.cells.len(), 16);
    let n = names(&plan);
    assert_eq!(
        &n[..6],
        &[
            "hopper-medium-replay-v2__q_target=lcb__rho=0__seed=4",
            "hopper-medium-replay-v2__q_target=lcb__rho=0__seed=2",
            "hopper-medium-replay-v2__q_target=lcb__rho=1.5__seed=4",
            "hopper-medium-replay-v2__q_target=lcb__rho=1.5__seed=2",
            "hopper-medium-replay-v2__q_target=min__rho=0__seed=4",
            "hopper-medium-replay-v2__q_target=min__rho=0__seed=2",
        ]
    );
    assert_eq!(n[8], "hopper-medium-v2__q_target=lcb__rho=0__seed=4");
    assert_eq!(n[15], "hopper-medium-v2__q_target=min__rho=1.5__seed=2");
    for (i, c) in plan.cells.iter().enumerate() {
        assert_eq!(c.index, i);
        assert_eq!(c.dir, d.join("runs").join(&c.name));
        assert_eq!(c.settings["hidden"], toml::Value::Integer(32));
    }
    // The expanded settings reach the learner's config: rho 1.5 on top of the
    // hopper-medium preset, q_target min; hidden fixed; total_steps = steps.
    let c = &plan.cells[14];
    assert_eq!(c.name, "hopper-medium-v2__q_target=min__rho=1.5__seed=4");
    let cfg = c.expected_config(&plan).unwrap();
    assert_eq!(
        (cfg.rho, cfg.q_target, cfg.hidden, cfg.total_steps),
        (1.5, dac::dac::config::QTarget::Min, 32, 300)
    );
    assert_eq!(c.env, dac::task::Task::Hopper);
    let args: Vec<String> = c
        .train_args(&plan)
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let want_tail = [
        "--steps",
        "300",
        "--eval-every",
        "10000",
        "--eval-episodes",
        "10",
        "--log-every",
        "1000",
        "--seed",
        "4",
        "--threads",
        "1",
        "--out",
    ];
    let k = args.iter().position(|a| a == "--steps").unwrap();
    assert_eq!(&args[k..k + want_tail.len()], &want_tail);
    assert_eq!(
        args[1..5],
        ["--dataset", &c.dataset.to_string_lossy(), "--env", "hopper"]
    );
    // A single value is not a grid axis and stays out of the names; the
    // preset list is an axis of its own.
    let text2 = text.replace("rho = [0, 1.5]", "rho = [1.5]").replace(
        "seeds = [4, 2]",
        "seeds = 1\npreset = [\"hopper-medium\", \"hopper-medium-expert\"]",
    );
    let plan2 = Plan::parse(&text2, "grid").unwrap();
    assert_eq!(
        &names(&plan2)[..3],
        &[
            "hopper-medium-replay-v2__preset=hopper-medium__q_target=lcb__seed=0",
            "hopper-medium-replay-v2__preset=hopper-medium__q_target=min__seed=0",
            "hopper-medium-replay-v2__preset=hopper-medium-expert__q_target=lcb__seed=0",
        ]
    );
    let me = &plan2.cells[2];
    assert_eq!(me.expected_config(&plan2).unwrap().bc_threshold, 0.05);
    // Same plan, same names.
    assert_eq!(names(&Plan::parse(&text, "grid").unwrap()), n);
}

#[test]
fn the_shipped_locomotion_plan_is_the_papers_protocol() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("plans/locomotion.toml");
    let plan = Plan::from_file(&path).unwrap();
    assert_eq!(plan.cells.len(), 72);
    assert_eq!(
        (
            plan.protocol.steps,
            plan.protocol.eval_every,
            plan.protocol.eval_episodes
        ),
        (2_000_000, 10_000, 10)
    );
    assert_eq!((plan.threads, plan.cpus_per_task), (1, 1));
    let mut datasets: Vec<String> = plan
        .cells
        .iter()
        .map(|c| dac::sweep::dataset_stem(&c.dataset))
        .collect();
    datasets.dedup();
    let mut want = Vec::new();
    for t in ["halfcheetah", "hopper", "walker2d"] {
        for q in ["medium", "medium-replay", "medium-expert"] {
            want.push(format!("{t}-{q}-v2"));
        }
    }
    assert_eq!(datasets, want);
    for (k, c) in plan.cells.iter().enumerate() {
        assert_eq!(c.seed, (k % 8) as u64);
        assert_eq!(c.name, format!("{}__seed={}", want[k / 8], k % 8));
        assert!(c.settings.is_empty());
        assert!(c.preset.is_none());
        // The preset comes from the D4RL name: docs/ALGORITHM.md section 7's rho and b.
        let cfg = c.expected_config(&plan).unwrap();
        let (rho, b) = match want[k / 8].as_str() {
            "hopper-medium-expert-v2" => (1.5, 0.05),
            "halfcheetah-medium-expert-v2" => (0.0, 0.1),
            s if s.starts_with("hopper") => (1.5, 1.0),
            s if s.starts_with("halfcheetah") => (0.0, 1.0),
            _ => (1.0, 1.0),
        };
        assert_eq!((cfg.rho, cfg.bc_threshold), (rho, b), "{}", c.name);
    }
    // Dry run without the files: the 72 commands, each file reported missing.
    let d = dir("sweep_local", "shipped");
    let o = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["sweep", path.to_str().unwrap(), "--dry-run"])
        .current_dir(&d)
        .output()
        .unwrap();
    let out = ok(&o);
    assert_eq!(
        out.lines()
            .filter(|l| l.contains(" train --dataset "))
            .count(),
        72
    );
    assert!(out.contains("--steps 2000000 --eval-every 10000 --eval-episodes 10"));
    assert_eq!(text(&o.stderr).matches("warning: dataset").count(), 9);
    // A dry run writes nothing; a real one refuses without the files.
    assert!(!d.join("runs").exists());
    let o = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["sweep", path.to_str().unwrap(), "--local", "2"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(fails(&o).contains("9 dataset entries of the plan name no file"));
}

#[test]
fn bad_plans_fail_with_one_line_naming_the_problem() {
    let d = dir("sweep_local", "bad");
    let data = d.join("hopper-medium-v2.hdf5");
    std::fs::write(&data, b"x").unwrap();
    let base = format!(
        "out = \"{}\"\ndatasets = [\"{}\"]\nseeds = 2\n",
        d.join("runs").display(),
        data.display()
    );
    let cases: Vec<(String, &str)> = vec![
        (format!("{base}rhoo = 1\n"), "unknown key `rhoo`"),
        (
            format!("{base}rho = 1\n"),
            "DacConfig settings go in the [dac] table",
        ),
        (
            format!("{base}[dac]\nrhoo = [1]\n"),
            "unknown [dac] setting `rhoo`",
        ),
        (
            format!("{base}[dac]\nrho = \"high\"\n"),
            "[dac] rho = \"high\"",
        ),
        (
            format!("{base}[dac]\nq_target = [\"lcb\", \"max\"]\n"),
            "[dac] q_target = \"max\"",
        ),
        (
            format!("{base}[dac]\ntau = [0.5, 2]\n"),
            "`tau` must be in [0, 1]",
        ),
        (
            format!("{base}[dac]\nobs_dim = 3\n"),
            "[dac] `obs_dim` cannot be set",
        ),
        (
            format!("{base}[dac]\nrho = []\n"),
            "[dac] `rho` is an empty list",
        ),
        (
            format!("{base}[slurm]\nqueue = \"x\"\n"),
            "unknown key `queue` in [slurm]",
        ),
        (
            base.replace("seeds = 2", "seeds = 0"),
            "`seeds` must be a positive count",
        ),
        (
            base.replace("seeds = 2", "seeds = [1, 1]"),
            "`seeds` lists a seed twice",
        ),
        (
            format!("{base}[dac]\nrho = [1, 1.5, 1.0]\n"),
            "`[dac] rho` lists 1 twice (1 and 1.0)",
        ),
        (
            format!("{base}preset = [\"hopper-medium\", \"hopper-medium\"]\n"),
            "`preset` lists hopper-medium twice",
        ),
        (
            base.replace("seeds = 2", "seeds = [1, -1]"),
            "`seeds` must be a list of non-negative",
        ),
        (base.replace("seeds = 2\n", ""), "`seeds` is required"),
        (
            format!("{base}steps = -5\n"),
            "`steps` must be a positive integer, got -5",
        ),
        (
            format!("{base}preset = \"walker2d-medium\"\n"),
            "preset `walker2d-medium` is for another task",
        ),
        (
            format!("{base}preset = \"hopper-hard\"\n"),
            "unknown preset `hopper-hard`",
        ),
        (
            format!("{base}env = \"walker2d\"\n"),
            "is a hopper dataset but `env` is walker2d",
        ),
        (
            base.replace("out = ", "# out = "),
            "`out` (the output root) is required",
        ),
        (format!("{base}[dac\n"), "not valid TOML (line 4)"),
        // 2 seeds x 100 x 60 = 12,000 cells, counted before expanding;
        // 10^12 (six axes of 100) neither hangs nor aborts.
        (
            format!(
                "{base}[dac]\nrho = [{}]\neta = [{}]\n",
                (1..=100)
                    .map(|i| format!("{i}.0"))
                    .collect::<Vec<_>>()
                    .join(", "),
                (1..=60)
                    .map(|i| format!("{i}.0"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            "the grid has 12000 cells (1 datasets x 1 presets x 2 seeds x 60 eta x 100 rho), \
             more than the 10000 one sweep runs",
        ),
        (
            format!(
                "{base}[dac]\n{}",
                ["rho", "eta", "tau", "critic_lr", "actor_lr", "gamma"]
                    .iter()
                    .map(|k| format!(
                        "{k} = [{}]\n",
                        (1..=100)
                            .map(|i| format!("{}", i as f64 / 1000.0))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                    .collect::<String>()
            ),
            "more than the 10000 one sweep runs",
        ),
    ];
    for (plan, want) in &cases {
        let p = write_plan_text(&d, plan);
        let e = fails(&dac(&["sweep", p.to_str().unwrap(), "--dry-run"], &[]));
        assert!(e.contains(want), "plan:\n{plan}\nwanted {want:?} in: {e}");
    }
    // A file without a D4RL name needs `env`.
    let other = d.join("mine.hdf5");
    std::fs::write(&other, b"x").unwrap();
    let p = write_plan_text(&d, &base.replace("hopper-medium-v2.hdf5", "mine.hdf5"));
    let e = fails(&dac(&["sweep", p.to_str().unwrap(), "--dry-run"], &[]));
    assert!(e.contains("set `env`"), "{e}");
    // Executor choices.
    let p = write_plan_text(&d, &base);
    let e = fails(&dac(&["sweep", p.to_str().unwrap()], &[]));
    assert!(e.contains("choose an executor"), "{e}");
    let e = fails(&dac(&["sweep", p.to_str().unwrap(), "--local", "0"], &[]));
    assert!(e.contains("at least one worker"), "{e}");
    let e = fails(&dac(
        &["sweep", d.join("none.toml").to_str().unwrap(), "--dry-run"],
        &[],
    ));
    assert!(e.contains("reading the plan"), "{e}");
    // A glob matching nothing: a warning in a dry run, an error otherwise.
    let p = write_plan_text(&d, &base.replace("hopper-medium-v2.hdf5", "walker*.hdf5"));
    let o = dac(&["sweep", p.to_str().unwrap(), "--dry-run"], &[]);
    assert!(
        text(&o.stderr).contains("matches no file"),
        "{}",
        text(&o.stderr)
    );
    let e = fails(&dac(&["sweep", p.to_str().unwrap(), "--local", "1"], &[]));
    assert!(
        e.contains("1 dataset entry of the plan names no file"),
        "{e}"
    );
}

#[test]
fn array_ranges() {
    assert_eq!(slurm::array_spec(&[0, 1, 2, 3]), "0-3");
    assert_eq!(slurm::array_spec(&[0, 2, 3, 4, 7, 9, 10]), "0,2-4,7,9-10");
    assert_eq!(slurm::array_spec(&[5]), "5");
}

/// The tiny plan of the end-to-end tests: `seeds` x rho [0, 1.5].
fn tiny_plan(d: &Path, data: &[&Path], seeds: &str, extra: &str) -> PathBuf {
    let list: Vec<String> = data
        .iter()
        .map(|p| format!("\"{}\"", p.display()))
        .collect();
    write_plan_text(
        d,
        &format!(
            "out = \"{}\"\ndatasets = [{}]\nseeds = {seeds}\nsteps = 200\neval_every = 100\n\
             eval_episodes = 2\nlog_every = 50\n{extra}\n[dac]\n{SMALL_DAC}rho = [0, 1.5]\n",
            d.join("runs").display(),
            list.join(", ")
        ),
    )
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// Runs `dac train` of `cell` by hand, stopping after `halt` steps.
fn halted_run(plan: &Plan, idx: usize, halt: u64) {
    let c = &plan.cells[idx];
    std::fs::create_dir_all(&c.dir).unwrap();
    std::fs::write(c.config_file(), c.config_text()).unwrap();
    let mut args: Vec<String> = c
        .train_args(plan)
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    args.extend(["--halt-at".into(), halt.to_string()]);
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = dac(&a, &[]);
    assert!(!o.status.success() && text(&o.stderr).contains("halted at step"));
}

#[test]
fn local_sweep_skips_finished_resumes_checkpointed_and_restarts_the_rest() {
    let d = dir("sweep_local", "e2e");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let plan_path = tiny_plan(&d, &[&data], "[1, 2]", "");
    let plan = Plan::from_file(&plan_path).unwrap();
    let p = plan_path.to_str().unwrap();
    let out = ok(&dac(&["sweep", p, "--local", "2"], &[]));
    assert!(out.contains("4 cells in"), "{out}");
    assert!(
        out.contains("0 finished (skipped), 0 to resume, 4 to start; 2 workers"),
        "{out}"
    );
    // The run folders, and the sweep's claims on them.
    let mut got: Vec<String> = std::fs::read_dir(d.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != ".sweep-claims")
        .collect();
    got.sort();
    assert_eq!(
        got,
        [
            "hopper-medium-replay-v2__rho=0__seed=1",
            "hopper-medium-replay-v2__rho=0__seed=2",
            "hopper-medium-replay-v2__rho=1.5__seed=1",
            "hopper-medium-replay-v2__rho=1.5__seed=2",
        ]
    );
    for c in &plan.cells {
        assert_eq!(c.status().unwrap(), Status::Finished);
        let cfg: RunConfig = read_config(&c.dir).unwrap();
        let rho = if c.name.contains("rho=0") { 0.0 } else { 1.5 };
        assert_eq!(
            (cfg.dac.rho, cfg.dac.hidden, cfg.run.protocol.seed),
            (rho, 16, c.seed)
        );
        assert_eq!(
            (cfg.run.protocol.steps, cfg.run.protocol.eval_episodes),
            (200, 2)
        );
        assert_eq!(summary(&c.dir).steps, 200);
        let log = read(&c.log_file());
        assert!(
            log.contains("== dac sweep --local: ") && log.contains("trained 200 steps"),
            "{log}"
        );
    }
    // Cell 0: as if killed after its checkpoint at step 100. Cell 3: killed
    // before any checkpoint (a config.toml and nothing else). Cells 1, 2: done.
    let (c0, c3) = (&plan.cells[0], &plan.cells[3]);
    let orig0 = d.join("orig0");
    std::fs::rename(&c0.dir, &orig0).unwrap();
    halted_run(&plan, 0, 100);
    assert_eq!(c0.status().unwrap(), Status::Resume(100));
    let s3 = summary(&c3.dir);
    for f in ["summary.json", "metrics.csv", "eval.csv"] {
        std::fs::remove_file(c3.dir.join(f)).unwrap();
    }
    std::fs::remove_dir_all(c3.dir.join("checkpoints")).unwrap();
    assert_eq!(c3.status().unwrap(), Status::New);
    let kept: Vec<(String, String)> = [1, 2]
        .iter()
        .map(|&i| {
            let c = &plan.cells[i];
            (read(&c.dir.join("summary.json")), read(&c.log_file()))
        })
        .collect();

    let dry = ok(&dac(&["sweep", p, "--dry-run"], &[]));
    assert!(
        dry.contains(&format!("# {} [resume from step 100]", c0.name)),
        "{dry}"
    );
    assert!(
        dry.contains(&format!("# {} [finished: skipped]", plan.cells[1].name)),
        "{dry}"
    );
    assert!(dry.contains(&format!("# {} [new]", c3.name)), "{dry}");
    assert!(dry.contains(&format!(
        " train --out {} --resume --threads 1",
        c0.dir.display()
    )));

    let out = ok(&dac(&["sweep", p, "--local", "2"], &[]));
    assert!(
        out.contains("2 finished (skipped), 1 to resume, 1 to start"),
        "{out}"
    );
    assert!(
        out.contains(&format!("{}: resuming from step 100", c0.name)),
        "{out}"
    );
    // The resumed run ends where the uninterrupted one did; the restarted
    // one repeats itself; the finished ones were not touched.
    assert_eq!(
        read(&c0.dir.join("eval.csv")),
        read(&orig0.join("eval.csv"))
    );
    let (a, b) = (summary(&c0.dir), summary(&orig0));
    assert_eq!(
        (a.final_score, a.best_score, a.steps),
        (b.final_score, b.best_score, b.steps)
    );
    assert!(read(&c0.log_file()).contains("resuming"));
    let s3b = summary(&c3.dir);
    assert_eq!(
        (s3b.final_score, s3b.best_score),
        (s3.final_score, s3.best_score)
    );
    for (k, &i) in [1, 2].iter().enumerate() {
        let c = &plan.cells[i];
        assert_eq!(read(&c.dir.join("summary.json")), kept[k].0);
        assert_eq!(read(&c.log_file()), kept[k].1);
    }
    let out = ok(&dac(&["sweep", p, "--local", "2"], &[]));
    assert!(
        out.contains("4 finished (skipped), 0 to resume, 0 to start"),
        "{out}"
    );

    // A changed plan under the same out is refused, naming the difference.
    std::fs::write(
        &plan_path,
        read(&plan_path).replace("steps = 200", "steps = 300"),
    )
    .unwrap();
    let e = fails(&dac(&["sweep", p, "--local", "2"], &[]));
    assert!(
        e.contains("was started with other settings than the plan: steps 200 (plan: 300)"),
        "{e}"
    );
    let dry = ok(&dac(&["sweep", p, "--dry-run"], &[]));
    assert_eq!(dry.matches("[refused: ").count(), 4, "{dry}");
}

#[test]
fn failed_cells_are_listed_and_fail_the_sweep() {
    let d = dir("sweep_local", "fail");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let bad = d.join("hopper-medium-v2.hdf5");
    std::fs::write(&bad, b"not an HDF5 file").unwrap();
    let plan_path = tiny_plan(&d, &[&data, &bad], "1", "");
    let o = dac(&["sweep", plan_path.to_str().unwrap(), "--local", "2"], &[]);
    let e = fails(&o);
    assert!(e.contains("2 of 4 cells failed"), "{e}");
    let err = text(&o.stderr);
    let failed: Vec<&str> = err.lines().filter(|l| l.starts_with("failed: ")).collect();
    assert_eq!(failed.len(), 2, "{err}");
    for l in &failed {
        assert!(l.starts_with("failed: hopper-medium-v2__rho="), "{l}");
        assert!(
            l.contains("hopper-medium-v2.hdf5") && l.contains("train.log"),
            "{l}"
        );
    }
    let plan = Plan::from_file(&plan_path).unwrap();
    for c in &plan.cells {
        let good = c.name.starts_with("hopper-medium-replay-v2");
        assert_eq!(c.status().unwrap() == Status::Finished, good, "{}", c.name);
    }
}

#[test]
fn slurm_script_skips_finished_and_resumes_checkpointed_cells_by_itself() {
    let d = dir("sweep_local", "script");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let extra = "cpus_per_task = 2\nthreads = 1\n[slurm]\npartition = \"cpu\"\ntime = \"1:00:00\"\n\
                 extra = [\"--qos=test\"]\n";
    let plan_path = tiny_plan(&d, &[&data], "1", extra);
    let p = plan_path.to_str().unwrap();
    let plan = Plan::from_file(&plan_path).unwrap();
    let out = ok(&dac(&["sweep", p, "--slurm", "--dry-run"], &[]));
    let script_path = slurm::script_path(&plan);
    assert!(
        out.contains(&format!("wrote {}", script_path.display())),
        "{out}"
    );
    let s = read(&script_path);
    for line in [
        "#SBATCH --array=0-1",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --requeue",
        "#SBATCH --partition=cpu",
        "#SBATCH --time=1:00:00",
        "#SBATCH --qos=test",
        "#SBATCH --job-name=dac-plan",
    ] {
        assert!(s.lines().any(|l| l == line), "{line} missing in\n{s}");
    }
    for c in &plan.cells {
        assert_eq!(read(&c.config_file()), c.config_text());
    }
    let task = |i: usize| {
        Command::new("bash")
            .arg(&script_path)
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .env("SLURM_ARRAY_JOB_ID", "7")
            .output()
            .unwrap()
    };
    // Index 1 from scratch, then again: finished, nothing done.
    let c1 = &plan.cells[1];
    ok(&task(1));
    assert_eq!(c1.status().unwrap(), Status::Finished);
    let (sum1, log1) = (read(&c1.dir.join("summary.json")), read(&c1.log_file()));
    let o = task(1);
    assert!(ok(&o).contains("finished, nothing to do"));
    assert_eq!(read(&c1.dir.join("summary.json")), sum1);
    assert!(read(&c1.log_file()).starts_with(&log1));
    // Index 0 halted after its first checkpoint: the script resumes it.
    halted_run(&plan, 0, 100);
    let out0 = ok(&task(0));
    assert!(out0.contains("resuming"), "{out0}");
    let c0 = &plan.cells[0];
    assert_eq!(summary(&c0.dir).steps, 200);
    assert!(read(&c0.log_file()).contains("resuming"));
    // Outside Slurm, and out of range.
    let o = Command::new("bash").arg(&script_path).output().unwrap();
    assert!(!o.status.success() && text(&o.stderr).contains("submit this script with sbatch"));
    let o = task(5);
    assert!(!o.status.success() && text(&o.stderr).contains("no cell 5"));
    // Everything finished: --slurm has nothing to submit, even without sbatch.
    let empty = d.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let out = ok(&dac(
        &["sweep", p, "--slurm"],
        &[("PATH", empty.to_str().unwrap())],
    ));
    assert!(out.contains("nothing to submit"), "{out}");
    // With work left and no sbatch: a clear error.
    std::fs::remove_file(c1.dir.join("summary.json")).unwrap();
    let e = fails(&dac(
        &["sweep", p, "--slurm"],
        &[("PATH", empty.to_str().unwrap())],
    ));
    assert!(e.contains("sbatch not found on PATH"), "{e}");
}

#[test]
fn plans_set_online_fine_tuning_for_every_cell() {
    let d = dir("sweep_local", "finetune");
    let data = d.join("hopper-medium-v2.hdf5");
    std::fs::write(&data, b"x").unwrap();
    let base = format!(
        "out = \"{}\"\ndatasets = [\"{}\"]\nseeds = 2\nsteps = 300\n",
        d.join("runs").display(),
        data.display()
    );
    let plan = Plan::parse(
        &format!("{base}finetune_at = 100\nbuffer_size = 5000\n"),
        "ft",
    )
    .unwrap();
    assert_eq!(plan.protocol.finetune_at, Some(100));
    assert_eq!(plan.protocol.buffer_size, 5000);
    for c in &plan.cells {
        let args: Vec<String> = c
            .train_args(&plan)
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let line = args.join(" ");
        assert!(
            line.contains("--finetune-at 100") && line.contains("--buffer-size 5000"),
            "{line}"
        );
    }
    // Pure online from step 0 is allowed; without the key, no flag.
    let p0 = Plan::parse(&format!("{base}finetune_at = 0\n"), "ft").unwrap();
    assert_eq!(p0.protocol.finetune_at, Some(0));
    let off = Plan::parse(&base, "ft").unwrap();
    let line: Vec<String> = off.cells[0]
        .train_args(&off)
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    assert!(!line.iter().any(|a| a == "--finetune-at"));
    for (extra, needle) in [
        (
            "finetune_at = 300\n",
            "`finetune_at` 300 must be below `steps` 300",
        ),
        (
            "finetune_at = -1\n",
            "`finetune_at` must be a non-negative integer",
        ),
        (
            "buffer_size = 5000\n",
            "`buffer_size` is the fine-tuning buffer's",
        ),
        (
            "finetune_at = 10\nbuffer_size = 0\n",
            "`buffer_size` must be a positive integer",
        ),
    ] {
        let e = format!(
            "{:#}",
            Plan::parse(&format!("{base}{extra}"), "ft").unwrap_err()
        );
        assert!(e.contains(needle), "{extra}: {e}");
    }
}

#[test]
fn the_shipped_appendix_plan_is_table_5() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("plans/appendix.toml");
    let plan = Plan::from_file(&path).unwrap();
    assert_eq!(plan.cells.len(), 40);
    assert_eq!(
        (
            plan.protocol.steps,
            plan.protocol.eval_every,
            plan.protocol.eval_episodes
        ),
        (2_000_000, 10_000, 10)
    );
    let presets = [
        ("pen-human", dac::task::Task::Pen, 81.3),
        ("pen-cloned", dac::task::Task::Pen, 63.9),
        ("kitchen-complete", dac::task::Task::Kitchen, 77.4),
        ("kitchen-partial", dac::task::Task::Kitchen, 50.0),
        ("kitchen-mixed", dac::task::Task::Kitchen, 60.5),
    ];
    for (k, c) in plan.cells.iter().enumerate() {
        let (p, task, paper) = presets[k / 8];
        assert_eq!((c.env, c.seed), (task, (k % 8) as u64), "{}", c.name);
        let m = dac::task::names::identify_manipulation(&c.dataset).unwrap();
        assert_eq!(m.preset, Some(p), "{}", c.name);
        assert_eq!(m.flavour, dac::task::manipulation::ManipFlavour::D4rl);
        assert_eq!(dac::task::names::paper_score(p), Some(paper));
        let mut want = dac::dac::DacConfig::preset(p).unwrap();
        want.total_steps = 2_000_000;
        assert_eq!(c.expected_config(&plan).unwrap(), want, "{}", c.name);
    }
    assert_eq!(
        plan.cells[16]
            .expected_config(&plan)
            .unwrap()
            .diffusion_steps,
        50,
        "kitchen-complete: T = 50"
    );
}

#[test]
fn the_shipped_antmaze_plan_is_the_papers_protocol() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("plans/antmaze.toml");
    let plan = Plan::from_file(&path).unwrap();
    assert_eq!(plan.cells.len(), 48);
    assert_eq!(
        (
            plan.protocol.steps,
            plan.protocol.eval_every,
            plan.protocol.eval_episodes
        ),
        (2_000_000, 10_000, 10)
    );
    let presets = [
        "antmaze-umaze",
        "antmaze-umaze-diverse",
        "antmaze-medium-play",
        "antmaze-medium-diverse",
        "antmaze-large-play",
        "antmaze-large-diverse",
    ];
    for (k, c) in plan.cells.iter().enumerate() {
        assert_eq!(c.env, dac::task::Task::Antmaze);
        assert_eq!(c.seed, (k % 8) as u64);
        let p = presets[k / 8];
        let a = dac::task::names::identify_antmaze(&c.dataset).unwrap();
        assert_eq!(a.preset, p, "{}", c.name);
        assert_eq!(a.flavour, dac::task::Flavour::D4rlV0);
        let cfg = c.expected_config(&plan).unwrap();
        assert_eq!(
            cfg,
            dac::dac::DacConfig::preset(p)
                .map(|mut d| {
                    d.total_steps = 2_000_000;
                    d
                })
                .unwrap(),
            "{}",
            c.name
        );
        let want_rho = if p == "antmaze-large-play" { 1.1 } else { 1.0 };
        assert_eq!((cfg.rho, cfg.eta, cfg.eta_lr), (want_rho, 0.1, 0.0), "{p}");
        let want_lr = if p.starts_with("antmaze-large") {
            1e-3
        } else {
            dac::dac::DacConfig::default().critic_lr
        };
        assert_eq!(cfg.critic_lr, want_lr, "{p}");
    }
    let d = dir("sweep_local", "shipped-antmaze");
    let o = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(["sweep", path.to_str().unwrap(), "--dry-run"])
        .current_dir(&d)
        .output()
        .unwrap();
    let out = ok(&o);
    assert_eq!(
        out.lines()
            .filter(|l| l.contains(" train --dataset "))
            .count(),
        48
    );
    assert!(out.contains("--env antmaze"), "{out}");
}

/// Two sweeps of one plan started together share the work: every cell is
/// trained once (its log holds one `dac sweep` line), neither writes to a
/// cell the other runs, and both exit 0 once every cell is finished.
#[test]
fn two_sweeps_of_one_plan_share_the_cells() {
    let d = dir("sweep_local", "twice");
    let data = hopper_dataset(&d, "hopper-medium-replay-v2.hdf5");
    let plan_path = tiny_plan(&d, &[&data], "[1, 2]", "");
    let plan = Plan::from_file(&plan_path).unwrap();
    let p = plan_path.to_str().unwrap();
    let start = || {
        Command::new(env!("CARGO_BIN_EXE_dac"))
            .args(["sweep", p, "--local", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (start(), start());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let (oa, ob) = (ok(&a), ok(&b));
    for c in &plan.cells {
        assert_eq!(c.status().unwrap(), Status::Finished, "{oa}\n{ob}");
        let log = read(&c.log_file());
        assert_eq!(
            log.matches("== dac sweep --local: ").count(),
            1,
            "{}: {log}",
            c.name
        );
        assert!(!log.contains("being written by"), "{log}");
        // One sweep trained it; the other left it alone or found it done.
        let trained = |o: &str| o.contains(&format!("{}: finished: final score", c.name));
        assert!(trained(&oa) != trained(&ob), "{}:\n{oa}\n{ob}", c.name);
    }
    assert!(oa.contains("all 4 cells finished") && ob.contains("all 4 cells finished"));
}
