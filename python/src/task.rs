//! `tfa.Task`: a loaded task file and what it declares (states, inputs,
//! rows, parameters, phases), and its generated Rust module.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tfa_codegen::emit::{EmitOptions, Precision, emit_task};
use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::lang::{Overrides, load_task_with, parse_task_with};
use tfa_codegen::task::deploy::{SettingValue, Then, When};
use tfa_codegen::task::{ConstraintKind, InputKind, Origin, Priority, Target, Task};
use tfa_runtime::controller::{DynController, NameList};

use crate::controller::PyController;
use crate::errors::{controller_error, task_error};

/// A task file, loaded and checked (`tfa.load_task`, `tfa.parse_task`).
///
/// Its declarations are plain Python values (lists of dicts); `emit()`
/// generates its Rust module and `controller()` makes its interpreted
/// controller.
#[pyclass(name = "Task", module = "tfa", frozen)]
pub struct PyTask {
    pub(crate) task: Arc<Task>,
}

fn overrides_of(overrides: Option<BTreeMap<String, f64>>) -> Overrides {
    let mut o = Overrides::new();
    for (k, v) in overrides.unwrap_or_default() {
        o.set(k, v);
    }
    o
}

/// Loads the task file at `path` (its includes and URDF relative to it),
/// with parameter `overrides` (name -> value) applied to their defaults.
///
/// Raises `TaskError` (file, line, column) if the file has errors.
#[pyfunction]
#[pyo3(signature = (path, overrides = None))]
pub fn load_task(
    py: Python<'_>,
    path: PathBuf,
    overrides: Option<BTreeMap<String, f64>>,
) -> PyResult<PyTask> {
    let o = overrides_of(overrides);
    let task = py
        .detach(|| load_task_with(&path, &o))
        .map_err(|d| task_error(py, &d))?;
    Ok(PyTask {
        task: Arc::new(task),
    })
}

/// Parses task-file `text`, named `name` in messages, its includes and
/// URDF relative to `base_dir`, with parameter `overrides`.
///
/// Raises `TaskError` (file, line, column) if the text has errors.
#[pyfunction]
#[pyo3(signature = (text, name = "inline.tfa".to_owned(), base_dir = PathBuf::from("."), overrides = None))]
pub fn parse_task(
    py: Python<'_>,
    text: String,
    name: String,
    base_dir: PathBuf,
    overrides: Option<BTreeMap<String, f64>>,
) -> PyResult<PyTask> {
    let o = overrides_of(overrides);
    let task = py
        .detach(|| parse_task_with(&text, &name, &base_dir, &o))
        .map_err(|d| task_error(py, &d))?;
    Ok(PyTask {
        task: Arc::new(task),
    })
}

fn with_origin<'py>(d: &Bound<'py, PyDict>, o: &Origin) -> PyResult<()> {
    d.set_item("file", &o.file)?;
    d.set_item("line", o.line)?;
    d.set_item("column", o.column)?;
    Ok(())
}

impl PyTask {
    fn symbol_name(&self, s: tfa_codegen::expr::SymId) -> String {
        self.task.graph.symbol_info(s).name.clone()
    }

    fn interpreted(&self, py: Python<'_>) -> PyResult<InterpretedTask> {
        InterpretedTask::new(&self.task)
            .map_err(|e| controller_error(py, e.to_string(), format!("{e:?}")))
    }

    fn names(&self, py: Python<'_>, list: NameList) -> PyResult<Vec<String>> {
        let c = self.interpreted(py)?;
        Ok((0..c.count(list))
            .filter_map(|i| c.name(list, i).map(str::to_owned))
            .collect())
    }

    fn emit_text(
        &self,
        source: Option<String>,
        regularization: f64,
        max_iter: u32,
        regenerate: Option<String>,
        precision: &str,
    ) -> PyResult<String> {
        let precision = match precision {
            "f64" => Precision::F64,
            "f32" => Precision::F32,
            other => {
                return Err(PyValueError::new_err(format!(
                    "precision must be \"f64\" or \"f32\", got {other:?}"
                )));
            }
        };
        let opts = EmitOptions {
            source: source.unwrap_or_else(|| {
                self.task.sources.first().map_or_else(
                    || format!("{}.tfa", self.task.name),
                    |p| p.display().to_string(),
                )
            }),
            regularization,
            max_iter,
            regenerate: regenerate.unwrap_or_default(),
            precision,
        };
        emit_task(&self.task, &opts)
            .map(|(code, _)| code)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }
}

#[pymethods]
impl PyTask {
    /// The task's name (its file's stem).
    #[getter]
    fn name(&self) -> String {
        self.task.name.clone()
    }

    /// Every file the task was read from: the task file, its includes, the
    /// URDF.
    #[getter]
    fn sources(&self) -> Vec<String> {
        self.task
            .sources
            .iter()
            .map(|p| p.display().to_string())
            .collect()
    }

