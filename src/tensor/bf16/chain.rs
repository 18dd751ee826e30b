//! The forward chain of a bf16 MLP with its operands packed once, for the
//! passes that need no gradient (docs/ALGORITHM.md section 14):
//!
//! ```text
//! h_1'     = bf16(mish((x' W_x' + P[(row0 + r) mod B]) + c))   the first layer
//! h_{l+1}' = bf16(mish(h_l' W_l' + b_l))     hidden layers, l = 1 .. L-1
//! out      = h_L' W_L' + b_L                 the last layer, in f32
//! ```
//!
//! where the first layer's per-state share `P = s W_s` (B rows, one per
//! distinct state) and `c` (its bias, with the actor's time embedding) are
//! those of `dac::fused`'s repeated states.
//!
//! with `'` the bf16 rounding and each product the pair-ordered sum of the
//! module above. Two things differ from calling [`super::product`] layer
//! by layer, and neither changes a value:
//!
//! - the weights are packed once ([`PackedRhs`]) and reused by every block
//!   of rows and every diffusion step of a pass;
//! - on CPUs with AVX512_BF16 and the AVX-512 Mish kernel, a hidden layer's
//!   tile adds its bias, applies Mish and converts and interleaves its
//!   columns into the next layer's packed left operand while the
//!   accumulators are still in registers, so no f32 activation is stored
//!   and packed again. Elsewhere the tiles store f32, the Mish kernel runs
//!   over each column and the result is packed: the same arithmetic.
//!
//! The tests pin the chain to `product` + bias + Mish + pack, bit for bit.

use faer::{MatMut, MatRef};

use super::{MR, kernel_available, pack_lhs, pack_rhs, tiles};
use crate::tensor::Float;

/// A right operand (`k x n`, the weights of a layer) packed once.
#[derive(Clone, Debug)]
pub struct PackedRhs {
    k: usize,
    n: usize,
    words: Vec<u32>,
}

impl PackedRhs {
    /// `b` packed into the kernel's column panels.
    pub fn new(b: MatRef<'_, f32>) -> Self {
        let mut words = Vec::new();
        pack_rhs(b, kernel_available(), &mut words, &mut Vec::new());
        PackedRhs {
            k: b.nrows(),
            n: b.ncols(),
            words,
        }
    }
}

/// A left operand (`m x k`, a block of activations) in the kernel's row
/// panels; its buffers are reused from one packing to the next.
#[derive(Clone, Debug, Default)]
pub struct PackedLhs {
    m: usize,
    k: usize,
    words: Vec<u32>,
    run: Vec<u32>,
}

impl PackedLhs {
    /// Packs `a` into this buffer.
    pub fn pack(&mut self, a: MatRef<'_, f32>) {
        pack_lhs(a, kernel_available(), &mut self.words, &mut self.run);
        (self.m, self.k) = (a.nrows(), a.ncols());
    }

    /// Rows and columns of the matrix it holds.
    pub fn shape(&self) -> (usize, usize) {
        (self.m, self.k)
    }
}

/// The first layer's per-state share ([`mish_layer_packed`]): `p` is
/// `P`, `states x n` column-major, and row `r` of the layer adds row
/// `(row0 + r) mod states` of it.
#[derive(Clone, Copy, Debug)]
pub struct Shared<'a> {
    /// `P`, column-major.
    pub p: &'a [f32],
    /// Its rows B.
    pub states: usize,
    /// The first row's index in the repeated batch.
    pub row0: usize,
}

impl Shared<'_> {
    /// `P[(row0 + r) mod B, j]`.
    fn at(&self, r: usize, j: usize) -> f32 {
        self.p[j * self.states + (self.row0 + r) % self.states]
    }
}

/// Whether hidden layers take the in-register epilogue: the bf16 kernel
/// and the AVX-512 Mish kernel both run.
fn epilogue_in_registers() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        kernel_available() && crate::tensor::avx512::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn check(lhs: &PackedLhs, rhs: &PackedRhs, what: &str) {
    assert!(
        lhs.k == rhs.k,
        "bf16 {what}: {}x{} times {}x{}",
        lhs.m,
        lhs.k,
        rhs.k,
        rhs.n
    );
}

