//! `dac collect` end to end, small: a short Hopper run learns (its best
//! snapshot's deterministic return is far above a uniform-random policy's
//! on the same episode seeds), the four files pass the dataset checks, the
//! stored policy weights reproduce the snapshot's evaluation, a killed and
//! resumed run equals an uninterrupted one, and bad input gets one line.

#![allow(clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dac::collect::{CollectArgs, Outcome, collect, eval_seeds, evaluate};
use dac::data::{self, RawDataset};
use dac::env::{make_env, make_envs};
use dac::nn::Linear;
use dac::nn::{Activation, Mlp};
use dac::sac::nets::GaussianPolicy;
use dac::task::Task;
use dac::tensor::{Rng, Tensor};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-collect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn args(out: &Path) -> CollectArgs {
    CollectArgs {
        flavour: None,
        no_tensorboard: false,
        env: "hopper".into(),
        train_steps: None,
        rows: None,
        seed: Some(0),
        out: Some(out.to_path_buf()),
        threads: dac::runtime::ThreadArgs::new(Some(1)),
        resume: false,
        warmup: None,
        snapshot_every: None,
        checkpoint_every: None,
        eval_episodes: None,
        hidden: None,
        halt_at: None,
    }
}

/// Mean return of uniform-random actions on the given episode seeds.
fn random_policy_return(seeds: &[u64]) -> f64 {
    let mut envs = make_envs(Task::Hopper, seeds.len()).unwrap();
    let mut rng = Rng::new(1234);
    let mut total = 0.0;
    for (env, &s) in envs.iter_mut().zip(seeds) {
        env.reset(s);
        loop {
            let a: Vec<f64> = (0..3).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let st = env.step(&a).unwrap();
            total += st.reward;
            if st.done() {
                break;
            }
        }
    }
    total / seeds.len() as f64
}

fn read_f32(file: &hdf5::File, key: &str) -> (Vec<usize>, Vec<f32>) {
    let ds = file.dataset(key).unwrap_or_else(|e| panic!("{key}: {e}"));
    (ds.shape(), ds.read_raw::<f32>().unwrap())
}

/// The policy stored under `metadata/policy/` (D4RL's layout: weights out x in).
fn stored_policy(path: &Path) -> GaussianPolicy<f32> {
    let f = hdf5::File::open(path).unwrap();
    let mut layers = Vec::new();
    let mut l = 0;
    let to_ours = |shape: &[usize], w: &[f32]| {
        // (out x in) row-major -> our (in x out).
        let (o, i) = (shape[0], shape[1]);
        Tensor::from_fn(i, o, |r, c| w[c * i + r])
    };
    while f.link_exists(&format!("metadata/policy/fc{l}")) {
        let (s, w) = read_f32(&f, &format!("metadata/policy/fc{l}/weight"));
        let (_, b) = read_f32(&f, &format!("metadata/policy/fc{l}/bias"));
        layers.push(Linear {
            w: to_ours(&s, &w),
            b: Tensor::from_row_major(1, b.len(), &b),
        });
        l += 1;
    }
    let (sm, wm) = read_f32(&f, "metadata/policy/last_fc/weight");
    let (_, bm) = read_f32(&f, "metadata/policy/last_fc/bias");
    let (sl, wl) = read_f32(&f, "metadata/policy/last_fc_log_std/weight");
    let (_, bl) = read_f32(&f, "metadata/policy/last_fc_log_std/bias");
    let (wm, wl) = (to_ours(&sm, &wm), to_ours(&sl, &wl));
    layers.push(Linear {
        w: Tensor::hcat(&[&wm, &wl]),
        b: Tensor::from_row_major(1, bm.len() + bl.len(), &[bm, bl].concat()),
    });
    GaussianPolicy {
        net: Mlp {
            layers,
            norms: None,
            activation: Activation::Relu,
            precision: Default::default(),
        },
    }
}

