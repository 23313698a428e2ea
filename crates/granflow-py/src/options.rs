//! Converting Python keyword arguments into core inputs, and core law
//! descriptions into Python dicts. Names and messages are the core's
//! ([`LawInput`]), so Python, the CLI and TOML agree.

use granflow_core::contact::{LawDescription, LawInput, Tension};
use granflow_core::Error;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Parse the `tension` keyword: `"allowed"` (paper) or `"clamped"`.
pub fn tension(name: &str) -> granflow_core::Result<Tension> {
    match name {
        "allowed" => Ok(Tension::Allowed),
        "clamped" => Ok(Tension::Clamped),
        other => Err(Error::InvalidParameter {
            name: "tension",
            value: other.to_string(),
            allowed: "one of allowed, clamped",
        }),
    }
}

/// The law options every function shares (`LawInput` without the damping).
#[derive(Debug, Clone, Default)]
pub struct LawOptions<'a> {
    /// `linear`, `hertz` or `power`.
    pub law: &'a str,
    /// Stiffness K.
    pub k: Option<f64>,
    /// Stiffness exponent.
    pub alpha: Option<f64>,
    /// Damping exponent.
    pub beta: Option<f64>,
    /// Young's modulus (Pa).
    pub young: Option<f64>,
    /// Poisson ratio.
    pub poisson: Option<f64>,
    /// Effective mass (kg).
    pub mass_eff: Option<f64>,
    /// Diameter of two equal spheres (m).
    pub diameter: Option<f64>,
    /// Density of two equal spheres (kg/m^3).
    pub density: Option<f64>,
    /// `allowed` or `clamped`.
    pub tension: &'a str,
}

/// The damping options: at most one of them.
#[derive(Debug, Clone, Copy, Default)]
pub struct Damping {
    /// Damping C.
    pub c: Option<f64>,
    /// Dissipative time A (s) of the beta = 1/2 law.
    pub a: Option<f64>,
    /// Target restitution.
    pub restitution: Option<f64>,
}

impl LawOptions<'_> {
    /// The core input with the given damping options.
    pub fn input(&self, damping: Damping) -> granflow_core::Result<LawInput> {
        Ok(LawInput {
            law: Some(self.law.to_string()),
            k: self.k,
            c: damping.c,
            a: damping.a,
            restitution: damping.restitution,
            alpha: self.alpha,
            beta: self.beta,
            young: self.young,
            poisson: self.poisson,
            mass_eff: self.mass_eff,
            diameter: self.diameter,
            density: self.density,
            tension: tension(self.tension)?,
        })
    }
}

/// A law description as a Python dict with keys name, k, c, alpha, beta,
/// tension (the `law` object of the CLI's JSON).
pub fn law_dict<'py>(py: Python<'py>, d: &LawDescription) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("name", d.name)?;
    dict.set_item("k", d.k)?;
    dict.set_item("c", d.c)?;
    dict.set_item("alpha", d.alpha)?;
    dict.set_item("beta", d.beta)?;
    dict.set_item("tension", d.tension.name())?;
    Ok(dict)
}

/// A float for JSON: non-finite values become `None` (as serde_json writes
/// them as `null`).
pub fn json_float(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// A float with 6 significant digits for `__repr__`.
pub fn short(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let rounded: f64 = format!("{x:.5e}").parse().unwrap_or(x);
    if rounded != 0.0 && !(1e-4..1e6).contains(&rounded.abs()) {
        format!("{rounded:e}")
    } else {
        format!("{rounded}")
    }
}

/// Check that a helper's argument is finite and > 0.
pub fn positive(name: &'static str, value: f64) -> granflow_core::Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(name, value, "a finite number > 0"))
    }
}

/// Check a Poisson ratio in [0, 0.5).
pub fn poisson(value: f64) -> granflow_core::Result<f64> {
    if value.is_finite() && (0.0..0.5).contains(&value) {
        Ok(value)
    } else {
        Err(Error::invalid(
            "poisson",
            value,
            "a Poisson ratio in [0, 0.5)",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tension_names_the_keyword() {
        assert_eq!(tension("allowed").unwrap(), Tension::Allowed);
        assert_eq!(tension("clamped").unwrap(), Tension::Clamped);
        assert_eq!(
            tension("sometimes").unwrap_err().to_string(),
            "invalid value sometimes for `tension`: expected one of allowed, clamped"
        );
    }

    #[test]
    fn short_keeps_six_digits() {
        assert_eq!(short(0.600_000_000_1), "0.6");
        assert_eq!(short(5.123_456_7e-5), "5.12346e-5");
        assert_eq!(short(0.0), "0");
        assert_eq!(short(f64::NEG_INFINITY), "-inf");
    }
}
