//! The machine's own ceilings, measured in the same run as the update:
//! register-resident loops of 12 independent accumulators per thread (no
//! memory traffic), all threads at once.
//!
//! - f32 FMA peak: `VFMADD231PS` on 16 lanes (AVX-512F) or 8 (AVX2/FMA),
//!   2 FLOP per lane;
//! - bf16 dot peak: `VDPBF16PS`, 32 bf16 products summed into 16 f32
//!   lanes, 2 FLOP per product (None without AVX512_BF16).

use rayon::prelude::*;
use std::time::Instant;

/// Iterations of the 12-accumulator body per call.
const ITERS: u64 = 1 << 22;

#[cfg(target_arch = "x86_64")]
mod kernels {
    use super::ITERS;
    use std::arch::x86_64::*;

    /// FLOPs of one call.
    pub const FMA512_FLOPS: f64 = (ITERS * 12 * 16 * 2) as f64;
    pub const FMA256_FLOPS: f64 = (ITERS * 12 * 8 * 2) as f64;
    pub const DP_FLOPS: f64 = (ITERS * 12 * 32 * 2) as f64;

    #[target_feature(enable = "avx512f")]
    pub unsafe fn fma512(seed: f32) -> f32 {
        let x = _mm512_set1_ps(seed);
        let y = _mm512_set1_ps(0.999_999);
        let mut a = [_mm512_set1_ps(seed); 12];
        for _ in 0..ITERS {
            for v in &mut a {
                *v = _mm512_fmadd_ps(*v, y, x);
            }
        }
        let mut s = _mm512_setzero_ps();
        for v in a {
            s = _mm512_add_ps(s, v);
        }
        _mm512_reduce_add_ps(s)
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn fma256(seed: f32) -> f32 {
        let x = _mm256_set1_ps(seed);
        let y = _mm256_set1_ps(0.999_999);
        let mut a = [_mm256_set1_ps(seed); 12];
        for _ in 0..ITERS {
            for v in &mut a {
                *v = _mm256_fmadd_ps(*v, y, x);
            }
        }
        let mut out = [0f32; 8];
        let mut s = _mm256_setzero_ps();
        for v in a {
            s = _mm256_add_ps(s, v);
        }
        // SAFETY: 8 floats.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), s) };
        out.iter().sum()
    }

    #[target_feature(enable = "avx512f,avx512bf16")]
    pub unsafe fn dpbf16(seed: f32) -> f32 {
        let x: __m512bh = _mm512_cvtne2ps_pbh(_mm512_set1_ps(seed), _mm512_set1_ps(0.5));
        let y: __m512bh = _mm512_cvtne2ps_pbh(_mm512_set1_ps(-seed), _mm512_set1_ps(0.25));
        let mut a = [_mm512_setzero_ps(); 12];
        for _ in 0..ITERS {
            for v in &mut a {
                *v = _mm512_dpbf16_ps(*v, x, y);
            }
        }
        let mut s = _mm512_setzero_ps();
        for v in a {
            s = _mm512_add_ps(s, v);
        }
        _mm512_reduce_add_ps(s)
    }
}

/// GFLOP/s of `body` run on every thread of `pool` at once, best of 3.
fn all_threads(pool: &rayon::ThreadPool, flops: f64, body: fn(f32) -> f32) -> f64 {
    let threads = pool.current_num_threads();
    (0..3)
        .map(|_| {
            let t = Instant::now();
            let sink: f32 = pool.install(|| {
                (0..threads)
                    .into_par_iter()
                    .map(|i| body(i as f32 * 1e-3 + 1.0))
                    .sum()
            });
            std::hint::black_box(sink);
            flops * threads as f64 / t.elapsed().as_secs_f64() / 1e9
        })
        .fold(0.0, f64::max)
}

/// The f32 FMA peak of the pool's threads, GFLOP/s, and the instruction
/// it was measured with.
pub fn fma_peak(pool: &rayon::ThreadPool) -> (f64, &'static str) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the feature was detected.
            let f: fn(f32) -> f32 = |s| unsafe { kernels::fma512(s) };
            return (
                all_threads(pool, kernels::FMA512_FLOPS, f),
                "vfmadd231ps zmm",
            );
        }
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the features were detected.
            let f: fn(f32) -> f32 = |s| unsafe { kernels::fma256(s) };
            return (
                all_threads(pool, kernels::FMA256_FLOPS, f),
                "vfmadd231ps ymm",
            );
        }
    }
    let _ = pool;
    (f64::NAN, "none")
}

/// The bf16 dot-product peak of the pool's threads, GFLOP/s, where the
/// CPU has AVX512_BF16.
pub fn bf16_peak(pool: &rayon::ThreadPool) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    if dac::tensor::bf16::cpu_has_bf16() {
        // SAFETY: the features were detected.
        let f: fn(f32) -> f32 = |s| unsafe { kernels::dpbf16(s) };
        return Some(all_threads(pool, kernels::DP_FLOPS, f));
    }
    let _ = pool;
    None
}
