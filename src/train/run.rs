//! `dac train` and `dac eval`: the protocol of docs/ALGORITHM.md section 7 on one
//! dataset, with its files (see [`crate::train`]): the run folder's lock
//! and state, the training loop, evaluations and checkpoints. The settings
//! are in [`super::settings`], the log files in [`super::files`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress;
use crate::runlock::{self, RunLock};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, EvalRow, LoopState};
use super::eval::{EvalStats, eval_seeds, evaluate_scored};
use super::files::{
    Csv, ONLINE_HEADER, Summary, eval_header, eval_line, eval_scalars, metrics_header,
    metrics_line, metrics_scalars, online_line, online_scalars, score_column, score_label, summary,
    write_curve,
};
use super::online::Online;
use super::resume::{
    refuse_directories_at_file_paths, resolve_resume, resume_dataset, resume_events,
};
use super::settings::{
    RunConfig, RunSettings, TrainArgs, config_text, load_data, make_run_envs, out_dir, read_config,
    resolve_new, run_envs,
};
use crate::atomic::write_atomic;
use crate::dac::{Agent, StepStats};
use crate::data::Batch;
use crate::data::{Batcher, Sampling, Transitions};
use crate::env::Env;
use crate::runtime::thread_pool;
use crate::tboard::EventFile;

/// Mixed into the run seed to seed the batch sampler.
const BATCHER_SALT: u64 = 0xba7c_4e55;

/// Evaluates `agent` the way the run does after `agent.step` steps.
pub fn evaluate_run(agent: &Agent<f32>, run: &RunSettings, episodes: usize) -> Result<EvalStats> {
    let mut envs = make_run_envs(run, episodes, run.protocol.seed)?;
    evaluate_scored(
        agent,
        &mut envs,
        &eval_seeds(run.protocol.seed, agent.step, episodes),
        run.scoring(),
    )
}

/// How a call of [`train_until`] ended.
#[derive(Clone, Debug)]
pub enum Trained {
    /// Stopped before a step because [`TrainArgs::cancel`] was set, with
    /// a checkpoint at that step (written then when the last one was
    /// older): the run's state to resume from.
    Cancelled {
        /// Steps done.
        step: u64,
    },
    /// The run is done; its summary.
    Finished(Summary),
}

/// `dac train`: trains (or with `--resume` continues) a run and returns its
/// summary. See the module docs of [`crate::train`] for the files.
pub fn train(args: &TrainArgs) -> Result<Summary> {
    match train_until(args)? {
        Trained::Finished(s) => Ok(s),
        Trained::Cancelled { step } => bail!("cancelled at step {step}"),
    }
}

