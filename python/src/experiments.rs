//! The simulator's paper experiments (`tfa_examples::paper_experiments`,
//! what `tfa-contour` prints) and single runs, their logs as numpy arrays.
//!
//! Every function takes the overrides `tfa-contour` takes, as keyword
//! arguments with `_` for `-` (`v_d=0.03`, `k1=2.0`, `noise=0.3`, ...),
//! checked by the same rules (`tfa_examples::contour_options::validate`):
//! a value out of range is a `ValueError` naming the option.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tfa_examples::contour_options::{Args, ContourKind, ControllerKind, Which, validate};
use tfa_examples::control::{Backend, Scenario};
use tfa_examples::paper_experiments::{self as pe, Exp1Run, SEEDS, SteadyPoint, Windowed};
use tfa_examples::run_log::LogRow;
use tfa_examples::sequence::Rejection;
use tfa_examples::simulated_run::{
    CellConfig, ContourSpec, RunConfig, RunError, RunResult, WindowStats,
};

/// The command line's settings from `backend` and keyword `overrides`.
fn args_of(which: Which, backend: &str, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Args> {
    use clap::Parser;
    let mut a = Args::try_parse_from(["tfa-contour"])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    a.experiment = which;
    a.controller = match backend {
        "generated" => ControllerKind::Generated,
        "interpreted" => ControllerKind::Interpreted,
        other => {
            return Err(PyValueError::new_err(format!(
                "backend `{other}`: expected \"generated\" or \"interpreted\""
            )));
        }
    };
    if let Some(o) = overrides {
        for (k, v) in o.iter() {
            let key: String = k.extract()?;
            set_option(&mut a, &key, &v)?;
        }
    }
    validate(&a).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a)
}

fn set_option(a: &mut Args, key: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let f = || -> PyResult<Option<f64>> { Ok(Some(v.extract::<f64>()?)) };
    match key {
        "v_d" => a.v_d = f()?,
        "f_d" => a.f_d = f()?,
        "k1" => a.k1 = f()?,
        "k2" => a.k2 = f()?,
        "k3" => a.k3 = f()?,
        "k4" => a.k4 = f()?,
        "k5" => a.k5 = f()?,
        "l1" => a.l1 = f()?,
        "l2" => a.l2 = f()?,
        "k_stiff" => a.k_stiff = f()?,
        "k_true" => a.k_true = f()?,
        "r_eff" => a.r_eff = f()?,
        "roller_radius" => a.roller_radius = f()?,
        "noise" => a.noise = f()?,
        "bias" => a.bias = f()?,
        "prefilter_order" => a.prefilter_order = Some(v.extract()?),
        "prefilter_cutoff" => a.prefilter_cutoff = f()?,
        "seed" => a.seed = Some(v.extract()?),
        "duration" => a.duration = f()?,
        "dt" => a.dt = f()?,
        "reject_at" => a.reject_at = f()?,
        "robot_lag" => a.robot_lag = f()?,
        "robot_delay" => a.robot_delay = Some(v.extract()?),
        "accel_limit" => a.accel_limit = f()?,
        "eccentricity" => a.eccentricity = f()?,
        "rolling_eccentricity" => a.rolling_eccentricity = f()?,
        "stiffness_variation" => a.stiffness_variation = f()?,
        "f_max" => a.f_max = f()?,
        "scenario" => a.scenario = Some(v.extract()?),
        "contour" => {
            let s: String = v.extract()?;
            a.contour = Some(match s.as_str() {
                "circle" => ContourKind::Circle,
                "complex" => ContourKind::Complex,
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "contour `{s}`: expected \"circle\" or \"complex\""
                    )));
                }
            });
        }
        "rejection" => {
            let s: String = v.extract()?;
            a.rejection = Some(Rejection::parse(&s).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "rejection `{s}`: expected none, d1, d2, d1+d2 or task"
                ))
            })?);
        }
        other => {
            return Err(PyTypeError::new_err(format!(
                "unexpected keyword argument `{other}` (the options are tfa-contour's: v_d, f_d, k1..k5, l1, l2, k_stiff, k_true, r_eff, roller_radius, noise, bias, prefilter_order, prefilter_cutoff, seed, duration, dt, reject_at, robot_lag, robot_delay, accel_limit, eccentricity, rolling_eccentricity, stiffness_variation, f_max; scenario, contour, rejection for run())"
            )));
        }
    }
    Ok(())
}

fn backend_of(a: &Args) -> Backend {
    a.backend()
}