/// qpos/qvel reproduce the observations; episodes end on a terminal state
/// (unhealthy next observation) or at 1000 steps (timeout), or at the
/// file's last row or a row in `cuts` (where medium-expert joins its two
/// parts); next_observations follow within episodes.
fn check_dataset(path: &Path, raw: &RawDataset, cuts: &[usize]) {
    let name = path.display();
    let f = hdf5::File::open(path).unwrap();
    let (qs, qpos) = read_f32(&f, "infos/qpos");
    let (vs, qvel) = read_f32(&f, "infos/qvel");
    assert_eq!(qs, vec![raw.len, 6], "{name}: infos/qpos shape");
    assert_eq!(vs, vec![raw.len, 6], "{name}: infos/qvel shape");
    let next = raw.next_observations.as_ref().expect("next_observations");
    let mut env = make_env(Task::Hopper).unwrap();
    env.reset(0);
    let od = raw.obs_dim;
    let mut ep_len = 0;
    for i in 0..raw.len {
        let q: Vec<f64> = qpos[i * 6..(i + 1) * 6].iter().map(|&v| v as f64).collect();
        let v: Vec<f64> = qvel[i * 6..(i + 1) * 6].iter().map(|&v| v as f64).collect();
        let obs = env.set_state(&q, &v).unwrap();
        for j in 0..od {
            let (a, b) = (obs[j] as f32, raw.observations[i * od + j]);
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                "{name}: row {i} obs {j}: {b} stored, {a} from qpos/qvel"
            );
        }
        ep_len += 1;
        assert!(
            ep_len <= 1000,
            "{name}: an episode runs past 1000 steps at row {i}"
        );
        let s2 = &next[i * od..(i + 1) * od];
        let healthy = s2[0] > 0.7 && s2[1].abs() < 0.2 && s2[1..].iter().all(|x| x.abs() < 10.0);
        if raw.terminals[i] {
            assert!(
                !healthy,
                "{name}: row {i} is terminal but its next state is healthy"
            );
            assert!(
                !raw.timeouts[i],
                "{name}: row {i} both terminal and timeout"
            );
        } else {
            let unhealthy = s2[0] <= 0.7 || s2[1].abs() >= 0.2;
            assert!(!unhealthy, "{name}: row {i}: fell but not marked terminal");
        }
        if raw.timeouts[i] {
            assert!(
                ep_len == 1000 || i + 1 == raw.len || cuts.contains(&i),
                "{name}: row {i}: timeout after {ep_len} steps"
            );
        }
        if ep_len == 1000 {
            assert!(
                raw.timeouts[i] || raw.terminals[i],
                "{name}: row {i}: step 1000 not marked"
            );
        }
        if raw.terminals[i] || raw.timeouts[i] {
            ep_len = 0;
        } else if i + 1 < raw.len {
            assert_eq!(
                s2,
                &raw.observations[(i + 1) * od..(i + 2) * od],
                "{name}: row {i}: next observation is not the next row"
            );
        }
    }
    assert!(
        raw.terminals[raw.len - 1] || raw.timeouts[raw.len - 1],
        "{name}: the last row must end its episode"
    );
    let alg = f.dataset("metadata/algorithm").unwrap();
    let alg: hdf5::types::VarLenUnicode = alg.read_scalar().unwrap();
    assert_eq!(alg.as_str(), "SAC");
}

