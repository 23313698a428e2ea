//! Thin wrappers of the core's closed-form relations and reference models
//! (paper Eqs. 2–4, 8, 9 and the Rayleigh time). Arguments are checked so that
//! a meaningless input raises `ValueError` instead of returning NaN.

use crate::errors::IntoPyResult;
use crate::options::{poisson as check_poisson, positive};
use granflow_core::contact::material;
use granflow_core::reference;
use granflow_core::Error;
use pyo3::prelude::*;

/// Mass (kg) of a sphere of diameter `d` (m) and density `rho` (kg/m^3).
#[pyfunction]
pub fn sphere_mass(d: f64, rho: f64) -> PyResult<f64> {
    Ok(material::sphere_mass(
        positive("d", d).py()?,
        positive("rho", rho).py()?,
    ))
}

/// Hertz stiffness `K = (4/3) E* sqrt(R*)` (N/m^1.5), `E* = E / (2 (1 - nu^2))`.
#[pyfunction]
pub fn hertz_stiffness(young: f64, poisson: f64, r_eff: f64) -> PyResult<f64> {
    Ok(material::hertz_stiffness(
        positive("young", young).py()?,
        check_poisson(poisson).py()?,
        positive("r_eff", r_eff).py()?,
    ))
}

/// Rayleigh time `T_R = pi R / (0.16 nu + 0.88) sqrt(rho / G)` (s).
#[pyfunction]
pub fn rayleigh_time(radius: f64, density: f64, young: f64, poisson: f64) -> PyResult<f64> {
    Ok(material::rayleigh_time(
        positive("radius", radius).py()?,
        positive("density", density).py()?,
        positive("young", young).py()?,
        check_poisson(poisson).py()?,
    ))
}

/// Linear damping `C = 2 zeta sqrt(m_eff K)` (N s/m) for restitution `e` (Eqs. 2–3).
#[pyfunction]
pub fn linear_damping(e: f64, m_eff: f64, k: f64) -> PyResult<f64> {
    if !(e.is_finite() && e > 0.0 && e <= 1.0) {
        return Err(Error::invalid("e", e, "a restitution in (0, 1]")).py();
    }
    Ok(material::linear_damping(
        e,
        positive("m_eff", m_eff).py()?,
        positive("k", k).py()?,
    ))
}

/// Characteristic velocity `v*` (m/s) of the Ramirez et al. (1999) series (Eq. 8).
#[pyfunction]
pub fn ramirez_v_star(a: f64, k: f64, m_eff: f64) -> PyResult<f64> {
    Ok(reference::ramirez_v_star(
        positive("a", a).py()?,
        positive("k", k).py()?,
        positive("m_eff", m_eff).py()?,
    ))
}

/// Restitution of the Ramirez et al. (1999) series (Eq. 8), valid for `v << v*`.
#[pyfunction]
pub fn ramirez_series(v: f64, v_star: f64) -> PyResult<f64> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(Error::invalid("v", v, "a finite number >= 0")).py();
    }
    Ok(reference::ramirez_series(
        v,
        positive("v_star", v_star).py()?,
    ))
}

/// Bridges et al. (1984) ice fit `e = 0.32 v^-0.234`, `v` in cm/s (Eq. 9), capped at 1.
#[pyfunction]
pub fn bridges_ice(v_cm_per_s: f64) -> PyResult<f64> {
    Ok(reference::bridges_ice(
        positive("v_cm_per_s", v_cm_per_s).py()?,
    ))
}
