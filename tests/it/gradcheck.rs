//! The gradient-check suite: every tape op and every network's gradients
//! against central finite differences in f64, plus the optimiser pieces
//! against values worked out by hand.
//!
//! Run alone with `cargo test --release --test it gradcheck::`.
//!
//! Method. Each check builds a scalar loss L = sum(R * Y) from the output Y
//! with a fixed random R (so no symmetry hides an error), takes the tape's
//! gradient, and compares every entry with the central difference
//! (L(x + h) - L(x - h)) / 2h, h = 1e-5, in f64.
//!
//! Tolerances. The error measure is |tape - fd| / max(|tape|, |fd|, 1e-3);
//! ops must meet 1e-6 and whole networks 1e-5 (their losses are larger, so the
//! round-off of the difference quotient, ~1e-16 |L| / h, is too). Inputs of
//! ops with kinks (abs, clip) are kept 1e-2 away from the kinks. The f32 vs
//! f64 check asserts agreement to 1e-5 relative (f32 precision after a few
//! hundred accumulated products).

#![allow(
    clippy::cloned_ref_to_slice_refs,
    clippy::type_complexity,
    clippy::needless_range_loop,
    clippy::useless_vec
)]

use dac::autograd::{Tape, Var};
use dac::dac::nets::{FOURIER_DIM, TimeEmbedding, fourier_features};
use dac::nn::optim::{Adam, Schedule, clip_by_global_norm, global_norm, polyak_update};
use dac::nn::{EnsembleMlp, Linear, Mlp, ParamSet, xavier_bound};
use dac::tensor::{Float, Rng, Tensor, mish_grad_scalar, mish_scalar};

const H: f64 = 1e-5;
const OP_TOL: f64 = 1e-6;
const NET_TOL: f64 = 1e-5;

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-3)
}

/// Builds `f` on a fresh tape whose leaves are `inputs` (all needing a
/// gradient) and returns `sum(R * output)` together with the tape gradient.
fn check_op(
    name: &str,
    inputs: &[Tensor<f64>],
    tol: f64,
    f: &dyn for<'a> Fn(&mut Tape<'a, f64>, &[Var]) -> Var,
) {
    let eval = |xs: &[Tensor<f64>], want_grad: bool| -> (f64, Vec<Option<Tensor<f64>>>) {
        let mut tape = Tape::new();
        let vars: Vec<Var> = xs.iter().map(|x| tape.leaf(x.clone(), want_grad)).collect();
        let y = f(&mut tape, &vars);
        let yv = tape.value(y).clone();
        let mut rng = Rng::new(999);
        let r = Tensor::<f64>::randn(yv.rows(), yv.cols(), &mut rng);
        let rv = tape.leaf(r, false);
        let prod = tape.mul(y, rv);
        let loss = tape.sum(prod);
        let l = tape.value(loss).get(0, 0);
        if !want_grad {
            return (l, vec![]);
        }
        let mut g = tape.backward(loss);
        (l, vars.iter().map(|&v| g.take(v)).collect())
    };
    let (_, grads) = eval(inputs, true);
    let mut worst = 0.0f64;
    for (k, x) in inputs.iter().enumerate() {
        let g = grads[k]
            .as_ref()
            .unwrap_or_else(|| panic!("{name}: no gradient for input {k}"));
        assert_eq!(g.shape(), x.shape(), "{name}: gradient shape of input {k}");
        for idx in 0..x.len() {
            let mut xs: Vec<Tensor<f64>> = inputs.to_vec();
            xs[k].data_mut()[idx] += H;
            let (lp, _) = eval(&xs, false);
            xs[k].data_mut()[idx] -= 2.0 * H;
            let (lm, _) = eval(&xs, false);
            let fd = (lp - lm) / (2.0 * H);
            let e = rel_err(g.data()[idx], fd);
            worst = worst.max(e);
            assert!(
                e < tol,
                "{name}: input {k} entry {idx}: tape {} vs fd {fd} (rel err {e:e})",
                g.data()[idx]
            );
        }
    }
    eprintln!("{name}: worst relative error {worst:.2e}");
}

