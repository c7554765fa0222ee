//! The solve specialized at build time (`fast_controller`,
//! `fast_estimator` in every generated module: the equality rows alone as
//! straight-line code, accepted where every other side and bound holds)
//! against the general solver `tfa_runtime::solver::solve` on the same
//! problem: where it answers, the same solution (within 1e-12 relative),
//! activity flags and status; where no side is active it answers; where
//! it cannot serve (a side active, a row disabled, a NaN) it declines.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_runtime::solver::{Problem, Solution, Workspace, solve};

/// What the comparisons saw.
#[derive(Debug, Default)]
struct Seen {
    /// Problems the fast path solved (equal to the general solver's).
    fast: usize,
    /// Problems it declined where the general solver has a side active.
    declined_active: usize,
    /// Problems it declined where the general solver skipped a dependent
    /// row or floored a weight (`rank_deficient`, which it does not report).
    declined_rank_deficient: usize,
    /// Problems it declined with no side active and full rank.
    declined_inactive: usize,
    /// Worst relative difference of `x`.
    worst: f64,
}

/// Compares the fast path's answer on `p` with [`solve`]'s.
fn compare<const N: usize, const M: usize, const C: usize>(
    p: &Problem<N, M>,
    fast: Option<Solution<N, M>>,
    seen: &mut Seen,
    what: &str,
) {
    let mut ws = Workspace::<N, C>::new();
    let general = solve(p, 200, &mut ws);
    match fast {
        Some(f) => {
            seen.fast += 1;
            for (a, b) in f.x.iter().zip(&general.x) {
                let d = (a - b).abs() / (1.0 + a.abs().max(b.abs()));
                assert!(d <= 1e-12, "{what}: {:?} vs {:?}", f.x, general.x);
                seen.worst = seen.worst.max(d);
            }
            assert_eq!(f.row_active, general.row_active, "{what}");
            assert_eq!(f.bound_active, general.bound_active, "{what}");
            assert_eq!(f.status, general.status, "{what}");
        }
        None if general.status.bounds_active || general.status.infeasible => {
            seen.declined_active += 1;
        }
        None if general.status.rank_deficient => seen.declined_rank_deficient += 1,
        None => {
            println!("{what}: declined with no side active: {p:?}");
            seen.declined_inactive += 1;
        }
    }
}

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod contour_scenario2 {
    include!("../../generated/src/contour_scenario2.rs");

    use super::{ChaCha8Rng, Rng, SeedableRng, Seen, compare};

    /// 2000 random states near the contact configuration, forces from
    /// none to beyond the limits the velocity bounds allow.
    #[test]
    fn contour_scenario2_fast_path_equals_the_general_solver() {
        let mut r = ChaCha8Rng::seed_from_u64(15);
        let (mut est, mut ctl_seen) = (Seen::default(), Seen::default());
        let q0 = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
        for n in 0..2000 {
            let mut ctl = Controller::new();
            ctl.state.x_v = core::array::from_fn(|_| r.random_range(-0.5..0.5));
            ctl.state.xhat_u = core::array::from_fn(|_| r.random_range(-0.05..0.05));
            let scale = if n % 4 == 0 { 200.0 } else { 20.0 };
            let inputs = Inputs {
                q: core::array::from_fn(|j| q0[j] + r.random_range(-0.3..0.3)),
                dt: 0.005,
                f_d: r.random_range(0.0..10.0),
                v_d: r.random_range(0.0..0.1),
                f_s: core::array::from_fn(|_| r.random_range(-scale..scale)),
                moving: r.random_bool(0.5),
                reject_d1: r.random_bool(0.5),
                reject_d2: r.random_bool(0.5),
                ..Inputs::DEFAULT
            };
            let ev = match ctl.evaluate(&inputs) {
                Ok(ev) => ev,
                Err(e) => {
                    println!("state {n}: {e}");
                    continue;
                }
            };
            compare::<N_U, M_E, C_E>(
                &ev.estimator,
                fast_estimator(&ev.estimator),
                &mut est,
                &format!("state {n}, estimator"),
            );
            // The rows as the tick solves them: the estimate's rate fed
            // forward where its switch is on.
            let mut ws = tfa_runtime::solver::Workspace::<N_U, C_E>::new();
            let rate = tfa_runtime::solver::solve(&ev.estimator, MAX_ITER, &mut ws).x;
            let dhat = [
                if inputs.reject_d1 { rate[0] } else { 0.0 },
                if inputs.reject_d2 { rate[1] } else { 0.0 },
            ];
            let mut p = ev.controller;
            for i in 0..M_C {
                let shift: f64 = (0..N_U).map(|k| ev.j_u[i][k] * dhat[k]).sum();
                p.row_lower[i] -= shift;
                p.row_upper[i] -= shift;
            }
            compare::<N_C, M_C, C_C>(
                &p,
                fast_controller(&p),
                &mut ctl_seen,
                &format!("state {n}, controller"),
            );
            // What the tick returns is that solution (or the refusal of an
            // infeasible one).
            let mut ws = tfa_runtime::solver::Workspace::<N_C, C_C>::new();
            let general = tfa_runtime::solver::solve(&p, MAX_ITER, &mut ws);
            match ctl.step(&inputs) {
                Ok(out) => {
                    for (a, b) in out.u_q.iter().zip(&general.x) {
                        assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "state {n}");
                    }
                }
                // (Never `Error::Declined`: where the specialized solve
                // declines, `step` runs the general one.)
                Err(e) => assert!(
                    general.status.infeasible && matches!(e, tfa_runtime::Error::Infeasible { .. }),
                    "state {n}: {e}"
                ),
            }
        }
        println!("contour_scenario2, 2000 states: estimator {est:?}; controller {ctl_seen:?}");
        for seen in [&est, &ctl_seen] {
            assert_eq!(seen.declined_inactive, 0, "{seen:?}");
            assert!(seen.fast >= 500, "{seen:?}");
        }
        assert!(ctl_seen.declined_active >= 100, "{ctl_seen:?}");
    }

    /// `t`, the trace of the inverse of the equality rows' Schur complement
    /// scaled to a unit diagonal (computed here with nalgebra, independently
    /// of the generated code), and the relative error of `x` from `p`'s
    /// exact solution in the norm `‖R^½ x‖` with the soft rows' slacks (the
    /// reference an SVD solve refined three times).
    fn certificate_and_error(
        p: &tfa_runtime::solver::Problem<N_C, M_C>,
        x: &[f64; N_C],
    ) -> (f64, f64) {
        use nalgebra::{DMatrix, DVector};
        // [A R^-1/2, -W^-1/2 on the soft rows' slacks] x~ = b.
        let eq: Vec<usize> = (0..M_C)
            .filter(|&i| p.row_lower[i] == p.row_upper[i])
            .collect();
        let soft: Vec<usize> = eq.iter().copied().filter(|&i| !p.hard[i]).collect();
        let mut at = DMatrix::<f64>::zeros(eq.len(), N_C + soft.len());
        let mut b = DVector::<f64>::zeros(eq.len());
        for (k, &i) in eq.iter().enumerate() {
            for j in 0..N_C {
                at[(k, j)] = p.a[i][j] / p.reg[j].sqrt();
            }
            if let Some(s) = soft.iter().position(|&x| x == i) {
                at[(k, N_C + s)] = -1.0 / p.weight[i].sqrt();
            }
            b[k] = p.row_lower[i];
        }
        let s = &at * at.transpose();
        let s_inv = s
            .clone()
            .try_inverse()
            .expect("S regular where the fast path serves");
        let t: f64 = (0..eq.len()).map(|k| s[(k, k)] * s_inv[(k, k)]).sum();
        let svd = at.clone().svd(true, true);
        let mut reference = svd.solve(&b, 0.0).unwrap();
        for _ in 0..3 {
            let res = &b - &at * &reference;
            reference += svd.solve(&res, 0.0).unwrap();
        }
        // The slacks of `x` from `x`.
        let mut scaled = reference.clone();
        for j in 0..N_C {
            scaled[j] = x[j] * p.reg[j].sqrt();
        }
        for (sk, &i) in soft.iter().enumerate() {
            let ax: f64 = (0..N_C).map(|j| p.a[i][j] * x[j]).sum();
            scaled[N_C + sk] = (ax - p.row_lower[i]) * p.weight[i].sqrt();
        }
        (t, (&scaled - &reference).norm() / reference.norm())
    }

    /// The certificate that lets the specialized solve serve its first
    /// (seminormal) solution without refinement, at 4000 random states on
    /// both sides of its limit, and at the benchmark's state. Where
    /// `c u t <= SEMINORMAL_TOL` (`c = 203` for these 7 equality rows of
    /// at most 8 shared entries, see `tfa_codegen`'s
    /// `Factor::certificate`; `u` the unit roundoff) the error of `x` is
    /// within `c u t`; elsewhere (refined) within `SEMINORMAL_TOL` too.
    /// Both kinds of state occur often; the benchmark's is certified.
    #[test]
    fn an_unrefined_solution_is_within_its_certified_error() {
        use tfa_runtime::real::Real;
        let bound = |t: f64| 203.0 * (0.5 * f64::EPSILON) * t;
        let tol = <f64 as Real>::SEMINORMAL_TOL;
        let mut r = ChaCha8Rng::seed_from_u64(16);
        let q0 = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
        let (mut certified, mut refined) = (0, 0);
        let (mut worst_ratio, mut worst_refined) = (0.0f64, 0.0f64);
        for _ in 0..4000 {
            let mut ctl = Controller::new();
            ctl.state.x_v = [r.random_range(-0.5..0.5), r.random_range(-0.005..0.005)];
            ctl.state.xhat_u = [
                core::f64::consts::FRAC_PI_2 + r.random_range(-0.5..0.5),
                r.random_range(0.0..0.008),
            ];
            let inputs = Inputs {
                q: core::array::from_fn(|j| q0[j] + r.random_range(-0.3..0.3)),
                dt: 0.005,
                f_d: r.random_range(5.0..15.0),
                v_d: r.random_range(0.0..0.05),
                f_s: [
                    r.random_range(2.0..20.0),
                    r.random_range(-3.0..3.0),
                    r.random_range(-3.0..3.0),
                ],
                moving: true,
                ..Inputs::DEFAULT
            };
            let Ok(ev) = ctl.evaluate(&inputs) else {
                continue;
            };
            let p = ev.controller;
            let Some(fast) = fast_controller(&p) else {
                continue;
            };
            let (t, err) = certificate_and_error(&p, &fast.x);
            if bound(t) <= tol {
                certified += 1;
                worst_ratio = worst_ratio.max(err / bound(t));
            } else {
                refined += 1;
                worst_refined = worst_refined.max(err);
            }
        }
        // The benchmark's state (`tests/benches/generated.rs`).
        let inputs = Inputs {
            q: q0,
            dt: 0.005,
            f_s: [9.0, 1.0, 0.0],
            reject_d1: true,
            reject_d2: true,
            ..Inputs::DEFAULT
        };
        let p = Controller::new().evaluate(&inputs).unwrap().controller;
        let fast = fast_controller(&p).expect("the benchmark's state is served");
        let (t_bench, err_bench) = certificate_and_error(&p, &fast.x);
        println!(
            "certificate: {certified} states unrefined, error at most {worst_ratio:.3} of its bound; {refined} refined, error at most {worst_refined:.1e}; benchmark state t = {t_bench:.1}, bound {:.1e}, error {err_bench:.1e}",
            bound(t_bench)
        );
        assert!(
            certified >= 500 && refined >= 500,
            "{certified} / {refined}"
        );
        assert!(worst_ratio <= 1.0, "{worst_ratio}");
        assert!(worst_refined <= tol, "{worst_refined:e}");
        assert!(
            bound(t_bench) <= tol,
            "benchmark state not certified: t = {t_bench}"
        );
        assert!(err_bench <= bound(t_bench), "{err_bench:e}");
    }

    /// A bound or an inequality side moved to the solution's value plus a
    /// fraction of `solver::side_activity`'s margin (`ACTIVE_TOL ·
    /// max(|side|, ‖a_i‖∞)`), on both sides of it: the fast path's quick
    /// "every value well inside" test and its per-side flags agree with the
    /// general solver (activity 1 within the margin, 0 beyond it); the
    /// solution itself does not move.
    #[test]
    fn a_value_at_the_activity_margin_is_flagged_as_the_general_solver_does() {
        use tfa_runtime::real::Real;
        let ctl = Controller::new();
        let inputs = Inputs {
            q: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
            dt: 0.005,
            f_s: [9.0, 1.0, 0.0],
            ..Inputs::DEFAULT
        };
        let p = ctl.evaluate(&inputs).unwrap().controller;
        let mut ws = tfa_runtime::solver::Workspace::<N_C, C_C>::new();
        let x = tfa_runtime::solver::solve(&p, MAX_ITER, &mut ws).x;
        let mut seen = Seen::default();
        let margin = |side: f64, amax: f64| <f64 as Real>::ACTIVE_TOL * side.abs().max(amax);
        let (mut flagged, mut clear) = (0, 0);
        for f in [0.25, 0.5, 0.999, 1.001, 2.0, 8.0] {
            for j in 0..N_C {
                let mut q = p;
                q.x_upper[j] = x[j] + f * margin(x[j], 1.0);
                let fast = fast_controller(&q);
                if let Some(s) = &fast {
                    if s.bound_active[j] != 0 {
                        flagged += 1
                    } else {
                        clear += 1
                    }
                }
                compare::<N_C, M_C, C_C>(&q, fast, &mut seen, &format!("bound {j}, {f} margins"));
            }
            // The joint-limit rows (one coefficient, 1: their value is the
            // joint's rate).
            for i in 7..M_C {
                let v = x[i - 7];
                let mut q = p;
                q.row_lower[i] = v - f * margin(v, 1.0);
                let fast = fast_controller(&q);
                if let Some(s) = &fast {
                    if s.row_active[i] != 0 {
                        flagged += 1
                    } else {
                        clear += 1
                    }
                }
                compare::<N_C, M_C, C_C>(&q, fast, &mut seen, &format!("row {i}, {f} margins"));
            }
        }
        println!("margins: {seen:?}, flagged {flagged}, clear {clear}");
        // Every case is solved by the fast path, flagged within the margin.
        assert_eq!(seen.fast, 6 * (N_C + M_C - 7), "{seen:?}");
        let k = N_C + M_C - 7;
        assert_eq!((flagged, clear), (3 * k, 3 * k));
    }

    /// Data the general solver refuses are left to it.
    #[test]
    fn a_nan_or_a_conflict_is_left_to_the_general_solver() {
        let mut ctl = Controller::new();
        let inputs = Inputs {
            q: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
            dt: 0.005,
            f_s: [9.0, 1.0, 0.0],
            ..Inputs::DEFAULT
        };
        let ev = ctl.evaluate(&inputs).unwrap();
        let p = ev.controller;
        assert!(fast_controller(&p).is_some());
        // In an equality row, in an inequality row (the joint limit rows
        // come after the task rows), in a side, in a bound. (Only entries
        // the evaluation writes: the others are structural zeros, which
        // the fast path never reads.)
        let last = M_C - 1;
        let nonzero = |i: usize| (0..N_C).find(|&j| p.a[i][j] != 0.0).unwrap();
        let mut bad = Vec::new();
        for (i, j) in [(0, nonzero(0)), (last, nonzero(last))] {
            let mut q = p;
            q.a[i][j] = f64::NAN;
            bad.push(q);
        }
        let mut q = p;
        q.row_upper[last] = f64::NAN;
        bad.push(q);
        let mut q = p;
        q.row_lower[last] = q.row_upper[last] + 1.0;
        bad.push(q);
        let mut q = p;
        q.x_lower[0] = f64::NAN;
        bad.push(q);
        let mut q = p;
        q.reg[0] = f64::INFINITY;
        bad.push(q);
        for (k, q) in bad.iter().enumerate() {
            assert!(fast_controller(q).is_none(), "case {k}");
            let mut ws = tfa_runtime::solver::Workspace::<N_C, C_C>::new();
            let general = tfa_runtime::solver::solve(q, MAX_ITER, &mut ws);
            assert!(general.status.infeasible, "case {k}: {:?}", general.status);
        }
        ctl.reset();
    }
}

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod enabled_rows_1dof {
    include!("../../codegen/tests/fixtures/enabled_rows_1dof.rs");

    /// A row disabled by its switch has no sides: the equality set is not
    /// the one the fast path was generated for, so it declines, and the
    /// tick still solves (by the general solver). The estimator's one row
    /// `see` is behind `seeing`; the controller's two rows on one unknown
    /// are more equalities than unknowns, always left to the general
    /// solver (which takes the one enabled).
    #[test]
    fn a_disabled_row_is_left_to_the_general_solver() {
        for bits in 0..8u32 {
            let (high, low, seeing) = (bits & 1 != 0, bits & 2 != 0, bits & 4 != 0);
            let inputs = Inputs {
                dt: 0.01,
                z_m: 0.3,
                high,
                low,
                seeing,
                ..Inputs::DEFAULT
            };
            let mut ctl = Controller::new();
            ctl.state.xhat_u = [0.1];
            let ev = ctl.evaluate(&inputs).unwrap();
            let fast = fast_estimator(&ev.estimator);
            assert_eq!(fast.is_some(), seeing, "switches {bits:03b}");
            if let Some(f) = fast {
                // -L (x_u - z_m) = -4 (0.1 - 0.3), the rate of the estimate.
                assert!((f.x[0] - 0.8).abs() < 1e-4, "{:?}", f.x);
            }
            assert!(fast_controller(&ev.controller).is_none());
            let out = ctl.step(&inputs);
            assert_eq!(out.is_ok(), !(high && low), "switches {bits:03b}: {out:?}");
        }
    }
}

