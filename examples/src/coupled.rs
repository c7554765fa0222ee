//! Coupled uncertainties (issue 16 item 2): the contour task with its two
//! uncertainties estimated jointly from the force vector
//! (`tasks/contour_coupled.tfa`, a non-diagonal `J_z,xu`), and with the
//! normal as a unit vector of two uncertainties under a hard constraint
//! between them (`tasks/contour_unit_normal.tfa`), compared with the
//! decoupled rows of the paper (`tasks/contour_scenario2.tfa`) on the
//! complex contour.

use crate::control::{ControlError, InterpretedContour};
use crate::paper_experiments::{Windowed, exp3_config};
use crate::sequence::Rejection;
use crate::simulated_run::{RunConfig, RunError, RunResult, run};

/// The coupled task's file name in the bundled tasks.
pub const COUPLED_TASK: &str = "contour_coupled.tfa";

/// The unit-normal task's file name in the bundled tasks.
pub const UNIT_NORMAL_TASK: &str = "contour_unit_normal.tfa";

/// The coupled task, interpreted.
///
/// # Errors
/// The task file's diagnostics.
pub fn coupled() -> Result<InterpretedContour, ControlError> {
    bundled(COUPLED_TASK)
}

/// The bundled task file `name`, interpreted.
///
/// # Errors
/// The task file's diagnostics.
pub fn bundled(name: &str) -> Result<InterpretedContour, ControlError> {
    let dir = crate::bundled::tasks_dir().map_err(|e| ControlError::Setup(e.to_string()))?;
    InterpretedContour::load(&dir.join(name))
}

/// Experiment 3's run (complex contour, 2 cm/s, d1+d2 from the start,
/// one revolution) at `seed` with `controller`; the force error over the
/// following phase.
///
/// # Errors
/// The run's set-up.
pub fn exp3_run(
    controller: &mut InterpretedContour,
    seed: u64,
) -> Result<(RunResult, Windowed), RunError> {
    let c = exp3_config(Rejection::D1D2, 0.02, &|c: &mut RunConfig| {
        c.cell.seed = seed
    });
    let r = run(&c, controller)?;
    let w = Windowed::of(&r, r.follow_time.unwrap_or(0.0), f64::INFINITY, |x| {
        x.force_error
    });
    Ok((r, w))
}
