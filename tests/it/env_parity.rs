//! Parity of the Rust locomotion environments with Gymnasium 1.4.0's v4
//! and v5 environments on the same MuJoCo 3.17.0
//! (tests/python/env_parity.py).
//!
//! Both sides start every episode from the same explicit `(qpos, qvel)`
//! (set after a reset), apply the same 1000 seeded uniform actions in
//! [-1, 1], and start the next episode from the next explicit state when one
//! ends. Observations, rewards, terminated/truncated flags and the simulator
//! state after every step must agree to 1e-9.

use std::path::{Path, PathBuf};
use std::process::Command;

use dac::env::{Env, make_sim_envs};

use dac::task::{EnvVersion, SimSpec, Task};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const N_ACTIONS: usize = 1000;
const TOL: f64 = 1e-9;

fn python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        py.is_file(),
        "{} is missing: run `bash scripts/setup.sh --tests` to create the test venv",
        py.display()
    );
    py
}

fn write_f64(path: &Path, rows: &[Vec<f64>]) {
    let bytes: Vec<u8> = rows
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::write(path, bytes).unwrap();
}

fn read_rows(path: &Path, width: usize) -> Vec<Vec<f64>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        bytes.len() % (8 * width),
        0,
        "{}: ragged rows",
        path.display()
    );
    let vals: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    vals.chunks(width).map(|r| r.to_vec()).collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Runs the same protocol as env_parity.py on the Rust side.
fn run_rust(
    env: &mut dyn Env,
    states: &[Vec<f64>],
    actions: &[Vec<f64>],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let nq = env.qpos().len();
    let mut next = 0;
    let mut starts = Vec::new();
    let mut start = |env: &mut dyn Env, next: &mut usize| {
        env.reset(*next as u64);
        let s = &states[*next];
        *next += 1;
        starts.push(env.set_state(&s[..nq], &s[nq..]).unwrap());
    };
    start(env, &mut next);
    let mut steps = Vec::new();
    for a in actions {
        let st = env.step(a).unwrap();
        let mut row = st.obs.clone();
        row.extend([
            st.reward,
            st.terminated as u8 as f64,
            st.truncated as u8 as f64,
        ]);
        row.extend_from_slice(env.qpos());
        row.extend_from_slice(env.qvel());
        steps.push(row);
        if st.done() {
            start(env, &mut next);
        }
    }
    (starts, steps)
}

fn parity(task: Task, action_bound: f64) {
    parity_in(task, EnvVersion::V4, action_bound);
}

