//! `granflow.collide` and its result, `granflow.CollisionResult`
//! (DESIGN.md §2.1 `collide`, §2.3).

use crate::errors::IntoPyResult;
use crate::options::{json_float, law_dict, short, Damping, LawOptions};
use granflow_core::collision::{Collision, CollisionResult as CoreResult, Method, Outcome};
use granflow_core::contact::{LawDescription, LawInput};
use granflow_core::Error;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Most integrator steps a recorded (`record=True`) fixed-step collision may
/// keep (4 arrays of 8 bytes each: 160 MB).
pub const MAX_RECORDED_STEPS: u64 = 5_000_000;

/// Which method the user asked for, before `steps_per_contact` is turned into `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MethodRequest {
    /// Adaptive with this tolerance.
    Adaptive(f64),
    /// Fixed step with this dt (s).
    FixedDt(f64),
    /// Fixed step with dt = t_c / N.
    FixedSteps(f64),
}

/// Check the `method`, `dt` and `steps_per_contact` keywords together.
pub fn method_request(
    method: &str,
    rtol: f64,
    dt: Option<f64>,
    steps_per_contact: Option<f64>,
) -> granflow_core::Result<MethodRequest> {
    match (method, dt, steps_per_contact) {
        ("adaptive", None, None) => Ok(MethodRequest::Adaptive(rtol)),
        ("adaptive", Some(dt), _) => Err(Error::invalid(
            "dt",
            dt,
            "nothing unless method = \"fixed\"",
        )),
        ("adaptive", None, Some(n)) => Err(Error::invalid(
            "steps_per_contact",
            n,
            "nothing unless method = \"fixed\"",
        )),
        ("fixed", Some(dt), None) => Ok(MethodRequest::FixedDt(dt)),
        ("fixed", None, Some(n)) => Ok(MethodRequest::FixedSteps(n)),
        ("fixed", None, None) => Err(Error::MissingParameter {
            name: "dt",
            expected: "a time step dt (s) or steps_per_contact for method = \"fixed\"",
        }),
        ("fixed", Some(_), Some(_)) => Err(Error::ConflictingParameters {
            name: "dt",
            allowed: "either dt or steps_per_contact, not both",
        }),
        (other, _, _) => Err(Error::InvalidParameter {
            name: "method",
            value: other.to_string(),
            allowed: "one of adaptive, fixed",
        }),
    }
}

/// Everything `collide` computes without the interpreter.
struct Solved {
    result: CoreResult,
    m_eff: f64,
    method: Method,
    law: LawDescription,
    calibrated_c: Option<f64>,
}

fn solve(
    input: &LawInput,
    v0: f64,
    request: MethodRequest,
    record: bool,
) -> granflow_core::Result<Solved> {
    let resolved = input.resolve(v0)?;
    let col = Collision::new(resolved.law, resolved.m_eff, v0, input.tension)?;
    let method = match request {
        MethodRequest::Adaptive(rtol) => Method::Adaptive { rtol },
        MethodRequest::FixedDt(dt) => Method::FixedStep { dt },
        MethodRequest::FixedSteps(n) => Method::FixedStep {
            dt: col.dt_for_steps_per_contact(n)?,
        },
    };
    let result = match (method, record) {
        (Method::FixedStep { dt }, true) => {
            // Count the steps first so that a tiny dt cannot exhaust memory.
            let probe = col.solve(method, false)?;
            if probe.steps > MAX_RECORDED_STEPS {
                return Err(Error::invalid(
                    "dt",
                    dt,
                    "a time step giving at most 5000000 recorded steps when record = True",
                ));
            }
            col.solve(method, true)?
        }
        _ => col.solve(method, record)?,
    };
    Ok(Solved {
        result,
        m_eff: resolved.m_eff,
        method,
        law: resolved.law.describe(input.tension),
        calibrated_c: resolved.calibration.map(|c| c.c),
    })
}