    /// The controlled joints `x_q` in URDF order: dicts with `name`,
    /// `lower`, `upper` (rad or m; infinite where unlimited), `velocity`
    /// (the velocity limit).
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        joint_list(py, &self.task.joints)
    }

    /// The robot's joints that are not controlled (their positions are
    /// inputs), as `joints`.
    #[getter]
    fn held_joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        joint_list(py, &self.task.held_joints)
    }

    /// The virtual states `x_v`: dicts with `name`, `init`, `weight`,
    /// `file`, `line`, `column`.
    #[getter]
    fn virtuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for v in &self.task.virtuals {
            let d = PyDict::new(py);
            d.set_item("name", &v.name)?;
            d.set_item("init", v.init)?;
            d.set_item("weight", v.weight)?;
            with_origin(&d, &v.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The uncontrollable states `x_u` (estimated): dicts with `name`,
    /// `init`, `weight`, `reject` (the switch that turns rejection of its
    /// disturbance on, or None: always rejected), `file`, `line`, `column`.
    #[getter]
    fn uncertainties<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for u in &self.task.uncertainties {
            let d = PyDict::new(py);
            d.set_item("name", &u.name)?;
            d.set_item("init", u.init)?;
            d.set_item("weight", u.weight)?;
            d.set_item("reject", u.reject.map(|s| self.symbol_name(s)))?;
            with_origin(&d, &u.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The run-time inputs: dicts with `name`, `kind` (`"scalar"`,
    /// `"vector"`, `"switch"`), `default` (a list: one value, three for a
    /// vector; 0/1 for a switch), `file`, `line`, `column`.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for i in &self.task.inputs {
            let d = PyDict::new(py);
            d.set_item("name", &i.name)?;
            d.set_item(
                "kind",
                match i.kind {
                    InputKind::Scalar => "scalar",
                    InputKind::Vector => "vector",
                    InputKind::Switch => "switch",
                },
            )?;
            d.set_item("default", i.default.clone())?;
            with_origin(&d, &i.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The parameters: dicts with `name`, `default` (after overrides),
    /// `file`, `line`, `column`.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for p in &self.task.params {
            let d = PyDict::new(py);
            d.set_item("name", &p.name)?;
            d.set_item("default", p.default)?;
            with_origin(&d, &p.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The constraints as declared (one per scalar row; vector
    /// constraints give `name.x`, ...): dicts with `name`, `kind`
    /// (`"task"`: a controller row, `"measurement"`: an estimator row),
    /// `target` (`"value"`, `"velocity"`, `"range"`), `priority`
    /// (`"hard"`, `"soft"`), `switched` (enabled by a switch), `file`,
    /// `line`, `column`.
    #[getter]
    fn constraints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for c in &self.task.constraints {
            let d = PyDict::new(py);
            d.set_item("name", &c.name)?;
            d.set_item(
                "kind",
                match c.kind {
                    ConstraintKind::Task => "task",
                    ConstraintKind::Measurement => "measurement",
                },
            )?;
            d.set_item(
                "target",
                match c.target {
                    Target::Value(_) => "value",
                    Target::Velocity(_) => "velocity",
                    Target::Range(..) => "range",
                },
            )?;
            d.set_item(
                "priority",
                match c.priority {
                    Priority::Hard => "hard",
                    Priority::Soft(_) => "soft",
                },
            )?;
            d.set_item("switched", c.enabled.is_some())?;
            with_origin(&d, &c.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The controller's rows (eq. 15) as a generated module names them
    /// (`TASK_ROW_NAMES`: the constraint rows with their file positions,
    /// then joint limit rows).
    #[getter]
    fn controller_rows(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.names(py, NameList::TaskRows)
    }

    /// The estimator's rows (eq. 20), `MEASUREMENT_ROW_NAMES`.
    #[getter]
    fn measurement_rows(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.names(py, NameList::MeasurementRows)
    }

    /// The names of the value slots `Controller.step_slots` takes, in
    /// order (`INPUT_VALUE_NAMES`: `q.<joint>`..., held joints, `dt`, then
    /// the inputs, `name.x/.y/.z` for a vector).
    #[getter]
    fn input_value_names(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.names(py, NameList::InputValues)
    }

    /// The switch names, in slot order (`SWITCH_NAMES`).
    #[getter]
    fn switch_names(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        self.names(py, NameList::Switches)
    }

    /// The monitors' names, in declaration order.
    #[getter]
    fn monitors(&self) -> Vec<String> {
        self.task.monitors.iter().map(|m| m.name.clone()).collect()
    }

    /// The named outputs (`output name = ..`; scalar components).
    #[getter]
    fn outputs(&self) -> Vec<String> {
        self.task.outputs.iter().map(|o| o.name.clone()).collect()
    }

    /// The phases, in declaration order: dicts with `name`, `settings`
    /// (dicts `name`, `value` (a float, or a bool for a switch), `after`
    /// (s into the phase, None: on entry)), `transitions` (dicts `when`
    /// (`{"monitor": name, "hold": s or None}` or `{"after": s}`) and
    /// `then` (`{"phase": name}`, `{"stop": None}` or `{"safe_stop":
    /// cause}`)), `file`, `line`, `column`.
    #[getter]
    fn phases<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for p in &self.task.deployment.phases {
            let d = PyDict::new(py);
            d.set_item("name", &p.name)?;
            let settings = PyList::empty(py);
            for s in &p.settings {
                let sd = PyDict::new(py);
                sd.set_item("name", &s.name)?;
                match s.value {
                    SettingValue::Value(v) => sd.set_item("value", v)?,
                    SettingValue::Switch(on) => sd.set_item("value", on)?,
                }
                sd.set_item("after", s.after)?;
                settings.append(sd)?;
            }
            d.set_item("settings", settings)?;
            let transitions = PyList::empty(py);
            for t in &p.transitions {
                let td = PyDict::new(py);
                let when = PyDict::new(py);
                match &t.when {
                    When::Monitor { name, hold } => {
                        when.set_item("monitor", name)?;
                        when.set_item("hold", *hold)?;
                    }
                    When::After(s) => when.set_item("after", *s)?,
                }
                td.set_item("when", when)?;
                let then = PyDict::new(py);
                match &t.then {
                    Then::Phase(n) => then.set_item("phase", n)?,
                    Then::Stop => then.set_item("stop", py.None())?,
                    Then::SafeStop(cause) => then.set_item("safe_stop", cause)?,
                }
                td.set_item("then", then)?;
                with_origin(&td, &t.origin)?;
                transitions.append(td)?;
            }
            d.set_item("transitions", transitions)?;
            with_origin(&d, &p.origin)?;
            l.append(d)?;
        }
        Ok(l)
    }

    /// The generated Rust module of the task, as `tfa_codegen::emit_task`
    /// (and a build script's `tfa_codegen::Config`) makes it: `source` is
    /// how the task file is named in the header (default: the file it was
    /// loaded from), `regularization` the solves' `mu`, `max_iter` the cap
    /// on active-set changes per solve, `regenerate` the header's line on
    /// how to regenerate it, `precision` the module's float type (`"f64"`,
    /// or `"f32"` for single-precision FPUs).
    #[pyo3(signature = (source = None, regularization = 1e-5, max_iter = 32, regenerate = None, precision = "f64"))]
    fn emit(
        &self,
        py: Python<'_>,
        source: Option<String>,
        regularization: f64,
        max_iter: u32,
        regenerate: Option<String>,
        precision: &str,
    ) -> PyResult<String> {
        py.detach(|| self.emit_text(source, regularization, max_iter, regenerate, precision))
    }

    /// As `emit`, written to the file `path` (created or replaced).
    #[pyo3(signature = (path, source = None, regularization = 1e-5, max_iter = 32, regenerate = None, precision = "f64"))]
    // One argument per Python keyword argument of `emit`, plus the path.
    #[allow(clippy::too_many_arguments)]
    fn write_rust(
        &self,
        py: Python<'_>,
        path: PathBuf,
        source: Option<String>,
        regularization: f64,
        max_iter: u32,
        regenerate: Option<String>,
        precision: &str,
    ) -> PyResult<()> {
        let code =
            py.detach(|| self.emit_text(source, regularization, max_iter, regenerate, precision))?;
        write(&path, &code)
    }

    /// The task's interpreted controller (states at their initial values,
    /// parameters and inputs at their defaults); `regularization` is the
    /// solves' `mu` (a generated module's is 1e-5).
    #[pyo3(signature = (regularization = 1e-5))]
    fn controller(&self, py: Python<'_>, regularization: f64) -> PyResult<PyController> {
        PyController::new(py, self.task.clone(), regularization)
    }

    fn __repr__(&self) -> String {
        format!(
            "<tfa.Task {:?}: {} joints, {} virtual, {} uncertain, {} inputs, {} params, {} constraints, {} phases>",
            self.task.name,
            self.task.joints.len(),
            self.task.virtuals.len(),
            self.task.uncertainties.len(),
            self.task.inputs.len(),
            self.task.params.len(),
            self.task.constraints.len(),
            self.task.deployment.phases.len()
        )
    }
}

fn write(path: &Path, code: &str) -> PyResult<()> {
    std::fs::write(path, code)
        .map_err(|e| PyOSError::new_err(format!("cannot write `{}`: {e}", path.display())))
}

fn joint_list<'py>(
    py: Python<'py>,
    joints: &[tfa_codegen::task::JointState],
) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for j in joints {
        let d = PyDict::new(py);
        d.set_item("name", &j.name)?;
        d.set_item("lower", j.lower)?;
        d.set_item("upper", j.upper)?;
        d.set_item("velocity", j.velocity)?;
        l.append(d)?;
    }
    Ok(l)
}
