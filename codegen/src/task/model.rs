//! The validated task: declarations and constraints over one expression
//! graph. Built by [`TaskBuilder`](super::TaskBuilder), from Rust or from a
//! task file.

use crate::expr::{Graph, Id, SymId, SymbolKind};
use crate::kinematics::Kinematics;
use crate::urdf::{JointIdx, Robot};

/// Where a declaration came from, for messages: a task file position, or
/// nothing for declarations made from Rust.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Origin {
    /// The file (as given to the parser), empty when built from Rust.
    pub file: String,
    /// 1-based line; 0 when unknown.
    pub line: usize,
    /// 1-based column; 0 when unknown.
    pub column: usize,
}

impl Origin {
    /// A file position.
    pub fn new(file: impl Into<String>, line: usize, column: usize) -> Self {
        Origin {
            file: file.into(),
            line,
            column,
        }
    }

    /// Whether a position is known.
    pub fn is_known(&self) -> bool {
        !self.file.is_empty()
    }
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_known() {
            write!(f, "{}:{}:{}", self.file, self.line, self.column)
        } else {
            f.write_str("<builder>")
        }
    }
}

/// The robot of a task.
#[derive(Clone, Debug)]
pub struct TaskRobot {
    /// The name the task gave it.
    pub name: String,
    /// The validated URDF.
    pub robot: Robot,
    /// Symbolic link frames.
    pub kinematics: Kinematics,
    /// The link every `link` frame is expressed in by default.
    pub base: crate::urdf::LinkIdx,
    /// Where it was declared.
    pub origin: Origin,
}

/// A controlled robot joint: a component of `x_q`, with its URDF limits.
#[derive(Clone, Debug, PartialEq)]
pub struct JointState {
    /// URDF joint name (also the symbol's name).
    pub name: String,
    /// The symbol.
    pub sym: SymId,
    /// The URDF joint.
    pub joint: JointIdx,
    /// Lower position limit (`-inf` for none).
    pub lower: f64,
    /// Upper position limit (`+inf` for none).
    pub upper: f64,
    /// Velocity limit (`+inf` for none).
    pub velocity: f64,
}

/// A virtual state `x_v` (integrated by the controller, eq. 3).
#[derive(Clone, Debug, PartialEq)]
pub struct VirtualState {
    /// Name (also the symbol's name).
    pub name: String,
    /// The symbol.
    pub sym: SymId,
    /// Initial value.
    pub init: f64,
    /// Weight `w_j` of its velocity in the regularization `mu w_j u_j^2`.
    pub weight: f64,
    /// Where it was declared.
    pub origin: Origin,
}

/// An uncontrollable state `x_u` (a geometric uncertainty, estimated).
#[derive(Clone, Debug, PartialEq)]
pub struct Uncertainty {
    /// Name (also the symbol's name).
    pub name: String,
    /// The symbol (its value is the estimate `xhat_u`).
    pub sym: SymId,
    /// Initial estimate.
    pub init: f64,
    /// Weight of its rate in the estimator's regularization.
    pub weight: f64,
    /// The switch input that turns rejection of its disturbance on (value
    /// >= 0.5) or off at run time; `None`: always rejected.
    pub reject: Option<SymId>,
    /// How the estimator models its motion (default: the paper's constant
    /// velocity).
    pub model: DisturbanceModel,
    /// Where it was declared.
    pub origin: Origin,
}

/// How the estimator models an uncertainty's motion (`model = ..` of an
/// `uncontrollable`; the derivation is in `docs/models.md`).
///
/// With the estimator's solution `delta` (eq. 20, the correction) and the
/// model's rate `v` and its derivative `a` (two states the estimator
/// carries), the estimate moves at `xhat_u_dot = c0 delta + v` and
///
/// ```text
/// v' = a + k1 delta,   a' = k2 delta - omega^2 v
/// ```
///
/// with `c0 = 3 p / L`, `k1 = (3 p^2 - omega^2) / L`, `k2 = (p^3 - 3 p
/// omega^2) / L`: for one measurement row of gain `L`, the estimation
/// error then decays with a triple pole at `-p`, and a disturbance that
/// the model describes (a constant acceleration; a sinusoid of angular
/// frequency `omega`) is tracked without a steady-state error in the rate.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum DisturbanceModel {
    /// The paper's model (eq. 16): `xhat_u_dot = delta`, no extra state.
    ConstantVelocity,
    /// A constant acceleration (`omega = 0`).
    ConstantAcceleration {
        /// `L`: the gain of the measurement rows that correct the
        /// uncertainty.
        gain: Id,
        /// `p`, 1/s (default: `L`).
        pole: Id,
    },
    /// A sinusoid of a given angular frequency (and a constant offset).
    Periodic {
        /// `L`, as for [`DisturbanceModel::ConstantAcceleration`].
        gain: Id,
        /// `p`, 1/s (default: `L`).
        pole: Id,
        /// `omega`, rad/s: an expression of inputs, parameters and
        /// constants.
        omega: Id,
    },
}

