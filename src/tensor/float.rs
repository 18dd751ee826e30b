//! The scalar types the engine runs on (f32 for training, f64 for gradient
//! checks) and their element kernels.
//!
//! Every kernel walks a slice in SIMD chunks (`wide::f32x8` / `wide::f64x4`,
//! AVX2 with the crate's target flags) followed by a scalar tail that applies
//! the same formula with the standard library's `exp` (the two agree to
//! f32 precision; the tests pin it).
//!
//! Mish and its derivative use the closed form of tanh(softplus(x)):
//!
//! ```text
//! e = exp(clamp(x, -30, 20)),  n = e (e + 2),  w = tanh(softplus(x)) = n / (n + 2)
//! mish(x)  = x w
//! mish'(x) = w + x (1 - w^2) sigmoid(x),   sigmoid(x) = e / (1 + e)
//! ```
//!
//! Clamping at 20 changes nothing representable: there w = 1 - 2/(n + 2)
//! rounds to 1 in both precisions. Clamping at -30 changes Mish by less
//! than 3e-12 in absolute value (|x| e^-30 against |x| e^x), and keeps the
//! f32 exponential free of underflow handling.

use std::fmt::{Debug, Display};
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use serde::{Serialize, de::DeserializeOwned};

/// A real scalar the engine computes in: `f32` or `f64`.
pub trait Float:
    Copy
    + Send
    + Sync
    + Default
    + PartialOrd
    + Debug
    + Display
    + bytemuck::Pod
    + Serialize
    + DeserializeOwned
    + faer::traits::RealField
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + Sum
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Name used in messages (`"f32"`).
    const NAME: &'static str;

    /// Rounds an f64 to this type.
    fn from_f64(x: f64) -> Self;
    /// Widens to f64.
    fn to_f64(self) -> f64;
    /// e^x.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// Larger of two values (NaN-ignoring as `f32::max`).
    fn max(self, other: Self) -> Self;
    /// Smaller of two values.
    fn min(self, other: Self) -> Self;
    /// Whether the value is neither NaN nor infinite.
    fn is_finite(self) -> bool;

    /// `dst = lhs' rhs'` (or `+=`) with the operands rounded to bf16
    /// ([`crate::tensor::bf16`]): f32 accumulates as the bf16 kernel does;
    /// f64 (gradient checks) multiplies the rounded operands in f64.
    fn product_bf16(
        dst: faer::MatMut<'_, Self>,
        acc: faer::Accum,
        lhs: faer::MatRef<'_, Self>,
        rhs: faer::MatRef<'_, Self>,
    );

    /// `dst[i] = a[i] + b[i]`.
    fn k_add(dst: &mut [Self], a: &[Self], b: &[Self]);
    /// `dst[i] = a[i] - b[i]`.
    fn k_sub(dst: &mut [Self], a: &[Self], b: &[Self]);
    /// `dst[i] = a[i] * b[i]`.
    fn k_mul(dst: &mut [Self], a: &[Self], b: &[Self]);
    /// `dst[i] *= x[i]`.
    fn k_mul_assign(dst: &mut [Self], x: &[Self]);
    /// `dst[i] += alpha * x[i]`.
    fn k_axpy(dst: &mut [Self], alpha: Self, x: &[Self]);
    /// `dst[i] += x[i]`.
    fn k_add_assign(dst: &mut [Self], x: &[Self]) {
        Self::k_axpy(dst, Self::ONE, x)
    }
    /// `dst[i] += c` (one column of a bias broadcast).
    fn k_add_scalar(dst: &mut [Self], c: Self);
    /// `dst[i] = c * x[i]`.
    fn k_scale(dst: &mut [Self], x: &[Self], c: Self);
    /// `dst[i] *= c`.
    fn k_scale_inplace(dst: &mut [Self], c: Self);
    /// `dst[i] = x[i]^2`.
    fn k_square(dst: &mut [Self], x: &[Self]);
    /// `dst[i] = |x[i]|`.
    fn k_abs(dst: &mut [Self], x: &[Self]);
    /// `dst[i] = clamp(x[i], lo, hi)`.
    fn k_clip(dst: &mut [Self], x: &[Self], lo: Self, hi: Self);
    /// `x[i] = clamp(x[i], lo, hi)`.
    fn k_clip_inplace(x: &mut [Self], lo: Self, hi: Self);
    /// `dst[i] = mish(x[i])`.
    fn k_mish(dst: &mut [Self], x: &[Self]);
    /// `x[i] = mish(x[i] + c)`: the fused bias + Mish of one column.
    fn k_bias_mish(x: &mut [Self], c: Self);
    /// `y[i] = mish(x[i])` and `dydx[i] = mish'(x[i])` in one pass.
    fn k_mish_with_grad(y: &mut [Self], dydx: &mut [Self], x: &[Self]);
    /// `dst[i] = dy[i] * mish'(x[i])`.
    fn k_mish_grad(dst: &mut [Self], x: &[Self], dy: &[Self]);
    /// `sum_i x[i]` (SIMD lanes, then the tail).
    fn k_sum(x: &[Self]) -> Self;
    /// `sum_i x[i] * y[i]`.
    fn k_dot(x: &[Self], y: &[Self]) -> Self;
}

