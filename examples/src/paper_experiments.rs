//! The paper's experiments (Table I) on the simulator, with the figures the
//! paper reports beside what the simulation gives.
//!
//! | exp. | contour | v_d | scenario | rejected | paper |
//! |---|---|---|---|---|---|
//! | 1 | circle, R_eff 6.5 cm | 4 cm/s | 1 vs 2 | none, then d1 from t = 5 s | 4.1 N, then about 0 N; scenario 1 stops at the wrist limit after one revolution |
//! | 2 | circle, several revolutions | 4 cm/s | 2 | none vs d1 vs d1+d2 (from t = 5 s), with an unmodelled effect | the sinusoidal error left by d1 is reduced by d1+d2 |
//! | 3 | complex | 2 cm/s | 2 | none vs d1+d2 | RMS 2.4 N -> 0.5 N (-79.2 %); dhat1 tracks v_d / R_eff; top speed 2 -> 3.5 cm/s (+75 %) |
//!
//! Each experiment starts from [`RunConfig::default`] with its own settings
//! and then applies the caller's `tweak` (the command line's overrides), so
//! any parameter can be changed for a variant.
//!
//! How results are reported: every statistic comes with its window
//! ([`Windowed`]: `[t0, t1]` of the following phase), and a run that stops
//! before its window ends (contact lost, say) gives no statistic but the
//! stop ([`Windowed::missing_text`]), never an RMS over what was left.
//! Experiments 2 and 3 have sensor noise: they run at each of [`SEEDS`]
//! and are summarised as median and range ([`Spread`]). Experiment 3's top
//! speeds are found per seed and configuration by bisection to 1 mm/s
//! ([`top_speed`]). Experiment 1 is noise-free (one run).

use crate::control::{Backend, Scenario, controller};
use crate::run_log::LogRow;
use crate::sequence::{Phase, Rejection};
use crate::simulated_run::{
    CellConfig, ContourSpec, RunConfig, RunError, RunResult, StopCause, WindowStats, eq33,
    exact_steady_state, loop_delay, run,
};
use tfa_sim::plant::contact::StiffnessVariation;

/// A caller's changes to every run of an experiment.
pub type Tweak<'a> = &'a dyn Fn(&mut RunConfig);

/// Leaves the experiment's settings as they are.
pub fn no_tweak(_: &mut RunConfig) {}

/// Runs `cfg` with the controller of its scenario on `backend`.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn run_with(cfg: &RunConfig, backend: Backend) -> Result<RunResult, RunError> {
    let mut c = controller(cfg.scenario, backend)?;
    run(cfg, c.as_mut())
}

/// The measurement noise and bias of experiments 2 and 3 (a JR3-like
/// sensor after its internal filter), N.
pub const NOISE_STD: [f64; 3] = [0.15, 0.15, 0.3];
/// The sensor bias of experiments 2 and 3, N.
pub const SENSOR_BIAS: [f64; 3] = [0.8, -0.5, 2.0];

/// Experiment 1's run of one scenario.
#[derive(Clone, Debug)]
pub struct Exp1Run {
    /// The run.
    pub result: RunResult,
    /// Force error before rejection is switched on (steady state), N.
    pub before: Option<WindowStats>,
    /// The window of `before`, `[t0, t1)` s.
    pub before_window: (f64, f64),
    /// Force error with d1 rejected, after settling, N.
    pub after: Option<WindowStats>,
    /// The window of `after`, `[t0, t1)` s: from 2 s after rejection to
    /// the end of the run, or to 0.1 s before a stop (scenario 1 stops at
    /// the wrist's limit by design).
    pub after_window: (f64, f64),
}

/// One point of the steady-state check of the exact relation.
#[derive(Clone, Copy, Debug)]
pub struct SteadyPoint {
    /// v_d, m/s.
    pub v_d: f64,
    /// K1, 1/s.
    pub k1: f64,
    /// K2, 1/s.
    pub k2: f64,
    /// R_eff, m.
    pub r_eff: f64,
    /// Modelled stiffness, N/m.
    pub k_stiff: f64,
    /// Simulated steady-state force error (mean over the window), N.
    pub simulated: f64,
    /// The exact steady state of this loop (with the robot's delay), N.
    pub exact: f64,
    /// The exact steady state with an ideal robot (no delay: the issue's
    /// formula), N.
    pub ideal: f64,
    /// The robot's effective delay used for `exact`, s.
    pub t_delay: f64,
    /// The misalignment of the exact steady state, rad.
    pub delta: f64,
    /// Eq. 33, N.
    pub eq33: f64,
}

impl SteadyPoint {
    /// `(simulated - exact) / exact`.
    pub fn relative_error(&self) -> f64 {
        (self.simulated - self.exact) / self.exact
    }
}

/// Experiment 1.
#[derive(Clone, Debug)]
pub struct Exp1 {
    /// Scenario 1.
    pub s1: Exp1Run,
    /// Scenario 2.
    pub s2: Exp1Run,
    /// Scenario 1 at the paper's values: simulated vs exact vs eq. 33.
    pub paper_point: SteadyPoint,
}

/// Window of the steady state before rejection, s.
pub const STEADY_WINDOW: (f64, f64) = (3.5, 5.0);

fn exp1_config(scenario: Scenario, tweak: Tweak<'_>) -> RunConfig {
    let mut c = RunConfig {
        scenario,
        duration: match scenario {
            Scenario::One => 15.0,
            Scenario::Two => 36.0,
        },
        ..RunConfig::default()
    };
    c.sequence.v_d = 0.04;
    c.sequence.rejection = Rejection::D1;
    c.sequence.reject_at = 5.0;
    tweak(&mut c);
    c
}

