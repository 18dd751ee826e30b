//! What the `dac` subcommands do, kept out of `src/bin` so tests can call it.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use crate::dac::Agent;
use crate::dac::bandit::{self, LEARNERS, LearnerResult};
use crate::plot::{self, BanditFigure, BanditPanel};
use crate::tensor::Rng;

/// Options of `dac bandit`.
#[derive(Clone, Debug)]
pub struct BanditOpts {
    /// Behaviour dataset 0..=3.
    pub dataset: usize,
    /// Training steps per learner.
    pub steps: u64,
    /// Seed of data and learners.
    pub seed: u64,
    /// Output directory.
    pub out: PathBuf,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Which learners to train (names of [`LEARNERS`]); all when empty.
    pub learners: Vec<String>,
}

/// `bandit.json`: one entry per learner.
#[derive(Serialize)]
pub struct BanditReport {
    /// Which dataset.
    pub dataset: usize,
    /// Steps per learner.
    pub steps: u64,
    /// The seed.
    pub seed: u64,
    /// Behaviour-cloning learner.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bc: Option<LearnerResult>,
    /// Hard guidance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hard: Option<LearnerResult>,
    /// Denoised guidance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub denoised: Option<LearnerResult>,
    /// Soft guidance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub soft: Option<LearnerResult>,
}

/// Samples drawn from each learner for the report.
pub const BANDIT_SAMPLES: usize = 1000;

/// A thread pool of `threads` workers (all cores when `None`).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let n = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(n >= 1, "--threads must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .context("starting the thread pool")
}