#[allow(dead_code, unused, clippy::all, clippy::pedantic)]
mod chain12 {
    include!(concat!(env!("OUT_DIR"), "/chain12.rs"));

    use super::{ChaCha8Rng, Rng, SeedableRng, Seen, compare};

    /// The 12-joint chain's pose task (six hard rows, six redundant
    /// degrees of freedom, joint limits `[-3, 3]` as rows, velocity bounds
    /// 1 rad/s): from near the target (no side active) to far from it or
    /// next to a limit (bounds and limit rows active, feasible or not).
    #[test]
    fn chain12_fast_path_equals_the_general_solver() {
        let mut r = ChaCha8Rng::seed_from_u64(12);
        let home = tfa_tests::chain_configuration(12);
        let mut seen = Seen::default();
        for n in 0..2000 {
            let spread = [0.001, 0.02, 0.2, 1.0][n % 4];
            let mut q: [f64; N_Q] =
                core::array::from_fn(|j| home[j] + r.random_range(-spread..spread));
            if n % 8 == 5 {
                // Next to a limit, moving towards it.
                let j = r.random_range(0..N_Q);
                q[j] = if r.random_bool(0.5) { 2.9999 } else { -2.9999 };
            }
            let inputs = Inputs {
                q,
                dt: 0.001,
                ..Inputs::DEFAULT
            };
            let ctl = Controller::new();
            let ev = ctl.evaluate(&inputs).unwrap();
            compare::<N_C, M_C, C_C>(
                &ev.controller,
                fast_controller(&ev.controller),
                &mut seen,
                &format!("state {n}"),
            );
        }
        println!("chain12, 2000 states: {seen:?}");
        assert_eq!(seen.declined_inactive, 0, "{seen:?}");
        assert!(seen.fast >= 500 && seen.declined_active >= 100, "{seen:?}");
    }
}

