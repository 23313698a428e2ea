//! `granflow.Simulation`: a sheared-box DEM run built from a case (a TOML
//! file, a TOML string or a dict), stepped with the GIL released, its state
//! and measurements returned as numpy arrays and dicts (DESIGN.md §2.3, §2.4).
//!
//! Every way of building a case goes through `granflow_config::load_case`,
//! so the validation and its messages are those of the CLI: a dict is first
//! turned into TOML text here (Python value -> `toml::Value` -> text).
//!
//! # Panics
//! The core never panics on user data, but a bug must not take the
//! interpreter down with it either: pyo3 would turn a panic into
//! `pyo3_runtime.PanicException`, a `BaseException` that `except Exception`
//! does not catch, leaving a half-stepped state behind. So the engine calls
//! ([`guarded`]) catch the unwind, raise `granflow.GranflowError`, and mark
//! the simulation broken: every later call raises the same error rather
//! than read a state the panic left inconsistent.

use crate::errors::{case_error, checkpoint_error, internal_error, io_error, to_py_err};
use granflow_config::{load_case, Case, CaseError};
use granflow_core::engine::Simulation as CoreSimulation;
use granflow_core::measure::Sample;
use granflow_core::Error;
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::Instant;

/// Wall time (s) the engine runs detached between two checks for signals
/// (Ctrl-C) in [`Simulation::run`] and [`Simulation::step`].
pub const SIGNAL_CHECK_SECONDS: f64 = 0.05;

/// Steps of the first chunk, before the chunk is sized from its wall time.
const FIRST_CHUNK: u64 = 8;

/// Source name of a case given as a TOML string (as in `CaseError`).
pub const STRING_SOURCE: &str = "<string>";

/// Source name of a case given as a dict.
pub const DICT_SOURCE: &str = "<dict>";

/// Most particles a `Simulation` is built with (about 1.1 kB each, so
/// ~11 GB). A bigger box is refused before anything is allocated: the
/// config accepts boxes up to 1000 diameters a side (~1e9 grains), whose
/// allocation would get the interpreter killed rather than raise.
pub const MAX_PARTICLES: usize = 10_000_000;

/// Deepest nesting of a dict case (the schema needs 3 levels).
const MAX_DEPTH: usize = 16;

/// Why an engine call failed.
#[derive(Debug)]
pub enum Failure {
    /// A typed core error.
    Core(Error),
    /// A panic, with its message.
    Panic(String),
}

/// Run `f` on a worker thread of rayon's global pool while the calling
/// thread waits (`rayon::scope` from outside the pool). The engine's
/// parallel phases then start on a worker, as they do inside the pool of
/// `granflow run`, instead of each one handing its work from the Python
/// thread to the pool and waiting to be woken (two thread switches per
/// phase, two or more phases per step).
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}

/// Run `f`, turning a panic into [`Failure::Panic`] (module docs: why).
pub fn guarded<T>(f: impl FnOnce() -> granflow_core::Result<T>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(Failure::Core(e)),
        Err(payload) => Err(Failure::Panic(
            payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_string()),
        )),
    }
}

/// The Python error of a case error. Positions in a dict case would point
/// into the TOML text generated from it, which the user never sees: they
/// are dropped, leaving `<dict>: `key`: message`.
fn case_err(mut e: CaseError) -> PyErr {
    if e.source == DICT_SOURCE {
        e.position = None;
    }
    case_error(&e)
}

/// A case-level error (no position) naming `key`, in the config crate's format.
fn key_error(source: &str, key: &str, message: String) -> CaseError {
    CaseError {
        source: source.to_string(),
        position: None,
        key: (!key.is_empty()).then(|| key.to_string()),
        message,
    }
}

