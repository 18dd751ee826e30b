//! Matrix products with bf16 operands and f32 accumulation, the `bf16`
//! precision of docs/ALGORITHM.md section 14. (Long file: the kernel, the
//! emulation that is its oracle, the packing in both forms and the tests
//! pinning them to each other belong together; the tests are a third.)
//!
//! ```text
//! dst  = P(lhs, rhs)          (Accum::Replace)
//! dst += P(lhs, rhs)          (Accum::Add: one f32 addition per entry)
//! P(a, b)[i, j] = acc_K,  acc_0 = 0,
//! acc_{p+1} = ftz(ftz(acc_p + a'[i, 2p+1] b'[2p+1, j]) + a'[i, 2p] b'[2p, j])
//! ```
//!
//! where `x' = bf16(x)` rounds an f32 to the nearest bf16 (8 significant
//! bits; ties to even; zero and subnormal inputs become a zero of the same
//! sign; NaN stays a quiet NaN), `K = ceil(k / 2)` pairs (an odd `k` pads
//! with a zero), every sum is rounded to nearest f32 and `ftz` turns a
//! result below f32's smallest normal into a zero of its sign. A product of
//! two bf16 values is exact in f32, so each step has one rounding. This is
//! the arithmetic of the AVX512_BF16 instructions (`VCVTNE2PS2BF16`,
//! `VDPBF16PS`: a pair of products into each f32 lane), and both paths
//! here compute it:
//!
//! - the kernel ([`kernel_available`]): operands packed into pair-
//!   interleaved panels, a register tile of `MR x NR` outputs
//!   (`MR = 32` rows as two 16-lane vectors, `NR = 12` columns broadcast),
//!   `VDPBF16PS` per pair; chosen at run time on CPUs with AVX512_BF16;
//! - the emulation: the same packed panels, the same formula in scalar f32
//!   code, on every CPU. Tests pin the two to each other bit for bit and
//!   the emulation to f32 products of rounded operands.
//!
//! Each entry's sum runs over the pairs in order from the first, whatever
//! the tiling, so the result does not depend on the matrix sizes around it
//! or on which path ran.

use faer::{Accum, MatMut, MatRef};
use std::cell::RefCell;

pub mod chain;

/// Rows of a register tile (two 16-lane vectors).
pub const MR: usize = 32;
/// Columns of a register tile.
pub const NR: usize = 12;

/// `x` rounded to bf16, as its 16 bits (module docs: ties to even,
/// subnormals to signed zero, NaN quiet).
#[inline(always)]
pub fn bf16_bits(x: f32) -> u16 {
    let b = x.to_bits();
    if b & 0x7f80_0000 == 0 {
        return ((b >> 16) & 0x8000) as u16;
    }
    if b & 0x7fff_ffff > 0x7f80_0000 {
        return ((b >> 16) | 0x0040) as u16;
    }
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// The f32 value of bf16 bits.
#[inline(always)]
pub fn bf16_value(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

/// `x` rounded to the nearest bf16, as an f32.
#[inline(always)]
pub fn round_bf16(x: f32) -> f32 {
    bf16_value(bf16_bits(x))
}

#[inline(always)]
fn ftz(x: f32) -> f32 {
    if x.abs() < f32::MIN_POSITIVE {
        f32::from_bits(x.to_bits() & 0x8000_0000)
    } else {
        x
    }
}

/// Whether the AVX512_BF16 kernel runs: the CPU has AVX-512F and
/// AVX512_BF16, and the environment variable `DAC_EMULATE_BF16` is unset
/// or `0` (set it to time or test the emulation on such a CPU). Read once.
pub fn kernel_available() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| {
        let emulate = std::env::var("DAC_EMULATE_BF16").is_ok_and(|v| v != "0");
        !emulate && cpu_has_bf16()
    })
}

/// Whether the CPU has AVX-512F and AVX512_BF16 (whatever the environment
/// says).
pub fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Which bf16 product path runs: `"avx512bf16"` or `"emulated"`.
pub fn bf16_path() -> &'static str {
    if kernel_available() {
        "avx512bf16"
    } else {
        "emulated"
    }
}

/// Two bf16 values in one word, the pair layout of `VDPBF16PS`: the
/// even-indexed element in the low half.
#[inline(always)]
fn pair(lo: f32, hi: f32) -> u32 {
    bf16_bits(lo) as u32 | (bf16_bits(hi) as u32) << 16
}

/// Element `(i, j)` of a view through its strides (no bounds check: the
/// callers stay inside the view).
#[inline(always)]
unsafe fn at(p: *const f32, rs: isize, cs: isize, i: usize, j: usize) -> f32 {
    unsafe { *p.offset(i as isize * rs + j as isize * cs) }
}

/// `out[i] = pair(x[i], y[i])` (`y` absent: 0) for `i < out.len()`, in
/// scalar code: the emulation's packing, and the oracle of [`avx::zip`].
fn zip_pairs(x: &[f32], y: Option<&[f32]>, out: &mut [u32]) {
    match y {
        Some(y) => {
            for ((d, &a), &b) in out.iter_mut().zip(x).zip(y) {
                *d = pair(a, b);
            }
        }
        None => {
            for (d, &a) in out.iter_mut().zip(x) {
                *d = pair(a, 0.0);
            }
        }
    }
}

