//! The evaluation protocol: lockstep evaluation equals one-by-one
//! evaluation with the same seeds, actions are clipped, statistics and
//! normalised scores are those of the returns, and checkpoints round-trip
//! the agent exactly.

use dac::dac::policy::Acting;
use dac::dac::{Agent, DacConfig};
use dac::env::make_envs;
use dac::task::Task;
use dac::tensor::{Rng, Tensor};
use dac::train::checkpoint::{tensors_from_bytes, tensors_to_bytes};
use dac::train::eval::{Episode, EvalStats, act_per_episode, policy_rng};
use dac::train::{eval_seeds, evaluate};

/// A hopper-sized agent with small networks, trained a few steps on random
/// data so its weights are not at their initial values.
fn agent(n_a: usize, act_temperature: f64, seed: u64) -> Agent<f32> {
    let cfg = DacConfig {
        obs_dim: 11,
        act_dim: 3,
        hidden: 32,
        ensemble: 2,
        n_q: 2,
        n_a,
        act_temperature,
        batch_size: 16,
        total_steps: 20,
        ..DacConfig::default()
    };
    let mut a = Agent::<f32>::new(cfg, seed).unwrap();
    let mut rng = Rng::new(seed + 1);
    for _ in 0..5 {
        let b = dac::data::Batch {
            s: Tensor::randn(16, 11, &mut rng),
            a: Tensor::rand_uniform(16, 3, -1.0, 1.0, &mut rng),
            r: Tensor::randn(16, 1, &mut rng),
            s2: Tensor::randn(16, 11, &mut rng),
            mask: Tensor::full(16, 1, 1.0),
        };
        assert!(a.update(&b).all_finite());
    }
    a
}

#[test]
fn batched_action_rows_do_not_depend_on_the_other_rows() {
    let a = agent(10, 0.0, 3);
    let mut rng = Rng::new(9);
    let states = Tensor::<f32>::randn(7, 11, &mut rng);
    let seeds: Vec<u64> = (0..7).map(|i| 100 + i).collect();
    let mut rngs: Vec<Rng> = seeds.iter().map(|&s| policy_rng(s)).collect();
    let all = act_per_episode(&Acting::of(&a), &states, &mut rngs);
    for i in 0..7 {
        let mut one = vec![policy_rng(seeds[i])];
        let row = act_per_episode(&Acting::of(&a), &states.rows_range(i, i + 1), &mut one);
        for j in 0..3 {
            assert_eq!(
                all.get(i, j).to_bits(),
                row.get(0, j).to_bits(),
                "row {i} col {j}"
            );
        }
        // Each generator advanced exactly as the single-row call's did.
        assert_eq!(rngs[i], one[0], "row {i}");
    }
    // Different seeds give different noise, so different actions.
    assert_ne!(all.get(0, 0), all.get(1, 0));
}

fn lockstep_equals_one_by_one_for(n_a: usize, temp: f64) {
    let a = agent(n_a, temp, 5);
    let seeds = eval_seeds(0, 1000, 6);
    let mut envs = make_envs(Task::Hopper, 6).unwrap();
    let lock = evaluate(&a, &mut envs, &seeds).unwrap();
    assert_eq!(lock.episodes.len(), 6);
    let mut single = make_envs(Task::Hopper, 1).unwrap();
    for (i, &s) in seeds.iter().enumerate() {
        let one = evaluate(&a, &mut single, &[s]).unwrap();
        assert_eq!(one.episodes[0], lock.episodes[i], "episode {i}");
    }
    // The episodes are not all alike (the seeds matter) and ended on their own
    // or at the limit.
    let lens: Vec<usize> = lock.episodes.iter().map(|e| e.length).collect();
    assert!(
        lock.episodes.iter().any(|e| e.ret != lock.episodes[0].ret),
        "{lens:?}"
    );
    assert!(lens.iter().all(|&l| (1..=1000).contains(&l)));
    // Run again: same result (determinism), in a different episode order too.
    let rev: Vec<u64> = seeds.iter().rev().copied().collect();
    let again = evaluate(&a, &mut envs, &rev).unwrap();
    for i in 0..6 {
        assert_eq!(again.episodes[5 - i], lock.episodes[i]);
    }
}