/// [`train`], stopping early (before a step) when [`TrainArgs::cancel`]
/// is set.
pub fn train_until(args: &TrainArgs) -> Result<Trained> {
    let (out, mut cfg, data, _lock) = prepare(args)?;
    // The environments are made before training so a missing MuJoCo set-up
    // fails now, not at the first evaluation.
    let mut envs = run_envs(
        args,
        &cfg.run,
        cfg.run.protocol.eval_episodes,
        cfg.run.protocol.seed,
    )?;
    let mut lp = start_or_resume(args, &out, &mut cfg, &data)?;
    let run = &cfg.run;
    if lp.agent.step >= run.protocol.steps && !args.quiet {
        println!(
            "{}: already trained for {} steps",
            out.display(),
            lp.agent.step
        );
    }

    let pool = args.threads.pool()?;
    let pb = progress::bar(
        run.protocol.steps,
        args.progress,
        "steps, {per_sec}, score {msg}, eta {eta}",
    );
    pb.set_position(lp.agent.step);
    pb.reset_eta();
    pb.set_message(
        lp.state
            .evals
            .last()
            .map_or("-".into(), |e| format!("{:.1}", e.score)),
    );
    let start = Instant::now();
    let wall0 = lp.state.wall_s;
    let bsz = cfg.dac.batch_size;
    let mut batch = Batch::zeros(bsz, data.obs_dim, data.act_dim);
    // The step of the newest checkpoint (the one resumed from, if any).
    let mut saved_at = lp.agent.step;
    let stop = pool.install(|| -> Result<Option<Trained>> {
        while lp.agent.step < run.protocol.steps {
            if args
                .cancel
                .as_ref()
                .is_some_and(|c| c.load(std::sync::atomic::Ordering::SeqCst))
            {
                // The steps since the last checkpoint are kept: a stopped
                // run resumes (or loads) from where it stopped.
                if lp.agent.step > saved_at {
                    save_checkpoint(&mut lp, &out, wall0 + start.elapsed().as_secs_f64())?;
                }
                return Ok(Some(Trained::Cancelled {
                    step: lp.agent.step,
                }));
            }
            let t0 = Instant::now();
            let online_now = run.protocol.finetune_at.is_some_and(|k| lp.agent.step >= k);
            if online_now {
                if lp.online.is_none() {
                    pb.println(format!(
                        "step {}: online fine-tuning starts (buffer of {} rows)",
                        lp.agent.step, run.protocol.buffer_size
                    ));
                    let env =
                        run_envs(args, run, 1, run.protocol.seed.wrapping_add(100))?.remove(0);
                    lp.online = Some(Online::start(
                        &data,
                        env,
                        run.protocol.seed,
                        run.protocol.buffer_size,
                        run.scoring(),
                    )?);
                }
                let o = lp.online.as_mut().expect("started above");
                let ended = o.env_step(&lp.agent, lp.agent.step + 1)?;
                o.sample(bsz, &mut batch);
                if let Some(ep) = ended {
                    lp.online_csv
                        .as_mut()
                        .expect("online.csv of a fine-tuning run")
                        .append(&online_line(&ep))?;
                    lp.log_scalars(ep.step, &online_scalars(&ep))?;
                }
            } else {
                data.gather(lp.batcher.next_indices(bsz), &mut batch);
            }
            let st = lp.agent.update(&batch);
            let dt = t0.elapsed().as_secs_f64();
            match (&mut lp.online, online_now) {
                (Some(o), true) => o.state.wall_s += dt,
                _ => lp.state.offline_s += dt,
            }
            let step = lp.agent.step;
            if !st.all_finite() {
                pb.abandon();
                return Err(diverged(&out, step, &st));
            }
            lp.state.acc.add(&st);
            let eval_now = step % run.protocol.eval_every == 0 || step == run.protocol.steps;
            if step % run.protocol.log_every == 0 || eval_now {
                let m = lp.state.acc.take_mean();
                lp.metrics.append(&metrics_line(step, &m))?;
                lp.log_scalars(step, &metrics_scalars(&m))?;
                lp.state.critic_loss.push((step, m.critic_loss));
            }
            if eval_now {
                let score = evaluate_and_checkpoint(&mut lp, &mut envs, &out, &cfg, || {
                    wall0 + start.elapsed().as_secs_f64()
                })?;
                saved_at = step;
                pb.set_message(format!("{score:.1}"));
                if let Some(hook) = &args.on_eval {
                    (hook.0)(step)?;
                }
            }
            pb.set_position(step);
            if args.halt_at == Some(step) {
                bail!("halted at step {step} (--halt-at)");
            }
        }
        Ok(None)
    });
    pb.finish_and_clear();
    if let Some(paused) = stop? {
        return Ok(paused);
    }
    lp.state.wall_s = wall0 + start.elapsed().as_secs_f64();
    finish(&out, &cfg, &lp, args.quiet).map(Trained::Finished)
}

/// The files a start writes before its first checkpoint; a folder holding
/// only these (and no checkpoint) is a start that failed or was killed,
/// and a new start clears them and begins again.
pub const START_FILES: [&str; 6] = [
    "config.toml",
    "metrics.csv",
    "eval.csv",
    "online.csv",
    "curve.png",
    "summary.json",
];

