//! Every op of the tape: the [`Op`] enum, the forward constructors, and the
//! reverse rule of each (the module docs of `autograd` list the rules).

use faer::{Accum, Par};

use super::tape::{Tape, TapeStats, Var};
use crate::tensor::{Float, Precision, Tensor, product_in};

/// What produced a node.
#[derive(Clone, Debug)]
pub enum Op {
    /// An input or parameter.
    Leaf,
    /// `op(a) op(b)`, with `op` the transpose where the flag is set.
    MatMul {
        a: Var,
        trans_a: bool,
        b: Var,
        trans_b: bool,
        /// The number format of the forward and both backward products.
        precision: Precision,
    },
    /// `a + b`.
    Add(Var, Var),
    /// `a - b`.
    Sub(Var, Var),
    /// `a * b`, elementwise.
    Mul(Var, Var),
    /// `x + 1 b^T`: bias `b` (1 x cols) added to every row.
    BiasAdd { x: Var, bias: Var },
    /// `x diag(g)`: column `j` scaled by `g[j]` (g is 1 x cols).
    ScaleCols { x: Var, g: Var },
    /// Mish, elementwise. When a gradient is needed the forward pass also
    /// keeps mish'(x) (in the node's `aux`), so backward is one product.
    Mish(Var),
    /// Clamp to `[lo, hi]`.
    Clip { x: Var, lo: f64, hi: f64 },
    /// Concatenation along features (columns).
    Concat(Vec<Var>),
    /// The rows stacked `n` times (row `k * rows + i` is row `i`).
    RepeatRows { x: Var, n: usize },
    /// Columns `start..end`.
    SliceCols { x: Var, start: usize, end: usize },
    /// Sum of all entries (1 x 1).
    Sum(Var),
    /// Mean of all entries (1 x 1).
    Mean(Var),
    /// Per-row sum (rows x 1).
    SumRows(Var),
    /// Per-row mean (rows x 1).
    MeanRows(Var),
    /// Elementwise square.
    Square(Var),
    /// Elementwise absolute value.
    Abs(Var),
    /// Multiplication by a constant.
    Scale(Var, f64),
    /// Per-row normalisation to zero mean and unit variance:
    /// `(x - mean) / sqrt(var + eps)`; `inv_std` is kept for backward.
    LayerNorm { x: Var, inv_std: Vec<f64> },
    /// The value of `x`, with no gradient flowing back.
    StopGrad(Var),
    /// `max(x, 0)`, elementwise.
    Relu(Var),
    /// Hyperbolic tangent, elementwise.
    Tanh(Var),
    /// `e^x`, elementwise.
    Exp(Var),
    /// `ln(1 + e^x)`, elementwise (computed as `max(x, 0) + ln(1 + e^-|x|)`).
    Softplus(Var),
}

impl<'a, T: Float> Tape<'a, T> {
    /// `op(a) op(b)`.
    pub fn matmul_t(&mut self, a: Var, trans_a: bool, b: Var, trans_b: bool) -> Var {
        self.matmul_t_in(Precision::F32, a, trans_a, b, trans_b)
    }

    /// [`Tape::matmul_t`] in `precision`, forward and backward.
    pub fn matmul_t_in(
        &mut self,
        precision: Precision,
        a: Var,
        trans_a: bool,
        b: Var,
        trans_b: bool,
    ) -> Var {
        let (av, bv) = (self.value(a), self.value(b));
        let m = if trans_a { av.cols() } else { av.rows() };
        let n = if trans_b { bv.rows() } else { bv.cols() };
        let mut out = Tensor::zeros(m, n);
        product_in(
            precision,
            out.as_mat_mut(),
            Accum::Replace,
            view(av, trans_a),
            view(bv, trans_b),
            Par::Seq,
        );
        let ng = self.ng(a) || self.ng(b);
        self.push(
            Op::MatMul {
                a,
                trans_a,
                b,
                trans_b,
                precision,
            },
            out,
            ng,
        )
    }

