//! Any task, interpreted, behind the runtime's object-safe
//! [`DynController`]: what `tfa-run --task FILE` runs, with the same name
//! lists and slot layout a generated module of the task would have
//! (`INPUT_VALUE_NAMES`, `SWITCH_NAMES`, ...), and the task's deployment
//! resolved to the same indices ([`InterpretedTask::deployment`]).
//!
//! Unlike [`crate::interpreted_as::InterpretedAs`], which needs a generated
//! twin's type, this works for a task known only at run time. The
//! interpreter allocates per tick (it solves with clarabel); a generated
//! controller does not.
//!
//! ```no_run
//! # fn demo() -> Result<(), Box<dyn std::error::Error>> {
//! use tfa_codegen::interpreted_task::InterpretedTask;
//! use tfa_runtime::controller::{DynController, NameList};
//! let task = tfa_codegen::lang::load_task("my_task.tfa")?;
//! let ctl = InterpretedTask::new(&task)?;
//! println!("{} input slots", ctl.count(NameList::InputValues));
//! ctl.deployment().view(|d| println!("{} phases", d.phases.phases.len()));
//! # Ok(()) }
//! ```

use tfa_runtime::controller::{DynController, NameList, OutputSlots};
use tfa_runtime::{Error, Status};

use crate::emit::{EmitOptions, Shape};
use crate::expr::SymId;
use crate::interpreted::{Interpreted, Options, Side, StepError, StepOutput};
use crate::tape::Tape;
use crate::task::deploy::{ResolveError, Resolved, StartTarget};
use crate::task::{InputKind, Task};