impl DisturbanceModel {
    /// Whether the estimator carries states for it (every model but the
    /// paper's).
    pub fn has_state(&self) -> bool {
        !matches!(self, DisturbanceModel::ConstantVelocity)
    }

    /// Its name in the task language.
    pub fn keyword(&self) -> &'static str {
        match self {
            DisturbanceModel::ConstantVelocity => "velocity",
            DisturbanceModel::ConstantAcceleration { .. } => "acceleration",
            DisturbanceModel::Periodic { .. } => "periodic",
        }
    }
}

/// What kind of run-time input a declaration is.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A scalar signal or set-point.
    Scalar,
    /// A 3-vector signal (three scalar symbols `name.x`, `name.y`, `name.z`).
    Vector,
    /// An on/off switch (0 or 1).
    Switch,
}

/// A run-time input: a measured signal, a set-point or a switch.
#[derive(Clone, Debug, PartialEq)]
pub struct InputDecl {
    /// Name as declared.
    pub name: String,
    /// Kind.
    pub kind: InputKind,
    /// One symbol (scalar, switch) or three (vector).
    pub syms: Vec<SymId>,
    /// Default value per symbol.
    pub default: Vec<f64>,
    /// Where it was declared.
    pub origin: Origin,
}

/// A named parameter: a constant with a default the caller may override at
/// run time.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDecl {
    /// Name (also the symbol's name).
    pub name: String,
    /// The symbol.
    pub sym: SymId,
    /// Default value.
    pub default: f64,
    /// Where it was declared.
    pub origin: Origin,
}

/// Hard rows hold exactly; soft rows are weighted least squares.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Priority {
    /// Holds exactly (an equality or inequality of the QP).
    Hard,
    /// Weighted slack: `weight` (a node, so it may be a parameter).
    Soft(Id),
}

/// Which side of the dual problem a constraint belongs to.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum ConstraintKind {
    /// A task constraint on `y = g(x, t)`: a controller row (eq. 15).
    Task,
    /// A measurement constraint `zhat -> z_m`: an estimator row (eq. 20).
    Measurement,
}

/// The desired behaviour of a constraint's expression.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum Target {
    /// `y -> y_d` with gain `K` (eq. 8); `y_d` may depend on time and inputs.
    /// For a measurement constraint, `y_d` is the measured value `z_m`.
    Value(Id),
    /// `y ->vel ydot_d`: velocity level (eq. 9-11), no gain.
    Velocity(Id),
    /// `lower <= y <= upper` with gain `K`: the distance to a violated side
    /// decays at least as `exp(-K t)`. `None` is an open side.
    Range(Option<Id>, Option<Id>),
}

/// One scalar constraint row.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// Name, unique in the task (vector constraints get `name.x` ...).
    pub name: String,
    /// Task or measurement.
    pub kind: ConstraintKind,
    /// The model expression `y` (its Jacobians define the row).
    pub expr: Id,
    /// The measured value standing in for `y` in the error (eTaSL's `meas`):
    /// the row's error is `meas - y_d`, its Jacobian still that of `expr`.
    pub meas: Option<Id>,
    /// Desired behaviour.
    pub target: Target,
    /// Gain `K` or `L` (1/s); `None` only for velocity targets.
    pub gain: Option<Id>,
    /// Hard or soft.
    pub priority: Priority,
    /// The switch input (its node) that enables the row: while it is off
    /// the row has no sides (it takes no part in its solve, its error is
    /// still reported). `None`: always enabled.
    pub enabled: Option<Id>,
    /// Where it was declared.
    pub origin: Origin,
}