/// `out[p] = pair(x[2p], x[2p + 1])` (0 past the run) for
/// `p < out.len() = ceil(x.len() / 2)`, in scalar code (the oracle of
/// [`avx::run`]).
fn run_pairs(x: &[f32], out: &mut [u32]) {
    for (p, d) in out.iter_mut().enumerate() {
        let hi = x.get(2 * p + 1).copied().unwrap_or(0.0);
        *d = pair(x[2 * p], hi);
    }
}

/// A column (`rs == 1`) or row (`cs == 1`) of a view as a slice.
///
/// # Safety
/// The `len` entries from `(i, j)` along unit stride are inside the view.
unsafe fn run_at<'a>(
    p: *const f32,
    rs: isize,
    cs: isize,
    i: usize,
    j: usize,
    len: usize,
) -> &'a [f32] {
    unsafe { std::slice::from_raw_parts(p.offset(i as isize * rs + j as isize * cs), len) }
}

/// Sizes a packing buffer to `len` words of panels `width` wide with `kp`
/// pairs each, without clearing it: the packers write every entry of the
/// matrix, so only the last panel's `width - last` entries past the matrix
/// (`last` > 0 when the last panel is partial) are zeroed here. (Zeroing
/// the whole buffer first cost as much memory traffic as the packing.)
fn size_for_packing(out: &mut Vec<u32>, len: usize, kp: usize, width: usize, last: usize) {
    out.resize(len, 0);
    if last > 0 {
        let start = len - kp * width;
        for p in 0..kp {
            out[start + p * width + last..start + (p + 1) * width].fill(0);
        }
    }
}