/// Scalar Mish, the reference the SIMD kernels are tested against.
pub fn mish_scalar<T: Float>(x: T) -> T {
    let e = x.max(T::from_f64(-30.0)).min(T::from_f64(20.0)).exp();
    let n = e * (e + T::from_f64(2.0));
    x * (n / (n + T::from_f64(2.0)))
}

/// Scalar derivative of Mish.
pub fn mish_grad_scalar<T: Float>(x: T) -> T {
    let e = x.max(T::from_f64(-30.0)).min(T::from_f64(20.0)).exp();
    let n = e * (e + T::from_f64(2.0));
    let w = n / (n + T::from_f64(2.0));
    let sig = e / (T::ONE + e);
    w + x * (T::ONE - w * w) * sig
}

macro_rules! impl_float {
    ($t:ident, $lanes:expr, $bf16_product:path) => {
        impl Float for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAME: &'static str = stringify!($t);

            fn product_bf16(
                dst: faer::MatMut<'_, Self>,
                acc: faer::Accum,
                lhs: faer::MatRef<'_, Self>,
                rhs: faer::MatRef<'_, Self>,
            ) {
                $bf16_product(dst, acc, lhs, rhs)
            }

            #[inline]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn exp(self) -> Self {
                $t::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                $t::ln(self)
            }
            #[inline]
            fn sqrt(self) -> Self {
                $t::sqrt(self)
            }
            #[inline]
            fn abs(self) -> Self {
                $t::abs(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                $t::max(self, other)
            }
            #[inline]
            fn min(self, other: Self) -> Self {
                $t::min(self, other)
            }
            #[inline]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }

            fn k_add(dst: &mut [Self], a: &[Self], b: &[Self]) {
                zip3(dst, a, b, |x, y| x + y, |x, y| x + y);
            }
            fn k_sub(dst: &mut [Self], a: &[Self], b: &[Self]) {
                zip3(dst, a, b, |x, y| x - y, |x, y| x - y);
            }
            fn k_mul(dst: &mut [Self], a: &[Self], b: &[Self]) {
                zip3(dst, a, b, |x, y| x * y, |x, y| x * y);
            }
            fn k_mul_assign(dst: &mut [Self], x: &[Self]) {
                let n = dst.len();
                assert_eq!(n, x.len(), "mul_assign: length mismatch");
                let (dc, dt) = dst.split_at_mut(n - n % $lanes);
                let (xc, xt) = x.split_at(n - n % $lanes);
                for (d, s) in dc.chunks_exact_mut($lanes).zip(xc.chunks_exact($lanes)) {
                    let r = load(d) * load(s);
                    d.copy_from_slice(&r.to_array());
                }
                for (d, s) in dt.iter_mut().zip(xt) {
                    *d *= *s;
                }
            }
            fn k_axpy(dst: &mut [Self], alpha: Self, x: &[Self]) {
                let va = V::splat(alpha);
                let n = dst.len();
                assert_eq!(n, x.len(), "axpy: length mismatch");
                let (dc, dt) = dst.split_at_mut(n - n % $lanes);
                let (xc, xt) = x.split_at(n - n % $lanes);
                for (d, s) in dc.chunks_exact_mut($lanes).zip(xc.chunks_exact($lanes)) {
                    let r = load(s).mul_add(va, load(d));
                    d.copy_from_slice(&r.to_array());
                }
                for (d, s) in dt.iter_mut().zip(xt) {
                    *d += alpha * *s;
                }
            }
            fn k_add_scalar(dst: &mut [Self], c: Self) {
                let vc = V::splat(c);
                map_inplace(dst, |x| x + vc, |x| x + c);
            }
            fn k_scale(dst: &mut [Self], x: &[Self], c: Self) {
                let vc = V::splat(c);
                map2(dst, x, |x| x * vc, |x| x * c);
            }
            fn k_scale_inplace(dst: &mut [Self], c: Self) {
                let vc = V::splat(c);
                map_inplace(dst, |x| x * vc, |x| x * c);
            }
            fn k_square(dst: &mut [Self], x: &[Self]) {
                map2(dst, x, |x| x * x, |x| x * x);
            }
            fn k_abs(dst: &mut [Self], x: &[Self]) {
                map2(dst, x, |x| x.abs(), |x| x.abs());
            }
            fn k_clip(dst: &mut [Self], x: &[Self], lo: Self, hi: Self) {
                let (vl, vh) = (V::splat(lo), V::splat(hi));
                map2(dst, x, |x| x.max(vl).min(vh), |x| x.max(lo).min(hi));
            }
            fn k_clip_inplace(x: &mut [Self], lo: Self, hi: Self) {
                let (vl, vh) = (V::splat(lo), V::splat(hi));
                map_inplace(x, |x| x.max(vl).min(vh), |x| x.max(lo).min(hi));
            }
            fn k_mish(dst: &mut [Self], x: &[Self]) {
                if dst.len() == x.len() && fast_bias_mish_probe() {
                    dst.copy_from_slice(x);
                    fast_bias_mish(dst, Self::ZERO);
                    return;
                }
                map2(dst, x, mish_simd, mish_scalar);
            }
            fn k_bias_mish(x: &mut [Self], c: Self) {
                if fast_bias_mish(x, c) {
                    return;
                }
                let vc = V::splat(c);
                map_inplace(x, |x| mish_simd(x + vc), |x| mish_scalar(x + c));
            }
            fn k_mish_with_grad(y: &mut [Self], dydx: &mut [Self], x: &[Self]) {
                if fast_mish_with_grad(y, dydx, x) {
                    return;
                }
                let n = x.len();
                assert!(
                    y.len() == n && dydx.len() == n,
                    "mish_with_grad: length mismatch"
                );
                let m = n - n % L;
                for ((yc, dc), xc) in y[..m]
                    .chunks_exact_mut(L)
                    .zip(dydx[..m].chunks_exact_mut(L))
                    .zip(x[..m].chunks_exact(L))
                {
                    let (v, d) = mish_and_grad_simd(load(xc));
                    yc.copy_from_slice(&v.to_array());
                    dc.copy_from_slice(&d.to_array());
                }
                for i in m..n {
                    y[i] = mish_scalar(x[i]);
                    dydx[i] = mish_grad_scalar(x[i]);
                }
            }
            fn k_mish_grad(dst: &mut [Self], x: &[Self], dy: &[Self]) {
                zip3(
                    dst,
                    x,
                    dy,
                    |x, g| g * mish_grad_simd(x),
                    |x, g| g * mish_grad_scalar(x),
                );
            }
            fn k_sum(x: &[Self]) -> Self {
                let n = x.len();
                let (c, t) = x.split_at(n - n % $lanes);
                let mut acc = V::splat(0.0);
                for s in c.chunks_exact($lanes) {
                    acc += load(s);
                }
                acc.reduce_add() + t.iter().copied().sum::<$t>()
            }
            fn k_dot(x: &[Self], y: &[Self]) -> Self {
                assert_eq!(x.len(), y.len(), "dot: length mismatch");
                let n = x.len();
                let m = n - n % $lanes;
                let mut acc = V::splat(0.0);
                for (a, b) in x[..m].chunks_exact($lanes).zip(y[..m].chunks_exact($lanes)) {
                    acc = load(a).mul_add(load(b), acc);
                }
                acc.reduce_add() + x[m..].iter().zip(&y[m..]).map(|(a, b)| a * b).sum::<$t>()
            }
        }
    };
}

