//! Steady-state statistics of time series, the same functions the summaries
//! use (`granflow_core::measure`): MSER-5 truncation, block averaging
//! (Flyvbjerg–Petersen) and the stopping rule of `run.target_relative_error`,
//! so that a series read from `run.h5` can be re-analysed exactly.

use crate::errors::to_py_err;
use granflow_core::measure::{self, SteadyStress};
use granflow_core::Error;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn finite(name: &'static str, v: &[f64]) -> PyResult<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(to_py_err(Error::InvalidParameter {
            name,
            value: "a series with NaN or infinite values".into(),
            allowed: "finite values",
        }))
    }
}

/// Block-average estimate of the mean of `series`:
/// `{"mean", "std_err", "correlation_time", "reliable"}` (the correlation
/// time in samples; reliable: the series spans at least 50 of them).
#[pyfunction]
pub fn block_average<'py>(py: Python<'py>, series: Vec<f64>) -> PyResult<Bound<'py, PyDict>> {
    finite("series", &series)?;
    let b = measure::block_average(&series);
    let d = PyDict::new(py);
    d.set_item("mean", b.mean)?;
    d.set_item("std_err", b.std_err)?;
    d.set_item("correlation_time", b.correlation_time)?;
    d.set_item("reliable", b.reliable)?;
    Ok(d)
}

/// MSER-5 truncation point of `series`: the index of the first steady sample.
#[pyfunction]
pub fn mser5(series: Vec<f64>) -> PyResult<usize> {
    finite("series", &series)?;
    Ok(measure::mser5(&series))
}

/// The steady state of the stress series as the summaries define it:
/// `{"start", "samples", "correlation_time", "tau_xy": {"mean", "std_err"},
/// "tau_yy": {...}}`,
/// plus `"reached"` (the stopping rule of `run.target_relative_error`) when
/// `target` is given.
#[pyfunction]
#[pyo3(signature = (tau_xy, tau_yy, target = None))]
pub fn steady_stress<'py>(
    py: Python<'py>,
    tau_xy: Vec<f64>,
    tau_yy: Vec<f64>,
    target: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    finite("tau_xy", &tau_xy)?;
    finite("tau_yy", &tau_yy)?;
    if tau_xy.len() != tau_yy.len() {
        return Err(to_py_err(Error::InvalidParameter {
            name: "tau_yy",
            value: format!("{} samples", tau_yy.len()),
            allowed: "as many samples as tau_xy",
        }));
    }
    let s = SteadyStress::of(&tau_xy, &tau_yy);
    let d = PyDict::new(py);
    d.set_item("start", s.start)?;
    d.set_item("samples", s.samples)?;
    d.set_item("correlation_time", s.correlation_time)?;
    for (name, e) in [("tau_xy", s.tau_xy), ("tau_yy", s.tau_yy)] {
        let x = PyDict::new(py);
        x.set_item("mean", e.mean)?;
        x.set_item("std_err", e.std_err)?;
        d.set_item(name, x)?;
    }
    if let Some(t) = target {
        if !(t.is_finite() && t > 0.0 && t < 1.0) {
            return Err(to_py_err(Error::invalid(
                "target",
                t,
                "a relative standard error in (0, 1)",
            )));
        }
        d.set_item("reached", s.reached(t))?;
    }
    Ok(d)
}