/// Why a task cannot be run interpreted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// The interpreter refused the task.
    #[error(transparent)]
    Interpreter(#[from] StepError),
    /// Its deployment does not resolve.
    #[error(transparent)]
    Deployment(#[from] ResolveError),
}

/// An interpreted task as a [`DynController`].
#[derive(Clone, Debug)]
pub struct InterpretedTask {
    ctl: Interpreted,
    lists: Vec<(NameList, Vec<String>)>,
    n_q: usize,
    n_held: usize,
    /// Per value slot: its symbol (`None` for `dt`).
    value_syms: Vec<Option<SymId>>,
    switch_syms: Vec<SymId>,
    default_values: Vec<f64>,
    default_switches: Vec<bool>,
    /// The checked inputs and states (a generated module's `INPUT_NAMES`),
    /// what [`Error::NonFiniteInput`] indexes.
    input_names: Vec<String>,
    /// The gains and weights that depend on parameters
    /// (`PARAM_CHECK_NAMES`), what [`Error::InvalidParam`] indexes.
    param_check_names: Vec<String>,
    /// Per controllable state: its velocity bound (`VELOCITY_LIMIT`).
    velocity_limit: Vec<f64>,
    last: Option<StepOutput>,
    last_error: Option<StepError>,
    deployment: Resolved,
    /// The task's start values: their tape, what each sets, and the
    /// joint symbols (controlled, then held) `start` reads `q` into.
    start_tape: Tape,
    start_targets: Vec<StartTarget>,
    joint_syms: Vec<SymId>,
    /// Per declared sensor: the tape of its frame's rotation (row-major),
    /// if it has a frame; and the symbol values it is evaluated at.
    frame_tapes: Vec<Option<Tape>>,
    frame_values: Vec<f64>,
}

impl InterpretedTask {
    /// The interpreter of `task` with default options, states at their
    /// initial values, the task's parameter and input defaults.
    ///
    /// # Errors
    /// The interpreter refuses the task, or its deployment does not
    /// resolve.
    pub fn new(task: &Task) -> Result<Self, TaskError> {
        Self::with_options(task, Options::default())
    }

    /// As [`InterpretedTask::new`] with the interpreter's options (e.g.
    /// a generated module's regularization, to compare the two).
    ///
    /// # Errors
    /// As [`InterpretedTask::new`].
    pub fn with_options(task: &Task, opts: Options) -> Result<Self, TaskError> {
        let deployment = task.deployment.resolve(task)?;
        let eo = EmitOptions::default();
        let s = Shape::new(task, &eo);
        let owned = |v: Vec<&String>| v.into_iter().cloned().collect::<Vec<String>>();
        let lists = vec![
            (
                NameList::Joints,
                owned(task.joints.iter().map(|j| &j.name).collect()),
            ),
            (
                NameList::HeldJoints,
                owned(task.held_joints.iter().map(|j| &j.name).collect()),
            ),
            (
                NameList::Virtuals,
                owned(task.virtuals.iter().map(|v| &v.name).collect()),
            ),
            (
                NameList::Uncertainties,
                owned(task.uncertainties.iter().map(|u| &u.name).collect()),
            ),
            (NameList::TaskRows, s.describe_rows(&s.dual.controller)),
            (
                NameList::MeasurementRows,
                s.describe_rows(&s.dual.estimator),
            ),
            (
                NameList::Monitors,
                owned(s.dual.monitors.iter().map(|(n, _)| n).collect()),
            ),
            (
                NameList::InputValues,
                owned(s.input_values.iter().map(|(_, n)| n).collect()),
            ),
            (
                NameList::Switches,
                owned(s.switches.iter().map(|(_, n)| n).collect()),
            ),
            (
                NameList::Params,
                owned(task.params.iter().map(|p| &p.name).collect()),
            ),
            (
                NameList::NamedOutputs,
                owned(task.outputs.iter().map(|o| &o.name).collect()),
            ),
        ];
        let mut value_syms: Vec<Option<SymId>> = task
            .joints
            .iter()
            .chain(&task.held_joints)
            .map(|j| Some(j.sym))
            .collect();
        value_syms.push(None);
        let mut default_values = vec![0.0; value_syms.len()];
        let mut switch_syms = Vec::new();
        let mut default_switches = Vec::new();
        for i in &task.inputs {
            match i.kind {
                InputKind::Switch => {
                    switch_syms.extend(i.syms.first().copied());
                    default_switches.push(i.default.first().is_some_and(|d| *d != 0.0));
                }
                _ => {
                    value_syms.extend(i.syms.iter().map(|s| Some(*s)));
                    default_values.extend(&i.default);
                }
            }
        }
        let input_names = s.checked.iter().map(|(_, n)| n.clone()).collect();
        let param_check_names = task.param_checks().into_iter().map(|c| c.what).collect();
        let velocity_limit = s.dual.velocity_limit.clone();
        let start_nodes: Vec<crate::expr::Id> =
            task.deployment.start.iter().map(|s| s.value).collect();
        Ok(Self {
            start_tape: Tape::compile(&task.graph, &start_nodes),
            start_targets: task
                .deployment
                .start
                .iter()
                .map(|s| s.target.clone())
                .collect(),
            joint_syms: task
                .joints
                .iter()
                .chain(&task.held_joints)
                .map(|j| j.sym)
                .collect(),
            input_names,
            param_check_names,
            velocity_limit,
            ctl: Interpreted::with_options(task, opts)?,
            lists,
            n_q: task.joints.len(),
            n_held: task.held_joints.len(),
            value_syms,
            switch_syms,
            default_values,
            default_switches,
            last: None,
            last_error: None,
            deployment,
            frame_tapes: task
                .deployment
                .sensors
                .iter()
                .map(|d| d.frame.map(|f| Tape::compile(&task.graph, &f)))
                .collect(),
            frame_values: vec![0.0; task.graph.symbols().len()],
        })
    }

    /// The task's deployment with this controller's indices; lend it to a
    /// deploy loop with [`Resolved::view`].
    pub fn deployment(&self) -> &Resolved {
        &self.deployment
    }

    /// The interpreter.
    pub fn interpreted(&self) -> &Interpreted {
        &self.ctl
    }

    /// The interpreter's own account of the last error (row names and the
    /// QP solver's message).
    pub fn last_error(&self) -> Option<&StepError> {
        self.last_error.as_ref()
    }

    /// The checked inputs and states, in the order a generated module's
    /// `INPUT_NAMES` has them.
    pub fn input_names(&self) -> &[String] {
        &self.input_names
    }

    /// The gains and weights that depend on parameters (`PARAM_CHECK_NAMES`).
    pub fn param_check_names(&self) -> &[String] {
        &self.param_check_names
    }

    /// The velocity bound per controllable state (`VELOCITY_LIMIT`).
    pub fn velocity_limit(&self) -> &[f64] {
        &self.velocity_limit
    }

    /// The rows of both solves at the current state with the inputs in
    /// `values` and `switches` (no solve, no change of anything).
    ///
    /// # Errors
    /// As [`DynController::step_slots`], except infeasibility.
    pub fn evaluate_slots(
        &self,
        values: &[f64],
        switches: &[bool],
    ) -> Result<crate::interpreted::Evaluation, Error> {
        // On a copy, so that nothing changes, not even the inputs.
        let mut t = self.clone();
        let (q, _) = t.load(values, switches).map_err(|(e, _)| e)?;
        t.ctl.evaluate(&q).map_err(|e| t.to_error(&e))
    }

    fn list(&self, list: NameList) -> &[String] {
        self.lists
            .iter()
            .find(|(l, _)| *l == list)
            .map_or(&[], |(_, v)| v.as_slice())
    }

    /// Sets the values, checked as a generated controller checks them;
    /// `(q, dt)`.
    fn load(
        &mut self,
        values: &[f64],
        switches: &[bool],
    ) -> Result<(Vec<f64>, f64), (Error, StepError)> {
        let n = self.n_q + self.n_held;
        let dt = values.get(n).copied().unwrap_or(f64::NAN);
        if !(dt.is_finite() && dt > 0.0) {
            return Err((Error::TimeStep, StepError::TimeStep(dt)));
        }
        let names = self.list(NameList::InputValues);
        let value_of = |k: usize| values.get(k).copied().unwrap_or(self.default_values[k]);
        // INPUT_NAMES is INPUT_VALUE_NAMES without `dt`.
        for k in (0..self.value_syms.len()).filter(|&k| k != n) {
            let v = value_of(k);
            if !v.is_finite() {
                let index = if k < n { k } else { k - 1 };
                let name = names.get(k).cloned().unwrap_or_default();
                return Err((
                    Error::NonFiniteInput { index },
                    StepError::NonFiniteInput { name, value: v },
                ));
            }
        }
        for k in 0..self.value_syms.len() {
            if let Some(s) = self.value_syms[k] {
                let v = value_of(k);
                self.ctl.set_symbol(s, v);
            }
        }
        for (k, s) in self.switch_syms.iter().enumerate() {
            let on = switches.get(k).copied().unwrap_or(self.default_switches[k]);
            self.ctl.set_symbol(*s, if on { 1.0 } else { 0.0 });
        }
        Ok(((0..self.n_q).map(value_of).collect(), dt))
    }

    /// The trait's error (indices into this task's name lists) for an
    /// interpreter error.
    fn to_error(&self, e: &StepError) -> Error {
        let side = |s: &Side| match s {
            Side::Estimator => tfa_runtime::Side::Estimator,
            Side::Controller => tfa_runtime::Side::Controller,
        };
        let position = |list: &[String], name: &str| list.iter().position(|n| n == name);
        match e {
            StepError::TimeStep(_) => Error::TimeStep,
            StepError::NonFiniteInput { name, .. } => Error::NonFiniteInput {
                index: position(&self.input_names, name)
                    .or_else(|| position(&self.input_names, &format!("q.{name}")))
                    .or_else(|| position(&self.input_names, &format!("state.{name}")))
                    .or_else(|| {
                        if name == "time" {
                            position(&self.input_names, "state.t")
                        } else {
                            None
                        }
                    })
                    .unwrap_or(0),
            },
            StepError::InvalidParam { name, what, .. } => Error::InvalidParam {
                index: position(self.list(NameList::Params), name).unwrap_or(0),
                check: position(&self.param_check_names, what).unwrap_or(0),
            },
            StepError::NonFiniteRow { side: s, row, .. } => {
                let rows = match s {
                    Side::Estimator => self.ctl.estimator_rows(),
                    Side::Controller => self.ctl.controller_rows(),
                };
                Error::NonFiniteRow {
                    side: side(s),
                    row: rows.iter().position(|r| r == row).unwrap_or(0),
                }
            }
            StepError::Qp { side: s, source } => {
                let rows = match s {
                    Side::Estimator => self.ctl.estimator_rows(),
                    Side::Controller => self.ctl.controller_rows(),
                };
                // The row violated most is named first.
                let row = match source {
                    crate::qp::QpError::Infeasible { rows: named } => named
                        .first()
                        .and_then(|n| rows.iter().position(|r| r == n))
                        .unwrap_or(usize::MAX),
                    _ => usize::MAX,
                };
                Error::Infeasible { side: side(s), row }
            }
            // Sizes are the task's own (no joint count mismatch); names
            // come from its lists.
            _ => Error::UnknownParam,
        }
    }
}

impl DynController for InterpretedTask {
    fn count(&self, list: NameList) -> usize {
        self.list(list).len()
    }

    fn name(&self, list: NameList, index: usize) -> Option<&str> {
        self.list(list).get(index).map(String::as_str)
    }

    fn default_slots(&self, values: &mut [f64], switches: &mut [bool]) {
        for (v, d) in values.iter_mut().zip(&self.default_values) {
            *v = *d;
        }
        for (v, d) in switches.iter_mut().zip(&self.default_switches) {
            *v = *d;
        }
    }

    fn step_slots(&mut self, values: &[f64], switches: &[bool]) -> Result<(), Error> {
        self.last_error = None;
        let (q, dt) = match self.load(values, switches) {
            Ok(v) => v,
            Err((e, why)) => {
                self.last_error = Some(why);
                return Err(e);
            }
        };
        match self.ctl.step(&q, dt) {
            Ok(o) => {
                self.last = Some(o.clone());
                Ok(())
            }
            Err(e) => {
                let err = self.to_error(&e);
                self.last_error = Some(e);
                Err(err)
            }
        }
    }

    fn outputs(&self) -> Option<OutputSlots<'_>> {
        let o = self.last.as_ref()?;
        Some(OutputSlots {
            u_q: &o.u_q,
            u_v: &o.u_v,
            xhat_u_dot: &o.xhat_u_dot,
            dhat: &o.dhat,
            xhat_u: &o.xhat_u,
            x_v: &o.x_v,
            task_errors: &o.task_errors,
            prediction_errors: &o.prediction_errors,
            events: &o.events,
            named: &o.named,
            relaxed_task_rows: &o.relaxed_task_rows,
            relaxed_measurement_rows: &o.relaxed_measurement_rows,
            saturated: &o.saturated,
            status: Status {
                controller: tfa_runtime::solver::Status {
                    bounds_active: o.saturated.iter().any(|&s| s),
                    ..Default::default()
                },
                ..Default::default()
            },
            time: o.time,
        })
    }

    fn reset(&mut self) {
        self.ctl.reset();
        self.last = None;
    }

    fn sensor_rotation(&mut self, sensor: usize, q: &[f64]) -> Option<[[f64; 3]; 3]> {
        let tape = self.frame_tapes.get_mut(sensor)?.as_mut()?;
        if q.len() < self.joint_syms.len() {
            return None;
        }
        let values = self.ctl.symbol_values();
        self.frame_values.clear();
        self.frame_values.extend_from_slice(values);
        for (s, v) in self.joint_syms.iter().zip(q) {
            if let Some(slot) = self.frame_values.get_mut(s.index()) {
                *slot = *v;
            }
        }
        let mut out = [0.0; 9];
        tape.eval(&self.frame_values, &mut out).ok()?;
        out.iter().all(|v| v.is_finite()).then(|| {
            [
                [out[0], out[1], out[2]],
                [out[3], out[4], out[5]],
                [out[6], out[7], out[8]],
            ]
        })
    }

    fn start(&mut self, q: &[f64]) -> Result<(), Error> {
        if self.start_targets.is_empty() {
            return Ok(());
        }
        let mut values = self.ctl.symbol_values().to_vec();
        for (s, v) in self.joint_syms.iter().zip(q) {
            if let Some(slot) = values.get_mut(s.index()) {
                *slot = *v;
            }
        }
        let mut out = vec![0.0; self.start_targets.len()];
        if self.start_tape.eval(&values, &mut out).is_err() {
            self.last_error = None;
            return Err(Error::NonFiniteStart { index: 0 });
        }
        if let Some(index) = out.iter().position(|v| !v.is_finite()) {
            self.last_error = None;
            return Err(Error::NonFiniteStart { index });
        }
        // All or nothing.
        let mut ctl = self.ctl.clone();
        for (target, v) in self.start_targets.iter().zip(&out) {
            let set = match target {
                StartTarget::Param(name) => ctl.set_param(name, *v),
                StartTarget::Estimate(name) => ctl.set_estimate(name, *v),
            };
            if let Err(e) = set {
                let err = self.to_error(&e);
                self.last_error = Some(e);
                return Err(err);
            }
        }
        self.ctl = ctl;
        Ok(())
    }

    fn param(&self, index: usize) -> Option<f64> {
        self.ctl.param(self.list(NameList::Params).get(index)?)
    }

    fn set_param(&mut self, index: usize, value: f64) -> Result<(), Error> {
        let Some(name) = self.list(NameList::Params).get(index).cloned() else {
            return Err(Error::UnknownParam);
        };
        if !value.is_finite() {
            return Err(Error::NonFiniteParam { index });
        }
        match self.ctl.set_param(&name, value) {
            Ok(()) => {
                self.last_error = None;
                Ok(())
            }
            Err(e) => {
                let err = self.to_error(&e);
                self.last_error = Some(e);
                Err(err)
            }
        }
    }

    fn set_state(&mut self, x_v: &[f64], xhat_u: &[f64], t: f64) -> Result<(), Error> {
        let mut ctl = self.ctl.clone();
        let virtuals = self.list(NameList::Virtuals).to_vec();
        let uncertainties = self.list(NameList::Uncertainties).to_vec();
        let set = |ctl: &mut Interpreted| -> Result<(), StepError> {
            for (name, v) in virtuals.iter().zip(x_v) {
                ctl.set_virtual(name, *v)?;
            }
            for (name, v) in uncertainties.iter().zip(xhat_u) {
                ctl.set_estimate(name, *v)?;
            }
            ctl.set_time(t)
        };
        match set(&mut ctl) {
            Ok(()) => {
                self.ctl = ctl;
                Ok(())
            }
            Err(e) => {
                let err = self.to_error(&e);
                self.last_error = Some(e);
                Err(err)
            }
        }
    }

    fn describe_error(&self, error: Error, f: &mut dyn core::fmt::Write) -> core::fmt::Result {
        match &self.last_error {
            Some(e) => write!(f, "{e}"),
            None => write!(f, "{error:?}"),
        }
    }
}