fn r_eff_of(c: &RunConfig) -> f64 {
    match c.cell.contour {
        ContourSpec::Circle { r_eff } => r_eff,
        ContourSpec::Complex | ContourSpec::Custom(_) => f64::NAN,
    }
}

/// The steady state of scenario 1 without rejection for one combination.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn steady_point(cfg: &RunConfig, backend: Backend) -> Result<SteadyPoint, RunError> {
    let mut c = cfg.clone();
    c.sequence.reject_at = f64::INFINITY;
    c.duration = c.duration.min(STEADY_WINDOW.1 + 0.5);
    let r = run_with(&c, backend)?;
    let (t0, t1) = STEADY_WINDOW;
    let t1 = r.stop.as_ref().map_or(t1, |s| t1.min(s.time() - 0.1));
    let simulated = r
        .stats(t0, t1, |row| row.force_error)
        .map_or(f64::NAN, |s| s.mean);
    let p = &c.params;
    let r_eff = r_eff_of(&c);
    let args = (
        c.sequence.v_d,
        p.k[0],
        p.k[1],
        r_eff,
        p.k_stiff,
        c.cell.k_true,
        c.sequence.f_d,
    );
    let (exact, delta) = exact_steady_state(
        args.0,
        args.1,
        args.2,
        args.3,
        args.4,
        args.5,
        args.6,
        loop_delay(&c),
    );
    let (ideal, _) =
        exact_steady_state(args.0, args.1, args.2, args.3, args.4, args.5, args.6, 0.0);
    Ok(SteadyPoint {
        v_d: c.sequence.v_d,
        k1: p.k[0],
        k2: p.k[1],
        r_eff,
        k_stiff: p.k_stiff,
        simulated,
        exact,
        ideal,
        t_delay: loop_delay(&c),
        delta,
        eq33: eq33(c.sequence.v_d, p.k[0], p.k[1], r_eff, p.k_stiff),
    })
}

/// Other combinations of `(v_d, K1, K2, R_eff, K_stiff)` for the exact
/// relation, misalignments from 0.15 to 0.31 rad.
pub const STEADY_COMBINATIONS: [(f64, f64, f64, f64, f64); 5] = [
    (0.03, 3.0, 5.0, 0.065, 2500.0),
    (0.05, 3.0, 5.0, 0.065, 2500.0),
    (0.04, 2.0, 5.0, 0.10, 2500.0),
    (0.04, 3.0, 6.0, 0.065, 4000.0),
    (0.045, 2.5, 5.0, 0.06, 2500.0),
];

/// The steady state of every combination of [`STEADY_COMBINATIONS`].
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn steady_sweep(backend: Backend, tweak: Tweak<'_>) -> Result<Vec<SteadyPoint>, RunError> {
    STEADY_COMBINATIONS
        .iter()
        .map(|&(v_d, k1, k2, r_eff, k_stiff)| {
            let mut c = exp1_config(Scenario::One, tweak);
            c.sequence.v_d = v_d;
            c.params.k[0] = k1;
            c.params.k[1] = k2;
            c.params.k_stiff = k_stiff;
            c.cell.contour = ContourSpec::Circle { r_eff };
            steady_point(&c, backend)
        })
        .collect()
}

/// Experiment 1: circle, 4 cm/s, scenario 1 vs 2, d1 rejected from t = 5 s.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn exp1(backend: Backend, tweak: Tweak<'_>) -> Result<Exp1, RunError> {
    let one = |scenario| -> Result<Exp1Run, RunError> {
        let c = exp1_config(scenario, tweak);
        let result = run_with(&c, backend)?;
        let end = result
            .stop
            .as_ref()
            .map_or(f64::INFINITY, |s| s.time() - 0.1);
        let (t0, t1) = STEADY_WINDOW;
        let before_window = (t0, t1.min(c.sequence.reject_at).min(end));
        let before = result.stats(before_window.0, before_window.1, |r| r.force_error);
        let after_window = (
            c.sequence.reject_at + 2.0,
            end.min(result.end_time() + c.dt),
        );
        let after = result.stats(after_window.0, after_window.1, |r| r.force_error);
        Ok(Exp1Run {
            result,
            before,
            before_window,
            after,
            after_window,
        })
    };
    let s1 = one(Scenario::One)?;
    let s2 = one(Scenario::Two)?;
    let paper_point = steady_point(&exp1_config(Scenario::One, tweak), backend)?;
    Ok(Exp1 {
        s1,
        s2,
        paper_point,
    })
}

/// The seeds of the sensor noise every noisy result is reported over
/// (experiments 2 and 3): the first is the cell's default, whose runs the
/// figures and CSV logs show.
pub const SEEDS: [u64; 5] = [1, 2, 3, 1234, 4242];

/// Median, smallest and largest of a result over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// Median (the mean of the middle two for an even count).
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Number of values (NaN values are left out).
    pub n: usize,
}

