//! What the `dac` subcommands do, kept out of `src/bin` so tests can call it.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use crate::dac::bandit::{self, LEARNERS, LearnerResult};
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
    pub bc: LearnerResult,
    /// Hard guidance.
    pub hard: LearnerResult,
    /// Denoised guidance.
    pub denoised: LearnerResult,
    /// Soft guidance.
    pub soft: LearnerResult,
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
    let pool = thread_pool(opts.threads)?;
    let mp = MultiProgress::new();
    let style = ProgressStyle::with_template(
        "{prefix:>9} [{bar:30}] {pos}/{len} steps, {per_sec}, eta {eta}",
    )
    .expect("valid template")
    .progress_chars("=> ");
    let bars: Vec<ProgressBar> = LEARNERS
        .iter()
        .map(|(name, _)| {
            let pb = mp.add(ProgressBar::new(opts.steps));
            pb.set_style(style.clone());
            pb.set_prefix(name.to_string());
            pb
        })
        .collect();
    let start = Instant::now();
    let results: Vec<(LearnerResult, Option<crate::dac::Agent<f32>>)> = pool.install(|| {
        LEARNERS
            .par_iter()
            .enumerate()
            .map(|(k, (name, guidance))| {
                let seed = opts.seed.wrapping_mul(1000).wrapping_add(k as u64 + 1);
                let pb = &bars[k];
                let agent = bandit::train_learner(&data, *guidance, opts.steps, seed, &|s| {
                    pb.set_position(s)
                });
                pb.finish();
                let samples = bandit::sample_actions(&agent, BANDIT_SAMPLES, seed ^ 0x5a);
                let (mean_true_reward, in_support) = bandit::score_samples(&data, &samples);
                let keep = (*name == "soft").then_some(agent);
                (
                    LearnerResult {
                        mean_true_reward,
                        in_support,
                        samples,
                    },
                    keep,
                )
            })
            .collect()
    });
    let wall = start.elapsed().as_secs_f64();
    let mut it = results.into_iter();
    let (bc, _) = it.next().expect("four learners");
    let (hard, _) = it.next().expect("four learners");
    let (denoised, _) = it.next().expect("four learners");
    let (soft, soft_agent) = it.next().expect("four learners");
    let report = BanditReport {
        dataset: opts.dataset,
        steps: opts.steps,
        seed: opts.seed,
        bc,
        hard,
        denoised,
        soft,
    };
    let json_path = opts.out.join("bandit.json");
    write_atomic(
        &json_path,
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let _ = soft_agent;
    println!("trained 4 learners x {} steps in {wall:.1} s", opts.steps);
    println!(
        "{:>9}  {:>16}  {:>10}",
        "learner", "mean true reward", "in support"
    );
    for (name, r) in [
        ("bc", &report.bc),
        ("hard", &report.hard),
        ("denoised", &report.denoised),
        ("soft", &report.soft),
    ] {
        println!(
            "{name:>9}  {:>16.3}  {:>10.3}",
            r.mean_true_reward, r.in_support
        );
    }
    println!("wrote {}", json_path.display());
    Ok(())
}

/// Writes a file atomically: a temporary file in the same directory,
/// fsync, then rename over the target.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let name = path.file_name().context("a file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("writing {}", tmp.display()))?;
    f.sync_all()
        .with_context(|| format!("syncing {}", tmp.display()))?;
    drop(f);
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