    /// `a b`.
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, false, b, false)
    }

    /// `a b` in `precision`.
    pub fn matmul_in(&mut self, precision: Precision, a: Var, b: Var) -> Var {
        self.matmul_t_in(precision, a, false, b, false)
    }

    fn binary(&mut self, a: Var, b: Var, name: &str, k: fn(&mut [T], &[T], &[T]), op: Op) -> Var {
        let (av, bv) = (self.value(a), self.value(b));
        assert_eq!(av.shape(), bv.shape(), "{name}: shapes differ");
        let mut out = Tensor::zeros(av.rows(), av.cols());
        k(out.data_mut(), av.data(), bv.data());
        let ng = self.ng(a) || self.ng(b);
        self.push(op, out, ng)
    }

    /// `a + b`.
    pub fn add(&mut self, a: Var, b: Var) -> Var {
        self.binary(a, b, "add", T::k_add, Op::Add(a, b))
    }

    /// `a - b`.
    pub fn sub(&mut self, a: Var, b: Var) -> Var {
        self.binary(a, b, "sub", T::k_sub, Op::Sub(a, b))
    }

    /// `a * b`, elementwise.
    pub fn mul(&mut self, a: Var, b: Var) -> Var {
        self.binary(a, b, "mul", T::k_mul, Op::Mul(a, b))
    }

    /// `x + 1 bias^T` with `bias` of shape 1 x cols.
    pub fn bias_add(&mut self, x: Var, bias: Var) -> Var {
        let mut out = self.value(x).clone();
        out.add_bias(self.value(bias));
        let ng = self.ng(x) || self.ng(bias);
        self.push(Op::BiasAdd { x, bias }, out, ng)
    }

    /// `x diag(g)` with `g` of shape 1 x cols.
    pub fn scale_cols(&mut self, x: Var, g: Var) -> Var {
        let (xv, gv) = (self.value(x), self.value(g));
        assert_eq!(
            gv.len(),
            xv.cols(),
            "scale_cols: {} scales for {} columns",
            gv.len(),
            xv.cols()
        );
        let mut out = xv.clone();
        for j in 0..out.cols() {
            let c = gv.data()[j];
            T::k_scale_inplace(out.col_mut(j), c);
        }
        let ng = self.ng(x) || self.ng(g);
        self.push(Op::ScaleCols { x, g }, out, ng)
    }

    /// Mish, elementwise.
    pub fn mish(&mut self, x: Var) -> Var {
        let xv = self.value(x);
        let mut out = Tensor::zeros(xv.rows(), xv.cols());
        let ng = self.ng(x);
        if ng {
            let mut dydx = Tensor::zeros(xv.rows(), xv.cols());
            T::k_mish_with_grad(out.data_mut(), dydx.data_mut(), xv.data());
            let v = self.push(Op::Mish(x), out, ng);
            self.nodes[v.0].aux = Some(dydx);
            v
        } else {
            T::k_mish(out.data_mut(), xv.data());
            self.push(Op::Mish(x), out, ng)
        }
    }

    /// Clamp to `[lo, hi]`.
    pub fn clip(&mut self, x: Var, lo: f64, hi: f64) -> Var {
        let xv = self.value(x);
        let mut out = Tensor::zeros(xv.rows(), xv.cols());
        T::k_clip(out.data_mut(), xv.data(), T::from_f64(lo), T::from_f64(hi));
        let ng = self.ng(x);
        self.push(Op::Clip { x, lo, hi }, out, ng)
    }

    /// Concatenation along features.
    pub fn concat(&mut self, xs: &[Var]) -> Var {
        assert!(!xs.is_empty(), "concat of nothing");
        let rows = self.value(xs[0]).rows();
        let mut data = Vec::new();
        let mut cols = 0;
        for &x in xs {
            let v = self.value(x);
            assert_eq!(v.rows(), rows, "concat: row counts differ");
            data.extend_from_slice(v.data());
            cols += v.cols();
        }
        let ng = xs.iter().any(|&x| self.ng(x));
        self.push(
            Op::Concat(xs.to_vec()),
            Tensor::from_col_major(rows, cols, data),
            ng,
        )
    }

    /// The rows stacked `n` times (row `k * rows + i` is row `i`).
    pub fn repeat_rows(&mut self, x: Var, n: usize) -> Var {
        let out = self.value(x).repeat_rows(n);
        let ng = self.ng(x);
        self.push(Op::RepeatRows { x, n }, out, ng)
    }

    /// Columns `start..end`.
    pub fn slice_cols(&mut self, x: Var, start: usize, end: usize) -> Var {
        let xv = self.value(x);
        assert!(
            start <= end && end <= xv.cols(),
            "slice_cols: {start}..{end} of {} columns",
            xv.cols()
        );
        let out =
            Tensor::from_col_major(xv.rows(), end - start, xv.cols_slice(start, end).to_vec());
        let ng = self.ng(x);
        self.push(Op::SliceCols { x, start, end }, out, ng)
    }

    /// Sum of all entries.
    pub fn sum(&mut self, x: Var) -> Var {
        let s = self.value(x).sum();
        let ng = self.ng(x);
        self.push(Op::Sum(x), Tensor::scalar(s), ng)
    }

    /// Mean of all entries.
    pub fn mean(&mut self, x: Var) -> Var {
        let s = self.value(x).mean();
        let ng = self.ng(x);
        self.push(Op::Mean(x), Tensor::scalar(s), ng)
    }

    fn row_sums(v: &Tensor<T>) -> Tensor<T> {
        let mut out = Tensor::zeros(v.rows(), 1);
        for j in 0..v.cols() {
            T::k_add_assign(out.data_mut(), v.col(j));
        }
        out
    }

    /// Per-row sum, rows x 1.
    pub fn sum_rows(&mut self, x: Var) -> Var {
        let out = Self::row_sums(self.value(x));
        let ng = self.ng(x);
        self.push(Op::SumRows(x), out, ng)
    }

    /// Per-row mean, rows x 1.
    pub fn mean_rows(&mut self, x: Var) -> Var {
        let xv = self.value(x);
        let mut out = Self::row_sums(xv);
        out.scale_inplace(T::ONE / T::from_f64(xv.cols() as f64));
        let ng = self.ng(x);
        self.push(Op::MeanRows(x), out, ng)
    }

    /// Elementwise square.
    pub fn square(&mut self, x: Var) -> Var {
        let xv = self.value(x);
        let mut out = Tensor::zeros(xv.rows(), xv.cols());
        T::k_square(out.data_mut(), xv.data());
        let ng = self.ng(x);
        self.push(Op::Square(x), out, ng)
    }

    /// Elementwise absolute value.
    pub fn abs(&mut self, x: Var) -> Var {
        let xv = self.value(x);
        let mut out = Tensor::zeros(xv.rows(), xv.cols());
        T::k_abs(out.data_mut(), xv.data());
        let ng = self.ng(x);
        self.push(Op::Abs(x), out, ng)
    }

    /// `c x` for a constant `c`.
    pub fn scale(&mut self, x: Var, c: f64) -> Var {
        let xv = self.value(x);
        let mut out = Tensor::zeros(xv.rows(), xv.cols());
        T::k_scale(out.data_mut(), xv.data(), T::from_f64(c));
        let ng = self.ng(x);
        self.push(Op::Scale(x, c), out, ng)
    }

    /// Per-row `(x - mean) / sqrt(var + eps)` (population variance).
    pub fn layer_norm(&mut self, x: Var, eps: f64) -> Var {
        let xv = self.value(x);
        let (r, c) = xv.shape();
        let mut out = xv.clone();
        let mut inv_std = vec![0.0; r];
        for (i, inv) in inv_std.iter_mut().enumerate() {
            let mean = (0..c).map(|j| xv.get(i, j).to_f64()).sum::<f64>() / c as f64;
            let var = (0..c)
                .map(|j| (xv.get(i, j).to_f64() - mean).powi(2))
                .sum::<f64>()
                / c as f64;
            *inv = 1.0 / (var + eps).sqrt();
            for j in 0..c {
                out.set(i, j, T::from_f64((xv.get(i, j).to_f64() - mean) * *inv));
            }
        }
        let ng = self.ng(x);
        self.push(Op::LayerNorm { x, inv_std }, out, ng)
    }

    /// The value of `x` with no gradient flowing back.
    pub fn stop_grad(&mut self, x: Var) -> Var {
        let out = self.value(x).clone();
        self.push(Op::StopGrad(x), out, false)
    }

    fn unary(&mut self, x: Var, f: impl Fn(f64) -> f64, op: Op) -> Var {
        let xv = self.value(x);
        let out = Tensor::from_col_major(
            xv.rows(),
            xv.cols(),
            xv.data()
                .iter()
                .map(|&v| T::from_f64(f(v.to_f64())))
                .collect(),
        );
        let ng = self.ng(x);
        self.push(op, out, ng)
    }

    /// `max(x, 0)`, elementwise.
    pub fn relu(&mut self, x: Var) -> Var {
        let xv = self.value(x);
        let out = Tensor::from_col_major(
            xv.rows(),
            xv.cols(),
            xv.data().iter().map(|&v| v.max(T::ZERO)).collect(),
        );
        let ng = self.ng(x);
        self.push(Op::Relu(x), out, ng)
    }

    /// Hyperbolic tangent, elementwise.
    pub fn tanh(&mut self, x: Var) -> Var {
        self.unary(x, f64::tanh, Op::Tanh(x))
    }

    /// `e^x`, elementwise.
    pub fn exp(&mut self, x: Var) -> Var {
        self.unary(x, f64::exp, Op::Exp(x))
    }

    /// `ln(1 + e^x)`, elementwise, without overflow for large `x`.
    pub fn softplus(&mut self, x: Var) -> Var {
        self.unary(x, softplus, Op::Softplus(x))
    }
    /// The vector-Jacobian product of node `i` (see the module docs).
    pub(super) fn backward_op(
        &self,
        i: usize,
        g: &Tensor<T>,
        grads: &mut [Option<Tensor<T>>],
        stats: &mut TapeStats,
    ) {
        let y = &self.nodes[i].value;
        match &self.nodes[i].op {
            Op::Leaf => {}
            &Op::MatMul {
                a,
                trans_a,
                b,
                trans_b,
                precision,
            } => {
                let (av, bv) = (self.value(a), self.value(b));
                if self.ng(a) {
                    let mut da = Tensor::zeros(av.rows(), av.cols());
                    if trans_a {
                        product_in(
                            precision,
                            da.as_mat_mut(),
                            Accum::Replace,
                            view(bv, trans_b),
                            view(g, true),
                            Par::Seq,
                        );
                    } else {
                        product_in(
                            precision,
                            da.as_mat_mut(),
                            Accum::Replace,
                            g.as_mat(),
                            view(bv, !trans_b),
                            Par::Seq,
                        );
                    }
                    stats.matmul_grads_lhs += 1;
                    self.acc(grads, a, da);
                }
                if self.ng(b) {
                    let mut db = Tensor::zeros(bv.rows(), bv.cols());
                    if trans_b {
                        product_in(
                            precision,
                            db.as_mat_mut(),
                            Accum::Replace,
                            view(g, true),
                            view(av, trans_a),
                            Par::Seq,
                        );
                    } else {
                        product_in(
                            precision,
                            db.as_mat_mut(),
                            Accum::Replace,
                            view(av, !trans_a),
                            g.as_mat(),
                            Par::Seq,
                        );
                    }
                    stats.matmul_grads_rhs += 1;
                    self.acc(grads, b, db);
                }
            }
            &Op::Add(a, b) => {
                if self.ng(a) {
                    self.acc(grads, a, g.clone());
                }
                if self.ng(b) {
                    self.acc(grads, b, g.clone());
                }
            }
            &Op::Sub(a, b) => {
                if self.ng(a) {
                    self.acc(grads, a, g.clone());
                }
                if self.ng(b) {
                    let mut nb = g.clone();
                    nb.scale_inplace(-T::ONE);
                    self.acc(grads, b, nb);
                }
            }
            &Op::Mul(a, b) => {
                if self.ng(a) {
                    let mut da = Tensor::zeros(g.rows(), g.cols());
                    T::k_mul(da.data_mut(), g.data(), self.value(b).data());
                    self.acc(grads, a, da);
                }
                if self.ng(b) {
                    let mut db = Tensor::zeros(g.rows(), g.cols());
                    T::k_mul(db.data_mut(), g.data(), self.value(a).data());
                    self.acc(grads, b, db);
                }
            }
            &Op::BiasAdd { x, bias } => {
                if self.ng(bias) {
                    let db = Tensor::from_fn(1, g.cols(), |_, j| T::k_sum(g.col(j)));
                    self.acc(grads, bias, db);
                }
                if self.ng(x) {
                    self.acc(grads, x, g.clone());
                }
            }
            &Op::ScaleCols { x, g: s } => {
                let (xv, sv) = (self.value(x), self.value(s));
                if self.ng(s) {
                    let ds = Tensor::from_fn(1, g.cols(), |_, j| T::k_dot(g.col(j), xv.col(j)));
                    self.acc(grads, s, ds);
                }
                if self.ng(x) {
                    let mut dx = g.clone();
                    for j in 0..dx.cols() {
                        T::k_scale_inplace(dx.col_mut(j), sv.data()[j]);
                    }
                    self.acc(grads, x, dx);
                }
            }
            &Op::Mish(x) => {
                let dydx = self.nodes[i]
                    .aux
                    .as_ref()
                    .expect("Mish keeps its derivative");
                let mut dx = Tensor::zeros(g.rows(), g.cols());
                T::k_mul(dx.data_mut(), g.data(), dydx.data());
                self.acc(grads, x, dx);
            }
            &Op::Clip { x, lo, hi } => {
                let xv = self.value(x);
                let (lo, hi) = (T::from_f64(lo), T::from_f64(hi));
                let mut dx = g.clone();
                for (d, &v) in dx.data_mut().iter_mut().zip(xv.data()) {
                    if !(v > lo && v < hi) {
                        *d = T::ZERO;
                    }
                }
                self.acc(grads, x, dx);
            }
            Op::Concat(xs) => {
                let mut start = 0;
                for &x in xs {
                    let c = self.value(x).cols();
                    if self.ng(x) {
                        let part = Tensor::from_col_major(
                            g.rows(),
                            c,
                            g.cols_slice(start, start + c).to_vec(),
                        );
                        self.acc(grads, x, part);
                    }
                    start += c;
                }
            }
            &Op::RepeatRows { x, n } => {
                let xv = self.value(x);
                let r = xv.rows();
                let mut dx = Tensor::zeros(r, xv.cols());
                for j in 0..xv.cols() {
                    let gc = g.col(j);
                    let dc = dx.col_mut(j);
                    for k in 0..n {
                        T::k_add_assign(dc, &gc[k * r..(k + 1) * r]);
                    }
                }
                self.acc(grads, x, dx);
            }
            &Op::SliceCols { x, start, end } => {
                let xv = self.value(x);
                let mut dx = Tensor::zeros(xv.rows(), xv.cols());
                let r = xv.rows();
                dx.data_mut()[start * r..end * r].copy_from_slice(g.data());
                self.acc(grads, x, dx);
            }
            &Op::Sum(x) => {
                let xv = self.value(x);
                self.acc(grads, x, Tensor::full(xv.rows(), xv.cols(), g.get(0, 0)));
            }
            &Op::Mean(x) => {
                let xv = self.value(x);
                let c = g.get(0, 0) / T::from_f64(xv.len() as f64);
                self.acc(grads, x, Tensor::full(xv.rows(), xv.cols(), c));
            }
            &Op::SumRows(x) | &Op::MeanRows(x) => {
                let xv = self.value(x);
                let mut col = g.data().to_vec();
                if matches!(self.nodes[i].op, Op::MeanRows(_)) {
                    T::k_scale_inplace(&mut col, T::ONE / T::from_f64(xv.cols() as f64));
                }
                let mut dx = Tensor::zeros(xv.rows(), xv.cols());
                for j in 0..xv.cols() {
                    dx.col_mut(j).copy_from_slice(&col);
                }
                self.acc(grads, x, dx);
            }
            &Op::Square(x) => {
                let mut dx = Tensor::zeros(g.rows(), g.cols());
                T::k_mul(dx.data_mut(), g.data(), self.value(x).data());
                dx.scale_inplace(T::from_f64(2.0));
                self.acc(grads, x, dx);
            }
            &Op::Abs(x) => {
                let mut dx = g.clone();
                for (d, &v) in dx.data_mut().iter_mut().zip(self.value(x).data()) {
                    if v < T::ZERO {
                        *d = -*d;
                    } else if v == T::ZERO {
                        *d = T::ZERO;
                    }
                }
                self.acc(grads, x, dx);
            }
            &Op::Scale(x, c) => {
                let mut dx = Tensor::zeros(g.rows(), g.cols());
                T::k_scale(dx.data_mut(), g.data(), T::from_f64(c));
                self.acc(grads, x, dx);
            }
            Op::LayerNorm { x, inv_std } => {
                let (r, c) = g.shape();
                let mut dx = Tensor::zeros(r, c);
                for (row, &inv) in inv_std.iter().enumerate() {
                    let gm = (0..c).map(|j| g.get(row, j).to_f64()).sum::<f64>() / c as f64;
                    let gy = (0..c)
                        .map(|j| g.get(row, j).to_f64() * y.get(row, j).to_f64())
                        .sum::<f64>()
                        / c as f64;
                    for j in 0..c {
                        let v = (g.get(row, j).to_f64() - gm - y.get(row, j).to_f64() * gy) * inv;
                        dx.set(row, j, T::from_f64(v));
                    }
                }
                self.acc(grads, *x, dx);
            }
            Op::StopGrad(_) => {}
            &Op::Relu(x) => {
                let mut dx = g.clone();
                for (d, &v) in dx.data_mut().iter_mut().zip(self.value(x).data()) {
                    if v <= T::ZERO {
                        *d = T::ZERO;
                    }
                }
                self.acc(grads, x, dx);
            }
            &Op::Tanh(x) => {
                let mut dx = g.clone();
                for (d, &t) in dx.data_mut().iter_mut().zip(y.data()) {
                    *d *= T::ONE - t * t;
                }
                self.acc(grads, x, dx);
            }
            &Op::Exp(x) => {
                let mut dx = Tensor::zeros(g.rows(), g.cols());
                T::k_mul(dx.data_mut(), g.data(), y.data());
                self.acc(grads, x, dx);
            }
            &Op::Softplus(x) => {
                let mut dx = g.clone();
                for (d, &v) in dx.data_mut().iter_mut().zip(self.value(x).data()) {
                    *d *= T::from_f64(sigmoid(v.to_f64()));
                }
                self.acc(grads, x, dx);
            }
        }
    }
}

/// `ln(1 + e^x)` as `max(x, 0) + ln(1 + e^-|x|)` (no overflow).
pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// The logistic function `1 / (1 + e^-x)`, the derivative of softplus.
pub fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `t` or its transpose, as a faer view.
fn view<T: Float>(t: &Tensor<T>, transpose: bool) -> faer::MatRef<'_, T> {
    if transpose {
        t.as_mat().transpose()
    } else {
        t.as_mat()
    }
}
