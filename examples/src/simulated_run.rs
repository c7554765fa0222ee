//! One contour-following run on the simulator: the cell, the controller,
//! the prefilter and bias removal, the task sequence, the monitors and the
//! log, tick by tick.
//!
//! Per tick (period `dt`): the sensor is read at the current robot state;
//! the bias (averaged while standing still) is removed and the forces are
//! prefiltered; the sequence picks the phase and set-points; the controller
//! (generated or interpreted) computes the joint velocities; the monitors
//! check force, contact and joints; the command goes to the robot, which
//! applies it after its transport delay; the tick is logged.

use crate::contour_loop::{LoopSettings, with_loop};
pub use crate::contour_loop::{SafetyChecks, StopCause};
use crate::control::{ContourController, ContourParams, Scenario};
use crate::robot_model::{ModelError, RobotModel};
use crate::run_log::LogRow;
use crate::sequence::{Phase, SequenceConfig};
use tfa_sim::cell::signed_effective_radius;
pub use tfa_sim::cell::{CellConfig, CellError, ContourSpec, Q0, build_world};

/// Most ticks of one run (`duration / dt`): the run log keeps one row
/// (about 300 bytes) per tick, so a run holds at most about 300 MB.
pub const MAX_TICKS: usize = 1_000_000;

/// Every setting of a run: the task (scenario, parameters, sequence), the
/// prefilter, the monitors, and the simulated cell (true physics, sensor,
/// robot).
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Scenario of the task (which controller to pair it with is the
    /// caller's choice).
    pub scenario: Scenario,
    /// Control period, s.
    pub dt: f64,
    /// Run length, s (the run ends earlier at a stop).
    pub duration: f64,
    /// End the run after this many revolutions of following, if set.
    pub revolutions: Option<f64>,
    /// The task sequence (f_d, v_d, rejection and when).
    pub sequence: SequenceConfig,
    /// The task's parameters (gains, modelled stiffness, tool model);
    /// `p_z_c` is overwritten with the contour height.
    pub params: ContourParams,
    /// Prefilter order (0 = none) ...
    pub prefilter_order: usize,
    /// ... and cutoff, Hz.
    pub prefilter_cutoff: f64,
    /// The application's safety checks.
    pub monitors: SafetyChecks,
    /// Fault injection: from this time on the sensor reads NaN (a broken
    /// cable or a corrupted packet), s.
    pub sensor_nan_at: Option<f64>,
    /// A stand-still recording before the run, s (0: none): the robot held
    /// at its start pose with zero command while the sensor is read and
    /// logged, as rows of phase 0 at the negative times `-rest .. 0`, for
    /// a noise log (`tfa-tune`). The run itself starts at `t = 0` as
    /// without it (its windows unchanged; the noise sequence differs).
    pub rest: f64,
    /// The simulated cell (the initial estimate of `x_u1` is the tool's x
    /// axis, whatever the cell's start misalignment).
    pub cell: CellConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            scenario: Scenario::Two,
            dt: 0.005,
            duration: 20.0,
            revolutions: None,
            sequence: SequenceConfig::default(),
            params: ContourParams::default(),
            prefilter_order: 1,
            prefilter_cutoff: 1.0,
            monitors: SafetyChecks::default(),
            sensor_nan_at: None,
            rest: 0.0,
            cell: CellConfig::default(),
        }
    }
}

/// A run's outcome.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// The controller's label.
    pub controller: String,
    /// One row per tick.
    pub rows: Vec<LogRow>,
    /// Why it stopped early (None: it ran its duration or revolutions).
    pub stop: Option<StopCause>,
    /// When contact was made, s.
    pub contact_time: Option<f64>,
    /// When following started, s.
    pub follow_time: Option<f64>,
    /// Revolutions completed while following.
    pub revolutions: f64,
    /// Length of the contour, m.
    pub contour_length: f64,
}

/// Mean, RMS and extreme of a signal over a window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowStats {
    /// Mean.
    pub mean: f64,
    /// Root mean square.
    pub rms: f64,
    /// Largest absolute value.
    pub max_abs: f64,
    /// Number of samples.
    pub n: usize,
}

