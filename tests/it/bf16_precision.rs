//! The `bf16` precision (docs/ALGORITHM.md section 14) at the level of
//! networks, training steps and runs: a layer whose operands are bf16
//! values computes what f32 computes; bf16 steps are deterministic, free of
//! the thread count and resume bit for bit; the fused paths agree with the
//! reference paths; bf16 actually rounds (its steps are near f32's but not
//! equal); the CLI records the setting and refuses to resume with another.
//! The kernel-against-emulation and rounding tests are `tensor::bf16`'s.

use dac::autograd::Tape;
use dac::dac::config::DacConfig;
use dac::dac::engine::Paths;
use dac::dac::{Agent, StepStats};
use dac::data::Batch;
use dac::nn::{Mlp, ParamSet};
use dac::tensor::bf16::round_bf16;
use dac::tensor::{Precision, Rng, Tensor};

use crate::support::{rel, stats_rel};

fn cfg(precision: Precision) -> DacConfig {
    DacConfig {
        obs_dim: 11,
        act_dim: 3,
        hidden: 64,
        layers: 3,
        ensemble: 4,
        n_q: 10,
        n_a: 10,
        batch_size: 64,
        total_steps: 1000,
        actor_ema_start: 2,
        actor_ema_every: 1,
        precision,
        ..DacConfig::default()
    }
}

fn batch(seed: u64) -> Batch<f32> {
    let mut rng = Rng::new(seed);
    let b = 64;
    Batch {
        s: Tensor::randn(b, 11, &mut rng),
        a: Tensor::rand_uniform(b, 3, -0.95, 0.95, &mut rng),
        r: Tensor::randn(b, 1, &mut rng),
        s2: Tensor::randn(b, 11, &mut rng),
        mask: Tensor::from_fn(b, 1, |i, _| if i % 7 == 0 { 0.0 } else { 1.0 }),
    }
}

fn steps(precision: Precision, threads: usize, n: u64) -> (Vec<StepStats>, Agent<f32>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut agent = Agent::<f32>::new(cfg(precision), 41).unwrap();
        let st = (0..n).map(|k| agent.update(&batch(500 + k))).collect();
        (st, agent)
    })
}

/// A single linear layer whose weights and inputs are bf16 values: the
/// bf16 forward and both gradients equal f32's up to summation order.
#[test]
fn a_layer_of_bf16_values_computes_what_f32_computes() {
    let mut rng = Rng::new(3);
    let mut net = Mlp::<f32>::new(&[37, 29], false, &mut rng);
    for p in net.params_mut() {
        for v in p.data_mut() {
            *v = round_bf16(*v + 0.1);
        }
    }
    let x = Tensor::from_fn(45, 37, |i, j| {
        round_bf16(((i * 37 + j) as f32 * 0.37).sin())
    });
    let run = |precision: Precision| {
        let mut net = net.clone();
        net.precision = precision;
        let y = net.forward(&x);
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), true);
        let (out, vars) = net.forward_tape(&mut tape, xv, true);
        let loss = tape.sum(out);
        let g = tape.backward(loss);
        let grads: Vec<Tensor<f32>> = vars.iter().map(|&v| g.get(v).unwrap().clone()).collect();
        (y, grads, g.get(xv).unwrap().clone())
    };
    let (y32, g32, gx32) = run(Precision::F32);
    let (y16, g16, gx16) = run(Precision::Bf16);
    assert!(
        rel(&y16, &y32) <= 1e-6,
        "forward differs by {:e}",
        rel(&y16, &y32)
    );
    for (a, b) in g16.iter().zip(&g32) {
        assert!(
            rel(a, b) <= 1e-6,
            "a parameter gradient differs by {:e}",
            rel(a, b)
        );
    }
    assert!(
        rel(&gx16, &gx32) <= 1e-6,
        "the input gradient differs by {:e}",
        rel(&gx16, &gx32)
    );
}

/// On operands that are not bf16 values the products round: a layer's
/// output moves by about 2^-9 relative, not by f32's rounding.
#[test]
fn bf16_layers_round_their_operands() {
    let mut rng = Rng::new(5);
    let mut net = Mlp::<f32>::new(&[64, 64, 64], false, &mut rng);
    let x = Tensor::<f32>::randn(50, 64, &mut rng);
    let y32 = net.forward(&x);
    net.precision = Precision::Bf16;
    let y16 = net.forward(&x);
    let e = rel(&y16, &y32);
    assert!((1e-4..2e-2).contains(&e), "bf16 moved the output by {e:e}");
}

#[test]
fn bf16_steps_are_deterministic_thread_count_free_and_resume_bit_exact() {
    let (s1, a1) = steps(Precision::Bf16, 1, 4);
    let (s2, a2) = steps(Precision::Bf16, 2, 4);
    let (s2b, a2b) = steps(Precision::Bf16, 2, 4);
    assert_eq!(s2, s2b, "two bf16 runs with 2 threads differ");
    assert_eq!(a2, a2b);
    assert_eq!(s1, s2, "bf16 with 1 and 2 threads differ");
    assert_eq!(a1, a2);
    // Saved after 2 steps and loaded: the same last 2 steps.
    let (_, mut half) = steps(Precision::Bf16, 2, 2);
    let saved = serde_json::to_string(&half).unwrap();
    let mut resumed: Agent<f32> = serde_json::from_str(&saved).unwrap();
    assert_eq!(resumed, half);
    let tail: Vec<StepStats> = (2..4).map(|k| resumed.update(&batch(500 + k))).collect();
    assert_eq!(tail, s2[2..].to_vec());
    let again: Vec<StepStats> = (2..4).map(|k| half.update(&batch(500 + k))).collect();
    assert_eq!(again, tail);
}

