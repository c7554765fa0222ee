//! The Rust builder API for tasks; the task language lowers onto it.

use std::collections::HashMap;

use super::error::TaskError;
use super::model::*;
use crate::expr::{Graph, Id, Node, SymId, SymbolKind};
use crate::geom::{Frame, Vector3};
use crate::kinematics::Kinematics;
use crate::urdf::Robot;

/// Builds a [`Task`] declaration by declaration.
///
/// Every declaration takes its [`Origin`] from the last [`TaskBuilder::at`]
/// (the task language sets it per statement; from Rust it may stay unset).
///
/// ```
/// use tfa_codegen::task::{Constraint, TaskBuilder, Target};
/// // A 1-dof force task (paper Fig. 1c): a spring of stiffness k between a
/// // controlled position x_c and an uncertain contact position x_u.
/// let mut b = TaskBuilder::new("force_1dof");
/// let k = b.param("k", 1000.0).unwrap();
/// let gain = b.param("K", 3.0).unwrap();
/// let l = b.param("L", 5.0).unwrap();
/// let f_d = b.input("f_d", 10.0).unwrap();
/// let f_m = b.input("f_m", 0.0).unwrap();
/// let x_c = b.virtual_state("x_c", 0.0, 1.0).unwrap();
/// let x_u = b.uncertainty("x_u", 0.0, None).unwrap();
/// let g = b.graph();
/// let d = g.sub(x_c, x_u);
/// let f = g.mul(k, d);
/// b.constraint(Constraint::task("force", f, Target::Value(f_d)).with_gain(gain)).unwrap();
/// b.constraint(Constraint::measurement("force_meas", f, f_m).with_gain(l)).unwrap();
/// let task = b.build().unwrap();
/// assert_eq!(task.constraints.len(), 2);
/// ```
#[derive(Debug)]
pub struct TaskBuilder {
    task: Task,
    names: HashMap<String, Origin>,
    origin: Origin,
    /// Disturbance models declared, resolved by [`TaskBuilder::build`]
    /// (they need the measurement rows): uncertainty index, model, origin.
    models: Vec<(usize, ModelSpec, Origin)>,
}

/// A disturbance model asked for (see [`TaskBuilder::disturbance_model`]
/// and [`DisturbanceModel`]); the gain `L` is found when the task is built.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum ModelSpec {
    /// [`DisturbanceModel::ConstantAcceleration`] with pole `p` (`None`:
    /// the measurement gain `L`).
    Acceleration {
        /// `p`, 1/s: a positive expression of parameters and constants.
        pole: Option<Id>,
    },
    /// [`DisturbanceModel::Periodic`] at angular frequency `omega`.
    Periodic {
        /// `omega`, rad/s: an expression of inputs, parameters and
        /// constants.
        omega: Id,
        /// As for [`ModelSpec::Acceleration`].
        pole: Option<Id>,
    },
}

impl TaskBuilder {
    /// An empty task called `name`.
    pub fn new(name: &str) -> Self {
        TaskBuilder {
            task: Task {
                name: name.to_owned(),
                graph: Graph::new(),
                robot: None,
                joints: Vec::new(),
                held_joints: Vec::new(),
                virtuals: Vec::new(),
                uncertainties: Vec::new(),
                inputs: Vec::new(),
                params: Vec::new(),
                constraints: Vec::new(),
                monitors: Vec::new(),
                outputs: Vec::new(),
                options: TaskOptions::default(),
                sources: Vec::new(),
                deployment: super::Deployment::default(),
            },
            names: HashMap::from([("t".to_owned(), Origin::default())]),
            origin: Origin::default(),
            models: Vec::new(),
        }
    }

    /// Sets the origin of the declarations that follow.
    pub fn at(&mut self, origin: Origin) -> &mut Self {
        self.origin = origin;
        self
    }

    /// The current origin.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// The expression graph, to build expressions in.
    pub fn graph(&mut self) -> &mut Graph {
        &mut self.task.graph
    }