fn randn(r: usize, c: usize, seed: u64) -> Tensor<f64> {
    Tensor::randn(r, c, &mut Rng::new(seed))
}

/// Normal draws pushed at least `gap` away from every point in `kinks`.
fn away_from(r: usize, c: usize, seed: u64, kinks: &[f64], gap: f64) -> Tensor<f64> {
    let mut t = randn(r, c, seed);
    for x in t.data_mut() {
        for &k in kinks {
            if (*x - k).abs() < gap {
                *x = k + if *x >= k { gap } else { -gap } * 2.0;
            }
        }
    }
    t
}

#[test]
fn op_matmul_all_transposed_forms() {
    let (m, k, n) = (7, 5, 3);
    for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
        let a = if ta { randn(k, m, 1) } else { randn(m, k, 1) };
        let b = if tb { randn(n, k, 2) } else { randn(k, n, 2) };
        check_op(
            &format!("matmul ta={ta} tb={tb}"),
            &[a, b],
            OP_TOL,
            &|t, v| t.matmul_t(v[0], ta, v[1], tb),
        );
    }
}

#[test]
fn op_elementwise_binary() {
    let a = randn(7, 5, 3);
    let b = randn(7, 5, 4);
    check_op("add", &[a.clone(), b.clone()], OP_TOL, &|t, v| {
        t.add(v[0], v[1])
    });
    check_op("sub", &[a.clone(), b.clone()], OP_TOL, &|t, v| {
        t.sub(v[0], v[1])
    });
    check_op("mul", &[a.clone(), b.clone()], OP_TOL, &|t, v| {
        t.mul(v[0], v[1])
    });
    // The same input on both sides: gradients from both paths accumulate.
    check_op("mul(x, x)", &[a], OP_TOL, &|t, v| t.mul(v[0], v[0]));
}

#[test]
fn op_bias_and_column_scale() {
    let x = randn(9, 5, 5);
    let b = randn(1, 5, 6);
    check_op("bias_add", &[x.clone(), b.clone()], OP_TOL, &|t, v| {
        t.bias_add(v[0], v[1])
    });
    check_op("scale_cols", &[x, b], OP_TOL, &|t, v| {
        t.scale_cols(v[0], v[1])
    });
}

#[test]
fn op_unary() {
    let mut x = randn(11, 3, 7);
    x.scale_inplace(3.0); // cover Mish's tails too
    check_op("mish", &[x], OP_TOL, &|t, v| t.mish(v[0]));
    let x = away_from(11, 3, 8, &[0.0], 1e-2);
    check_op("abs", &[x.clone()], OP_TOL, &|t, v| t.abs(v[0]));
    check_op("square", &[x.clone()], OP_TOL, &|t, v| t.square(v[0]));
    check_op("scale", &[x], OP_TOL, &|t, v| t.scale(v[0], -2.5));
    let x = away_from(11, 3, 9, &[-0.7, 0.4], 1e-2);
    check_op("clip", &[x], OP_TOL, &|t, v| t.clip(v[0], -0.7, 0.4));
    let x = randn(6, 9, 10);
    check_op("layer_norm", &[x], OP_TOL, &|t, v| t.layer_norm(v[0], 1e-6));
}

#[test]
fn op_structure() {
    let a = randn(5, 3, 11);
    let b = randn(5, 1, 12);
    let c = randn(5, 4, 13);
    check_op("concat", &[a, b, c], OP_TOL, &|t, v| {
        t.concat(&[v[0], v[1], v[2]])
    });
    let x = randn(5, 7, 14);
    check_op("slice_cols", &[x], OP_TOL, &|t, v| t.slice_cols(v[0], 2, 5));
}

