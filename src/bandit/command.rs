//! `dac bandit`: trains the chosen learners on one dataset (or, for the
//! paper's figure, on datasets 0-3), reports each learner's samples in
//! `bandit.json` and draws the picture.
//!
//! Scheduling: every (dataset, learner) pair is one job; jobs are taken
//! from one queue, most expensive first (denoised, hard, soft, bc), by one
//! worker per thread, so a long job starts early and the short ones fill
//! in behind it. A worker with nothing left to take helps the jobs still
//! running through their own parallel parts (the denoised chain's row
//! halves, the critic members). Every job computes the same numbers
//! whichever worker runs it, so the results do not depend on the thread
//! count.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar};
use serde::Serialize;

use super::data::BanditData;
use super::learner::{LEARNERS, Learner, LearnerResult, Progress, critic_grid, score_samples};
use crate::atomic::{write_atomic, write_atomic_keeping_extension};
use crate::plot::{
    self, BanditFigure, BanditPanel, Behaviour, SampleSet, VideoFormat, VideoWriter,
};
use crate::progress;
use crate::runtime::thread_pool;
use crate::tensor::Rng;

/// Which picture `dac bandit` draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum FigureLayout {
    /// One panel per learner on the chosen dataset (the default).
    #[default]
    Learners,
    /// The paper's Figure 2: one panel per dataset 0-3, each overlaying the
    /// hard, denoised and soft samples on the behaviour data and the soft
    /// critic's contours (and the per-learner picture of every dataset).
    Paper,
}

/// `dac bandit`'s flags, resolved by [`BanditArgs::opts`].
#[derive(clap::Args, Clone, Debug)]
pub struct BanditArgs {
    /// Which behaviour dataset: 0 (two clusters), 1 (three), 2 (moons), 3 (circles).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=3))]
    pub dataset: u8,
    /// Training steps per learner (the spec's 20,000 by default).
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory.
    #[arg(long, default_value = "runs/bandit")]
    pub out: PathBuf,
    #[command(flatten)]
    pub threads: crate::runtime::ThreadArgs,
    /// Train only these learners (comma-separated: bc,hard,denoised,soft).
    #[arg(long, value_delimiter = ',')]
    pub learners: Vec<String>,
    /// The picture: `learners` (one panel per learner on --dataset) or
    /// `paper` (the paper's Figure 2: datasets 0-3, one panel each, hard,
    /// denoised and soft samples overlaid; trains on all four datasets).
    #[arg(long, value_enum, default_value_t = FigureLayout::Learners)]
    pub figure: FigureLayout,
    /// Also write bandit.gif: each learner's samples as it trains, a frame
    /// every --frame-every steps.
    #[arg(long)]
    pub animate: bool,
    /// Steps between the animation's frames [default: a twentieth of --steps].
    #[arg(long, requires = "animate")]
    pub frame_every: Option<u64>,
}

impl BanditArgs {
    /// The options these flags give.
    pub fn opts(self) -> BanditOpts {
        BanditOpts {
            dataset: self.dataset as usize,
            steps: self.steps,
            seed: self.seed,
            out: self.out,
            threads: self.threads.threads,
            learners: self.learners,
            figure: self.figure,
            animate: self
                .animate
                .then(|| self.frame_every.unwrap_or((self.steps / 20).max(1))),
        }
    }
}

/// Options of `dac bandit`.
#[derive(Clone, Debug)]
pub struct BanditOpts {
    /// Behaviour dataset 0..=3 (ignored by the paper layout, which runs all four).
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
    /// Which picture to draw.
    pub figure: FigureLayout,
    /// With `Some(n)`: also `bandit.gif`, the learners' samples every `n`
    /// steps as they train (the learners layout only).
    pub animate: Option<u64>,
}

/// Samples per learner in an animation frame.
pub const FRAME_SAMPLES: usize = 300;

/// One learner's samples at steps 0, n, 2n, ... (and the last step).
type Frames = Vec<(u64, Vec<[f64; 2]>)>;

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

impl BanditReport {
    /// The entry of learner `name`.
    pub fn get(&self, name: &str) -> Option<&LearnerResult> {
        match name {
            "bc" => self.bc.as_ref(),
            "hard" => self.hard.as_ref(),
            "denoised" => self.denoised.as_ref(),
            "soft" => self.soft.as_ref(),
            _ => None,
        }
    }