fn run_error(e: RunError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The log of a run as a dict of numpy arrays, one entry per tick: the
/// run log's fields (`tfa_examples::run_log::LogRow`).
fn log_dict<'py>(py: Python<'py>, rows: &[LogRow]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&LogRow) -> f64| -> Bound<'py, PyArray1<f64>> {
        rows.iter().map(f).collect::<Vec<f64>>().into_pyarray(py)
    };
    let mat = |n: usize, f: &dyn Fn(&LogRow) -> Vec<f64>| -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = rows.iter().flat_map(f).collect();
        let a = Array2::from_shape_vec((rows.len(), n), flat)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py).into_any())
    };
    d.set_item("t", col(&|r| r.t))?;
    d.set_item(
        "phase",
        rows.iter()
            .map(|r| r.phase)
            .collect::<Vec<u8>>()
            .into_pyarray(py),
    )?;
    d.set_item("q", mat(6, &|r| r.q.to_vec())?)?;
    d.set_item("u", mat(6, &|r| r.u.to_vec())?)?;
    d.set_item("f_sensor", mat(3, &|r| r.f_sensor.to_vec())?)?;
    d.set_item("f_tf", mat(3, &|r| r.f_tf.to_vec())?)?;
    d.set_item("force_error", col(&|r| r.force_error))?;
    d.set_item("true_force", col(&|r| r.true_force))?;
    d.set_item("true_force_error", col(&|r| r.true_force_error))?;
    d.set_item("penetration", col(&|r| r.penetration))?;
    d.set_item("x_v", mat(2, &|r| r.x_v.to_vec())?)?;
    d.set_item("xhat_u", mat(2, &|r| r.xhat_u.to_vec())?)?;
    d.set_item("xhat_u_dot", mat(2, &|r| r.xhat_u_dot.to_vec())?)?;
    d.set_item("dhat", mat(2, &|r| r.dhat.to_vec())?)?;
    let reject: Vec<bool> = rows.iter().flat_map(|r| r.reject).collect();
    let reject = numpy::ndarray::Array2::from_shape_vec((rows.len(), 2), reject)
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    d.set_item("reject", reject.into_pyarray(py))?;
    d.set_item("normal_angle", col(&|r| r.normal_angle))?;
    d.set_item("s", col(&|r| r.s))?;
    d.set_item("d1_truth", col(&|r| r.d1_truth))?;
    d.set_item("d1_actual", col(&|r| r.d1_actual))?;
    Ok(d)
}

fn run_dict<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("controller", &r.controller)?;
    d.set_item("log", log_dict(py, &r.rows)?)?;
    d.set_item("stop", r.stop.as_ref().map(ToString::to_string))?;
    d.set_item("stop_time", r.stop.as_ref().map(|s| s.time()))?;
    d.set_item("contact_time", r.contact_time)?;
    d.set_item("follow_time", r.follow_time)?;
    d.set_item("revolutions", r.revolutions)?;
    d.set_item("contour_length", r.contour_length)?;
    Ok(d)
}

fn stats_dict<'py>(
    py: Python<'py>,
    s: Option<&WindowStats>,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(s) = s else { return Ok(None) };
    let d = PyDict::new(py);
    d.set_item("mean", s.mean)?;
    d.set_item("rms", s.rms)?;
    d.set_item("max_abs", s.max_abs)?;
    d.set_item("std", pe::std_dev(s))?;
    d.set_item("n", s.n)?;
    Ok(Some(d))
}

fn windowed_dict<'py>(py: Python<'py>, w: &Windowed) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("window", w.window)?;
    d.set_item("stats", stats_dict(py, w.stats.as_ref())?)?;
    d.set_item("stop", w.stop.as_ref().map(ToString::to_string))?;
    Ok(d)
}

fn exp1_run_dict<'py>(py: Python<'py>, r: &Exp1Run) -> PyResult<Bound<'py, PyDict>> {
    let d = run_dict(py, &r.result)?;
    d.set_item("before", stats_dict(py, r.before.as_ref())?)?;
    d.set_item("before_window", r.before_window)?;
    d.set_item("after", stats_dict(py, r.after.as_ref())?)?;
    d.set_item("after_window", r.after_window)?;
    Ok(d)
}

