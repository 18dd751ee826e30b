//! `dac-bench --env-steps` and `--render`: the simulated tasks' speed.

use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::json;

use dac::env::Env;
use dac::tensor::Rng;

use crate::Args;

/// Seconds per timed window: a fifth of --seconds (0.2 with --quick).
fn window(args: &Args) -> f64 {
    if args.quick {
        0.2
    } else {
        (args.seconds / 5.0).max(0.2)
    }
}

/// Every simulated task, named: the three locomotion tasks, the three
/// mazes in both AntMaze flavours, pen and kitchen in both flavours.
fn every_env() -> Result<Vec<(String, Box<dyn Env>)>> {
    use dac::env::antmaze::AntMaze;
    use dac::env::make_env;
    use dac::env::{Kitchen, Pen};
    use dac::task::Task;
    use dac::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
    use dac::task::{AntMazeSpec, Flavour, Maze};
    let mut envs: Vec<(String, Box<dyn Env>)> = Vec::new();
    for t in [Task::Hopper, Task::Walker2d, Task::Halfcheetah] {
        envs.push((t.name().to_string(), make_env(t)?));
    }
    for flavour in [
        Flavour::D4rlV0,
        Flavour::GymV4 {
            continuing: true,
            reset_target: false,
        },
    ] {
        for maze in Maze::ALL {
            let e = AntMaze::many(AntMazeSpec::new(maze, flavour), 0, 1)?.remove(0);
            envs.push((format!("antmaze-{maze} ({flavour})"), Box::new(e)));
        }
    }
    for flavour in [ManipFlavour::D4rl, ManipFlavour::GymV1] {
        let p = Pen::many(PenSpec::new(flavour), 1)?.remove(0);
        envs.push((format!("pen ({flavour})"), Box::new(p)));
        let k = Kitchen::many(KitchenSpec::new(flavour, &KITCHEN_COMPLETE_TASKS), 1)?.remove(0);
        envs.push((format!("kitchen ({flavour})"), Box::new(k)));
    }
    Ok(envs)
}

/// Steps/s in 5 windows of `window` seconds: each step a uniform random
/// action (seeded), then `after(env, reset)`, `reset` telling whether the
/// step ended the episode and the environment was reset (seeds 1, 2, ...).
fn timed_windows(
    env: &mut dyn Env,
    window: f64,
    mut after: impl FnMut(&mut dyn Env, bool) -> Result<()>,
) -> Result<Vec<f64>> {
    let mut rng = Rng::new(1);
    let d = env.act_dim();
    let mut episode = 0;
    let mut rates = Vec::with_capacity(5);
    for _ in 0..5 {
        let t0 = Instant::now();
        let mut n = 0u64;
        while t0.elapsed().as_secs_f64() < window {
            let a: Vec<f64> = (0..d).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let reset = env.step(&a)?.done();
            if reset {
                episode += 1;
                env.reset(episode);
            }
            after(env, reset)?;
            n += 1;
        }
        rates.push(n as f64 / t0.elapsed().as_secs_f64());
    }
    Ok(rates)
}

/// The median, min and max of `rates` (5 of them).
fn spread(mut rates: Vec<f64>) -> (f64, f64, f64) {
    rates.sort_by(f64::total_cmp);
    (rates[rates.len() / 2], rates[0], rates[rates.len() - 1])
}

/// `--render`: frames/s of the offscreen renderer per task (see
/// [`Args::render`]). The pictures (one per distinct scene: the maze
/// flavours and pen/kitchen flavours share theirs, so the first of each)
/// and the GIF encoder on 50 of its frames.
pub(crate) fn render(args: &Args) -> Result<()> {
    use dac::env::render::Canvas;
    use dac::plot::{VideoFormat, VideoWriter};
    let (w, h) = dac::record::parse_size(&args.size)?;
    let window = window(args);
    let mut seen = std::collections::BTreeSet::new();
    let envs: Vec<(String, Box<dyn Env>)> = every_env()?
        .into_iter()
        .filter(|(name, _)| seen.insert(name.split([' ', '-']).next().unwrap_or("").to_string()))
        .collect();
    let shadows = if args.no_shadows { ", no shadows" } else { "" };
    println!(
        "offscreen frames/s at {w}x{h}{shadows}, one thread ({window:.1} s windows; a frame = a step + a \
         draw; GIF = quantising and writing a frame):"
    );
    println!("| task | frames/s median | min | max | GIF frames/s median | min | max |");
    println!("|---|---|---|---|---|---|---|");
    let tmp = std::env::temp_dir().join(format!("dac-bench-render-{}.gif", std::process::id()));
    let mut rows = Vec::new();
    for (name, mut env) in envs {
        let mut canvas = Canvas::new(w, h)?;
        if args.no_shadows {
            canvas = canvas.without_shadows();
        }
        env.reset(0);
        env.draw(&mut canvas)?; // the context, outside the windows
        let mut frames: Vec<Vec<u8>> = Vec::new();
        let rates = timed_windows(&mut *env, window, |env, reset| {
            if reset {
                canvas.new_episode();
            }
            let rgb = env.draw(&mut canvas)?;
            if frames.len() < 50 {
                frames.push(rgb.to_vec());
            }
            Ok(())
        })?;
        let mut gif_rates = Vec::new();
        for _ in 0..5 {
            let t0 = Instant::now();
            let mut video = VideoWriter::create(&tmp, VideoFormat::Gif, w, h, 50)?;
            for f in &frames {
                video.push(f)?;
            }
            let n = video.finish()?;
            gif_rates.push(n as f64 / t0.elapsed().as_secs_f64());
        }
        let _ = std::fs::remove_file(&tmp);
        let (m, lo, hi) = spread(rates);
        let (gm, glo, ghi) = spread(gif_rates);
        let task = name.split(' ').next().unwrap_or(&name).to_string();
        println!("| {task} | {m:.1} | {lo:.1} | {hi:.1} | {gm:.1} | {glo:.1} | {ghi:.1} |");
        rows.push(json!({"task": task, "median": m, "min": lo, "max": hi,
                         "gif_median": gm, "gif_min": glo, "gif_max": ghi}));
    }
    if let Some(p) = &args.json {
        std::fs::write(
            p,
            serde_json::to_string_pretty(&json!({ "render": rows, "width": w, "height": h }))?,
        )
        .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// `--env-steps`: steps/s per environment (see [`Args::env_steps`]).
pub(crate) fn env_steps(args: &Args) -> Result<()> {
    let window = window(args);
    let envs = every_env()?;
    println!("environment steps/s, one thread, uniform random actions ({window:.1} s windows):");
    println!("| environment | median | min | max |");
    println!("|---|---|---|---|");
    let mut rows = Vec::new();
    for (name, mut env) in envs {
        env.reset(0);
        let rates = timed_windows(&mut *env, window, |_, _| Ok(()))?;
        let (m, lo, hi) = spread(rates);
        println!("| {name} | {m:.0} | {lo:.0} | {hi:.0} |");
        rows.push(json!({"env": name, "median": m, "min": lo, "max": hi}));
    }
    if let Some(p) = &args.json {
        std::fs::write(
            p,
            serde_json::to_string_pretty(&json!({ "env_steps": rows }))?,
        )
        .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
