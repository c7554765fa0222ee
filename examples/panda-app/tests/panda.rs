//! The Panda example (issue 14, "Done when"): the kinematics of the URDF
//! written from the modified-DH parameters against an independent DH
//! product, the closed loop to 1e-4 m, and the generated controller
//! against the interpreter on 1000 random states, infeasible ones
//! included (`on_infeasible = relax`).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Matrix4, Vector3};
use num_rational::BigRational;
use num_traits::{ToPrimitive, Zero};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_panda_example::panda_reach::{self, Controller, Inputs};
use tfa_runtime::controller::{Controller as _, DynController, NameList, Slotted};
use tfa_runtime::solver::Problem;

/// Craig's modified DH: `RotX(alpha) TransX(a) RotZ(theta) TransZ(d)`.
fn mdh(a: f64, d: f64, alpha: f64, theta: f64) -> Matrix4<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix4::new(
        ct,
        -st,
        0.0,
        a,
        st * ca,
        ct * ca,
        -sa,
        -sa * d,
        st * sa,
        ct * sa,
        ca,
        ca * d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// The Panda's flange from its published parameters, without the URDF.
fn panda_fk(q: &[f64; 7]) -> Matrix4<f64> {
    use std::f64::consts::FRAC_PI_2 as H;
    let a = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088];
    let d = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0];
    let alpha = [0.0, -H, H, H, -H, H, H];
    let mut t = Matrix4::<f64>::identity();
    for i in 0..7 {
        t *= mdh(a[i], d[i], alpha[i], q[i]);
    }
    t * mdh(0.0, 0.107, 0.0, 0.0)
}

fn random_q(r: &mut ChaCha8Rng) -> [f64; 7] {
    std::array::from_fn(|j| {
        r.random_range(panda_reach::POSITION_LOWER[j]..panda_reach::POSITION_UPPER[j])
    })
}

#[test]
fn the_urdf_from_the_dh_parameters_is_the_dh_chain() {
    let mut r = ChaCha8Rng::seed_from_u64(7);
    let mut ctl = Controller::new();
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let q = random_q(&mut r);
        let o = ctl
            .step(&Inputs {
                q,
                dt: 1e-3,
                ..Inputs::DEFAULT
            })
            .or_else(|_| {
                // Far poses may be infeasible under `error`-free relax only
                // when the limits conflict; the outputs are what matter here.
                ctl.reset();
                ctl.step(&Inputs {
                    q,
                    dt: 1e-3,
                    ..Inputs::DEFAULT
                })
            })
            .unwrap();
        ctl.reset();
        let t = panda_fk(&q);
        let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        let z = Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
        let n = panda_reach::named_output::FLANGE_P_X;
        let m = panda_reach::named_output::FLANGE_Z_X;
        for i in 0..3 {
            worst = worst
                .max((o.named[n + i] - p[i]).abs())
                .max((o.named[m + i] - z[i]).abs());
        }
    }
    println!("Panda URDF vs modified-DH product: flange position and z axis within {worst:.1e}");
    assert!(worst < 1e-14, "{worst}");
}

#[test]
fn the_panda_reaches_the_seen_target_to_1e4_m() {
    let r = tfa_panda_example::reach(
        tfa_panda_example::READY,
        [0.45, 0.1, 0.4],
        [0.03, -0.04, 0.02],
        8.0,
        1000.0,
    )
    .unwrap();
    println!("{r:?}");
    assert!(r.settled_after.is_some_and(|t| t < 6.0), "{r:?}");
    assert!(r.distance < 1e-6 && r.offset_error < 1e-9, "{r:?}");
    assert!(r.peak_speed <= 1.0 + 1e-12, "{r:?}");
}

/// One random state of the 1000: joints within their limits, targets and
/// offsets anywhere near the arm, the gain from 0.03 to 30 1/s so that many
/// states ask for more than the limits allow.
struct State {
    values: Vec<f64>,
    switches: Vec<bool>,
    b: Vec<f64>,
    gain: f64,
}