/// Packs `a` (`m x k`) into panels of [`MR`] rows: panel `q`, pair `p`,
/// row `r` at `(q K + p) MR + r` holds `pair(a[q MR + r, 2p], a[.., 2p+1])`,
/// zero past the matrix.
fn pack_lhs(a: MatRef<'_, f32>, vector: bool, out: &mut Vec<u32>, run: &mut Vec<u32>) {
    let (m, k) = (a.nrows(), a.ncols());
    let kp = k.div_ceil(2);
    let panels = m.div_ceil(MR);
    size_for_packing(out, panels * kp * MR, kp, MR, m % MR);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `vector` only on CPUs with the features; `out` sized above.
    if vector && unsafe { avx::pack_lhs(a, out) } {
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = vector; // the scalar packers are the only ones here
    let (p0, rs, cs) = (a.as_ptr(), a.row_stride(), a.col_stride());
    for q in 0..panels {
        let rows = MR.min(m - q * MR);
        let base = &mut out[q * kp * MR..(q + 1) * kp * MR];
        if rs == 1 {
            // Column-major: two column pieces zipped per pair.
            for p in 0..kp {
                let (k0, k1) = (2 * p, 2 * p + 1);
                // SAFETY: rows q MR .. + rows of columns k0, k1 < k.
                let x = unsafe { run_at(p0, rs, cs, q * MR, k0, rows) };
                let y = (k1 < k).then(|| unsafe { run_at(p0, rs, cs, q * MR, k1, rows) });
                zip_pairs(x, y, &mut base[p * MR..p * MR + rows]);
            }
        } else if cs == 1 {
            // Row-major (a transposed view): each row's pairs, spread.
            run.resize(kp, 0);
            for r in 0..rows {
                // SAFETY: row q MR + r < m, columns 0 .. k.
                let x = unsafe { run_at(p0, rs, cs, q * MR + r, 0, k) };
                run_pairs(x, run);
                for (p, &w) in run.iter().enumerate() {
                    base[p * MR + r] = w;
                }
            }
        } else {
            for p in 0..kp {
                for (r, d) in base[p * MR..p * MR + rows].iter_mut().enumerate() {
                    let (i, k0, k1) = (q * MR + r, 2 * p, 2 * p + 1);
                    // SAFETY: i < m, k0 < k, and k1 only when < k.
                    let x = unsafe { at(p0, rs, cs, i, k0) };
                    let y = if k1 < k {
                        unsafe { at(p0, rs, cs, i, k1) }
                    } else {
                        0.0
                    };
                    *d = pair(x, y);
                }
            }
        }
    }
}

/// Packs `b` (`k x n`) into panels of [`NR`] columns: panel `q`, pair `p`,
/// column `c` at `(q K + p) NR + c` holds `pair(b[2p, q NR + c], b[2p+1, ..])`,
/// zero past the matrix.
fn pack_rhs(b: MatRef<'_, f32>, vector: bool, out: &mut Vec<u32>, run: &mut Vec<u32>) {
    let (k, n) = (b.nrows(), b.ncols());
    let kp = k.div_ceil(2);
    let panels = n.div_ceil(NR);
    size_for_packing(out, panels * kp * NR, kp, NR, n % NR);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: as in `pack_lhs`.
    if vector && unsafe { avx::pack_rhs(b, out) } {
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = vector; // the scalar packers are the only ones here
    let (p0, rs, cs) = (b.as_ptr(), b.row_stride(), b.col_stride());
    for q in 0..panels {
        let cols = NR.min(n - q * NR);
        let base = &mut out[q * kp * NR..(q + 1) * kp * NR];
        if rs == 1 {
            // Column-major: each column's pairs, spread.
            run.resize(kp, 0);
            for c in 0..cols {
                // SAFETY: column q NR + c < n, rows 0 .. k.
                let x = unsafe { run_at(p0, rs, cs, 0, q * NR + c, k) };
                run_pairs(x, run);
                for (p, &w) in run.iter().enumerate() {
                    base[p * NR + c] = w;
                }
            }
        } else if cs == 1 {
            // Row-major (a transposed view): two row pieces zipped per pair.
            for p in 0..kp {
                let (k0, k1) = (2 * p, 2 * p + 1);
                // SAFETY: columns q NR .. + cols of rows k0, k1 < k.
                let x = unsafe { run_at(p0, rs, cs, k0, q * NR, cols) };
                let y = (k1 < k).then(|| unsafe { run_at(p0, rs, cs, k1, q * NR, cols) });
                zip_pairs(x, y, &mut base[p * NR..p * NR + cols]);
            }
        } else {
            for c in 0..cols {
                for p in 0..kp {
                    let (j, k0, k1) = (q * NR + c, 2 * p, 2 * p + 1);
                    // SAFETY: k0 < k, j < n, and k1 only when < k.
                    let x = unsafe { at(p0, rs, cs, k0, j) };
                    let y = if k1 < k {
                        unsafe { at(p0, rs, cs, k1, j) }
                    } else {
                        0.0
                    };
                    base[p * NR + c] = pair(x, y);
                }
            }
        }
    }
}

/// One `MR x NR` tile by the module's formula in scalar code: `a` is a
/// packed lhs panel, `b` a packed rhs panel, both of `kp` pairs; writes
/// `rows x cols` entries of the column-major `c` (column stride `ldc`).
///
/// # Safety
/// `c` must be valid for `rows` entries in each of `cols` columns spaced
/// `ldc` apart.
#[allow(clippy::too_many_arguments)]
unsafe fn tile_emulated(
    kp: usize,
    a: &[u32],
    b: &[u32],
    c: *mut f32,
    ldc: usize,
    rows: usize,
    cols: usize,
    add: bool,
) {
    for j in 0..cols {
        let mut acc = [0f32; MR];
        for p in 0..kp {
            let y = b[p * NR + j];
            let (y_lo, y_hi) = (f32::from_bits(y << 16), f32::from_bits(y & 0xffff_0000));
            for (s, &x) in acc.iter_mut().zip(&a[p * MR..(p + 1) * MR]) {
                let (x_lo, x_hi) = (f32::from_bits(x << 16), f32::from_bits(x & 0xffff_0000));
                *s = ftz(ftz(*s + x_hi * y_hi) + x_lo * y_lo);
            }
        }
        for (r, &s) in acc.iter().enumerate().take(rows) {
            // SAFETY: r < rows, j < cols (the caller's contract).
            let d = unsafe { &mut *c.add(j * ldc + r) };
            *d = if add { *d + s } else { s };
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{MR, NR};
    use crate::tensor::avx512;
    use std::arch::x86_64::*;

    /// Columns of the narrow tile (see [`tile`]).
    pub(super) const NARROW: usize = 4;

    /// The `MR x NR` accumulators of one tile: `(acc0[j], acc1[j])` hold
    /// rows 0..16 and 16..32 of column j (the first `nc` columns only, when
    /// given), after `kp` pairs of `VDPBF16PS`
    /// (one pair of row vectors loaded and NR column pairs broadcast per
    /// pair index). A macro so that every tile function keeps the 24
    /// accumulators in registers under its own target features.
    macro_rules! accumulate {
        ($kp:expr, $a:expr, $b:expr) => {
            accumulate!($kp, $a, $b, NR)
        };
        ($kp:expr, $a:expr, $b:expr, $nc:expr) => {{
            let (kp, a, b): (usize, *const u32, *const u32) = ($kp, $a, $b);
            let mut acc0 = [_mm512_setzero_ps(); NR];
            let mut acc1 = [_mm512_setzero_ps(); NR];
            for p in 0..kp {
                // SAFETY: p < kp, so these reads are inside the panels.
                let (x0, x1, bp) = unsafe {
                    let ap = a.add(p * MR);
                    (
                        m512bh(_mm512_loadu_si512(ap.cast())),
                        m512bh(_mm512_loadu_si512(ap.add(16).cast())),
                        b.add(p * NR),
                    )
                };
                for j in 0..$nc {
                    let y = m512bh(_mm512_set1_epi32(unsafe { *bp.add(j) } as i32));
                    acc0[j] = _mm512_dpbf16_ps(acc0[j], x0, y);
                    acc1[j] = _mm512_dpbf16_ps(acc1[j], x1, y);
                }
            }
            (acc0, acc1)
        }};
    }
    /// The tile of [`super::tile_emulated`] with `VDPBF16PS`: 2 x NC
    /// accumulators in registers, one pair of rows-vectors loaded and NC
    /// column pairs broadcast per pair index; NC = [`NR`], or [`NARROW`]
    /// for a tile of at most that many columns (the last layers: one Q
    /// value, a few action entries), which skips the columns past the
    /// matrix instead of computing them.
    ///
    /// # Safety
    /// The CPU has AVX-512F and AVX512_BF16; `a` holds `kp MR` words, `b`
    /// `kp NR`; `c` as in `tile_emulated`; `cols <= NC <= NR`.
    #[target_feature(enable = "avx512f,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn tile<const NC: usize>(
        kp: usize,
        a: *const u32,
        b: *const u32,
        c: *mut f32,
        ldc: usize,
        rows: usize,
        cols: usize,
        add: bool,
    ) {
        debug_assert!(cols <= NC && NC <= NR);
        let (acc0, acc1) = accumulate!(kp, a, b, NC);
        let (m0, m1) = (first(rows), first(rows.saturating_sub(16)));
        for j in 0..cols.min(NC) {
            // SAFETY: masked to the `rows` entries of column j < cols.
            unsafe {
                let d0 = c.add(j * ldc);
                let d1 = d0.add(16);
                let (mut v0, mut v1) = (acc0[j], acc1[j]);
                if add {
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, d0));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, d1));
                }
                _mm512_mask_storeu_ps(d0, m0, v0);
                _mm512_mask_storeu_ps(d1, m1, v1);
            }
        }
    }

    /// One tile of a hidden layer written as the next layer's left
    /// operand: with `v = (acc + e[r, j]) + bias[j]` per column (f32; the
    /// term `e` only where `extra` is not null: `e[r, j] = extra[j ld + r]`,
    /// the first layer's per-state share), `y = mish(v)`
    /// by the AVX-512 Mish kernel ([`crate::tensor::avx512::mish`]), rows
    /// past `rows` set to zero, and columns `2c, 2c + 1` (a zero column
    /// past `cols`) converted and interleaved into the `ceil(cols / 2)`
    /// pairs of `MR` words each at `out` (the layout of
    /// [`super::pack_lhs`]: pair after pair, `MR` rows each).
    ///
    /// # Safety
    /// The CPU has AVX-512F/BW and AVX512_BF16; `a`, `b` as in [`tile`];
    /// `bias` holds `cols` values; `extra`, when not null, `rows` values
    /// in each of `cols` columns `ld` apart; `out` has room for
    /// `ceil(cols / 2) MR` words.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn tile_mish_packed(
        kp: usize,
        a: *const u32,
        b: *const u32,
        (extra, ld): (*const f32, usize),
        bias: *const f32,
        out: *mut u32,
        rows: usize,
        cols: usize,
    ) {
        let (mut acc0, mut acc1) = accumulate!(kp, a, b);
        let (m0, m1) = (first(rows), first(rows.saturating_sub(16)));
        let mut y0 = [_mm512_setzero_ps(); NR];
        let mut y1 = [_mm512_setzero_ps(); NR];
        for j in 0..cols {
            if !extra.is_null() {
                // SAFETY: masked to the `rows` entries of column j < cols.
                unsafe {
                    let e = extra.add(j * ld);
                    acc0[j] = _mm512_add_ps(acc0[j], _mm512_maskz_loadu_ps(m0, e));
                    acc1[j] = _mm512_add_ps(acc1[j], _mm512_maskz_loadu_ps(m1, e.add(16)));
                }
            }
            // SAFETY: j < cols entries of `bias`.
            let c = _mm512_set1_ps(unsafe { *bias.add(j) });
            let (v0, v1) = (_mm512_add_ps(acc0[j], c), _mm512_add_ps(acc1[j], c));
            y0[j] = _mm512_maskz_mov_ps(m0, avx512::mish(v0));
            y1[j] = _mm512_maskz_mov_ps(m1, avx512::mish(v1));
        }
        for q in 0..cols.div_ceil(2) {
            let (lo, hi) = (2 * q, 2 * q + 1);
            for (half, y) in [&y0, &y1].into_iter().enumerate() {
                let w = interleave(y[lo], y[hi]);
                // SAFETY: pair q < ceil(cols / 2), 16 words of its MR.
                unsafe { _mm512_storeu_si512(out.add(q * MR + 16 * half).cast(), w) };
            }
        }
    }

    /// `x` and `y` (16 lanes each) rounded to bf16 and interleaved: word i
    /// of the result is the pair `(x_i, y_i)`, `x_i` in the low half (16-bit
    /// lane 2i from lane i of the conversion, 2i + 1 from lane 16 + i).
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    fn interleave(x: __m512, y: __m512) -> __m512i {
        let idx = _mm512_set_epi16(
            31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20,
            4, 19, 3, 18, 2, 17, 1, 16, 0,
        );
        // SAFETY: both are 512-bit plain vectors.
        let h: __m512i = unsafe { std::mem::transmute(_mm512_cvtne2ps_pbh(y, x)) };
        _mm512_permutexvar_epi16(idx, h)
    }

    /// Lane mask of the first `n` (at most 16) lanes.
    #[inline(always)]
    fn first(n: usize) -> __mmask16 {
        if n >= 16 {
            0xffff
        } else {
            ((1u32 << n) - 1) as u16
        }
    }

    /// [`super::zip_pairs`] with `VCVTNE2PS2BF16` and a 16-bit interleave.
    ///
    /// # Safety
    /// The CPU has AVX-512F/BW and AVX512_BF16.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    pub(super) unsafe fn zip(x: &[f32], y: Option<&[f32]>, out: &mut [u32]) {
        let n = out.len();
        assert!(x.len() >= n && y.is_none_or(|y| y.len() >= n));
        let mut i = 0;
        while i < n {
            let mask = first(n - i);
            // SAFETY: masked to the n - i entries left in each slice.
            unsafe {
                let a = _mm512_maskz_loadu_ps(mask, x.as_ptr().add(i));
                let b = match y {
                    Some(y) => _mm512_maskz_loadu_ps(mask, y.as_ptr().add(i)),
                    None => _mm512_setzero_ps(),
                };
                let w = interleave(a, b);
                _mm512_mask_storeu_epi32(out.as_mut_ptr().add(i).cast(), mask, w);
            }
            i += 16;
        }
    }

    /// The 16 pairs of `x[o .. o + 32]` (zeros past the run) with
    /// `VCVTNE2PS2BF16`: 32 values in order are 16 pairs in order.
    ///
    /// # Safety
    /// The CPU has AVX-512F and AVX512_BF16; `o <= x.len()`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pairs16(x: &[f32], o: usize) -> __m512i {
        let n = x.len() - o;
        let (m0, m1) = (first(n), first(n.saturating_sub(16)));
        // SAFETY: masked to the n entries left.
        unsafe {
            let a = _mm512_maskz_loadu_ps(m0, x.as_ptr().add(o));
            let b = _mm512_maskz_loadu_ps(m1, x.as_ptr().add(o + 16.min(n)));
            std::mem::transmute(_mm512_cvtne2ps_pbh(b, a))
        }
    }

    /// [`super::run_pairs`] by [`pairs16`] (the conversion's test).
    ///
    /// # Safety
    /// The CPU has AVX-512F and AVX512_BF16.
    #[cfg(test)]
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    pub(super) unsafe fn run(x: &[f32], out: &mut [u32]) {
        let n = x.len();
        assert!(out.len() == n.div_ceil(2));
        for i in (0..n).step_by(32) {
            // SAFETY: i < n; out has ceil(n / 2) words, masked to those left.
            unsafe {
                let h = pairs16(x, i);
                let m = first((n - i).div_ceil(2));
                _mm512_mask_storeu_epi32(out.as_mut_ptr().add(i / 2).cast(), m, h);
            }
        }
    }

    /// [`super::pack_lhs`]'s two unit-stride cases with the loops and the
    /// conversions in one function (a call per piece costs more than the
    /// piece). Returns false for other layouts.
    ///
    /// # Safety
    /// The CPU has AVX-512F/BW and AVX512_BF16; `out` is sized as
    /// `pack_lhs` sizes it, its padding zeroed.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    pub(super) unsafe fn pack_lhs(a: faer::MatRef<'_, f32>, out: &mut [u32]) -> bool {
        let (m, k) = (a.nrows(), a.ncols());
        let kp = k.div_ceil(2);
        let (p0, rs, cs) = (a.as_ptr(), a.row_stride(), a.col_stride());
        if rs != 1 && cs != 1 {
            return false;
        }
        let panels = m.div_ceil(MR);
        if rs == 1 {
            // Column pieces of GROUP panels at a time: 1 kB contiguous reads
            // that the prefetcher follows, writes within 8 panels.
            const GROUP: usize = 8;
            for g in (0..panels).step_by(GROUP) {
                for p in 0..kp {
                    let (k0, k1) = (2 * p, 2 * p + 1);
                    for q in g..panels.min(g + GROUP) {
                        let rows = MR.min(m - q * MR);
                        // SAFETY: rows q MR .. + rows of columns k0, k1 < k.
                        let x = unsafe { super::run_at(p0, rs, cs, q * MR, k0, rows) };
                        let y = (k1 < k)
                            .then(|| unsafe { super::run_at(p0, rs, cs, q * MR, k1, rows) });
                        let at = (q * kp + p) * MR;
                        unsafe { zip(x, y, &mut out[at..at + rows]) };
                    }
                }
            }
            return true;
        }
        for q in 0..panels {
            let rows = MR.min(m - q * MR);
            let base = &mut out[q * kp * MR..(q + 1) * kp * MR];
            let mut xs: [&[f32]; MR] = [&[]; MR];
            for (r, x) in xs.iter_mut().enumerate().take(rows) {
                // SAFETY: row q MR + r < m, columns 0 .. k.
                *x = unsafe { super::run_at(p0, rs, cs, q * MR + r, 0, k) };
            }
            unsafe { spread(&xs[..rows], k, MR, base) };
        }
        true
    }

    /// `out[p width + i] = pair(x_i[2p], x_i[2p + 1])` (0 past `k`) for the
    /// runs `x_i` (`k` floats each, at most `width` of them) and every pair
    /// `p`: a panel of [`super::pack_lhs`] (`width = MR`, runs = rows) or
    /// [`super::pack_rhs`] (`width = NR`, runs = columns) from runs along
    /// `k`. Blocks of 16 pairs: each run's 16 pairs converted at once into a
    /// small buffer, then the block's `16 width` words written in order, so
    /// the writes stay within a few cache lines instead of striding across
    /// the whole panel once per run.
    ///
    /// # Safety
    /// The CPU has AVX-512F/BW and AVX512_BF16; every run holds `k` floats;
    /// `out` holds `ceil(k / 2) width` words.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn spread(xs: &[&[f32]], k: usize, width: usize, out: &mut [u32]) {
        let kp = k.div_ceil(2);
        assert!(xs.len() <= width && out.len() >= kp * width);
        let mut tmp = [0u32; 16 * MR];
        for p0 in (0..kp).step_by(16) {
            for (i, x) in xs.iter().enumerate() {
                // SAFETY: 2 p0 < k = x.len(); tmp has room for 16 words at
                // 16 i (i < width <= MR).
                unsafe {
                    let h = pairs16(x, 2 * p0);
                    _mm512_storeu_si512(tmp.as_mut_ptr().add(16 * i).cast(), h);
                }
            }
            for pl in 0..16.min(kp - p0) {
                let row = &mut out[(p0 + pl) * width..(p0 + pl) * width + xs.len()];
                for (i, d) in row.iter_mut().enumerate() {
                    *d = tmp[16 * i + pl];
                }
            }
        }
    }

    /// [`super::pack_rhs`]'s two unit-stride cases, as [`pack_lhs`].
    ///
    /// # Safety
    /// As [`pack_lhs`].
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    pub(super) unsafe fn pack_rhs(b: faer::MatRef<'_, f32>, out: &mut [u32]) -> bool {
        let (k, n) = (b.nrows(), b.ncols());
        let kp = k.div_ceil(2);
        let (p0, rs, cs) = (b.as_ptr(), b.row_stride(), b.col_stride());
        if rs != 1 && cs != 1 {
            return false;
        }
        for q in 0..n.div_ceil(NR) {
            let cols = NR.min(n - q * NR);
            let base = &mut out[q * kp * NR..(q + 1) * kp * NR];
            // SAFETY (both branches): every slice is inside the view.
            if rs == 1 {
                let mut xs: [&[f32]; NR] = [&[]; NR];
                for (c, x) in xs.iter_mut().enumerate().take(cols) {
                    *x = unsafe { super::run_at(p0, rs, cs, 0, q * NR + c, k) };
                }
                unsafe { spread(&xs[..cols], k, NR, base) };
            } else {
                for p in 0..kp {
                    let (k0, k1) = (2 * p, 2 * p + 1);
                    let x = unsafe { super::run_at(p0, rs, cs, k0, q * NR, cols) };
                    let y =
                        (k1 < k).then(|| unsafe { super::run_at(p0, rs, cs, k1, q * NR, cols) });
                    unsafe { zip(x, y, &mut base[p * NR..p * NR + cols]) };
                }
            }
        }
        true
    }

    #[inline(always)]
    fn m512bh(x: __m512i) -> __m512bh {
        // SAFETY: both are 512-bit plain vectors.
        unsafe { std::mem::transmute(x) }
    }
}

