//! The Python exception hierarchy of granflow and the mapping of core errors
//! onto it.
//!
//! | core error | Python exception | also a |
//! |---|---|---|
//! | invalid, missing or conflicting parameter | `granflow.ParameterError` | `ValueError` |
//! | `Unreachable` (no damping reaches the target, no contact time) | `granflow.UnreachableError` | `ValueError` |
//! | `NoConvergence` | `granflow.NoConvergenceError` | `RuntimeError` |
//! | `NotSupported` | `granflow.NotSupportedError` | `NotImplementedError` |
//! | `BadCheckpoint` (truncated, corrupted, other version or case) | `granflow.ParameterError` | `ValueError` |
//! | case-file [`CaseError`] (syntax, unknown key, bad value) | `granflow.ParameterError` | `ValueError` |
//! | a case file that cannot be read | `FileNotFoundError`, `PermissionError`, ... (by errno) | `OSError` |
//! | a Rust panic (a bug) | `granflow.GranflowError` | |
//!
//! All four derive from `granflow.GranflowError`. An unreachable target is a
//! `ValueError` because it is the parameters that ask for the impossible (an
//! overdamped law has no contact time); a solver that fails to converge on
//! valid input is a `RuntimeError`. The message is always the core error's
//! (or the config crate's) `Display` text, which names the parameter or key:
//! ``demo.toml:14:18: `flow.solid_fraction`: invalid value 0.8: expected a
//! solid fraction in (0, 0.74)``.

use granflow_config::CaseError;
use granflow_core::Error;
use pyo3::exceptions::{
    PyException, PyFileNotFoundError, PyNotImplementedError, PyOSError, PyRuntimeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created once per interpreter.
pub struct Exceptions {
    /// `granflow.GranflowError(Exception)`.
    pub base: Py<PyType>,
    /// `granflow.ParameterError(GranflowError, ValueError)`.
    pub parameter: Py<PyType>,
    /// `granflow.UnreachableError(GranflowError, ValueError)`.
    pub unreachable: Py<PyType>,
    /// `granflow.NoConvergenceError(GranflowError, RuntimeError)`.
    pub no_convergence: Py<PyType>,
    /// `granflow.NotSupportedError(GranflowError, NotImplementedError)`.
    pub not_supported: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

fn new_class<'py>(
    py: Python<'py>,
    name: &str,
    bases: Bound<'py, PyTuple>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "granflow")?;
    ns.set_item("__doc__", doc)?;
    let class = py.get_type::<PyType>().call1((name, bases, ns))?;
    Ok(class.cast_into::<PyType>()?.unbind())
}

fn create(py: Python<'_>) -> PyResult<Exceptions> {
    let base = new_class(
        py,
        "GranflowError",
        PyTuple::new(py, [py.get_type::<PyException>()])?,
        "Base class of every error raised by granflow.",
    )?;
    let with = |name: &str, other: Bound<'_, PyType>, doc: &str| {
        new_class(
            py,
            name,
            PyTuple::new(py, [base.bind(py).clone(), other])?,
            doc,
        )
    };
    Ok(Exceptions {
        parameter: with(
            "ParameterError",
            py.get_type::<PyValueError>(),
            "A parameter is invalid, missing or conflicts with another; the message names it.",
        )?,
        unreachable: with(
            "UnreachableError",
            py.get_type::<PyValueError>(),
            "The parameters ask for something no solution has (e.g. a restitution no damping gives).",
        )?,
        no_convergence: with(
            "NoConvergenceError",
            py.get_type::<PyRuntimeError>(),
            "A numerical procedure did not converge on valid input.",
        )?,
        not_supported: with(
            "NotSupportedError",
            py.get_type::<PyNotImplementedError>(),
            "A feature of the interface that is not implemented yet.",
        )?,
        base,
    })
}

/// The exception classes (created on first use).
pub fn exceptions(py: Python<'_>) -> PyResult<&Exceptions> {
    EXCEPTIONS.get_or_try_init(py, || create(py))
}

/// Convert a core error into the matching Python exception.
pub fn to_py_err(e: Error) -> PyErr {
    Python::attach(|py| {
        let classes = match exceptions(py) {
            Ok(c) => c,
            Err(err) => return err,
        };
        let class = match e {
            Error::Unreachable(_) => &classes.unreachable,
            Error::NoConvergence(_) => &classes.no_convergence,
            Error::NotSupported(_) => &classes.not_supported,
            // Invalid, missing and conflicting parameters.
            _ => &classes.parameter,
        };
        PyErr::from_type(class.bind(py).clone(), e.to_string())
    })
}

/// An error of the given class with `message` (the classes are created on
/// first use; failing that, the creation error is returned).
fn raise(pick: fn(&Exceptions) -> &Py<PyType>, message: String) -> PyErr {
    Python::attach(|py| match exceptions(py) {
        Ok(classes) => PyErr::from_type(pick(classes).bind(py).clone(), message),
        Err(err) => err,
    })
}

/// A checkpoint that cannot be resumed (`Error::BadCheckpoint`, or any core
/// error met while restoring it) as the class of `e`, with the file named:
/// `cannot resume from PATH: bad checkpoint: truncated: ...`.
pub fn checkpoint_error(path: &std::path::Path, e: Error) -> PyErr {
    let message = format!("cannot resume from {}: {e}", path.display());
    match e {
        Error::NoConvergence(_) => raise(|c| &c.no_convergence, message),
        Error::NotSupported(_) => raise(|c| &c.not_supported, message),
        Error::Unreachable(_) => raise(|c| &c.unreachable, message),
        _ => raise(|c| &c.parameter, message),
    }
}