fn random_state(r: &mut ChaCha8Rng, c: &dyn DynController) -> State {
    let q = random_q(r);
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    values[..7].copy_from_slice(&q);
    values[c.index_of(NameList::InputValues, "dt").unwrap()] = 1e-3;
    for name in ["p_nom", "p_cam"] {
        for (axis, lo, hi) in [("x", -0.6, 0.7), ("y", -0.6, 0.6), ("z", 0.0, 0.9)] {
            let k = c
                .index_of(NameList::InputValues, &format!("{name}.{axis}"))
                .unwrap();
            values[k] = r.random_range(lo..hi);
        }
    }
    for axis in ["x", "y", "z"] {
        let k = c
            .index_of(NameList::InputValues, &format!("rpy_d.{axis}"))
            .unwrap();
        values[k] = r.random_range(-3.1..3.1);
    }
    switches[0] = r.random_bool(0.5);
    let b = (0..3).map(|_| r.random_range(-0.1..0.1)).collect();
    let gain = 10f64.powf(r.random_range(-1.5..1.5));
    State {
        values,
        switches,
        b,
        gain,
    }
}

/// Resets `c` and puts it in `state`.
fn prepare(c: &mut dyn DynController, state: &State) {
    let k_slot = c.index_of(NameList::Params, "K").unwrap();
    c.reset();
    c.set_param(k_slot, state.gain).unwrap();
    c.set_state(&[], &state.b, 0.0).unwrap();
}

/// Generated vs interpreted at 1000 random states ([`random_state`]).
#[test]
fn generated_equals_interpreted_on_1000_states_infeasible_ones_included() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = tfa_codegen::lang::load_task(dir.join("tasks/panda_reach.tfa"))
        .unwrap_or_else(|d| panic!("{d}"));
    let mut interp = InterpretedTask::new(&task).unwrap();
    let mut generated = Slotted::new(Controller::new());
    let mut r = ChaCha8Rng::seed_from_u64(14);
    let (mut relaxed, mut failed, mut worst) = (0, 0, 0.0_f64);
    // Worst relative difference: [no side active, a limit active, relaxed,
    // relaxed with a limit active].
    let mut worsts = [0.0_f64; 4];
    for n in 0..1000 {
        let state = random_state(&mut r, &generated);
        for c in [&mut generated as &mut dyn DynController, &mut interp] {
            prepare(c, &state);
        }
        let g = generated.step_slots(&state.values, &state.switches);
        let i = interp.step_slots(&state.values, &state.switches);
        assert_eq!(g.is_ok(), i.is_ok(), "state {n}: {g:?} vs {i:?}");
        if g.is_err() {
            failed += 1;
            assert_eq!(g, i, "state {n}");
            continue;
        }
        let (og, oi) = (generated.outputs().unwrap(), interp.outputs().unwrap());
        assert_eq!(og.relaxed_task_rows, oi.relaxed_task_rows, "state {n}");
        let is_relaxed = og.relaxed_task_rows.iter().any(|&f| f);
        relaxed += usize::from(is_relaxed);
        // A joint limit row or a velocity bound at its side.
        let bounded = og.status.controller.bounds_active;
        let slot = usize::from(is_relaxed) * 2 + usize::from(bounded);
        for (a, b) in og
            .u_q
            .iter()
            .chain(og.xhat_u_dot)
            .zip(oi.u_q.iter().chain(oi.xhat_u_dot))
        {
            let d = (a - b).abs() / (1.0 + a.abs().max(b.abs()));
            assert!(d <= 1e-12, "state {n}: {a} vs {b} (case {slot})");
            worsts[slot] = worsts[slot].max(d);
            worst = worst.max(d);
        }
    }
    println!(
        "Panda: 1000 states, {relaxed} relaxed, {failed} failed alike; generated vs interpreted within {worst:.1e} (relative); \
         no side active {:.1e}, a limit row or bound active {:.1e}, relaxed {:.1e}, relaxed with a limit active {:.1e}",
        worsts[0], worsts[1], worsts[2], worsts[3]
    );
    assert!(
        relaxed >= 100,
        "{relaxed} relaxed states: the test does not test infeasibility"
    );
}

fn rational(v: f64) -> BigRational {
    BigRational::from_float(v).expect("finite")
}

