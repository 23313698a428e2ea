//! # granflow-py
//!
//! The compiled module `granflow._native`: thin pyo3 wrappers of
//! `granflow-core` (collisions, calibration, and the sheared-box
//! [`simulation::Simulation`] built from `granflow-config` cases). The functions only convert arguments and results; the
//! physics runs with the GIL released (`py.detach`). Core errors become the
//! exceptions of [`errors`] (`ValueError` subclasses for bad parameters).
//!
//! The pure-Python package `python/granflow` re-exports everything from here;
//! the stubs are in `python/granflow/_native.pyi`.

pub mod analysis;
pub mod calibrate;
pub mod collision;
pub mod errors;
pub mod helpers;
pub mod options;
pub mod simulation;
pub mod sweep;

use pyo3::prelude::*;

/// The `granflow._native` module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<collision::CollisionResult>()?;
    m.add_class::<calibrate::Calibration>()?;
    m.add_class::<simulation::Simulation>()?;
    m.add_function(wrap_pyfunction!(collision::collide, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate::contact_time, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::sphere_mass, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::hertz_stiffness, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::rayleigh_time, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::linear_damping, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::ramirez_v_star, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::ramirez_series, m)?)?;
    m.add_function(wrap_pyfunction!(helpers::bridges_ice, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::block_average, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::mser5, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::steady_stress, m)?)?;
    m.add(
        "STOP_MIN_STEADY_SAMPLES",
        granflow_core::measure::STOP_MIN_STEADY_SAMPLES,
    )?;
    Ok(())
}