    /// The task so far (declarations, graph), read-only.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Options of the dual problem (joint limit rows).
    pub fn options_mut(&mut self) -> &mut TaskOptions {
        &mut self.task.options
    }

    /// Records a file the task was read from (see [`Task::sources`]).
    pub fn add_source(&mut self, path: std::path::PathBuf) {
        if !self.task.sources.contains(&path) {
            self.task.sources.push(path);
        }
    }

    /// The time node `t`.
    pub fn time(&mut self) -> Id {
        self.task.graph.time()
    }

    fn claim(&mut self, name: &str) -> Result<(), TaskError> {
        if let Some(first) = self.names.get(name) {
            return Err(TaskError::Duplicate {
                name: name.to_owned(),
                first: first.clone(),
                origin: self.origin.clone(),
            });
        }
        self.names.insert(name.to_owned(), self.origin.clone());
        Ok(())
    }

    fn symbol(&mut self, name: &str, kind: SymbolKind, default: f64) -> Result<SymId, TaskError> {
        self.claim(name)?;
        self.task
            .graph
            .symbol(name, kind, Some(default))
            .map_err(|e| TaskError::Expr {
                source: e,
                origin: self.origin.clone(),
            })
    }

    /// Whether `name` is declared (any kind of declaration).
    pub fn is_declared(&self, name: &str) -> bool {
        self.names.contains_key(name)
    }

    /// Declares the task's robot: `robot` with link frames expressed in
    /// `base`, controlling the listed joints (all independent movable joints
    /// when `joints` is `None`). Joints not controlled become run-time
    /// inputs named like the joint.
    ///
    /// # Errors
    /// A second robot, an unknown base link or joint, a mimic or fixed joint
    /// asked to be controlled, or a name clash.
    pub fn robot(
        &mut self,
        name: &str,
        robot: Robot,
        base: &str,
        joints: Option<&[&str]>,
    ) -> Result<(), TaskError> {
        if let Some(r) = &self.task.robot {
            return Err(TaskError::SecondRobot {
                first: r.origin.clone(),
                origin: self.origin.clone(),
            });
        }
        self.claim(name)?;
        let base_idx = robot.link(base).ok_or_else(|| TaskError::UnknownLink {
            link: base.to_owned(),
            robot: robot.source().to_owned(),
            origin: self.origin.clone(),
        })?;
        let actuated = robot.actuated_joint_names();
        if let Some(list) = joints {
            for &j in list {
                if !actuated.contains(&j) {
                    return Err(TaskError::UnknownJoint {
                        joint: j.to_owned(),
                        robot: robot.source().to_owned(),
                        available: actuated.iter().map(|s| (*s).to_owned()).collect(),
                        origin: self.origin.clone(),
                    });
                }
            }
        }
        let controlled = joints.map_or(actuated.len(), <[&str]>::len);
        self.limit(
            self.task.virtuals.len() + controlled,
            MAX_STATES,
            "controllable states (controlled joints and virtual states)",
        )?;
        for j in &actuated {
            self.claim(j)?;
        }
        let kinematics =
            Kinematics::new(&mut self.task.graph, &robot).map_err(|e| TaskError::Expr {
                source: e,
                origin: self.origin.clone(),
            })?;
        for &(j, sym) in kinematics.joints() {
            let joint = &robot.joints()[j.index()];
            let limits = joint.limits;
            let state = JointState {
                name: joint.name.clone(),
                sym,
                joint: j,
                lower: limits.map_or(f64::NEG_INFINITY, |l| l.lower),
                upper: limits.map_or(f64::INFINITY, |l| l.upper),
                velocity: limits.map_or(f64::INFINITY, |l| l.velocity),
            };
            let controlled = joints.is_none_or(|list| list.contains(&joint.name.as_str()));
            if controlled {
                self.task.joints.push(state);
            } else {
                self.task.held_joints.push(state);
            }
        }
        self.task.robot = Some(TaskRobot {
            name: name.to_owned(),
            robot,
            kinematics,
            base: base_idx,
            origin: self.origin.clone(),
        });
        Ok(())
    }

