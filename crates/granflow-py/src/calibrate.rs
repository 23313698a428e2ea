//! `granflow.calibrate`, `granflow.Calibration` and `granflow.contact_time`
//! (paper Table 1; DESIGN.md §1.2–1.3).

use crate::errors::IntoPyResult;
use crate::options::{law_dict, short, Damping, LawOptions};
use granflow_core::calibrate::{self as core_calibrate, CalibrationMethod};
use granflow_core::contact::{LawDescription, LawInput};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The damping that gives a target restitution (`granflow.calibrate`).
///
/// Attributes: `c`, `target`, `achieved` (restitution the adaptive solver
/// gives with `c`), `v0`, `method` ("closed_form" or "root_finding"),
/// `collisions` (0 for the closed form), `velocity_independent`, `m_eff`,
/// `law` (dict with the calibrated c).
#[pyclass(frozen, module = "granflow", name = "Calibration")]
pub struct Calibration {
    /// Damping C (SI units of the law).
    #[pyo3(get)]
    c: f64,
    /// Requested restitution.
    #[pyo3(get)]
    target: f64,
    /// Restitution the adaptive solver gives with `c`.
    #[pyo3(get)]
    achieved: f64,
    /// Impact velocity (m/s).
    #[pyo3(get)]
    v0: f64,
    /// `"closed_form"` or `"root_finding"`.
    #[pyo3(get)]
    method: String,
    /// Collisions solved (0 for the closed form).
    #[pyo3(get)]
    collisions: u32,
    /// True when e does not depend on the impact velocity (paper Eq. 6).
    #[pyo3(get)]
    velocity_independent: bool,
    /// Effective mass (kg).
    #[pyo3(get)]
    m_eff: f64,
    law: LawDescription,
}

#[pymethods]
impl Calibration {
    /// The law with the calibrated damping: dict with keys name, k, c, alpha, beta, tension.
    #[getter]
    fn law<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        law_dict(py, &self.law)
    }

    /// A JSON-able dict with the keys of `granflow calibrate --json`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("c", self.c)?;
        d.set_item("target", self.target)?;
        d.set_item("achieved", self.achieved)?;
        d.set_item("v0", self.v0)?;
        d.set_item("method", &self.method)?;
        d.set_item("collisions", self.collisions)?;
        d.set_item("velocity_independent", self.velocity_independent)?;
        d.set_item("m_eff", self.m_eff)?;
        d.set_item("law", law_dict(py, &self.law)?)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Calibration(c={}, target={}, achieved={}, v0={}, law='{}' k={} alpha={} beta={} \
             tension={}, method='{}', collisions={})",
            self.c,
            self.target,
            self.achieved,
            short(self.v0),
            self.law.name,
            short(self.law.k),
            self.law.alpha,
            self.law.beta,
            self.law.tension.name(),
            self.method,
            self.collisions,
        )
    }
}

fn run_calibration(input: &LawInput, v0: f64, target: f64) -> granflow_core::Result<Calibration> {
    let m_eff = input.mass_eff()?;
    let law = input.undamped_law()?;
    let cal = core_calibrate::calibrate(law, m_eff, v0, input.tension, target)?;
    let (method, collisions) = match cal.method {
        CalibrationMethod::ClosedForm => ("closed_form", 0),
        CalibrationMethod::RootFinding { collisions } => ("root_finding", collisions),
    };
    Ok(Calibration {
        c: cal.c,
        target: cal.target,
        achieved: cal.achieved,
        v0: cal.v0,
        method: method.to_string(),
        collisions,
        velocity_independent: law.velocity_independent(),
        m_eff,
        law: cal.law.describe(input.tension),
    })
}

/// The damping C (SI units of the law) that gives restitution `restitution`
/// in (0, 1] at impact velocity `v0` (m/s), paper Table 1.
///
/// The linear law with force reversal uses the closed form of Eqs. 2-3; any
/// other law (or clamped tension) root-finds on C with the adaptive collision
/// solver. Law options as for `collide` (without damping). Returns a
/// `Calibration`; raises `ParameterError` (a `ValueError`) for bad parameters
/// and `UnreachableError` (a `ValueError`) when no damping gives the target.
#[pyfunction]
#[pyo3(signature = (
    *,
    restitution,
    v0 = 0.6,
    law = "linear",
    k = None,
    alpha = None,
    beta = None,
    young = None,
    poisson = None,
    mass_eff = None,
    diameter = None,
    density = None,
    tension = "allowed",
))]
#[allow(clippy::too_many_arguments)]
pub fn calibrate(
    py: Python<'_>,
    restitution: f64,
    v0: f64,
    law: &str,
    k: Option<f64>,
    alpha: Option<f64>,
    beta: Option<f64>,
    young: Option<f64>,
    poisson: Option<f64>,
    mass_eff: Option<f64>,
    diameter: Option<f64>,
    density: Option<f64>,
    tension: &str,
) -> PyResult<Calibration> {
    let input = LawOptions {
        law,
        k,
        alpha,
        beta,
        young,
        poisson,
        mass_eff,
        diameter,
        density,
        tension,
    }
    .input(Damping::default())
    .py()?;
    py.detach(|| run_calibration(&input, v0, restitution)).py()
}

/// Contact time (s) of a law at impact velocity `v0` (m/s), from the
/// adaptive collision solver. Law options as for `collide`. Raises
/// `UnreachableError` (a `ValueError`) when the grains never separate.
#[pyfunction]
#[pyo3(signature = (
    *,
    law = "linear",
    k = None,
    c = None,
    alpha = None,
    beta = None,
    a = None,
    restitution = None,
    young = None,
    poisson = None,
    mass_eff = None,
    diameter = None,
    density = None,
    v0,
    tension = "allowed",
))]
#[allow(clippy::too_many_arguments)]
pub fn contact_time(
    py: Python<'_>,
    law: &str,
    k: Option<f64>,
    c: Option<f64>,
    alpha: Option<f64>,
    beta: Option<f64>,
    a: Option<f64>,
    restitution: Option<f64>,
    young: Option<f64>,
    poisson: Option<f64>,
    mass_eff: Option<f64>,
    diameter: Option<f64>,
    density: Option<f64>,
    v0: f64,
    tension: &str,
) -> PyResult<f64> {
    let input = LawOptions {
        law,
        k,
        alpha,
        beta,
        young,
        poisson,
        mass_eff,
        diameter,
        density,
        tension,
    }
    .input(Damping { c, a, restitution })
    .py()?;
    py.detach(|| {
        let r = input.resolve(v0)?;
        core_calibrate::contact_time(r.law, r.m_eff, v0, input.tension)
    })
    .py()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_linear_and_quarter_columns() {
        let input = |law: &str, k, beta| LawInput {
            law: Some(law.into()),
            k: Some(k),
            beta,
            diameter: Some(0.01),
            density: Some(1000.0),
            ..Default::default()
        };
        let lin = run_calibration(&input("linear", 1e4, None), 0.6, 0.4).unwrap();
        assert!((lin.c - 0.91).abs() < 0.005, "{}", lin.c);
        assert_eq!(lin.method, "closed_form");
        let hz = run_calibration(&input("hertz", 1e6, Some(0.25)), 0.6, 0.4).unwrap();
        assert!((hz.c - 10.13).abs() < 0.01, "{}", hz.c);
        assert!(hz.velocity_independent);
        assert!(hz.collisions > 0);
    }
}