/// The evaluation of a long task is split into functions of at most 1000
/// `let`s (the 12-joint chain: 4521 in 5), values crossing a split
/// through a scratch array: its rows are bitwise those of the interpreter.
#[test]
fn a_split_evaluation_gives_the_interpreters_rows_bitwise() {
    use chain12::{Controller, Inputs, M_C, N_C};
    let source = include_str!(concat!(env!("OUT_DIR"), "/chain12.rs"));
    let parts = source.matches("fn evaluate_part_").count();
    assert!(parts >= 4, "{parts} evaluate functions");
    let task = tfa_tests::chain_pose_task(12).unwrap();
    let mut interp = tfa_codegen::interpreted::Interpreted::new(&task).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(24);
    let home = tfa_tests::chain_configuration(12);
    for n in 0..200 {
        let q: [f64; N_C] = core::array::from_fn(|j| home[j] + r.random_range(-1.0..1.0));
        let ev = Controller::new()
            .evaluate(&Inputs {
                q,
                dt: 0.001,
                ..Inputs::DEFAULT
            })
            .unwrap();
        let want = interp.evaluate(&q).unwrap().controller;
        for i in 0..M_C {
            assert_eq!(
                ev.controller.row_lower[i].to_bits(),
                want.row_lower[i].to_bits(),
                "state {n} row {i}"
            );
            assert_eq!(
                ev.controller.row_upper[i].to_bits(),
                want.row_upper[i].to_bits(),
                "state {n} row {i}"
            );
            for j in 0..N_C {
                assert_eq!(
                    ev.controller.a[i][j].to_bits(),
                    want.a[i][j].to_bits(),
                    "state {n} row {i} col {j}"
                );
            }
        }
    }
}

