//! `dac sweep PLAN.toml [--local N | --slurm] [--dry-run]`: many `dac train`
//! runs from one plan file, handed to a pool of local workers ([`local`]) or
//! to Slurm as one array job ([`slurm`]).
//!
//! A plan is a grid. Its cells are the product
//!
//! ```text
//! cells = datasets x presets x dac[key_1] x ... x dac[key_k] x seeds
//! ```
//!
//! in that order (the seed varies fastest), and every cell is one
//! `dac train` into its own run folder `out/NAME`, where
//!
//! ```text
//! NAME = <dataset stem>[__preset=P][__key=value ...]__seed=S
//! ```
//!
//! names the dataset file without `.hdf5`, every setting that takes more than
//! one value in the plan (in the order above, `[dac]` keys alphabetically)
//! and the seed. Values are written as in TOML without quotes (`rho=1.5`,
//! `q_target=min`); characters other than letters, digits and `.+-_` become
//! `_`. The same plan always gives the same names, so a second `dac sweep`
//! finds the runs of the first: a folder with `summary.json` is finished and
//! skipped, one with a checkpoint is continued with `dac train --resume`, one
//! that started but wrote no checkpoint yet is started again.
//!
//! # The plan file
//!
//! ```toml
//! out = "runs/ablation"              # output root (required)
//! data_dir = "data/d4rl"             # where dataset names are looked up
//! datasets = ["hopper-medium-replay-v2", "walker2d-*-v2.hdf5"]   # required
//! seeds = 8                          # 0..=7; or a list: [0, 3, 5]
//! # preset = "hopper-medium-replay"  # default: from the file name; a list is a grid axis
//! # env = "hopper"                   # default: from the file name
//! steps = 2000000                    # dac train's protocol keys; the
//! eval_every = 10000                 # defaults are dac train's
//! eval_episodes = 10
//! log_every = 1000
//! # finetune_at = 1000000            # online fine-tuning from this step (dac train --finetune-at)
//! # buffer_size = 1000000            # its buffer (dac train --buffer-size)
//! threads = 1                        # dac train --threads (default: cpus_per_task, else 1)
//! cpus_per_task = 1                  # Slurm's --cpus-per-task (default: threads)
//!
//! [dac]                              # any DacConfig key; a list is a grid axis
//! rho = [0, 1, 1.5]
//! q_target = ["lcb", "min"]
//! hidden = 256                       # a single value applies to every cell
//!
//! [slurm]                            # all optional
//! partition = "cpu"
//! time = "3-00:00:00"
//! mem = "8G"
//! extra = ["--account=rl", "--qos=long"]   # more #SBATCH lines
//! job_name = "dac-ablation"          # default: dac-<plan file stem>
//! dac = "/shared/bin/dac"            # the binary jobs run (default: this one)
//! ```
//!
//! The protocol keys (`steps` ... `buffer_size`) are the fields of
//! [`crate::train::protocol::Protocol`], resolved and checked by the same
//! [`crate::train::protocol::ProtocolArgs::resolve`] as `dac train`'s flags;
//! a started cell is compared with the plan by [`Protocol::differences`].
//!
//! Relative paths (`out`, `data_dir`, datasets) are taken from the current
//! directory. A dataset entry is a file, or a D4RL name looked up as
//! `<data_dir>/<name>.hdf5`, or a glob with `*` and `?` in its file name
//! (matched in sorted order; a glob matching nothing is an error). The task
//! of each dataset comes from its D4RL file name (or `env`); the preset too,
//! unless `preset` is given. `obs_dim` and `act_dim` come from the dataset
//! and `total_steps` from `steps`, so these three cannot be set in `[dac]`.
//! Unknown keys, values of the wrong type, values `DacConfig::validate`
//! rejects and presets for another task are errors naming the key.
//!
//! Each cell's `[dac]` values are written to `cell.toml` in its run folder
//! (passed to `dac train --config`), and `dac train`'s output is appended to
//! `train.log` there.

pub mod local;
pub mod plan;
pub mod slurm;

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::atomic::write_atomic;
use crate::dac::DacConfig;
use crate::task::Task;
use crate::task::names::preset_key;
use crate::train::checkpoint;
use crate::train::protocol::Protocol;
use crate::train::settings::{RunConfig, read_config};
pub use plan::{MAX_CELLS, MAX_SEEDS, dataset_stem, value_text};
use plan::{effective_base, with_overrides};

/// Options of `dac sweep`.
#[derive(clap::Args, Clone, Debug)]
pub struct SweepCli {
    /// The plan file (TOML: datasets, seeds, settings; see the README).
    pub plan: PathBuf,
    /// Run the cells on this machine with N concurrent workers.
    #[arg(long, value_name = "N", conflicts_with = "slurm")]
    pub local: Option<usize>,
    /// Write one Slurm array-job script for all cells and submit it with sbatch.
    #[arg(long)]
    pub slurm: bool,
    /// Print the commands without running them (with --slurm: write the script only).
    #[arg(long)]
    pub dry_run: bool,
}