fn steady_dict<'py>(py: Python<'py>, p: &SteadyPoint) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("v_d", p.v_d)?;
    d.set_item("k1", p.k1)?;
    d.set_item("k2", p.k2)?;
    d.set_item("r_eff", p.r_eff)?;
    d.set_item("k_stiff", p.k_stiff)?;
    d.set_item("simulated", p.simulated)?;
    d.set_item("exact", p.exact)?;
    d.set_item("ideal", p.ideal)?;
    d.set_item("t_delay", p.t_delay)?;
    d.set_item("delta", p.delta)?;
    d.set_item("eq33", p.eq33)?;
    d.set_item("relative_error", p.relative_error())?;
    Ok(d)
}

/// Experiment 1 (circle, 4 cm/s, scenario 1 vs 2, d1 rejected from
/// t = 5 s; noise-free). Returns `{"s1": run, "s2": run, "paper_point":
/// steady}`: each run a dict with `log` (dict of numpy arrays, one entry
/// per tick: `t`, `phase`, `q` (n x 6), `u` (n x 6), `f_sensor`, `f_tf`
/// (n x 3), `force_error`, `true_force`, `true_force_error`,
/// `penetration`, `x_v`, `xhat_u`, `xhat_u_dot`, `dhat` (n x 2), `reject`
/// (n x 2 bool), `normal_angle`, `s`, `d1_truth`, `d1_actual`),
/// `controller`, `stop` (text or None), `stop_time`, `contact_time`,
/// `follow_time`, `revolutions`, `contour_length`, and the force error's
/// statistics `before` / `after` rejection (`mean`, `rms`, `max_abs`,
/// `std`, `n`) over `before_window` / `after_window`; `paper_point` is
/// scenario 1's steady state beside the exact relation and eq. 33.
#[pyfunction]
#[pyo3(signature = (backend = "generated", **overrides))]
pub fn exp1<'py>(
    py: Python<'py>,
    backend: &str,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = args_of(Which::One, backend, overrides)?;
    let e = py
        .detach(|| pe::exp1(backend_of(&a), &|c: &mut RunConfig| a.tweak(c)))
        .map_err(run_error)?;
    let d = PyDict::new(py);
    d.set_item("s1", exp1_run_dict(py, &e.s1)?)?;
    d.set_item("s2", exp1_run_dict(py, &e.s2)?)?;
    d.set_item("paper_point", steady_dict(py, &e.paper_point)?)?;
    Ok(d)
}

/// The exact steady-state relation at several parameter sets (scenario 1,
/// no rejection): a list of dicts `v_d`, `k1`, `k2`, `r_eff`, `k_stiff`,
/// `simulated` (mean force error over [3.5, 5.0) s), `exact`, `ideal`,
/// `t_delay`, `delta`, `eq33`, `relative_error`.
#[pyfunction]
#[pyo3(signature = (backend = "generated", **overrides))]
pub fn steady_sweep<'py>(
    py: Python<'py>,
    backend: &str,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyList>> {
    let a = args_of(Which::Steady, backend, overrides)?;
    let points = py
        .detach(|| pe::steady_sweep(backend_of(&a), &|c: &mut RunConfig| a.tweak(c)))
        .map_err(run_error)?;
    let l = PyList::empty(py);
    for p in &points {
        l.append(steady_dict(py, p)?)?;
    }
    Ok(l)
}

fn seeds_of(seeds: Option<Vec<u64>>) -> PyResult<Vec<u64>> {
    let seeds = seeds.unwrap_or_else(|| SEEDS.to_vec());
    if seeds.is_empty() {
        return Err(PyValueError::new_err("seeds: give at least one"));
    }
    Ok(seeds)
}

/// Experiment 2 (circle, scenario 2, none vs d1 vs d1+d2 with unmodelled
/// effects and sensor noise) at each of `seeds` (default the README's
/// five). Returns `{"seeds": [...], "runs": [...]}`, each run a dict as
/// `exp1`'s with `rejection` (`"none"`, `"d1"`, `"d1+d2"`), `seed` and
/// `error` (the force error over [10 s, duration]: `window`, `stats` or
/// None, `stop`).
#[pyfunction]
#[pyo3(signature = (backend = "generated", seeds = None, **overrides))]
pub fn exp2<'py>(
    py: Python<'py>,
    backend: &str,
    seeds: Option<Vec<u64>>,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = args_of(Which::Two, backend, overrides)?;
    let seeds = seeds_of(seeds)?;
    let e = py
        .detach(|| pe::exp2(backend_of(&a), &|c: &mut RunConfig| a.tweak(c), &seeds))
        .map_err(run_error)?;
    let d = PyDict::new(py);
    d.set_item("seeds", e.seeds.clone())?;
    let runs = PyList::empty(py);
    for r in &e.runs {
        let rd = run_dict(py, &r.result)?;
        rd.set_item("rejection", r.rejection.label())?;
        rd.set_item("seed", r.seed)?;
        rd.set_item("error", windowed_dict(py, &r.error)?)?;
        runs.append(rd)?;
    }
    d.set_item("runs", runs)?;
    Ok(d)
}