/// Settings, data and the folder's lock of a run about to train. A new
/// run's settings and data are checked before anything is written; then
/// the folder is locked ([`crate::runlock`]) and its state looked at
/// under the lock.
fn prepare(args: &TrainArgs) -> Result<(PathBuf, RunConfig, Transitions, RunLock)> {
    let out = out_dir(args)?;
    if let Some(t) = args.threads.threads {
        crate::runtime::check_threads(t)?;
    }
    let fresh = if args.resume {
        None
    } else {
        let cfg = resolve_new(args)?;
        crate::runtime::check_fits(
            "the networks and one update of these settings",
            cfg.dac.memory_estimate(),
        )?;
        // Every evaluation episode has its own simulator (MuJoCo data of
        // about a megabyte for the largest task).
        crate::runtime::check_fits(
            &format!("{} evaluation environments", cfg.run.protocol.eval_episodes),
            cfg.run.protocol.eval_episodes as f64 * 1.0e6,
        )?;
        let data = load_data(&cfg.run)?;
        Some((cfg, data))
    };
    let lock = runlock::acquire(&out, "dac train")?;
    refuse_directories_at_file_paths(&out)?;
    let have_ckpt = checkpoint::latest_step(&out)?.is_some();
    let (cfg, data) = match fresh {
        None => {
            if !have_ckpt {
                if out.join("config.toml").exists() {
                    bail!(
                        "{}: the run stopped before its first checkpoint, so there is nothing to \
                         resume: start it again without --resume (same options)",
                        out.display()
                    );
                }
                checkpoint::load_latest(&out)?;
            }
            let cfg = resolve_resume(args, &out)?;
            // The recorded file, or --dataset (checked against the
            // recorded fingerprint once the checkpoint is loaded).
            let mut from = cfg.run.clone();
            if let Some(d) = &args.dataset {
                from.dataset = d.clone();
            }
            let data = load_data(&from)?;
            (cfg, data)
        }
        Some((mut cfg, data)) => {
            if have_ckpt {
                bail!(
                    "{} already holds a run: pass --resume to continue it, or choose another --out",
                    out.display()
                );
            }
            if out.join("config.toml").exists() {
                // A start that never reached its first checkpoint.
                for f in START_FILES {
                    let p = out.join(f);
                    if p.exists() {
                        std::fs::remove_file(&p)
                            .with_context(|| format!("removing {}", p.display()))?;
                    }
                }
                println!(
                    "{}: the earlier start wrote no checkpoint; starting again",
                    out.display()
                );
            }
            cfg.run.dataset_fingerprint = Some(data.fingerprint());
            (cfg, data)
        }
    };
    let mut dac = cfg.dac.clone();
    dac.obs_dim = data.obs_dim;
    dac.act_dim = data.act_dim;
    Ok((out, RunConfig { dac, ..cfg }, data, lock))
}

/// What the training loop carries: the learner, the batch sampler, the
/// loop's state, the CSV files and, once started, the online phase.
struct Loop {
    agent: Agent<f32>,
    batcher: Batcher,
    state: LoopState,
    metrics: Csv,
    evalf: Csv,
    /// `online.csv`, for runs with `--finetune-at`.
    online_csv: Option<Csv>,
    online: Option<Online>,
    /// The TensorBoard view of the CSV rows (unless `--no-tensorboard`).
    events: Option<EventFile>,
}

impl Loop {
    /// Writes `scalars` at `step` to the event file, if there is one.
    fn log_scalars(&mut self, step: u64, scalars: &[(String, f64)]) -> Result<()> {
        match &mut self.events {
            Some(ev) => ev.scalars(step, scalars),
            None => Ok(()),
        }
    }
}

/// `--resume --steps N` other than the run's length: the run goes on to
/// step N, its cosine horizon N from the checkpoint's step on
/// (docs/ALGORITHM.md section 7, "changing a run's length"). N must be past
/// the checkpoint; the change is recorded in config.toml, and a finished
/// run's `summary.json` goes until it finishes again.
fn change_length(
    out: &Path,
    cfg: &mut RunConfig,
    agent: &mut Agent<f32>,
    n: u64,
    quiet: bool,
) -> Result<()> {
    let at = agent.step;
    if n <= at {
        bail!(
            "--resume --steps {n}: the run in {} is at step {at}; its length can change only to \
             a step past that",
            out.display()
        );
    }
    let from = cfg.run.protocol.steps;
    cfg.run.length_history.push(super::settings::LengthChange {
        at_step: at,
        from_steps: from,
        to_steps: n,
    });
    cfg.run.protocol.steps = n;
    cfg.dac.total_steps = n;
    agent.cfg.total_steps = n;
    write_atomic(&out.join("config.toml"), config_text(cfg)?.as_bytes())?;
    let summary = out.join("summary.json");
    if summary.exists() {
        std::fs::remove_file(&summary)
            .with_context(|| format!("removing {}", summary.display()))?;
    }
    if !quiet {
        println!(
            "{}: length {from} -> {n} steps from step {at} (the cosine horizon too; recorded in \
             config.toml)",
            out.display()
        );
    }
    Ok(())
}