#[test]
fn op_reductions() {
    let x = randn(7, 5, 15);
    check_op("sum", &[x.clone()], OP_TOL, &|t, v| t.sum(v[0]));
    check_op("mean", &[x.clone()], OP_TOL, &|t, v| t.mean(v[0]));
    check_op("sum_rows", &[x.clone()], OP_TOL, &|t, v| t.sum_rows(v[0]));
    check_op("mean_rows", &[x], OP_TOL, &|t, v| t.mean_rows(v[0]));
}

#[test]
fn op_stop_grad_blocks_the_gradient() {
    // f = sum(x * stop_grad(x)): the true derivative is 2x, the tape's must be x.
    let x = randn(4, 3, 16);
    let mut tape = Tape::new();
    let v = tape.leaf(x.clone(), true);
    let s = tape.stop_grad(v);
    assert!(!tape.needs_grad(s));
    let p = tape.mul(v, s);
    let l = tape.sum(p);
    let g = tape.backward(l);
    assert!(g.get(v).unwrap().max_abs_diff(&x) < 1e-15);
    // And a loss that only depends on x through stop_grad has no gradient.
    let mut tape = Tape::new();
    let v = tape.leaf(x, true);
    let s = tape.stop_grad(v);
    let l = tape.sum(s);
    let g = tape.backward(l);
    assert!(g.get(v).is_none());
}

/// Checks all parameter gradients and the input gradient of a network
/// given as `build(tape, input, params_need_grad) -> (output, param vars)`.
fn check_network<N: ParamSet<f64> + Clone>(
    name: &str,
    net: &N,
    x: &Tensor<f64>,
    build: &dyn for<'a> Fn(&'a N, &mut Tape<'a, f64>, Var) -> (Var, Vec<Var>),
) {
    let r = {
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), false);
        let (y, _) = build(net, &mut tape, xv);
        let s = tape.value(y).shape();
        Tensor::<f64>::randn(s.0, s.1, &mut Rng::new(4242))
    };
    let loss_of = |net: &N, x: &Tensor<f64>| -> f64 {
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), false);
        let (y, _) = build(net, &mut tape, xv);
        let yv = tape.value(y);
        yv.data().iter().zip(r.data()).map(|(a, b)| a * b).sum()
    };
    let mut tape = Tape::new();
    let xv = tape.leaf(x.clone(), true);
    let (y, pvars) = build(net, &mut tape, xv);
    let rv = tape.leaf(r.clone(), false);
    let p = tape.mul(y, rv);
    let loss = tape.sum(p);
    let mut grads = tape.backward(loss);
    let gx = grads.take(xv).expect("input gradient");
    let gp = grads.take_or_zeros(&pvars, &net.shapes());
    assert_eq!(
        gp.len(),
        net.params().len(),
        "{name}: one gradient per parameter"
    );

    let mut worst = 0.0f64;
    // Input gradient.
    for idx in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[idx] += H;
        let lp = loss_of(net, &xp);
        xp.data_mut()[idx] -= 2.0 * H;
        let lm = loss_of(net, &xp);
        let fd = (lp - lm) / (2.0 * H);
        let e = rel_err(gx.data()[idx], fd);
        worst = worst.max(e);
        assert!(
            e < NET_TOL,
            "{name}: input entry {idx}: {} vs {fd}",
            gx.data()[idx]
        );
    }
    // Parameter gradients: every entry of small tensors, a strided sample of big ones.
    let nparams = net.params().len();
    for k in 0..nparams {
        let len = net.params()[k].len();
        let stride = (len / 40).max(1);
        for idx in (0..len).step_by(stride) {
            let mut np = net.clone();
            np.params_mut()[k].data_mut()[idx] += H;
            let lp = loss_of(&np, x);
            np.params_mut()[k].data_mut()[idx] -= 2.0 * H;
            let lm = loss_of(&np, x);
            let fd = (lp - lm) / (2.0 * H);
            let e = rel_err(gp[k].data()[idx], fd);
            worst = worst.max(e);
            assert!(
                e < NET_TOL,
                "{name}: param {k} entry {idx}: {} vs {fd}",
                gp[k].data()[idx]
            );
        }
    }
    eprintln!("{name}: worst relative error {worst:.2e}");
}