mod simd_f32 {
    pub(super) use wide::f32x8 as V;
    pub(super) const L: usize = 8;
    pub(super) type S = f32;
    include!("simd_kernels.rs");

    /// The AVX-512 bias + Mish when the CPU has it (`avx512.rs`); false
    /// when the portable kernel must run.
    #[inline]
    pub(super) fn fast_bias_mish(x: &mut [S], c: S) -> bool {
        #[cfg(target_arch = "x86_64")]
        if crate::tensor::avx512::available() {
            // SAFETY: the CPU has AVX-512F.
            unsafe { crate::tensor::avx512::bias_mish(x, c) };
            return true;
        }
        let _ = (x, c);
        false
    }

    /// Whether [`fast_bias_mish`] takes the AVX-512 kernel.
    #[inline]
    pub(super) fn fast_bias_mish_probe() -> bool {
        #[cfg(target_arch = "x86_64")]
        return crate::tensor::avx512::available();
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// The AVX-512 Mish and Mish' when the CPU has it.
    #[inline]
    pub(super) fn fast_mish_with_grad(y: &mut [S], dydx: &mut [S], x: &[S]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if crate::tensor::avx512::available() {
            // SAFETY: the CPU has AVX-512F.
            unsafe { crate::tensor::avx512::mish_with_grad(y, dydx, x) };
            return true;
        }
        let _ = (y, dydx, x);
        false
    }

    /// e^x for x in [-30, 20] (Mish's clamped range), without the special
    /// cases a general exp needs: x = r ln2 + f with r = round(x log2 e),
    /// e^f by its degree-7 Taylor polynomial on |f| <= ln2 / 2 (relative
    /// error below 2e-7), and 2^r assembled in the exponent bits.
    #[inline(always)]
    pub(super) fn exp_mish(x: V) -> V {
        let r = (x * V::splat(std::f32::consts::LOG2_E)).round();
        let f = r.mul_neg_add(V::splat(355.0 / 512.0), x);
        let f = r.mul_neg_add(V::splat(-2.121_944e-4), f);
        let mut z = V::splat(1.0 / 5040.0);
        for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5] {
            z = z.mul_add(f, V::splat(c));
        }
        let e_f = z.mul_add(f * f, f) + V::splat(1.0);
        let bits = (r.round_int() + wide::i32x8::splat(127)) << 23;
        e_f * bytemuck::cast::<wide::i32x8, V>(bits)
    }
}