    fn set(&mut self, name: &str, r: LearnerResult) {
        match name {
            "bc" => self.bc = Some(r),
            "hard" => self.hard = Some(r),
            "denoised" => self.denoised = Some(r),
            _ => self.soft = Some(r),
        }
    }
}

/// Samples drawn from each learner for the report.
pub const BANDIT_SAMPLES: usize = 1000;

/// Relative cost rank of a learner (lower runs first).
fn cost_rank(name: &str) -> usize {
    ["denoised", "hard", "soft", "bc"]
        .iter()
        .position(|n| *n == name)
        .unwrap_or(4)
}

/// One trained (dataset, learner) job.
struct Trained {
    result: LearnerResult,
    learner: Learner,
    /// The animation's frames (empty without `--animate`).
    frames: Frames,
}

/// How progress is shown: bars on a terminal, plain lines every 10% when
/// stdout is not one.
struct Reporter {
    bars: Vec<ProgressBar>,
    plain: bool,
    _mp: MultiProgress,
}

impl Reporter {
    fn new(labels: &[String], steps: u64) -> Self {
        let plain = progress::plain_output();
        let mp = progress::multi(!plain);
        let style = progress::style("steps, {per_sec}, eta {eta} {msg}");
        let bars = labels
            .iter()
            .map(|l| {
                let pb = mp.add(ProgressBar::new(steps));
                pb.set_style(style.clone());
                pb.set_prefix(format!("{l:>12} "));
                pb
            })
            .collect();
        Reporter {
            bars,
            plain,
            _mp: mp,
        }
    }

    /// Reports job `k` (labelled `label`) at `p` of `steps`, started at `t0`.
    fn report(&self, k: usize, label: &str, p: Progress, steps: u64, t0: Instant) {
        self.bars[k].set_position(p.step);
        self.bars[k].set_message(format!("loss {:.4}", p.loss));
        let tenth = (steps / 10).max(1);
        if self.plain && (p.step.is_multiple_of(tenth) || p.step == steps) {
            let rate = p.step as f64 / t0.elapsed().as_secs_f64().max(1e-9);
            let what = if label.ends_with("bc") {
                "bc loss"
            } else {
                "critic loss"
            };
            println!(
                "bandit: {label:>12} {:>6}/{steps} steps ({:>3}%), {rate:.0} steps/s, {what} {:.4}",
                p.step,
                100 * p.step / steps,
                p.loss
            );
        }
    }
}