/// Per-thread scratch of [`product`]: the packed lhs and rhs, one run of
/// pairs, and the column-major output of a destination with other strides.
#[derive(Default)]
struct Scratch {
    lhs: Vec<u32>,
    rhs: Vec<u32>,
    run: Vec<u32>,
    out: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// `dst = P(lhs, rhs)` or `dst += P(lhs, rhs)` (module docs), on the kernel
/// where the CPU has it. Panics when the shapes do not fit.
pub fn product(dst: MatMut<'_, f32>, acc: Accum, lhs: MatRef<'_, f32>, rhs: MatRef<'_, f32>) {
    product_on(kernel_available(), dst, acc, lhs, rhs)
}

/// `dst (+)= round(lhs) round(rhs)` in `T`'s own arithmetic (faer): the
/// bf16 precision of an f64 network, where only the operands' rounding is
/// defined.
pub fn product_rounded<T: crate::tensor::Float>(
    dst: MatMut<'_, T>,
    acc: Accum,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
) {
    let round = |m: MatRef<'_, T>| {
        crate::tensor::Tensor::from_fn(m.nrows(), m.ncols(), |i, j| {
            T::from_f64(round_bf16(m[(i, j)].to_f64() as f32) as f64)
        })
    };
    let (l, r) = (round(lhs), round(rhs));
    faer::linalg::matmul::matmul(dst, acc, l.as_mat(), r.as_mat(), T::ONE, faer::Par::Seq);
}