impl Spread {
    /// The spread of the finite `values`; `None` if there are none.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Spread> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Spread {
            median,
            min: v[0],
            max: v[n - 1],
            n,
        })
    }

    /// `median (min .. max)` with `decimals` decimals, each value times
    /// `scale` (the range in the order of the scaled values); the median
    /// alone for one value.
    pub fn text(&self, scale: f64, decimals: usize) -> String {
        self.format(scale, decimals, false)
    }

    /// [`text`](Self::text) with an explicit sign on every value.
    pub fn signed_text(&self, scale: f64, decimals: usize) -> String {
        self.format(scale, decimals, true)
    }

    fn format(&self, scale: f64, decimals: usize, signed: bool) -> String {
        let f = |v: f64| {
            if signed {
                format!("{:+.*}", decimals, v * scale)
            } else {
                format!("{:.*}", decimals, v * scale)
            }
        };
        if self.n == 1 {
            return f(self.median);
        }
        let (a, b) = if scale < 0.0 {
            (self.max, self.min)
        } else {
            (self.min, self.max)
        };
        format!("{} ({} .. {})", f(self.median), f(a), f(b))
    }
}

/// A signal's statistics over a stated window `[t0, t1]` of the following
/// phase, or the stop that cut the run short of the window's end (then no
/// statistics: a truncated window is not reported as if it were whole).
#[derive(Clone, Debug, PartialEq)]
pub struct Windowed {
    /// The window, s.
    pub window: (f64, f64),
    /// Statistics over the whole window; `None` if the run stopped before
    /// `window.1` (see `stop`) or the window holds no tick.
    pub stats: Option<WindowStats>,
    /// The stop that ended the run before `window.1`.
    pub stop: Option<StopCause>,
}

impl Windowed {
    /// `signal` of `r` over `[t0, t1]` (`t1 = ∞`: to the end of the run,
    /// stated as the run's last tick).
    pub fn of(r: &RunResult, t0: f64, t1: f64, signal: impl Fn(&LogRow) -> f64) -> Windowed {
        let stop = r.stop.clone().filter(|s| s.time() < t1);
        let t1 = if t1.is_finite() { t1 } else { r.end_time() };
        let stats = if stop.is_some() {
            None
        } else {
            // The last tick of a run that ends at t1 belongs to the window.
            r.stats(t0, t1 + 1e-9, signal)
        };
        Windowed {
            window: (t0, t1),
            stats,
            stop,
        }
    }

    /// `[t0, t1] s` (both ends' ticks included).
    pub fn window_text(&self) -> String {
        format!("[{:.2}, {:.2}] s", self.window.0, self.window.1)
    }

    /// What a report says in place of the statistics: the stop (`contact
    /// lost at t = ... s`), or that the window was empty.
    pub fn missing_text(&self) -> String {
        match &self.stop {
            Some(s) => format!("{s} (no statistics: window {})", self.window_text()),
            None => format!("no tick in window {}", self.window_text()),
        }
    }
}

/// Standard deviation of the signal about its mean over the window (the
/// ripple and noise, without the constant offset): `sqrt(rms² − mean²)`.
pub fn std_dev(s: &WindowStats) -> f64 {
    (s.rms * s.rms - s.mean * s.mean).max(0.0).sqrt()
}

/// One run of experiment 2.
#[derive(Clone, Debug)]
pub struct Exp2Run {
    /// What was rejected.
    pub rejection: Rejection,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// The run.
    pub result: RunResult,
    /// The force error over [`EXP2_WINDOW_START`] to the run's duration.
    pub error: Windowed,
}

/// Experiment 2's runs: every rejection at every seed.
#[derive(Clone, Debug)]
pub struct Exp2 {
    /// The seeds, in order (the first one's runs are the figures').
    pub seeds: Vec<u64>,
    /// The runs, for each seed none, d1, d1+d2.
    pub runs: Vec<Exp2Run>,
}

impl Exp2 {
    /// The runs with `rejection`, in seed order.
    pub fn of(&self, rejection: Rejection) -> impl Iterator<Item = &Exp2Run> {
        self.runs.iter().filter(move |r| r.rejection == rejection)
    }

    /// The first seed's run with `rejection` (the figures' run).
    pub fn first(&self, rejection: Rejection) -> Option<&Exp2Run> {
        self.of(rejection).next()
    }

    /// RMS force error of the first seed's run with `rejection` over the
    /// whole window (`None` if it stopped).
    pub fn rms(&self, rejection: Rejection) -> Option<f64> {
        self.first(rejection)
            .and_then(|r| r.error.stats.map(|s| s.rms))
    }

    /// `metric` of the force error over the seeds whose run with
    /// `rejection` kept contact over the whole window.
    pub fn spread(&self, rejection: Rejection, metric: fn(&WindowStats) -> f64) -> Option<Spread> {
        Spread::of(
            self.of(rejection)
                .filter_map(|r| r.error.stats.as_ref().map(metric)),
        )
    }

    /// The runs with `rejection` that stopped before the window's end.
    pub fn stopped(&self, rejection: Rejection) -> Vec<(u64, StopCause)> {
        self.of(rejection)
            .filter_map(|r| r.error.stop.clone().map(|s| (r.seed, s)))
            .collect()
    }

    /// Per seed, `1 − metric(d1+d2) / metric(d1)` (both runs complete).
    pub fn reduction(&self, metric: fn(&WindowStats) -> f64) -> Option<Spread> {
        Spread::of(self.seeds.iter().map(|&seed| {
            let m = |rej| {
                self.of(rej)
                    .find(|r| r.seed == seed)
                    .and_then(|r| r.error.stats.as_ref().map(metric))
                    .unwrap_or(f64::NAN)
            };
            1.0 - m(Rejection::D1D2) / m(Rejection::D1)
        }))
    }
}

