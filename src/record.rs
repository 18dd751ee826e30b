//! `dac record`: a video of a run's policy (docs/ALGORITHM.md section 13).
//!
//! The newest checkpoint acts by the evaluation's rule
//! ([`crate::train::eval`]: the acting policy, N_a candidates, clipped
//! actions) in the run's environment, one episode after another, each from
//! its seed: by default the seeds of the run's own evaluation at the
//! checkpoint's step ([`eval_seeds`]), so the first recorded episodes are
//! the ones that evaluation logged (an episode's trajectory depends only on
//! its seed, whether it runs alone or in lockstep with others). Every
//! state is drawn offscreen ([`crate::env::render`]): the reset state, then
//! one frame per step, so an episode of `L` steps gives `L + 1` frames.
//! The caption on each frame gives the checkpoint, the episode, the step,
//! the return so far and, for tasks with a goal, whether it was reached.
//!
//! Beside the video (GIF or mp4, [`VideoWriter`]) a JSON file records what
//! is in it ([`Recording`]): per episode its seed, return, length,
//! success, the frames it spans and its last caption. Both files are
//! written atomically.
//!
//! What `dac record` writes ([`check_target`]): only a new video and its
//! sidecar, or, with `--force`, an earlier recording of its own (a video
//! whose sidecar reads as a [`Recording`] naming it); never a directory,
//! never into a `checkpoints/` folder, never a sidecar named like a run's
//! own files. The requested work is bounded before any frame is drawn
//! ([`MAX_EPISODES`], [`MAX_FRAMES`], [`MAX_PIXELS`]) and its size and
//! time estimated on stdout. SIGTERM and SIGINT stop the command-line
//! recording between two frames and leave no temporary file; one left by
//! a killed process is removed by the next recording to the same name.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::atomic::{
    remove_dead_temporaries, write_atomic_keeping_extension, write_atomic_with,
    write_new_keeping_extension,
};
use crate::dac::policy::Acting;
use crate::env::render::Canvas;
use crate::plot::{VideoFormat, VideoWriter, caption};
use crate::task::Task;
use crate::train::checkpoint;
use crate::train::eval::{Moment, eval_seeds, has_success, policy_actor, run_episodes_watched};
use crate::train::settings::{make_run_envs, read_config};

/// Options of `dac record`.
#[derive(clap::Args, Clone, Debug)]
pub struct RecordArgs {
    /// The run directory (the --out of `dac train`).
    #[arg(long)]
    pub run: PathBuf,
    /// Episodes to record, one after the other in one video.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// The first episode's seed, as `dac eval --json` lists them (the next
    /// ones take seed + 1, ...) [default: the seeds of the run's
    /// evaluation at the checkpoint's step].
    #[arg(long)]
    pub seed: Option<u64>,
    /// The video file [default: RUN/videos/step-STEP.gif, or .mp4].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// gif or mp4 (mp4 needs ffmpeg) [default: --out's extension, else gif].
    #[arg(long)]
    pub format: Option<String>,
    /// Picture size, WIDTHxHEIGHT (Gymnasium's 480x480 by default).
    #[arg(long, default_value = "480x480")]
    pub size: String,
    /// Frames per second of the video (a GIF's delays are whole hundredths
    /// of a second: 50 plays exactly).
    #[arg(long, default_value_t = 50)]
    pub fps: u32,
    /// Leave the frames without the caption.
    #[arg(long)]
    pub no_caption: bool,
    /// Draw no shadows: 3-6 times faster on a software renderer, no longer
    /// Gymnasium's picture.
    #[arg(long)]
    pub no_shadows: bool,
    /// Replace an earlier recording of `dac record` at --out (never any
    /// other file).
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub threads: crate::runtime::ThreadArgs,
}

/// The most episodes one recording takes.
pub const MAX_EPISODES: usize = 1000;
/// The most frames one recording may hold (about 67 minutes at 50 frames/s).
pub const MAX_FRAMES: usize = 200_000;
/// The most pixels one recording may draw, frames times picture size
/// (200,000 frames of 480 x 480, or 1,200 of 4096 x 4096).
pub const MAX_PIXELS: u64 = 200_000 * 480 * 480;
/// Frames per second the estimate assumes: MuJoCo's software renderer at
/// 480 x 480 with shadows draws 13-19 (BENCHMARKS.md, "Rendering"), about
/// 15 x 480 x 480 pixels a second, 3-6 times more without shadows.
const PIXELS_PER_S: f64 = 15.0 * 480.0 * 480.0;