/// Runs `dac bandit`: trains, writes `bandit.json` and the picture(s).
pub fn bandit(opts: BanditOpts) -> Result<()> {
    anyhow::ensure!(opts.steps >= 1, "--steps must be at least 1");
    anyhow::ensure!(opts.animate != Some(0), "--frame-every must be at least 1");
    anyhow::ensure!(
        opts.dataset <= 3,
        "--dataset must be 0, 1, 2 or 3, got {}",
        opts.dataset
    );
    for l in &opts.learners {
        anyhow::ensure!(
            LEARNERS.iter().any(|(n, _)| n == l),
            "unknown learner `{l}` (choose from bc, hard, denoised, soft)"
        );
    }
    let datasets: Vec<usize> = match opts.figure {
        FigureLayout::Learners => vec![opts.dataset],
        FigureLayout::Paper => (0..=3).collect(),
    };
    let chosen: Vec<usize> = (0..LEARNERS.len())
        .filter(|&k| opts.learners.is_empty() || opts.learners.iter().any(|l| l == LEARNERS[k].0))
        .collect();
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let data: Vec<BanditData> = datasets
        .iter()
        .map(|&d| BanditData::generate(d, &mut Rng::new(opts.seed)).expect("dataset 0..=3"))
        .collect();

    // Jobs (dataset slot, learner index), most expensive first.
    let mut jobs: Vec<(usize, usize)> = (0..datasets.len())
        .flat_map(|ds| chosen.iter().map(move |&k| (ds, k)))
        .collect();
    jobs.sort_by_key(|&(ds, k)| (cost_rank(LEARNERS[k].0), ds));
    let label = |&(ds, k): &(usize, usize)| {
        if datasets.len() > 1 {
            format!("{} {}", datasets[ds], LEARNERS[k].0)
        } else {
            LEARNERS[k].0.to_string()
        }
    };
    let labels: Vec<String> = jobs.iter().map(label).collect();
    let reporter = Reporter::new(&labels, opts.steps);
    let pool = thread_pool(opts.threads)?;
    let workers = pool.current_num_threads();
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<Option<Trained>>> = Mutex::new((0..jobs.len()).map(|_| None).collect());
    let start = Instant::now();
    pool.install(|| {
        rayon::scope(|sc| {
            for _ in 0..workers {
                sc.spawn(|_| {
                    loop {
                        let j = next.fetch_add(1, Ordering::SeqCst);
                        if j >= jobs.len() {
                            break;
                        }
                        let (ds, k) = jobs[j];
                        let t0 = Instant::now();
                        let trained = run_job(&data[ds], k, &opts, |p| {
                            reporter.report(j, &labels[j], p, opts.steps, t0)
                        });
                        reporter.bars[j].finish();
                        done.lock().unwrap_or_else(|e| e.into_inner())[j] = Some(trained);
                    }
                });
            }
        })
    });
    let wall = start.elapsed().as_secs_f64();
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());

    println!(
        "trained {} learners x {} steps in {wall:.1} s",
        jobs.len(),
        opts.steps
    );
    let mut outcomes = Vec::new();
    for (ds, &which) in datasets.iter().enumerate() {
        let mut report = BanditReport {
            dataset: which,
            steps: opts.steps,
            seed: opts.seed,
            bc: None,
            hard: None,
            denoised: None,
            soft: None,
        };
        let mut soft = None;
        let mut frames: Vec<(usize, Frames)> = Vec::new();
        for (j, &(d, k)) in jobs.iter().enumerate() {
            if d != ds {
                continue;
            }
            let t = done[j].take().expect("every job ran");
            if LEARNERS[k].0 == "soft" {
                soft = Some(t.learner);
            }
            report.set(LEARNERS[k].0, t.result);
            frames.push((k, t.frames));
        }
        frames.sort_by_key(|(k, _)| *k);
        let dir = match opts.figure {
            FigureLayout::Learners => opts.out.clone(),
            FigureLayout::Paper => opts.out.join(format!("dataset-{which}")),
        };
        write_dataset(&dir, &data[ds], &report, soft.as_ref())?;
        if opts.animate.is_some() {
            let gif = write_animation(&dir, &data[ds], which, &frames)?;
            println!(
                "wrote {} (the learners' samples as they train)",
                gif.display()
            );
        }
        outcomes.push((which, report, soft));
    }
    if opts.figure == FigureLayout::Paper {
        let path = opts.out.join("bandit-paper.png");
        paper_figure(&path, &data, &outcomes, &opts)?;
        println!("wrote {} (the paper's layout)", path.display());
    }
    Ok(())
}

/// Trains learner `k` on `data` and scores its samples.
fn run_job(data: &BanditData, k: usize, opts: &BanditOpts, progress: impl Fn(Progress)) -> Trained {
    let (_, guidance) = LEARNERS[k];
    let seed = opts.seed.wrapping_mul(1000).wrapping_add(k as u64 + 1);
    // Frames sample with one fixed seed, so a frame differs from the last
    // only by what the learner learned.
    let frame_seed = seed ^ 0xf4a3;
    let mut frames: Frames = Vec::new();
    let steps = opts.steps;
    let mut after = |step: u64, l: &Learner| {
        if let Some(n) = opts.animate
            && (step.is_multiple_of(n) || step == steps)
        {
            frames.push((step, l.sample(FRAME_SAMPLES, frame_seed)));
        }
    };
    let (learner, diverged_at_step) =
        super::learner::train_learner_with(data, guidance, opts.steps, seed, &progress, &mut after);
    let samples = learner.sample(BANDIT_SAMPLES, seed ^ 0x5a);
    let (mean_true_reward, in_support) = score_samples(data, &samples);
    let non_finite_samples = samples
        .iter()
        .filter(|a| !(a[0].is_finite() && a[1].is_finite()))
        .count();
    Trained {
        result: LearnerResult {
            mean_true_reward,
            in_support,
            samples,
            non_finite_samples,
            diverged_at_step,
        },
        learner,
        frames,
    }
}