/// A fresh run (folder, `config.toml`, agent, sampler, CSV headers) or,
/// with `--resume`, the newest checkpoint, checked against the settings
/// and the dataset.
fn start_or_resume(
    args: &TrainArgs,
    out: &Path,
    cfg: &mut RunConfig,
    data: &Transitions,
) -> Result<Loop> {
    if args.resume {
        let mut ck = checkpoint::load_latest(out)?;
        if let Some(n) = args.protocol.steps
            && n != cfg.run.protocol.steps
        {
            change_length(out, cfg, &mut ck.agent, n, args.quiet)?;
        }
        if ck.agent.cfg != cfg.dac {
            bail!(
                "{}: the checkpoint's settings differ from config.toml",
                out.display()
            );
        }
        resume_dataset(args, out, cfg, data, ck.agent.step)?;
        let run = &cfg.run;
        if ck.batcher.len() != data.len {
            bail!(
                "{}: the checkpoint was trained on {} transitions, {} has {}",
                out.display(),
                ck.batcher.len(),
                run.dataset.display(),
                data.len
            );
        }
        if !args.quiet {
            println!("resuming {} from step {}", out.display(), ck.agent.step);
        }
        let metrics = Csv::resume(out.join("metrics.csv"), ck.state.metrics_len)?;
        let evalf = Csv::resume(out.join("eval.csv"), ck.state.eval_len)?;
        let online_csv = match run.protocol.finetune_at {
            Some(_) if ck.state.online_len > 0 => {
                Some(Csv::resume(out.join("online.csv"), ck.state.online_len)?)
            }
            Some(_) => Some(Csv::create(out.join("online.csv"), ONLINE_HEADER)?),
            None => None,
        };
        let online = match (ck.state.online.clone(), &ck.online_rows) {
            (Some(st), Some(rows)) => Some(
                Online::resume(
                    data,
                    run_envs(args, run, 1, run.protocol.seed.wrapping_add(100))?.remove(0),
                    run.protocol.seed,
                    run.protocol.buffer_size,
                    st,
                    rows,
                    run.scoring(),
                )
                .with_context(|| format!("{}: resuming the online phase", out.display()))?,
            ),
            _ => None,
        };
        let mut state = ck.state;
        let events = if args.no_tensorboard {
            None
        } else {
            Some(resume_events(out, &mut state, args.quiet)?)
        };
        return Ok(Loop {
            agent: ck.agent,
            batcher: ck.batcher,
            state,
            metrics,
            evalf,
            online_csv,
            online,
            events,
        });
    }
    let run = &cfg.run;
    if !args.quiet {
        println!(
            "dataset {} ({} transitions), env {}, preset {}{}",
            run.dataset.display(),
            data.len,
            run.env,
            run.preset,
            if args.preset.is_some() {
                " (given)"
            } else if run.preset == "default" {
                " (no preset matches the file name: the spec's defaults)"
            } else {
                " (from the file name)"
            }
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("config.toml"), config_text(cfg)?.as_bytes())?;
    let events = (!args.no_tensorboard)
        .then(|| EventFile::create(out))
        .transpose()?;
    let state = LoopState {
        events_file: events.as_ref().map(EventFile::name),
        ..LoopState::default()
    };
    Ok(Loop {
        agent: Agent::new(cfg.dac.clone(), run.protocol.seed)
            .map_err(|e| anyhow::anyhow!("{e}"))?,
        batcher: Batcher::new(
            data.len,
            Sampling::Shuffled,
            run.protocol.seed ^ BATCHER_SALT,
        )?,
        state,
        metrics: Csv::create(out.join("metrics.csv"), &metrics_header())?,
        evalf: Csv::create(out.join("eval.csv"), eval_header(run))?,
        online_csv: run
            .protocol
            .finetune_at
            .map(|_| Csv::create(out.join("online.csv"), ONLINE_HEADER))
            .transpose()?,
        online: None,
        events,
    })
}

/// The error of a step whose statistics are not finite: which ones, and
/// which checkpoint is kept.
fn diverged(out: &Path, step: u64, st: &StepStats) -> anyhow::Error {
    let kept = match checkpoint::latest_step(out) {
        Ok(Some(s)) => format!(
            "the last good checkpoint (step {s}) is kept in {}",
            checkpoint::checkpoint_dir(out).display()
        ),
        _ => "no checkpoint was written yet".to_string(),
    };
    let bad: Vec<String> = st
        .named()
        .iter()
        .filter(|(_, v)| !v.is_finite())
        .map(|(k, v)| format!("{k} = {v}"))
        .collect();
    anyhow::anyhow!(
        "training diverged at step {step}: non-finite statistics ({}); {kept}",
        bad.join(", ")
    )
}

/// The evaluation of the protocol at the agent's step: `eval.csv`, the
/// curve, then the checkpoint (with the CSV lengths and the wall time from
/// `wall`). Returns the normalised score.
fn evaluate_and_checkpoint(
    lp: &mut Loop,
    envs: &mut [Box<dyn Env>],
    out: &Path,
    cfg: &RunConfig,
    wall: impl Fn() -> f64,
) -> Result<f64> {
    let run = &cfg.run;
    let step = lp.agent.step;
    let ev = evaluate_scored(
        &lp.agent,
        envs,
        &eval_seeds(run.protocol.seed, step, run.protocol.eval_episodes),
        run.scoring(),
    )?;
    let row = EvalRow {
        step,
        mean: ev.mean,
        median: ev.median,
        std: ev.std,
        min: ev.min,
        max: ev.max,
        score: ev.score.unwrap_or(f64::NAN),
        success_rate: ev.success_rate,
        tasks_completed: ev.tasks_completed,
    };
    lp.evalf.append(&eval_line(&row))?;
    lp.log_scalars(step, &eval_scalars(&row, score_column(run)))?;
    lp.state.evals.push(row);
    write_curve(&out.join("curve.png"), cfg, &lp.state, lp.online.as_ref())?;
    save_checkpoint(lp, out, wall())?;
    Ok(ev.score.unwrap_or(f64::NAN))
}

/// The checkpoint of the loop's state at its step, `wall` seconds into
/// the run: the CSV and event files synced and their lengths recorded,
/// then the tensors and the JSON (atomically).
fn save_checkpoint(lp: &mut Loop, out: &Path, wall: f64) -> Result<()> {
    lp.state.metrics_len = lp.metrics.sync()?;
    lp.state.eval_len = lp.evalf.sync()?;
    if let Some(c) = &mut lp.online_csv {
        lp.state.online_len = c.sync()?;
    }
    if let Some(e) = &mut lp.events {
        lp.state.events_len = e.sync()?;
        lp.state.events_hash = Some(crate::tboard::prefix_hash(e.path(), lp.state.events_len)?);
    }
    lp.state.online = lp.online.as_ref().map(Online::snapshot);
    let rows = lp.online.as_ref().map(|o| o.buffer.online_rows());
    lp.state.wall_s = wall;
    checkpoint::save(out, &lp.agent, &lp.batcher, &lp.state, rows.as_ref())
}

/// `summary.json` and the closing lines.
fn finish(out: &Path, cfg: &RunConfig, lp: &Loop, quiet: bool) -> Result<Summary> {
    let s = summary(cfg, &lp.state, lp.online.as_ref(), lp.agent.step);
    write_atomic(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&s)?.as_bytes(),
    )?;
    if quiet {
        return Ok(s);
    }
    println!(
        "trained {} steps in {:.1} s ({:.1} steps/s): final score {:.2}, best {:.2}",
        s.steps, s.wall_s, s.updates_per_s, s.final_score, s.best_score
    );
    if let Some(o) = &s.online {
        println!(
            "online from step {}: {} environment steps, {} episodes, {:.1} online steps/s{}",
            o.finetune_at,
            o.env_steps,
            o.episodes,
            o.online_steps_per_s,
            o.last10_score.map_or(String::new(), |v| format!(
                ", last 10 episodes' score {v:.2}"
            ))
        );
    }
    println!("wrote {}", out.display());
    Ok(s)
}