/// Randomises biases (zero at init, which would hide bias-gradient errors
/// behind symmetric activations) and LayerNorm affines.
fn perturb<N: ParamSet<f64>>(net: &mut N, seed: u64) {
    let mut rng = Rng::new(seed);
    for p in net.params_mut() {
        for x in p.data_mut() {
            *x += 0.3 * rng.normal();
        }
    }
}

#[test]
fn network_mlp_with_and_without_layer_norm() {
    for ln in [false, true] {
        let mut net = Mlp::<f64>::new(&[5, 9, 7, 3], ln, &mut Rng::new(20));
        perturb(&mut net, 21);
        let x = randn(6, 5, 22);
        check_network(&format!("mlp layer_norm={ln}"), &net, &x, &|n, t, xv| {
            n.forward_tape(t, xv, true)
        });
    }
}

#[test]
fn network_ensemble_mean() {
    let mut ens = EnsembleMlp::<f64>::new(3, &[4, 8, 8, 1], false, &mut Rng::new(23));
    perturb(&mut ens, 24);
    let x = randn(5, 4, 25);
    check_network("ensemble mean", &ens, &x, &|n, t, xv| {
        let (outs, vars) = n.forward_tape(t, xv, true);
        let mut acc = outs[0];
        for &o in &outs[1..] {
            acc = t.add(acc, o);
        }
        (t.scale(acc, 1.0 / outs.len() as f64), vars)
    });
}

/// The actor's shape: eps(s, x_t, t) = MLP(concat[s, x_t, emb(t)]).
#[derive(Clone)]
struct ActorShaped {
    time: TimeEmbedding<f64>,
    net: Mlp<f64>,
}

impl ParamSet<f64> for ActorShaped {
    fn params(&self) -> Vec<&Tensor<f64>> {
        let mut p = self.time.params();
        p.extend(self.net.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<f64>> {
        let mut p = self.time.params_mut();
        p.extend(self.net.params_mut());
        p
    }
}

#[test]
fn network_actor_shaped() {
    let (obs, act, b) = (3, 2, 5);
    let mut rng = Rng::new(26);
    let mut net = ActorShaped {
        time: TimeEmbedding::new(&mut rng),
        net: Mlp::new(&[obs + act + 32, 16, 16, act], false, &mut rng),
    };
    perturb(&mut net, 27);
    let t: Vec<f64> = (0..b).map(|i| (1 + i % 5) as f64).collect();
    let s = randn(b, obs, 28);
    let feats = fourier_features::<f64>(&t);
    // The checked input is x_t; s and the Fourier features are constants.
    let x = randn(b, act, 29);
    check_network("actor-shaped", &net, &x, &|n, tape, xv| {
        let sv = tape.leaf(s.clone(), false);
        let fv = tape.leaf(feats.clone(), false);
        let (emb, mut vars) = n.time.mlp.forward_tape(tape, fv, true);
        let inp = tape.concat(&[sv, xv, emb]);
        let (y, v2) = n.net.forward_tape(tape, inp, true);
        vars.extend(v2);
        (y, vars)
    });
}

#[test]
fn ensemble_input_gradient_is_the_mean_of_members_and_prunes_weights() {
    let h = 4;
    let mut ens = EnsembleMlp::<f64>::new(h, &[6, 10, 10, 10, 1], false, &mut Rng::new(30));
    perturb(&mut ens, 31);
    let x = randn(7, 6, 32);

    // d mean_h Q_h / dx with weights declared as not needing gradients.
    let mut tape = Tape::new();
    let xv = tape.leaf(x.clone(), true);
    let (outs, wvars) = ens.forward_tape(&mut tape, xv, false);
    let mut acc = outs[0];
    for &o in &outs[1..] {
        acc = tape.add(acc, o);
    }
    let q = tape.scale(acc, 1.0 / h as f64);
    let loss = tape.sum(q);
    let g = tape.backward(loss);
    let gx = g.get(xv).unwrap().clone();
    for &w in &wvars {
        assert!(!tape.needs_grad(w));
        assert!(g.get(w).is_none(), "a weight gradient was computed");
    }
    assert_eq!(
        g.stats.matmul_grads_rhs, 0,
        "weight-gradient products were computed"
    );
    assert_eq!(
        g.stats.matmul_grads_lhs,
        h * 4,
        "one input product per layer and member"
    );

    // The same with weights needing gradients does compute them.
    let mut tape2 = Tape::new();
    let xv2 = tape2.leaf(x.clone(), true);
    let (outs2, _) = ens.forward_tape(&mut tape2, xv2, true);
    let mut acc2 = outs2[0];
    for &o in &outs2[1..] {
        acc2 = tape2.add(acc2, o);
    }
    let q2 = tape2.scale(acc2, 1.0 / h as f64);
    let l2 = tape2.sum(q2);
    let g2 = tape2.backward(l2);
    assert_eq!(g2.stats.matmul_grads_rhs, h * 4);
    assert!(g2.get(xv2).unwrap().max_abs_diff(&gx) < 1e-14);

    // Each member alone; their input gradients average to the ensemble's.
    let mut mean = Tensor::<f64>::zeros(7, 6);
    for m in &ens.members {
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), true);
        let (y, _) = m.forward_tape(&mut tape, xv, false);
        let l = tape.sum(y);
        let g = tape.backward(l);
        mean.axpy(1.0 / h as f64, g.get(xv).unwrap());
    }
    assert!(mean.max_abs_diff(&gx) < 1e-13, "{}", mean.max_abs_diff(&gx));
}