fn panel_title(name: &str) -> String {
    match name {
        "bc" => "BC (no guidance)".to_string(),
        n => format!("{n} guidance"),
    }
}

fn behaviour(data: &BanditData) -> Behaviour {
    Behaviour {
        points: data.actions.iter().map(|a| (a[0], a[1])).collect(),
        rewards: data.true_rewards(),
    }
}

/// Writes one dataset's `bandit.json` and per-learner `bandit.png` into
/// `dir`, and prints its table and warnings.
fn write_dataset(
    dir: &std::path::Path,
    data: &BanditData,
    report: &BanditReport,
    soft: Option<&Learner>,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json_path = dir.join("bandit.json");
    write_atomic(&json_path, serde_json::to_string_pretty(report)?.as_bytes())?;
    let mut panels = Vec::new();
    let mut off_plot = Vec::new();
    let mut warnings = Vec::new();
    println!("dataset {}:", report.dataset);
    println!(
        "{:>9}  {:>16}  {:>10}",
        "learner", "mean true reward", "in support"
    );
    for (k, (name, _)) in LEARNERS.iter().enumerate() {
        let Some(r) = report.get(name) else { continue };
        println!(
            "{name:>9}  {:>16.3}  {:>10.3}",
            r.mean_true_reward, r.in_support
        );
        if let Some(step) = r.diverged_at_step {
            warnings.push(format!(
                "{name}: training statistics stopped being finite at step {step}"
            ));
        }
        if r.non_finite_samples > 0 {
            warnings.push(format!(
                "{name}: {} of {} samples are NaN or infinite (the learner diverged)",
                r.non_finite_samples,
                r.samples.len()
            ));
        }
        let outside = r
            .samples
            .iter()
            .filter(|a| a[0].abs() > EDGE || a[1].abs() > EDGE)
            .count();
        if outside > 0 {
            off_plot.push(format!("{name} {outside}"));
        }
        panels.push(BanditPanel {
            title: panel_title(name),
            sets: vec![SampleSet {
                style: k,
                label: panel_title(name),
                points: on_plot(&r.samples),
            }],
            contour: (*name == "soft")
                .then(|| {
                    soft.and_then(Learner::agent)
                        .map(|a| critic_grid(a, 61, -EXTENT, EXTENT))
                })
                .flatten(),
            behaviour: None,
        });
    }
    for w in &warnings {
        println!("warning: {w}");
    }
    let png_path = dir.join("bandit.png");
    let fig = BanditFigure {
        title: format!(
            "2-D bandit, dataset {}, {} steps, seed {}{}",
            report.dataset,
            report.steps,
            report.seed,
            if off_plot.is_empty() {
                String::new()
            } else {
                format!(
                    " (samples beyond {EDGE} drawn on the edge, of {BANDIT_SAMPLES}: {})",
                    off_plot.join(", ")
                )
            }
        ),
        behaviour: behaviour(data),
        columns: panels.len().max(1),
        panels,
        extent: EXTENT,
        ..BanditFigure::default()
    }
    .with_square_panels(420);
    plot::bandit_figure(&png_path, &fig)?;
    println!("wrote {}", json_path.display());
    println!("wrote {} (the picture)", png_path.display());
    Ok(())
}

/// Half-width of the panels: [-1.5, 1.5]^2, as the authors' figure.
const EXTENT: f64 = 1.5;
/// Samples beyond this are drawn on the edge (the authors clip to 1.45).
const EDGE: f64 = 1.45;

/// Frames per second of `bandit.gif`.
const GIF_FPS: u32 = 4;

