//! One interface to the contour-following controllers, generated or
//! interpreted.
//!
//! The paper's two scenarios exist as generated, `no_std` controllers
//! ([`tfa_generated::contour_scenario1`], [`tfa_generated::contour_scenario2`])
//! and as task files that [`tfa_codegen::interpreted::Interpreted`] runs
//! without a rebuild. [`ContourController`] hides the difference so that the
//! experiment runner, the tests and the command line drive either the same
//! way; the generated and the interpreted controller of one task give the
//! same run (tests hold them to 1 mN on the force trace).
//!
//! Any task file with the names of `examples/tasks/contour_common.tfa`
//! (set-points `f_d`, `v_d`, vector `f_s` bound to the force sensor,
//! switches `reject_d1`, `reject_d2`, `moving`, virtual `x_v2` and
//! optionally `x_v1`, uncertainties `x_u1`, `x_u2`, rows `g1`, `g2`,
//! monitor `force_limit`, phases `approach`, `settle`, `follow`, the
//! parameters of [`ContourParams`]) runs interpreted through
//! [`InterpretedContour`]. Both run under the generic deploy tick
//! ([`tfa_runtime::deploy::TaskRunner`]); the contour application adds
//! only its start-up (parameters from the start pose) and its log.

use std::path::Path;

use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::task::deploy::{Resolved, ResolvedParts};
use tfa_runtime::controller::{DynController, Widened};
use tfa_runtime::deploy::Deployment;
use tfa_runtime::real::Real;

/// Which `{tf}` definition (paper III-A).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// `{tf}` fixed to `{tcp}`: the wrist turns with the contour normal.
    One,
    /// `{tf}` free about `z_tcp` through the virtual state `x_v1`.
    Two,
}

impl Scenario {
    /// The task file of this scenario under `examples/tasks/`.
    pub fn task_file(self) -> &'static str {
        match self {
            Scenario::One => "contour_scenario1.tfa",
            Scenario::Two => "contour_scenario2.tfa",
        }
    }

    /// 1 or 2.
    pub fn number(self) -> u8 {
        match self {
            Scenario::One => 1,
            Scenario::Two => 2,
        }
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "scenario {}", self.number())
    }
}

/// The task parameters of the contour tasks (`contour_common.tfa`,
/// `ur10_roller.tfa`); [`Default`] gives the task files' defaults, which are
/// the paper's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContourParams {
    /// Gains `K1..K5` of g1..g5, 1/s.
    pub k: [f64; 5],
    /// Estimator gains `L1`, `L2`, 1/s.
    pub l: [f64; 2],
    /// Modelled contact stiffness, N/m.
    pub k_stiff: f64,
    /// Height of the contour plane in `{w}`, m.
    pub p_z_c: f64,
    /// Force below which the measured alignment angle is not used, N.
    pub force_gate: f64,
    /// The `force_limit` monitor's threshold, N.
    pub f_max: f64,
    /// Flange to sensor frame along `z_ee`, m (the model's value).
    pub sensor_offset: f64,
    /// Sensor frame to roller centre, m (the model's value).
    pub tool_length: f64,
}

impl Default for ContourParams {
    fn default() -> Self {
        Self {
            k: [3.0, 5.0, 3.0, 3.0, 3.0],
            l: [3.0, 3.0],
            k_stiff: 2500.0,
            p_z_c: 0.3,
            force_gate: 1.0,
            f_max: 50.0,
            sensor_offset: 0.0375,
            tool_length: 0.15,
        }
    }
}

/// The allowed range of a contour parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamRange {
    /// The name in the task file.
    pub name: &'static str,
    /// Lower bound.
    pub min: f64,
    /// Whether the lower bound itself is allowed (gains are not: 0 stops
    /// the error's decay).
    pub min_inclusive: bool,
    /// Upper bound (inclusive).
    pub max: f64,
    /// Unit.
    pub unit: &'static str,
}

const fn range(
    name: &'static str,
    min: f64,
    min_inclusive: bool,
    max: f64,
    unit: &'static str,
) -> ParamRange {
    ParamRange {
        name,
        min,
        min_inclusive,
        max,
        unit,
    }
}

