//! The `f32` contour modules (`Precision::F32`) against their `f64` twins:
//! per row at random states (the rows' coefficients, sides and errors), one
//! tick's commands, and experiment 1's closed loop on the simulator, each
//! with its stated tolerance. Every figure is printed
//! (`cargo test --release -p tfa-tests --test f32_module -- --nocapture`).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_examples::control::Backend;
use tfa_examples::paper_experiments::{self as experiments, Exp1Run, no_tweak};
use tfa_examples::simulated_run::StopCause;
use tfa_generated::{contour_scenario2 as d, contour_scenario2_f32 as s};

/// Worst difference per row over the states.
#[derive(Default)]
struct RowError {
    /// Coefficients: `max_j |a32 - a64| / max_j |a64|`, worst state.
    coef: f64,
    /// Sides and the error: the largest `|v32 - v64|` over the states...
    diff: f64,
    /// ... and the largest `|v64|` (the row's range over the states).
    range: f64,
}

impl RowError {
    fn value(&self, v32: f32, v64: f64) -> (f64, f64) {
        if v32.is_infinite() && v64.is_infinite() && (v32 > 0.0) == (v64 > 0.0) {
            return (self.diff, self.range);
        }
        (
            self.diff.max((f64::from(v32) - v64).abs()),
            self.range.max(v64.abs()),
        )
    }

    /// Sides and error: the worst difference relative to the row's range.
    fn relative(&self) -> f64 {
        if self.range > 0.0 {
            self.diff / self.range
        } else {
            self.diff
        }
    }
}

/// One state for both modules: drawn in `f64`, rounded to `f32`, so that
/// both see the same (representable) inputs and only the arithmetic
/// differs.
pub(crate) fn state(r: &mut ChaCha8Rng) -> (d::Controller, d::Inputs, s::Controller, s::Inputs) {
    let q0 = tfa_examples::simulated_run::Q0;
    let q: [f32; 6] = core::array::from_fn(|j| (q0[j] + r.random_range(-0.3..0.3)) as f32);
    let x_v: [f32; 2] = core::array::from_fn(|_| r.random_range(-0.5f64..0.5) as f32);
    let xhat: [f32; 2] = core::array::from_fn(|_| r.random_range(-0.02f64..0.02) as f32);
    let f: [f32; 3] = core::array::from_fn(|_| r.random_range(-20.0f64..20.0) as f32);
    let (f_d, v_d) = (
        r.random_range(2.0f64..10.0) as f32,
        r.random_range(0.01f64..0.06) as f32,
    );
    let (m, r1, r2) = (r.random_bool(0.8), r.random_bool(0.5), r.random_bool(0.5));
    let mut c64 = d::Controller::new();
    c64.state.x_v = x_v.map(f64::from);
    c64.state.xhat_u = xhat.map(f64::from);
    let mut c32 = s::Controller::new();
    c32.state.x_v = x_v;
    c32.state.xhat_u = xhat;
    let i64 = d::Inputs {
        q: q.map(f64::from),
        dt: 0.004,
        f_d: f64::from(f_d),
        v_d: f64::from(v_d),
        f_s: f.map(f64::from),
        moving: m,
        reject_d1: r1,
        reject_d2: r2,
        ..d::Inputs::DEFAULT
    };
    let i32 = s::Inputs {
        q,
        dt: 0.004,
        f_d,
        v_d,
        f_s: f,
        moving: m,
        reject_d1: r1,
        reject_d2: r2,
        ..s::Inputs::DEFAULT
    };
    (c64, i64, c32, i32)
}