/// [`product`] on the emulation, whatever the CPU has (the tests' oracle).
pub fn product_emulated(
    dst: MatMut<'_, f32>,
    acc: Accum,
    lhs: MatRef<'_, f32>,
    rhs: MatRef<'_, f32>,
) {
    product_on(false, dst, acc, lhs, rhs)
}

/// Every tile of `P(a, b)` for packed `a` (`m x k`) and `b` (`k x n`),
/// stored into (or, with `add`, added to) the column-major `c`, on the
/// kernel or the emulation.
///
/// # Safety
/// `c` is valid for `m` entries in each of `n` columns spaced `ldc` apart;
/// `kernel` only where the CPU has the features; the panels were packed
/// for these sizes.
unsafe fn tiles(
    kernel: bool,
    pa: &[u32],
    pb: &[u32],
    (m, k, n): (usize, usize, usize),
    c: *mut f32,
    ldc: usize,
    add: bool,
) {
    let kp = k.div_ceil(2);
    for qi in 0..m.div_ceil(MR) {
        let rows = MR.min(m - qi * MR);
        let a = &pa[qi * kp * MR..(qi + 1) * kp * MR];
        for qj in 0..n.div_ceil(NR) {
            let cols = NR.min(n - qj * NR);
            let b = &pb[qj * kp * NR..(qj + 1) * kp * NR];
            // SAFETY: the tile's rows qi MR .. + rows and columns
            // qj NR .. + cols are inside the m x n output at `c`.
            let cij = unsafe { c.add(qj * NR * ldc + qi * MR) };
            #[cfg(target_arch = "x86_64")]
            if kernel {
                let (a, b) = (a.as_ptr(), b.as_ptr());
                // SAFETY: the caller's contract on `kernel`; cols <= NC.
                unsafe {
                    if cols <= avx::NARROW {
                        avx::tile::<{ avx::NARROW }>(kp, a, b, cij, ldc, rows, cols, add)
                    } else {
                        avx::tile::<NR>(kp, a, b, cij, ldc, rows, cols, add)
                    }
                };
                continue;
            }
            let _ = kernel;
            // SAFETY: as above.
            unsafe { tile_emulated(kp, a, b, cij, ldc, rows, cols, add) };
        }
    }
}