/// A case-file error (TOML syntax, unknown key, wrong type, bad value) as a
/// `granflow.ParameterError` (a `ValueError`) with the config crate's message,
/// `file:line:col: `key`: message`.
pub fn case_error(e: &CaseError) -> PyErr {
    raise(|c| &c.parameter, e.to_string())
}

/// An I/O error while reading the case file `path`, as the `OSError`
/// subclass Python itself would raise (`FileNotFoundError` for a missing
/// file, `PermissionError`, `IsADirectoryError`, ...), with `errno`,
/// `strerror` and `filename` set. An error without an OS error number (e.g.
/// a file that is not UTF-8) is a bad case file: `ParameterError`, with the
/// message of `granflow_config::load_case_file`.
pub fn io_error(path: &std::path::Path, e: &std::io::Error) -> PyErr {
    let filename = path.display().to_string();
    let strerror = {
        let text = e.to_string();
        // std appends " (os error N)"; Python's strerror has no such suffix.
        match text.rfind(" (os error ") {
            Some(at) => text[..at].to_string(),
            None => text,
        }
    };
    match (e.raw_os_error(), e.kind()) {
        (Some(errno), std::io::ErrorKind::NotFound) => {
            PyFileNotFoundError::new_err((errno, strerror, filename))
        }
        (None, std::io::ErrorKind::NotFound) => {
            PyFileNotFoundError::new_err((2, strerror, filename))
        }
        // OSError(errno, strerror, filename) picks the subclass from errno.
        (Some(errno), _) => PyOSError::new_err((errno, strerror, filename)),
        (None, _) => case_error(&CaseError {
            source: filename,
            position: None,
            key: None,
            message: format!("cannot read the case file: {e}"),
        }),
    }
}

/// A Rust panic caught at the binding's edge (a bug in granflow, never
/// expected on any input) as a `granflow.GranflowError`.
pub fn internal_error(what: &str) -> PyErr {
    raise(
        |c| &c.base,
        format!("internal error in granflow (please report it): {what}"),
    )
}

/// Extension to turn a core `Result` into a `PyResult`.
pub trait IntoPyResult<T> {
    /// Map the error with [`to_py_err`].
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for granflow_core::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py_err)
    }
}

/// Register the exception classes in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let c = exceptions(py)?;
    m.add("GranflowError", c.base.bind(py))?;
    m.add("ParameterError", c.parameter.bind(py))?;
    m.add("UnreachableError", c.unreachable.bind(py))?;
    m.add("NoConvergenceError", c.no_convergence.bind(py))?;
    m.add("NotSupportedError", c.not_supported.bind(py))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn core_errors_become_value_and_runtime_errors() {
        Python::initialize();
        Python::attach(|py| {
            let e = to_py_err(Error::invalid("k", -1.0, "a finite number > 0"));
            assert!(e.is_instance_of::<PyValueError>(py));
            assert_eq!(
                e.value(py).to_string(),
                "invalid value -1 for `k`: expected a finite number > 0"
            );
            let base = exceptions(py).unwrap().base.bind(py).clone();
            assert!(e.value(py).is_instance(&base).unwrap());
            let e = to_py_err(Error::Unreachable("no C".into()));
            assert!(e.is_instance_of::<PyValueError>(py));
            let e = to_py_err(Error::NoConvergence("stuck".into()));
            assert!(e.is_instance_of::<PyRuntimeError>(py));
            assert!(!e.is_instance_of::<PyValueError>(py));
            assert_eq!(e.value(py).to_string(), "no convergence: stuck");
        });
    }

    #[test]
    fn case_and_file_errors() {
        Python::initialize();
        Python::attach(|py| {
            let e = case_error(&CaseError {
                source: "c.toml".into(),
                position: Some((14, 18)),
                key: Some("flow.solid_fraction".into()),
                message: "invalid value 0.8: expected a solid fraction in (0, 0.74)".into(),
            });
            assert!(e.is_instance_of::<PyValueError>(py));
            assert_eq!(
                e.value(py).to_string(),
                "c.toml:14:18: `flow.solid_fraction`: invalid value 0.8: \
                 expected a solid fraction in (0, 0.74)"
            );
            let path = std::path::Path::new("/nonexistent/granflow/case.toml");
            let io = std::fs::read_to_string(path).unwrap_err();
            let e = io_error(path, &io);
            assert!(e.is_instance_of::<PyFileNotFoundError>(py));
            let filename = e.value(py).getattr("filename").unwrap().to_string();
            assert_eq!(filename, "/nonexistent/granflow/case.toml");
            let dir = std::env::temp_dir();
            let io = std::fs::read_to_string(&dir).unwrap_err();
            let e = io_error(&dir, &io);
            assert!(e.is_instance_of::<PyOSError>(py), "{e}");
            let bad = std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8");
            let e = io_error(path, &bad);
            assert!(e.is_instance_of::<PyValueError>(py));
            assert!(e
                .value(py)
                .to_string()
                .contains("cannot read the case file"));
            let e = internal_error("boom");
            let base = exceptions(py).unwrap().base.bind(py).clone();
            assert!(e.value(py).is_instance(&base).unwrap());
            assert!(!e.is_instance_of::<PyValueError>(py));
        });
    }
}