/// Start of experiment 2's statistics window, s (rejection on at 5 s); the
/// window ends at the run's duration.
pub const EXP2_WINDOW_START: f64 = 10.0;

/// The unmodelled effects of experiment 2: a tool eccentricity (the true
/// roller centre is 1 mm off the modelled `{tcp}` along `x_tcp`, and the
/// roller turns about an axle 0.5 mm off its centre) and a directional
/// variation of the contact stiffness (+-20 %, once per revolution).
pub fn exp2_config(rejection: Rejection, tweak: Tweak<'_>) -> RunConfig {
    let mut c = RunConfig {
        scenario: Scenario::Two,
        duration: 46.0,
        cell: CellConfig {
            contour: ContourSpec::Circle { r_eff: 0.065 },
            noise_std: NOISE_STD,
            sensor_bias: SENSOR_BIAS,
            stiffness_variation: Some(StiffnessVariation {
                amplitude: 0.2,
                harmonic: 1,
                phase: 0.0,
            }),
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.cell.tool.eccentricity = [0.001, 0.0, 0.0];
    c.cell.tool.rolling_eccentricity = 0.0005;
    c.sequence.v_d = 0.04;
    c.sequence.rejection = rejection;
    c.sequence.reject_at = 5.0;
    tweak(&mut c);
    c
}

/// Experiment 2: circle, several revolutions, scenario 2, none vs d1 vs
/// d1+d2 with an unmodelled effect, at each of `seeds` (the seed is set
/// before `tweak`, so a tweak that sets it wins).
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn exp2(backend: Backend, tweak: Tweak<'_>, seeds: &[u64]) -> Result<Exp2, RunError> {
    let mut runs = Vec::new();
    for &seed in seeds {
        for rej in [Rejection::None, Rejection::D1, Rejection::D1D2] {
            let c = exp2_config(rej, &|c: &mut RunConfig| {
                c.cell.seed = seed;
                tweak(c);
            });
            let result = run_with(&c, backend)?;
            let error = Windowed::of(&result, EXP2_WINDOW_START, c.duration, |row| {
                row.force_error
            });
            runs.push(Exp2Run {
                rejection: rej,
                seed: c.cell.seed,
                result,
                error,
            });
        }
    }
    Ok(Exp2 {
        seeds: seeds.to_vec(),
        runs,
    })
}

/// The force ripple the rolling eccentricity leaves, measured.
#[derive(Clone, Copy, Debug)]
pub struct RollingRipple {
    /// Mean speed of the contact point along the contour over the window,
    /// m/s (from the log's arc length).
    pub s_dot: f64,
    /// Roller radius, m.
    pub roller_radius: f64,
    /// Radius of the contour, m.
    pub contour_radius: f64,
    /// The rate the eccentric offset turns against the contact normal,
    /// `ṡ / r`, rad/s (the rolling kinematics).
    pub expected: f64,
    /// What leaving out the turn of the normal gives, `ṡ (1/r − 1/R)`,
    /// rad/s.
    pub without_normal_turn: f64,
    /// The dominant angular frequency of the true force error between
    /// 1 and 6 rad/s, rad/s.
    pub measured: f64,
    /// Its amplitude, N.
    pub amplitude: f64,
    /// The window, s.
    pub window: (f64, f64),
}

/// The dominant angular frequency (rad/s) in `[w_lo, w_hi]` of `signal`
/// over the rows with `t0 <= t < t1` (mean removed; a scan of the discrete
/// Fourier sum at 1e-3 rad/s steps, refined by a parabola through the
/// peak), and its amplitude. `None` with fewer than 16 samples.
pub fn dominant_frequency(
    rows: &[LogRow],
    (t0, t1): (f64, f64),
    (w_lo, w_hi): (f64, f64),
    signal: impl Fn(&LogRow) -> f64,
) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.t >= t0 && r.t < t1)
        .map(|r| (r.t, signal(r)))
        .collect();
    if pts.len() < 16 {
        return None;
    }
    let n = pts.len() as f64;
    let mean = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let power = |w: f64| {
        let (mut re, mut im) = (0.0, 0.0);
        for &(t, y) in &pts {
            let (s, c) = (w * t).sin_cos();
            re += (y - mean) * c;
            im -= (y - mean) * s;
        }
        re.hypot(im)
    };
    let step = 1e-3;
    let k_max = ((w_hi - w_lo) / step).ceil() as usize;
    let (mut best_k, mut best) = (0, f64::NEG_INFINITY);
    let mut values = Vec::with_capacity(k_max + 1);
    for k in 0..=k_max {
        let p = power(w_lo + step * k as f64);
        values.push(p);
        if p > best {
            best = p;
            best_k = k;
        }
    }
    let mut w = w_lo + step * best_k as f64;
    if best_k > 0 && best_k < k_max {
        let (a, b, c) = (values[best_k - 1], values[best_k], values[best_k + 1]);
        let d = a - 2.0 * b + c;
        if d < 0.0 {
            w += step * 0.5 * (a - c) / d;
        }
    }
    Some((w, 2.0 * power(w) / n))
}