fn parity_in(task: Task, version: EnvVersion, action_bound: f64) {
    let py = python();
    let sim = SimSpec::Locomotion {
        task,
        version,
        max_episode_steps: 1000,
    };
    let mut env = make_sim_envs(&sim, 1, 0).unwrap().pop().unwrap();
    let (obs_dim, act_dim) = (env.obs_dim(), env.act_dim());

    // Explicit episode starts: one per possible episode, drawn by Rust's own
    // reset (seeds unrelated to the ones used while running).
    let states: Vec<Vec<f64>> = (0..=N_ACTIONS)
        .map(|k| {
            env.reset(1_000_000 + k as u64);
            env.qpos().iter().chain(env.qvel()).copied().collect()
        })
        .collect();
    let nq = env.qpos().len();
    let mut rng = Pcg64::seed_from_u64(0xD4C + task as u64);
    let actions: Vec<Vec<f64>> = (0..N_ACTIONS)
        .map(|_| {
            (0..act_dim)
                .map(|_| rng.random_range(-action_bound..action_bound))
                .collect()
        })
        .collect();

    let dir = std::env::temp_dir().join(format!(
        "dac-env-parity-{task}-{version}-{action_bound}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    write_f64(&dir.join("states.f64"), &states);
    write_f64(&dir.join("actions.f64"), &actions);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/env_parity.py");
    // Run in the scratch folder: Python's MuJoCo appends its warnings to
    // MUJOCO_LOG.TXT in the working directory.
    let out = Command::new(&py)
        .arg(&script)
        .arg(task.name())
        .arg(&dir)
        .arg(version.name())
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} failed:\n{}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let width = obs_dim + 3 + states[0].len();
    let py_starts = read_rows(&dir.join("starts.f64"), obs_dim);
    let py_steps = read_rows(&dir.join("steps.f64"), width);
    std::fs::remove_dir_all(&dir).ok();

    let (rs_starts, rs_steps) = run_rust(env.as_mut(), &states, &actions);
    assert_eq!(py_steps.len(), N_ACTIONS);
    assert_eq!(
        rs_starts.len(),
        py_starts.len(),
        "{task}: number of episodes differs"
    );

    let d_start = rs_starts
        .iter()
        .zip(&py_starts)
        .map(|(a, b)| max_abs_diff(a, b))
        .fold(0.0, f64::max);
    let (mut d_obs, mut d_rew, mut d_state) = (0.0f64, 0.0f64, 0.0f64);
    for (t, (r, p)) in rs_steps.iter().zip(&py_steps).enumerate() {
        d_obs = d_obs.max(max_abs_diff(&r[..obs_dim], &p[..obs_dim]));
        d_rew = d_rew.max((r[obs_dim] - p[obs_dim]).abs());
        d_state = d_state.max(max_abs_diff(&r[obs_dim + 3..], &p[obs_dim + 3..]));
        assert_eq!(
            r[obs_dim + 1],
            p[obs_dim + 1],
            "{task} step {t}: terminated differs"
        );
        assert_eq!(
            r[obs_dim + 2],
            p[obs_dim + 2],
            "{task} step {t}: truncated differs"
        );
    }
    let terminations = rs_steps.iter().filter(|r| r[obs_dim + 1] == 1.0).count();
    let truncations: Vec<usize> = (0..N_ACTIONS)
        .filter(|&t| rs_steps[t][obs_dim + 2] == 1.0)
        .collect();
    println!(
        "{task} {version} (actions in +-{action_bound}): {} episodes ({terminations} terminated, truncated at steps {truncations:?}); max |diff|: \
         start obs {d_start:.3e}, obs {d_obs:.3e}, reward {d_rew:.3e}, qpos/qvel {d_state:.3e} (nq {nq})",
        rs_starts.len()
    );
    for (what, d) in [
        ("start obs", d_start),
        ("obs", d_obs),
        ("reward", d_rew),
        ("qpos/qvel", d_state),
    ] {
        assert!(
            d <= TOL,
            "{task} {version}: {what} differ by {d:e} > {TOL:e}"
        );
    }
    match task {
        // Random actions topple hopper and walker2d: resets were exercised.
        Task::Hopper | Task::Walker2d => assert!(
            terminations >= 3,
            "{task}: only {terminations} terminations"
        ),
        // Halfcheetah never terminates: the time limit ends the only episode.
        _ => {
            assert_eq!(terminations, 0);
            assert_eq!(truncations, vec![N_ACTIONS - 1]);
        }
    }
}

#[test]
fn hopper_matches_gymnasium() {
    parity(Task::Hopper, 1.0);
}

#[test]
fn walker2d_matches_gymnasium() {
    parity(Task::Walker2d, 1.0);
}

#[test]
fn halfcheetah_matches_gymnasium() {
    parity(Task::Halfcheetah, 1.0);
}

/// Actions beyond the control range: MuJoCo clamps the controls to [-1, 1]
/// in the physics while the control cost uses the actions as given, on both
/// sides.
#[test]
fn out_of_range_actions_match_gymnasium() {
    parity(Task::Halfcheetah, 1.5);
    parity(Task::Hopper, 1.5);
}

/// Gymnasium's v5 (Minari's `mujoco/*` data): the same cases, among them
/// the falling steps whose reward v5 gives without the healthy bonus.
#[test]
fn v5_environments_match_gymnasium() {
    for task in [Task::Hopper, Task::Walker2d, Task::Halfcheetah] {
        parity_in(task, EnvVersion::V5, 1.0);
    }
    parity_in(Task::Hopper, EnvVersion::V5, 1.5);
}

/// v4 and v5 differ where Gymnasium says they do: the falling step's
/// reward (hopper, walker2d) by the healthy reward, walker2d's dynamics by
/// the new foot friction; halfcheetah not at all.
#[test]
fn v4_and_v5_differ_where_gymnasium_says() {
    let run = |task: Task, version: EnvVersion| {
        let sim = SimSpec::Locomotion {
            task,
            version,
            max_episode_steps: 1000,
        };
        let mut env = make_sim_envs(&sim, 1, 0).unwrap().pop().unwrap();
        let mut rng = Pcg64::seed_from_u64(7);
        // Episodes of small random actions from seeded resets; the first
        // one's rows.
        let mut episodes = Vec::new();
        for seed in 0..20u64 {
            let mut rows = Vec::new();
            env.reset(seed);
            for _ in 0..1000 {
                let a: Vec<f64> = (0..env.act_dim())
                    .map(|_| rng.random_range(-0.5..0.5))
                    .collect();
                let st = env.step(&a).unwrap();
                rows.push((st.obs.clone(), st.reward, st.terminated));
                if st.done() {
                    break;
                }
            }
            episodes.push(rows);
        }
        episodes
    };
    let (h4, h5) = (
        run(Task::Hopper, EnvVersion::V4),
        run(Task::Hopper, EnvVersion::V5),
    );
    let (h4, h5) = (&h4[0], &h5[0]);
    assert_eq!(h4.len(), h5.len());
    let last = h4.len() - 1;
    assert!(h4[last].2 && h5[last].2, "hopper falls");
    for t in 0..last {
        assert_eq!(h4[t], h5[t], "hopper step {t}: the same until it falls");
    }
    assert_eq!(h4[last].0, h5[last].0);
    assert!(
        (h4[last].1 - h5[last].1 - 1.0).abs() < 1e-12,
        "v5 drops the healthy reward"
    );
    let (w4, w5) = (
        run(Task::Walker2d, EnvVersion::V4),
        run(Task::Walker2d, EnvVersion::V5),
    );
    // Observations, not rewards (those differ on the falling steps anyway).
    let differing = w4
        .iter()
        .zip(&w5)
        .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.0 != y.0))
        .count();
    assert!(differing > 0, "walker2d's v5 model changes the dynamics");
    assert_eq!(
        run(Task::Halfcheetah, EnvVersion::V4),
        run(Task::Halfcheetah, EnvVersion::V5)
    );
}
