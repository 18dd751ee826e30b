//! The training loop: SAC on the task, snapshots, checkpoints, and the
//! TensorBoard view of it (`events.out.tfevents.*`: `sac/episode_return`
//! and `sac/episode_length` per episode, the update's statistics every
//! 1000 steps, `snapshot/mean_return` and `snapshot/normalized_score`),
//! cut back with the checkpoint on `--resume`.

use super::{
    CHECKPOINT_FILE, Instant, Path, RunState, SacStats, Snapshot, checkpoint_bytes, episode_seed,
    eval_seeds, evaluate, make_env, progress, sample_action, write_atomic,
};
use crate::sac::replay::Transition;
use crate::tboard::EventFile;
use anyhow::{Context, Result, bail};

/// Writes `scalars` at `step` to the event file, if there is one.
fn log(events: &mut Option<EventFile>, step: u64, scalars: &[(&str, f64)]) -> Result<()> {
    match events {
        Some(e) => e.scalars(step, scalars),
        None => Ok(()),
    }
}

/// SAC training with snapshots and checkpoints; `Some(step)` when halted.
pub(super) fn train(
    run: &mut RunState,
    out: &Path,
    halt_at: Option<u64>,
    progress: bool,
    tensorboard: bool,
) -> Result<Option<u64>> {
    let s = run.settings.clone();
    let task = s.env;
    let ckpt = out.join(CHECKPOINT_FILE);
    let seeds = eval_seeds(s.seed, s.eval_episodes);
    let pb = progress::bar(
        s.train_steps,
        progress,
        "SAC steps, {per_sec}, eval {msg}, eta {eta}",
    );
    pb.set_position(run.state.step);
    pb.reset_eta();
    let msg = |snaps: &[Snapshot]| {
        snaps.last().map_or("-".to_string(), |x| {
            format!("{:.0} ({:.1})", x.mean_return, x.normalized_score)
        })
    };
    pb.set_message(msg(&run.state.snapshots));
    let mut env = make_env(task)?;
    let t0 = Instant::now();
    let wall0 = run.state.wall_s;
    let mut obs = Vec::new();
    let mut fresh = true;
    let ad = task.act_dim();
    let mut last_stats: Option<SacStats> = None;
    let mut events = match (tensorboard, &run.state.events_file) {
        (false, _) => None,
        (true, Some(name)) if out.join(name).is_file() => {
            Some(EventFile::resume(out.join(name), run.state.events_len)?)
        }
        (true, _) => {
            let e = EventFile::create(out)?;
            run.state.events_file = Some(e.name());
            Some(e)
        }
    };
    let (mut ep_return, mut ep_len) = (0.0, 0u64);
    while run.state.step < s.train_steps {
        if fresh {
            obs = env.reset(episode_seed(s.seed, run.state.episodes));
            run.state.episodes += 1;
            fresh = false;
            (ep_return, ep_len) = (0.0, 0);
        }
        let st = &mut run.state;
        let a: Vec<f64> = if st.step < s.warmup {
            (0..ad).map(|_| st.act_rng.uniform(-1.0, 1.0)).collect()
        } else {
            sample_action(&run.sac.policy, &obs, &mut st.act_rng)
        };
        let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
        let step = env
            .step(&a)
            .with_context(|| format!("environment step {}", st.step))?;
        run.replay.push(&Transition {
            obs: &obs,
            act: &a,
            rew: step.reward,
            next_obs: &step.obs,
            terminated: step.terminated,
            truncated: step.truncated,
            qpos: &qpos,
            qvel: &qvel,
        });
        st.step += 1;
        let n = st.step;
        ep_return += step.reward;
        ep_len += 1;
        if n >= s.warmup {
            let batch = run.replay.sample(s.sac.batch_size, &mut st.batch_rng);
            let stats = run.sac.update(&batch);
            last_stats = Some(stats);
            if n.is_multiple_of(1000) {
                log(
                    &mut events,
                    n,
                    &[
                        ("sac/critic_loss", stats.critic_loss),
                        ("sac/policy_loss", stats.policy_loss),
                        ("sac/alpha", stats.alpha),
                        ("sac/entropy", stats.entropy),
                        ("sac/q_mean", stats.q_mean),
                    ],
                )?;
            }
            if !stats.all_finite() {
                pb.abandon();
                bail!(
                    "SAC diverged at step {n}: non-finite statistics {stats:?}; \
                     the last checkpoint (step {}) is kept in {}",
                    st.last_checkpoint,
                    ckpt.display()
                );
            }
        }
        if n.is_multiple_of(s.snapshot_every) || n == s.train_steps {
            let returns = evaluate(task, &run.sac.policy, &seeds)?;
            let mean = returns.iter().sum::<f64>() / returns.len() as f64;
            st.snapshots.push(Snapshot {
                step: n,
                returns,
                mean_return: mean,
                normalized_score: task.normalized_score(mean).unwrap_or(f64::NAN),
            });
            run.policies.push(run.sac.policy.clone());
            let last = st.snapshots.last().expect("pushed above");
            log(
                &mut events,
                n,
                &[
                    ("snapshot/mean_return", last.mean_return),
                    ("snapshot/normalized_score", last.normalized_score),
                ],
            )?;
            pb.set_message(msg(&st.snapshots));
            if progress && pb.is_hidden() {
                println!(
                    "step {n}: eval return {} after {:.0} s",
                    msg(&st.snapshots),
                    wall0 + t0.elapsed().as_secs_f64()
                );
            }
        }
        pb.set_position(n);
        let done = step.done();
        obs = step.obs;
        if done {
            fresh = true;
            log(
                &mut events,
                n,
                &[
                    ("sac/episode_return", ep_return),
                    ("sac/episode_length", ep_len as f64),
                ],
            )?;
        }
        let end = n == s.train_steps;
        if end || (done && n - st.last_checkpoint >= s.checkpoint_every) {
            st.last_checkpoint = n;
            st.wall_s = wall0 + t0.elapsed().as_secs_f64();
            if let Some(e) = &mut events {
                st.events_len = e.sync()?;
            }
            write_atomic(&ckpt, &checkpoint_bytes(run)?)?;
            if halt_at.is_some_and(|h| n >= h) && !end {
                pb.abandon();
                return Ok(Some(n));
            }
        }
    }
    pb.finish();
    if let Some(st) = last_stats {
        println!(
            "SAC: {} steps, {} updates; last update: alpha {:.4}, entropy {:.3}, critic loss {:.3}",
            run.state.step, run.sac.updates, st.alpha, st.entropy, st.critic_loss
        );
    }
    Ok(None)
}