/// The tape-free backward of `nn::backprop` against central differences
/// (f64) and against the tape (f64 to 1e-12, f32 to 1e-5): every parameter
/// and the input.
#[test]
fn tape_free_backward_matches_finite_differences_and_the_tape() {
    let mut net = Mlp::<f64>::new(&[5, 9, 9, 3], false, &mut Rng::new(40));
    perturb(&mut net, 41);
    let x = randn(7, 5, 42);
    let r = randn(7, 3, 43);
    // L = sum(R * Y): dL/dY = R.
    let loss = |n: &Mlp<f64>, x: &Tensor<f64>| {
        let y = n.forward(x);
        y.data()
            .iter()
            .zip(r.data())
            .map(|(a, b)| a * b)
            .sum::<f64>()
    };
    let mut cache = dac::nn::MlpCache::default();
    net.forward_cached(&x, &mut cache);
    assert!(cache.out.max_abs_diff(&net.forward(&x)) < 1e-13);
    let (grads, gx) = net.backward_cached(&mut cache, &r, true);
    let gx = gx.expect("input gradient asked for");
    for (k, g) in grads.iter().enumerate() {
        for idx in 0..g.len() {
            let mut plus = net.clone();
            plus.params_mut()[k].data_mut()[idx] += H;
            let mut minus = net.clone();
            minus.params_mut()[k].data_mut()[idx] -= H;
            let fd = (loss(&plus, &x) - loss(&minus, &x)) / (2.0 * H);
            let e = rel_err(g.data()[idx], fd);
            assert!(
                e < NET_TOL,
                "param {k}[{idx}]: {} vs {fd} ({e:e})",
                g.data()[idx]
            );
        }
    }
    for idx in 0..x.len() {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp.data_mut()[idx] += H;
        xm.data_mut()[idx] -= H;
        let fd = (loss(&net, &xp) - loss(&net, &xm)) / (2.0 * H);
        let e = rel_err(gx.data()[idx], fd);
        assert!(
            e < NET_TOL,
            "input [{idx}]: {} vs {fd} ({e:e})",
            gx.data()[idx]
        );
    }
    // Against the tape, in f64 and f32.
    fn tape_grads<T: Float>(n: &Mlp<T>, x: &Tensor<T>, r: &Tensor<T>) -> Vec<Tensor<T>> {
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), false);
        let rv = tape.leaf(r.clone(), false);
        let (y, vars) = n.forward_tape(&mut tape, xv, true);
        let p = tape.mul(y, rv);
        let l = tape.sum(p);
        let mut g = tape.backward(l);
        g.take_or_zeros(&vars, &n.shapes())
    }
    fn max_rel<T: Float>(a: &[Tensor<T>], b: &[Tensor<T>]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| {
                let scale = b
                    .data()
                    .iter()
                    .map(|v| v.to_f64().abs())
                    .fold(1e-30, f64::max);
                a.max_abs_diff(b) / scale
            })
            .fold(0.0, f64::max)
    }
    let e = max_rel(&grads, &tape_grads(&net, &x, &r));
    assert!(e < 1e-12, "f64 against the tape: {e:e}");
    let mut net32 = Mlp::<f32>::new(&[5, 9, 9, 3], false, &mut Rng::new(40));
    for (d, s) in net32.params_mut().into_iter().zip(net.params()) {
        *d = s.cast::<f32>();
    }
    let (x32, r32) = (x.cast::<f32>(), r.cast::<f32>());
    let mut c32 = dac::nn::MlpCache::default();
    net32.forward_cached(&x32, &mut c32);
    let (g32, _) = net32.backward_cached(&mut c32, &r32, false);
    let e = max_rel(&g32, &tape_grads(&net32, &x32, &r32));
    assert!(e < 1e-5, "f32 against the tape: {e:e}");
}