/// Result of one two-body normal collision (`granflow.collide`).
///
/// Scalars: `outcome` ("rebound" or "no_rebound"), `rebounded`,
/// `restitution`, `contact_time` (s, None without rebound), `max_overlap` (m),
/// `max_force` (N), `min_force` (N, negative when the force reverses),
/// `dissipated_energy` (J), `steps`, `force_evaluations`, `v0`, `m_eff`,
/// `method`, `dt` (None for adaptive), `law` (dict), `calibrated_c`.
/// Time series (numpy float64, read-only, None unless `record=True`):
/// `time`, `overlap`, `force`, `velocity`.
#[pyclass(frozen, module = "granflow", name = "CollisionResult")]
pub struct CollisionResult {
    /// `"rebound"` or `"no_rebound"`.
    #[pyo3(get)]
    outcome: String,
    /// True when the grains separated.
    #[pyo3(get)]
    rebounded: bool,
    /// Coefficient of restitution (0 without rebound).
    #[pyo3(get)]
    restitution: f64,
    /// Contact duration (s), `None` without rebound.
    #[pyo3(get)]
    contact_time: Option<f64>,
    /// Maximum overlap (m).
    #[pyo3(get)]
    max_overlap: f64,
    /// Maximum force (N).
    #[pyo3(get)]
    max_force: f64,
    /// Most negative force (N).
    #[pyo3(get)]
    min_force: f64,
    /// Energy dissipated by the damping (J).
    #[pyo3(get)]
    dissipated_energy: f64,
    /// Integrator steps.
    #[pyo3(get)]
    steps: u64,
    /// Force evaluations.
    #[pyo3(get)]
    force_evaluations: u64,
    /// Impact velocity (m/s).
    #[pyo3(get)]
    v0: f64,
    /// Effective mass (kg).
    #[pyo3(get)]
    m_eff: f64,
    /// `"adaptive"` or `"fixed"`.
    #[pyo3(get)]
    method: String,
    /// Fixed time step (s), `None` for adaptive.
    #[pyo3(get)]
    dt: Option<f64>,
    /// Damping calibrated from `restitution`, else `None`.
    #[pyo3(get)]
    calibrated_c: Option<f64>,
    law: LawDescription,
    time: Option<Py<PyArray1<f64>>>,
    overlap: Option<Py<PyArray1<f64>>>,
    force: Option<Py<PyArray1<f64>>>,
    velocity: Option<Py<PyArray1<f64>>>,
}

fn read_only_array(py: Python<'_>, v: Vec<f64>) -> PyResult<Py<PyArray1<f64>>> {
    let a = v.into_pyarray(py);
    a.getattr("flags")?.setattr("writeable", false)?;
    Ok(a.unbind())
}

fn bound<'py>(py: Python<'py>, a: &Option<Py<PyArray1<f64>>>) -> Option<Bound<'py, PyArray1<f64>>> {
    a.as_ref().map(|a| a.bind(py).clone())
}

#[pymethods]
impl CollisionResult {
    /// The law with its parameters: dict with keys name, k, c, alpha, beta, tension.
    #[getter]
    fn law<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        law_dict(py, &self.law)
    }

    /// Time since first contact (s), numpy float64, or `None` unless `record=True`.
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        bound(py, &self.time)
    }

    /// Overlap (m), numpy float64, or `None` unless `record=True`.
    #[getter]
    fn overlap<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        bound(py, &self.overlap)
    }

    /// Normal force (N), numpy float64, or `None` unless `record=True`.
    #[getter]
    fn force<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        bound(py, &self.force)
    }

    /// Overlap rate (m/s, positive while approaching), or `None` unless `record=True`.
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        bound(py, &self.velocity)
    }

    /// A JSON-able dict with the keys of `granflow collide --json`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("restitution", json_float(self.restitution))?;
        d.set_item("contact_time", self.contact_time.and_then(json_float))?;
        d.set_item("max_overlap", json_float(self.max_overlap))?;
        d.set_item("max_force", json_float(self.max_force))?;
        d.set_item("min_force", json_float(self.min_force))?;
        d.set_item("dissipated_energy", json_float(self.dissipated_energy))?;
        d.set_item("outcome", &self.outcome)?;
        d.set_item("steps", self.steps)?;
        d.set_item("force_evaluations", self.force_evaluations)?;
        d.set_item("v0", self.v0)?;
        d.set_item("m_eff", self.m_eff)?;
        d.set_item("method", &self.method)?;
        d.set_item("dt", self.dt)?;
        d.set_item("law", law_dict(py, &self.law)?)?;
        d.set_item("calibrated_c", self.calibrated_c)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let tc = self.contact_time.map_or_else(|| "None".to_string(), short);
        let dt = self
            .dt
            .map_or_else(String::new, |dt| format!(", dt={}", short(dt)));
        format!(
            "CollisionResult(outcome='{}', restitution={}, contact_time={}, max_overlap={}, \
             max_force={}, min_force={}, law='{}' k={} c={} alpha={} beta={} tension={}, \
             v0={}, method='{}'{}, steps={}, recorded={})",
            self.outcome,
            short(self.restitution),
            tc,
            short(self.max_overlap),
            short(self.max_force),
            short(self.min_force),
            self.law.name,
            short(self.law.k),
            short(self.law.c),
            self.law.alpha,
            self.law.beta,
            self.law.tension.name(),
            short(self.v0),
            self.method,
            dt,
            self.steps,
            if self.time.is_some() { "True" } else { "False" },
        )
    }
}