impl RunResult {
    /// Statistics of `signal` over the rows with `t0 <= t < t1` in the
    /// following phase; `None` if there are none.
    pub fn stats(&self, t0: f64, t1: f64, signal: impl Fn(&LogRow) -> f64) -> Option<WindowStats> {
        let vals: Vec<f64> = self
            .rows
            .iter()
            .filter(|r| r.phase == Phase::Follow.index() && r.t >= t0 && r.t < t1)
            .map(signal)
            .collect();
        if vals.is_empty() {
            return None;
        }
        let n = vals.len() as f64;
        Some(WindowStats {
            mean: vals.iter().sum::<f64>() / n,
            rms: (vals.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            max_abs: vals.iter().fold(0.0, |m, v| m.max(v.abs())),
            n: vals.len(),
        })
    }

    /// End time of the run, s.
    pub fn end_time(&self) -> f64 {
        self.rows.last().map_or(0.0, |r| r.t)
    }
}

/// Setting up the run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulated cell.
    #[error(transparent)]
    Cell(#[from] CellError),
    /// The controller's robot model.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The loop around the controller (prefilter, controller parameters).
    #[error(transparent)]
    Loop(#[from] crate::contour_loop::LoopError),
    /// The controller.
    #[error("controller set-up: {0}")]
    Controller(#[from] crate::control::ControlError),
    /// Another setting.
    #[error("invalid setting: {0}")]
    Setting(String),
}

/// Runs `cfg` with `controller` (configured here) and returns the log and
/// the outcome. Never panics on a stop: a stop ends the run with the robot
/// commanded to zero velocity and the cause recorded.
///
/// # Errors
/// An invalid setting (robot description, contour, sensor, filter,
/// controller parameters).
pub fn run(cfg: &RunConfig, controller: &mut dyn ContourController) -> Result<RunResult, RunError> {
    if !(cfg.dt > 0.0 && cfg.dt.is_finite() && cfg.duration >= 0.0 && cfg.duration.is_finite()) {
        return Err(RunError::Setting(format!(
            "dt = {} s and duration = {} s must be positive and finite",
            cfg.dt, cfg.duration
        )));
    }
    if !(cfg.rest >= 0.0 && cfg.rest.is_finite()) {
        return Err(RunError::Setting(format!(
            "rest = {} s must be non-negative and finite",
            cfg.rest
        )));
    }
    let ticks = (cfg.duration + cfg.rest) / cfg.dt;
    if ticks > MAX_TICKS as f64 {
        return Err(RunError::Setting(format!(
            "duration = {} s at dt = {} s is {ticks:.0} ticks, more than {MAX_TICKS} \
             (the run log keeps one row per tick)",
            cfg.duration, cfg.dt
        )));
    }
    let (mut world, _plant) = build_world(&cfg.cell)?;
    // The controller's own model of the robot, not the plant's.
    let model = RobotModel::tool0_of(cfg.cell.urdf.as_deref())?;
    let settings = LoopSettings {
        dt: cfg.dt,
        sequence: cfg.sequence,
        params: cfg.params,
        prefilter_order: cfg.prefilter_order,
        prefilter_cutoff: cfg.prefilter_cutoff,
        monitors: cfg.monitors,
    };
    with_loop(&settings, &model, controller, |mut lp| {
        let len = world.contour.length();
        let n_ticks = (cfg.duration / cfg.dt).round() as usize;
        let mut rows = Vec::with_capacity(n_ticks + 1);
        let mut stop = None;
        let mut s_contact: Option<f64> = None;
        let mut prev_normal: Option<f64> = None;
        let mut revolutions = 0.0;
        let n_rest = (cfg.rest / cfg.dt).round() as usize;
        for k in 0..n_rest {
            let reading = world.read();
            let mut q = [0.0; 6];
            q.copy_from_slice(world.robot.q());
            rows.push(LogRow {
                t: -((n_rest - k) as f64) * cfg.dt,
                phase: Phase::Bias.index(),
                q,
                f_sensor: reading.f_sensor,
                true_force: reading.f_world.norm(),
                true_force_error: cfg.sequence.f_d - reading.f_world.norm(),
                penetration: reading.contact.penetration,
                s: reading.s_unwrapped,
                ..LogRow::default()
            });
        }
        for k in 0..=n_ticks {
            let t = k as f64 * cfg.dt;
            let reading = world.read();
            let mut q = [0.0; 6];
            q.copy_from_slice(world.robot.q());
            let raw = if cfg.sensor_nan_at.is_some_and(|t_nan| t >= t_nan) {
                [f64::NAN; 3]
            } else {
                reading.f_sensor
            };
            let tick = lp.tick(t, &q, raw);
            let sp = tick.setpoints;
            stop.clone_from(&tick.stop);
            if sp.phase == Phase::Follow {
                let s0 = *s_contact.get_or_insert(reading.s_unwrapped);
                revolutions = (reading.s_unwrapped - s0) / len;
            }
            let true_force = reading.f_world.norm();
            let n = reading.contact.closest.outward_normal;
            let nw = world.placement.vector_to_world(n);
            let seg = reading.contact.closest.segment;
            let reff = signed_effective_radius(&world.contour, seg, cfg.cell.roller_radius);
            let normal_angle = nw.y.atan2(nw.x);
            let d1_actual = prev_normal.map_or(0.0, |a: f64| {
                let d = normal_angle - a;
                (d.sin()).atan2(d.cos()) / cfg.dt
            });
            prev_normal = Some(normal_angle);
            rows.push(LogRow {
                true_force,
                true_force_error: sp.f_d - true_force,
                penetration: reading.contact.penetration,
                normal_angle,
                s: reading.s_unwrapped,
                d1_truth: if sp.phase == Phase::Follow {
                    sp.v_d / reff
                } else {
                    0.0
                },
                d1_actual,
                ..tick.log_row(t, q, tick.u, raw)
            });
            if stop.is_some() {
                world.robot.stop();
                break;
            }
            if cfg.revolutions.is_some_and(|r| revolutions >= r) || k == n_ticks {
                break;
            }
            // The command; the robot applies it after its transport delay.
            if let Err(e) = world.robot.command(&tick.u) {
                stop = Some(StopCause::Controller {
                    t,
                    detail: e.to_string(),
                });
                break;
            }
            if let Some(ps) = world.robot.advance(cfg.dt) {
                let detail = ps.to_string();
                let joint = ps.joint_name.clone();
                stop = Some(StopCause::JointLimit {
                    t: t + cfg.dt,
                    joint,
                    detail,
                });
                break;
            }
        }
        let contact_time = lp.contact_time();
        let follow_time = lp.follow_time();
        if stop.is_none() && contact_time.is_none() {
            stop = Some(StopCause::Controller {
                t: rows.last().map_or(0.0, |r| r.t),
                detail: "no contact was made".into(),
            });
        }
        Ok(RunResult {
            controller: lp.controller_label(),
            rows,
            stop,
            contact_time,
            follow_time,
            revolutions,
            contour_length: len,
        })
    })
}

/// The exact steady state of the scenario-1 loop without rejection on a
/// circle. With an ideal robot (`t_delay = 0`) this is the issue's
/// refinement of eq. 33: the misalignment `delta` solves
/// `K1 delta cos(delta) = v_d / R_c` with `R_c = R_eff - (f_d - error) /
/// K_true` the radius of the roller-centre path, and the normal force error
/// is `K_stiff v_d tan(delta) / K2`.
///
/// A robot that executes the velocity command `t_delay` late (transport
/// delay, velocity lag, zero-order hold) executes it in a `{tf}` that has
/// turned on by `omega t_delay` since (`omega = K1 delta`, the rate of the
/// contour normal), so the velocity along `x_tf` that the force row sees is
/// `v_d tan(delta + omega t_delay)`: `K1 delta cos(delta + K1 delta
/// t_delay) = v_d / R_c` and the error is `K_stiff v_d tan(delta + K1 delta
/// t_delay) / K2`. Returns `(error, delta)`.
#[allow(clippy::too_many_arguments)]
pub fn exact_steady_state(
    v_d: f64,
    k1: f64,
    k2: f64,
    r_eff: f64,
    k_stiff: f64,
    k_true: f64,
    f_d: f64,
    t_delay: f64,
) -> (f64, f64) {
    let mut error = k_stiff * v_d * v_d / (k1 * k2 * r_eff);
    let mut delta: f64 = 0.0;
    let a = 1.0 + k1 * t_delay;
    for _ in 0..100 {
        let r_c = r_eff - (f_d - error) / k_true;
        let rhs = v_d / (k1 * r_c);
        // Newton on delta cos(a delta) = rhs (monotone for a delta < 0.86).
        for _ in 0..50 {
            let f = delta * (a * delta).cos() - rhs;
            let df = (a * delta).cos() - a * delta * (a * delta).sin();
            delta -= f / df;
        }
        error = k_stiff * v_d * (a * delta).tan() / k2;
    }
    (error, delta)
}

/// The effective delay of the simulated robot in executing a command, for
/// [`exact_steady_state`]: the transport delay, half a period of
/// zero-order hold and the velocity lag's time constant, s.
pub fn loop_delay(cfg: &RunConfig) -> f64 {
    (cfg.cell.robot.delay_ticks as f64 + 0.5) * cfg.dt + cfg.cell.robot.time_constant
}

/// Eq. 33: `K_stiff v_d^2 / (K1 K2 R_eff)`.
pub fn eq33(v_d: f64, k1: f64, k2: f64, r_eff: f64, k_stiff: f64) -> f64 {
    k_stiff * v_d * v_d / (k1 * k2 * r_eff)
}