mod simd_f64 {
    pub(super) use wide::f64x4 as V;
    pub(super) const L: usize = 4;
    pub(super) type S = f64;
    include!("simd_kernels.rs");

    /// f64 has no separate fast kernels.
    #[inline]
    pub(super) fn fast_bias_mish_probe() -> bool {
        false
    }

    /// f64 has no separate fast kernels.
    #[inline]
    pub(super) fn fast_bias_mish(_: &mut [S], _: S) -> bool {
        false
    }

    /// f64 has no separate fast kernels.
    #[inline]
    pub(super) fn fast_mish_with_grad(_: &mut [S], _: &mut [S], _: &[S]) -> bool {
        false
    }

    /// e^x (f64 keeps the library's full-precision exp).
    #[inline(always)]
    pub(super) fn exp_mish(x: V) -> V {
        x.exp()
    }
}

mod imp_f32 {
    use super::simd_f32::*;
    use super::*;
    impl_float!(f32, 8, crate::tensor::bf16::product);
}

mod imp_f64 {
    use super::simd_f64::*;
    use super::*;
    impl_float!(f64, 4, crate::tensor::bf16::product_rounded);
}

#[cfg(all(test, target_arch = "x86_64"))]
mod avx512_tests {
    //! The AVX-512 kernels against the portable ones they stand in for.
    use super::simd_f32::{L, load, mish_and_grad_simd, mish_simd};
    use super::{mish_grad_scalar, mish_scalar};
    use crate::tensor::Rng;
    use crate::tensor::avx512;

    fn inputs(n: usize, rng: &mut Rng) -> Vec<f32> {
        let edges = [-40.0, -30.0, -20.0, -1e-3, 0.0, 1e-3, 0.5, 19.9, 20.0, 35.0];
        (0..n)
            .map(|i| {
                if i < edges.len() && n > 20 {
                    edges[i]
                } else {
                    rng.uniform(-40.0, 30.0) as f32
                }
            })
            .collect()
    }

    fn close(a: f32, b: f32, what: &str) {
        assert!(
            (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
            "{what}: AVX-512 {a}, portable {b}"
        );
    }

    #[test]
    fn avx512_kernels_equal_the_portable_ones() {
        if !avx512::available() {
            eprintln!("no AVX-512F on this CPU: the portable kernels run, nothing to compare");
            return;
        }
        let mut rng = Rng::new(5);
        for n in (0..50).chain([255, 256, 2560]) {
            let x = inputs(n, &mut rng);
            let c = 0.25f32;
            let mut fast = x.clone();
            // SAFETY: checked above.
            unsafe { avx512::bias_mish(&mut fast, c) };
            let (mut y, mut d) = (vec![0.0; n], vec![0.0; n]);
            // SAFETY: checked above.
            unsafe { avx512::mish_with_grad(&mut y, &mut d, &x) };
            for i in 0..n {
                // The portable lane computation for this element (tails of
                // the portable kernels are scalar; compare with both).
                let mut lane = [0.0f32; L];
                lane[0] = x[i] + c;
                let p = mish_simd(load(&lane)).to_array()[0];
                close(fast[i], p, "bias + mish");
                close(
                    fast[i],
                    mish_scalar((x[i] + c) as f64) as f32,
                    "bias + mish, scalar",
                );
                lane[0] = x[i];
                let (pm, pd) = mish_and_grad_simd(load(&lane));
                close(y[i], pm.to_array()[0], "mish");
                close(d[i], pd.to_array()[0], "mish'");
                close(d[i], mish_grad_scalar(x[i] as f64) as f32, "mish', scalar");
            }
        }
    }
}