/// The rolling eccentricity's ripple on its own: experiment 2's d1+d2 run
/// with only the 0.5 mm rolling eccentricity (no stiffness variation, no
/// static eccentricity, no noise or bias), over experiment 2's window.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn rolling_ripple(backend: Backend, tweak: Tweak<'_>) -> Result<RollingRipple, RunError> {
    let mut c = exp2_config(Rejection::D1D2, tweak);
    c.cell.stiffness_variation = None;
    c.cell.tool.eccentricity = [0.0; 3];
    c.cell.noise_std = [0.0; 3];
    c.cell.sensor_bias = [0.0; 3];
    let r = run_with(&c, backend)?;
    let window = (EXP2_WINDOW_START, r.end_time());
    let in_window: Vec<&LogRow> = r
        .rows
        .iter()
        .filter(|row| row.t >= window.0 && row.t <= window.1)
        .collect();
    let s_dot = match (in_window.first(), in_window.last()) {
        (Some(a), Some(b)) if b.t > a.t => (b.s - a.s) / (b.t - a.t),
        _ => f64::NAN,
    };
    let roller = c.cell.roller_radius;
    let big_r = r_eff_of(&c) - roller;
    let (measured, amplitude) =
        dominant_frequency(&r.rows, (window.0, window.1 + 1e-9), (1.0, 6.0), |row| {
            row.true_force_error
        })
        .unwrap_or((f64::NAN, f64::NAN));
    Ok(RollingRipple {
        s_dot,
        roller_radius: roller,
        contour_radius: big_r,
        expected: s_dot / roller,
        without_normal_turn: s_dot * (1.0 / roller - 1.0 / big_r),
        measured,
        amplitude,
        window,
    })
}

/// The prefilter's lag of the force direction in scenario 2, measured on
/// a run, against the force error it predicts.
#[derive(Clone, Copy, Debug)]
pub struct FilterLag {
    /// Rate of the contact force's direction in `{sensor}`, rad/s
    /// (least-squares slope of its unwrapped angle over the window; the
    /// sensor's bias, which the run removes, is removed here too).
    pub rate: f64,
    /// Mean rate of the contact normal in `{w}` over the window, rad/s.
    pub normal_rate: f64,
    /// The window, s.
    pub window: (f64, f64),
    /// The prefilter's group delay at zero frequency, s (`1 / (2 π f_c)`
    /// for a first-order filter).
    pub group_delay: f64,
    /// `rate × group_delay`, rad: the linear estimate of the lag.
    pub lag_linear: f64,
    /// The prefilter's phase lag at `rate`, rad (from its coefficients:
    /// what a linear filter does to a vector turning at a constant rate).
    pub lag: f64,
    /// The angle `{tf}` turns during the robot's command delay,
    /// `rate × loop_delay`, rad.
    pub delay_angle: f64,
    /// The force error this misalignment leaves with d1 rejected:
    /// `K_stiff v_d tan(lag + delay_angle) / K2`, N.
    pub predicted: f64,
    /// The run's mean force error over the window, N.
    pub simulated: f64,
}

impl FilterLag {
    /// `(simulated − predicted) / predicted`.
    pub fn relative_error(&self) -> f64 {
        (self.simulated - self.predicted) / self.predicted
    }
}

/// Phase lag (rad) of `cfg`'s prefilter for a signal turning at `omega`
/// rad/s, and its group delay at zero frequency (s).
///
/// # Errors
/// [`RunError::Setting`] for an invalid filter.
pub fn prefilter_lag(cfg: &RunConfig, omega: f64) -> Result<(f64, f64), RunError> {
    if cfg.prefilter_order == 0 {
        return Ok((0.0, 0.0));
    }
    let f =
        tfa_runtime::filter::LowPass::<1>::new(cfg.prefilter_order, cfg.prefilter_cutoff, cfg.dt)
            .map_err(|e| RunError::Setting(e.to_string()))?;
    let phase = |w: f64| -> f64 {
        // H(z) at z = exp(j w dt), section by section.
        let (s1, c1) = (w * cfg.dt).sin_cos();
        let (s2, c2) = (2.0 * w * cfg.dt).sin_cos();
        let mut arg = 0.0;
        for [b0, b1, b2, a1, a2] in f.sections() {
            let num = (b0 + b1 * c1 + b2 * c2, -(b1 * s1 + b2 * s2));
            let den = (1.0 + a1 * c1 + a2 * c2, -(a1 * s1 + a2 * s2));
            arg += num.1.atan2(num.0) - den.1.atan2(den.0);
        }
        -arg
    };
    let w0 = 1e-4;
    Ok((phase(omega), phase(w0) / w0))
}

/// Measures the prefilter's lag on a scenario-2 run `r` of `cfg` with d1
/// rejected, over `window`, and the force error it predicts.
///
/// # Errors
/// [`RunError::Setting`] for an invalid filter.
pub fn filter_lag(
    cfg: &RunConfig,
    r: &RunResult,
    window: (f64, f64),
) -> Result<FilterLag, RunError> {
    let b = cfg.cell.sensor_bias;
    let rows: Vec<&LogRow> = r
        .rows
        .iter()
        .filter(|row| row.phase == Phase::Follow.index() && row.t >= window.0 && row.t < window.1)
        .collect();
    // Least squares of the unwrapped direction angle against time.
    let (mut prev, mut unwrapped) = (f64::NAN, 0.0);
    let (mut st, mut sa, mut stt, mut sta) = (0.0, 0.0, 0.0, 0.0);
    let mut normal = 0.0;
    for row in &rows {
        let a = (row.f_sensor[1] - b[1]).atan2(row.f_sensor[0] - b[0]);
        if prev.is_finite() {
            let d = a - prev;
            unwrapped += d.sin().atan2(d.cos());
        }
        prev = a;
        st += row.t;
        sa += unwrapped;
        stt += row.t * row.t;
        sta += row.t * unwrapped;
        normal += row.d1_actual;
    }
    let n = rows.len() as f64;
    let rate = ((n * sta - st * sa) / (n * stt - st * st)).abs();
    let (lag, group_delay) = prefilter_lag(cfg, rate)?;
    let delay_angle = rate * loop_delay(cfg);
    let p = &cfg.params;
    let predicted = p.k_stiff * cfg.sequence.v_d * (lag + delay_angle).tan() / p.k[1];
    let simulated = r
        .stats(window.0, window.1, |row| row.force_error)
        .map_or(f64::NAN, |s| s.mean);
    Ok(FilterLag {
        rate,
        normal_rate: normal / n,
        window,
        group_delay,
        lag_linear: rate * group_delay,
        lag,
        delay_angle,
        predicted,
        simulated,
    })
}