#[test]
fn a_short_hopper_run_learns_and_writes_valid_datasets() {
    let out = tmp("learn");
    let mut a = args(&out);
    a.train_steps = Some(12_000);
    a.warmup = Some(2_000);
    a.snapshot_every = Some(2_000);
    a.rows = Some(3_000);
    a.hidden = Some(64);
    a.eval_episodes = Some(5);
    let Outcome::Done(report) = collect(&a, false).unwrap() else {
        panic!("not halted")
    };
    let seeds = eval_seeds(0, 5);
    let random = random_policy_return(&seeds);
    let best = report.snapshots[report.chosen.expert].mean_return;
    let rets: Vec<f64> = report.snapshots.iter().map(|s| s.mean_return).collect();
    println!("random policy {random:.1}; snapshots {rets:.1?}");
    assert!(random < 40.0, "random Hopper return {random}");
    assert!(
        best > 150.0 && best > 5.0 * random,
        "SAC's best snapshot returns {best:.1}, random {random:.1}"
    );
    assert_eq!(report.snapshots.len(), 6);
    assert_eq!(
        report.expert_step,
        report.snapshots[report.chosen.expert].step
    );

    let files: Vec<String> = ["medium", "medium-replay", "expert", "medium-expert"]
        .iter()
        .map(|n| format!("hopper-{n}.hdf5"))
        .collect();
    let raws: Vec<RawDataset> = files
        .iter()
        .map(|f| data::load(&out.join(f)).unwrap())
        .collect();
    assert_eq!(raws[0].len, 3_000);
    assert_eq!(raws[1].len as u64, report.medium_step);
    assert_eq!(raws[2].len, 3_000);
    assert_eq!(raws[3].len, 6_000);
    assert_eq!(
        raws[3].observations,
        [raws[0].observations.clone(), raws[2].observations.clone()].concat()
    );
    for (k, (f, r)) in files.iter().zip(&raws).enumerate() {
        let cuts = if k == 3 {
            vec![raws[0].len - 1]
        } else {
            vec![]
        };
        check_dataset(&out.join(f), r, &cuts);
        let (info, _, _) = dac::data::summarize(&out.join(f), Some(Task::Hopper)).unwrap();
        let entry = report.datasets.iter().find(|d| &d.file == f).unwrap();
        assert_eq!(entry.info, info);
    }
    // The stored policy is the snapshot: its deterministic evaluation
    // repeats the recorded returns exactly.
    for (file, idx) in [
        (&files[0], report.chosen.medium),
        (&files[2], report.chosen.expert),
    ] {
        let p = stored_policy(&out.join(file));
        let r = evaluate(Task::Hopper, &p, &seeds).unwrap();
        assert_eq!(r, report.snapshots[idx].returns, "{file}");
    }
    // The replay file is the start of training: uniform random actions first.
    let acts = &raws[1].actions;
    assert!(acts.iter().all(|a| a.abs() <= 1.0));
    let _ = std::fs::remove_dir_all(&out);
}

fn dac_cmd(a: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(a)
        .output()
        .unwrap()
}

