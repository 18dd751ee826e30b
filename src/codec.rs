//! The one checkpoint codec: a run's tensors as named f32 (and u8)
//! entries of a safetensors file, readable from Python with
//! `safetensors.numpy.load_file`, and the rest of its state as JSON.
//!
//! An owner of tensors writes a visitor: a function that calls
//! `f(name, tensor)` on each of its tensors in a fixed order, built from
//! [`visit_mlp`] (structured names `prefix.l.w`, `prefix.l.b`,
//! `prefix.normL.scale`, ...), [`visit_indexed`] (`prefix.i` over a
//! parameter set's order) and [`visit_adam`] (`prefix.m.i`, `prefix.v.i`).
//! Saving runs the visitor with [`TensorWriter::take`], which moves every
//! tensor into the file and leaves an empty one behind, so what remains is
//! the small "hollow" state that goes to JSON; loading deserialises the
//! hollow state and runs the same visitor with [`TensorReader::fill`].
//! Every JSON part carries a format number; readers refuse other numbers
//! with a message that names both.
//!
//! Tensors are stored row-major with shape `[rows, cols]`.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::nn::optim::AdamState;
use crate::nn::{Mlp, ParamSet};
use crate::tensor::Tensor;

/// What a visitor calls on each tensor: its name and the tensor.
pub type Visit<'a> = dyn FnMut(String, &mut Tensor<f32>) + 'a;

/// Visits an MLP's parameters as `prefix.l.w`, `prefix.l.b` per layer,
/// then `prefix.normL.scale`, `prefix.normL.bias` per LayerNorm.
pub fn visit_mlp(prefix: &str, m: &mut Mlp<f32>, f: &mut Visit<'_>) {
    for (l, lin) in m.layers.iter_mut().enumerate() {
        f(format!("{prefix}.{l}.w"), &mut lin.w);
        f(format!("{prefix}.{l}.b"), &mut lin.b);
    }
    if let Some(norms) = &mut m.norms {
        for (l, n) in norms.iter_mut().enumerate() {
            f(format!("{prefix}.norm{l}.scale"), &mut n.scale);
            f(format!("{prefix}.norm{l}.bias"), &mut n.bias);
        }
    }
}

/// Visits a parameter set as `prefix.i`, in [`ParamSet::params`] order.
pub fn visit_indexed<P: ParamSet<f32> + ?Sized>(prefix: &str, p: &mut P, f: &mut Visit<'_>) {
    for (i, t) in p.params_mut().into_iter().enumerate() {
        f(format!("{prefix}.{i}"), t);
    }
}

/// Visits Adam's moments as `prefix.m.i`, then `prefix.v.i`.
pub fn visit_adam(prefix: &str, st: &mut AdamState<f32>, f: &mut Visit<'_>) {
    for (i, t) in st.m.iter_mut().enumerate() {
        f(format!("{prefix}.m.{i}"), t);
    }
    for (i, t) in st.v.iter_mut().enumerate() {
        f(format!("{prefix}.v.{i}"), t);
    }
}

/// Collects the entries of a tensor file.
#[derive(Default)]
pub struct TensorWriter {
    named: Vec<(String, Vec<usize>, Dtype, Vec<u8>)>,
}

impl TensorWriter {
    /// An empty file.
    pub fn new() -> Self {
        Self::default()
    }

    /// A visitor callback that moves each tensor into the file (f32,
    /// `[rows, cols]`) and leaves an empty tensor in its place.
    pub fn take(&mut self) -> impl FnMut(String, &mut Tensor<f32>) + '_ {
        |name, t| {
            self.f32_matrix(name, t.rows(), t.cols(), &t.to_row_major());
            *t = Tensor::zeros(0, 0);
        }
    }

    /// An f32 entry of shape `[rows, cols]` from row-major values.
    pub fn f32_matrix(&mut self, name: String, rows: usize, cols: usize, v: &[f32]) {
        assert_eq!(v.len(), rows * cols, "{name}: {} values", v.len());
        let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.named.push((name, vec![rows, cols], Dtype::F32, bytes));
    }

    /// A u8 entry of shape `[len]` from booleans.
    pub fn bools(&mut self, name: String, v: &[bool]) {
        let bytes = v.iter().map(|&b| b as u8).collect();
        self.named.push((name, vec![v.len()], Dtype::U8, bytes));
    }

    /// The safetensors bytes, with `metadata` in the header.
    pub fn encode(self, metadata: HashMap<String, String>) -> Result<Vec<u8>> {
        let views = self
            .named
            .iter()
            .map(|(n, shape, dt, b)| Ok((n.clone(), TensorView::new(*dt, shape.clone(), b)?)))
            .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()
            .context("building the tensor file")?;
        safetensors::serialize(views, Some(metadata)).context("serialising the tensors")
    }
}