/// The exact solution, in rational arithmetic, of the controller's problem
/// with its equality rows only (hard ones held, soft ones weighted, the
/// regularization): the KKT system
/// `[reg + Σ_soft w a aᵀ, A_hardᵀ; A_hard, 0] [x; λ] = [Σ_soft w b a; b_hard]`
/// by Gauss-Jordan elimination, rounded to f64 at the end.
// Index loops: the elimination reads rows and columns of one matrix.
#[allow(clippy::needless_range_loop)]
fn exact_equality_solution(p: &Problem<{ panda_reach::N_C }, { panda_reach::M_C }>) -> Vec<f64> {
    let n = panda_reach::N_C;
    let equality = |i: usize| p.row_lower[i] == p.row_upper[i];
    let hard: Vec<usize> = (0..panda_reach::M_C)
        .filter(|&i| p.hard[i] && equality(i))
        .collect();
    let dim = n + hard.len();
    let mut k = vec![vec![BigRational::zero(); dim + 1]; dim];
    for (j, row) in k.iter_mut().enumerate().take(n) {
        row[j] = rational(p.reg[j]);
    }
    for i in (0..panda_reach::M_C).filter(|&i| !p.hard[i] && equality(i)) {
        let (w, b) = (rational(p.weight[i]), rational(p.row_lower[i]));
        for a in 0..n {
            let wa = &w * rational(p.a[i][a]);
            for c in 0..n {
                k[a][c] += &wa * rational(p.a[i][c]);
            }
            k[a][dim] += &wa * &b;
        }
    }
    for (h, &i) in hard.iter().enumerate() {
        for a in 0..n {
            k[a][n + h] = rational(p.a[i][a]);
            k[n + h][a] = rational(p.a[i][a]);
        }
        k[n + h][dim] = rational(p.row_lower[i]);
    }
    for col in 0..dim {
        let pivot = (col..dim)
            .find(|&i| !k[i][col].is_zero())
            .expect("regular KKT system");
        k.swap(col, pivot);
        let pv = k[col][col].clone();
        for c in col..=dim {
            k[col][c] = &k[col][c] / &pv;
        }
        for i in (0..dim).filter(|&i| i != col) {
            if !k[i][col].is_zero() {
                let f = k[i][col].clone();
                for c in col..=dim {
                    let t = &f * &k[col][c];
                    k[i][c] -= t;
                }
            }
        }
    }
    (0..n)
        .map(|j| k[j][dim].to_f64().expect("finite"))
        .collect()
}

/// Where no side is active, generated and interpreted each against the
/// exact (rational) solution of the same rows: both within 1e-14 relative,
/// so the 1e-12 of the comparison above is not one solver's error hidden
/// in the other's. (The interpreter's refinement once stopped on the
/// residual, which stalls at f64's rounding floor before the error in the
/// directions the regularization alone decides does: 8.7e-12 here.)
#[test]
fn both_solvers_are_exact_where_no_side_is_active() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = tfa_codegen::lang::load_task(dir.join("tasks/panda_reach.tfa"))
        .unwrap_or_else(|d| panic!("{d}"));
    let mut interp = InterpretedTask::new(&task).unwrap();
    let mut generated = Slotted::new(Controller::new());
    let mut r = ChaCha8Rng::seed_from_u64(14);
    let (mut count, mut worst_g, mut worst_i) = (0, 0.0_f64, 0.0_f64);
    for n in 0..1000 {
        let state = random_state(&mut r, &generated);
        for c in [&mut generated as &mut dyn DynController, &mut interp] {
            prepare(c, &state);
        }
        let inputs = Controller::inputs_from_slots(&state.values, &state.switches);
        let ev = generated.controller.evaluate(&inputs).unwrap();
        if generated
            .step_slots(&state.values, &state.switches)
            .is_err()
        {
            continue;
        }
        interp.step_slots(&state.values, &state.switches).unwrap();
        let (og, oi) = (generated.outputs().unwrap(), interp.outputs().unwrap());
        if og.status.controller.bounds_active || og.status.controller.infeasible {
            continue;
        }
        // The rows as solved: the target offset's rate fed forward.
        let mut p = ev.controller;
        for i in 0..panda_reach::M_C {
            let shift: f64 = ev.j_u[i].iter().zip(og.dhat).map(|(j, d)| j * d).sum();
            p.row_lower[i] -= shift;
            p.row_upper[i] -= shift;
        }
        let x = exact_equality_solution(&p);
        let error = |u: &[f64]| {
            u.iter()
                .zip(&x)
                .map(|(u, x)| (u - x).abs() / (1.0 + x.abs()))
                .fold(0.0, f64::max)
        };
        let (eg, ei) = (error(og.u_q), error(oi.u_q));
        assert!(
            eg <= 1e-14 && ei <= 1e-14,
            "state {n}: generated {eg:.1e}, interpreted {ei:.1e}"
        );
        worst_g = worst_g.max(eg);
        worst_i = worst_i.max(ei);
        count += 1;
    }
    println!(
        "Panda: {count} states with no side active; against the exact solution: generated {worst_g:.1e}, interpreted {worst_i:.1e} (relative)"
    );
    assert!(
        count >= 50,
        "{count} states with no side active: too few to test"
    );
}