#[test]
fn lockstep_equals_one_by_one() {
    lockstep_equals_one_by_one_for(10, 0.0);
}

#[test]
fn lockstep_equals_one_by_one_with_softmax_choice_and_one_candidate() {
    lockstep_equals_one_by_one_for(4, 1.0);
    lockstep_equals_one_by_one_for(1, 0.0);
}

/// Replays an episode by hand with clipped actions from the same policy
/// stream: the evaluator's return must match, which fails if it does not
/// clip (the control cost uses the action as given).
#[test]
fn actions_are_clipped_before_the_environment() {
    // A large sampler temperature without x0 clipping gives actions beyond [-1, 1].
    let mut a = agent(1, 0.0, 7);
    a.cfg.clip_sample = false;
    a.cfg.temperature = 5.0;
    let seed = 42;
    let mut envs = make_envs(Task::Hopper, 1).unwrap();
    let ev = evaluate(&a, &mut envs, &[seed]).unwrap();
    let mut env = make_envs(Task::Hopper, 1).unwrap().pop().unwrap();
    let mut obs = env.reset(seed);
    let mut rng = policy_rng(seed);
    let (mut ret, mut ret_unclipped_cost, mut outside) = (0.0, 0.0, 0);
    loop {
        let s = Tensor::from_fn(1, 11, |_, j| obs[j] as f32);
        let mut rr = [rng.clone()];
        let act = act_per_episode(&Acting::of(&a), &s, &mut rr);
        rng = rr[0].clone();
        let raw: Vec<f64> = (0..3).map(|j| act.get(0, j) as f64).collect();
        outside += raw.iter().filter(|v| v.abs() > 1.0).count();
        let clipped: Vec<f64> = raw.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
        let st = env.step(&clipped).unwrap();
        ret += st.reward;
        ret_unclipped_cost += st.reward + 1e-3 * clipped.iter().map(|v| v * v).sum::<f64>()
            - 1e-3 * raw.iter().map(|v| v * v).sum::<f64>();
        let done = st.done();
        obs = st.obs;
        if done {
            break;
        }
    }
    assert!(outside > 0, "the test needs out-of-range actions");
    assert_eq!(ev.episodes[0].ret, ret);
    assert_ne!(ev.episodes[0].ret, ret_unclipped_cost);
}

#[test]
fn statistics_and_normalised_scores_of_known_returns() {
    let (lo, hi) = Task::Hopper.ref_returns().unwrap();
    let rets = [lo, hi, 0.5 * (lo + hi), hi];
    let eps: Vec<Episode> = rets
        .iter()
        .enumerate()
        .map(|(i, &r)| Episode {
            seed: i as u64,
            ret: r,
            length: 10,
            score: Task::Hopper.normalized_score(r),
            success: false,
            tasks_completed: None,
        })
        .collect();
    let s = EvalStats::from_episodes(Task::Hopper, eps).unwrap();
    let mean = rets.iter().sum::<f64>() / 4.0;
    assert!((s.mean - mean).abs() < 1e-9);
    assert_eq!(s.min, lo);
    assert_eq!(s.max, hi);
    // sorted: lo, mid, hi, hi -> median (mid + hi) / 2
    assert!((s.median - 0.5 * (0.5 * (lo + hi) + hi)).abs() < 1e-9);
    let var = rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / 4.0;
    assert!((s.std - var.sqrt()).abs() < 1e-9);
    // scores 0, 100, 50, 100 -> 62.5
    assert!((s.score.unwrap() - 62.5).abs() < 1e-9);
    let per_ep: Vec<f64> = s.episodes.iter().map(|e| e.score.unwrap()).collect();
    assert!((per_ep[0]).abs() < 1e-9 && (per_ep[1] - 100.0).abs() < 1e-9);
    // Odd count: the middle value.
    let three: Vec<Episode> = [3.0, 1.0, 2.0]
        .iter()
        .map(|&r| Episode {
            seed: 0,
            ret: r,
            length: 1,
            score: None,
            success: false,
            tasks_completed: None,
        })
        .collect();
    assert_eq!(s.success_rate, None, "no success rate off antmaze");
    // antmaze: the score is 100 x the success rate, whatever the returns.
    let am: Vec<Episode> = [(0.0, false), (3.0, true), (1.0, true), (0.0, false)]
        .iter()
        .map(|&(r, ok)| Episode {
            seed: 0,
            ret: r,
            length: 5,
            score: dac::train::eval::episode_score(Task::Antmaze, r, ok),
            success: ok,
            tasks_completed: None,
        })
        .collect();
    let a = EvalStats::from_episodes(Task::Antmaze, am).unwrap();
    assert_eq!(a.success_rate, Some(0.5));
    assert_eq!(a.score, Some(50.0));
    assert_eq!(a.tasks_completed, None);
    // The kitchen: the score of the mean return (0 / 4 references), the
    // all-tasks success rate and the mean number of tasks done.
    let ki: Vec<Episode> = [
        (1.0, 1, false),
        (4.0, 4, true),
        (2.0, 2, false),
        (0.0, 0, false),
    ]
    .iter()
    .map(|&(r, t, ok)| Episode {
        seed: 0,
        ret: r,
        length: 280,
        score: Task::Kitchen.normalized_score(r),
        success: ok,
        tasks_completed: Some(t),
    })
    .collect();
    let k = EvalStats::from_episodes(Task::Kitchen, ki).unwrap();
    assert_eq!(k.success_rate, Some(0.25));
    assert_eq!(k.tasks_completed, Some(1.75));
    assert_eq!(k.score, Some(43.75));
    assert_eq!(a.episodes[1].score, Some(100.0));
    assert_eq!(
        EvalStats::from_episodes(Task::Hopper, three)
            .unwrap()
            .median,
        2.0
    );
    assert!(EvalStats::from_episodes(Task::Hopper, vec![]).is_err());
}