/// The names of a run folder's own JSON files, which a sidecar never takes.
const RUN_JSON: [&str; 3] = ["summary.json", "collect.json", "bandit.json"];

/// One recorded episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordedEpisode {
    /// The episode's seed (environment reset and policy noise).
    pub seed: u64,
    /// Undiscounted return.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Steps taken.
    pub length: usize,
    /// Whether the goal was reached (tasks with a goal only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<bool>,
    /// Tasks done (the kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tasks_completed: Option<usize>,
    /// Normalised score of the episode, scored as the run's evaluation.
    pub score: Option<f64>,
    /// Index of the episode's first frame in the video.
    pub first_frame: usize,
    /// Its frames: `length + 1`.
    pub frames: usize,
    /// The caption of its last frame (empty with `--no-caption`).
    pub last_caption: Vec<String>,
}

/// The JSON file beside a video: what it shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// The run directory.
    pub run: PathBuf,
    /// The checkpoint's step.
    pub step: u64,
    /// The task.
    pub task: Task,
    /// The video file.
    pub video: PathBuf,
    /// Its format.
    pub format: VideoFormat,
    /// Picture width.
    pub width: u32,
    /// Picture height.
    pub height: u32,
    /// The frame rate asked for.
    pub fps: u32,
    /// The frame rate the file plays at ([`VideoFormat::played_fps`]).
    pub played_fps: f64,
    /// Frames in the video.
    pub frames: usize,
    /// The episodes, in order.
    pub episodes: Vec<RecordedEpisode>,
}

/// `WIDTHxHEIGHT` as two numbers.
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || anyhow::anyhow!("--size {s:?}: expected WIDTHxHEIGHT, e.g. 480x480");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        bail!("--size {w}x{h}: both sides must be in 16..=4096 pixels");
    }
    Ok((w, h))
}

/// `dac record`: records the episodes and prints where they went. SIGTERM
/// and SIGINT stop it between two frames, leaving no temporary file.
pub fn run(args: &RecordArgs) -> Result<()> {
    crate::runtime::catch_stop_signals();
    let rec = record(args)?;
    let returns: Vec<String> = rec
        .episodes
        .iter()
        .map(|e| format!("{:.2}", e.ret))
        .collect();
    println!(
        "{}: {} episode{} of the checkpoint at step {} ({} frames at {}x{}, returns {}); \
         what is in it: {}",
        rec.video.display(),
        rec.episodes.len(),
        if rec.episodes.len() == 1 { "" } else { "s" },
        rec.step,
        rec.frames,
        rec.width,
        rec.height,
        returns.join(", "),
        sidecar_path(&rec.video).display()
    );
    Ok(())
}

/// The JSON file beside the video `video`: its name with `.json`.
pub fn sidecar_path(video: &Path) -> PathBuf {
    video.with_extension("json")
}

/// What `dac record` was asked for, checked: the picture, the encoding,
/// the episode count.
struct Request {
    width: u32,
    height: u32,
    format: VideoFormat,
}

/// The fastest frame rate a GIF plays at everywhere: a delay of 2
/// hundredths of a second (browsers play shorter delays as 10).
pub const MAX_GIF_FPS: u32 = 50;

