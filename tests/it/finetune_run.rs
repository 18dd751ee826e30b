//! Online fine-tuning (`dac train --finetune-at K`, `dac::train::online`)
//! in release runs on a small generated hopper file with tiny networks:
//! after K the batches hold online rows; the buffer's online rows are the
//! fine-tuning environment's real transitions (replayed here from the
//! reset seeds and the stored actions); `online.csv` rows are the episode
//! ends; a run stopped or killed in the online phase resumes bit for bit;
//! the MuJoCo snapshot continues an episode exactly; bad options fail with
//! one line.

use crate::support;
use crate::support::small_config;

use std::path::{Path, PathBuf};
use std::process::Output;

use dac::dac::{Agent, DacConfig};
use dac::data::{Batch, RewardShaping, Transitions, ViewOptions, load_transitions, online_mask};
use dac::env::make_env;
use dac::task::Task;
use dac::tensor::Rng;
use dac::train::checkpoint;
use dac::train::online::{Online, finetune_reset_seed};
use support::{dac, fails, ok};

fn dir(name: &str) -> PathBuf {
    support::dir("finetune_run", name)
}

const K: u64 = 120;
const STEPS: u64 = 300;

/// `dac train --finetune-at 120 --buffer-size 5000` for 300 steps
/// (evaluations every 100, seed 4; [`support::train_args`] otherwise),
/// `extra` replacing or adding flags.
fn train(data: &Path, cfg: &Path, out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> Output {
    let k = K.to_string();
    let mut flags = vec!["--seed", "4", "--finetune-at", &k, "--buffer-size", "5000"];
    flags.extend_from_slice(extra);
    support::train_output(&support::train_args(data, cfg, out, STEPS, &flags), envs)
}

fn view(data: &Path) -> Transitions {
    load_transitions(
        data,
        &ViewOptions {
            shaping: RewardShaping::IqlLocomotion,
            clip_actions: true,
        },
        Some(Task::Hopper),
    )
    .unwrap()
}

/// online.csv as (step, episode, return, score, length, terminated).
fn online_csv(run: &Path) -> Vec<(u64, u64, f64, f64, usize, bool)> {
    let t = std::fs::read_to_string(run.join("online.csv")).unwrap();
    let mut lines = t.lines();
    assert_eq!(
        lines.next().unwrap(),
        "step,episode,return,normalized_score,length,terminated"
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (
                v[0].parse().unwrap(),
                v[1].parse().unwrap(),
                v[2].parse().unwrap(),
                v[3].parse().unwrap(),
                v[4].parse().unwrap(),
                v[5] == "1",
            )
        })
        .collect()
}

#[test]
fn the_online_phase_steps_the_environment_once_per_update_and_records_real_transitions() {
    let d = dir("run");
    let data = support::task_dataset(&d, Task::Hopper, "hopper-medium-v2.hdf5", 1500);
    let cfg = small_config(&d);
    let run = d.join("run");
    ok(&train(&data, &cfg, &run, &[], &[]));

    let sum = support::summary(&run);
    let on = sum.online.expect("summary.json has the online phase");
    assert_eq!(on.finetune_at, K);
    assert_eq!(
        on.env_steps,
        STEPS - K,
        "one environment step per online update"
    );
    assert!(on.online_steps_per_s > 0.0 && on.offline_updates_per_s.unwrap() > 0.0);

    // online.csv: episode j ends at update K + (lengths of episodes 0..=j).
    let rows = online_csv(&run);
    assert_eq!(on.episodes, rows.len());
    assert!(
        rows.len() >= 2,
        "a random-ish hopper falls within 180 steps"
    );
    let mut end = K;
    for (j, r) in rows.iter().enumerate() {
        end += r.4 as u64;
        assert_eq!((r.0, r.1), (end, j as u64), "row {j}");
        assert!((r.3 - Task::Hopper.normalized_score(r.2).unwrap()).abs() < 1e-9);
        assert!(r.5, "hopper episodes this short end by falling");
    }
    assert!(end <= STEPS);

    // The buffer's online rows, replayed: reset with the fine-tuning seeds,
    // step with the stored actions clipped; observations, shaped rewards,
    // masks and the episodes' returns all agree.
    let ck = checkpoint::load_latest(&run).unwrap();
    let on_rows = ck.online_rows.expect("online rows in the checkpoint");
    assert_eq!(on_rows.pushed, STEPS - K);
    let v = view(&data);
    let map = RewardShaping::IqlLocomotion
        .map(&v.trajectory_returns)
        .unwrap();
    let (od, ad) = (v.obs_dim, v.act_dim);
    let mut env = make_env(Task::Hopper).unwrap();
    let mut episode = 0u64;
    let mut obs = env.reset(finetune_reset_seed(4, episode));
    let mut ret = 0.0;
    let mut finished = Vec::new();
    for j in 0..on_rows.rewards.len() {
        let s: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        assert_eq!(&on_rows.obs[j * od..(j + 1) * od], &s[..], "row {j}: s");
        let a: Vec<f64> = on_rows.actions[j * ad..(j + 1) * ad]
            .iter()
            .map(|&x| (x as f64).clamp(-1.0, 1.0))
            .collect();
        let st = env.step(&a).unwrap();
        let s2: Vec<f32> = st.obs.iter().map(|&x| x as f32).collect();
        assert_eq!(
            &on_rows.next_obs[j * od..(j + 1) * od],
            &s2[..],
            "row {j}: s'"
        );
        assert_eq!(
            on_rows.rewards[j],
            map.apply(st.reward as f32),
            "row {j}: r"
        );
        assert_eq!(
            on_rows.masks[j],
            online_mask(st.terminated, st.truncated),
            "row {j}"
        );
        ret += st.reward;
        let done = st.done();
        obs = st.obs;
        if done {
            finished.push(ret);
            ret = 0.0;
            episode += 1;
            obs = env.reset(finetune_reset_seed(4, episode));
        }
    }
    assert_eq!(finished.len(), rows.len());
    for (r, want) in rows.iter().zip(&finished) {
        assert!(
            (r.2 - want).abs() <= 1e-9 * want.abs().max(1.0),
            "{} vs {want}",
            r.2
        );
    }
    // The checkpoint's fine-tuning state is where the replay stands.
    let st = ck.state.online.unwrap();
    assert_eq!(st.episode, episode);
    assert_eq!(st.obs, obs);
    assert!(!st.env.physics.is_empty());

    // The curve has the online episodes and the switch (its legend).
    assert!(run.join("curve.png").is_file());
}