#[test]
fn tape_free_forward_equals_tape_forward() {
    for ln in [false, true] {
        let mut net = Mlp::<f64>::new(&[5, 9, 7, 3], ln, &mut Rng::new(33));
        perturb(&mut net, 34);
        let x = randn(13, 5, 35);
        let mut tape = Tape::new();
        let xv = tape.leaf(x.clone(), false);
        let (y, _) = net.forward_tape(&mut tape, xv, false);
        let d = tape.value(y).max_abs_diff(&net.forward(&x));
        assert!(d < 1e-13, "layer_norm={ln}: {d}");
    }
}

#[test]
fn f32_agrees_with_f64_for_the_same_seed() {
    let n64 = Mlp::<f64>::new(&[17, 64, 64, 64, 6], false, &mut Rng::new(36));
    let n32 = Mlp::<f32>::new(&[17, 64, 64, 64, 6], false, &mut Rng::new(36));
    for (a, b) in n64.params().iter().zip(n32.params()) {
        assert!(
            a.cast::<f32>() == *b,
            "same seed gives the same (rounded) weights"
        );
    }
    let x64 = randn(33, 17, 37);
    let x32 = x64.cast::<f32>();
    let mut t64 = Tape::new();
    let xv64 = t64.leaf(x64, true);
    let (y64, p64) = n64.forward_tape(&mut t64, xv64, true);
    let l64 = t64.sum(y64);
    let mut g64 = t64.backward(l64);
    let mut t32 = Tape::new();
    let xv32 = t32.leaf(x32, true);
    let (y32, p32) = n32.forward_tape(&mut t32, xv32, true);
    let l32 = t32.sum(y32);
    let mut g32 = t32.backward(l32);
    let close = |a: &Tensor<f64>, b: &Tensor<f32>, what: &str| {
        let scale = a
            .data()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-3);
        let d = a.max_abs_diff(&b.cast::<f64>()) / scale;
        assert!(d < 1e-5, "{what}: f32 vs f64 relative difference {d:e}");
    };
    close(t64.value(y64), t32.value(y32), "output");
    close(
        &g64.take(xv64).unwrap(),
        &g32.take(xv32).unwrap(),
        "input gradient",
    );
    for (k, (a, b)) in p64.iter().zip(&p32).enumerate() {
        close(
            &g64.take(*a).unwrap(),
            &g32.take(*b).unwrap(),
            &format!("param {k}"),
        );
    }
}