/// The ranges [`ContourParams::check`] and [`ContourParams::set`] enforce:
/// gains make the errors decay (positive) and stay well below the control
/// rate (at most 100/s, `K dt` <= 0.8 at 125 Hz); the model's stiffness is
/// positive; the force limit is positive and at most 500 N (a UR10's
/// payload force); lengths are those of a hand-held tool. `p_z_c` is set
/// from the start pose, so only its finiteness is checked.
pub const PARAM_RANGES: [ParamRange; 13] = [
    range("K1", 0.0, false, 100.0, "1/s"),
    range("K2", 0.0, false, 100.0, "1/s"),
    range("K3", 0.0, false, 100.0, "1/s"),
    range("K4", 0.0, false, 100.0, "1/s"),
    range("K5", 0.0, false, 100.0, "1/s"),
    range("L1", 0.0, false, 100.0, "1/s"),
    range("L2", 0.0, false, 100.0, "1/s"),
    range("K_stiff", 0.0, false, 1e7, "N/m"),
    range("p_z_c", -f64::MAX, true, f64::MAX, "m"),
    range("force_gate", 0.0, true, 100.0, "N"),
    range("f_max", 0.0, false, 500.0, "N"),
    range("sensor_offset", -1.0, true, 1.0, "m"),
    range("tool_length", -1.0, true, 1.0, "m"),
];

impl ParamRange {
    /// `Err` with a message naming the parameter when `value` is outside.
    ///
    /// # Errors
    /// A non-finite value or one outside the range.
    pub fn check(&self, value: f64) -> Result<(), String> {
        let low_ok = if self.min_inclusive {
            value >= self.min
        } else {
            value > self.min
        };
        if value.is_finite() && low_ok && value <= self.max {
            return Ok(());
        }
        let low = if self.min_inclusive { "[" } else { "(" };
        Err(if self.min == -f64::MAX {
            format!("parameter {} = {value} must be finite", self.name)
        } else {
            format!(
                "parameter {} = {value} {} is outside {low}{}, {}]",
                self.name, self.unit, self.min, self.max
            )
        })
    }
}

impl ContourParams {
    /// Sets the parameter `name` (as in the task file) to `value` after
    /// checking it against [`PARAM_RANGES`].
    ///
    /// # Errors
    /// An unknown name (the message lists the known ones), a value out of
    /// range.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), String> {
        let Some(r) = PARAM_RANGES.iter().find(|r| r.name == name) else {
            let known: Vec<&str> = PARAM_RANGES.iter().map(|r| r.name).collect();
            return Err(format!(
                "unknown parameter `{name}` (the contour task has {})",
                known.join(", ")
            ));
        };
        r.check(value)?;
        if let Some(slot) = self.slot(name) {
            *slot = value;
        }
        Ok(())
    }

    /// The field of parameter `name`.
    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "K1" => &mut self.k[0],
            "K2" => &mut self.k[1],
            "K3" => &mut self.k[2],
            "K4" => &mut self.k[3],
            "K5" => &mut self.k[4],
            "L1" => &mut self.l[0],
            "L2" => &mut self.l[1],
            "K_stiff" => &mut self.k_stiff,
            "p_z_c" => &mut self.p_z_c,
            "force_gate" => &mut self.force_gate,
            "f_max" => &mut self.f_max,
            "sensor_offset" => &mut self.sensor_offset,
            "tool_length" => &mut self.tool_length,
            _ => return None,
        })
    }

    /// The value of parameter `name`, if the contour task has it.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.named()
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }

    /// Checks every parameter against [`PARAM_RANGES`].
    ///
    /// # Errors
    /// The first parameter out of range, named.
    pub fn check(&self) -> Result<(), String> {
        for r in &PARAM_RANGES {
            let v = self.get(r.name).unwrap_or(f64::NAN);
            r.check(v)?;
        }
        Ok(())
    }

    /// `(name in the task file, value)` of every parameter.
    pub fn named(&self) -> [(&'static str, f64); 14] {
        [
            ("K1", self.k[0]),
            ("K2", self.k[1]),
            ("K3", self.k[2]),
            ("K4", self.k[3]),
            ("K5", self.k[4]),
            ("L1", self.l[0]),
            ("L2", self.l[1]),
            ("K_stiff", self.k_stiff),
            ("p_z_c", self.p_z_c),
            ("force_gate", self.force_gate),
            ("f_max", self.f_max),
            ("sensor_offset", self.sensor_offset),
            ("tool_length", self.tool_length),
            // Not used by the controller; kept in the file for the simulator.
            ("roller_radius", 0.0125),
        ]
    }
}

