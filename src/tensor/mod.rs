//! Dense 2-D matrices for the engine.
//!
//! A [`Tensor`] is a column-major `rows x cols` buffer: one row per sample
//! (batch rows), one column per feature. Column-major is faer's native
//! layout, so every tensor is a zero-copy faer `MatRef`/`MatMut` for the
//! matrix products, and each feature column is one contiguous slice for the
//! SIMD element kernels of [`Float`]: a bias broadcast adds one scalar to a
//! column, concatenating features appends columns, slicing features is a
//! sub-range.
//!
//! Products: [`product`] is faer's `dst (+)= lhs rhs` on views (a transpose
//! is a view), always with `Par::Seq` unless told otherwise (the engine
//! splits work across threads at a coarser grain). [`product_in`] takes a
//! [`Precision`]: `Bf16` rounds the operands to bf16 and accumulates in
//! f32 ([`bf16`]).

#[cfg(target_arch = "x86_64")]
mod avx512;
pub mod bf16;
mod float;
mod rng;

pub use float::{Float, mish_grad_scalar, mish_scalar};
pub use rng::Rng;

/// Which f32 Mish kernels run: `"avx512"` or `"portable"` (`wide`, AVX2
/// with the crate's target flags).
pub fn mish_kernels() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if avx512::available() {
        return "avx512";
    }
    "portable"
}