/// The `[slurm]` table of a plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`.
    pub time: Option<String>,
    /// `--mem`.
    pub mem: Option<String>,
    /// Further `#SBATCH` options, each as typed (`--qos=long`).
    pub extra: Vec<String>,
    /// `--job-name` (default `dac-<plan stem>`).
    pub job_name: Option<String>,
    /// The `dac` binary the jobs run (default: the running one).
    pub dac: Option<PathBuf>,
}

/// One grid cell: one `dac train`.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Position in the grid (the Slurm array index).
    pub index: usize,
    /// The run folder's name.
    pub name: String,
    /// The run folder, `out/name`.
    pub dir: PathBuf,
    /// The dataset file.
    pub dataset: PathBuf,
    /// Its task.
    pub env: Task,
    /// `--preset`, when the plan names one.
    pub preset: Option<String>,
    /// The `[dac]` values of this cell (fixed ones and this cell's grid values).
    pub settings: BTreeMap<String, toml::Value>,
    /// `--seed`.
    pub seed: u64,
}

/// An expanded plan.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The plan file's stem (names the Slurm job and script).
    pub name: String,
    /// The output root (absolute).
    pub out: PathBuf,
    /// The protocol every cell shares (each cell's seed replaces its
    /// `seed`, which is 0 here).
    pub protocol: Protocol,
    /// `dac train --threads` of every cell.
    pub threads: usize,
    /// Slurm's `--cpus-per-task`.
    pub cpus_per_task: usize,
    /// The `[slurm]` table.
    pub slurm: SlurmOptions,
    /// The grid, in order.
    pub cells: Vec<Cell>,
    /// Dataset entries that name no existing file (only a dry run goes on).
    pub missing: Vec<String>,
}

/// Where a cell's run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// `summary.json` exists: nothing to do.
    Finished,
    /// A checkpoint after this many steps: `dac train --resume`.
    Resume(u64),
    /// Nothing usable yet: a new `dac train`.
    New,
}

impl Cell {
    /// Where the run stands (see [`Status`]).
    pub fn status(&self) -> Result<Status> {
        if self.dir.join("summary.json").exists() {
            return Ok(Status::Finished);
        }
        Ok(match checkpoint::latest_step(&self.dir)? {
            Some(s) => Status::Resume(s),
            None => Status::New,
        })
    }

    /// The cell's `--config` file.
    pub fn config_file(&self) -> PathBuf {
        self.dir.join("cell.toml")
    }

    /// The log `dac train`'s output is appended to.
    pub fn log_file(&self) -> PathBuf {
        self.dir.join("train.log")
    }

    /// The cell's protocol: the plan's with the cell's seed.
    pub fn protocol(&self, plan: &Plan) -> Protocol {
        Protocol {
            seed: self.seed,
            ..plan.protocol.clone()
        }
    }

    /// The `dac train` arguments of a new run of this cell.
    pub fn train_args(&self, plan: &Plan) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec!["train".into(), "--dataset".into()];
        a.push(self.dataset.clone().into());
        a.extend(["--env".into(), self.env.name().into()]);
        if let Some(pr) = &self.preset {
            a.extend(["--preset".into(), pr.into()]);
        }
        a.push("--config".into());
        a.push(self.config_file().into());
        for (flag, v) in self.protocol(plan).flags() {
            a.extend([flag.into(), v.into()]);
        }
        a.extend(["--threads".into(), plan.threads.to_string().into()]);
        a.push("--out".into());
        a.push(self.dir.clone().into());
        a
    }

    /// The `dac train` arguments that continue this cell's run.
    pub fn resume_args(&self, plan: &Plan) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec!["train".into(), "--out".into()];
        a.push(self.dir.clone().into());
        a.extend([
            "--resume".into(),
            "--threads".into(),
            plan.threads.to_string().into(),
        ]);
        a
    }

    /// The `[dac]` values as the text of `cell.toml`.
    pub fn config_text(&self) -> String {
        let mut s = format!("# [dac] settings of sweep cell {}\n", self.name);
        for (k, v) in &self.settings {
            s.push_str(&format!("{k} = {v}\n"));
        }
        s
    }

    /// The `[dac]` values on one line (`hidden = 32, rho = 1.5`).
    pub fn settings_text(&self) -> String {
        let v: Vec<String> = self
            .settings
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        v.join(", ")
    }

    /// The settings `dac train` will record for this cell (`obs_dim` and
    /// `act_dim` as the preset's task has them).
    pub fn expected_config(&self, plan: &Plan) -> Result<DacConfig> {
        let mut c = with_overrides(
            &effective_base(&self.dataset, self.preset.as_deref()),
            &self.settings,
            &self.name,
        )?;
        c.total_steps = plan.protocol.steps;
        Ok(c)
    }

    /// Makes the run folder ready for the executors: writes `cell.toml` for
    /// a run that has not started; for one that has, checks that its
    /// `config.toml` matches the plan (a changed plan would otherwise mix
    /// settings under one name).
    pub fn prepare(&self, plan: &Plan) -> Result<()> {
        std::fs::create_dir_all(&self.dir)
            .with_context(|| format!("creating {}", self.dir.display()))?;
        if self.dir.join("config.toml").exists() && self.status()? != Status::New {
            return self.check_started(plan);
        }
        write_atomic(&self.config_file(), self.config_text().as_bytes())
    }

    /// The differences between a started run's `config.toml` and the plan.
    fn check_started(&self, plan: &Plan) -> Result<()> {
        let saved: RunConfig = read_config(&self.dir)?;
        let r = &saved.run;
        let mut diffs = Vec::new();
        if dataset_stem(&r.dataset) != dataset_stem(&self.dataset) {
            diffs.push(format!(
                "dataset {} (plan: {})",
                r.dataset.display(),
                self.dataset.display()
            ));
        }
        for d in self.protocol(plan).differences(&r.protocol) {
            diffs.push(format!("{} {} (plan: {})", d.key, d.started, d.wanted));
        }
        let mut want = self.expected_config(plan)?;
        want.obs_dim = saved.dac.obs_dim;
        want.act_dim = saved.dac.act_dim;
        let (a, b) = (
            toml::Table::try_from(&saved.dac)?,
            toml::Table::try_from(&want)?,
        );
        for (k, v) in &a {
            if b.get(k) != Some(v) {
                diffs.push(format!(
                    "{k} {v} (plan: {})",
                    b.get(k).map_or("-".into(), |x| x.to_string())
                ));
            }
        }
        if !diffs.is_empty() {
            bail!(
                "{} was started with other settings than the plan: {}; move it away or change `out`",
                self.dir.display(),
                diffs.join(", ")
            );
        }
        Ok(())
    }
}

