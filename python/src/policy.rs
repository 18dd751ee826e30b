//! `EpisodePolicy`: the acting rule of one evaluation episode, its own
//! generator seeded as the evaluation seeds it.

use pyo3::prelude::*;

use dac::tensor::{Rng, Tensor};

use crate::errors::value_err;
use crate::learner::Learner;

/// One evaluation episode's policy (see `Learner.episode_policy`).
#[pyclass(module = "dac._dac")]
pub(crate) struct EpisodePolicy {
    pub(crate) learner: Py<Learner>,
    pub(crate) rng: Rng,
}

#[pymethods]
impl EpisodePolicy {
    /// The action for one state (obs_dim,), clipped to [-1, 1] as the
    /// evaluation clips it.
    fn act(&mut self, py: Python<'_>, obs: Vec<f64>) -> PyResult<Vec<f64>> {
        let l = self.learner.borrow(py);
        let m = l.model()?;
        if obs.len() != m.cfg.dac.obs_dim {
            return Err(value_err(format!(
                "observation: {} values, the model's are {}",
                obs.len(),
                m.cfg.dac.obs_dim
            )));
        }
        let s = Tensor::from_fn(1, obs.len(), |_, j| obs[j] as f32);
        let rng = &mut self.rng;
        let pool = &l.pool;
        let a = py.detach(|| pool.install(|| m.act(&s, rng)));
        Ok((0..a.cols())
            .map(|j| (a.get(0, j) as f64).clamp(-1.0, 1.0))
            .collect())
    }
}