/// Reads the entries of a tensor file; every error names the file and the
/// entry.
pub struct TensorReader<'a> {
    st: SafeTensors<'a>,
    file: String,
}

/// The header metadata of safetensors `bytes` read from `file`.
pub fn read_metadata(bytes: &[u8], file: &Path) -> Result<HashMap<String, String>> {
    let (_, meta) = SafeTensors::read_metadata(bytes)
        .with_context(|| format!("{}: not a readable safetensors file", file.display()))?;
    Ok(meta.metadata().clone().unwrap_or_default())
}

impl<'a> TensorReader<'a> {
    /// Parses `bytes`, read from `file`.
    pub fn new(bytes: &'a [u8], file: &Path) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes)
            .with_context(|| format!("{}: not a readable safetensors file", file.display()))?;
        Ok(TensorReader {
            st,
            file: file.display().to_string(),
        })
    }

    fn entry(&self, name: &str, dtype: Dtype) -> Result<safetensors::tensor::TensorView<'a>> {
        let v = self
            .st
            .tensor(name)
            .map_err(|e| anyhow::anyhow!("{}: tensor '{name}': {e}", self.file))?;
        if v.dtype() != dtype {
            bail!(
                "{}: tensor '{name}' is {:?}, expected {dtype:?}",
                self.file,
                v.dtype()
            );
        }
        Ok(v)
    }

    /// The 2-D f32 entry `name` as a tensor.
    pub fn f32_tensor(&self, name: &str) -> Result<Tensor<f32>> {
        let v = self.entry(name, Dtype::F32)?;
        if v.shape().len() != 2 {
            bail!("{}: tensor '{name}' is not a 2-D f32 tensor", self.file);
        }
        let (r, c) = (v.shape()[0], v.shape()[1]);
        Ok(Tensor::from_row_major(r, c, &f32s(v.data())))
    }

    /// The f32 entry `name` as `len` row-major values.
    pub fn f32_values(&self, name: &str, len: usize) -> Result<Vec<f32>> {
        let v = self.entry(name, Dtype::F32)?;
        if v.data().len() != 4 * len {
            bail!(
                "{}: tensor '{name}' has {} values, expected {len}",
                self.file,
                v.data().len() / 4
            );
        }
        Ok(f32s(v.data()))
    }

    /// The u8 entry `name` as `len` booleans.
    pub fn bools(&self, name: &str, len: usize) -> Result<Vec<bool>> {
        let v = self.entry(name, Dtype::U8)?;
        if v.data().len() != len {
            bail!(
                "{}: tensor '{name}' has {} values, expected {len}",
                self.file,
                v.data().len()
            );
        }
        Ok(v.data().iter().map(|&b| b != 0).collect())
    }

    /// Runs `visit` with a callback that fills each visited tensor from the
    /// entry of its name; the first error stops the filling.
    pub fn fill(&self, visit: impl FnOnce(&mut Visit<'_>)) -> Result<()> {
        let mut err: Option<anyhow::Error> = None;
        visit(&mut |name, t| {
            if err.is_some() {
                return;
            }
            match self.f32_tensor(&name) {
                Ok(x) => *t = x,
                Err(e) => err = Some(e),
            }
        });
        err.map_or(Ok(()), Err)
    }
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Refuses a JSON part whose format number is not `want`.
pub fn check_format(file: &Path, what: &str, got: u32, want: u32) -> Result<()> {
    if got != want {
        bail!(
            "{}: {what} format {got}, this dac reads format {want}",
            file.display()
        );
    }
    Ok(())
}