#[test]
fn after_the_switch_batches_are_drawn_from_offline_and_online_rows_alike() {
    let d = dir("batches");
    let data = support::task_dataset(&d, Task::Hopper, "hopper-medium-v2.hdf5", 600);
    let v = view(&data);
    let mut c = DacConfig {
        obs_dim: v.obs_dim,
        act_dim: v.act_dim,
        hidden: 16,
        layers: 2,
        ensemble: 2,
        n_q: 2,
        n_a: 2,
        batch_size: 32,
        diffusion_steps: 3,
        ..DacConfig::default()
    };
    c.total_steps = 1000;
    let agent = Agent::new(c, 1).unwrap();
    let mut o = Online::start(
        &v,
        make_env(Task::Hopper).unwrap(),
        9,
        100_000,
        dac::task::Scoring::of_task(Task::Hopper),
    )
    .unwrap();
    let offline = o.buffer.len;
    assert_eq!(offline, v.len, "all offline rows fit");
    for i in 0..400 {
        o.env_step(&agent, i + 1).unwrap();
    }
    assert_eq!(o.buffer.len, offline + 400);
    let mut batch = Batch::zeros(0, v.obs_dim, v.act_dim);
    let (mut online_hits, draws) = (0usize, 300);
    for _ in 0..draws {
        let slots = o.sample(32, &mut batch);
        let mut u = slots.clone();
        u.sort_unstable();
        u.dedup();
        assert_eq!(u.len(), 32, "distinct rows in a batch");
        online_hits += slots.iter().filter(|&&k| k >= offline).count();
    }
    // Uniform over the whole buffer: the online share is 400 / len.
    let share = online_hits as f64 / (32 * draws) as f64;
    let want = 400.0 / o.buffer.len as f64;
    assert!(
        (share - want).abs() < 0.03,
        "online share {share:.3}, expected {want:.3}"
    );
    assert!(online_hits > 0);
}