use faer::{Accum, MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

/// A dense column-major matrix of `rows x cols` scalars.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Tensor<T> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Float> Tensor<T> {
    /// All zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Tensor {
            rows,
            cols,
            data: vec![T::ZERO; rows * cols],
        }
    }

    /// Every entry equal to `v`.
    pub fn full(rows: usize, cols: usize, v: T) -> Self {
        Tensor {
            rows,
            cols,
            data: vec![v; rows * cols],
        }
    }

    /// A 1 x 1 tensor.
    pub fn scalar(v: T) -> Self {
        Self::full(1, 1, v)
    }

    /// Entry `(i, j)` is `f(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for j in 0..cols {
            for i in 0..rows {
                data.push(f(i, j));
            }
        }
        Tensor { rows, cols, data }
    }

    /// Wraps a column-major buffer. Panics if the length is not `rows * cols`.
    pub fn from_col_major(rows: usize, cols: usize, data: Vec<T>) -> Self {
        assert_eq!(
            data.len(),
            rows * cols,
            "from_col_major: {rows}x{cols} needs {} values",
            rows * cols
        );
        Tensor { rows, cols, data }
    }

    /// Builds from row-major values (how datasets and literals are written).
    pub fn from_row_major(rows: usize, cols: usize, values: &[T]) -> Self {
        assert_eq!(
            values.len(),
            rows * cols,
            "from_row_major: {rows}x{cols} needs {} values",
            rows * cols
        );
        Self::from_fn(rows, cols, |i, j| values[i * cols + j])
    }

    /// The values in row-major order.
    pub fn to_row_major(&self) -> Vec<T> {
        let mut out = Vec::with_capacity(self.data.len());
        for i in 0..self.rows {
            for j in 0..self.cols {
                out.push(self.get(i, j));
            }
        }
        out
    }

    /// Converts the scalar type (f64 -> f32 rounds).
    pub fn cast<U: Float>(&self) -> Tensor<U> {
        Tensor {
            rows: self.rows,
            cols: self.cols,
            data: self.data.iter().map(|&x| U::from_f64(x.to_f64())).collect(),
        }
    }

    /// Number of rows (samples).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (features).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `(rows, cols)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the tensor has no entries.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Entry `(i, j)`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> T {
        debug_assert!(i < self.rows && j < self.cols);
        self.data[j * self.rows + i]
    }

    /// Sets entry `(i, j)`.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: T) {
        debug_assert!(i < self.rows && j < self.cols);
        self.data[j * self.rows + i] = v;
    }

    /// The column-major buffer.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The column-major buffer, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Column `j` (one feature over all rows).
    pub fn col(&self, j: usize) -> &[T] {
        &self.data[j * self.rows..(j + 1) * self.rows]
    }

    /// Column `j`, mutable.
    pub fn col_mut(&mut self, j: usize) -> &mut [T] {
        &mut self.data[j * self.rows..(j + 1) * self.rows]
    }

    /// Columns `start..end` as one contiguous slice.
    pub fn cols_slice(&self, start: usize, end: usize) -> &[T] {
        &self.data[start * self.rows..end * self.rows]
    }

    /// The raw bytes of the buffer (native endianness), via bytemuck.
    pub fn as_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.data)
    }

    /// A faer view.
    pub fn as_mat(&self) -> MatRef<'_, T> {
        MatRef::from_column_major_slice(&self.data, self.rows, self.cols)
    }

    /// A mutable faer view.
    pub fn as_mat_mut(&mut self) -> MatMut<'_, T> {
        MatMut::from_column_major_slice_mut(&mut self.data, self.rows, self.cols)
    }

    /// Reshapes in place to `rows x cols`, reusing the allocation; the
    /// contents are unspecified afterwards (workspaces call this).
    pub fn resize(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, T::ZERO);
    }

    /// The transpose, as a new column-major tensor.
    pub fn transpose(&self) -> Self {
        Tensor::from_fn(self.cols, self.rows, |i, j| self.get(j, i))
    }

    /// Columns `lo..hi` as a new tensor.
    pub fn cols_range(&self, lo: usize, hi: usize) -> Self {
        Tensor::from_col_major(self.rows, hi - lo, self.cols_slice(lo, hi).to_vec())
    }

    /// [`Tensor::resize`], returning the tensor (for use as an argument).
    pub fn resized(&mut self, rows: usize, cols: usize) -> &mut Self {
        self.resize(rows, cols);
        self
    }

    /// Concatenation along features: `[a | b | ...]` (equal row counts).
    pub fn hcat(parts: &[&Tensor<T>]) -> Self {
        let rows = parts.first().map_or(0, |p| p.rows);
        let mut data = Vec::with_capacity(parts.iter().map(|p| p.len()).sum());
        let mut cols = 0;
        for p in parts {
            assert_eq!(p.rows, rows, "hcat: row counts differ");
            data.extend_from_slice(&p.data);
            cols += p.cols;
        }
        Tensor { rows, cols, data }
    }

    /// The rows stacked `n` times: row `k * rows + i` is row `i`
    /// (how a batch of states is repeated for N samples each).
    pub fn repeat_rows(&self, n: usize) -> Self {
        let mut data = Vec::with_capacity(self.len() * n);
        for j in 0..self.cols {
            for _ in 0..n {
                data.extend_from_slice(self.col(j));
            }
        }
        Tensor {
            rows: self.rows * n,
            cols: self.cols,
            data,
        }
    }

    /// Rows `lo..hi` as a new tensor.
    pub fn rows_range(&self, lo: usize, hi: usize) -> Self {
        assert!(
            lo <= hi && hi <= self.rows,
            "rows_range: {lo}..{hi} of {} rows",
            self.rows
        );
        let mut data = Vec::with_capacity((hi - lo) * self.cols);
        for j in 0..self.cols {
            data.extend_from_slice(&self.col(j)[lo..hi]);
        }
        Tensor {
            rows: hi - lo,
            cols: self.cols,
            data,
        }
    }

    /// Sets every entry to `v`.
    pub fn fill(&mut self, v: T) {
        self.data.fill(v);
    }

    /// Copies `other` into `self` (shapes must match).
    pub fn copy_from(&mut self, other: &Tensor<T>) {
        assert_eq!(self.shape(), other.shape(), "copy_from: shape mismatch");
        self.data.copy_from_slice(&other.data);
    }

    /// Sum of all entries.
    pub fn sum(&self) -> T {
        T::k_sum(&self.data)
    }

    /// Mean of all entries.
    pub fn mean(&self) -> T {
        self.sum() / T::from_f64(self.len() as f64)
    }

    /// Sum of squares of all entries.
    pub fn sum_sq(&self) -> T {
        T::k_dot(&self.data, &self.data)
    }

    /// Largest |entry - other's entry|, in f64.
    pub fn max_abs_diff(&self, other: &Tensor<T>) -> f64 {
        assert_eq!(self.shape(), other.shape(), "max_abs_diff: shape mismatch");
        self.data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| (a.to_f64() - b.to_f64()).abs())
            .fold(0.0, f64::max)
    }

    /// Whether every entry is finite.
    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }

    /// `self += alpha * x`.
    pub fn axpy(&mut self, alpha: T, x: &Tensor<T>) {
        assert_eq!(self.shape(), x.shape(), "axpy: shape mismatch");
        T::k_axpy(&mut self.data, alpha, &x.data);
    }

    /// `self *= c`.
    pub fn scale_inplace(&mut self, c: T) {
        T::k_scale_inplace(&mut self.data, c);
    }

    /// Adds `bias[j]` to every entry of column `j` (`bias` is 1 x cols).
    pub fn add_bias(&mut self, bias: &Tensor<T>) {
        assert_eq!(
            bias.len(),
            self.cols,
            "add_bias: {} biases for {} columns",
            bias.len(),
            self.cols
        );
        let rows = self.rows;
        for (j, col) in self
            .data
            .chunks_mut(rows.max(1))
            .enumerate()
            .take(self.cols)
        {
            T::k_add_scalar(col, bias.data[j]);
        }
    }

    /// Fills with independent N(0, 1) draws.
    pub fn fill_normal(&mut self, rng: &mut Rng) {
        for x in &mut self.data {
            *x = T::from_f64(rng.normal());
        }
    }

    /// Fills with independent U[lo, hi) draws.
    pub fn fill_uniform(&mut self, rng: &mut Rng, lo: f64, hi: f64) {
        for x in &mut self.data {
            *x = T::from_f64(rng.uniform(lo, hi));
        }
    }

    /// A `rows x cols` tensor of N(0, 1) draws.
    pub fn randn(rows: usize, cols: usize, rng: &mut Rng) -> Self {
        let mut t = Self::zeros(rows, cols);
        t.fill_normal(rng);
        t
    }

    /// A `rows x cols` tensor of U[lo, hi) draws.
    pub fn rand_uniform(rows: usize, cols: usize, lo: f64, hi: f64, rng: &mut Rng) -> Self {
        let mut t = Self::zeros(rows, cols);
        t.fill_uniform(rng, lo, hi);
        t
    }
}