/// The prefilter's lag measured on experiment 1's noise-free scenario-2
/// run with d1 (over [`Exp1Run::after_window`], if `e1` is given) and on
/// each seed's d1 run of experiment 2 that kept contact (over its
/// window).
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn filter_lags(
    e1: Option<&Exp1>,
    e2: &Exp2,
    tweak: Tweak<'_>,
) -> Result<(Option<FilterLag>, Vec<FilterLag>), RunError> {
    let one = match e1 {
        Some(e1) => Some(filter_lag(
            &exp1_config(Scenario::Two, tweak),
            &e1.s2.result,
            e1.s2.after_window,
        )?),
        None => None,
    };
    let mut per_seed = Vec::new();
    for run in e2.of(Rejection::D1) {
        if run.error.stats.is_none() {
            continue;
        }
        let c = exp2_config(Rejection::D1, &|c: &mut RunConfig| {
            c.cell.seed = run.seed;
            tweak(c);
        });
        let w = (run.error.window.0, run.error.window.1 + 1e-9);
        per_seed.push(filter_lag(&c, &run.result, w)?);
    }
    Ok((one, per_seed))
}

/// dhat1 against its ground truth on one arc of the complex contour.
#[derive(Clone, Copy, Debug)]
pub struct ArcEstimate {
    /// Segment index.
    pub segment: usize,
    /// Signed effective radius, m (negative: concave).
    pub r_eff: f64,
    /// Ground truth `v_d / R_eff`, rad/s.
    pub truth: f64,
    /// Mean estimate after settling, rad/s.
    pub estimate: f64,
    /// Mean actual rate of the contact normal over the same ticks, rad/s.
    pub actual: f64,
    /// Samples averaged.
    pub n: usize,
}

impl ArcEstimate {
    /// `(estimate - truth) / truth`.
    pub fn relative_error(&self) -> f64 {
        (self.estimate - self.truth) / self.truth
    }

    /// `(estimate - actual) / actual`.
    pub fn error_to_actual(&self) -> f64 {
        (self.estimate - self.actual) / self.actual
    }
}

/// Experiment 3's RMS force errors at one seed, at 2 cm/s.
#[derive(Clone, Debug)]
pub struct Exp3Rms {
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Without rejection: the force error over the following phase (one
    /// revolution).
    pub none: Windowed,
    /// With d1 and d2 rejected.
    pub both: Windowed,
    /// Worst `|relative error|` of dhat1 against `v_d / R_eff` over the
    /// arcs (with rejection), and against the actual rate of the normal.
    pub arcs_worst: (f64, f64),
    /// Number of arcs seen.
    pub arcs_seen: usize,
}

impl Exp3Rms {
    /// `1 − rms_with / rms_without` (NaN if either run stopped).
    pub fn reduction(&self) -> f64 {
        match (&self.none.stats, &self.both.stats) {
            (Some(a), Some(b)) => 1.0 - b.rms / a.rms,
            _ => f64::NAN,
        }
    }
}

/// The highest contact-keeping speed of one configuration at one seed,
/// found by bisection.
#[derive(Clone, Debug, PartialEq)]
pub struct TopSpeed {
    /// What was rejected.
    pub rejection: Rejection,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// The highest speed tried that kept contact over one revolution, m/s.
    pub kept: f64,
    /// The lowest speed tried above it that did not, m/s (`∞` if even
    /// [`TOP_SPEED_BRACKET`]'s upper end kept contact).
    pub lost: f64,
    /// Every speed tried, in order, and whether it kept contact.
    pub tried: Vec<(f64, bool)>,
}

/// Experiment 3.
#[derive(Clone, Debug)]
pub struct Exp3 {
    /// The seeds, in order (the first one's runs are the figures').
    pub seeds: Vec<u64>,
    /// Without rejection, first seed.
    pub none: RunResult,
    /// With d1 and d2 rejected, first seed.
    pub both: RunResult,
    /// RMS force errors per seed.
    pub rms: Vec<Exp3Rms>,
    /// dhat1 per arc (with rejection, first seed).
    pub arcs: Vec<ArcEstimate>,
    /// Top speeds per configuration and seed (none first, then d1+d2, each
    /// in seed order).
    pub top: Vec<TopSpeed>,
}

impl Exp3 {
    /// The RMS force error without (`with = false`) or with rejection over
    /// the seeds whose run did not stop.
    pub fn rms_spread(&self, with: bool) -> Option<Spread> {
        Spread::of(self.rms.iter().map(|r| {
            let w = if with { &r.both } else { &r.none };
            w.stats.map_or(f64::NAN, |s| s.rms)
        }))
    }

    /// The RMS reduction over the seeds.
    pub fn reduction_spread(&self) -> Option<Spread> {
        Spread::of(self.rms.iter().map(Exp3Rms::reduction))
    }