/// What a contour controller gives back each tick (read from its outputs
/// by the names of the contour interface).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContourOutputs {
    /// Joint velocities to command, rad/s.
    pub u_q: [f64; 6],
    /// `x_v1` after the tick (0 in scenario 1), rad.
    pub x_v1: f64,
    /// `x_v2` after the tick, m.
    pub x_v2: f64,
    /// `[x_u1, x_u2]` estimates after the tick (rad, m).
    pub xhat_u: [f64; 2],
    /// The estimator's rates `[xhat_u1_dot, xhat_u2_dot]` (rad/s, m/s).
    pub xhat_u_dot: [f64; 2],
    /// The disturbance estimates the controller used (0 where rejection is
    /// off).
    pub dhat: [f64; 2],
    /// Task error of g1 (measured alignment angle), rad.
    pub g1_error: f64,
    /// Task error of g2 (measured normal force minus `f_d`), N.
    pub g2_error: f64,
    /// The `force_limit` monitor fired.
    pub force_limit: bool,
    /// A velocity bound was active in the controller's solve.
    pub saturated: bool,
}

/// Why a contour controller cannot be set up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// An input, parameter or row is not finite.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// The task cannot be used as a contour controller.
    #[error("{0}")]
    Setup(String),
}

/// Where a controller's deployment (bindings, phases, actions) comes
/// from: a generated module's `DEPLOYMENT` const, or the task file's,
/// resolved by the interpreter.
#[derive(Clone, Copy, Debug)]
pub enum TaskDeployment<'a> {
    /// A generated module's.
    Static(&'static Deployment<'static>),
    /// An interpreted task's.
    Resolved(&'a Resolved),
}

/// Keeps what a [`TaskDeployment`] lends (see [`TaskDeployment::lend`]).
#[derive(Debug, Default)]
pub struct DeploymentHolder<'a> {
    parts: Option<ResolvedParts<'a>>,
}

impl<'a> TaskDeployment<'a> {
    /// The deployment, its pieces kept in `holder` (which must outlive
    /// it).
    pub fn lend<'h>(self, holder: &'h mut DeploymentHolder<'a>) -> Deployment<'h>
    where
        'a: 'h,
    {
        match self {
            TaskDeployment::Static(d) => *d,
            TaskDeployment::Resolved(r) => holder.parts.insert(r.parts()).deployment(),
        }
    }
}

/// A contour-following controller and estimator: generated or interpreted,
/// seen by the deploy tick ([`tfa_runtime::deploy::TaskRunner`]) through
/// [`DynController`], with the task's deployment.
pub trait ContourController {
    /// A short name for logs and tables (`generated scenario 2`, ...).
    fn label(&self) -> String;
    /// The task's own parameter values: the generated module's
    /// `Params::DEFAULT` (the task file's values when it was generated), or
    /// the `param` declarations of the interpreted task file. A run starts
    /// from these; anything else is an explicit override.
    fn defaults(&self) -> ContourParams;
    /// The controller and its deployment.
    fn task(&mut self) -> (&mut dyn DynController, TaskDeployment<'_>);
}

/// A generated contour module: which scenario it is.
pub trait ContourModule: tfa_runtime::Controller + Default {
    /// Which scenario the module is.
    const SCENARIO: Scenario;
}

impl ContourModule for tfa_generated::contour_scenario1::Controller {
    const SCENARIO: Scenario = Scenario::One;
}

impl ContourModule for tfa_generated::contour_scenario2::Controller {
    const SCENARIO: Scenario = Scenario::Two;
}

impl ContourModule for tfa_generated::contour_scenario1_f32::Controller {
    const SCENARIO: Scenario = Scenario::One;
}

impl ContourModule for tfa_generated::contour_scenario2_f32::Controller {
    const SCENARIO: Scenario = Scenario::Two;
}

/// A generated contour controller (any [`ContourModule`], of either
/// precision: its slots are seen as `f64` through [`Widened`]).
pub struct GeneratedContour<C: ContourModule> {
    ctl: Widened<C>,
}

impl<C: ContourModule> GeneratedContour<C> {
    /// The controller with the task's default parameters.
    pub fn new() -> Self {
        Self {
            ctl: Widened::new(C::default()),
        }
    }
}

impl<C: ContourModule> Default for GeneratedContour<C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<C: ContourModule> ContourController for GeneratedContour<C> {
    fn label(&self) -> String {
        match <C::Real as Real>::NAME {
            "f64" => format!("generated {}", C::SCENARIO),
            name => format!("generated {} ({name})", C::SCENARIO),
        }
    }

    fn defaults(&self) -> ContourParams {
        let mut d = ContourParams::default();
        for (name, _) in ContourParams::default().named() {
            let value = C::param_index(name).and_then(|k| C::PARAM_DEFAULTS.get(k));
            if let (Some(slot), Some(v)) = (d.slot(name), value) {
                *slot = v.to_f64();
            }
        }
        d
    }