/// Experiment 3 (the complex contour, 2 cm/s, scenario 2, none vs d1+d2
/// from the start, sensor noise) at each of `seeds`: `"seeds"`, `"none"`
/// and `"both"` (the first seed's runs, as `exp1`'s), `"rms"` (per seed:
/// `seed`, `none`, `both` (the force error over the following phase:
/// `window`, `stats` or None, `stop`), `reduction`), `"arcs"` (dhat1 per
/// arc of the first seed's run with rejection: `segment`, `r_eff`,
/// `truth`, `estimate`, `actual`, `n`) and `"top"` (the highest
/// contact-keeping speed per configuration and seed, by bisection to
/// 1 mm/s: `rejection`, `seed`, `kept`, `lost`, m/s).
#[pyfunction]
#[pyo3(signature = (backend = "generated", seeds = None, **overrides))]
pub fn exp3<'py>(
    py: Python<'py>,
    backend: &str,
    seeds: Option<Vec<u64>>,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = args_of(Which::Three, backend, overrides)?;
    let seeds = seeds_of(seeds)?;
    let e = py
        .detach(|| {
            pe::exp3(
                backend_of(&a),
                &|c: &mut RunConfig| a.tweak(c),
                &seeds,
                &mut |_, _| {},
            )
        })
        .map_err(run_error)?;
    let d = PyDict::new(py);
    d.set_item("seeds", e.seeds.clone())?;
    d.set_item("none", run_dict(py, &e.none)?)?;
    d.set_item("both", run_dict(py, &e.both)?)?;
    let rms = PyList::empty(py);
    for r in &e.rms {
        let rd = PyDict::new(py);
        rd.set_item("seed", r.seed)?;
        rd.set_item("none", windowed_dict(py, &r.none)?)?;
        rd.set_item("both", windowed_dict(py, &r.both)?)?;
        rd.set_item("reduction", r.reduction())?;
        rms.append(rd)?;
    }
    d.set_item("rms", rms)?;
    d.set_item("arcs", arcs_list(py, &e.arcs)?)?;
    let top = PyList::empty(py);
    for t in &e.top {
        let td = PyDict::new(py);
        td.set_item("rejection", t.rejection.label())?;
        td.set_item("seed", t.seed)?;
        td.set_item("kept", t.kept)?;
        td.set_item("lost", t.lost)?;
        top.append(td)?;
    }
    d.set_item("top", top)?;
    Ok(d)
}

fn arcs_list<'py>(py: Python<'py>, arcs: &[pe::ArcEstimate]) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for a in arcs {
        let d = PyDict::new(py);
        d.set_item("segment", a.segment)?;
        d.set_item("r_eff", a.r_eff)?;
        d.set_item("truth", a.truth)?;
        d.set_item("estimate", a.estimate)?;
        d.set_item("actual", a.actual)?;
        d.set_item("n", a.n)?;
        l.append(d)?;
    }
    Ok(l)
}

/// One run on the simulated cell with `tfa-contour --experiment custom`'s
/// settings: `scenario` (1 or 2, default 2), `contour` (`"circle"`,
/// `"complex"`), `rejection` (`"none"`, `"d1"`, `"d2"`, `"d1+d2"`,
/// `"task"`; default d1+d2, switched on at `reject_at`) and every
/// override. Returns a run dict as `exp1`'s runs (no statistics).
#[pyfunction]
#[pyo3(signature = (backend = "generated", **overrides))]
pub fn run<'py>(
    py: Python<'py>,
    backend: &str,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let a = args_of(Which::Custom, backend, overrides)?;
    let mut c = RunConfig {
        scenario: if a.custom_scenario() == 1 {
            Scenario::One
        } else {
            Scenario::Two
        },
        cell: CellConfig {
            contour: match a.custom_contour() {
                ContourKind::Circle => ContourSpec::Circle { r_eff: 0.065 },
                ContourKind::Complex => ContourSpec::Complex,
            },
            ..CellConfig::default()
        },
        ..RunConfig::default()
    };
    c.sequence.rejection = a.custom_rejection();
    a.tweak(&mut c);
    let r = py
        .detach(|| pe::run_with(&c, backend_of(&a)))
        .map_err(run_error)?;
    run_dict(py, &r)
}
