//! Errors as Python sees them: the CLI's one-line message, its flags in
//! the Python API's words, and the exception type for each kind.

use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileExistsError, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;

// Shown as `dac.DacError`, where users catch it.
create_exception!(
    dac,
    DacError,
    PyException,
    "An error of dac's Rust core (the CLI's message)."
);

/// The CLI's one-line message of an error, in the Python API's words
/// ([`python_words`]).
pub(crate) fn line(e: &anyhow::Error) -> String {
    python_words(&format!("{e:#}"))
}

/// A core message with the command line's flags named as the Python API
/// names them: `--env X` is `env="X"`, `--preset` `preset=`, `--out`
/// `log_dir`, `--reward-shaping` `reward_shaping=`; advice to `--resume`
/// points to `DAC.load`.
pub(crate) fn python_words(msg: &str) -> String {
    let mut s = msg.replace(
        "pass --resume to continue it, or choose another --out",
        "choose another log_dir (DAC.load(log_dir) reads the run there)",
    );
    for (flag, key) in [
        ("--reward-shaping", "reward_shaping"),
        ("--preset ", "preset="),
        ("--env ", "env="),
        ("--out DIR", "log_dir"),
        ("--out", "log_dir"),
    ] {
        s = s.replace(flag, key);
    }
    s
}

/// The core's error as Python's exception of its kind: a folder that
/// already holds a run is `FileExistsError`, the rest `dac.DacError`.
pub(crate) fn dac_err(e: anyhow::Error) -> PyErr {
    error_of(line(&e))
}

/// [`dac_err`] of a message already in Python's words.
pub(crate) fn error_of(msg: String) -> PyErr {
    if msg.contains("already holds a run") {
        PyFileExistsError::new_err(msg)
    } else {
        DacError::new_err(msg)
    }
}

pub(crate) fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Set when a Python environment's step raised KeyboardInterrupt (Ctrl-C
/// during an evaluation), so that the evaluation's error is raised as
/// KeyboardInterrupt rather than DacError ([`eval_err`]).
pub(crate) static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The error of an evaluation in Python environments: KeyboardInterrupt
/// if Ctrl-C stopped it, else [`dac_err`].
pub(crate) fn eval_err(e: anyhow::Error) -> PyErr {
    if INTERRUPTED.swap(false, Ordering::SeqCst) {
        PyKeyboardInterrupt::new_err(format!("evaluation interrupted ({})", line(&e)))
    } else {
        dac_err(e)
    }
}

pub(crate) fn py_line(py: Python<'_>, e: PyErr) -> String {
    let tb = e.value(py).to_string();
    format!(
        "{}: {tb}",
        e.get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )
}
