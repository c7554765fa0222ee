//! Python bindings of tfa (the extension module `tfa._tfa`, re-exported by
//! the `tfa` package): load and inspect a task file ([`task`]), step its
//! interpreted controller with numpy arrays ([`controller`]), generate its
//! Rust module, and run the simulator's paper experiments with their logs
//! as numpy arrays ([`experiments`]). Errors are Python exceptions
//! ([`errors`]): a task file's carry its file, line and column.

pub mod controller;
pub mod errors;
pub mod experiments;
pub mod task;

use pyo3::prelude::*;

/// tfa's Rust core: task files, the interpreted controller, code
/// generation and the simulated paper experiments.
#[pymodule]
mod _tfa {
    #[pymodule_export]
    use crate::errors::{ControllerError, TaskError};

    #[pymodule_export]
    use crate::task::{PyTask, load_task, parse_task};

    #[pymodule_export]
    use crate::controller::PyController;

    #[pymodule_export]
    use crate::experiments::{exp1, exp2, exp3, run, steady_sweep};
}