/// Solve one two-body normal collision `m_eff x'' = -F(x, x')` from first
/// contact (x = 0, x' = v0) to separation (paper Eq. 1, Fig. 1, Table 1).
///
/// Law options (keyword-only, SI units): `law` ("linear", "hertz", "power"),
/// `k` (or `young` and `poisson` for hertz), damping as at most one of `c`,
/// `a` (beta = 1/2 law, C = 1.5 A K) or `restitution` (C calibrated at `v0`),
/// `alpha`, `beta`, and `mass_eff` (kg) or `diameter` (m) and `density`
/// (kg/m^3) of two equal spheres. `v0` is the impact velocity (m/s).
/// `tension` is "allowed" (force reversal, contact ends at zero overlap: the
/// paper) or "clamped" (force >= 0, contact ends at zero force).
///
/// `method="adaptive"`: Dormand-Prince 5(4) at relative tolerance `rtol`.
/// `method="fixed"`: the bulk engine's velocity-Verlet step with either `dt`
/// (s) or `steps_per_contact=N` (dt = t_c / N, t_c the adaptive contact time
/// of this collision). `record=True` keeps the time series as numpy arrays.
///
/// Returns a `CollisionResult`. Raises `ParameterError` (a `ValueError`)
/// naming the bad parameter, `UnreachableError` (a `ValueError`) when
/// `steps_per_contact` is given for a contact that never ends, and
/// `NoConvergenceError` (a `RuntimeError`) when the solver gives up.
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
    method = "adaptive",
    rtol = 1e-12,
    dt = None,
    steps_per_contact = None,
    record = false,
))]
#[allow(clippy::too_many_arguments)]
pub fn collide(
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
    method: &str,
    rtol: f64,
    dt: Option<f64>,
    steps_per_contact: Option<f64>,
    record: bool,
) -> PyResult<CollisionResult> {
    let options = LawOptions {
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
    };
    let input = options.input(Damping { c, a, restitution }).py()?;
    let request = method_request(method, rtol, dt, steps_per_contact).py()?;
    let solved = py.detach(|| solve(&input, v0, request, record)).py()?;
    into_result(py, solved, v0)
}

fn into_result(py: Python<'_>, s: Solved, v0: f64) -> PyResult<CollisionResult> {
    let r = s.result;
    let (time, overlap, force, velocity) = match r.series {
        Some(series) => (
            Some(read_only_array(py, series.time)?),
            Some(read_only_array(py, series.overlap)?),
            Some(read_only_array(py, series.force)?),
            Some(read_only_array(py, series.velocity)?),
        ),
        None => (None, None, None, None),
    };
    let (method, dt) = match s.method {
        Method::Adaptive { .. } => ("adaptive", None),
        Method::FixedStep { dt } => ("fixed", Some(dt)),
    };
    Ok(CollisionResult {
        outcome: match r.outcome {
            Outcome::Rebound => "rebound",
            Outcome::NoRebound => "no_rebound",
        }
        .to_string(),
        rebounded: r.outcome == Outcome::Rebound,
        restitution: r.restitution,
        contact_time: r.contact_time,
        max_overlap: r.max_overlap,
        max_force: r.max_force,
        min_force: r.min_force,
        dissipated_energy: r.dissipated_energy,
        steps: r.steps,
        force_evaluations: r.force_evaluations,
        v0,
        m_eff: s.m_eff,
        method: method.to_string(),
        dt,
        calibrated_c: s.calibrated_c,
        law: s.law,
        time,
        overlap,
        force,
        velocity,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signature_default_is_the_core_tolerance() {
        assert_eq!(granflow_core::collision::DEFAULT_RTOL, 1e-12);
    }

    #[test]
    fn method_keywords_are_checked_together() {
        assert_eq!(
            method_request("adaptive", 1e-10, None, None).unwrap(),
            MethodRequest::Adaptive(1e-10)
        );
        assert_eq!(
            method_request("fixed", 1e-12, None, Some(50.0)).unwrap(),
            MethodRequest::FixedSteps(50.0)
        );
        let msg = |m, dt, n| method_request(m, 1e-12, dt, n).unwrap_err().to_string();
        assert!(msg("fixed", None, None).contains("`dt`"));
        assert!(msg("fixed", Some(1e-6), Some(50.0)).contains("`dt`"));
        assert!(msg("adaptive", Some(1e-6), None).contains("`dt`"));
        assert_eq!(
            msg("euler", None, None),
            "invalid value euler for `method`: expected one of adaptive, fixed"
        );
    }

    #[test]
    fn fixed_step_record_is_bounded() {
        let input = LawInput {
            law: Some("linear".into()),
            k: Some(1e4),
            c: Some(0.52),
            diameter: Some(0.01),
            density: Some(1000.0),
            ..Default::default()
        };
        let ok = solve(&input, 0.6, MethodRequest::FixedSteps(50.0), true).unwrap();
        let series = ok.result.series.unwrap();
        assert_eq!(series.time.len(), series.velocity.len());
        let err = solve(&input, 0.6, MethodRequest::FixedDt(8e-11), true)
            .err()
            .unwrap();
        assert!(err.to_string().contains("recorded steps"), "{err}");
    }
}