    fn robot_ref(&self) -> Result<&TaskRobot, TaskError> {
        self.task.robot.as_ref().ok_or_else(|| TaskError::NoRobot {
            origin: self.origin.clone(),
        })
    }

    fn link_idx(&self, link: &str) -> Result<crate::urdf::LinkIdx, TaskError> {
        let r = self.robot_ref()?;
        r.robot.link(link).ok_or_else(|| TaskError::UnknownLink {
            link: link.to_owned(),
            robot: r.robot.source().to_owned(),
            origin: self.origin.clone(),
        })
    }

    /// The pose of URDF link `link` in the robot's base link.
    ///
    /// # Errors
    /// No robot, or an unknown link.
    pub fn link(&mut self, link: &str) -> Result<Frame, TaskError> {
        let base = self.robot_ref()?.base;
        let of = self.link_idx(link)?;
        self.frame_between(of, base)
    }

    /// The pose of URDF link `link` expressed in link `base`.
    ///
    /// # Errors
    /// No robot, or an unknown link.
    pub fn link_in(&mut self, link: &str, base: &str) -> Result<Frame, TaskError> {
        let of = self.link_idx(link)?;
        let base = self.link_idx(base)?;
        self.frame_between(of, base)
    }

    fn frame_between(
        &mut self,
        of: crate::urdf::LinkIdx,
        base: crate::urdf::LinkIdx,
    ) -> Result<Frame, TaskError> {
        let Some(r) = self.task.robot.as_ref() else {
            return Err(TaskError::NoRobot {
                origin: self.origin.clone(),
            });
        };
        Ok(r.kinematics.frame(&mut self.task.graph, of, base))
    }

    /// A named parameter with a default the caller may override at run
    /// time.
    ///
    /// # Errors
    /// A name clash or a non-finite default.
    pub fn param(&mut self, name: &str, default: f64) -> Result<Id, TaskError> {
        self.finite(name, default)?;
        let sym = self.symbol(name, SymbolKind::Parameter, default)?;
        self.task.params.push(ParamDecl {
            name: name.to_owned(),
            sym,
            default,
            origin: self.origin.clone(),
        });
        Ok(self.task.graph.sym(sym))
    }

    /// A scalar run-time input (a measured signal or a set-point).
    ///
    /// # Errors
    /// A name clash or a non-finite default.
    pub fn input(&mut self, name: &str, default: f64) -> Result<Id, TaskError> {
        self.input_of(name, InputKind::Scalar, default)
    }

    /// An on/off switch input (default off unless `default`).
    ///
    /// # Errors
    /// A name clash.
    pub fn switch(&mut self, name: &str, default: bool) -> Result<Id, TaskError> {
        self.input_of(name, InputKind::Switch, if default { 1.0 } else { 0.0 })
    }

    fn input_of(&mut self, name: &str, kind: InputKind, default: f64) -> Result<Id, TaskError> {
        self.finite(name, default)?;
        let sym = self.symbol(name, SymbolKind::Input, default)?;
        self.task.inputs.push(InputDecl {
            name: name.to_owned(),
            kind,
            syms: vec![sym],
            default: vec![default],
            origin: self.origin.clone(),
        });
        Ok(self.task.graph.sym(sym))
    }

