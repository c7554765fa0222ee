//! The Panda example (issue 14, "Done when"): the kinematics of the URDF
//! written from the modified-DH parameters against an independent DH
//! product, the closed loop to 1e-4 m, and the generated controller
//! against the interpreter on 1000 random states, infeasible ones
//! included (`on_infeasible = relax`).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use nalgebra::{Matrix4, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_panda_example::panda_reach::{self, Controller, Inputs};
use tfa_runtime::controller::{DynController, NameList, Slotted};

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

/// With only equalities at their sides (six hard pose rows and the soft
/// posture against the regularization `μ = 1e-5` in the seventh degree of
/// freedom), relative: measured 8.7e-12 at small gains (K < 0.1/s, u about
/// 0.2 rad/s), the same with the interpreter's refinement residuals in
/// twice the working precision, so which of the two solves is the nearer
/// one is not settled here. With a limit or bound active, and in the
/// relaxed compromise, the two agree to 1e-12.
const EQUALITY_TOL: f64 = 1e-10;

/// Generated vs interpreted at 1000 random states: joints within their
/// limits, targets and offsets anywhere near the arm, the gain from 0.03
/// to 30 1/s so that many states ask for more than the limits allow.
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
    let k_slot = generated.index_of(NameList::Params, "K").unwrap();
    for n in 0..1000 {
        let q = random_q(&mut r);
        let mut values = vec![0.0; generated.count(NameList::InputValues)];
        let mut switches = vec![false; generated.count(NameList::Switches)];
        generated.default_slots(&mut values, &mut switches);
        values[..7].copy_from_slice(&q);
        values[generated.index_of(NameList::InputValues, "dt").unwrap()] = 1e-3;
        for name in ["p_nom", "p_cam"] {
            for (c, lo, hi) in [("x", -0.6, 0.7), ("y", -0.6, 0.6), ("z", 0.0, 0.9)] {
                let k = generated
                    .index_of(NameList::InputValues, &format!("{name}.{c}"))
                    .unwrap();
                values[k] = r.random_range(lo..hi);
            }
        }
        for c in ["x", "y", "z"] {
            let k = generated
                .index_of(NameList::InputValues, &format!("rpy_d.{c}"))
                .unwrap();
            values[k] = r.random_range(-3.1..3.1);
        }
        switches[0] = r.random_bool(0.5);
        let b: Vec<f64> = (0..3).map(|_| r.random_range(-0.1..0.1)).collect();
        let gain = 10f64.powf(r.random_range(-1.5..1.5));
        for c in [&mut generated as &mut dyn DynController, &mut interp] {
            c.reset();
            c.set_param(k_slot, gain).unwrap();
            c.set_state(&[], &b, 0.0).unwrap();
        }
        let g = generated.step_slots(&values, &switches);
        let i = interp.step_slots(&values, &switches);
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
        for (a, b) in og
            .u_q
            .iter()
            .chain(og.xhat_u_dot)
            .zip(oi.u_q.iter().chain(oi.xhat_u_dot))
        {
            let d = (a - b).abs() / (1.0 + a.abs().max(b.abs()));
            let slot = usize::from(is_relaxed) * 2 + usize::from(bounded);
            let tol = if slot == 0 { EQUALITY_TOL } else { 1e-12 };
            assert!(d <= tol, "state {n}: {a} vs {b} (case {slot})");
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
