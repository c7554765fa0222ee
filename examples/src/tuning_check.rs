//! The check of [`crate::tuning`] on the simulator (`tfa-tune --check`):
//! a noise log recorded as a user would (a stand-still rest, then one
//! revolution of the complex contour without rejection), the rule's
//! suggestion from it, then runs at the suggested gains and at twice them:
//! standing in contact (the noise on the estimates, against the
//! prediction) and following the complex contour with d1 and d2 rejected
//! (the force error).

use std::path::Path;

use crate::control::Backend;
use crate::paper_experiments::{NOISE_STD, SENSOR_BIAS, Spread, exp3_config, run_with};
use crate::run_log::write_csv;
use crate::sequence::Rejection;
use crate::simulated_run::{CellConfig, ContourSpec, RunConfig, RunResult};
use crate::tuning::{
    LogSpec, NoiseEstimate, RowModel, RowNoise, TuneError, Tuning, estimate_noise, read_noise_log,
    signal_cutoff,
};

/// Stand-still recorded before the noise log's run, s.
pub const REST: f64 = 10.0;
/// The window of the stand-still-in-contact runs over which the noise is
/// measured, s (following at `v_d = 0` starts at about 1.5 s; 10 s lets the
/// estimator and the force settle).
pub const STILL_WINDOW: (f64, f64) = (10.0, 130.0);

/// The two measurement rows of the contour task as the rule sees them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContourRows {
    /// The angle row h1 (`delta_o -> atan2`, rad).
    pub angle: RowModel,
    /// The force row h2 (`K_stiff delta_n -> f_m,x`, N; uncertainty m).
    pub force: RowModel,
}

impl ContourRows {
    /// The rows for a noise estimate: the angle's noise is the tangential
    /// force noise over the force magnitude `force` (N; the contact force
    /// the estimator will run at); the controller's gain on the
    /// measured force `k_force` (K2: moving the roller changes the force
    /// the sensor sees) and on the measured angle `k_angle` (0 in scenario
    /// 2: `{tf}` turns, the sensor does not).
    pub fn new(
        noise: &NoiseEstimate,
        force: f64,
        k_stiff: f64,
        k_force: f64,
        k_angle: f64,
    ) -> Self {
        Self {
            angle: RowModel {
                density: noise.density / (force * force),
                jacobian: 1.0,
                k: k_angle,
            },
            force: RowModel {
                density: noise.density,
                jacobian: k_stiff,
                k: k_force,
            },
        }
    }

    /// Predictions `(angle, force)` for `tuning` at sample period `dt`.
    pub fn predict(&self, tuning: &Tuning, dt: f64) -> (RowNoise, RowNoise) {
        (
            tuning.predict(&self.angle, dt),
            tuning.predict(&self.force, dt),
        )
    }
}

/// The suggestion from a recorded noise log.
#[derive(Clone, Debug)]
pub struct Suggestion {
    /// The noise found.
    pub noise: NoiseEstimate,
    /// The signal cut-off found, Hz (`None`: the spectrum never fell to the
    /// noise).
    pub cutoff: Option<f64>,
    /// The suggested prefilter and gain.
    pub tuning: Tuning,
}

/// Records the noise log at `seed` into `path` (CSV, [`crate::run_log`]):
/// [`REST`] s standing, then experiment 3's run without rejection.
///
/// # Errors
/// The run's set-up or writing the log.
pub fn record(seed: u64, path: &Path) -> Result<RunResult, Box<dyn std::error::Error>> {
    let mut c = exp3_config(Rejection::None, 0.02, &|c: &mut RunConfig| {
        c.cell.seed = seed;
    });
    c.rest = REST;
    let r = run_with(&c, Backend::Generated)?;
    write_csv(&r.rows, path)?;
    Ok(r)
}

/// The rule's suggestion from the log at `path` (first-order prefilter,
/// damping `zeta`).
///
/// # Errors
/// As [`read_noise_log`]; no cut-off found.
pub fn suggest(path: &Path, zeta: f64) -> Result<Suggestion, TuneError> {
    let log = read_noise_log(path, &LogSpec::default())?;
    let noise = estimate_noise(&log);
    let cutoff = signal_cutoff(&noise);
    let fc = cutoff.ok_or_else(|| TuneError::Content {
        path: path.to_owned(),
        message: "the force magnitude's spectrum never falls to the noise: no cut-off found".into(),
    })?;
    Ok(Suggestion {
        tuning: Tuning::from_cutoff(1, fc, zeta),
        noise,
        cutoff,
    })
}

/// The noise measured standing in contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StillNoise {
    /// `(angle, force)` rows: standard deviations about the mean over
    /// [`STILL_WINDOW`] of `xhat_u` and `xhat_u_dot` (`measured`: the
    /// prefiltered force in `{tf}` minus the true force magnitude, and the
    /// prefiltered angle `atan2(ftf_y, ftf_x)` for the angle row).
    pub rows: (RowNoise, RowNoise),
}