#[test]
fn simd_kernels_match_scalar_reference() {
    for n in [1usize, 7, 8, 9, 31, 64, 100] {
        let x: Vec<f64> = (0..n).map(|i| -30.0 + 60.0 * i as f64 / n as f64).collect();
        let mut y = vec![0.0; n];
        f64::k_mish(&mut y, &x);
        let mut dy = vec![0.0; n];
        f64::k_mish_grad(&mut dy, &x, &vec![1.0; n]);
        for i in 0..n {
            assert!((y[i] - mish_scalar(x[i])).abs() <= 1e-15 * (1.0 + y[i].abs()));
            assert!((dy[i] - mish_grad_scalar(x[i])).abs() <= 1e-14);
            // Against the textbook definition x tanh(ln(1 + e^x)).
            let def = x[i] * (x[i].exp().ln_1p()).tanh();
            assert!(
                (y[i] - def).abs() <= 1e-13 * (1.0 + def.abs()),
                "mish({})",
                x[i]
            );
        }
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let mut y32 = vec![0.0f32; n];
        f32::k_mish(&mut y32, &x32);
        let mut b = x32.clone();
        f32::k_bias_mish(&mut b, 0.0);
        for i in 0..n {
            let r = mish_scalar(x32[i] as f64);
            assert!((y32[i] as f64 - r).abs() <= 2e-6 * (1.0 + r.abs()));
            assert_eq!(b[i], y32[i], "fused bias+mish equals mish");
        }
        let mut c = vec![0.0f32; n];
        f32::k_clip(&mut c, &x32, -1.0, 2.0);
        assert!(c.iter().zip(&x32).all(|(c, x)| *c == x.clamp(-1.0, 2.0)));
        assert!((f32::k_sum(&x32) as f64 - x.iter().sum::<f64>()).abs() < 1e-3);
    }
}

#[test]
fn adam_matches_hand_computed_steps() {
    // lr 0.1 constant, gradients 0.5 then -1.0 on a single parameter at 1.0.
    let adam = Adam::new(Schedule::Constant { lr: 0.1 });
    let mut p = vec![Tensor::<f64>::scalar(1.0)];
    let mut st = adam.init::<f64>(&[(1, 1)]);
    adam.step(&mut st, p.iter_mut().collect(), &[Tensor::scalar(0.5)]);
    // m = 0.05, v = 0.00025, mhat = 0.5, vhat = 0.25 -> step 0.1 * 0.5 / (0.5 + 1e-8)
    let want1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-8);
    assert!((p[0].get(0, 0) - want1).abs() < 1e-15);
    assert!((st.m[0].get(0, 0) - 0.05).abs() < 1e-16);
    assert!((st.v[0].get(0, 0) - 0.00025).abs() < 1e-18);
    adam.step(&mut st, p.iter_mut().collect(), &[Tensor::scalar(-1.0)]);
    // m = 0.9*0.05 - 0.1 = -0.055; v = 0.999*0.00025 + 0.001 = 0.00124975
    // mhat = -0.055 / 0.19; vhat = 0.00124975 / 0.001999
    let want2 = want1 + 0.1 * (0.055 / 0.19) / ((0.00124975f64 / 0.001999).sqrt() + 1e-8);
    assert!(
        (p[0].get(0, 0) - want2).abs() < 1e-12,
        "{} vs {want2}",
        p[0].get(0, 0)
    );
    assert!((want2 - 0.9366103542405654).abs() < 1e-12);
    assert_eq!(st.count, 2);
}

#[test]
fn adam_with_cosine_uses_the_pre_update_count() {
    // With a cosine schedule the first update uses lr(0) = lr0, the second lr(1).
    let sched = Schedule::Cosine {
        lr: 0.1,
        decay_steps: 4,
    };
    let adam = Adam::new(sched);
    let mut p = vec![Tensor::<f64>::scalar(0.0)];
    let mut st = adam.init::<f64>(&[(1, 1)]);
    let lr1 = adam.step(&mut st, p.iter_mut().collect(), &[Tensor::scalar(1.0)]);
    let lr2 = adam.step(&mut st, p.iter_mut().collect(), &[Tensor::scalar(1.0)]);
    assert_eq!(lr1, 0.1);
    assert!((lr2 - 0.1 * 0.8535533905932737).abs() < 1e-15);
}

