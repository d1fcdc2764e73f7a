//! How Rust errors reach Python: bad arguments are `ValueError` or `TypeError` with the
//! argument's or key's name; what goes wrong with an env's state (closed, in use by another
//! thread, a world that fails) is `SwarmBenchError`. A panic is caught at the boundary and
//! raised as `SwarmBenchError` too, so none crosses into the interpreter as `PanicException`.

use pyo3::exceptions::{PyException, PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};

pyo3::create_exception!(
    _native,
    SwarmBenchError,
    PyException,
    concat!(
        "An env or policy that cannot do what was asked: closed, in use by another thread, ",
        "or failing inside the Rust world."
    )
);

/// A `ValueError` naming the argument.
pub fn value_error(arg: &str, message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{arg}: {message}"))
}

/// A `TypeError` naming the argument.
pub fn type_error(arg: &str, message: impl std::fmt::Display) -> PyErr {
    PyTypeError::new_err(format!("{arg}: {message}"))
}

/// A [`SwarmBenchError`].
pub fn state_error(message: impl std::fmt::Display) -> PyErr {
    SwarmBenchError::new_err(message.to_string())
}

/// Runs `f`, turning a panic into a [`SwarmBenchError`] (the env is then closed by the caller,
/// since a world that panicked mid-step is in no known state).
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            Err(state_error(format!(
                "internal error in the Rust core (a bug; please report it): {what}"
            )))
        }
    }
}