    /// A 3-vector run-time input (for instance a measured force); its
    /// components are the symbols `name.x`, `name.y`, `name.z`.
    ///
    /// # Errors
    /// A name clash or a non-finite default.
    pub fn input_vector(&mut self, name: &str, default: [f64; 3]) -> Result<Vector3, TaskError> {
        for d in default {
            self.finite(name, d)?;
        }
        self.claim(name)?;
        let mut syms = Vec::with_capacity(3);
        for (c, d) in ["x", "y", "z"].iter().zip(default) {
            syms.push(self.symbol(&format!("{name}.{c}"), SymbolKind::Input, d)?);
        }
        let ids = [0, 1, 2].map(|k| self.task.graph.sym(syms[k]));
        self.task.inputs.push(InputDecl {
            name: name.to_owned(),
            kind: InputKind::Vector,
            syms,
            default: default.to_vec(),
            origin: self.origin.clone(),
        });
        Ok(Vector3(ids))
    }

    /// A virtual state with initial value `init` and regularization weight
    /// `weight` (eTaSL's feature-variable weight; 1 is a joint's).
    ///
    /// # Errors
    /// A name clash, a non-finite value or a negative weight.
    pub fn virtual_state(&mut self, name: &str, init: f64, weight: f64) -> Result<Id, TaskError> {
        self.finite(name, init)?;
        self.weight(name, weight)?;
        self.limit(
            self.task.virtuals.len() + self.task.joints.len() + 1,
            MAX_STATES,
            "controllable states (controlled joints and virtual states)",
        )?;
        let sym = self.symbol(name, SymbolKind::Virtual, init)?;
        self.task.virtuals.push(VirtualState {
            name: name.to_owned(),
            sym,
            init,
            weight,
            origin: self.origin.clone(),
        });
        Ok(self.task.graph.sym(sym))
    }

    /// An uncontrollable state (geometric uncertainty) with initial estimate
    /// `init`. `reject` is a switch (from [`TaskBuilder::switch`]) that turns
    /// rejection of its disturbance on or off at run time; `None`: always
    /// rejected.
    ///
    /// # Errors
    /// A name clash, a non-finite value, or a `reject` that is not a switch.
    pub fn uncertainty(
        &mut self,
        name: &str,
        init: f64,
        reject: Option<Id>,
    ) -> Result<Id, TaskError> {
        self.finite(name, init)?;
        let reject = match reject {
            None => None,
            Some(id) => Some(self.switch_symbol(id, "reject", name)?),
        };
        self.limit(
            self.task.uncertainties.len() + 1,
            MAX_STATES,
            "uncontrollable states",
        )?;
        let sym = self.symbol(name, SymbolKind::Uncontrollable, init)?;
        self.task.uncertainties.push(Uncertainty {
            name: name.to_owned(),
            sym,
            init,
            weight: 1.0,
            reject,
            model: DisturbanceModel::ConstantVelocity,
            origin: self.origin.clone(),
        });
        Ok(self.task.graph.sym(sym))
    }

    /// Gives uncertainty `name` a disturbance model other than the paper's
    /// constant velocity (see [`DisturbanceModel`]). Its gain `L` is the
    /// gain of the measurement rows that depend on it, found by
    /// [`TaskBuilder::build`].
    ///
    /// # Errors
    /// An unknown uncertainty, a second model for it, a pole that is not
    /// a positive constant or an expression of parameters, or a frequency
    /// that depends on a state.
    pub fn disturbance_model(&mut self, name: &str, spec: ModelSpec) -> Result<(), TaskError> {
        let Some(k) = self.task.uncertainties.iter().position(|u| u.name == name) else {
            return Err(TaskError::Model {
                uncertainty: name.to_owned(),
                what: "is not an uncontrollable state".into(),
                origin: self.origin.clone(),
            });
        };
        if self.models.iter().any(|(j, _, _)| *j == k) {
            return Err(TaskError::Model {
                uncertainty: name.to_owned(),
                what: "already has a model".into(),
                origin: self.origin.clone(),
            });
        }
        let (pole, omega) = match spec {
            ModelSpec::Acceleration { pole } => (pole, None),
            ModelSpec::Periodic { omega, pole } => (pole, Some(omega)),
        };
        if let Some(p) = pole {
            self.check_gain(name, p, "pole")
                .map_err(|e| self.model_error(name, e))?;
        }
        if let Some(w) = omega {
            let g = &self.task.graph;
            let state = g.cone(&[w]).into_iter().find_map(|n| match g.node(n) {
                Node::Sym(s)
                    if !matches!(
                        g.symbol_info(*s).kind,
                        SymbolKind::Parameter | SymbolKind::Input
                    ) =>
                {
                    Some(g.symbol_info(*s).name.clone())
                }
                _ => None,
            });
            if let Some(sym) = state {
                return Err(TaskError::Model {
                    uncertainty: name.to_owned(),
                    what: format!(
                        "has a frequency that depends on `{sym}`; it may depend on inputs, parameters and constants only"
                    ),
                    origin: self.origin.clone(),
                });
            }
            if let Some(v) = g.as_const(w)
                && !v.is_finite()
            {
                return Err(TaskError::Model {
                    uncertainty: name.to_owned(),
                    what: format!("has a non-finite frequency {v}"),
                    origin: self.origin.clone(),
                });
            }
        }
        self.models.push((k, spec, self.origin.clone()));
        Ok(())
    }