#[test]
fn eval_seeds_depend_on_run_seed_and_step() {
    let a = eval_seeds(0, 10_000, 10);
    assert_eq!(a, eval_seeds(0, 10_000, 10));
    assert_ne!(a, eval_seeds(1, 10_000, 10));
    assert_ne!(a, eval_seeds(0, 20_000, 10));
    let mut u = a.clone();
    u.sort_unstable();
    u.dedup();
    assert_eq!(u.len(), 10);
}

#[test]
fn checkpoint_tensors_round_trip_the_agent_exactly() {
    let mut cfg_ln = DacConfig {
        obs_dim: 11,
        act_dim: 3,
        hidden: 32,
        ensemble: 3,
        critic_layer_norm: true,
        ..DacConfig::default()
    };
    for ln in [false, true] {
        cfg_ln.critic_layer_norm = ln;
        let a = if ln {
            Agent::<f32>::new(cfg_ln.clone(), 1).unwrap()
        } else {
            agent(10, 0.0, 11)
        };
        let (bytes, hollow) = tensors_to_bytes(&a, None).unwrap();
        assert_ne!(hollow, a);
        let json = serde_json::to_string(&hollow).unwrap();
        assert!(
            json.len() < 20_000,
            "the JSON side holds no weights: {} bytes",
            json.len()
        );
        let mut back: Agent<f32> = serde_json::from_str(&json).unwrap();
        tensors_from_bytes(&mut back, &bytes, std::path::Path::new("x.safetensors")).unwrap();
        assert_eq!(back, a);
        // Named tensors, row-major [rows, cols].
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let w = st.tensor("actor.net.0.w").unwrap();
        assert_eq!(w.shape(), &[11 + 3 + 32, 32]);
        let v = f32::from_le_bytes(w.data()[4..8].try_into().unwrap());
        assert_eq!(v, a.actor.net.layers[0].w.get(0, 1));
        assert!(st.tensor("critic.1.3.b").is_ok());
        assert!(st.tensor("critic_opt.v.0").is_ok());
        assert_eq!(st.tensor("critic.0.norm0.scale").is_ok(), ln);
        // A corrupted file is refused with the tensor named.
        let mut bad = back.clone();
        let (_, mut hollow2) = tensors_to_bytes(&bad, None).unwrap();
        let err = tensors_from_bytes(
            &mut hollow2,
            &bytes[..bytes.len() / 2],
            std::path::Path::new("x.safetensors"),
        );
        assert!(err.is_err());
        bad.eta += 1.0;
        assert_ne!(bad, a);
    }
}
