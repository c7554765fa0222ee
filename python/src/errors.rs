//! The exceptions: [`TaskError`] (a task file's errors, with file, line
//! and column) and [`ControllerError`] (a tick or a setting the controller
//! refused).

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use tfa_codegen::lang::Diagnostics;

pyo3::create_exception!(
    tfa,
    TaskError,
    PyValueError,
    "A task file (or a file it includes, or its URDF) has errors.\n\n\
     `str(e)` is the formatted diagnostic (`file:line:col: error: ...` with \
     the source line and a caret), every error of the file. The first error \
     is also in the attributes `path`, `line`, `column` (1-based; both 0 \
     when the error concerns the whole file, e.g. it cannot be read) and \
     `message`; `diagnostics` lists all of them as `(path, line, column, \
     message)` tuples, in source order."
);

pyo3::create_exception!(
    tfa,
    ControllerError,
    PyRuntimeError,
    "The controller refused a tick or a setting: a non-finite input or \
     parameter, a non-positive time step, an infeasible solve, an unknown \
     name. `str(e)` is the interpreter's account (it names the row, input \
     or parameter); `kind` is the runtime's error code, e.g. \
     `NonFiniteInput { index: 9 }`."
);

/// The [`TaskError`] of `diags`, its attributes set from them.
pub fn task_error(py: Python<'_>, diags: &Diagnostics) -> PyErr {
    let err = TaskError::new_err(diags.to_string());
    if let Err(e) = set_task_attrs(py, &err, diags) {
        return e;
    }
    err
}

fn set_task_attrs(py: Python<'_>, err: &PyErr, diags: &Diagnostics) -> PyResult<()> {
    let value = err.value(py);
    let first = diags.iter().next();
    value.setattr("path", first.map(|d| d.file.clone()))?;
    value.setattr("line", first.map_or(0, |d| d.line))?;
    value.setattr("column", first.map_or(0, |d| d.column))?;
    value.setattr("message", first.map(|d| d.message.clone()))?;
    let all = diags
        .iter()
        .map(|d| {
            PyTuple::new(
                py,
                [
                    d.file.clone().into_pyobject(py)?.into_any(),
                    d.line.into_pyobject(py)?.into_any(),
                    d.column.into_pyobject(py)?.into_any(),
                    d.message.clone().into_pyobject(py)?.into_any(),
                ],
            )
        })
        .collect::<PyResult<Vec<_>>>()?;
    value.setattr("diagnostics", all)?;
    Ok(())
}

/// A [`ControllerError`] with message `text` and code `kind`.
pub fn controller_error(py: Python<'_>, text: String, kind: String) -> PyErr {
    let err = ControllerError::new_err(text);
    if let Err(e) = err.value(py).setattr("kind", kind) {
        return e;
    }
    err
}
