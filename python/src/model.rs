//! `Model`: a trained model as the Python face holds it (a run folder's
//! settings, its newest checkpoint and the frozen acting copy), how one is
//! loaded, and arrays in and out of it.

use crate::errors::{dac_err, value_err};
use dac::dac::policy::{FrozenPolicy, act_with};
use dac::tensor::{Rng, Tensor};
use dac::train::checkpoint;
use dac::train::settings::{RunConfig, read_config};
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyNotADirectoryError};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// A trained model: a run folder's settings and newest checkpoint, with
/// the frozen copy of its networks acting uses (made once per load).
pub(crate) struct Model {
    pub(crate) dir: PathBuf,
    pub(crate) cfg: RunConfig,
    pub(crate) ck: checkpoint::Checkpoint,
    pub(crate) policy: Option<FrozenPolicy<f32>>,
}

impl Model {
    /// The acting rule on `s` ([`act_with`], as an evaluation acts).
    pub(crate) fn act(&self, s: &Tensor<f32>, rng: &mut Rng) -> Tensor<f32> {
        act_with(&self.ck.agent, self.policy.as_ref(), s, rng)
    }

    /// The acting rule made a function of the state: each state's
    /// candidates come from a generator seeded by `seed` and the state's
    /// own bytes, so a state gets the same action in any batch, call,
    /// thread count or load of the same checkpoint (docs/ALGORITHM.md
    /// section 5, "deterministic acting").
    pub(crate) fn act_deterministic(&self, s: &Tensor<f32>, seed: u64) -> Tensor<f32> {
        use rayon::prelude::*;
        let rows: Vec<Tensor<f32>> = (0..s.rows())
            .into_par_iter()
            .map(|i| {
                let row = s.rows_range(i, i + 1);
                let bytes: Vec<u8> = row.data().iter().flat_map(|x| x.to_le_bytes()).collect();
                let mut rng = Rng::new(seed ^ dac::checksum::hash(&bytes));
                act_with(&self.ck.agent, self.policy.as_ref(), &row, &mut rng)
            })
            .collect();
        Tensor::from_fn(s.rows(), self.cfg.dac.act_dim, |i, j| rows[i].get(0, j))
    }
}

/// Observations as a tensor of the model's width, every value finite.
pub(crate) fn tensor(
    a: &PyReadonlyArray2<'_, f32>,
    what: &str,
    cols: usize,
) -> PyResult<Tensor<f32>> {
    let (n, c) = a.as_array().dim();
    if c != cols {
        return Err(value_err(format!(
            "{what}: {c} columns, the model's are {cols}"
        )));
    }
    let v: Vec<f32> = a.as_array().iter().copied().collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_err(format!(
            "{what}: a value that is not finite ({}) at flat index {i}",
            v[i]
        )));
    }
    Ok(Tensor::from_row_major(n, c, &v))
}

/// Actions (rows x act) as a numpy array, clipped to [-1, 1] as the
/// evaluation clips them.
pub(crate) fn clipped_actions<'py>(py: Python<'py>, t: &Tensor<f32>) -> Bound<'py, PyArray2<f32>> {
    let mut v = t.to_row_major();
    for x in &mut v {
        *x = x.clamp(-1.0, 1.0);
    }
    let arr = numpy::ndarray::Array2::from_shape_vec((t.rows(), t.cols()), v).expect("shape");
    PyArray2::from_owned_array(py, arr)
}

pub(crate) fn load_model(py: Python<'_>, dir: &Path) -> PyResult<Model> {
    if !dir.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{}: no such directory",
            dir.display()
        )));
    }
    if !dir.is_dir() {
        return Err(PyNotADirectoryError::new_err(format!(
            "{}: not a run folder (a file; DAC.load reads the folder dac train wrote)",
            dir.display()
        )));
    }
    let dir = dir.to_path_buf();
    py.detach(|| -> anyhow::Result<Model> {
        let cfg = read_config(&dir)?;
        let ck = checkpoint::load_latest(&dir)?;
        let policy = FrozenPolicy::new(&ck.agent);
        Ok(Model {
            dir,
            cfg,
            ck,
            policy,
        })
    })
    .map_err(dac_err)
}