/// The report of `dac eval`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalReport {
    /// The run directory.
    pub run: PathBuf,
    /// Steps of the checkpoint evaluated.
    pub step: u64,
    /// The evaluation.
    pub eval: EvalStats,
    /// What the score is: `normalised score`, or `success (%)` in the gym
    /// mazes without Minari references.
    #[serde(default)]
    pub score_name: String,
}

/// `dac eval`: evaluates the run's newest checkpoint with `episodes`
/// episodes (the run's count by default), seeded as the run's own
/// evaluation at that step.
pub fn eval_run(
    run_dir: &Path,
    episodes: Option<usize>,
    threads: Option<usize>,
) -> Result<EvalReport> {
    let cfg = read_config(run_dir)?;
    let ck = checkpoint::load_latest(run_dir)?;
    let n = episodes.unwrap_or(cfg.run.protocol.eval_episodes);
    if n == 0 {
        bail!("--episodes must be at least 1");
    }
    let pool = thread_pool(threads)?;
    let eval = pool.install(|| evaluate_run(&ck.agent, &cfg.run, n))?;
    Ok(EvalReport {
        run: run_dir.to_path_buf(),
        step: ck.agent.step,
        eval,
        score_name: score_label(&cfg.run).to_string(),
    })
}

/// Prints an [`EvalReport`] as text.
pub fn print_eval(r: &EvalReport) {
    let e = &r.eval;
    println!(
        "{}: checkpoint at step {}, {} episodes on {}",
        r.run.display(),
        r.step,
        e.episodes.len(),
        e.task
    );
    println!(
        "return mean {:.2} median {:.2} std {:.2} min {:.2} max {:.2}",
        e.mean, e.median, e.std, e.min, e.max
    );
    if let Some(s) = e.score {
        println!("{} {s:.2}", r.score_name);
    }
    if let Some(r) = e.success_rate {
        println!("success rate {r:.3}");
    }
    if let Some(t) = e.tasks_completed {
        println!("tasks completed per episode {t:.2}");
    }
}