/// A named value the task reports every tick (`output name = expr`; a
/// vector output is three of these, `name.x`, `name.y`, `name.z`): what a
/// deployed run logs beside the rows. It takes no part in either solve.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedOutput {
    /// The output's name.
    pub name: String,
    /// Its value.
    pub value: Id,
    /// Where it was declared.
    pub origin: Origin,
}

/// A monitor: raises the named event while `value > 0`.
#[derive(Clone, Debug, PartialEq)]
pub struct Monitor {
    /// The event's name.
    pub name: String,
    /// Fires when positive (for `a > b` this is `a - b`).
    pub value: Id,
    /// Where it was declared.
    pub origin: Origin,
}

/// A gain (`K`, `L`) or soft weight that depends on parameters: it must
/// stay positive and finite for every parameter value set at run time
/// (the interpreter's `set_param`, the generated `Params::check`).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamCheck {
    /// The value that must be positive and finite.
    pub node: Id,
    /// What it is, for messages: ``the gain `K` of `g1` ``.
    pub what: String,
    /// The first row using it.
    pub constraint: String,
    /// The parameters it depends on, in declaration order (non-empty).
    pub params: Vec<SymId>,
}

/// Most controllable states (controlled joints and virtual states) of a
/// task, and most uncontrollable states: the solves are dense, so their
/// cost grows with the cube of the size.
pub const MAX_STATES: usize = 256;

/// Most constraint rows per side (task rows; measurement rows), a vector
/// constraint counting three.
pub const MAX_ROWS: usize = 1024;

/// Most soft rows per side: each adds an unknown (its slack) to the
/// interpreter's QP.
pub const MAX_SOFT_ROWS: usize = 256;