/// `dst = lhs' rhs'` (f32, column-major `m x n` with unit row stride).
pub fn product_packed(dst: MatMut<'_, f32>, lhs: &PackedLhs, rhs: &PackedRhs) {
    check(lhs, rhs, "product");
    let (m, n) = (lhs.m, rhs.n);
    assert!(
        dst.nrows() == m && dst.ncols() == n && dst.row_stride() == 1 && dst.col_stride() >= 0,
        "bf16 product: a {m}x{n} result into a {}x{} view of strides ({}, {})",
        dst.nrows(),
        dst.ncols(),
        dst.row_stride(),
        dst.col_stride()
    );
    if m == 0 || n == 0 {
        return;
    }
    let ldc = dst.col_stride() as usize;
    // SAFETY: `dst` is the m x n output with column stride `ldc`, and the
    // kernel runs only where `kernel_available` says the CPU has it.
    unsafe {
        tiles(
            kernel_available(),
            &lhs.words,
            &rhs.words,
            (m, lhs.k, n),
            dst.as_ptr_mut(),
            ldc,
            false,
        )
    };
}

/// `out = bf16(mish((lhs' rhs' + P) + bias))` packed as the next layer's
/// left operand, `bias` one value per column, the term `P` only with
/// `shared` (the first layer); `tmp` is scratch for the path without the
/// in-register epilogue.
pub fn mish_layer_packed(
    lhs: &PackedLhs,
    rhs: &PackedRhs,
    shared: Option<Shared<'_>>,
    bias: &[f32],
    out: &mut PackedLhs,
    tmp: &mut Vec<f32>,
) {
    let registers = epilogue_in_registers();
    mish_layer_on(
        kernel_available(),
        registers,
        lhs,
        rhs,
        shared,
        bias,
        out,
        tmp,
    )
}