/// Coefficients, sides and errors of every row, at 2000 states: each
/// within its stated tolerance of the `f64` module's (the values on which
/// the two solves then run). Coefficients are compared with the row's
/// largest coefficient at the same state; sides and errors with the row's
/// range over the states (an error near zero is a difference of terms of
/// that size: the force error `K_stiff delta_n - f_d` of newtons).
#[test]
fn rows_agree_with_the_f64_module_within_the_stated_tolerances() {
    let mut r = ChaCha8Rng::seed_from_u64(32);
    let mut ctl = [(); d::M_C].map(|()| RowError::default());
    let mut est = [(); d::M_E].map(|()| RowError::default());
    let mut n = 0;
    for _ in 0..2000 {
        let (c64, i64, c32, i32) = state(&mut r);
        let (Ok(e64), Ok(e32)) = (c64.evaluate(&i64), c32.evaluate(&i32)) else {
            continue;
        };
        n += 1;
        for (i, e) in ctl.iter_mut().enumerate() {
            let (a64, a32) = (&e64.controller.a[i], &e32.controller.a[i]);
            let norm = a64.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a32.iter().zip(a64) {
                e.coef = e.coef.max((f64::from(*x) - y).abs() / norm.max(1e-300));
            }
            for (x, y) in [
                (e32.controller.row_lower[i], e64.controller.row_lower[i]),
                (e32.controller.row_upper[i], e64.controller.row_upper[i]),
                (e32.task_errors[i], e64.task_errors[i]),
            ] {
                (e.diff, e.range) = e.value(x, y);
            }
        }
        for (i, e) in est.iter_mut().enumerate() {
            let (a64, a32) = (&e64.estimator.a[i], &e32.estimator.a[i]);
            let norm = a64.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a32.iter().zip(a64) {
                e.coef = e.coef.max((f64::from(*x) - y).abs() / norm.max(1e-300));
            }
            for (x, y) in [
                (e32.estimator.row_lower[i], e64.estimator.row_lower[i]),
                (e32.prediction_errors[i], e64.prediction_errors[i]),
            ] {
                (e.diff, e.range) = e.value(x, y);
            }
        }
    }
    assert!(n >= 1900, "only {n} of 2000 states evaluated");
    println!("| row | coefficients, rel. | sides and error: worst difference / range |");
    println!("|---|---|---|");
    for (name, e) in d::TASK_ROW_NAMES
        .iter()
        .zip(&ctl)
        .chain(d::MEASUREMENT_ROW_NAMES.iter().zip(&est))
    {
        println!(
            "| {name} | {:.1e} | {:.1e} / {:.2e} = {:.1e} |",
            e.coef,
            e.diff,
            e.range,
            e.relative()
        );
    }
    // f32's unit roundoff is 6e-8; the longest chains (the contact
    // rotation through six joints) lose about 30 of it.
    for (name, e) in d::TASK_ROW_NAMES
        .iter()
        .zip(&ctl)
        .chain(d::MEASUREMENT_ROW_NAMES.iter().zip(&est))
    {
        assert!(e.coef <= 2e-6, "{name}: coefficients {:.1e}", e.coef);
        assert!(
            e.relative() <= 2e-6,
            "{name}: sides and error {:.1e}",
            e.relative()
        );
    }
}

/// One tick from the same state: the joint velocities commanded by the
/// `f32` module within 2e-5 of the largest (relative), where neither
/// module has a side active (an active side may flip on rounding).
#[test]
fn one_tick_commands_agree_with_the_f64_module() {
    let mut r = ChaCha8Rng::seed_from_u64(33);
    let (mut worst, mut n) = (0.0f64, 0);
    for _ in 0..2000 {
        let (mut c64, i64, mut c32, i32) = state(&mut r);
        let (Ok(o64), Ok(o32)) = (c64.step(&i64), c32.step(&i32)) else {
            continue;
        };
        let active =
            |s: &tfa_runtime::Status| s.controller.bounds_active || s.estimator.bounds_active;
        if active(&o64.status) || active(&o32.status) {
            continue;
        }
        n += 1;
        let norm = o64.u_q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in o32.u_q.iter().zip(&o64.u_q) {
            worst = worst.max((f64::from(*a) - b).abs() / norm.max(1e-9));
        }
    }
    println!("one tick, {n} states without an active side: u_q within {worst:.2e} of the largest");
    assert!(n >= 500, "only {n} states without an active side");
    assert!(worst <= 2e-5, "{worst:.2e}");
}

fn windows(r: &Exp1Run) -> [(f64, f64); 2] {
    let before = r.before.expect("steady window");
    let after = r.after.expect("window after rejection");
    [(before.mean, before.rms), (after.mean, after.rms)]
}

