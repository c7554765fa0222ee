//! The interpreter behind the [`tfa_runtime::Controller`] trait, for the
//! shape of one generated module: [`InterpretedAs<C>`] takes and returns
//! `C::Inputs`, `C::Outputs` and `C::Params`, so that code written once
//! against the trait runs a generated controller and the reference
//! interpreter alike (e.g. to hold one against the other).
//!
//! The task's names and sizes must be those `C` was generated with:
//! [`InterpretedAs::new`] checks every name list and size and names the
//! first mismatch. Values move through the trait's flat slots
//! ([`Controller::inputs_to_slots`], [`Controller::outputs_from_slots`]);
//! the evaluation is the interpreter's own ([`Evaluation`]), because a
//! generated `Evaluation` holds fixed-size solver problems the trait cannot
//! build. The interpreter is an [`InterpretedTask`] (the object-safe
//! controller a deploy loop runs a task file with), so the two agree by
//! construction.

use std::marker::PhantomData;

use tfa_runtime::controller::{DynController, NameList};
use tfa_runtime::{Controller, Error};

use crate::interpreted::{Evaluation, Interpreted, Options, StepError};
use crate::interpreted_task::{InterpretedTask, TaskError};
use crate::task::Task;
use crate::task::deploy::ResolveError;

/// A task's names or sizes differ from those of the controller type, or
/// the interpreter refused the task.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ShapeError {
    /// The first name list or size that differs.
    #[error(
        "the task does not have the shape of the controller: {what}: task {task}, controller {controller}"
    )]
    Mismatch {
        /// Which list or size (`JOINT_NAMES`, `N_Q`, `JOINT_NAMES[2]`, ...).
        what: String,
        /// The task's (names debug-formatted).
        task: String,
        /// The controller type's.
        controller: String,
    },
    /// [`Interpreted::new`] refused the task.
    #[error(transparent)]
    Interpreter(#[from] StepError),
    /// The task's deployment does not resolve.
    #[error(transparent)]
    Deployment(#[from] ResolveError),
}

impl From<TaskError> for ShapeError {
    fn from(e: TaskError) -> Self {
        match e {
            TaskError::Interpreter(e) => ShapeError::Interpreter(e),
            TaskError::Deployment(e) => ShapeError::Deployment(e),
        }
    }
}

/// The interpreted controller and estimator of a task, seen as a
/// controller of type `C` (a generated module's `Controller`): the same
/// consts, `Inputs`, `Outputs` and `Params`, driven by [`Interpreted`]
/// through an [`InterpretedTask`].
///
/// `Outputs::status` holds `controller.bounds_active` only (set when a
/// velocity bound is active): the interpreter solves with clarabel, whose
/// account of iterations and active rows is not the dense solver's.
///
/// ```no_run
/// # fn demo<C: tfa_runtime::Controller<Real = f64> + Default>(task: &tfa_codegen::task::Task, inputs: &C::Inputs)
/// # -> Result<(), Box<dyn std::error::Error>> {
/// use tfa_codegen::interpreted_as::InterpretedAs;
/// use tfa_runtime::Controller;
/// let mut reference = InterpretedAs::<C>::new(task)?;
/// let _out: C::Outputs = reference.step(inputs)?;
/// # Ok(()) }
/// ```
pub struct InterpretedAs<C: Controller<Real = f64>> {
    task: InterpretedTask,
    /// The trait's flat slots of the last inputs (`INPUT_VALUE_NAMES`,
    /// `SWITCH_NAMES`).
    values: Vec<f64>,
    switches: Vec<bool>,
    /// A `C` that only holds the parameters (for
    /// [`params`](Controller::params), which returns `C::Params`).
    shadow: C,
    _shape: PhantomData<fn() -> C>,
}

fn check_names(what: &str, task: &[String], controller: &[&str]) -> Result<(), ShapeError> {
    if task.len() != controller.len() {
        return Err(ShapeError::Mismatch {
            what: format!("{what} (length)"),
            task: format!("{task:?}"),
            controller: format!("{controller:?}"),
        });
    }
    for (k, (t, c)) in task.iter().zip(controller).enumerate() {
        if t != c {
            return Err(ShapeError::Mismatch {
                what: format!("{what}[{k}]"),
                task: format!("{t:?}"),
                controller: format!("{c:?}"),
            });
        }
    }
    Ok(())
}

fn check_size(what: &str, task: usize, controller: usize) -> Result<(), ShapeError> {
    if task == controller {
        Ok(())
    } else {
        Err(ShapeError::Mismatch {
            what: what.to_owned(),
            task: task.to_string(),
            controller: controller.to_string(),
        })
    }
}

fn check_values(what: &str, task: &[f64], controller: &[f64]) -> Result<(), ShapeError> {
    if task.len() == controller.len()
        && task
            .iter()
            .zip(controller)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    {
        Ok(())
    } else {
        Err(ShapeError::Mismatch {
            what: what.to_owned(),
            task: format!("{task:?}"),
            controller: format!("{controller:?}"),
        })
    }
}

/// Checks every name list, size and constant of `C` against those of the
/// task's interpreter `t`.
fn check_shape<C: Controller<Real = f64>>(
    task: &Task,
    t: &InterpretedTask,
) -> Result<(), ShapeError> {
    let list = |l: NameList| -> Vec<String> {
        (0..t.count(l))
            .map(|k| t.name(l, k).unwrap_or_default().to_owned())
            .collect()
    };
    let lists = [
        ("JOINT_NAMES", NameList::Joints, C::JOINT_NAMES),
        (
            "HELD_JOINT_NAMES",
            NameList::HeldJoints,
            C::HELD_JOINT_NAMES,
        ),
        ("VIRTUAL_NAMES", NameList::Virtuals, C::VIRTUAL_NAMES),
        (
            "UNCERTAINTY_NAMES",
            NameList::Uncertainties,
            C::UNCERTAINTY_NAMES,
        ),
        ("TASK_ROW_NAMES", NameList::TaskRows, C::TASK_ROW_NAMES),
        (
            "MEASUREMENT_ROW_NAMES",
            NameList::MeasurementRows,
            C::MEASUREMENT_ROW_NAMES,
        ),
        ("MONITOR_NAMES", NameList::Monitors, C::MONITOR_NAMES),
    ];
    for (what, l, names) in lists {
        check_names(what, &list(l), names)?;
    }
    check_names("INPUT_NAMES", t.input_names(), C::INPUT_NAMES)?;
    let more = [
        (
            "INPUT_VALUE_NAMES",
            NameList::InputValues,
            C::INPUT_VALUE_NAMES,
        ),
        ("SWITCH_NAMES", NameList::Switches, C::SWITCH_NAMES),
        ("PARAM_NAMES", NameList::Params, C::PARAM_NAMES),
    ];
    for (what, l, names) in more {
        check_names(what, &list(l), names)?;
    }
    check_names(
        "PARAM_CHECK_NAMES",
        t.param_check_names(),
        C::PARAM_CHECK_NAMES,
    )?;
    let n = |l: NameList| t.count(l);
    let sizes = [
        ("N_Q", n(NameList::Joints), C::N_Q),
        ("N_V", n(NameList::Virtuals), C::N_V),
        ("N_C", n(NameList::Joints) + n(NameList::Virtuals), C::N_C),
        ("N_U", n(NameList::Uncertainties), C::N_U),
        ("N_HELD", n(NameList::HeldJoints), C::N_HELD),
        ("M_C", n(NameList::TaskRows), C::M_C),
        ("M_E", n(NameList::MeasurementRows), C::M_E),
        ("N_MONITORS", n(NameList::Monitors), C::N_MONITORS),
        ("N_CHECKED", t.input_names().len(), C::N_CHECKED),
        (
            "N_INPUT_VALUES",
            n(NameList::InputValues),
            C::N_INPUT_VALUES,
        ),
        ("N_SWITCHES", n(NameList::Switches), C::N_SWITCHES),
        ("N_PARAMS", n(NameList::Params), C::N_PARAMS),
        (
            "N_PARAM_CHECKS",
            t.param_check_names().len(),
            C::N_PARAM_CHECKS,
        ),
    ];
    for (what, t, c) in sizes {
        check_size(what, t, c)?;
    }
    let defaults: Vec<f64> = task.params.iter().map(|p| p.default).collect();
    check_values("PARAM_DEFAULTS", &defaults, C::PARAM_DEFAULTS)?;
    check_values("VELOCITY_LIMIT", t.velocity_limit(), C::VELOCITY_LIMIT)?;
    Ok(())
}

impl<C: Controller<Real = f64> + Default> InterpretedAs<C> {
    /// The interpreter of `task` as a `C`, with `C`'s regularization,
    /// states at their initial values and default parameters.
    ///
    /// # Errors
    /// [`ShapeError::Mismatch`] naming the first name list, size or
    /// constant (`PARAM_DEFAULTS`, `VELOCITY_LIMIT`) of `C` that differs
    /// from the task's; [`ShapeError::Interpreter`] if the interpreter
    /// refuses the task, [`ShapeError::Deployment`] if its deployment does
    /// not resolve.
    pub fn new(task: &Task) -> Result<Self, ShapeError> {
        let mut opts = Options::default();
        opts.qp.regularization = C::REGULARIZATION;
        let t = InterpretedTask::with_options(task, opts)?;
        check_shape::<C>(task, &t)?;
        Ok(InterpretedAs {
            values: vec![0.0; t.count(NameList::InputValues)],
            switches: vec![false; t.count(NameList::Switches)],
            task: t,
            shadow: C::default(),
            _shape: PhantomData,
        })
    }
}

impl<C: Controller<Real = f64>> InterpretedAs<C> {
    /// The interpreter.
    pub fn interpreted(&self) -> &Interpreted {
        self.task.interpreted()
    }

    /// The interpreter's own account of the last error returned (with row
    /// and parameter names, and the QP solver's message; the trait's
    /// [`Error`] has indices only), `None` after a successful call.
    pub fn last_error(&self) -> Option<&StepError> {
        self.task.last_error()
    }
}

impl<C: Controller<Real = f64>> Controller for InterpretedAs<C> {
    type Real = f64;
    const N_Q: usize = C::N_Q;
    const N_V: usize = C::N_V;
    const N_C: usize = C::N_C;
    const N_U: usize = C::N_U;
    const N_HELD: usize = C::N_HELD;
    const M_C: usize = C::M_C;
    const M_E: usize = C::M_E;
    const N_MONITORS: usize = C::N_MONITORS;
    const N_CHECKED: usize = C::N_CHECKED;
    const N_INPUT_VALUES: usize = C::N_INPUT_VALUES;
    const N_SWITCHES: usize = C::N_SWITCHES;
    const N_PARAMS: usize = C::N_PARAMS;
    const N_PARAM_CHECKS: usize = C::N_PARAM_CHECKS;
    const REGULARIZATION: f64 = C::REGULARIZATION;
    const MAX_ITER: u32 = C::MAX_ITER;
    const JOINT_NAMES: &'static [&'static str] = C::JOINT_NAMES;
    const HELD_JOINT_NAMES: &'static [&'static str] = C::HELD_JOINT_NAMES;
    const VIRTUAL_NAMES: &'static [&'static str] = C::VIRTUAL_NAMES;
    const UNCERTAINTY_NAMES: &'static [&'static str] = C::UNCERTAINTY_NAMES;
    const TASK_ROW_NAMES: &'static [&'static str] = C::TASK_ROW_NAMES;
    const MEASUREMENT_ROW_NAMES: &'static [&'static str] = C::MEASUREMENT_ROW_NAMES;
    const MONITOR_NAMES: &'static [&'static str] = C::MONITOR_NAMES;
    const INPUT_NAMES: &'static [&'static str] = C::INPUT_NAMES;
    const INPUT_VALUE_NAMES: &'static [&'static str] = C::INPUT_VALUE_NAMES;
    const SWITCH_NAMES: &'static [&'static str] = C::SWITCH_NAMES;
    const PARAM_NAMES: &'static [&'static str] = C::PARAM_NAMES;
    const PARAM_DEFAULTS: &'static [f64] = C::PARAM_DEFAULTS;
    const PARAM_CHECK_NAMES: &'static [&'static str] = C::PARAM_CHECK_NAMES;
    const VELOCITY_LIMIT: &'static [f64] = C::VELOCITY_LIMIT;
    type Inputs = C::Inputs;
    type Outputs = C::Outputs;
    type Params = C::Params;
    /// The interpreter's evaluation (vectors), not `C::Evaluation`.
    type Evaluation = Evaluation;

    fn step(&mut self, inputs: &C::Inputs) -> Result<C::Outputs, Error> {
        C::inputs_to_slots(inputs, &mut self.values, &mut self.switches);
        self.task.step_slots(&self.values, &self.switches)?;
        // A successful step leaves outputs.
        let o = self.task.outputs().ok_or(Error::UnknownParam)?;
        Ok(C::outputs_from_slots(&o))
    }

    fn evaluate(&self, inputs: &C::Inputs) -> Result<Evaluation, Error> {
        let mut values = self.values.clone();
        let mut switches = self.switches.clone();
        C::inputs_to_slots(inputs, &mut values, &mut switches);
        self.task.evaluate_slots(&values, &switches)
    }

    fn reset(&mut self) {
        self.task.reset();
    }

    fn params(&self) -> &C::Params {
        self.shadow.params()
    }

    fn param(&self, index: usize) -> Option<f64> {
        self.task.param(index)
    }

    fn set_param(&mut self, index: usize, value: f64) -> Result<(), Error> {
        let before = self.task.param(index);
        self.task.set_param(index, value)?;
        // Both or neither: `C`'s own check refusing what the interpreter
        // took leaves the interpreter at its previous value.
        let shadow = self.shadow.set_param(index, value);
        if shadow.is_err()
            && let Some(before) = before
        {
            let _ = self.task.set_param(index, before);
        }
        shadow
    }

    fn inputs_to_slots(inputs: &C::Inputs, values: &mut [f64], switches: &mut [bool]) {
        C::inputs_to_slots(inputs, values, switches);
    }

    fn inputs_from_slots(values: &[f64], switches: &[bool]) -> C::Inputs {
        C::inputs_from_slots(values, switches)
    }

    fn output_slots(outputs: &C::Outputs) -> tfa_runtime::controller::OutputSlots<'_> {
        C::output_slots(outputs)
    }

    fn outputs_from_slots(slots: &tfa_runtime::controller::OutputSlots<'_>) -> C::Outputs {
        C::outputs_from_slots(slots)
    }

    fn set_state(&mut self, x_v: &[f64], xhat_u: &[f64], t: f64) -> Result<(), Error> {
        self.task.set_state(x_v, xhat_u, t)
    }
}