    /// A [`TaskError::Model`] from the gain check of a model's pole.
    fn model_error(&self, name: &str, e: TaskError) -> TaskError {
        let what = match e {
            TaskError::InvalidGain { value, .. } => {
                format!("has a pole {value}; it must be positive and finite")
            }
            TaskError::GainNotParametric { symbol, .. } => format!(
                "has a pole that depends on `{symbol}`; it may depend on parameters and constants only"
            ),
            other => other.to_string(),
        };
        TaskError::Model {
            uncertainty: name.to_owned(),
            what,
            origin: self.origin.clone(),
        }
    }

    fn switch_symbol(&self, id: Id, option: &'static str, of: &str) -> Result<SymId, TaskError> {
        if let Node::Sym(s) = *self.task.graph.node(id)
            && self
                .task
                .inputs
                .iter()
                .any(|i| i.kind == InputKind::Switch && i.syms == [s])
        {
            return Ok(s);
        }
        Err(TaskError::NotASwitch {
            option,
            what: of.to_owned(),
            origin: self.origin.clone(),
        })
    }

    /// [`TaskError::TooLarge`] if `count` exceeds `limit`.
    fn limit(&self, count: usize, limit: usize, what: &'static str) -> Result<(), TaskError> {
        if count > limit {
            return Err(TaskError::TooLarge {
                what,
                limit,
                origin: self.origin.clone(),
            });
        }
        Ok(())
    }