fn small_cli(out: &Path) -> Vec<String> {
    [
        "collect",
        "--env",
        "hopper",
        "--train-steps",
        "1500",
        "--warmup",
        "500",
        "--snapshot-every",
        "500",
        "--checkpoint-every",
        "300",
        "--rows",
        "500",
        "--eval-episodes",
        "2",
        "--hidden",
        "16",
        "--threads",
        "2",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

fn run_ok(a: &[String]) -> String {
    let refs: Vec<&str> = a.iter().map(|s| s.as_str()).collect();
    let o = dac_cmd(&refs);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "dac {a:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one() {
    let (a, b) = (tmp("whole"), tmp("resumed"));
    run_ok(&small_cli(&a));
    let mut halted = small_cli(&b);
    halted.extend(["--halt-at".into(), "700".into()]);
    let t = run_ok(&halted);
    assert!(t.contains("halted after the checkpoint"), "{t}");
    assert!(!b.join("collect.json").exists());
    let t = run_ok(&[
        "collect".into(),
        "--env".into(),
        "hopper".into(),
        "--resume".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        b.display().to_string(),
    ]);
    assert!(t.contains("resuming"), "{t}");
    let snaps = |d: &Path| {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("collect.json")).unwrap()).unwrap();
        (v["snapshots"].clone(), v["chosen"].clone())
    };
    assert_eq!(snaps(&a), snaps(&b));
    // The SAC training's TensorBoard view reads as one curve, the same as
    // the uninterrupted run's.
    let (ea, eb) = (
        crate::tensorboard::read(&crate::tensorboard::event_file(&a), &a),
        crate::tensorboard::read(&crate::tensorboard::event_file(&b), &b),
    );
    assert_eq!(ea, eb);
    for tag in [
        "sac/episode_return",
        "sac/critic_loss",
        "snapshot/mean_return",
    ] {
        let rows = &eb[tag];
        assert!(
            !rows.is_empty() && rows.windows(2).all(|w| w[0].0 < w[1].0),
            "{tag}: {rows:?}"
        );
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(b.join("collect.json")).unwrap()).unwrap();
    let means: Vec<f64> = v["snapshots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["mean_return"].as_f64().unwrap() as f32 as f64)
        .collect();
    let logged: Vec<f64> = eb["snapshot/mean_return"].iter().map(|r| r.1).collect();
    assert_eq!(logged, means);
    for n in ["medium", "medium-replay", "expert", "medium-expert"] {
        let f = format!("hopper-{n}.hdf5");
        assert_eq!(
            data::load(&a.join(&f)).unwrap(),
            data::load(&b.join(&f)).unwrap(),
            "{f}"
        );
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

fn err_line(a: &[&str]) -> String {
    let o = dac_cmd(a);
    assert!(!o.status.success(), "dac {a:?} succeeded");
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!e.contains("panicked"), "{e}");
    e
}

#[test]
fn bad_input_is_one_clear_line() {
    let d = tmp("bad");
    let ds = d.display().to_string();
    let e = err_line(&["collect", "--env", "antmaze", "--out", &ds]);
    assert!(e.contains("antmaze"), "{e}");
    let e = err_line(&["collect", "--env", "pong", "--out", &ds]);
    assert!(e.contains("pong"), "{e}");
    let e = err_line(&["collect", "--env", "hopper", "--resume", "--out", &ds]);
    assert!(e.contains("no checkpoint to resume"), "{e}");
    let e = err_line(&[
        "collect",
        "--env",
        "hopper",
        "--train-steps",
        "100",
        "--warmup",
        "100",
        "--out",
        &ds,
    ]);
    assert!(e.contains("--warmup"), "{e}");
    let e = err_line(&["collect", "--env", "hopper", "--rows", "0", "--out", &ds]);
    assert!(e.contains("--rows"), "{e}");
    // A checkpoint that is not one.
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("checkpoint.safetensors"), b"garbage").unwrap();
    let e = err_line(&["collect", "--env", "hopper", "--resume", "--out", &ds]);
    assert!(e.contains("checkpoint"), "{e}");
    let e = err_line(&["collect", "--env", "hopper", "--out", &ds]);
    assert!(e.contains("already holds"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A format-1 collect checkpoint (written before networks carried their
/// activation; tests/fixtures/collect-format1, a finished 300-step run)
/// resumes: its networks are read as ReLU, so the expert rollouts it writes
/// again equal the file the old version wrote.
#[test]
fn a_format_1_checkpoint_resumes_with_relu_networks() {
    let d = tmp("format1");
    let fx = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/collect-format1");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::copy(
        fx.join("checkpoint.safetensors"),
        d.join("checkpoint.safetensors"),
    )
    .unwrap();
    let t = run_ok(&[
        "collect".into(),
        "--env".into(),
        "hopper".into(),
        "--resume".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        d.display().to_string(),
    ]);
    assert!(t.contains("resuming"), "{t}");
    let f = "hopper-expert.hdf5";
    assert_eq!(
        data::load(&d.join(f)).unwrap(),
        data::load(&fx.join(f)).unwrap(),
        "the expert rollouts of the format-1 policies"
    );
    let _ = std::fs::remove_dir_all(&d);
}