/// Convert a Python value to a TOML value; `key` (dotted) names it in errors.
/// Accepts bool, int, float, str, dict (str keys), list and tuple, and
/// anything with a `tolist()` method (numpy arrays and scalars).
pub fn toml_value(
    source: &str,
    key: &str,
    obj: &Bound<'_, PyAny>,
    depth: usize,
) -> Result<toml::Value, CaseError> {
    let bad = |message: String| key_error(source, key, message);
    if depth > MAX_DEPTH {
        return Err(bad(format!("nested deeper than {MAX_DEPTH} levels")));
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.is_truthy().unwrap_or(false)));
    }
    if obj.is_instance_of::<PyInt>() {
        return obj
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| bad(format!("integer {obj} does not fit in 64 bits")));
    }
    if let Ok(f) = obj.cast::<PyFloat>() {
        return Ok(toml::Value::Float(f.value()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return s
            .to_str()
            .map(|s| toml::Value::String(s.to_string()))
            .map_err(|_| bad("a string that is not valid UTF-8".to_string()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let name = k
                .cast::<PyString>()
                .ok()
                .and_then(|s| s.to_str().ok().map(str::to_string))
                .ok_or_else(|| bad(format!("a table key must be a str, not {}", type_name(&k))))?;
            let sub = if key.is_empty() {
                name.clone()
            } else {
                format!("{key}.{name}")
            };
            table.insert(name, toml_value(source, &sub, &v, depth + 1)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items = obj
            .try_iter()
            .map_err(|e| bad(e.to_string()))?
            .map(|item| {
                let item = item.map_err(|e| bad(e.to_string()))?;
                toml_value(source, key, &item, depth + 1)
            })
            .collect::<Result<Vec<_>, _>>()?;
        return Ok(toml::Value::Array(items));
    }
    if obj.is_none() {
        return Err(bad(
            "None has no TOML form: leave the key out instead".to_string()
        ));
    }
    if let Ok(list) = obj.call_method0("tolist") {
        return toml_value(source, key, &list, depth + 1);
    }
    Err(bad(format!(
        "a value of type {} has no TOML form (expected bool, int, float, str, dict or list)",
        type_name(obj)
    )))
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".to_string())
}

/// The TOML text of a case given as a dict (same structure as the file).
pub fn dict_to_toml(case: &Bound<'_, PyAny>) -> Result<String, CaseError> {
    if !case.is_instance_of::<PyDict>() {
        return Err(key_error(
            DICT_SOURCE,
            "",
            format!("expected a dict, not {}", type_name(case)),
        ));
    }
    let value = toml_value(DICT_SOURCE, "", case, 0)?;
    toml::to_string(&value)
        .map_err(|e| key_error(DICT_SOURCE, "", format!("cannot write as TOML: {e}")))
}

/// The `set=` overrides as `KEY=VALUE` strings: `None`, a dict of dotted key
/// to Python value (written as TOML, so a str is a TOML string), a list or
/// tuple of `"KEY=VALUE"` strings (VALUE in TOML syntax, as the CLI's
/// `--set`), or one such string.
pub fn overrides(set: Option<&Bound<'_, PyAny>>) -> Result<Vec<String>, CaseError> {
    let Some(set) = set.filter(|s| !s.is_none()) else {
        return Ok(Vec::new());
    };
    let source = "--set";
    if let Ok(s) = set.cast::<PyString>() {
        return Ok(vec![s.to_string()]);
    }
    if let Ok(d) = set.cast::<PyDict>() {
        let mut out = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key = k
                .cast::<PyString>()
                .map(|s| s.to_string())
                .map_err(|_| key_error(source, "", "keys must be dotted str paths".into()))?;
            let value = toml_value(source, &key, &v, 0)?;
            out.push(format!("{key}={value}"));
        }
        return Ok(out);
    }
    if set.is_instance_of::<PyList>() || set.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for item in set
            .try_iter()
            .map_err(|e| key_error(source, "", e.to_string()))?
        {
            let item = item.map_err(|e| key_error(source, "", e.to_string()))?;
            let s = item.cast::<PyString>().map_err(|_| {
                key_error(
                    source,
                    "",
                    format!("expected \"KEY=VALUE\" strings, not {}", type_name(&item)),
                )
            })?;
            out.push(s.to_string());
        }
        return Ok(out);
    }
    Err(key_error(
        source,
        "",
        format!(
            "expected a dict, a list of \"KEY=VALUE\" strings or None, not {}",
            type_name(set)
        ),
    ))
}

/// The steps to reach `strain` from step 0, as
/// [`CoreSimulation::run_to_strain`] counts them: `ceil(strain / (gdot dt))`.
/// Fails, with the core's messages, without shear or for a bad strain.
pub fn steps_to_strain(sim: &CoreSimulation, strain: f64) -> granflow_core::Result<u64> {
    let p = sim.parameters();
    let rate = p.shear_rate_per_s * p.dt;
    if rate.is_nan() || rate <= 0.0 {
        return Err(Error::invalid(
            "shear_rate",
            sim.spec().shear_rate,
            "a shear rate > 0 to run to a strain",
        ));
    }
    if !(strain.is_finite() && strain >= 0.0) {
        return Err(Error::invalid("strain", strain, "a finite number >= 0"));
    }
    Ok((strain / rate).ceil() as u64)
}

/// The next chunk size: about [`SIGNAL_CHECK_SECONDS`] of wall time, from
/// the `done` steps that took `seconds`; grows at most 8-fold at a time.
fn next_chunk(done: u64, seconds: f64) -> u64 {
    if done == 0 {
        return FIRST_CHUNK;
    }
    let per_step = seconds / done as f64;
    let ideal = if per_step > 0.0 {
        SIGNAL_CHECK_SECONDS / per_step
    } else {
        f64::INFINITY
    };
    (ideal.min(8.0 * done as f64).max(1.0)) as u64
}

/// The time series of the measured quantities (DESIGN.md §1.5), one entry
/// per sample; stresses dimensionless with `scale = 1 / (rho D^2 gdot^2)`.
/// The names are those of the `series` group of the HDF5 file.
pub struct Series {
    /// Names and values of the float series, in file order.
    pub float: Vec<(&'static str, Vec<f64>)>,
    /// Names and values of the integer series.
    pub int: Vec<(&'static str, Vec<i64>)>,
}

impl Series {
    /// The series of `samples` with stress scale `scale` (1/Pa).
    pub fn new(samples: &[Sample], scale: f64) -> Series {
        let columns = granflow_core::measure::SERIES_COLUMNS;
        Series {
            float: columns
                .iter()
                .map(|(name, f)| (*name, samples.iter().map(|s| f(s, scale)).collect()))
                .collect(),
            int: vec![("step", samples.iter().map(|s| s.step as i64).collect())],
        }
    }
}

/// A sheared-box DEM simulation (DESIGN.md §1.4), built from a case.
///
/// Build with `Simulation(source)` (a path, a TOML string or a dict),
/// `Simulation.from_file(path)`, `Simulation.from_toml(text)` or
/// `Simulation.from_dict(case)`, each with optional `set=` overrides.
/// `step(n)` and `run(strain)` release the GIL and stop cleanly on Ctrl-C
/// (KeyboardInterrupt at a step boundary). While one thread runs the
/// simulation, other threads touching the same object get a RuntimeError
/// ("Already borrowed"); use separate objects for parallel runs.
#[pyclass(module = "granflow", name = "Simulation")]
pub struct Simulation {
    inner: CoreSimulation,
    case: Case,
    /// The panic message once a panic has broken the simulation.
    broken: Option<String>,
}

impl Simulation {
    /// Build from a loaded case (the packing is generated with the GIL released).
    fn build(py: Python<'_>, case: Case) -> PyResult<Simulation> {
        Self::build_or_resume(py, case, None)
    }

    /// Build from a loaded case, or restore it from a checkpoint file's
    /// path and bytes.
    fn build_or_resume(
        py: Python<'_>,
        case: Case,
        checkpoint: Option<(&std::path::Path, &[u8])>,
    ) -> PyResult<Simulation> {
        let (spec, run) = case.to_spec().map_err(case_err)?;
        if run.n_particles > MAX_PARTICLES {
            let key = "box.size_in_diameters";
            return Err(case_err(CaseError {
                source: case.source.clone(),
                position: granflow_config::key_position(&case.text, key),
                key: Some(key.to_string()),
                message: format!(
                    "the box holds {} particles at this solid fraction; at most {MAX_PARTICLES} \
                     (about 1.1 kB each) can be simulated from Python",
                    run.n_particles
                ),
            }));
        }
        let make = || match checkpoint {
            None => CoreSimulation::new(spec),
            Some((_, bytes)) => CoreSimulation::resume(spec, bytes),
        };
        match py.detach(|| guarded(|| on_pool(make))) {
            Ok(inner) => Ok(Simulation {
                inner,
                case,
                broken: None,
            }),
            Err(Failure::Core(e)) => Err(match checkpoint {
                None => to_py_err(e),
                Some((path, _)) => checkpoint_error(path, e),
            }),
            Err(Failure::Panic(m)) => Err(internal_error(&m)),
        }
    }

    /// The case of a `Simulation(source, set=...)` call (see `new`).
    fn case_from(source: &Bound<'_, PyAny>, set: Option<&Bound<'_, PyAny>>) -> PyResult<Case> {
        let set = overrides(set).map_err(|e| case_error(&e))?;
        if source.is_instance_of::<PyDict>() {
            return case_of_dict(source, &set);
        }
        if let Ok(s) = source.cast::<PyString>() {
            let text = s.to_str()?;
            if text.contains('\n') {
                return load_case(text, STRING_SOURCE, &set).map_err(case_err);
            }
            return case_of_file(&PathBuf::from(text), &set);
        }
        if is_path_like(source) {
            return case_of_file(&source.extract::<PathBuf>()?, &set);
        }
        Err(case_error(&key_error(
            "Simulation",
            "",
            format!(
                "expected a path, a TOML string or a dict, not {}",
                type_name(source)
            ),
        )))
    }

    fn live(&self) -> PyResult<&CoreSimulation> {
        match &self.broken {
            None => Ok(&self.inner),
            Some(m) => Err(internal_error(&format!(
                "this simulation is unusable after an earlier panic: {m}"
            ))),
        }
    }

    /// Step to the absolute step `target`, in chunks of about
    /// [`SIGNAL_CHECK_SECONDS`] run detached, checking for signals in between.
    fn advance_to(&mut self, py: Python<'_>, target: u64) -> PyResult<()> {
        self.live()?;
        let mut chunk = FIRST_CHUNK;
        while self.inner.steps() < target {
            let n = chunk.min(target - self.inner.steps());
            let t0 = Instant::now();
            let inner = &mut self.inner;
            match py.detach(|| guarded(|| on_pool(|| inner.step(n)))) {
                Ok(()) => {}
                Err(Failure::Core(e)) => return Err(to_py_err(e)),
                Err(Failure::Panic(m)) => {
                    let err = internal_error(&m);
                    self.broken = Some(m);
                    return Err(err);
                }
            }
            chunk = next_chunk(n, t0.elapsed().as_secs_f64());
            py.check_signals()?;
        }
        Ok(())
    }
}

/// `json.loads(serde_json::to_string(value))`.
fn to_python<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| internal_error(&format!("cannot serialise to JSON: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

fn vectors<'py>(py: Python<'py>, v: &[[f64; 3]]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    Ok(flat.into_pyarray(py).reshape([v.len(), 3])?.into_any())
}

/// The case in the file at `path`, with `set` overrides.
fn case_of_file(path: &std::path::Path, set: &[String]) -> PyResult<Case> {
    let text = std::fs::read_to_string(path).map_err(|e| io_error(path, &e))?;
    load_case(&text, &path.display().to_string(), set).map_err(case_err)
}

/// The case of a dict with the tables of a case file, with `set` overrides.
fn case_of_dict(case: &Bound<'_, PyAny>, set: &[String]) -> PyResult<Case> {
    let text = dict_to_toml(case).map_err(|e| case_error(&e))?;
    load_case(&text, DICT_SOURCE, set).map_err(case_err)
}

fn is_path_like(obj: &Bound<'_, PyAny>) -> bool {
    obj.hasattr("__fspath__").unwrap_or(false)
}

#[pymethods]
impl Simulation {
    /// Build from `source`: a dict (the case's tables), an `os.PathLike` (a
    /// case file), or a str: TOML text when it contains a newline (every
    /// valid case does), else a path. `set` overrides values (see `from_file`).
    #[new]
    #[pyo3(signature = (source, *, set = None))]
    fn new(
        py: Python<'_>,
        source: &Bound<'_, PyAny>,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        Self::build(py, Self::case_from(source, set)?)
    }

    /// Continue the run saved in the checkpoint file `checkpoint` (written by
    /// `save_checkpoint` or by `granflow run`): `source` and `set` give its
    /// case as for `Simulation(source, set=...)`, which must be the case that
    /// wrote it. The resumed run continues to the bit as the uninterrupted
    /// one. A truncated, corrupted or foreign checkpoint raises ValueError
    /// (`ParameterError`) naming the file and the problem.
    #[staticmethod]
    #[pyo3(signature = (checkpoint, source, *, set = None))]
    fn resume(
        py: Python<'_>,
        checkpoint: PathBuf,
        source: &Bound<'_, PyAny>,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let case = Self::case_from(source, set)?;
        let bytes = std::fs::read(&checkpoint).map_err(|e| io_error(&checkpoint, &e))?;
        Self::build_or_resume(py, case, Some((&checkpoint, &bytes)))
    }

    /// Save the full state to the file `path` (through `path.partial` and a
    /// rename, so `path` always holds a whole checkpoint); `Simulation.resume`
    /// continues from it to the bit.
    fn save_checkpoint(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let sim = self.live()?;
        let bytes = py.detach(|| sim.checkpoint());
        let mut tmp = path.clone().into_os_string();
        tmp.push(".partial");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, &bytes).map_err(|e| io_error(&tmp, &e))?;
        std::fs::rename(&tmp, &path).map_err(|e| io_error(&path, &e))
    }

    /// Build from the case file at `path` (str or os.PathLike).
    ///
    /// `set` overrides values by dotted key, as the CLI's `--set`: a dict
    /// `{"flow.solid_fraction": 0.5}` (values are Python values) or a list of
    /// `"flow.solid_fraction=0.5"` strings (values in TOML syntax).
    #[staticmethod]
    #[pyo3(signature = (path, *, set = None))]
    fn from_file(py: Python<'_>, path: PathBuf, set: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let set = overrides(set).map_err(|e| case_error(&e))?;
        Self::build(py, case_of_file(&path, &set)?)
    }

    /// Build from the TOML text of a case (named `<string>` in messages).
    #[staticmethod]
    #[pyo3(signature = (text, *, set = None))]
    fn from_toml(py: Python<'_>, text: &str, set: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let set = overrides(set).map_err(|e| case_error(&e))?;
        Self::build(py, load_case(text, STRING_SOURCE, &set).map_err(case_err)?)
    }

    /// Build from a dict with the structure of the TOML file (named `<dict>`
    /// in messages): `{"name": ..., "particles": {...}, "contact": {...}, ...}`.
    #[staticmethod]
    #[pyo3(signature = (case, *, set = None))]
    fn from_dict(
        py: Python<'_>,
        case: &Bound<'_, PyAny>,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let set = overrides(set).map_err(|e| case_error(&e))?;
        Self::build(py, case_of_dict(case, &set)?)
    }

    /// Advance `n` steps (GIL released; Ctrl-C stops at a step boundary).
    fn step(&mut self, py: Python<'_>, n: i64) -> PyResult<()> {
        let start = self.live()?.steps();
        let n = u64::try_from(n)
            .map_err(|_| to_py_err(Error::invalid("n", n as f64, "a number of steps >= 0")))?;
        let target = start
            .checked_add(n)
            .ok_or_else(|| to_py_err(Error::invalid("n", n as f64, "fewer steps")))?;
        self.advance_to(py, target)
    }

    /// Run until the strain reaches `strain` (default: the case's
    /// `run.strain`); nothing happens when it is already reached. GIL
    /// released; Ctrl-C raises KeyboardInterrupt at a step boundary, leaving
    /// a consistent state that can be run further.
    #[pyo3(signature = (strain = None))]
    fn run(&mut self, py: Python<'_>, strain: Option<f64>) -> PyResult<()> {
        let sim = self.live()?;
        let strain = strain.unwrap_or(sim.spec().strain);
        let target = steps_to_strain(sim, strain).map_err(to_py_err)?;
        self.advance_to(py, target)
    }

    /// Positions (m), (N, 3) float64 array (a copy), inside the primary box.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, self.live()?.positions())
    }

    /// Velocities (m/s, laboratory frame), (N, 3) float64 array (a copy).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, self.live()?.velocities())
    }

    /// Radii (m), (N,) float64 array.
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(self.live()?.radii().to_vec().into_pyarray(py).into_any())
    }

    /// Masses (kg), (N,) float64 array.
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(self.live()?.masses().to_vec().into_pyarray(py).into_any())
    }

    /// The touching pairs: dict of numpy arrays `i`, `j` (int64, i < j),
    /// `overlap` (m, (M,)), `branch` (m, (M, 3), r_i - r_j' to the minimum
    /// image) and `force` (N, (M, 3), on i from j).
    #[getter]
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.live()?.contacts();
        let d = PyDict::new(py);
        let ints = |f: fn(&granflow_core::engine::Contact) -> usize| -> Vec<i64> {
            c.iter().map(|x| f(x) as i64).collect()
        };
        d.set_item("i", ints(|x| x.i).into_pyarray(py))?;
        d.set_item("j", ints(|x| x.j).into_pyarray(py))?;
        let overlap: Vec<f64> = c.iter().map(|x| x.overlap).collect();
        d.set_item("overlap", overlap.into_pyarray(py))?;
        let branch: Vec<[f64; 3]> = c.iter().map(|x| x.branch).collect();
        d.set_item("branch", vectors(py, &branch)?)?;
        let force: Vec<[f64; 3]> = c.iter().map(|x| x.force).collect();
        d.set_item("force", vectors(py, &force)?)?;
        Ok(d)
    }

    /// Time (s), `steps * dt`.
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.live()?.time())
    }

    /// Shear strain `gdot t`.
    #[getter]
    fn strain(&self) -> PyResult<f64> {
        Ok(self.live()?.strain())
    }

    /// Steps taken.
    #[getter]
    fn steps(&self) -> PyResult<u64> {
        Ok(self.live()?.steps())
    }

    /// Number of particles N.
    #[getter]
    fn n_particles(&self) -> PyResult<usize> {
        Ok(self.live()?.n_particles())
    }

    /// Time step (s).
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        Ok(self.live()?.parameters().dt)
    }

    /// Shear rate gdot (1/s).
    #[getter]
    fn shear_rate_per_s(&self) -> PyResult<f64> {
        Ok(self.live()?.parameters().shear_rate_per_s)
    }

    /// Lees–Edwards image offset (m) in [0, Lx) at the current time.
    #[getter]
    fn offset(&self) -> PyResult<f64> {
        Ok(self.live()?.domain().offset())
    }

    /// Derived run parameters: dict with mean_diameter, shear_rate_per_s,
    /// dt, dt_stability_limit, contact_time_linear, n_particles, box_length,
    /// volume, mean_pair_effective_mass.
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.live()?.parameters())
    }

    /// The case's `name`.
    #[getter]
    fn name(&self) -> &str {
        &self.case.file.name
    }

    /// Where the case came from: the path, `<string>` or `<dict>`.
    #[getter]
    fn source(&self) -> &str {
        &self.case.source
    }

    /// The effective TOML text of the case (with every override applied).
    #[getter]
    fn case_toml(&self) -> &str {
        &self.case.text
    }

    /// Total momentum (kg m/s) in the laboratory frame, a tuple of 3.
    fn momentum(&self) -> PyResult<(f64, f64, f64)> {
        let [x, y, z] = self.live()?.momentum();
        Ok((x, y, z))
    }

    /// Energies (J): dict with `kinetic` (laboratory frame) and `elastic`.
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.live()?.energy())
    }

    /// The steady-state summary so far: a dict with exactly the fields of
    /// `summary.json` (estimates as {"mean", "std_err"}; NaN becomes None).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.live()?.summary())
    }

    /// The measured time series: dict of numpy arrays, one entry per sample,
    /// with the names of the HDF5 file's `series` group (step: int64; the
    /// rest float64; stresses dimensionless, `tau* = tau / (rho D^2 gdot^2)`;
    /// the contact stress, contacts, coordination and overlaps are averages
    /// over the steps since the previous sample, as in the core's `Sample`).
    fn series<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = Series::new(self.live()?.samples(), self.inner.stress_scale());
        let d = PyDict::new(py);
        // `step` first, then the core's columns in their order.
        for (name, v) in s.int {
            d.set_item(name, v.into_pyarray(py))?;
        }
        for (name, v) in s.float {
            d.set_item(name, v.into_pyarray(py))?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        match self.live() {
            Ok(sim) => format!(
                "Simulation(name='{}', n_particles={}, steps={}, strain={}, dt={})",
                self.case.file.name,
                sim.n_particles(),
                sim.steps(),
                crate::options::short(sim.strain()),
                crate::options::short(sim.parameters().dt),
            ),
            Err(_) => format!("Simulation(name='{}', broken)", self.case.file.name),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ops::ControlFlow;

    const CASE: &str = r#"name = "tiny"
[particles]
diameter = { distribution = "uniform", min = 0.009, max = 0.011 }
density = 1000.0
[contact]
law = "linear"
k = 1.0e4
restitution = 0.6
[box]
size_in_diameters = [4, 4, 4]
[flow]
kind = "simple_shear"
solid_fraction = 0.5
shear_rate = 0.1
[run]
strain = 0.02
dt = { contact_time_fraction = 50 }
seed = 3
"#;

    fn tiny() -> CoreSimulation {
        let case = load_case(CASE, "t.toml", &[]).unwrap();
        CoreSimulation::new(case.to_spec().unwrap().0).unwrap()
    }

    #[test]
    fn steps_to_strain_agrees_with_the_core() {
        let mut a = tiny();
        let target = steps_to_strain(&a, 0.02).unwrap();
        a.run_to_strain(0.02, |_| ControlFlow::Continue(()))
            .unwrap();
        assert_eq!(a.steps(), target);
        let e = steps_to_strain(&a, -1.0).unwrap_err().to_string();
        assert!(e.contains("`strain`"), "{e}");
    }

    #[test]
    fn chunks_follow_the_wall_time() {
        assert_eq!(next_chunk(0, 0.0), FIRST_CHUNK);
        assert_eq!(next_chunk(10, 0.0), 80);
        assert_eq!(next_chunk(100, 0.1), 50);
        assert_eq!(next_chunk(1, 10.0), 1);
    }

    #[test]
    fn a_panic_becomes_a_failure() {
        let r: Result<(), Failure> = guarded(|| panic!("boom"));
        assert!(matches!(r, Err(Failure::Panic(m)) if m == "boom"));
        let r = guarded(|| Err::<(), _>(Error::NoConvergence("x".into())));
        assert!(matches!(r, Err(Failure::Core(_))));
    }

    #[test]
    fn series_scale_the_stresses() {
        let mut sim = tiny();
        sim.step(20).unwrap();
        let s = Series::new(sim.samples(), 2.0);
        assert_eq!(
            s.float.len() + s.int.len(),
            1 + granflow_core::measure::SERIES_COLUMNS.len()
        );
        let get = |k: &str| &s.float.iter().find(|(n, _)| *n == k).unwrap().1;
        let n = sim.samples().len();
        assert!(n > 0);
        let last = sim.samples()[n - 1];
        assert_eq!(
            get("tau_xy")[n - 1],
            (last.kinetic.xy + last.contact.xy) * 2.0
        );
        assert_eq!(get("tau_yy_contact")[n - 1], last.contact.yy * 2.0);
    }

    #[test]
    fn dicts_become_the_same_case() {
        Python::initialize();
        Python::attach(|py| {
            let tomllib = py.import("tomllib");
            let Ok(tomllib) = tomllib else {
                return; // Python < 3.11: covered by the pytest suite.
            };
            let dict = tomllib.call_method1("loads", (CASE,)).unwrap();
            let text = dict_to_toml(&dict).unwrap();
            let a = load_case(&text, DICT_SOURCE, &[]).unwrap();
            let b = load_case(CASE, STRING_SOURCE, &[]).unwrap();
            assert_eq!(a.file, b.file);
            let bad = PyDict::new(py);
            bad.set_item("name", py.None()).unwrap();
            let e = dict_to_toml(&bad).unwrap_err().to_string();
            assert!(
                e.starts_with("<dict>: `name`: None has no TOML form"),
                "{e}"
            );
        });
    }

    #[test]
    fn overrides_are_key_value_strings() {
        Python::initialize();
        Python::attach(|py| {
            let d = PyDict::new(py);
            d.set_item("flow.solid_fraction", 0.5).unwrap();
            d.set_item("contact.law", "hertz").unwrap();
            d.set_item("box.size_in_diameters", (4, 4, 5)).unwrap();
            let o = overrides(Some(d.as_any())).unwrap();
            assert_eq!(
                o,
                [
                    "flow.solid_fraction=0.5",
                    "contact.law=\"hertz\"",
                    "box.size_in_diameters=[4, 4, 5]"
                ]
            );
            let l = PyList::new(py, ["run.seed=4"]).unwrap();
            assert_eq!(overrides(Some(l.as_any())).unwrap(), ["run.seed=4"]);
            assert!(overrides(None).unwrap().is_empty());
            let bad = 3i64.into_pyobject(py).unwrap();
            assert!(overrides(Some(bad.as_any())).is_err());
        });
    }
}