fn product_on(
    kernel: bool,
    mut dst: MatMut<'_, f32>,
    acc: Accum,
    lhs: MatRef<'_, f32>,
    rhs: MatRef<'_, f32>,
) {
    let (m, k, n) = (lhs.nrows(), lhs.ncols(), rhs.ncols());
    assert!(
        rhs.nrows() == k && dst.nrows() == m && dst.ncols() == n,
        "bf16 product: {m}x{k} times {}x{n} into {}x{}",
        rhs.nrows(),
        dst.nrows(),
        dst.ncols()
    );
    if m == 0 || n == 0 {
        return;
    }
    let add = matches!(acc, Accum::Add);
    SCRATCH.with_borrow_mut(|sc| {
        let Scratch {
            lhs: pa,
            rhs: pb,
            run,
            out: tmp,
        } = sc;
        pack_lhs(lhs, kernel, pa, run);
        pack_rhs(rhs, kernel, pb, run);
        // The tiles write columns with unit row stride; any other layout
        // goes through a column-major scratch matrix.
        let direct = dst.row_stride() == 1 && dst.col_stride() >= 0;
        let (c, ldc, add_tile) = if direct {
            (dst.as_ptr_mut(), dst.col_stride() as usize, add)
        } else {
            tmp.clear();
            tmp.resize(m * n, 0.0);
            (tmp.as_mut_ptr(), m, false)
        };
        // SAFETY: `c` holds the m x n output with column stride `ldc`.
        unsafe { tiles(kernel, pa, pb, (m, k, n), c, ldc, add_tile) };
        if !direct {
            for j in 0..n {
                for i in 0..m {
                    let v = tmp[j * m + i];
                    let d = dst.as_mut().get_mut(i, j);
                    *d = if add { *d + v } else { v };
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::{Rng, Tensor};

    fn random(rows: usize, cols: usize, rng: &mut Rng) -> Tensor<f32> {
        Tensor::randn(rows, cols, rng)
    }

    /// The rounding against its definition: the nearest of the two bf16
    /// neighbours, ties to the even one.
    #[test]
    fn rounding_is_nearest_even() {
        let mut rng = Rng::new(3);
        for _ in 0..20_000 {
            let x = (rng.normal() * 10f64.powi((rng.uniform(-30.0, 30.0)) as i32)) as f32;
            let lo = f32::from_bits(x.to_bits() & 0xffff_0000);
            let hi = f32::from_bits((x.to_bits() & 0xffff_0000) + 0x1_0000);
            let r = round_bf16(x);
            let (dl, dh) = ((x - lo).abs(), (hi - x).abs());
            let want = if dl < dh {
                lo
            } else if dh < dl {
                hi
            } else if (lo.to_bits() >> 16) & 1 == 0 {
                lo
            } else {
                hi
            };
            assert_eq!(r.to_bits(), want.to_bits(), "x = {x:e}");
        }
        assert_eq!(round_bf16(1e-40).to_bits(), 0);
        assert_eq!(round_bf16(-1e-40).to_bits(), 0x8000_0000);
        assert!(round_bf16(f32::NAN).is_nan());
        assert_eq!(round_bf16(f32::INFINITY), f32::INFINITY);
        assert_eq!(round_bf16(f32::MAX), f32::INFINITY);
    }

    /// The emulation against f32 products of the rounded operands (faer),
    /// within the size of f32 sums taken in another order.
    #[test]
    fn emulation_is_the_product_of_rounded_operands() {
        let mut rng = Rng::new(5);
        for &(m, k, n) in &[
            (1, 1, 1),
            (10, 256, 256),
            (37, 19, 13),
            (64, 7, 25),
            (33, 300, 12),
        ] {
            let a = random(m, k, &mut rng);
            let b = random(k, n, &mut rng);
            let mut got = Tensor::<f32>::zeros(m, n);
            product_emulated(got.as_mat_mut(), Accum::Replace, a.as_mat(), b.as_mat());
            let ar = Tensor::from_fn(m, k, |i, j| round_bf16(a.get(i, j)) as f64);
            let br = Tensor::from_fn(k, n, |i, j| round_bf16(b.get(i, j)) as f64);
            let want = crate::tensor::product_new(ar.as_mat(), br.as_mat());
            for i in 0..m {
                for j in 0..n {
                    let scale: f64 = (0..k).map(|l| (ar.get(i, l) * br.get(l, j)).abs()).sum();
                    let err = (got.get(i, j) as f64 - want.get(i, j)).abs();
                    assert!(
                        err <= 1e-6 * scale.max(1e-30) * (k as f64).sqrt(),
                        "{m}x{k}x{n} at ({i},{j}): {} against {}",
                        got.get(i, j),
                        want.get(i, j)
                    );
                }
            }
        }
    }

    /// Transposed views, accumulation and a non-unit destination all give
    /// the entries of the plain product.
    #[test]
    fn views_and_accumulation_agree() {
        let mut rng = Rng::new(7);
        let (m, k, n) = (45, 33, 29);
        let a = random(m, k, &mut rng);
        let b = random(k, n, &mut rng);
        let at = a.transpose();
        let bt = b.transpose();
        let mut plain = Tensor::<f32>::zeros(m, n);
        product_emulated(plain.as_mat_mut(), Accum::Replace, a.as_mat(), b.as_mat());
        let mut viewed = Tensor::<f32>::zeros(m, n);
        product_emulated(
            viewed.as_mat_mut(),
            Accum::Replace,
            at.as_mat().transpose(),
            bt.as_mat().transpose(),
        );
        assert_eq!(plain, viewed);
        let mut acc = Tensor::<f32>::full(m, n, 0.5);
        product_emulated(acc.as_mat_mut(), Accum::Add, a.as_mat(), b.as_mat());
        for (x, y) in acc.data().iter().zip(plain.data()) {
            assert_eq!(*x, *y + 0.5);
        }
        let mut tr = Tensor::<f32>::zeros(n, m);
        product_emulated(
            tr.as_mat_mut().transpose_mut(),
            Accum::Replace,
            a.as_mat(),
            b.as_mat(),
        );
        assert_eq!(tr.transpose(), plain);
    }

    /// The conversion instruction rounds as `bf16_bits` does, bit for bit,
    /// over random bit patterns (NaNs, infinities, subnormals, ties) and
    /// run lengths around the vector width.
    #[test]
    fn conversion_instruction_matches_scalar_rounding() {
        if !cpu_has_bf16() {
            eprintln!("skipped: this CPU has no AVX512_BF16");
            return;
        }
        let mut rng = Rng::new(13);
        let mut vals: Vec<f32> = (0..4096)
            .map(|_| f32::from_bits(rng.uniform(0.0, 4294967296.0) as u64 as u32))
            .collect();
        vals.extend([
            0.0,
            -0.0,
            1e-40,
            -1e-40,
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::INFINITY,
            f32::NAN,
        ]);
        // Exact ties: the dropped half is 0x8000, kept part odd and even.
        vals.extend([f32::from_bits(0x3f80_8000), f32::from_bits(0x3f81_8000)]);
        for len in [1usize, 2, 15, 16, 17, 31, 32, 33, 100, vals.len()] {
            let x = &vals[..len];
            let y = &vals[vals.len() - len..];
            let (mut a, mut b) = (vec![0u32; len], vec![0u32; len]);
            // SAFETY: the CPU has the features (checked above).
            unsafe { avx::zip(x, Some(y), &mut a) };
            zip_pairs(x, Some(y), &mut b);
            assert_eq!(a, b, "zip of {len}");
            unsafe { avx::zip(x, None, &mut a) };
            zip_pairs(x, None, &mut b);
            assert_eq!(a, b, "zip of {len} with zeros");
            let (mut a, mut b) = (vec![0u32; len.div_ceil(2)], vec![0u32; len.div_ceil(2)]);
            unsafe { avx::run(x, &mut a) };
            run_pairs(x, &mut b);
            assert_eq!(a, b, "run of {len}");
        }
    }

    /// The AVX512_BF16 kernel equals the emulation bit for bit, at odd
    /// sizes, edge tiles, acting's m = 10 and the update's shapes.
    #[test]
    fn kernel_equals_emulation() {
        if !cpu_has_bf16() {
            eprintln!("skipped: this CPU has no AVX512_BF16 (the emulation runs everywhere)");
            return;
        }
        let mut rng = Rng::new(11);
        let shapes = [
            (1, 1, 1),
            (10, 20, 256),
            (10, 256, 256),
            (31, 17, 11),
            (33, 2, 13),
            (2560, 256, 256),
            (256, 2560, 256),
            (2560, 256, 3),
            (65, 255, 25),
        ];
        for &(m, k, n) in &shapes {
            let a = random(m, k, &mut rng);
            let b = random(k, n, &mut rng);
            // Row-major views too (X^T and W^T in the backward products):
            // the packers' other branches.
            let (at, bt) = (a.transpose(), b.transpose());
            let views = [
                (a.as_mat(), b.as_mat()),
                (at.as_mat().transpose(), bt.as_mat().transpose()),
            ];
            for ((lhs, rhs), acc) in views
                .into_iter()
                .flat_map(|v| [(v, Accum::Replace), (v, Accum::Add)])
            {
                let init = random(m, n, &mut rng);
                let mut fast = init.clone();
                let mut slow = init.clone();
                product_on(true, fast.as_mat_mut(), acc, lhs, rhs);
                product_emulated(slow.as_mat_mut(), acc, lhs, rhs);
                let same = fast
                    .data()
                    .iter()
                    .zip(slow.data())
                    .filter(|(x, y)| x.to_bits() == y.to_bits())
                    .count();
                assert_eq!(
                    same,
                    m * n,
                    "{m}x{k}x{n} {acc:?}: {} of {} entries differ",
                    m * n - same,
                    m * n
                );
            }
        }
    }
}