/// bf16 steps stay near f32's (a few 1e-3 relative over four steps, the
/// target actor moving from step 3) and differ from them: the setting
/// reaches the update.
#[test]
fn bf16_steps_track_f32_steps_and_differ_from_them() {
    let (s32, a32) = steps(Precision::F32, 2, 4);
    let (s16, a16) = steps(Precision::Bf16, 2, 4);
    for (k, (a, b)) in s16.iter().zip(&s32).enumerate() {
        let e = stats_rel(a, b, 1e-2);
        assert!(
            e <= 5e-2,
            "step {k}: bf16 statistics differ from f32 by {e:e}\n{a:?}\n{b:?}"
        );
        assert!(
            e >= 1e-6,
            "step {k}: bf16 statistics equal f32's ({e:e}): nothing was rounded"
        );
    }
    // All parameters as one vector, relative L2 (single entries are no
    // measure: Adam moves a weight whose gradient is near 0 by about the
    // learning rate whichever way rounding tips its sign).
    let pa = [a16.actor.params(), a16.critic.params()].concat();
    let pb = [a32.actor.params(), a32.critic.params()].concat();
    let (mut d2, mut n2) = (0.0, 0.0);
    for (x, y) in pa.iter().zip(&pb) {
        for (u, v) in x.data().iter().zip(y.data()) {
            d2 += ((u - v) as f64).powi(2);
            n2 += (*v as f64).powi(2);
        }
    }
    let e = (d2 / n2).sqrt();
    assert!(
        (1e-7..1e-2).contains(&e),
        "parameters after 4 steps differ by {e:e} (relative L2)"
    );
}

/// The fused paths and the reference paths (tape, repeated rows) in bf16:
/// they split the first layer's product differently, so they agree to
/// bf16's rounding, not bit for bit; a path left in f32 or a product
/// garbled would leave that band.
#[test]
fn bf16_fused_paths_agree_with_the_reference_paths() {
    let mut fast = Agent::<f32>::new(cfg(Precision::Bf16), 11).unwrap();
    let mut slow = Agent::<f32>::new(cfg(Precision::Bf16), 11).unwrap();
    slow.engine.paths = Paths::Reference;
    for k in 0..3 {
        let b = batch(700 + k);
        let (sf, ss) = (fast.update(&b), slow.update(&b));
        let e = stats_rel(&sf, &ss, 1e-2);
        assert!(
            e <= 2e-2,
            "step {k}: fused and reference differ by {e:e}\n{sf:?}\n{ss:?}"
        );
    }
    let mut rng = Rng::new(12);
    let states = Tensor::<f32>::randn(9, 11, &mut rng);
    let (mut r1, mut r2) = (Rng::new(13), Rng::new(13));
    let e = rel(&fast.act(&states, &mut r1), &slow.act(&states, &mut r2));
    assert!(e <= 5e-2, "actions differ by {e:e}");
}

/// `precision = "bf16"` from `--config` trains, is recorded in config.toml
/// and the checkpoint, resumes to the same files as one uninterrupted run,
/// and a config.toml edited to f32 is refused.
#[test]
fn a_bf16_run_records_resumes_and_refuses_another_precision() {
    use crate::support::{
        dir, fails, hopper_dataset, train_args, train_halted, train_ok, train_output, train_resumed,
    };
    let d = dir("bf16", "run");
    let data = hopper_dataset(&d, "hopper-random-v2.hdf5");
    let small = "hidden = 32\nlayers = 2\nensemble = 2\nn_q = 2\nn_a = 2\nbatch_size = 32\n\
                 actor_ema_start = 10\n";
    let cfg16 = d.join("bf16.toml");
    std::fs::write(&cfg16, format!("{small}precision = \"bf16\"\n")).unwrap();
    let (straight, halves) = (d.join("straight"), d.join("halves"));
    train_ok(&train_args(&data, &cfg16, &straight, 200, &[]));
    let config = std::fs::read_to_string(straight.join("config.toml")).unwrap();
    assert!(config.contains("precision = \"bf16\""), "{config}");
    let ckpt = std::fs::read_to_string(straight.join("checkpoints/step-0000000200.json")).unwrap();
    assert!(
        ckpt.contains("\"bf16\""),
        "the checkpoint does not record bf16: {ckpt}"
    );
    // Halted after the step-100 checkpoint, then resumed to 200.
    train_halted(&train_args(&data, &cfg16, &halves, 200, &[]), 100);
    train_resumed(&halves);
    for f in [
        "metrics.csv",
        "eval.csv",
        "checkpoints/step-0000000200.safetensors",
    ] {
        let (a, b) = (straight.join(f), halves.join(f));
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{f} differs after the resume"
        );
    }
    // A run's settings cannot change: precision edited in config.toml is
    // refused like any other setting.
    let toml = halves.join("config.toml");
    let text = std::fs::read_to_string(&toml).unwrap();
    std::fs::write(
        &toml,
        text.replace("precision = \"bf16\"", "precision = \"f32\""),
    )
    .unwrap();
    let again: Vec<String> = ["train", "--resume", "--out", halves.to_str().unwrap()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let e = fails(&train_output(&again, &[]));
    assert!(e.contains("do not match their checksum"), "{e}");
}