    fn task(&mut self) -> (&mut dyn DynController, TaskDeployment<'_>) {
        (
            &mut self.ctl,
            TaskDeployment::Static(const { &C::DEPLOYMENT }),
        )
    }
}

/// The generated controller of scenario 1 (`{tf}` fixed to `{tcp}`).
pub type GeneratedScenario1 = GeneratedContour<tfa_generated::contour_scenario1::Controller>;

/// The generated controller of scenario 2 (`{tf}` free about `z_tcp`).
pub type GeneratedScenario2 = GeneratedContour<tfa_generated::contour_scenario2::Controller>;

/// The generated controller of scenario 1 computing in `f32`.
pub type GeneratedScenario1F32 = GeneratedContour<tfa_generated::contour_scenario1_f32::Controller>;

/// The generated controller of scenario 2 computing in `f32`.
pub type GeneratedScenario2F32 = GeneratedContour<tfa_generated::contour_scenario2_f32::Controller>;

/// The generated controller of `scenario`.
pub fn generated(scenario: Scenario) -> Box<dyn ContourController> {
    match scenario {
        Scenario::One => Box::new(GeneratedScenario1::new()),
        Scenario::Two => Box::new(GeneratedScenario2::new()),
    }
}

/// A contour task file run by the interpreter (no rebuild needed).
#[derive(Clone, Debug)]
pub struct InterpretedContour {
    ctl: InterpretedTask,
    deployment: Resolved,
    label: String,
    defaults: ContourParams,
}

impl InterpretedContour {
    /// Loads and compiles the task file `path`.
    ///
    /// # Errors
    /// The task file's diagnostics (file:line:col), an input the file does
    /// not bind, or a parameter of the contour interface it lacks.
    pub fn load(path: &Path) -> Result<Self, ControlError> {
        let task =
            tfa_codegen::lang::load_task(path).map_err(|d| ControlError::Setup(d.to_string()))?;
        task.deployment
            .check()
            .map_err(|d| ControlError::Setup(d.to_string()))?;
        let ctl = InterpretedTask::new(&task)
            .map_err(|e| ControlError::Setup(format!("{}: {e}", path.display())))?;
        let mut defaults = ContourParams::default();
        for (name, _) in ContourParams::default().named() {
            if name == "roller_radius" {
                continue;
            }
            let p = task.param(name).ok_or_else(|| {
                ControlError::Setup(format!(
                    "{}: the contour interface needs a parameter `{name}`",
                    path.display()
                ))
            })?;
            // Ranges are checked where a run starts (ContourParams::check),
            // which names a file's value out of range.
            if let Some(slot) = defaults.slot(name) {
                *slot = p.default;
            }
        }
        let label = format!(
            "interpreted {}",
            path.file_name().map_or_else(
                || path.display().to_string(),
                |f| f.to_string_lossy().into_owned()
            )
        );
        Ok(Self {
            deployment: ctl.deployment().clone(),
            ctl,
            label,
            defaults,
        })
    }

    /// The bundled task file of `scenario`, interpreted.
    ///
    /// # Errors
    /// As [`InterpretedContour::load`].
    pub fn scenario(scenario: Scenario) -> Result<Self, ControlError> {
        let dir = crate::bundled::tasks_dir().map_err(|e| ControlError::Setup(e.to_string()))?;
        Self::load(&dir.join(scenario.task_file()))
    }
}

impl ContourController for InterpretedContour {
    fn label(&self) -> String {
        self.label.clone()
    }

    fn defaults(&self) -> ContourParams {
        self.defaults
    }

    fn task(&mut self) -> (&mut dyn DynController, TaskDeployment<'_>) {
        (&mut self.ctl, TaskDeployment::Resolved(&self.deployment))
    }
}

/// Generated or interpreted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// The checked-in generated controller (`tfa-generated`).
    Generated,
    /// The checked-in generated controller computing in `f32`
    /// (`contour_scenario1_f32`, `contour_scenario2_f32`).
    GeneratedF32,
    /// The task file run by the interpreter.
    Interpreted,
}

/// The controller of `scenario` on `backend`.
///
/// # Errors
/// The interpreted task file could not be loaded.
pub fn controller(
    scenario: Scenario,
    backend: Backend,
) -> Result<Box<dyn ContourController>, ControlError> {
    Ok(match backend {
        Backend::Generated => generated(scenario),
        Backend::GeneratedF32 => match scenario {
            Scenario::One => Box::new(GeneratedScenario1F32::new()),
            Scenario::Two => Box::new(GeneratedScenario2F32::new()),
        },
        Backend::Interpreted => Box::new(InterpretedContour::scenario(scenario)?),
    })
}