/// Whether gain and weight values are valid: positive and finite.
pub fn valid_gain(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Options of the dual problem that are not constraints.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskOptions {
    /// Gain of the automatic joint position limit rows (1/s).
    pub joint_limit_gain: f64,
    /// Fraction of each URDF velocity limit used as the bound on `u_q`.
    pub velocity_limit_scale: f64,
    /// Whether joint position and velocity limits from the URDF are added.
    pub joint_limits: bool,
    /// What a tick does when the hard rows cannot all hold.
    pub on_infeasible: OnInfeasible,
}

impl Default for TaskOptions {
    fn default() -> Self {
        TaskOptions {
            joint_limit_gain: 1.0,
            velocity_limit_scale: 1.0,
            joint_limits: true,
            on_infeasible: OnInfeasible::Error,
        }
    }
}

/// The policy for a solve whose hard rows cannot all hold
/// (`options on_infeasible = relax | error`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Default)]
pub enum OnInfeasible {
    /// The tick fails with `Error::Infeasible` naming the row the
    /// least-violation compromise violates most; the state is unchanged
    /// (a deployed run stops the robot).
    #[default]
    Error,
    /// The tick goes on with the least-violation compromise: the task's
    /// hard rows are violated as little as possible (least squares on rows
    /// divided by `‖a_i‖∞`), the joint position limits and velocity bounds
    /// still hold exactly, and the outputs flag the rows that do not hold
    /// (`relaxed_task_rows`, `relaxed_measurement_rows`). If even the
    /// limits cannot hold, the tick fails as with `Error`.
    Relax,
}

/// A complete, validated task.
#[derive(Clone, Debug)]
pub struct Task {
    /// Name (the task file's stem, or as given to the builder).
    pub name: String,
    /// The expression graph every node lives in.
    pub graph: Graph,
    /// The robot, if the task has one.
    pub robot: Option<TaskRobot>,
    /// Controlled joints `x_q`, in URDF order.
    pub joints: Vec<JointState>,
    /// Robot joints that are not controlled: their positions are run-time
    /// inputs named like the joint.
    pub held_joints: Vec<JointState>,
    /// Virtual states `x_v`.
    pub virtuals: Vec<VirtualState>,
    /// Uncontrollable states `x_u`.
    pub uncertainties: Vec<Uncertainty>,
    /// Run-time inputs.
    pub inputs: Vec<InputDecl>,
    /// Named parameters.
    pub params: Vec<ParamDecl>,
    /// Constraint rows, in declaration order.
    pub constraints: Vec<Constraint>,
    /// Monitors.
    pub monitors: Vec<Monitor>,
    /// Named outputs, scalar components in declaration order.
    pub outputs: Vec<NamedOutput>,
    /// Options of the dual problem.
    pub options: TaskOptions,
    /// Every file the task was read from (task file, includes, URDFs), for
    /// build scripts' `rerun-if-changed`; empty when built from Rust.
    pub sources: Vec<std::path::PathBuf>,
    /// Sensors, input bindings, phases and monitor actions (what the
    /// deploy loop needs); empty when built from Rust.
    pub deployment: super::Deployment,
}

impl Task {
    /// Symbols of the controllable states `x_c = [x_q; x_v]`, in order.
    pub fn controllable_symbols(&self) -> Vec<SymId> {
        self.joints
            .iter()
            .map(|j| j.sym)
            .chain(self.virtuals.iter().map(|v| v.sym))
            .collect()
    }

    /// Symbols of the uncontrollable states `x_u`, in order.
    pub fn uncontrollable_symbols(&self) -> Vec<SymId> {
        self.uncertainties.iter().map(|u| u.sym).collect()
    }

    /// The input declaration called `name`.
    pub fn input(&self, name: &str) -> Option<&InputDecl> {
        self.inputs.iter().find(|i| i.name == name)
    }

    /// The parameter called `name`.
    pub fn param(&self, name: &str) -> Option<&ParamDecl> {
        self.params.iter().find(|p| p.name == name)
    }

    /// The constraint called `name`.
    pub fn constraint(&self, name: &str) -> Option<&Constraint> {
        self.constraints.iter().find(|c| c.name == name)
    }

    /// Every distinct gain and soft weight node that is not a constant,
    /// with the parameters it depends on (gains and weights depend on
    /// parameters and constants only; see [`TaskBuilder::constraint`]).
    ///
    /// [`TaskBuilder::constraint`]: super::TaskBuilder::constraint
    pub fn param_checks(&self) -> Vec<ParamCheck> {
        let g = &self.graph;
        let mut out: Vec<ParamCheck> = Vec::new();
        for c in &self.constraints {
            let gain_name = match c.kind {
                ConstraintKind::Task => "the gain `K`",
                ConstraintKind::Measurement => "the gain `L`",
            };
            let soft = match c.priority {
                Priority::Soft(w) => Some(w),
                Priority::Hard => None,
            };
            for (node, what) in c
                .gain
                .map(|k| (k, gain_name))
                .into_iter()
                .chain(soft.map(|w| (w, "the soft weight")))
            {
                if g.as_const(node).is_some() || out.iter().any(|p| p.node == node) {
                    continue;
                }
                let syms = params_of(g, node);
                let params: Vec<SymId> = self
                    .params
                    .iter()
                    .map(|p| p.sym)
                    .filter(|s| syms.contains(s))
                    .collect();
                if params.is_empty() {
                    continue;
                }
                out.push(ParamCheck {
                    node,
                    what: format!("{what} of `{}`", c.name),
                    constraint: c.name.clone(),
                    params,
                });
            }
        }
        for u in &self.uncertainties {
            let pole = match u.model {
                DisturbanceModel::ConstantVelocity => continue,
                DisturbanceModel::ConstantAcceleration { pole, .. }
                | DisturbanceModel::Periodic { pole, .. } => pole,
            };
            if g.as_const(pole).is_some() || out.iter().any(|p| p.node == pole) {
                continue;
            }
            let syms = params_of(g, pole);
            let params: Vec<SymId> = self
                .params
                .iter()
                .map(|p| p.sym)
                .filter(|s| syms.contains(s))
                .collect();
            if !params.is_empty() {
                out.push(ParamCheck {
                    node: pole,
                    what: format!("the pole of the model of `{}`", u.name),
                    constraint: u.name.clone(),
                    params,
                });
            }
        }
        out
    }
}

/// The parameter symbols in the cone of `id`.
fn params_of(g: &Graph, id: Id) -> Vec<SymId> {
    g.symbols_of(&[id])
        .into_iter()
        .filter(|&s| g.symbol_info(s).kind == SymbolKind::Parameter)
        .collect()
}