/// Runs the four bandit learners and writes `bandit.json` (and the figure).
pub fn bandit(opts: BanditOpts) -> Result<()> {
    anyhow::ensure!(opts.steps >= 1, "--steps must be at least 1");
    let mut rng = Rng::new(opts.seed);
    let data = bandit::make_dataset(opts.dataset, &mut rng)
        .with_context(|| format!("--dataset must be 0, 1, 2 or 3, got {}", opts.dataset))?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    for l in &opts.learners {
        anyhow::ensure!(
            LEARNERS.iter().any(|(n, _)| n == l),
            "unknown learner `{l}` (choose from bc, hard, denoised, soft)"
        );
    }
    let chosen: Vec<usize> = (0..LEARNERS.len())
        .filter(|&k| opts.learners.is_empty() || opts.learners.iter().any(|l| l == LEARNERS[k].0))
        .collect();
    // The denoised learner is by far the slowest (gradient through the whole
    // T = 50 chain): start it first so the others share the remaining cores.
    let mut order = chosen.clone();
    order.sort_by_key(|&k| LEARNERS[k].0 != "denoised");
    let pool = thread_pool(opts.threads)?;
    let mp = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>9} [{bar:30}] {pos}/{len} steps, {per_sec}, eta {eta}",
    )
    .expect("valid template")
    .progress_chars("=> ");
    let bars: Vec<ProgressBar> = order
        .iter()
        .map(|&k| {
            let pb = mp.add(ProgressBar::new(opts.steps));
            pb.set_style(style.clone());
            pb.set_prefix(LEARNERS[k].0.to_string());
            pb
        })
        .collect();
    let start = Instant::now();
    let mut results: Vec<(usize, LearnerResult, Option<Agent<f32>>)> = pool.install(|| {
        order
            .par_iter()
            .zip(&bars)
            .map(|(&k, pb)| {
                let (name, guidance) = LEARNERS[k];
                let seed = opts.seed.wrapping_mul(1000).wrapping_add(k as u64 + 1);
                let (agent, diverged_at_step) =
                    bandit::train_learner(&data, guidance, opts.steps, seed, &|s, _| {
                        pb.set_position(s)
                    });
                pb.finish();
                let samples = bandit::sample_actions(&agent, BANDIT_SAMPLES, seed ^ 0x5a);
                let (mean_true_reward, in_support) = bandit::score_samples(&data, &samples);
                let non_finite_samples = samples
                    .iter()
                    .filter(|a| !(a[0].is_finite() && a[1].is_finite()))
                    .count();
                let keep = (name == "soft").then_some(agent);
                (
                    k,
                    LearnerResult {
                        mean_true_reward,
                        in_support,
                        samples,
                        non_finite_samples,
                        diverged_at_step,
                    },
                    keep,
                )
            })
            .collect()
    });
    results.sort_by_key(|r| r.0);
    let wall = start.elapsed().as_secs_f64();
    let mut report = BanditReport {
        dataset: opts.dataset,
        steps: opts.steps,
        seed: opts.seed,
        bc: None,
        hard: None,
        denoised: None,
        soft: None,
    };
    let mut soft_agent = None;
    let mut table = Vec::new();
    let mut warnings = Vec::new();
    for (k, r, agent) in results {
        let name = LEARNERS[k].0;
        table.push((name, r.mean_true_reward, r.in_support));
        if let Some(k) = r.diverged_at_step {
            warnings.push(format!(
                "{name}: training statistics stopped being finite at step {k}"
            ));
        }
        if r.non_finite_samples > 0 {
            warnings.push(format!(
                "{name}: {} of {} samples are NaN or infinite (the learner diverged)",
                r.non_finite_samples,
                r.samples.len()
            ));
        }
        match name {
            "bc" => report.bc = Some(r),
            "hard" => report.hard = Some(r),
            "denoised" => report.denoised = Some(r),
            _ => {
                report.soft = Some(r);
                soft_agent = agent;
            }
        }
    }
    let json_path = opts.out.join("bandit.json");
    write_atomic(
        &json_path,
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let png_path = opts.out.join("bandit.png");
    let panel_title = |name: &str| match name {
        "bc" => "BC (no guidance)".to_string(),
        n => format!("{n} guidance"),
    };
    let mut panels = Vec::new();
    let mut off_plot = Vec::new();
    for (name, _) in LEARNERS.iter() {
        let r = match *name {
            "bc" => &report.bc,
            "hard" => &report.hard,
            "denoised" => &report.denoised,
            _ => &report.soft,
        };
        if let Some(r) = r {
            let outside = r
                .samples
                .iter()
                .filter(|a| a[0].abs() > 1.0 || a[1].abs() > 1.0)
                .count();
            if outside > 0 {
                off_plot.push(format!("{name} {outside}"));
            }
            panels.push(BanditPanel {
                title: panel_title(name),
                samples: r.samples.iter().map(|a| (a[0], a[1])).collect(),
                contour: (*name == "soft")
                    .then(|| soft_agent.as_ref().map(|a| bandit::critic_grid(a, 61)))
                    .flatten(),
            });
        }
    }
    let fig = BanditFigure {
        title: format!(
            "2-D bandit, dataset {}, {} steps, seed {}{}",
            opts.dataset,
            opts.steps,
            opts.seed,
            if off_plot.is_empty() {
                String::new()
            } else {
                format!(
                    " (samples off the plot, of {BANDIT_SAMPLES}: {})",
                    off_plot.join(", ")
                )
            }
        ),
        behaviour: data.actions.iter().map(|a| (a[0], a[1])).collect(),
        rewards: data.rewards.clone(),
        columns: panels.len().max(1),
        panels,
        ..BanditFigure::default()
    }
    .with_square_panels(420);
    plot::bandit_figure(&png_path, &fig)?;
    println!(
        "trained {} learners x {} steps in {wall:.1} s",
        table.len(),
        opts.steps
    );
    println!(
        "{:>9}  {:>16}  {:>10}",
        "learner", "mean true reward", "in support"
    );
    for (name, m, s) in table {
        println!("{name:>9}  {m:>16.3}  {s:>10.3}");
    }
    for w in &warnings {
        println!("warning: {w}");
    }
    println!("wrote {}", json_path.display());
    println!("wrote {} (the picture)", png_path.display());
    Ok(())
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
