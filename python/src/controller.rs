//! `tfa.Controller`: a task's interpreted controller and estimator
//! (`tfa_codegen::interpreted_task::InterpretedTask`, the same one
//! `tfa-run --task FILE` runs), stepped with numpy arrays.

use std::collections::BTreeMap;
use std::sync::Arc;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tfa_codegen::interpreted::Options;
use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::task::Task;
use tfa_runtime::Error;
use tfa_runtime::controller::{DynController, NameList};

use crate::errors::controller_error;
use crate::task::PyTask;

/// The interpreted controller and estimator of a task.
///
/// `step(q, dt, inputs, switches)` runs one tick: the estimator (eq. 20),
/// the controller (eq. 15), the integration of the virtual states and the
/// estimates; it returns the tick's outputs as numpy arrays. The slots are
/// those of a generated module of the same task (`input_value_names`,
/// `switch_names`), so a tick here and one of the generated controller
/// take and give the same numbers.
#[pyclass(name = "Controller", module = "tfa")]
pub struct PyController {
    ctl: InterpretedTask,
    task: Arc<Task>,
}

type Array<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;

fn vec_of(a: &Array<'_>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

impl PyController {
    /// The controller of `task`, solves regularized by `regularization`.
    pub fn new(py: Python<'_>, task: Arc<Task>, regularization: f64) -> PyResult<Self> {
        if !(regularization.is_finite() && regularization > 0.0) {
            return Err(PyValueError::new_err(format!(
                "regularization must be finite and > 0, got {regularization}"
            )));
        }
        let mut opts = Options::default();
        opts.qp.regularization = regularization;
        let ctl = InterpretedTask::with_options(&task, opts)
            .map_err(|e| controller_error(py, e.to_string(), format!("{e:?}")))?;
        Ok(Self { ctl, task })
    }

    fn names(&self, list: NameList) -> Vec<String> {
        (0..self.ctl.count(list))
            .filter_map(|i| self.ctl.name(list, i).map(str::to_owned))
            .collect()
    }

    fn error(&self, py: Python<'_>, e: Error) -> PyErr {
        let mut text = String::new();
        if self.ctl.describe_error(e, &mut text).is_err() {
            text = format!("{e:?}");
        }
        controller_error(py, text, format!("{e:?}"))
    }

    fn defaults(&self) -> (Vec<f64>, Vec<bool>) {
        let mut values = vec![0.0; self.ctl.count(NameList::InputValues)];
        let mut switches = vec![false; self.ctl.count(NameList::Switches)];
        self.ctl.default_slots(&mut values, &mut switches);
        (values, switches)
    }

    fn run<'py>(
        &mut self,
        py: Python<'py>,
        values: &[f64],
        switches: &[bool],
    ) -> PyResult<Bound<'py, PyDict>> {
        let n_v = self.ctl.count(NameList::InputValues);
        let n_s = self.ctl.count(NameList::Switches);
        if values.len() != n_v || switches.len() != n_s {
            return Err(PyValueError::new_err(format!(
                "expected {n_v} values ({}) and {n_s} switches ({}), got {} and {}",
                self.names(NameList::InputValues).join(", "),
                self.names(NameList::Switches).join(", "),
                values.len(),
                switches.len()
            )));
        }
        if let Err(e) = self.ctl.step_slots(values, switches) {
            return Err(self.error(py, e));
        }
        let Some(o) = self.ctl.outputs() else {
            return Err(controller_error(
                py,
                "the tick gave no outputs".into(),
                "NoOutputs".into(),
            ));
        };
        let d = PyDict::new(py);
        let f = |v: &[f64]| PyArray1::from_slice(py, v);
        let b = |v: &[bool]| PyArray1::from_slice(py, v);
        d.set_item("u_q", f(o.u_q))?;
        d.set_item("u_v", f(o.u_v))?;
        d.set_item("xhat_u_dot", f(o.xhat_u_dot))?;
        d.set_item("dhat", f(o.dhat))?;
        d.set_item("xhat_u", f(o.xhat_u))?;
        d.set_item("x_v", f(o.x_v))?;
        d.set_item("task_errors", f(o.task_errors))?;
        d.set_item("prediction_errors", f(o.prediction_errors))?;
        d.set_item("events", b(o.events))?;
        d.set_item("named", f(o.named))?;
        d.set_item("relaxed_task_rows", b(o.relaxed_task_rows))?;
        d.set_item("relaxed_measurement_rows", b(o.relaxed_measurement_rows))?;
        d.set_item("saturated", b(o.saturated))?;
        d.set_item("time", o.time)?;
        Ok(d)
    }

    fn state_of(&self, names: &[String]) -> Vec<f64> {
        let c = self.ctl.interpreted();
        names
            .iter()
            .map(|n| c.value(&self.task.graph, n).unwrap_or(f64::NAN))
            .collect()
    }
}