/// Checks the options that need no run: size, episodes, fps, and the
/// format against `--out`'s extension.
fn check_request(args: &RecordArgs) -> Result<Request> {
    let (width, height) = parse_size(&args.size)?;
    if !(1..=MAX_EPISODES).contains(&args.episodes) {
        bail!(
            "--episodes {}: must be in 1..={MAX_EPISODES}",
            args.episodes
        );
    }
    if args.fps == 0 || args.fps > 1000 {
        bail!("--fps {}: must be in 1..=1000", args.fps);
    }
    let named = args.out.as_deref().and_then(VideoFormat::of_path);
    if let Some(out) = &args.out {
        if out.is_dir() {
            bail!(
                "--out {}: is a directory; name the video file in it, e.g. {}",
                out.display(),
                out.join("video.gif").display()
            );
        }
        if named.is_none() {
            bail!(
                "--out {}: a video's name ends in .gif or .mp4",
                out.display()
            );
        }
    }
    let format = match &args.format {
        Some(f) => VideoFormat::parse(f).map_err(|e| anyhow::anyhow!("--format: {e}"))?,
        None => named.unwrap_or(VideoFormat::Gif),
    };
    if let (Some(out), Some(named)) = (&args.out, named)
        && named != format
    {
        bail!(
            "--out {} has the extension .{} but --format is {}",
            out.display(),
            named.extension(),
            format.extension()
        );
    }
    if format == VideoFormat::Gif && args.fps > MAX_GIF_FPS {
        bail!(
            "--fps {}: a GIF plays at most {MAX_GIF_FPS} frames per second (its frame delays are \
             hundredths of a second, and viewers slow delays under 0.02 s down to 0.1 s): \
             --fps {MAX_GIF_FPS} or less, or an mp4",
            args.fps
        );
    }
    if format == VideoFormat::Mp4 && (width % 2 == 1 || height % 2 == 1) {
        bail!("an mp4 of {width}x{height}: H.264's 4:2:0 colour needs an even width and height");
    }
    Ok(Request {
        width,
        height,
        format,
    })
}

/// Fails unless `dir` is a `dac train` run folder of a MuJoCo task.
fn check_run_folder(dir: &Path) -> Result<()> {
    if !dir.is_dir() {
        bail!("{}: no such run directory", dir.display());
    }
    if dir.join("bandit.json").is_file() && !dir.join("config.toml").is_file() {
        bail!(
            "{}: a `dac bandit` folder has no MuJoCo scene to film; `dac bandit --animate` \
             draws its learners' samples as they train",
            dir.display()
        );
    }
    Ok(())
}

/// Fails unless `dac record` may write the video `out` and its sidecar
/// (see the module docs): neither is a directory, the folder is no
/// `checkpoints/`, the sidecar is not named like a run's own JSON file,
/// and both are new or, with `force`, an earlier recording: a sidecar that
/// reads as a [`Recording`] of a video of this name. Returns whether an
/// earlier recording is there to replace.
pub fn check_target(out: &Path, force: bool) -> Result<bool> {
    let side = sidecar_path(out);
    for p in [out, side.as_path()] {
        if p.is_dir() {
            bail!(
                "{}: is a directory, where dac record would write its {}; choose another --out",
                p.display(),
                if p == out { "video" } else { "JSON sidecar" }
            );
        }
    }
    let folder = out.parent().filter(|p| !p.as_os_str().is_empty());
    if folder
        .and_then(Path::file_name)
        .is_some_and(|n| n == "checkpoints")
    {
        bail!(
            "--out {}: dac record never writes into a checkpoints/ folder (a run's checkpoints \
             live there); choose another --out",
            out.display()
        );
    }
    if let Some(n) = side.file_name().and_then(|n| n.to_str())
        && RUN_JSON.contains(&n)
    {
        bail!(
            "--out {}: its JSON sidecar would be {}, the name of a run's own file; choose another \
             --out",
            out.display(),
            side.display()
        );
    }
    let there = |p: &Path| std::fs::symlink_metadata(p).is_ok();
    if !there(out) && !there(&side) {
        return Ok(false);
    }
    let earlier = std::fs::read(&side)
        .ok()
        .and_then(|b| serde_json::from_slice::<Recording>(&b).ok());
    if let Some(r) = &earlier
        && r.video.file_name() != out.file_name()
    {
        bail!(
            "--out {}: its JSON sidecar {} is the sidecar of another recording ({}); choose \
             another --out",
            out.display(),
            side.display(),
            r.video.display()
        );
    }
    let ours = earlier.is_some();
    if !ours {
        let which = if there(out) { out } else { side.as_path() };
        bail!(
            "{}: already exists and is not a recording of dac record (that would have {} beside \
             it, naming the video); dac record writes new files only: choose another --out",
            which.display(),
            side.display()
        );
    }
    if !force {
        bail!(
            "{}: holds an earlier recording (see {}); pass --force to replace it, or choose \
             another --out",
            out.display(),
            side.display()
        );
    }
    Ok(true)
}