    fn finite(&self, name: &str, v: f64) -> Result<(), TaskError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(TaskError::NonFinite {
                name: name.to_owned(),
                value: v,
                origin: self.origin.clone(),
            })
        }
    }

    fn weight(&self, name: &str, w: f64) -> Result<(), TaskError> {
        self.finite(name, w)?;
        if w < 0.0 {
            return Err(TaskError::NegativeWeight {
                name: name.to_owned(),
                value: w,
                origin: self.origin.clone(),
            });
        }
        Ok(())
    }

    /// A gain or soft weight: a positive, finite constant, or an
    /// expression of parameters and constants (checked when they are set).
    fn check_gain(&self, constraint: &str, node: Id, what: &'static str) -> Result<(), TaskError> {
        let g = &self.task.graph;
        if let Some(value) = g.as_const(node) {
            if valid_gain(value) {
                return Ok(());
            }
            return Err(TaskError::InvalidGain {
                constraint: constraint.to_owned(),
                what,
                value,
                origin: self.origin.clone(),
            });
        }
        let other = g.cone(&[node]).into_iter().find_map(|n| match g.node(n) {
            Node::Sym(s) if g.symbol_info(*s).kind != SymbolKind::Parameter => Some(*s),
            _ => None,
        });
        match other {
            Some(s) => Err(TaskError::GainNotParametric {
                constraint: constraint.to_owned(),
                what,
                symbol: g.symbol_info(s).name.clone(),
                origin: self.origin.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Adds a constraint row (see [`Constraint::task`] and friends).
    ///
    /// # Errors
    /// A name clash, a missing gain on a position-level or range row, a
    /// gain on a velocity-level row, a gain or soft weight that is not a
    /// positive finite constant or an expression of parameters, or an
    /// `enabled` that is not a switch.
    pub fn constraint(&mut self, spec: ConstraintSpec) -> Result<(), TaskError> {
        let c = spec.0;
        if let Some(sw) = c.enabled {
            self.switch_symbol(sw, "enable", &c.name)?;
        }
        let needs_gain = !matches!(c.target, Target::Velocity(_));
        if needs_gain && c.gain.is_none() {
            return Err(TaskError::MissingGain {
                constraint: c.name,
                origin: self.origin.clone(),
            });
        }
        if !needs_gain && c.gain.is_some() {
            return Err(TaskError::GainOnVelocity {
                constraint: c.name,
                origin: self.origin.clone(),
            });
        }
        let soft = match c.priority {
            Priority::Soft(w) => Some(w),
            Priority::Hard => None,
        };
        for (node, what) in c
            .gain
            .map(|k| (k, "gain"))
            .into_iter()
            .chain(soft.map(|w| (w, "soft weight")))
        {
            self.check_gain(&c.name, node, what)?;
        }
        if c.kind == ConstraintKind::Measurement && !matches!(c.target, Target::Value(_)) {
            return Err(TaskError::MeasurementTarget {
                constraint: c.name,
                origin: self.origin.clone(),
            });
        }
        let same_side = self.task.constraints.iter().filter(|o| o.kind == c.kind);
        let (rows, soft) = same_side.fold((1, usize::from(soft.is_some())), |(r, s), o| {
            (
                r + 1,
                s + usize::from(matches!(o.priority, Priority::Soft(_))),
            )
        });
        let (rows_what, soft_what) = match c.kind {
            ConstraintKind::Task => ("task constraint rows", "soft task constraint rows"),
            ConstraintKind::Measurement => (
                "measurement constraint rows",
                "soft measurement constraint rows",
            ),
        };
        self.limit(rows, MAX_ROWS, rows_what)?;
        self.limit(soft, MAX_SOFT_ROWS, soft_what)?;
        self.claim(&c.name)?;
        self.task.constraints.push(Constraint {
            origin: self.origin.clone(),
            ..c
        });
        Ok(())
    }

    /// A monitor that raises event `name` while `value > 0`.
    ///
    /// # Errors
    /// A name clash.
    pub fn monitor(&mut self, name: &str, value: Id) -> Result<(), TaskError> {
        self.claim(name)?;
        self.task.monitors.push(Monitor {
            name: name.to_owned(),
            value,
            origin: self.origin.clone(),
        });
        Ok(())
    }

    /// A named output `name` (one value: scalar) or `name.x`, `name.y`,
    /// `name.z` (three values: a vector), reported by every tick.
    ///
    /// # Errors
    /// A name clash, or a number of values other than 1 or 3.
    pub fn output(&mut self, name: &str, values: &[Id]) -> Result<(), TaskError> {
        let names: Vec<String> = match values.len() {
            1 => vec![name.to_owned()],
            3 => ["x", "y", "z"]
                .iter()
                .map(|c| format!("{name}.{c}"))
                .collect(),
            n => {
                return Err(TaskError::OutputShape {
                    output: name.to_owned(),
                    values: n,
                    origin: self.origin.clone(),
                });
            }
        };
        self.limit(
            self.task.outputs.len() + values.len(),
            MAX_ROWS,
            "output values",
        )?;
        self.claim(name)?;
        for (n, v) in names.into_iter().zip(values) {
            self.task.outputs.push(NamedOutput {
                name: n,
                value: *v,
                origin: self.origin.clone(),
            });
        }
        Ok(())
    }

    /// Validates and returns the task.
    ///
    /// # Errors
    /// A constraint whose expression uses a symbol not declared through
    /// this builder, a task row that does not depend on any controllable
    /// state, or a measurement row that does not depend on any uncertainty.
    pub fn build(self) -> Result<Task, TaskError> {
        let mut task = self.task;
        resolve_models(&mut task, &self.models)?;
        let g = &task.graph;
        let declared = |s: SymId| {
            let name = &g.symbol_info(s).name;
            s == g.time_symbol()
                || task
                    .joints
                    .iter()
                    .chain(&task.held_joints)
                    .any(|j| j.sym == s)
                || task.virtuals.iter().any(|v| v.sym == s)
                || task.uncertainties.iter().any(|u| u.sym == s)
                || task.inputs.iter().any(|i| i.syms.contains(&s))
                || task.params.iter().any(|p| &p.name == name && p.sym == s)
        };
        for c in &task.constraints {
            let mut roots = vec![c.expr];
            roots.extend(c.meas);
            roots.extend(c.gain);
            roots.extend(c.enabled);
            match c.target {
                Target::Value(v) | Target::Velocity(v) => roots.push(v),
                Target::Range(lo, hi) => roots.extend(lo.into_iter().chain(hi)),
            }
            if let Priority::Soft(w) = c.priority {
                roots.push(w);
            }
            if let Some(s) = g.symbols_of(&roots).into_iter().find(|&s| !declared(s)) {
                return Err(TaskError::Undeclared {
                    symbol: g.symbol_info(s).name.clone(),
                    constraint: c.name.clone(),
                    origin: c.origin.clone(),
                });
            }
            // The row is derived from its whole error: the target (or a
            // bound) may carry the dependence on the states. A velocity
            // target is a rate and does not.
            let mut error_of = vec![c.expr];
            match c.target {
                Target::Value(v) => error_of.push(v),
                Target::Range(lo, hi) => error_of.extend(lo.into_iter().chain(hi)),
                Target::Velocity(_) => {}
            }
            let model = g.symbols_of(&error_of);
            let kind_in = |k: SymbolKind| model.iter().any(|&s| g.symbol_info(s).kind == k);
            let ok = match c.kind {
                ConstraintKind::Task => {
                    let controlled = |s: &SymId| {
                        task.joints.iter().any(|j| j.sym == *s)
                            || task.virtuals.iter().any(|v| v.sym == *s)
                    };
                    model.iter().any(controlled)
                }
                ConstraintKind::Measurement => kind_in(SymbolKind::Uncontrollable),
            };
            if !ok {
                return Err(TaskError::NoDependence {
                    constraint: c.name.clone(),
                    kind: c.kind,
                    origin: c.origin.clone(),
                });
            }
        }
        for o in &task.outputs {
            if let Some(s) = g.symbols_of(&[o.value]).into_iter().find(|&s| !declared(s)) {
                return Err(TaskError::Undeclared {
                    symbol: g.symbol_info(s).name.clone(),
                    constraint: o.name.clone(),
                    origin: o.origin.clone(),
                });
            }
        }
        Ok(task)
    }
}

/// Sets each declared model's gain `L`: the gain of the measurement rows
/// whose error depends on the uncertainty (one gain for all of them).
fn resolve_models(task: &mut Task, models: &[(usize, ModelSpec, Origin)]) -> Result<(), TaskError> {
    for (k, spec, origin) in models {
        let u = &task.uncertainties[*k];
        let g = &task.graph;
        let mut gains: Vec<(Id, &str)> = Vec::new();
        for c in &task.constraints {
            if c.kind != ConstraintKind::Measurement {
                continue;
            }
            let mut of = vec![c.expr];
            if let Target::Value(v) = c.target {
                of.push(v);
            }
            let depends = g
                .cone(&of)
                .into_iter()
                .any(|n| matches!(g.node(n), Node::Sym(s) if *s == u.sym));
            if let (true, Some(l)) = (depends, c.gain)
                && !gains.iter().any(|(id, _)| *id == l)
            {
                gains.push((l, &c.name));
            }
        }
        let gain = match gains.as_slice() {
            [(l, _)] => *l,
            [] => {
                return Err(TaskError::Model {
                    uncertainty: u.name.clone(),
                    what: format!(
                        "has model `{}` but no measurement depends on it",
                        model_keyword(spec)
                    ),
                    origin: origin.clone(),
                });
            }
            more => {
                let rows: Vec<String> = more.iter().map(|(_, n)| format!("`{n}`")).collect();
                return Err(TaskError::Model {
                    uncertainty: u.name.clone(),
                    what: format!(
                        "has model `{}`, whose gains follow from one measurement gain `L`, but the measurements that depend on it have different gains ({}); give them one `L`",
                        model_keyword(spec),
                        rows.join(", ")
                    ),
                    origin: origin.clone(),
                });
            }
        };
        let model = match *spec {
            ModelSpec::Acceleration { pole } => DisturbanceModel::ConstantAcceleration {
                gain,
                pole: pole.unwrap_or(gain),
            },
            ModelSpec::Periodic { omega, pole } => DisturbanceModel::Periodic {
                gain,
                pole: pole.unwrap_or(gain),
                omega,
            },
        };
        task.uncertainties[*k].model = model;
    }
    Ok(())
}

fn model_keyword(spec: &ModelSpec) -> &'static str {
    match spec {
        ModelSpec::Acceleration { .. } => "acceleration",
        ModelSpec::Periodic { .. } => "periodic",
    }
}

/// A constraint being specified; add it with [`TaskBuilder::constraint`].
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintSpec(pub Constraint);

impl Constraint {
    fn spec(name: &str, kind: ConstraintKind, expr: Id, target: Target) -> ConstraintSpec {
        ConstraintSpec(Constraint {
            name: name.to_owned(),
            kind,
            expr,
            meas: None,
            target,
            gain: None,
            priority: Priority::Hard,
            enabled: None,
            origin: Origin::default(),
        })
    }

    /// A task constraint on `expr` (position level with a gain, velocity
    /// level, or a range, by `target`).
    pub fn task(name: &str, expr: Id, target: Target) -> ConstraintSpec {
        Self::spec(name, ConstraintKind::Task, expr, target)
    }

    /// A measurement constraint `zhat -> z_m` (give the gain `L` with
    /// [`ConstraintSpec::with_gain`]).
    pub fn measurement(name: &str, zhat: Id, z_m: Id) -> ConstraintSpec {
        Self::spec(name, ConstraintKind::Measurement, zhat, Target::Value(z_m))
    }
}

impl ConstraintSpec {
    /// Gain `K` (task) or `L` (measurement), in 1/s.
    pub fn with_gain(mut self, gain: Id) -> Self {
        self.0.gain = Some(gain);
        self
    }

    /// The measured value standing in for the model in the error (eTaSL's
    /// `meas`): Jacobian from the model, error value from `meas`.
    pub fn with_meas(mut self, meas: Id) -> Self {
        self.0.meas = Some(meas);
        self
    }

    /// Makes the row soft with weight `weight`.
    pub fn soft(mut self, weight: Id) -> Self {
        self.0.priority = Priority::Soft(weight);
        self
    }

    /// Makes the row hard (the default).
    pub fn hard(mut self) -> Self {
        self.0.priority = Priority::Hard;
        self
    }

    /// Makes the row take part in its solve only while `switch` (a switch
    /// input from [`TaskBuilder::switch`]) is on; while it is off the row
    /// is still evaluated (its error is reported) but has no sides.
    pub fn enabled_by(mut self, switch: Id) -> Self {
        self.0.enabled = Some(switch);
        self
    }
}