fn std_about_mean(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// The prefilter and gains of `tuning` on a run.
pub fn apply(c: &mut RunConfig, tuning: &Tuning) {
    c.prefilter_order = tuning.order;
    c.prefilter_cutoff = tuning.cutoff_hz;
    c.params.l = [tuning.l, tuning.l];
}

/// Stands in contact on the circle (`v_d = 0`, no rejection, the noise and
/// bias of experiments 2 and 3 at `seed`) with `tuning`, and measures the
/// noise over [`STILL_WINDOW`].
///
/// # Errors
/// The run's set-up; a stop before the window's end.
pub fn still_noise(tuning: &Tuning, seed: u64) -> Result<StillNoise, Box<dyn std::error::Error>> {
    let mut c = RunConfig {
        duration: STILL_WINDOW.1,
        cell: CellConfig {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            noise_std: NOISE_STD,
            sensor_bias: SENSOR_BIAS,
            seed,
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.sequence.v_d = 0.0;
    c.sequence.rejection = Rejection::None;
    apply(&mut c, tuning);
    let r = run_with(&c, Backend::Generated)?;
    if let Some(s) = &r.stop {
        return Err(format!("standing in contact: {s}").into());
    }
    let rows: Vec<_> = r
        .rows
        .iter()
        .filter(|x| x.phase == 3 && x.t >= STILL_WINDOW.0 && x.t < STILL_WINDOW.1)
        .collect();
    let col = |f: &dyn Fn(&crate::run_log::LogRow) -> f64| {
        std_about_mean(&rows.iter().map(|x| f(x)).collect::<Vec<_>>())
    };
    Ok(StillNoise {
        rows: (
            RowNoise {
                measured: col(&|x| x.f_tf[1].atan2(x.f_tf[0])),
                estimate: col(&|x| x.xhat_u[0]),
                rate: col(&|x| x.xhat_u_dot[0]),
            },
            RowNoise {
                measured: col(&|x| x.f_tf[0] - x.true_force),
                estimate: col(&|x| x.xhat_u[1]),
                rate: col(&|x| x.xhat_u_dot[1]),
            },
        ),
    })
}

/// The force error following the complex contour with d1 and d2 rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum Following {
    /// One revolution completed: `(RMS, peak)` over the following phase, N.
    Completed(f64, f64),
    /// The run stopped (no statistics over what was left).
    Stopped(String),
}

impl Following {
    /// The RMS, if the run completed.
    pub fn rms(&self) -> Option<f64> {
        match self {
            Following::Completed(r, _) => Some(*r),
            Following::Stopped(_) => None,
        }
    }

    /// The peak, if the run completed.
    pub fn peak(&self) -> Option<f64> {
        match self {
            Following::Completed(_, p) => Some(*p),
            Following::Stopped(_) => None,
        }
    }
}

/// Experiment 3's run at 2 cm/s with d1 and d2 rejected from the start,
/// with `tuning` at `seed`.
///
/// # Errors
/// The run's set-up.
pub fn following_error(
    tuning: &Tuning,
    seed: u64,
) -> Result<Following, Box<dyn std::error::Error>> {
    let c = exp3_config(Rejection::D1D2, 0.02, &|c: &mut RunConfig| {
        c.cell.seed = seed;
        apply(c, tuning);
    });
    let r = run_with(&c, Backend::Generated)?;
    if let Some(s) = &r.stop {
        return Ok(Following::Stopped(s.to_string()));
    }
    let s = r
        .stats(r.follow_time.unwrap_or(0.0), f64::INFINITY, |x| {
            x.force_error
        })
        .ok_or("no following phase")?;
    Ok(Following::Completed(s.rms, s.max_abs))
}

/// [`following_error`] at each of `seeds`.
///
/// # Errors
/// A run's set-up.
pub fn following(
    tuning: &Tuning,
    seeds: &[u64],
) -> Result<Vec<Following>, Box<dyn std::error::Error>> {
    seeds.iter().map(|&s| following_error(tuning, s)).collect()
}

/// `median (smallest .. largest)` of the completed runs' `f`, and how many
/// stopped.
pub fn following_text(runs: &[Following], f: impl Fn(&Following) -> Option<f64>) -> String {
    let stopped = runs.iter().filter(|r| r.rms().is_none()).count();
    let s = Spread::of(runs.iter().filter_map(&f)).map_or_else(|| "-".into(), |v| v.text(1.0, 3));
    if stopped > 0 {
        format!("{s}; contact lost at {stopped} of {}", runs.len())
    } else {
        s
    }
}

/// One tuning's check over the seeds.
#[derive(Clone, Debug)]
pub struct TuningCheck {
    /// The tuning.
    pub tuning: Tuning,
    /// Predicted `(angle, force)` noise.
    pub predicted: (RowNoise, RowNoise),
    /// Measured standing in contact, one per seed.
    pub still: Vec<StillNoise>,
    /// Following the complex contour, one per seed.
    pub following: Vec<Following>,
}

impl TuningCheck {
    /// Spread over the seeds of one measured value.
    pub fn spread(&self, f: impl Fn(&StillNoise) -> f64) -> Option<Spread> {
        Spread::of(self.still.iter().map(f))
    }
}

/// Checks `tuning` at `seeds`: predictions with `rows`, runs standing and
/// following.
///
/// # Errors
/// A run's set-up or a stop.
pub fn check(
    tuning: &Tuning,
    rows: &ContourRows,
    dt: f64,
    seeds: &[u64],
) -> Result<TuningCheck, Box<dyn std::error::Error>> {
    let still = seeds
        .iter()
        .map(|&s| still_noise(tuning, s))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(TuningCheck {
        tuning: *tuning,
        predicted: rows.predict(tuning, dt),
        still,
        following: following(tuning, seeds)?,
    })
}
