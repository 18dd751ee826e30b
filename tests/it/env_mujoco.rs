//! Locomotion environments on their own: reset noise, observation layout,
//! the 1000-step time limit, determinism and error handling. (Agreement
//! with Gymnasium is tests/env_parity.rs.)

use dac::env::{Env, Locomotion, make_envs};

use dac::task::Task;

const TASKS: [Task; 3] = [Task::Hopper, Task::Walker2d, Task::Halfcheetah];

fn obs_from_state(task: Task, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
    let clip = if task == Task::Halfcheetah {
        f64::INFINITY
    } else {
        10.0
    };
    qpos[1..]
        .iter()
        .copied()
        .chain(qvel.iter().map(|v| v.clamp(-clip, clip)))
        .collect()
}

#[test]
fn reset_noise_stays_in_range_and_varies() {
    for task in TASKS {
        let mut env = Locomotion::new(task).unwrap();
        let init = env.init_qpos().to_vec();
        let c = if task == Task::Halfcheetah { 0.1 } else { 5e-3 };
        let n = 500;
        let mut qpos_dev = Vec::new();
        let mut qvel_dev = Vec::new();
        for seed in 0..n {
            let obs = env.reset(seed);
            assert_eq!(obs, obs_from_state(task, env.qpos(), env.qvel()), "{task}");
            assert_eq!(env.elapsed_steps(), 0);
            for (q, q0) in env.qpos().iter().zip(&init) {
                assert!((q - q0).abs() <= c, "{task}: qpos {q} outside {q0} +- {c}");
                qpos_dev.push(q - q0);
            }
            for &v in env.qvel() {
                if task != Task::Halfcheetah {
                    assert!(v.abs() <= c, "{task}: qvel {v} outside +- {c}");
                }
                qvel_dev.push(v);
            }
        }
        // Uniform on (-c, c): mean 0, std c / sqrt(3), the range nearly filled.
        let stats = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            let s = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
            let (lo, hi) = x
                .iter()
                .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
            (m, s, lo, hi)
        };
        let (m, s, lo, hi) = stats(&qpos_dev);
        assert!(
            m.abs() < 0.05 * c && (s / (c / 3f64.sqrt()) - 1.0).abs() < 0.05,
            "{task}: qpos {m} {s}"
        );
        assert!(
            lo < -0.99 * c && hi > 0.99 * c,
            "{task}: qpos range [{lo}, {hi}]"
        );
        let (m, s, _, hi) = stats(&qvel_dev);
        if task == Task::Halfcheetah {
            // 0.1 * N(0, 1): std 0.1, and values beyond 0.1 occur.
            assert!(
                m.abs() < 0.01 && (s / 0.1 - 1.0).abs() < 0.05,
                "{task}: qvel {m} {s}"
            );
            assert!(hi > 0.2, "{task}: qvel max {hi}");
        } else {
            assert!(
                m.abs() < 0.05 * c && (s / (c / 3f64.sqrt()) - 1.0).abs() < 0.05,
                "{task}: qvel {m} {s}"
            );
        }
        // Same seed, same start; another seed, another start.
        let a = env.reset(3);
        assert_eq!(a, env.reset(3));
        assert_ne!(a, env.reset(4));
    }
}