#[pymethods]
impl PyController {
    /// The interpreted controller of `task` (as `task.controller()`).
    #[new]
    #[pyo3(signature = (task, regularization = 1e-5))]
    fn py_new(py: Python<'_>, task: &PyTask, regularization: f64) -> PyResult<Self> {
        Self::new(py, task.task.clone(), regularization)
    }

    /// The controlled joints, in the order of `q` and `u_q`.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.names(NameList::Joints)
    }
    /// The held joints, in the order of `held`.
    #[getter]
    fn held_joint_names(&self) -> Vec<String> {
        self.names(NameList::HeldJoints)
    }
    /// The virtual states, in the order of `x_v` and `u_v`.
    #[getter]
    fn virtual_names(&self) -> Vec<String> {
        self.names(NameList::Virtuals)
    }
    /// The uncontrollable states, in the order of `xhat_u`, `xhat_u_dot`
    /// and `dhat`.
    #[getter]
    fn uncertainty_names(&self) -> Vec<String> {
        self.names(NameList::Uncertainties)
    }
    /// The controller rows, in the order of `task_errors`.
    #[getter]
    fn task_row_names(&self) -> Vec<String> {
        self.names(NameList::TaskRows)
    }
    /// The estimator rows, in the order of `prediction_errors`.
    #[getter]
    fn measurement_row_names(&self) -> Vec<String> {
        self.names(NameList::MeasurementRows)
    }
    /// The monitors, in the order of `events`.
    #[getter]
    fn monitor_names(&self) -> Vec<String> {
        self.names(NameList::Monitors)
    }
    /// The value slots of `step_slots`, in order.
    #[getter]
    fn input_value_names(&self) -> Vec<String> {
        self.names(NameList::InputValues)
    }
    /// The switch slots of `step_slots`, in order.
    #[getter]
    fn switch_names(&self) -> Vec<String> {
        self.names(NameList::Switches)
    }
    /// The parameters, in declaration order.
    #[getter]
    fn param_names(&self) -> Vec<String> {
        self.names(NameList::Params)
    }
    /// The named outputs, in the order of `named`.
    #[getter]
    fn named_output_names(&self) -> Vec<String> {
        self.names(NameList::NamedOutputs)
    }

    /// The value slots at the task's defaults (0 for the joints and `dt`).
    fn default_values<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.defaults().0)
    }

    /// The switch slots at the task's defaults.
    fn default_switches<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_vec(py, self.defaults().1)
    }

    /// One tick with the raw slots: `values` in the order of
    /// `input_value_names`, `switches` (bools) in that of `switch_names`
    /// (None: the defaults). Returns the outputs as `step` does.
    #[pyo3(signature = (values, switches = None))]
    fn step_slots<'py>(
        &mut self,
        py: Python<'py>,
        values: Array<'py>,
        switches: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let values = vec_of(&values);
        let switches = switches.unwrap_or_else(|| self.defaults().1);
        self.run(py, &values, &switches)
    }

    /// One tick: joint positions `q` (rad or m, `joint_names` order), time
    /// step `dt` (s), `inputs` (name -> float, or a 3-sequence for a
    /// vector input; also `"f_s.x"` style), `switches` (name -> bool),
    /// `held` (the held joints' positions). Inputs and switches not given
    /// take the task's defaults.
    ///
    /// Returns a dict of numpy arrays: `u_q` (joint velocities to
    /// command), `u_v` (virtual state rates), `xhat_u_dot` (the
    /// estimator's solution), `dhat` (the disturbance estimates the
    /// controller used), `xhat_u` and `x_v` (after the tick),
    /// `task_errors`, `prediction_errors`, `events` (bool, per monitor),
    /// `named`, `relaxed_task_rows`, `relaxed_measurement_rows`,
    /// `saturated` (bool), and `time` (float, the time the tick was
    /// evaluated at). Raises `ControllerError` if the tick is refused
    /// (non-finite input, infeasible solve, ...).
    #[pyo3(signature = (q, dt, inputs = None, switches = None, held = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: Array<'py>,
        dt: f64,
        inputs: Option<&Bound<'py, PyDict>>,
        switches: Option<BTreeMap<String, bool>>,
        held: Option<Array<'py>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (mut values, mut sw) = self.defaults();
        let names = self.names(NameList::InputValues);
        let n_q = self.ctl.count(NameList::Joints);
        let n_held = self.ctl.count(NameList::HeldJoints);
        let q = vec_of(&q);
        if q.len() != n_q {
            return Err(PyValueError::new_err(format!(
                "q has {} entries, the task has {n_q} joints ({})",
                q.len(),
                self.names(NameList::Joints).join(", ")
            )));
        }
        values[..n_q].copy_from_slice(&q);
        let held = held.map(|h| vec_of(&h)).unwrap_or_default();
        if held.len() != n_held {
            return Err(PyValueError::new_err(format!(
                "held has {} entries, the task has {n_held} held joints ({})",
                held.len(),
                self.names(NameList::HeldJoints).join(", ")
            )));
        }
        values[n_q..n_q + n_held].copy_from_slice(&held);
        values[n_q + n_held] = dt;
        if let Some(inputs) = inputs {
            for (k, v) in inputs.iter() {
                let name: String = k.extract()?;
                let slot = |n: &str| names.iter().position(|x| x == n);
                if let Some(i) = slot(&name).filter(|&i| i > n_q + n_held) {
                    values[i] = v.extract()?;
                } else if let Some(i) = slot(&format!("{name}.x")) {
                    let xyz: [f64; 3] = v.extract().map_err(|_| {
                        PyValueError::new_err(format!("input `{name}` is a vector: give 3 values"))
                    })?;
                    values[i..i + 3].copy_from_slice(&xyz);
                } else {
                    return Err(PyKeyError::new_err(format!(
                        "the task has no input `{name}` (inputs: {})",
                        names[n_q + n_held + 1..].join(", ")
                    )));
                }
            }
        }
        let sw_names = self.names(NameList::Switches);
        for (name, on) in switches.unwrap_or_default() {
            let Some(i) = sw_names.iter().position(|x| *x == name) else {
                return Err(PyKeyError::new_err(format!(
                    "the task has no switch `{name}` (switches: {})",
                    sw_names.join(", ")
                )));
            };
            sw[i] = on;
        }
        self.run(py, &values, &sw)
    }

    /// Sets the virtual states `x_v`, the estimates `xhat_u` and the task
    /// time `t` (all or nothing).
    fn set_state(
        &mut self,
        py: Python<'_>,
        x_v: Array<'_>,
        xhat_u: Array<'_>,
        t: f64,
    ) -> PyResult<()> {
        let (x_v, xhat_u) = (vec_of(&x_v), vec_of(&xhat_u));
        let (n_v, n_u) = (
            self.ctl.count(NameList::Virtuals),
            self.ctl.count(NameList::Uncertainties),
        );
        if x_v.len() != n_v || xhat_u.len() != n_u {
            return Err(PyValueError::new_err(format!(
                "expected {n_v} virtual states and {n_u} estimates, got {} and {}",
                x_v.len(),
                xhat_u.len()
            )));
        }
        self.ctl
            .set_state(&x_v, &xhat_u, t)
            .map_err(|e| self.error(py, e))
    }

    /// The virtual states now.
    #[getter]
    fn x_v<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state_of(&self.names(NameList::Virtuals)))
    }

    /// The estimates `xhat_u` now.
    #[getter]
    fn xhat_u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.state_of(&self.names(NameList::Uncertainties)))
    }

    /// The task time now, s.
    #[getter]
    fn time(&self) -> f64 {
        self.ctl.interpreted().time()
    }

    /// The parameters now, name -> value.
    #[getter]
    fn params(&self) -> BTreeMap<String, f64> {
        self.names(NameList::Params)
            .into_iter()
            .enumerate()
            .filter_map(|(i, n)| self.ctl.param(i).map(|v| (n, v)))
            .collect()
    }

    /// Sets parameter `name` (checked: finite, and the gains and weights
    /// it enters stay positive).
    fn set_param(&mut self, py: Python<'_>, name: &str, value: f64) -> PyResult<()> {
        let Some(i) = self.ctl.index_of(NameList::Params, name) else {
            return Err(PyKeyError::new_err(format!(
                "the task has no parameter `{name}` (parameters: {})",
                self.names(NameList::Params).join(", ")
            )));
        };
        self.ctl.set_param(i, value).map_err(|e| self.error(py, e))
    }

    /// The task's start values at joint positions `q` (its `start`
    /// declarations: parameters and estimates set from the pose).
    fn start(&mut self, py: Python<'_>, q: Array<'_>) -> PyResult<()> {
        let q = vec_of(&q);
        self.ctl.start(&q).map_err(|e| self.error(py, e))
    }

    /// Resets the virtual states, the estimates and the time to their
    /// initial values (parameters are kept).
    fn reset(&mut self) {
        self.ctl.reset();
    }

    fn __repr__(&self) -> String {
        format!(
            "<tfa.Controller of {:?}: {} joints, {} value slots, {} switches>",
            self.task.name,
            self.ctl.count(NameList::Joints),
            self.ctl.count(NameList::InputValues),
            self.ctl.count(NameList::Switches)
        )
    }
}
