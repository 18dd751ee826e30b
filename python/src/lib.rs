//! `dac._dac`: the Rust core of `dac` as a Python extension (pyo3). The
//! Python package `dac` (python/dac/__init__.py) wraps it; everything
//! numerical and every file is the Rust crate's: a `fit` is `dac train`
//! run in chunks ([`dac::train::run::train_until`]), its folder the CLI's
//! run folder, acting the CLI's acting rule (docs/ALGORITHM.md section 5).
//!
//! Errors: the CLI's one-line message (`{e:#}`) as `FileNotFoundError`
//! (a missing file), `ValueError` (shapes, dtypes, NaN, settings) or
//! `dac.DacError` (the rest). Rust work runs with the GIL released; a
//! `fit` trains on its own thread while the calling thread waits, checks
//! Python's signals every 50 ms, and on Ctrl-C stops the run at its next
//! step (every checkpoint on disk is whole: they are written atomically)
//! and raises `KeyboardInterrupt`.
//!
//! The rooms: [`errors`] (messages and exception types), [`gym_env`] (a
//! Gymnasium environment as the core's `Env`), [`dataset`], [`learner`]
//! (`fit`, acting, evaluation, files), [`fitting`] (a fit's training
//! thread), [`model`] (a trained model, loaded
//! from a run folder), [`policy`] (one episode's acting rule) and
//! [`functions`] (the free functions).

mod dataset;
mod errors;
mod fitting;
mod functions;
mod gym_env;
mod learner;
mod model;
mod policy;

use pyo3::prelude::*;

use dataset::Dataset;
use errors::DacError;
use functions::{eval_seeds, read_csv, record, reset_state};
use learner::Learner;
use policy::EpisodePolicy;

#[pymodule]
fn _dac(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // As the `dac` binaries do: freed tensor buffers stay in the process
    // (no page faults and zeroing on every update's activations).
    dac::runtime::keep_freed_memory();
    m.add("DacError", m.py().get_type::<DacError>())?;
    // The crate's version: `dac --version` prints the same.
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_EPISODE_STEPS", dac::task::MAX_EPISODE_STEPS)?;
    m.add(
        "DEFAULT_MAX_EPISODE_STEPS",
        dac::task::DEFAULT_MAX_EPISODE_STEPS,
    )?;
    m.add_class::<Dataset>()?;
    m.add_class::<Learner>()?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(eval_seeds, m)?)?;
    m.add_function(wrap_pyfunction!(reset_state, m)?)?;
    m.add_function(wrap_pyfunction!(record, m)?)?;
    m.add_class::<EpisodePolicy>()?;
    Ok(())
}