#[test]
fn cosine_schedule_hand_values() {
    let s = Schedule::Cosine {
        lr: 1.0,
        decay_steps: 4,
    };
    // 0.5 (1 + cos(pi c / 4)) for c = 0, 1, 2, 3, 4 and clamped beyond.
    let want = [1.0, 0.8535533905932737, 0.5, 0.14644660940672627, 0.0, 0.0];
    for (c, w) in [0u64, 1, 2, 3, 4, 10].iter().zip(want) {
        assert!((s.at(*c) - w).abs() < 1e-15, "c={c}: {} vs {w}", s.at(*c));
    }
}

#[test]
fn clipping_by_global_norm() {
    // Norm of (3, 4) across two tensors is 5: clipped to 1 gives (0.6, 0.8).
    let mut g = vec![Tensor::<f64>::scalar(3.0), Tensor::scalar(4.0)];
    let n = clip_by_global_norm(&mut g, 1.0);
    assert_eq!(n, 5.0);
    assert!((g[0].get(0, 0) - 0.6).abs() < 1e-15 && (g[1].get(0, 0) - 0.8).abs() < 1e-15);
    assert!((global_norm(&g) - 1.0).abs() < 1e-15);
    // Below the threshold nothing changes.
    let mut g = vec![Tensor::<f64>::scalar(0.3), Tensor::scalar(0.4)];
    clip_by_global_norm(&mut g, 1.0);
    assert_eq!(g[0].get(0, 0), 0.3);
    assert_eq!(g[1].get(0, 0), 0.4);
}

#[test]
fn polyak_update_hand_values() {
    let online = Tensor::<f64>::from_row_major(1, 2, &[1.0, -2.0]);
    let mut target = Tensor::<f64>::from_row_major(1, 2, &[0.0, 2.0]);
    polyak_update(vec![&mut target], vec![&online], 0.005);
    assert!((target.get(0, 0) - 0.005).abs() < 1e-16);
    assert!((target.get(0, 1) - (0.005 * -2.0 + 0.995 * 2.0)).abs() < 1e-15);
}

#[test]
fn xavier_uniform_bounds_and_zero_bias() {
    let l = Linear::<f64>::new(23, 256, &mut Rng::new(40));
    let a = xavier_bound(23, 256);
    assert!((a - (6.0f64 / 279.0).sqrt()).abs() < 1e-15);
    let w = l.w.data();
    assert!(w.iter().all(|x| x.abs() <= a));
    let max = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(max > 0.99 * a, "draws fill the range");
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    let var = w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / w.len() as f64;
    assert!(mean.abs() < 0.01 * a);
    assert!(
        (var - a * a / 3.0).abs() < 0.05 * a * a / 3.0,
        "uniform variance a^2/3"
    );
    assert!(l.b.data().iter().all(|&b| b == 0.0));
}

#[test]
fn fourier_features_at_known_times() {
    let f = fourier_features::<f64>(&[0.0, 1.0, 2.0]);
    assert_eq!(f.shape(), (3, FOURIER_DIM));
    for k in 0..8 {
        assert_eq!(f.get(0, k), 1.0, "cos(0)");
        assert_eq!(f.get(0, 8 + k), 0.0, "sin(0)");
    }
    // f_0 = 1, f_7 = 10000^-1 = 1e-4, f_1 = 10000^(-1/7) = 0.2682695795279726.
    assert!((f.get(1, 0) - 1f64.cos()).abs() < 1e-15);
    assert!((f.get(1, 8) - 1f64.sin()).abs() < 1e-15);
    assert!((f.get(1, 15) - 1e-4f64.sin()).abs() < 1e-15);
    assert!((f.get(1, 7) - 1e-4f64.cos()).abs() < 1e-15);
    assert!((f.get(2, 1) - 0.8594828841391147).abs() < 1e-14);
    assert!((f.get(2, 9) - 0.5111645252478983).abs() < 1e-14);
}