/// [`mish_layer_packed`] on a chosen path: the tiles on the kernel or the
/// emulation (`kernel`), the in-register epilogue or the stored one
/// (`registers`, only with `kernel`). The packing of the inputs does not
/// depend on the path (the packers are pinned to each other).
#[allow(clippy::too_many_arguments)]
fn mish_layer_on(
    kernel: bool,
    registers: bool,
    lhs: &PackedLhs,
    rhs: &PackedRhs,
    shared: Option<Shared<'_>>,
    bias: &[f32],
    out: &mut PackedLhs,
    tmp: &mut Vec<f32>,
) {
    check(lhs, rhs, "layer");
    let (m, k, n) = (lhs.m, lhs.k, rhs.n);
    assert_eq!(
        bias.len(),
        n,
        "bf16 layer: {n} columns, {} biases",
        bias.len()
    );
    if let Some(sh) = shared {
        assert!(
            sh.states > 0 && sh.p.len() == sh.states * n,
            "bf16 layer: a shared term of {} values for {} states and {n} columns",
            sh.p.len(),
            sh.states
        );
    }
    if !(kernel && registers) || m == 0 || n == 0 {
        // The tiles write every entry (no accumulation): sized, not cleared.
        tmp.resize(m * n, 0.0);
        // SAFETY: `tmp` holds the m x n output, column-major.
        unsafe {
            tiles(
                kernel,
                &lhs.words,
                &rhs.words,
                (m, k, n),
                tmp.as_mut_ptr(),
                m.max(1),
                false,
            )
        };
        for (j, &c) in bias.iter().enumerate() {
            let col = &mut tmp[j * m..(j + 1) * m];
            if let Some(sh) = shared {
                for (r, v) in col.iter_mut().enumerate() {
                    *v += sh.at(r, j);
                }
            }
            <f32 as Float>::k_bias_mish(col, c);
        }
        let h = MatRef::from_column_major_slice(&tmp[..], m, n);
        out.pack(h);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        use super::NR;
        let (kp, np) = (k.div_ceil(2), n.div_ceil(2));
        let panels = m.div_ceil(MR);
        // Every word is written below: rows past m as zeros, the pair of
        // an odd last column with a zero.
        out.words.resize(panels * np * MR, 0);
        (out.m, out.k) = (m, n);
        // A tile's rows of the shared term when they wrap around B.
        let mut wrapped = [0f32; MR * NR];
        for qi in 0..panels {
            let rows = MR.min(m - qi * MR);
            let a = &lhs.words[qi * kp * MR..(qi + 1) * kp * MR];
            for qj in 0..n.div_ceil(NR) {
                let cols = NR.min(n - qj * NR);
                let b = &rhs.words[qj * kp * NR..(qj + 1) * kp * NR];
                let at = (qi * np + qj * NR / 2) * MR;
                let extra = match shared {
                    None => (std::ptr::null(), 0),
                    Some(sh) => {
                        let start = (sh.row0 + qi * MR) % sh.states;
                        if start + rows <= sh.states {
                            (sh.p[qj * NR * sh.states + start..].as_ptr(), sh.states)
                        } else {
                            for j in 0..cols {
                                for r in 0..rows {
                                    wrapped[j * MR + r] = sh.at(qi * MR + r, qj * NR + j);
                                }
                            }
                            (wrapped.as_ptr(), MR)
                        }
                    }
                };
                // SAFETY: the CPU has the features (the caller's `registers`);
                // `bias` has cols values from qj NR; `out` has the
                // ceil(cols / 2) MR words of these pairs from `at`.
                unsafe {
                    super::avx::tile_mish_packed(
                        kp,
                        a.as_ptr(),
                        b.as_ptr(),
                        extra,
                        bias.as_ptr().add(qj * NR),
                        out.words.as_mut_ptr().add(at),
                        rows,
                        cols,
                    )
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::{Rng, Tensor};
    use faer::Accum;

    /// The chain's two calls against `product`, then bias + Mish per
    /// column, then packing: equal bit for bit, over shapes with partial
    /// row panels, partial and odd column tiles, m = 10 (acting) and the
    /// update's 2,560 x 256 x 256; on the emulation, and where the CPU has
    /// them, on the kernel with the stored and the in-register epilogue.
    #[test]
    fn chain_equals_product_then_mish() {
        let mut rng = Rng::new(11);
        // (m, k, n, B, row0): B = 0 without the shared term; B = 1 (one
        // state), B inside a tile (rows wrap there), B a multiple of the
        // panel height, and the sampler's first layer (k = 3, 2,560 rows of
        // 256 states, its second block).
        for &(m, k, n, b, row0) in &[
            (1, 1, 1, 0, 0),
            (10, 256, 256, 1, 0),
            (37, 19, 13, 7, 5),
            (33, 256, 7, 0, 0),
            (64, 30, 24, 64, 0),
            (300, 6, 256, 100, 3),
            (2560, 256, 256, 0, 0),
            (2560, 3, 256, 256, 1280),
        ] {
            let a = Tensor::<f32>::randn(m, k, &mut rng);
            let w = Tensor::<f32>::randn(k, n, &mut rng);
            let bias: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
            let mut want = Tensor::<f32>::zeros(m, n);
            super::super::product(want.as_mat_mut(), Accum::Replace, a.as_mat(), w.as_mat());
            let mut lhs = PackedLhs::default();
            lhs.pack(a.as_mat());
            let rhs = PackedRhs::new(w.as_mat());
            let mut got = Tensor::<f32>::zeros(m, n);
            product_packed(got.as_mat_mut(), &lhs, &rhs);
            assert!(
                got.data()
                    .iter()
                    .zip(want.data())
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "product {m}x{k}x{n}"
            );
            let p: Vec<f32> = (0..b * n).map(|_| rng.normal() as f32).collect();
            let shared = (b > 0).then_some(Shared {
                p: &p,
                states: b,
                row0,
            });
            for (j, &c) in bias.iter().enumerate() {
                if let Some(sh) = shared {
                    for (r, v) in want.col_mut(j).iter_mut().enumerate() {
                        *v += sh.at(r, j);
                    }
                }
                <f32 as Float>::k_bias_mish(want.col_mut(j), c);
            }
            let mut want_packed = PackedLhs::default();
            want_packed.pack(want.as_mat());
            let kernel = kernel_available();
            for (kernel, registers) in [
                (false, false),
                (kernel, false),
                (kernel, epilogue_in_registers()),
            ] {
                let (mut out, mut tmp) = (PackedLhs::default(), Vec::new());
                mish_layer_on(
                    kernel, registers, &lhs, &rhs, shared, &bias, &mut out, &mut tmp,
                );
                assert_eq!(out.shape(), (m, n));
                assert_eq!(out.words.len(), want_packed.words.len(), "{m}x{k}x{n}");
                for (i, (x, y)) in out.words.iter().zip(&want_packed.words).enumerate() {
                    assert_eq!(
                        x, y,
                        "{m}x{k}x{n}, kernel {kernel}, registers {registers}: word {i}"
                    );
                }
            }
        }
    }
}