/// Experiment 1 in closed loop on the simulator: the `f32` controller's
/// force errors (mean and RMS, before and with the rejection of d1, both
/// scenarios) within 1 % of the `f64` controller's, and the same end.
#[test]
fn experiment_1_force_errors_are_within_one_percent_of_the_f64_controller() {
    let e64 = experiments::exp1(Backend::Generated, &no_tweak).unwrap();
    let e32 = experiments::exp1(Backend::GeneratedF32, &no_tweak).unwrap();
    for (label, a, b) in [("s1", &e32.s1, &e64.s1), ("s2", &e32.s2, &e64.s2)] {
        for ((m32, r32), (m64, r64)) in windows(a).into_iter().zip(windows(b)) {
            println!(
                "exp 1 {label}: mean {m32:.5} vs {m64:.5} N ({:+.3} %), RMS {r32:.5} vs {r64:.5} N ({:+.3} %)",
                100.0 * (m32 - m64) / m64,
                100.0 * (r32 - r64) / r64
            );
            assert!(
                (m32 - m64).abs() <= 0.01 * m64.abs(),
                "{label} mean {m32} vs {m64}"
            );
            assert!(
                (r32 - r64).abs() <= 0.01 * r64,
                "{label} RMS {r32} vs {r64}"
            );
        }
        assert_eq!(a.result.stop.is_some(), b.result.stop.is_some(), "{label}");
        let (t32, t64) = (
            a.result.stop.as_ref().map(|s| s.time()),
            b.result.stop.as_ref().map(|s| s.time()),
        );
        println!("exp 1 {label}: stop {t32:?} vs {t64:?}");
        if let (Some(x), Some(y)) = (t32, t64) {
            assert!((x - y).abs() <= 0.05, "{label} stops at {x} vs {y}");
        }
    }
    // Scenario 1 stops at the wrist's limit, where no hard row is violated
    // beyond f32's relaxed tolerance: the stop still names the row the
    // limit conflicts with (it said `?` before eval::worst_hard_row).
    for (label, e) in [("f32", &e32), ("f64", &e64)] {
        match &e.s1.result.stop {
            Some(StopCause::JointLimit { joint, detail, .. }) => {
                println!("exp 1 s1 ({label}): {joint}: {detail}");
                assert_eq!(joint, "wrist_3_joint");
                assert!(
                    detail.contains("violated most: x_v2_integral"),
                    "{label}: {detail}"
                );
            }
            other => panic!("{label}: expected the wrist limit, got {other:?}"),
        }
    }
}

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod f32_fast_path {
    include!("../../generated/src/contour_scenario2_f32.rs");

    use super::{ChaCha8Rng, SeedableRng, state};

    /// The `f32` module's specialized solve against the general solver in
    /// `f32` (`solve::<f32, ..>`, the `f32` tolerances): where it serves,
    /// `x` within 1e-5 of the largest (relative) and the same flags; it
    /// serves most states where no side is active.
    #[test]
    fn the_f32_specialized_solve_equals_the_f32_general_solver() {
        let mut r = ChaCha8Rng::seed_from_u64(34);
        let (mut served, mut declined, mut inactive_declined, mut worst) = (0, 0, 0, 0.0f32);
        for _ in 0..2000 {
            let (_, _, c32, i32) = state(&mut r);
            let Ok(ev) = c32.evaluate(&i32) else {
                continue;
            };
            let p = ev.controller;
            let mut ws = tfa_runtime::solver::Workspace::<N_C, C_C, f32>::new();
            let general = tfa_runtime::solver::solve(&p, MAX_ITER, &mut ws);
            match fast_controller(&p) {
                Some(f) => {
                    served += 1;
                    let norm = general.x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                    for (a, b) in f.x.iter().zip(&general.x) {
                        worst = worst.max((a - b).abs() / norm.max(1e-9));
                    }
                    assert_eq!(f.row_active, general.row_active);
                    assert_eq!(f.bound_active, general.bound_active);
                    assert_eq!(f.status.bounds_active, general.status.bounds_active);
                }
                None if general.status.bounds_active || general.status.infeasible => declined += 1,
                // Where the general solver's own equality solve serves but
                // rounding puts this one's residual check just over.
                None => inactive_declined += 1,
            }
        }
        println!(
            "f32 specialized solve: served {served}, declined with a side active {declined}, declined otherwise {inactive_declined}; x within {worst:.2e} of the largest"
        );
        assert!(served >= 500, "served {served}");
        assert!(
            inactive_declined <= served / 200,
            "declined {inactive_declined} with no side active"
        );
        assert!(worst <= 1e-5, "{worst:.2e}");
    }
}