/// Writes `dir/bandit.gif`, atomically: a frame per recorded step, one
/// panel per learner with its samples over the behaviour data, the step
/// in the title. Frames are drawn as the PNG figures are, then quantised
/// to GIF's 256 colours.
fn write_animation(
    dir: &std::path::Path,
    data: &BanditData,
    dataset: usize,
    frames: &[(usize, Frames)],
) -> Result<PathBuf> {
    let Some((_, first)) = frames.first() else {
        anyhow::bail!("--animate: no learner to animate");
    };
    let tmp = dir.join(".bandit-frame.png");
    let path = dir.join("bandit.gif");
    let mut size = None;
    write_atomic_keeping_extension(&path, |gif_tmp| {
        let mut video = None;
        for f in 0..first.len() {
            let step = first[f].0;
            let panels = frames
                .iter()
                .map(|(k, fr)| {
                    let name = LEARNERS[*k].0;
                    BanditPanel {
                        title: panel_title(name),
                        sets: vec![SampleSet {
                            style: *k,
                            label: panel_title(name),
                            points: on_plot(&fr[f].1),
                        }],
                        contour: None,
                        behaviour: None,
                    }
                })
                .collect::<Vec<_>>();
            let fig = BanditFigure {
                title: format!("2-D bandit, dataset {dataset}, step {step}"),
                behaviour: behaviour(data),
                columns: panels.len(),
                panels,
                extent: EXTENT,
                ..BanditFigure::default()
            }
            .with_square_panels(220);
            plot::bandit_figure(&tmp, &fig)?;
            let (w, h, rgb) = read_png_rgb(&tmp)?;
            if size.is_some_and(|s| s != (w, h)) {
                anyhow::bail!("bandit.gif: frame {f} is not the first frame's size");
            }
            size = Some((w, h));
            let v = match &mut video {
                Some(v) => v,
                None => video.insert(VideoWriter::create(
                    gif_tmp,
                    VideoFormat::Gif,
                    u32::from(w),
                    u32::from(h),
                    GIF_FPS,
                )?),
            };
            v.push(&rgb)?;
        }
        video.context("bandit.gif: no frame")?.finish().map(|_| ())
    })?;
    let _ = std::fs::remove_file(&tmp);
    Ok(path)
}

/// An 8-bit RGB(A) PNG as `(width, height, rgb)`.
fn read_png_rgb(path: &std::path::Path) -> Result<(u16, u16, Vec<u8>)> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .with_context(|| format!("decoding {}", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf)?;
    let px = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => anyhow::bail!("{}: colour type {other:?}, expected RGB", path.display()),
    };
    let rgb: Vec<u8> = buf[..info.buffer_size()]
        .chunks(px)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    Ok((info.width as u16, info.height as u16, rgb))
}

/// The samples as plot points, clamped to [-EDGE, EDGE]^2.
fn on_plot(samples: &[[f64; 2]]) -> Vec<(f64, f64)> {
    samples
        .iter()
        .map(|a| (a[0].clamp(-EDGE, EDGE), a[1].clamp(-EDGE, EDGE)))
        .collect()
}

/// The paper's Figure 2: one panel per dataset with the hard, denoised and
/// soft samples overlaid and the soft critic's contours.
fn paper_figure(
    path: &std::path::Path,
    data: &[BanditData],
    outcomes: &[(usize, BanditReport, Option<Learner>)],
    opts: &BanditOpts,
) -> Result<()> {
    let panels = outcomes
        .iter()
        .zip(data)
        .map(|((which, report, soft), d)| {
            let sets = ["denoised", "hard", "soft"]
                .iter()
                .filter_map(|name| {
                    let k = LEARNERS.iter().position(|(n, _)| n == name)?;
                    let r = report.get(name)?;
                    Some(SampleSet {
                        style: k,
                        label: panel_title(name),
                        points: on_plot(&r.samples),
                    })
                })
                .collect();
            BanditPanel {
                title: format!("dataset {which}"),
                sets,
                contour: soft
                    .as_ref()
                    .and_then(Learner::agent)
                    .map(|a| critic_grid(a, 61, -EXTENT, EXTENT)),
                behaviour: Some(behaviour(d)),
            }
        })
        .collect::<Vec<_>>();
    let fig = BanditFigure {
        title: format!(
            "2-D bandit (Figure 2 layout), {} steps, seed {}; samples beyond 1.45 drawn on the edge",
            opts.steps, opts.seed
        ),
        columns: panels.len().max(1),
        panels,
        extent: EXTENT,
        ..BanditFigure::default()
    }
    .with_square_panels(400);
    plot::bandit_figure(path, &fig)
}