/// `dst = lhs rhs` (`Accum::Replace`) or `dst += lhs rhs` (`Accum::Add`),
/// faer's product with its argument order, unit scale and the given
/// parallelism (`Par::Seq` almost everywhere: the engine splits work across
/// threads at a coarser grain). A transposed operand is a transposed view,
/// `t.as_mat().transpose()`. Panics when the shapes do not fit.
pub fn product<T: Float>(
    dst: MatMut<'_, T>,
    acc: Accum,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    par: Par,
) {
    assert!(
        lhs.ncols() == rhs.nrows() && dst.nrows() == lhs.nrows() && dst.ncols() == rhs.ncols(),
        "product: {}x{} times {}x{} into {}x{}",
        lhs.nrows(),
        lhs.ncols(),
        rhs.nrows(),
        rhs.ncols(),
        dst.nrows(),
        dst.ncols()
    );
    faer::linalg::matmul::matmul(dst, acc, lhs, rhs, T::ONE, par);
}

/// The number format of a product's operands (docs/ALGORITHM.md section 14).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// The scalar type's own products: f32 (or f64 in gradient checks).
    #[default]
    F32,
    /// Operands rounded to bf16, products accumulated in f32 ([`bf16`]).
    Bf16,
}

impl Precision {
    /// Every precision, in the order messages list them.
    pub const ALL: [Precision; 2] = [Precision::F32, Precision::Bf16];

    /// The name in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }

    /// The precision of a name ([`Precision::name`]).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// [`product`] in a [`Precision`]: faer's for `F32`, the bf16 product of
/// [`Float::product_bf16`] for `Bf16` (always sequential).
pub fn product_in<T: Float>(
    precision: Precision,
    dst: MatMut<'_, T>,
    acc: Accum,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    par: Par,
) {
    match precision {
        Precision::F32 => product(dst, acc, lhs, rhs, par),
        Precision::Bf16 => T::product_bf16(dst, acc, lhs, rhs),
    }
}

/// `lhs rhs` into a new tensor, sequentially.
pub fn product_new<T: Float>(lhs: MatRef<'_, T>, rhs: MatRef<'_, T>) -> Tensor<T> {
    let mut out = Tensor::zeros(lhs.nrows(), rhs.ncols());
    product(out.as_mat_mut(), Accum::Replace, lhs, rhs, Par::Seq);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_row_major_round_trip() {
        let t = Tensor::<f64>::from_row_major(2, 3, &[1., 2., 3., 4., 5., 6.]);
        assert_eq!(t.col(0), &[1., 4.]);
        assert_eq!(t.get(1, 2), 6.);
        assert_eq!(t.to_row_major(), vec![1., 2., 3., 4., 5., 6.]);
        assert_eq!(t.as_bytes().len(), 6 * 8);
    }

    #[test]
    fn matmul_forms_match_naive() {
        let mut rng = Rng::new(1);
        let a = Tensor::<f64>::randn(5, 3, &mut rng);
        let b = Tensor::<f64>::randn(3, 7, &mut rng);
        let naive = Tensor::from_fn(5, 7, |i, j| (0..3).map(|k| a.get(i, k) * b.get(k, j)).sum());
        assert!(product_new(a.as_mat(), b.as_mat()).max_abs_diff(&naive) < 1e-12);
        let at = Tensor::from_fn(3, 5, |i, j| a.get(j, i));
        let bt = Tensor::from_fn(7, 3, |i, j| b.get(j, i));
        let (a_t, b_t) = (at.as_mat().transpose(), bt.as_mat().transpose());
        assert!(product_new(a_t, b.as_mat()).max_abs_diff(&naive) < 1e-12);
        assert!(product_new(a.as_mat(), b_t).max_abs_diff(&naive) < 1e-12);
        assert!(product_new(a_t, b_t).max_abs_diff(&naive) < 1e-12);
        let mut acc = naive.clone();
        product(
            acc.as_mat_mut(),
            Accum::Add,
            a.as_mat(),
            b.as_mat(),
            Par::Seq,
        );
        let mut want = naive.clone();
        want.scale_inplace(2.0);
        assert!(acc.max_abs_diff(&want) < 1e-12);
    }

    #[test]
    fn bias_and_axpy() {
        let mut t = Tensor::<f32>::zeros(9, 2);
        t.add_bias(&Tensor::from_row_major(1, 2, &[1.0, -2.0]));
        assert!(t.col(0).iter().all(|&x| x == 1.0));
        assert!(t.col(1).iter().all(|&x| x == -2.0));
        let ones = Tensor::full(9, 2, 1.0f32);
        t.axpy(0.5, &ones);
        assert!(t.col(1).iter().all(|&x| x == -1.5));
    }
}
