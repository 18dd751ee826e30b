//! Shared by the integration tests: small generated D4RL files, tiny
//! network settings and running the `dac` binary.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dac::data::{self, Extras, RawDataset};
use dac::env::make_env;
use dac::task::Task;
use dac::tensor::Rng;

/// A fresh directory `CARGO_TARGET_TMPDIR/<group>/<name>`.
pub fn dir(group: &str, name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// About 1000 transitions of a uniformly random policy in the real hopper,
/// written as the D4RL file `d/file`.
pub fn hopper_dataset(d: &Path, file: &str) -> PathBuf {
    task_dataset(d, Task::Hopper, file, 1000)
}

/// Whole episodes of a uniformly random policy in `task`, at least `rows`
/// transitions, written as the D4RL file `d/file`.
pub fn task_dataset(d: &Path, task: Task, file: &str, rows: usize) -> PathBuf {
    let mut env = make_env(task).unwrap();
    let mut rng = Rng::new(7);
    let (obs_dim, act_dim) = (env.obs_dim(), env.act_dim());
    let mut raw = RawDataset {
        obs_dim,
        act_dim,
        ..Default::default()
    };
    let mut ep = 0;
    while raw.len < rows {
        let mut obs = env.reset(ep);
        ep += 1;
        loop {
            let a: Vec<f64> = (0..act_dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let st = env.step(&a).unwrap();
            raw.observations.extend(obs.iter().map(|&v| v as f32));
            raw.actions.extend(a.iter().map(|&v| v as f32));
            raw.rewards.push(st.reward as f32);
            raw.terminals.push(st.terminated);
            raw.timeouts.push(st.truncated);
            raw.len += 1;
            obs = st.obs.clone();
            if st.done() {
                break;
            }
        }
    }
    let p = d.join(file);
    data::d4rl::write(&p, &raw, &Extras::default()).unwrap();
    p
}

/// `[dac]` lines for tiny networks, so 100 steps take about a second.
pub const SMALL_DAC: &str = "hidden = 16\nlayers = 2\nensemble = 2\nn_q = 2\nn_a = 2\n\
                             batch_size = 16\nactor_ema_start = 10\ndiffusion_steps = 3\n";

/// Runs `dac ARGS` with extra environment variables.
pub fn dac(args: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dac"));
    c.args(args);
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// Bytes as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Asserts success and returns stdout.
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        text(&o.stderr),
        text(&o.stdout)
    );
    text(&o.stdout)
}

/// Asserts failure and returns the error line; there must be exactly one
/// `error:` line and no panic.
pub fn fails(o: &Output) -> String {
    let err = text(&o.stderr);
    assert!(
        !o.status.success(),
        "succeeded:\n{}\n{err}",
        text(&o.stdout)
    );
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    lines[0].to_string()
}

/// The largest relative difference between two steps' statistics, each
/// relative to at least `floor` (statistics that start near 0).
pub fn stats_rel(a: &dac::dac::StepStats, b: &dac::dac::StepStats, floor: f64) -> f64 {
    a.named()
        .iter()
        .zip(b.named())
        .map(|((_, x), (_, y))| (x - y).abs() / y.abs().max(floor))
        .fold(0.0, f64::max)
}

/// The run summary of a folder.
pub fn summary(run: &Path) -> dac::train::Summary {
    serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap()
}

/// max |a - b| / max(max |b|, tiny): the relative error of `a` against the
/// reference `b`, in units of the reference's largest magnitude.
pub fn rel<T: dac::tensor::Float>(a: &dac::tensor::Tensor<T>, b: &dac::tensor::Tensor<T>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let scale = b
        .data()
        .iter()
        .map(|v| v.to_f64().abs())
        .fold(1e-30, f64::max);
    a.data()
        .iter()
        .zip(b.data())
        .map(|(x, y)| (x.to_f64() - y.to_f64()).abs())
        .fold(0.0, f64::max)
        / scale
}

/// The central difference (f(h) - f(-h)) / 2h of `f` at offset 0: `f`
/// takes the offset to apply to the one input being checked.
pub fn central_difference(f: impl Fn(f64) -> f64, h: f64) -> f64 {
    (f(h) - f(-h)) / (2.0 * h)
}

/// Tiny `[dac]` settings for runs of a few hundred steps, written as
/// `d/small.toml`.
pub fn small_config(d: &Path) -> PathBuf {
    let p = d.join("small.toml");
    std::fs::write(
        &p,
        "hidden = 32\nlayers = 2\nensemble = 2\nn_q = 2\nn_a = 2\nbatch_size = 32\nactor_ema_start = 10\n",
    )
    .unwrap();
    p
}

/// `dac train` arguments for a small hopper run of `steps` steps into
/// `out` (evaluation every 100 steps, 2 episodes, seed 3, one thread);
/// `extra` replaces the value of a flag given here and adds the rest.
pub fn train_args(data: &Path, cfg: &Path, out: &Path, steps: u64, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "train",
        "--dataset",
        data.to_str().unwrap(),
        "--env",
        "hopper",
        "--config",
        cfg.to_str().unwrap(),
        "--steps",
        &steps.to_string(),
        "--eval-every",
        "100",
        "--eval-episodes",
        "2",
        "--log-every",
        "50",
        "--seed",
        "3",
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut i = 0;
    while i < extra.len() {
        let flag = extra[i];
        let value = extra.get(i + 1).filter(|v| !v.starts_with("--"));
        match (a.iter().position(|x| x == flag), value) {
            (Some(k), Some(v)) => {
                a[k + 1] = v.to_string();
                i += 2;
            }
            (_, Some(v)) => {
                a.push(flag.to_string());
                a.push(v.to_string());
                i += 2;
            }
            (_, None) => {
                a.push(flag.to_string());
                i += 1;
            }
        }
    }
    a
}

/// The `dac` binary as a command with `args`.
pub fn dac_cmd(args: &[String]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dac"));
    c.args(args);
    c
}

/// `dac train ARGS` with extra environment variables.
pub fn train_output(args: &[String], envs: &[(&str, &str)]) -> Output {
    let mut c = dac_cmd(args);
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// `dac train ARGS`, which must succeed; its stdout.
pub fn train_ok(args: &[String]) -> String {
    ok(&train_output(args, &[]))
}

/// `dac train ARGS --halt-at K`, which must stop there as if killed.
pub fn train_halted(args: &[String], k: u64) {
    let mut a = args.to_vec();
    a.extend(["--halt-at".to_string(), k.to_string()]);
    let e = fails(&train_output(&a, &[]));
    assert!(e.contains(&format!("halted at step {k}")), "{e}");
}

/// `dac train --resume --out OUT --threads 1`, which must succeed.
pub fn train_resumed(out: &Path) -> String {
    let a: Vec<String> = [
        "train",
        "--resume",
        "--out",
        &out.display().to_string(),
        "--threads",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    train_ok(&a)
}

/// Writes `d/plan.toml`: output root `out`, the one dataset `data`, then
/// `keys` (TOML lines) and, when given, `[dac]` with `dac_keys`.
pub fn write_plan(
    d: &Path,
    out: &Path,
    data: &Path,
    keys: &str,
    dac_keys: Option<&str>,
) -> PathBuf {
    let plan = d.join("plan.toml");
    let mut text = format!(
        "out = \"{}\"\ndatasets = [\"{}\"]\n{keys}",
        out.display(),
        data.display()
    );
    if let Some(k) = dac_keys {
        text.push_str(&format!("[dac]\n{k}"));
    }
    std::fs::write(&plan, text).unwrap();
    plan
}
