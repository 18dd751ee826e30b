//! `Dataset`: a D4RL or Minari file on disk, or arrays written to one in a
//! temporary folder that lives as long as its users.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyFileNotFoundError;
use pyo3::prelude::*;

use dac::data::d4rl::{self, Extras, MetaValue, NextObsSource, RawDataset, STORED_NEXT_KEY};

use crate::errors::{DacError, dac_err, value_err};

/// A fresh folder `dac-<kind>-<pid>-<n>` under the system's temporary
/// directory, removed when dropped. Folders of processes that are gone
/// (killed before they could remove theirs) are removed when a new one is
/// made.
pub(crate) struct TempFolder(PathBuf);

impl TempFolder {
    fn new(kind: &str) -> PyResult<TempFolder> {
        static N: AtomicU64 = AtomicU64::new(0);
        let root = std::env::temp_dir();
        let prefix = format!("dac-{kind}-");
        if let Ok(entries) = std::fs::read_dir(&root) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let pid = name
                    .strip_prefix(&prefix)
                    .and_then(|rest| rest.split('-').next())
                    .and_then(|p| p.parse::<u32>().ok());
                if let Some(pid) = pid
                    && pid != std::process::id()
                    && !Path::new(&format!("/proc/{pid}")).exists()
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let d = root.join(format!(
            "{prefix}{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d)
            .map_err(|e| DacError::new_err(format!("creating {}: {e}", d.display())))?;
        Ok(TempFolder(d))
    }
}

impl Drop for TempFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A dataset: a D4RL or Minari file on disk (arrays are written to one).
#[pyclass(module = "dac._dac", frozen)]
pub(crate) struct Dataset {
    pub(crate) path: PathBuf,
    /// The temporary folder `from_arrays` wrote the file into, removed
    /// when the last dataset and model using it are gone.
    pub(crate) temp: Option<Arc<TempFolder>>,
    pub(crate) env: Option<String>,
    /// The pen's or kitchen's rules (`d4rl`, `gym-v1`), when given.
    pub(crate) flavour: Option<String>,
    pub(crate) rows: usize,
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
}

#[pymethods]
impl Dataset {
    /// Reads a D4RL HDF5 file or a Minari dataset folder, as `dac train` does.
    #[staticmethod]
    #[pyo3(signature = (path, env=None))]
    fn from_file(py: Python<'_>, path: PathBuf, env: Option<String>) -> PyResult<Dataset> {
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "{}: no such file or directory",
                path.display()
            )));
        }
        let raw = py.detach(|| dac::data::load(&path)).map_err(dac_err)?;
        Ok(Dataset {
            rows: raw.len,
            obs_dim: raw.obs_dim,
            act_dim: raw.act_dim,
            path,
            temp: None,
            env,
            flavour: None,
        })
    }

    /// Arrays of one dataset (float32 rows; the Python layer converts
    /// float64), written to a D4RL-layout file in `folder`.
    #[staticmethod]
    #[pyo3(signature = (observations, actions, rewards, next_observations, terminals, timeouts, env, name, folder))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        py: Python<'_>,
        observations: PyReadonlyArray2<'_, f32>,
        actions: PyReadonlyArray2<'_, f32>,
        rewards: PyReadonlyArray1<'_, f32>,
        next_observations: Option<PyReadonlyArray2<'_, f32>>,
        terminals: PyReadonlyArray1<'_, bool>,
        timeouts: PyReadonlyArray1<'_, bool>,
        env: Option<String>,
        name: String,
        folder: Option<PathBuf>,
    ) -> PyResult<Dataset> {
        let (n, obs_dim) = observations.as_array().dim();
        let (na, act_dim) = actions.as_array().dim();
        // Without next states each row's is the following row in its
        // episode (D4RL's rule; the stream's last row is then dropped).
        let (nn, no) = next_observations
            .as_ref()
            .map_or((n, obs_dim), |a| a.as_array().dim());
        if n == 0 {
            return Err(value_err("observations: the dataset is empty (0 rows)"));
        }
        if obs_dim == 0 || act_dim == 0 {
            return Err(value_err(
                "observations and actions need at least one column",
            ));
        }
        for (what, got) in [
            ("actions", na),
            ("rewards", rewards.as_array().len()),
            ("next_observations", nn),
            ("terminals", terminals.as_array().len()),
            ("timeouts", timeouts.as_array().len()),
        ] {
            if got != n {
                return Err(value_err(format!(
                    "{what}: {got} rows, but observations have {n}"
                )));
            }
        }
        if no != obs_dim {
            return Err(value_err(format!(
                "next_observations: {no} columns, but observations have {obs_dim}"
            )));
        }
        let rows =
            |a: &PyReadonlyArray2<'_, f32>| -> Vec<f32> { a.as_array().iter().copied().collect() };
        let raw = RawDataset {
            obs_dim,
            act_dim,
            len: n,
            observations: rows(&observations),
            actions: rows(&actions),
            rewards: rewards.as_array().iter().copied().collect(),
            terminals: terminals.as_array().iter().copied().collect(),
            timeouts: timeouts.as_array().iter().copied().collect(),
            next_observations: next_observations.as_ref().map(&rows),
            next_obs_source: if next_observations.is_some() {
                NextObsSource::Stored
            } else {
                NextObsSource::FollowingRow
            },
        };
        let empty = Vec::new();
        for (what, v) in [
            ("observations", &raw.observations),
            ("actions", &raw.actions),
            ("rewards", &raw.rewards),
            (
                "next_observations",
                raw.next_observations.as_ref().unwrap_or(&empty),
            ),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(value_err(format!(
                    "{what}: a value that is not finite ({}) at flat index {i}",
                    v[i]
                )));
            }
        }
        if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']) {
            return Err(value_err(format!(
                "name: {name:?} must be a plain file name (no '/' or '..'): the file is \
                 folder/<name>.hdf5"
            )));
        }
        let (dir, temp) = match folder {
            Some(d) => {
                std::fs::create_dir_all(&d)
                    .map_err(|e| DacError::new_err(format!("creating {}: {e}", d.display())))?;
                (d, None)
            }
            None => {
                let t = TempFolder::new("arrays")?;
                (t.0.clone(), Some(Arc::new(t)))
            }
        };
        let path = dir.join(format!("{name}.hdf5"));
        let extras = Extras {
            metadata: if raw.next_observations.is_some() {
                vec![(STORED_NEXT_KEY.to_string(), MetaValue::I64(1))]
            } else {
                Vec::new()
            },
            ..Extras::default()
        };
        py.detach(|| d4rl::write(&path, &raw, &extras))
            .map_err(dac_err)?;
        Ok(Dataset {
            path,
            temp,
            env,
            flavour: None,
            rows: n,
            obs_dim,
            act_dim,
        })
    }

    /// The same dataset evaluated in the pen's or kitchen's `flavour`
    /// (`d4rl` or `gym-v1`; `dac train --flavour`).
    fn with_flavour(&self, flavour: String) -> PyResult<Dataset> {
        if dac::task::manipulation::ManipFlavour::parse(&flavour).is_none() {
            return Err(value_err(format!(
                "unknown flavour '{flavour}' (choose d4rl or gym-v1)"
            )));
        }
        Ok(Dataset {
            path: self.path.clone(),
            temp: self.temp.clone(),
            env: self.env.clone(),
            flavour: Some(flavour),
            rows: self.rows,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
        })
    }

    /// The flavour given, if any.
    #[getter]
    fn flavour(&self) -> Option<String> {
        self.flavour.clone()
    }

    /// What `dac dataset info --json` prints, as a JSON string.
    fn info_json(&self, py: Python<'_>) -> PyResult<String> {
        let args = dac::data::cli::InfoArgs {
            path: self.path.clone(),
            env: self.env.as_deref().and_then(dac::task::Task::parse),
            reward_shaping: None,
            json: true,
        };
        py.detach(|| dac::data::cli::info(&args)).map_err(dac_err)
    }

    /// The file read.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// The task given (`env=`), if any.
    #[getter]
    fn env(&self) -> Option<String> {
        self.env.clone()
    }

    /// Observation size.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action size.
    #[getter]
    fn act_dim(&self) -> usize {
        self.act_dim
    }

    fn __len__(&self) -> usize {
        self.rows
    }

    fn __repr__(&self) -> String {
        format!(
            "Dataset({}, rows={}, obs_dim={}, act_dim={})",
            self.path.display(),
            self.rows,
            self.obs_dim,
            self.act_dim
        )
    }
}