#[test]
fn observation_layout_and_velocity_clipping() {
    for task in TASKS {
        let mut env = Locomotion::new(task).unwrap();
        env.reset(0);
        let mut qpos = env.init_qpos().to_vec();
        qpos[0] = 3.5; // the x position is not observed
        let qvel: Vec<f64> = (0..env.qvel().len())
            .map(|i| 25.0 * if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let obs = env.set_state(&qpos, &qvel).unwrap();
        assert_eq!(obs.len(), task.obs_dim());
        assert_eq!(obs, obs_from_state(task, &qpos, &qvel), "{task}");
        assert_eq!(env.qpos(), qpos.as_slice());
        assert_eq!(env.qvel(), qvel.as_slice());
        let clipped = obs[qpos.len() - 1..].iter().all(|v| v.abs() == 10.0);
        assert_eq!(clipped, task != Task::Halfcheetah, "{task}");
    }
}

#[test]
fn truncation_at_exactly_1000_steps() {
    for task in TASKS {
        let mut env = Locomotion::new(task).unwrap();
        env.reset(11);
        let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
        let action = vec![0.0; env.act_dim()];
        for t in 1..=1000 {
            if task != Task::Halfcheetah {
                // Hold hopper and walker2d upright: the time limit counts
                // steps, not states.
                env.set_state(&qpos, &qvel).unwrap();
            }
            let s = env.step(&action).unwrap();
            assert!(!s.terminated, "{task}: terminated at step {t}");
            assert_eq!(s.truncated, t == 1000, "{task}: step {t}");
            assert_eq!(env.elapsed_steps(), t);
        }
        let err = env.step(&action).unwrap_err().to_string();
        assert!(err.contains("call reset"), "{err}");
        env.reset(12);
        assert_eq!(env.elapsed_steps(), 0);
        assert!(env.step(&action).is_ok());
    }
}

#[test]
fn hopper_terminates_when_it_falls_and_rewards_follow_the_definition() {
    let mut env = Locomotion::new(Task::Hopper).unwrap();
    env.reset(0);
    let mut qpos = env.init_qpos().to_vec();
    let qvel = vec![0.0; env.qvel().len()];
    // Torso tilted past 0.2 rad: unhealthy after the step.
    qpos[2] = 0.5;
    env.set_state(&qpos, &qvel).unwrap();
    let x0 = env.qpos()[0];
    let a = [0.5, -0.25, 1.0];
    let s = env.step(&a).unwrap();
    assert!(s.terminated && !s.truncated);
    // reward = x velocity + 1 (healthy bonus, paid on the terminal step too)
    //          - 1e-3 * |a|^2
    let xv = (env.qpos()[0] - x0) / env.dt();
    let expect = (xv + 1.0) - 1e-3 * (0.25 + 0.0625 + 1.0);
    assert_eq!(s.reward, expect);
    assert_eq!(env.dt(), 0.002 * 4.0);
    assert!(env.step(&a).is_err());
}

#[test]
fn lockstep_copies_are_independent_and_deterministic() {
    let mut envs = make_envs(Task::Walker2d, 3).unwrap();
    let starts: Vec<Vec<f64>> = envs
        .iter_mut()
        .enumerate()
        .map(|(i, e)| e.reset(i as u64))
        .collect();
    assert_ne!(starts[0], starts[1]);
    let action = [0.3, -0.2, 0.1, -0.4, 0.5, 0.0];
    let mut single = Locomotion::new(Task::Walker2d).unwrap();
    single.reset(1);
    for _ in 0..20 {
        let steps: Vec<_> = envs.iter_mut().map(|e| e.step(&action).unwrap()).collect();
        // Environment 1 equals a lone environment with the same seed.
        assert_eq!(steps[1], single.step(&action).unwrap());
        if steps.iter().any(|s| s.done()) {
            break;
        }
    }
}

#[test]
fn bad_input_is_an_error() {
    let mut env = Locomotion::new(Task::Halfcheetah).unwrap();
    let err = env.step(&[0.0; 6]).unwrap_err().to_string();
    assert!(err.contains("reset"), "{err}");
    env.reset(0);
    let err = env.step(&[0.0; 3]).unwrap_err().to_string();
    assert!(
        err.contains("3 entries") && err.contains("takes 6"),
        "{err}"
    );
    assert!(env.step(&[0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0]).is_err());
    let err = env.set_state(&[0.0; 9], &[0.0; 8]).unwrap_err().to_string();
    assert!(err.contains("qvel of 8"), "{err}");
    assert!(env.set_state(&[f64::NAN; 9], &[0.0; 9]).is_err());
}

/// gymnasium-robotics 1.4.2's Adroit pen and Franka kitchen models, which
/// `scripts/setup.sh` takes out of its wheel (issue 23), compile in MuJoCo
/// 3.17 with the sizes docs/ALGORITHM.md section 12 relies on: pen nq = nv = 30, nu = 24, one
/// mocap body, dt 0.002; kitchen nq 30, nv 29, nu 9, 5 equality
/// constraints, dt 0.002.
#[test]
fn the_adroit_pen_and_franka_kitchen_models_compile() {
    let root = dac::env::mujoco_assets_dir().join("gymnasium_robotics");
    for (file, nq, nv, nu, nmocap, neq) in [
        ("adroit_hand/adroit_pen.xml", 30, 30, 24, 1, None),
        (
            "kitchen_franka/kitchen_assets/kitchen_env_model.xml",
            30,
            29,
            9,
            0,
            Some(5),
        ),
    ] {
        let path = root.join(file);
        let m = mujoco_rs::prelude::MjModel::from_xml(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let f = m.ffi();
        assert_eq!((f.nq, f.nv, f.nu), (nq, nv, nu), "{file}: nq, nv, nu");
        if file.starts_with("adroit") {
            assert_eq!(f.nmocap, nmocap, "{file}: mocap bodies");
        }
        if let Some(neq) = neq {
            assert_eq!(f.neq, neq, "{file}: equality constraints");
        }
        assert!((f.opt.timestep - 0.002).abs() < 1e-12, "{file}: timestep");
    }
}
