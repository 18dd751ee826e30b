//! AVX-512 versions of the f32 Mish kernels on the measured hot path
//! (bias + Mish is about a fifth of a training step's time on one core),
//! chosen at run time when the CPU has AVX-512F; otherwise the portable
//! `wide` kernels of `float.rs` run.
//!
//! The formulas are those of `float.rs` (the same clamped exponential:
//! x = r ln2 + f, e^f by its degree-7 Taylor polynomial, 2^r in the
//! exponent bits), on 16 lanes instead of 8, with three changes: the quotient
//! n / (n + 2) and the sigmoid e / (1 + e) use the 14-bit reciprocal
//! estimate refined by one Newton step, r' = r (2 - d r) (relative error
//! about 1e-7, against the division's 6e-8), Mish' takes 1 - w^2 as
//! 2 q (1 + w) with q = 1 / (n + 2) (no cancellation where w rounds to 1),
//! and the tail of a slice runs under a lane mask instead of a scalar loop. `tests` in `float.rs` pin
//! these kernels against the portable ones and the scalar reference.

use std::arch::x86_64::*;

/// Whether the kernels of this module run: the CPU has AVX-512F and the
/// environment variable `DAC_PORTABLE_KERNELS` is unset or `0` (set it to
/// time or test the portable kernels on an AVX-512 machine). Read once.
#[inline]
pub fn available() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| {
        let portable = std::env::var("DAC_PORTABLE_KERNELS").is_ok_and(|v| v != "0");
        !portable && std::arch::is_x86_feature_detected!("avx512f")
    })
}

#[inline]
#[target_feature(enable = "avx512f")]
fn exp_mish(x: __m512) -> __m512 {
    let r = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
        _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::LOG2_E)),
    );
    let f = _mm512_fnmadd_ps(r, _mm512_set1_ps(355.0 / 512.0), x);
    let f = _mm512_fnmadd_ps(r, _mm512_set1_ps(-2.121_944e-4), f);
    let mut z = _mm512_set1_ps(1.0 / 5040.0);
    for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5] {
        z = _mm512_fmadd_ps(z, f, _mm512_set1_ps(c));
    }
    let e_f = _mm512_add_ps(
        _mm512_fmadd_ps(z, _mm512_mul_ps(f, f), f),
        _mm512_set1_ps(1.0),
    );
    let bits = _mm512_slli_epi32::<23>(_mm512_add_epi32(
        _mm512_cvtps_epi32(r),
        _mm512_set1_epi32(127),
    ));
    _mm512_mul_ps(e_f, _mm512_castsi512_ps(bits))
}

/// 1 / d by the reciprocal estimate and one Newton step.
#[inline]
#[target_feature(enable = "avx512f")]
fn recip(d: __m512) -> __m512 {
    let r = _mm512_rcp14_ps(d);
    _mm512_mul_ps(r, _mm512_fnmadd_ps(d, r, _mm512_set1_ps(2.0)))
}

/// (e, w, q) for Mish: e = exp(clamp(x)), w = tanh(softplus(x)) = n q
/// with q = 1 / (n + 2), so that 1 - w = 2 q exactly.
#[inline]
#[target_feature(enable = "avx512f")]
fn e_w_q(x: __m512) -> (__m512, __m512, __m512) {
    let two = _mm512_set1_ps(2.0);
    let xc = _mm512_min_ps(
        _mm512_max_ps(x, _mm512_set1_ps(-30.0)),
        _mm512_set1_ps(20.0),
    );
    let e = exp_mish(xc);
    let n = _mm512_mul_ps(e, _mm512_add_ps(e, two));
    let q = recip(_mm512_add_ps(n, two));
    (e, _mm512_mul_ps(n, q), q)
}

/// `mish(x) = x w` on 16 lanes: the formula of every f32 Mish kernel here,
/// also applied by the bf16 tiles to their registers
/// (`bf16::avx::tile_mish_packed`).
///
/// # Safety
/// The CPU must have AVX-512F ([`available`]).
#[inline]
#[target_feature(enable = "avx512f")]
pub(crate) fn mish(x: __m512) -> __m512 {
    _mm512_mul_ps(x, e_w_q(x).1)
}

/// The lane mask of the first `n` (< 16) lanes.
#[inline]
fn tail_mask(n: usize) -> __mmask16 {
    ((1u32 << n) - 1) as __mmask16
}

/// `x[i] = mish(x[i] + c)`.
///
/// # Safety
/// The CPU must have AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub unsafe fn bias_mish(x: &mut [f32], c: f32) {
    let vc = _mm512_set1_ps(c);
    let mut chunks = x.chunks_exact_mut(16);
    for ch in &mut chunks {
        let p = ch.as_mut_ptr();
        // SAFETY: `ch` holds exactly 16 floats.
        unsafe {
            let v = _mm512_add_ps(_mm512_loadu_ps(p), vc);
            _mm512_storeu_ps(p, mish(v));
        }
    }
    let rest = chunks.into_remainder();
    if !rest.is_empty() {
        let m = tail_mask(rest.len());
        let p = rest.as_mut_ptr();
        // SAFETY: the mask covers only the `rest.len()` floats of `rest`.
        unsafe {
            let v = _mm512_add_ps(_mm512_maskz_loadu_ps(m, p), vc);
            _mm512_mask_storeu_ps(p, m, mish(v));
        }
    }
}

/// Mish and Mish' of one vector: (x w, w + x (1 - w^2) sigmoid(x)).
#[inline]
#[target_feature(enable = "avx512f")]
fn mish_and_grad(x: __m512) -> (__m512, __m512) {
    let one = _mm512_set1_ps(1.0);
    let (e, w, q) = e_w_q(x);
    let sig = _mm512_mul_ps(e, recip(_mm512_add_ps(one, e)));
    // 1 - w^2 = (1 - w)(1 + w) = 2 q (1 + w): no cancellation for large x.
    let one_minus_w2 = _mm512_mul_ps(_mm512_add_ps(q, q), _mm512_add_ps(one, w));
    let dw = _mm512_mul_ps(one_minus_w2, sig);
    (_mm512_mul_ps(x, w), _mm512_fmadd_ps(x, dw, w))
}

/// `y[i] = mish(x[i])`, `dydx[i] = mish'(x[i])` (equal lengths).
///
/// # Safety
/// The CPU must have AVX-512F ([`available`]).
#[target_feature(enable = "avx512f")]
pub unsafe fn mish_with_grad(y: &mut [f32], dydx: &mut [f32], x: &[f32]) {
    let n = x.len();
    assert!(
        y.len() == n && dydx.len() == n,
        "mish_with_grad: length mismatch"
    );
    let mut i = 0;
    while i < n {
        let len = (n - i).min(16);
        let m: __mmask16 = if len == 16 { !0 } else { tail_mask(len) };
        // SAFETY: the mask covers lanes i .. i + len, all inside the slices.
        unsafe {
            let v = _mm512_maskz_loadu_ps(m, x.as_ptr().add(i));
            let (a, b) = mish_and_grad(v);
            _mm512_mask_storeu_ps(y.as_mut_ptr().add(i), m, a);
            _mm512_mask_storeu_ps(dydx.as_mut_ptr().add(i), m, b);
        }
        i += len;
    }
}