/// What one recording will cost, checked against [`MAX_FRAMES`] and
/// [`MAX_PIXELS`] before any work: at most `episodes` x (time limit + 1)
/// frames. Returns the line that says so.
fn check_cost(episodes: usize, limit: usize, width: u32, height: u32) -> Result<String> {
    let frames = episodes.saturating_mul(limit.saturating_add(1));
    let pixels = (frames as u64).saturating_mul(u64::from(width) * u64::from(height));
    if frames > MAX_FRAMES {
        bail!(
            "{episodes} episodes of up to {limit} steps are up to {frames} frames, more than the \
             {MAX_FRAMES} one recording holds: ask for at most {} episodes",
            (MAX_FRAMES / (limit + 1)).max(1)
        );
    }
    if pixels > MAX_PIXELS {
        bail!(
            "up to {frames} frames of {width}x{height} are {:.1e} pixels to draw, more than the \
             {MAX_PIXELS:.1e} one recording draws (hours on a software renderer): fewer \
             --episodes or a smaller --size",
            pixels as f64
        );
    }
    Ok(format!(
        "recording up to {frames} frames of {width}x{height}: about {:.0} s on a software \
         renderer ({:.0} s without shadows)",
        pixels as f64 / PIXELS_PER_S,
        pixels as f64 / PIXELS_PER_S / 3.0
    ))
}

/// Records the episodes of `args` and returns what was written.
pub fn record(args: &RecordArgs) -> Result<Recording> {
    let dir = &args.run;
    check_run_folder(dir)?;
    let req = check_request(args)?;
    let cfg = read_config(dir)?;
    let task = cfg.run.env;
    if matches!(task, Task::Bandit | Task::Custom) {
        bail!(
            "{}: a {task} run has no MuJoCo scene to film (dac record films the MuJoCo tasks)",
            dir.display()
        );
    }
    let ck = checkpoint::load_latest(dir)?;
    let step = ck.agent.step;
    let seeds: Vec<u64> = match args.seed {
        Some(s) => (0..args.episodes as u64)
            .map(|k| s.wrapping_add(k))
            .collect(),
        None => eval_seeds(cfg.run.protocol.seed, step, args.episodes),
    };
    let out = match &args.out {
        Some(o) => o.clone(),
        None => dir
            .join("videos")
            .join(format!("step-{step}.{}", req.format.extension())),
    };
    let replace = check_target(&out, args.force)?;
    let mut envs = make_run_envs(&cfg.run, 1, cfg.run.protocol.seed)?;
    let estimate = check_cost(
        seeds.len(),
        envs[0].max_episode_steps(),
        req.width,
        req.height,
    )?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    for p in [out.clone(), sidecar_path(&out)] {
        remove_dead_temporaries(&p)?;
    }
    println!("{estimate}");
    let played = req.format.played_fps(args.fps);
    if played != f64::from(args.fps) {
        println!(
            "note: a GIF's frame delays are hundredths of a second, so --fps {} plays at {played:.2} \
             frames per second (exactly: 1, 2, 4, 5, 10, 20, 25 or 50)",
            args.fps
        );
    }
    let film = Film {
        label: run_label(&cfg.run.dataset, task),
        step,
        task,
        caption: !args.no_caption,
        scoring: cfg.run.scoring(),
        pool: args.threads.pool()?,
    };
    let mut canvas = Canvas::new(req.width, req.height)?;
    if args.no_shadows {
        canvas = canvas.without_shadows();
    }
    let acting = Acting::of(&ck.agent);
    let mut episodes = Vec::with_capacity(seeds.len());
    let mut frames = 0usize;
    let mut write_video = |tmp: &Path| -> Result<()> {
        let mut video = VideoWriter::create(tmp, req.format, req.width, req.height, args.fps)?;
        for (k, &seed) in seeds.iter().enumerate() {
            episodes.push(film.episode(
                &acting,
                &mut envs,
                seed,
                (k, seeds.len()),
                &mut canvas,
                &mut video,
            )?);
        }
        frames = video.finish()?;
        Ok(())
    };
    // Errors name the video, not its temporary file.
    let shown = out.display().to_string();
    let named = |tmp: &Path| {
        let t = tmp.display().to_string();
        write_video(tmp).map_err(|e| anyhow::anyhow!("{}", format!("{e:#}").replace(&t, &shown)))
    };
    if replace {
        write_atomic_keeping_extension(&out, named)?;
    } else {
        write_new_keeping_extension(&out, named)?;
    }
    let rec = Recording {
        run: dir.clone(),
        step,
        task,
        video: out.clone(),
        format: req.format,
        width: req.width,
        height: req.height,
        fps: args.fps,
        played_fps: req.format.played_fps(args.fps),
        frames,
        episodes,
    };
    let json = serde_json::to_string_pretty(&rec)? + "\n";
    let side = sidecar_path(&out);
    let written = write_atomic_with(&side, |tmp| {
        std::fs::write(tmp, json.as_bytes()).with_context(|| format!("writing {}", side.display()))
    });
    if let Err(e) = written {
        // A video without its sidecar is no recognisable recording.
        let _ = std::fs::remove_file(&out);
        return Err(e.context(format!(
            "{} was not kept: what is in it could not be written",
            out.display()
        )));
    }
    Ok(rec)
}