#[test]
fn a_run_stopped_or_killed_in_the_online_phase_resumes_bit_for_bit() {
    let d = dir("resume");
    let data = support::task_dataset(&d, Task::Hopper, "hopper-medium-v2.hdf5", 1500);
    let cfg = small_config(&d);
    let full = d.join("full");
    ok(&train(&data, &cfg, &full, &[], &[]));
    let want = checkpoint::load_latest(&full).unwrap();

    let same_as_full = |run: &Path| {
        let got = checkpoint::load_latest(run).unwrap();
        assert_eq!(got.agent, want.agent);
        assert_eq!(got.online_rows, want.online_rows);
        let (mut a, mut b) = (
            got.state.online.unwrap(),
            want.state.online.clone().unwrap(),
        );
        a.wall_s = 0.0;
        b.wall_s = 0.0;
        assert_eq!(a, b);
        for f in [
            "metrics.csv",
            "eval.csv",
            "online.csv",
            "checkpoints/step-0000000300.safetensors",
        ] {
            assert_eq!(
                std::fs::read(run.join(f)).unwrap(),
                std::fs::read(full.join(f)).unwrap(),
                "{f}"
            );
        }
    };
    let resume = |run: &Path| {
        ok(&dac(
            &[
                "train",
                "--resume",
                "--out",
                run.to_str().unwrap(),
                "--threads",
                "1",
            ],
            &[],
        ))
    };

    // Stopped at 250, 130 updates into the online phase: resumes from the
    // step-200 checkpoint (mid-episode, unless an episode ended exactly there).
    let stopped = d.join("stopped");
    let o = train(&data, &cfg, &stopped, &["--halt-at", "250"], &[]);
    assert!(fails(&o).contains("halted at step 250"));
    assert_eq!(checkpoint::latest_step(&stopped).unwrap(), Some(200));
    let mid = checkpoint::load_latest(&stopped).unwrap();
    assert_eq!(mid.online_rows.as_ref().unwrap().pushed, 200 - K);
    assert!(resume(&stopped).contains("resuming"));
    same_as_full(&stopped);

    // Killed while writing the step-300 checkpoint: the step-200 one is
    // kept, and the resumed run redoes steps 201-300 exactly.
    let killed = d.join("killed");
    let o = train(
        &data,
        &cfg,
        &killed,
        &[],
        &[(checkpoint::FAULT_VAR, "300:tensors")],
    );
    assert!(!o.status.success());
    assert_eq!(checkpoint::latest_step(&killed).unwrap(), Some(200));
    resume(&killed);
    same_as_full(&killed);

    // Resuming with another --finetune-at is refused.
    let e = fails(&dac(
        &[
            "train",
            "--resume",
            "--out",
            full.to_str().unwrap(),
            "--finetune-at",
            "50",
        ],
        &[],
    ));
    assert!(e.contains("--finetune-at differs"), "{e}");
}

#[test]
fn a_restored_mujoco_snapshot_continues_the_episode_exactly() {
    for task in [Task::Hopper, Task::Walker2d, Task::Halfcheetah] {
        let mut rng = Rng::new(11);
        let mut a = make_env(task).unwrap();
        a.reset(3);
        let act = |rng: &mut Rng, n: usize| -> Vec<f64> {
            (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect()
        };
        // Small actions, so the hopper is still up after 15 steps.
        for _ in 0..15 {
            let x: Vec<f64> = act(&mut rng, a.act_dim()).iter().map(|v| 0.1 * v).collect();
            assert!(!a.step(&x).unwrap().done());
        }
        let snap = a.snapshot();
        let mut b = make_env(task).unwrap();
        b.restore(&snap).unwrap();
        assert_eq!(b.elapsed_steps(), 15);
        assert_eq!(b.observation(), a.observation());
        for k in 0..200 {
            let x = act(&mut rng, a.act_dim());
            let (sa, sb) = (a.step(&x), b.step(&x));
            match (sa, sb) {
                (Ok(sa), Ok(sb)) => {
                    assert_eq!(sa, sb, "{task} step {k}");
                    assert_eq!(a.qpos(), b.qpos());
                    assert_eq!(a.qvel(), b.qvel());
                    if sa.done() {
                        assert_eq!(a.reset(k), b.reset(k));
                    }
                }
                (sa, sb) => panic!("{task}: {sa:?} vs {sb:?}"),
            }
        }
        // A snapshot of another task does not fit.
        let other = if task == Task::Hopper {
            Task::Halfcheetah
        } else {
            Task::Hopper
        };
        let mut c = make_env(other).unwrap();
        assert!(c.restore(&snap).is_err());
    }
}

#[test]
fn bad_finetune_options_fail_with_one_line() {
    let d = dir("bad");
    let data = support::task_dataset(&d, Task::Hopper, "hopper-medium-v2.hdf5", 300);
    let cfg = small_config(&d);
    let base = |out: &str, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--dataset",
            data.to_str().unwrap(),
            "--env",
            "hopper",
            "--config",
            cfg.to_str().unwrap(),
            "--steps",
            "100",
            "--out",
        ];
        let o = d.join(out);
        let o = o.to_str().unwrap().to_string();
        a.push(&o);
        a.extend_from_slice(extra);
        fails(&dac(&a, &[]))
    };
    let e = base("a", &["--finetune-at", "100"]);
    assert!(
        e.contains("--finetune-at 100") && e.contains("never start"),
        "{e}"
    );
    let e = base("b", &["--buffer-size", "1000"]);
    assert!(
        e.contains("--buffer-size") && e.contains("--finetune-at"),
        "{e}"
    );
    let e = base("c", &["--finetune-at", "10", "--buffer-size", "8"]);
    assert!(e.contains("smaller than a batch"), "{e}");
    let e = base("d", &["--finetune-at", "x"]);
    assert!(e.contains("--finetune-at"), "{e}");
}