    /// The top speeds with `rejection`, in seed order.
    pub fn top_of(&self, rejection: Rejection) -> impl Iterator<Item = &TopSpeed> {
        self.top.iter().filter(move |t| t.rejection == rejection)
    }

    /// Median and range of the top speed with `rejection`, m/s.
    pub fn top_spread(&self, rejection: Rejection) -> Option<Spread> {
        Spread::of(self.top_of(rejection).map(|t| t.kept))
    }

    /// Per seed, `top(d1+d2) / top(none) − 1`.
    pub fn gain_spread(&self) -> Option<Spread> {
        Spread::of(self.seeds.iter().map(|&seed| {
            let top = |rej| {
                self.top_of(rej)
                    .find(|t| t.seed == seed)
                    .map_or(f64::NAN, |t| t.kept)
            };
            top(Rejection::D1D2) / top(Rejection::None) - 1.0
        }))
    }
}

/// Settling time skipped at the start of each arc, s.
pub const ARC_SETTLE: f64 = 1.0;

/// Experiment 3's run with `rejection` at `v_d`: one revolution of the
/// complex contour, scenario 2, rejection (if any) from the start.
pub fn exp3_config(rejection: Rejection, v_d: f64, tweak: Tweak<'_>) -> RunConfig {
    let mut c = RunConfig {
        scenario: Scenario::Two,
        duration: 200.0,
        revolutions: Some(1.0),
        cell: CellConfig {
            contour: ContourSpec::Complex,
            noise_std: NOISE_STD,
            sensor_bias: SENSOR_BIAS,
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.sequence.v_d = v_d;
    c.sequence.rejection = rejection;
    c.sequence.reject_at = 0.0;
    tweak(&mut c);
    c
}

/// The speeds the top-speed bisection starts from, m/s: the lower end
/// must keep contact, the upper end is expected not to.
pub const TOP_SPEED_BRACKET: (f64, f64) = (0.01, 0.10);

/// The width the top-speed bisection stops at, m/s (1 mm/s).
pub const TOP_SPEED_RESOLUTION: f64 = 0.001;

/// Whether a run of experiment 3 at `v_d` keeps contact over one
/// revolution.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn keeps_contact(
    rejection: Rejection,
    v_d: f64,
    seed: u64,
    backend: Backend,
    tweak: Tweak<'_>,
) -> Result<bool, RunError> {
    let mut c = exp3_config(rejection, v_d, &|c: &mut RunConfig| {
        c.cell.seed = seed;
        tweak(c);
    });
    // The bisection's speed wins over the caller's v_d.
    c.sequence.v_d = v_d;
    let r = run_with(&c, backend)?;
    Ok(r.stop.is_none() && r.revolutions >= 1.0)
}

/// The highest contact-keeping speed of experiment 3 with `rejection` at
/// `seed`: bisection of [`TOP_SPEED_BRACKET`] until the bracket is at
/// most [`TOP_SPEED_RESOLUTION`] wide. If the lower end loses contact the
/// result is `kept = 0`, `lost` = the lower end; if the upper end keeps
/// it, `kept` = the upper end, `lost = ∞`.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn top_speed(
    rejection: Rejection,
    seed: u64,
    backend: Backend,
    tweak: Tweak<'_>,
) -> Result<TopSpeed, RunError> {
    let mut tried = Vec::new();
    let kept = |v: f64, tried: &mut Vec<(f64, bool)>| -> Result<bool, RunError> {
        let k = keeps_contact(rejection, v, seed, backend, tweak)?;
        tried.push((v, k));
        Ok(k)
    };
    let (mut lo, mut hi) = TOP_SPEED_BRACKET;
    let done = |kept: f64, lost: f64, tried: Vec<(f64, bool)>| TopSpeed {
        rejection,
        seed,
        kept,
        lost,
        tried,
    };
    if !kept(lo, &mut tried)? {
        return Ok(done(0.0, lo, tried));
    }
    if kept(hi, &mut tried)? {
        return Ok(done(hi, f64::INFINITY, tried));
    }
    while hi - lo > TOP_SPEED_RESOLUTION {
        let mid = 0.5 * (lo + hi);
        if kept(mid, &mut tried)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(done(lo, hi, tried))
}

/// Experiment 3: complex contour, 2 cm/s, none vs d1+d2 at each of
/// `seeds` (RMS force error, dhat1 per arc) and the top speed of each
/// configuration at each seed by bisection. `progress` is called after
/// each bisection with `(done, total)`.
///
/// # Errors
/// [`RunError`] for invalid settings.
pub fn exp3(
    backend: Backend,
    tweak: Tweak<'_>,
    seeds: &[u64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Exp3, RunError> {
    let mut firsts = None;
    let mut arcs = Vec::new();
    let mut rms = Vec::new();
    for &seed in seeds {
        let seeded = |rej| {
            exp3_config(rej, 0.02, &|c: &mut RunConfig| {
                c.cell.seed = seed;
                tweak(c);
            })
        };
        let c_both = seeded(Rejection::D1D2);
        let none = run_with(&seeded(Rejection::None), backend)?;
        let both = run_with(&c_both, backend)?;
        let window = |r: &RunResult| {
            Windowed::of(r, r.follow_time.unwrap_or(0.0), f64::INFINITY, |row| {
                row.force_error
            })
        };
        let a = arc_estimates(&both, c_both.sequence.v_d);
        let worst = |f: fn(&ArcEstimate) -> f64| a.iter().map(|x| f(x).abs()).fold(0.0, f64::max);
        rms.push(Exp3Rms {
            seed,
            none: window(&none),
            both: window(&both),
            arcs_worst: (
                worst(ArcEstimate::relative_error),
                worst(ArcEstimate::error_to_actual),
            ),
            arcs_seen: a.len(),
        });
        if firsts.is_none() {
            arcs = a;
            firsts = Some((none, both));
        }
    }
    let Some((none, both)) = firsts else {
        return Err(RunError::Setting(
            "experiment 3 needs at least one seed".into(),
        ));
    };
    let total = 2 * seeds.len();
    let mut top = Vec::new();
    for rej in [Rejection::None, Rejection::D1D2] {
        for &seed in seeds {
            top.push(top_speed(rej, seed, backend, tweak)?);
            progress(top.len(), total);
        }
    }
    Ok(Exp3 {
        seeds: seeds.to_vec(),
        none,
        both,
        rms,
        arcs,
        top,
    })
}

/// Mean `xhat_u1_dot` on each arc of a complex-contour run at `v_d` after
/// [`ARC_SETTLE`], against `v_d / R_eff`.
pub fn arc_estimates(r: &RunResult, v_d: f64) -> Vec<ArcEstimate> {
    // Group consecutive rows by the segment in contact (d1_truth changes
    // from one segment to the next; lines have truth 0).
    let mut out: Vec<ArcEstimate> = Vec::new();
    let mut start: Option<(f64, f64)> = None; // (t entering, truth)
    let mut acc = (0.0, 0.0, 0usize);
    let mut segment = 0;
    let flush = |out: &mut Vec<ArcEstimate>, truth: f64, acc: (f64, f64, usize), segment: usize| {
        if truth != 0.0 && acc.2 > 0 {
            out.push(ArcEstimate {
                segment,
                r_eff: 0.0,
                truth,
                estimate: acc.0 / acc.2 as f64,
                actual: acc.1 / acc.2 as f64,
                n: acc.2,
            });
        }
    };
    for row in r
        .rows
        .iter()
        .filter(|row| row.phase == Phase::Follow.index())
    {
        match start {
            Some((_, truth)) if truth == row.d1_truth => {}
            _ => {
                if let Some((_, truth)) = start {
                    flush(&mut out, truth, acc, segment);
                    segment += 1;
                }
                start = Some((row.t, row.d1_truth));
                acc = (0.0, 0.0, 0);
            }
        }
        if let Some((t_in, _)) = start
            && row.t - t_in >= ARC_SETTLE
        {
            acc.0 += row.xhat_u_dot[0];
            acc.1 += row.d1_actual;
            acc.2 += 1;
        }
    }
    if let Some((_, truth)) = start {
        flush(&mut out, truth, acc, segment);
    }
    for a in &mut out {
        a.r_eff = v_d / a.truth;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_median_and_range_of_the_finite_values() {
        let s = Spread::of([3.0, 1.0, f64::NAN, 2.0]).unwrap_or_else(|| panic!("none"));
        assert_eq!((s.median, s.min, s.max, s.n), (2.0, 1.0, 3.0, 3));
        let s = Spread::of([4.0, 1.0, 2.0, 3.0]).unwrap_or_else(|| panic!("none"));
        assert_eq!(s.median, 2.5);
        assert_eq!(s.text(1.0, 1), "2.5 (1.0 .. 4.0)");
        // A negative scale keeps the range in the order of the scaled values.
        assert_eq!(s.signed_text(-10.0, 0), "-25 (-40 .. -10)");
        assert!(Spread::of([f64::NAN]).is_none());
        assert_eq!(
            Spread::of([0.5]).map(|s| s.text(100.0, 0)),
            Some("50".into())
        );
    }

    #[test]
    fn dominant_frequency_finds_a_sinusoid_under_a_slower_one() {
        let rows: Vec<LogRow> = (0..7200)
            .map(|k| {
                let t = 10.0 + 0.005 * f64::from(k);
                LogRow {
                    t,
                    force_error: 0.3 + 0.65 * (2.7731 * t + 0.4).sin() + 0.9 * (0.65 * t).cos(),
                    ..LogRow::default()
                }
            })
            .collect();
        let (w, a) = dominant_frequency(&rows, (10.0, 46.0), (1.0, 6.0), |r| r.force_error)
            .unwrap_or_else(|| panic!("none"));
        assert!((w - 2.7731).abs() < 2e-3, "{w}");
        assert!((a - 0.65).abs() < 0.03, "{a}");
        assert!(dominant_frequency(&rows[..10], (0.0, 99.0), (1.0, 6.0), |r| r.t).is_none());
    }

    #[test]
    fn a_first_order_prefilter_lags_a_turning_vector_by_atan_of_omega_tau() {
        let c = RunConfig::default();
        let (lag, tau) = prefilter_lag(&c, 0.644).unwrap_or_else(|e| panic!("{e}"));
        let tau_analog = 1.0 / (std::f64::consts::TAU * c.prefilter_cutoff);
        assert!((tau / tau_analog - 1.0).abs() < 1e-3, "{tau}");
        assert!((lag - (0.644 * tau_analog).atan()).abs() < 1e-3, "{lag}");
        let none = RunConfig {
            prefilter_order: 0,
            ..RunConfig::default()
        };
        assert_eq!(prefilter_lag(&none, 0.644).ok(), Some((0.0, 0.0)));
    }
}
