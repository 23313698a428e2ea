//! `granflow.sweep`: the sweep of `granflow sweep` (docs/sweeps.md), run by
//! the CLI library itself with the GIL released. The Python wrapper
//! (`python/granflow/sweep.py`) reads the table it writes.

use crate::errors::{exceptions, internal_error};
use granflow_cli::error::CliError;
use granflow_cli::sweep::{run_sweep, SweepOptions};
use pyo3::prelude::*;
use std::path::PathBuf;

/// Run the sweep file `path` into `out` (default `sweeps/<sweep name>`),
/// `jobs` cases at a time (default: all cores), resuming an earlier run in
/// the same directory; returns the path of `results.json`. Failed cases are
/// rows of the table, not exceptions. A bad sweep raises `ParameterError`
/// with the message of the CLI; an I/O failure raises `GranflowError`.
#[pyfunction]
#[pyo3(signature = (path, out=None, jobs=None, quiet=true))]
pub fn sweep(
    py: Python<'_>,
    path: PathBuf,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    quiet: bool,
) -> PyResult<String> {
    let options = SweepOptions {
        out,
        jobs,
        progress: !quiet,
        messages: !quiet,
        checkpoint_every: Some(std::time::Duration::from_secs_f64(
            granflow_cli::run::DEFAULT_CHECKPOINT_SECONDS,
        )),
    };
    let result = py.detach(|| {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_sweep(&path, &options)))
    });
    let classes = exceptions(py)?;
    match result {
        Ok(Ok(outcome)) => Ok(outcome.results_json.display().to_string()),
        Ok(Err(CliError::Usage(m))) => Err(PyErr::from_type(classes.parameter.bind(py).clone(), m)),
        Ok(Err(CliError::Failed(m))) => Err(PyErr::from_type(classes.base.bind(py).clone(), m)),
        // Only the CLI installs the signal handler; kept for completeness.
        Ok(Err(CliError::Interrupted(m))) => Err(pyo3::exceptions::PyKeyboardInterrupt::new_err(m)),
        Err(_) => Err(internal_error("a panic in the sweep")),
    }
}