#[allow(dead_code, unused, clippy::all, clippy::pedantic)]
mod soft_rows {
    include!(concat!(env!("OUT_DIR"), "/soft_rows.rs"));

    use super::{ChaCha8Rng, Rng, SeedableRng, Seen, compare};

    /// Soft equalities, a soft range, a hard range with a run-time bound
    /// and a velocity-level row, at random states and bounds: the fast
    /// path serves where no side is active and equals the general solver.
    #[test]
    fn soft_rows_fast_path_equals_the_general_solver() {
        let mut r = ChaCha8Rng::seed_from_u64(7);
        let mut seen = Seen::default();
        for n in 0..2000 {
            let mut ctl = Controller::new();
            ctl.state.x_v = core::array::from_fn(|_| r.random_range(-2.0..2.0));
            let inputs = Inputs {
                dt: 0.01,
                v: r.random_range(-1.0..1.0),
                c: r.random_range(-1.0..3.0),
                ..Inputs::DEFAULT
            };
            let ev = ctl.evaluate(&inputs).unwrap();
            compare::<N_C, M_C, C_C>(
                &ev.controller,
                fast_controller(&ev.controller),
                &mut seen,
                &format!("state {n}"),
            );
        }
        println!("soft_rows, 2000 states: {seen:?}");
        assert_eq!(seen.declined_inactive, 0, "{seen:?}");
        assert!(seen.fast >= 300 && seen.declined_active >= 300, "{seen:?}");
    }
}
