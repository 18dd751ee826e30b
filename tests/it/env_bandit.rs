//! The 2-D bandit of docs/ALGORITHM.md section 8: reward, noise, one-step episodes.

use dac::env::bandit::{REWARD_CENTRE, true_reward};
use dac::env::make_env;
use dac::task::Task;

#[test]
fn true_reward_is_minus_the_distance_to_the_target() {
    assert_eq!(true_reward(REWARD_CENTRE), 0.0);
    assert_eq!(true_reward([0.4, 0.6]), -1.0);
    // (-0.6, 0.6) to (0.4, -0.4): distance sqrt(2).
    assert!((true_reward([-0.6, 0.6]) + 2f64.sqrt()).abs() < 1e-15);
    assert!((true_reward([0.7, 0.0]) + 0.5).abs() < 1e-15);
}

#[test]
fn every_step_is_terminal_with_noise_of_std_half() {
    let mut env = make_env(Task::Bandit).unwrap();
    assert_eq!((env.obs_dim(), env.act_dim()), (1, 2));
    let a = [-0.2, 0.5];
    let n = 20_000;
    let mut noise = Vec::with_capacity(n);
    for seed in 0..n as u64 {
        assert_eq!(env.reset(seed), vec![0.0]);
        let s = env.step(&a).unwrap();
        assert_eq!(s.obs, vec![0.0]);
        assert!(s.terminated && !s.truncated);
        noise.push(s.reward - true_reward(a));
        // The episode is over after one step.
        assert!(env.step(&a).is_err());
    }
    let mean = noise.iter().sum::<f64>() / n as f64;
    let std = (noise.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    // Standard errors: 0.5 / sqrt(n) = 0.0035 for the mean, about 0.0025 for the std.
    assert!(mean.abs() < 0.015, "noise mean {mean}");
    assert!((std - 0.5).abs() < 0.012, "noise std {std}");
    // Gaussian tails: about 4.55% beyond two standard deviations.
    let tail = noise.iter().filter(|e| e.abs() > 1.0).count() as f64 / n as f64;
    assert!((tail - 0.0455).abs() < 0.006, "tail share {tail}");
}

#[test]
fn the_seed_decides_the_noise() {
    let mut env = make_env(Task::Bandit).unwrap();
    let mut draw = |seed| {
        env.reset(seed);
        env.step(&[0.1, 0.1]).unwrap().reward
    };
    let (a, b, c) = (draw(7), draw(7), draw(8));
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_use_is_an_error() {
    let mut env = make_env(Task::Bandit).unwrap();
    let err = env.step(&[0.0, 0.0]).unwrap_err().to_string();
    assert!(err.contains("reset"), "{err}");
    env.reset(0);
    let err = env.step(&[0.0]).unwrap_err().to_string();
    assert!(
        err.contains("1 entries") && err.contains("takes 2"),
        "{err}"
    );
    let err = env.step(&[0.0, f64::NAN]).unwrap_err().to_string();
    assert!(err.contains("entry 1"), "{err}");
    assert!(env.set_state(&[], &[]).is_err());
    assert!(env.qpos().is_empty() && env.qvel().is_empty());
    assert!(
        make_env(Task::Antmaze)
            .unwrap_err()
            .to_string()
            .contains("antmaze")
    );
}
