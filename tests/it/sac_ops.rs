//! Gradient checks of the tape ops SAC added (relu, tanh, exp, softplus):
//! the tape's gradient of L = sum(R * op(X)), R fixed and random, against
//! central finite differences in f64 (h = 1e-5), relative error below 1e-6
//! (measured as |tape - fd| / max(|tape|, |fd|, 1e-3)); plus the values
//! themselves against the scalar formulas.

use dac::autograd::{Tape, Var, sigmoid, softplus};
use dac::tensor::{Rng, Tensor};

const H: f64 = 1e-5;
const TOL: f64 = 1e-6;

fn loss_and_grad(x: &Tensor<f64>, op: fn(&mut Tape<'_, f64>, Var) -> Var) -> (f64, Tensor<f64>) {
    let mut tape = Tape::new();
    let v = tape.leaf(x.clone(), true);
    let y = op(&mut tape, v);
    let r = Tensor::<f64>::randn(x.rows(), x.cols(), &mut Rng::new(99));
    let rv = tape.leaf(r, false);
    let p = tape.mul(y, rv);
    let l = tape.sum(p);
    let lv = tape.value(l).get(0, 0);
    let mut g = tape.backward(l);
    (lv, g.take(v).expect("a gradient"))
}

fn check(name: &str, x: Tensor<f64>, op: fn(&mut Tape<'_, f64>, Var) -> Var) {
    let (_, g) = loss_and_grad(&x, op);
    let mut worst = 0.0f64;
    for i in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[i] += H;
        let mut xm = x.clone();
        xm.data_mut()[i] -= H;
        let fd = (loss_and_grad(&xp, op).0 - loss_and_grad(&xm, op).0) / (2.0 * H);
        let t = g.data()[i];
        worst = worst.max((t - fd).abs() / t.abs().max(fd.abs()).max(1e-3));
    }
    assert!(worst < TOL, "{name}: worst relative error {worst:e}");
}

/// Entries in [-3, 3], at least 1e-2 away from 0 (relu's kink).
fn inputs(seed: u64) -> Tensor<f64> {
    let mut x = Tensor::<f64>::rand_uniform(5, 4, -3.0, 3.0, &mut Rng::new(seed));
    for v in x.data_mut() {
        if v.abs() < 1e-2 {
            *v = 0.5;
        }
    }
    x
}

#[test]
fn relu_gradient() {
    check("relu", inputs(1), |t, x| t.relu(x));
}

#[test]
fn tanh_gradient() {
    check("tanh", inputs(2), |t, x| t.tanh(x));
}

#[test]
fn exp_gradient() {
    check("exp", inputs(3), |t, x| t.exp(x));
}

#[test]
fn softplus_gradient() {
    check("softplus", inputs(4), |t, x| t.softplus(x));
    // Far in both tails too (where a naive ln(1 + e^x) overflows).
    let far = Tensor::from_row_major(1, 4, &[-40.0, -25.0, 25.0, 40.0]);
    check("softplus tails", far, |t, x| t.softplus(x));
}

#[test]
fn values_match_the_scalar_formulas() {
    let x = Tensor::from_row_major(1, 5, &[-2.0, -0.5, 0.0, 0.7, 800.0]);
    let mut tape = Tape::new();
    let v = tape.leaf(x.clone(), false);
    let ops = [tape.relu(v), tape.tanh(v), tape.exp(v), tape.softplus(v)];
    for j in 0..5 {
        let a: f64 = x.get(0, j);
        assert_eq!(tape.value(ops[0]).get(0, j), a.max(0.0));
        assert_eq!(tape.value(ops[1]).get(0, j), a.tanh());
        assert_eq!(tape.value(ops[2]).get(0, j), a.exp());
        let sp: f64 = tape.value(ops[3]).get(0, j);
        if a < 100.0 {
            assert!(
                (sp - (1.0 + a.exp()).ln()).abs() < 1e-15,
                "softplus({a}) = {sp}"
            );
        } else {
            assert_eq!(sp, a, "softplus(800) must be 800, not infinite");
        }
    }
    assert_eq!(softplus(0.0), std::f64::consts::LN_2);
    assert!((sigmoid(0.3) - 1.0 / (1.0 + (-0.3f64).exp())).abs() < 1e-16);
    assert!((sigmoid(-0.3) - 1.0 / (1.0 + 0.3f64.exp())).abs() < 1e-16);
    assert_eq!(sigmoid(-800.0), 0.0);
}

#[test]
fn relu_passes_no_gradient_below_zero() {
    let x = Tensor::from_row_major(1, 3, &[-1.0, 0.0, 2.0]);
    let mut tape = Tape::new();
    let v = tape.leaf(x, true);
    let y = tape.relu(v);
    let l = tape.sum(y);
    let g = tape.backward(l);
    assert_eq!(g.get(v).unwrap().data(), &[0.0, 0.0, 1.0]);
}