/// Quotes `s` for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=+:,@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A command line as a shell would take it.
pub fn shell_line(exe: &Path, args: &[OsString]) -> String {
    std::iter::once(exe.as_os_str())
        .chain(args.iter().map(|a| a.as_os_str()))
        .map(|a| shell_quote(&a.to_string_lossy()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The `dac` binary the cells run: this one.
pub fn this_exe() -> Result<PathBuf> {
    std::env::current_exe().context("finding the path of the running dac binary")
}

/// `dac sweep`.
pub fn run(cli: &SweepCli) -> Result<()> {
    let plan = Plan::from_file(&cli.plan)?;
    for m in &plan.missing {
        eprintln!("warning: dataset {m}");
    }
    let executing = !cli.dry_run;
    if executing && !plan.missing.is_empty() {
        bail!(
            "{} dataset {} of the plan {} no file (listed above)",
            plan.missing.len(),
            if plan.missing.len() == 1 {
                "entry"
            } else {
                "entries"
            },
            if plan.missing.len() == 1 {
                "names"
            } else {
                "name"
            }
        );
    }
    if cli.slurm {
        return slurm::run(&plan, cli.dry_run);
    }
    match cli.local {
        Some(0) => bail!("--local N needs at least one worker"),
        Some(n) if executing => local::run(&plan, n),
        _ if executing => bail!(
            "choose an executor: --local N (workers on this machine) or --slurm; --dry-run prints the commands"
        ),
        _ => {
            dry_run(&plan)?;
            Ok(())
        }
    }
}

/// Prints every cell's status and command without running anything.
pub fn dry_run(plan: &Plan) -> Result<()> {
    let exe = this_exe()?;
    println!(
        "{} cells into {} ({} steps, eval every {} x {} episodes)",
        plan.cells.len(),
        plan.out.display(),
        plan.protocol.steps,
        plan.protocol.eval_every,
        plan.protocol.eval_episodes
    );
    for c in &plan.cells {
        let status = c.status()?;
        if status != Status::New
            && c.dir.join("config.toml").exists()
            && let Err(e) = c.check_started(plan)
        {
            println!("# {} [refused: {e}]", c.name);
            continue;
        }
        let (what, args) = match status {
            Status::Finished => ("finished", None),
            Status::Resume(s) => ("resume", Some((s, c.resume_args(plan)))),
            Status::New => ("new", Some((0, c.train_args(plan)))),
        };
        match args {
            None => println!("# {} [{what}: skipped]", c.name),
            Some((s, a)) => {
                if what == "resume" {
                    println!("# {} [{what} from step {s}]", c.name);
                } else {
                    let preset = c
                        .preset
                        .clone()
                        .or_else(|| preset_key(&c.dataset.to_string_lossy()).map(str::to_string))
                        .unwrap_or_else(|| "default".into());
                    let mut line = format!("# {} [{what}] preset {preset}", c.name);
                    if !c.settings.is_empty() {
                        line.push_str(&format!("; {}", c.settings_text()));
                    }
                    println!("{line}");
                }
                println!("{}", shell_line(&exe, &a));
            }
        }
    }
    Ok(())
}