/// How the episodes of one recording are filmed.
struct Film {
    /// The run's name on the frames.
    label: String,
    /// The checkpoint's step.
    step: u64,
    task: Task,
    /// Whether the frames get their caption.
    caption: bool,
    scoring: crate::task::Scoring,
    /// The policy's threads.
    pool: rayon::ThreadPool,
}

impl Film {
    /// Runs the episode seeded `seed`, the `which.0`-th of `which.1`, as
    /// the evaluation runs it (one episode of [`run_episodes_watched`] with
    /// [`policy_actor`]), pushing a frame after the reset and after every
    /// step.
    fn episode(
        &self,
        acting: &Acting<'_, f32>,
        envs: &mut [Box<dyn crate::env::Env>],
        seed: u64,
        which: (usize, usize),
        canvas: &mut Canvas,
        video: &mut VideoWriter,
    ) -> Result<RecordedEpisode> {
        canvas.new_episode();
        let first_frame = video.frames();
        let (width, height) = canvas.size();
        let head = format!(
            "{}  checkpoint {}  episode {}/{}",
            self.label,
            self.step,
            which.0 + 1,
            which.1
        );
        let mut last_caption = Vec::new();
        let mut frame = Vec::new();
        let mut actor = policy_actor(acting, &[seed]);
        let ends = run_episodes_watched(
            envs,
            &[seed],
            |live: &[usize], states: &crate::tensor::Tensor<f32>| {
                self.pool.install(|| actor(live, states))
            },
            |m: Moment<'_>| {
                if let Some(sig) = crate::runtime::stop_signal() {
                    bail!("stopped by {sig}: no video written");
                }
                let lines = self.caption.then(|| caption_lines(&head, self.task, &m));
                let rgb = m.env.draw(canvas)?;
                frame.clear();
                frame.extend_from_slice(rgb);
                if let Some(lines) = lines {
                    caption(&mut frame, width, height, &lines)?;
                    last_caption = lines;
                }
                video.push(&frame)
            },
        )?;
        let end = ends[0];
        Ok(RecordedEpisode {
            seed,
            ret: end.ret,
            length: end.length,
            success: has_success(self.task).then_some(end.success),
            tasks_completed: end.tasks_completed,
            score: self.scoring.score(end.ret, end.success),
            first_frame,
            frames: video.frames() - first_frame,
            last_caption,
        })
    }
}

/// The run's name on the frames: the dataset's file name without its
/// extension, else the task.
fn run_label(dataset: &Path, task: Task) -> String {
    dataset
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| task.to_string())
}

/// The caption of one frame: the run, checkpoint and episode; the step and
/// return so far; for tasks with a goal, whether it was reached (and the
/// kitchen's tasks done).
fn caption_lines(head: &str, task: Task, m: &Moment<'_>) -> Vec<String> {
    let mut lines = vec![
        head.to_string(),
        format!("step {}  return {:.2}", m.length, m.ret),
    ];
    if has_success(task) {
        let mut l = format!("success {}", if m.success { "yes" } else { "no" });
        if let Some(t) = m.env.tasks_completed() {
            l.push_str(&format!("  tasks done {t}"));
        }
        lines.push(l);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("480x320").unwrap(), (480, 320));
        assert_eq!(parse_size("64X64").unwrap(), (64, 64));
        for bad in ["480", "x", "480x", "0x480", "480x99999", "a x b"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_sidecar_sits_beside_the_video() {
        assert_eq!(
            sidecar_path(Path::new("r/videos/step-10.gif")),
            PathBuf::from("r/videos/step-10.json")
        );
    }
}
