//! The 1-dof force task of the paper's Fig. 1c in closed loop, interpreted:
//! a spring of stiffness `k` between a controlled position `x_c` and an
//! uncertain contact position `x_u`, force measured, `f = k (x_u - x_c)`.
//!
//! Closed forms (continuous time; the test runs at 1 kHz with forward
//! Euler, whose deviation from them is O(K dt) relative):
//! - force error `e = f_m - f_d`: `de/dt = -K e + k (v - s dhat)` with `v`
//!   the true disturbance rate and `s` the rejection switch;
//! - prediction error `e_z = k (xhat_u - x_c) - f_m`:
//!   `de_z/dt = -L e_z - k v`, so `e_z -> -k v / L` as `exp(-L t)` and
//!   `dhat = xhat_u_dot = -L e_z / k -> v`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    missing_docs
)]

use tfa_codegen::interpreted::Interpreted;
use tfa_codegen::lang::load_task;
use tfa_codegen::task::{Constraint, Target, Task, TaskBuilder};
use tfa_tests::examples_path;

const K_SPRING: f64 = 1000.0;
const K: f64 = 3.0;
const L: f64 = 5.0;
const F_D: f64 = 10.0;
const DT: f64 = 1e-3;

/// The same task twice: from the task file `examples/tasks/fig1/force_1dof.tfa`
/// and from the Rust builder API.
fn tasks() -> [Task; 2] {
    let file = load_task(examples_path("tasks/fig1/force_1dof.tfa")).unwrap();
    [file, force_task()]
}

/// The task built with the Rust builder API.
fn force_task() -> Task {
    let mut b = TaskBuilder::new("force_1dof");
    let k = b.param("k_stiff", K_SPRING).unwrap();
    let gain = b.param("K", K).unwrap();
    let l = b.param("L", L).unwrap();
    let f_d = b.input("f_d", F_D).unwrap();
    let f_m = b.input("f_m", 0.0).unwrap();
    let reject = b.switch("reject", false).unwrap();
    let x_c = b.virtual_state("x_c", 0.0, 1.0).unwrap();
    let x_u = b.uncertainty("x_u", 0.0, Some(reject)).unwrap();
    let g = b.graph();
    let d = g.sub(x_u, x_c);
    let f = g.mul(k, d);
    b.constraint(
        Constraint::task("force", f, Target::Value(f_d))
            .with_gain(gain)
            .with_meas(f_m),
    )
    .unwrap();
    b.constraint(Constraint::measurement("force_meas", f, f_m).with_gain(l))
        .unwrap();
    b.build().unwrap()
}

struct Run {
    t: Vec<f64>,
    force_error: Vec<f64>,
    prediction_error: Vec<f64>,
    dhat: Vec<f64>,
}

/// Closed loop from `x_c = 0`: the true contact moves as `x_u0 + v t`, the
/// estimate starts at `xhat0`; rejection is switched on from `t_reject`
/// (never if infinite).
fn run(task: &Task, x_u0: f64, xhat0: f64, v: f64, t_end: f64, t_reject: f64) -> Run {
    let mut ctl = Interpreted::new(task).unwrap();
    ctl.set_estimate("x_u", xhat0).unwrap();
    let mut x_c = 0.0;
    let mut r = Run {
        t: vec![],
        force_error: vec![],
        prediction_error: vec![],
        dhat: vec![],
    };
    let steps = (t_end / DT).round() as usize;
    for n in 0..steps {
        let t = n as f64 * DT;
        let f_m = K_SPRING * (x_u0 + v * t - x_c);
        ctl.set_input("f_m", f_m).unwrap();
        ctl.set_switch("reject", t >= t_reject).unwrap();
        let out = ctl.step(&[], DT).unwrap();
        r.t.push(t);
        r.force_error.push(out.task_errors[0]);
        r.prediction_error.push(out.prediction_errors[0]);
        r.dhat.push(out.xhat_u_dot[0]);
        x_c = out.x_v[0];
    }
    r
}

#[test]
fn force_error_decays_with_the_task_gain() {
    for task in tasks() {
        // Contact 8 mm deep at first: f = 8 N, error -2 N; the estimate is
        // wrong by 3 mm, which the model/measurement split keeps out.
        let r = run(&task, 0.008, 0.005, 0.0, 2.0, f64::INFINITY);
        let e0 = r.force_error[0];
        assert!((e0 - (-2.0)).abs() < 1e-9, "e0 = {e0}");
        let mut worst = 0.0f64;
        for (t, e) in r.t.iter().zip(&r.force_error) {
            worst = worst.max((e - e0 * (-K * t).exp()).abs() / e0.abs());
        }
        println!(
            "force error vs e0 exp(-K t): max deviation {:.3}% of |e0|",
            worst * 100.0
        );
        assert!(worst <= 0.01, "deviation {worst}");
    }
}

#[test]
fn estimator_tracks_a_constant_velocity_disturbance() {
    for task in tasks() {
        let v = 0.002; // m/s: the contact recedes, k v = 2 N/s
        let r = run(&task, 0.01, 0.01, v, 4.0, f64::INFINITY);
        let e_ss = -K_SPRING * v / L;
        let e0 = r.prediction_error[0];
        let mut worst = 0.0f64;
        for (t, e) in r.t.iter().zip(&r.prediction_error) {
            let model = e_ss + (e0 - e_ss) * (-L * t).exp();
            worst = worst.max((e - model).abs() / (e0 - e_ss).abs());
        }
        let dhat_end = *r.dhat.last().unwrap();
        println!(
            "prediction error vs e_ss + (e0 - e_ss) exp(-L t): max deviation {:.3}%; \
         dhat at 4 s = {dhat_end:.6} (true {v})",
            worst * 100.0
        );
        assert!(worst <= 0.01, "deviation {worst}");
        assert!((dhat_end - v).abs() <= 0.01 * v, "dhat {dhat_end}");
    }
}

#[test]
fn rejection_removes_the_steady_state_force_error() {
    for task in tasks() {
        let v = 0.002;
        // Without rejection: the closed-form lag k v / K.
        let off = run(&task, 0.01, 0.01, v, 6.0, f64::INFINITY);
        let lag = K_SPRING * v / K;
        let e_off = *off.force_error.last().unwrap();
        // With rejection from t = 1 s.
        let on = run(&task, 0.01, 0.01, v, 6.0, 1.0);
        let e_on = *on.force_error.last().unwrap();
        println!(
            "steady-state force error: off {e_off:.4} N (closed form {lag:.4}), on {e_on:.2e} N"
        );
        assert!((e_off - lag).abs() <= 0.01 * lag, "off {e_off} vs {lag}");
        assert!(e_on.abs() <= 0.01 * lag, "on {e_on}");
        // Before the switch both runs are identical: the dhat term is absent.
        let k = (0.5 / DT) as usize;
        assert_eq!(off.force_error[k], on.force_error[k]);
    }
}

/// The other three 1-dof tasks of Fig. 1 reach their set-points in closed
/// loop with a static environment (the true uncertainty differs from the
/// initial estimate).
#[test]
fn fig1_position_rotation_and_moment_tasks_converge() {
    // (file, measured input, set-point input, set-point, stiffness k with
    // measurement = k * (x_u_true - x_c), x_u_true)
    let cases = [
        (
            "tasks/fig1/position_1dof.tfa",
            "d_m",
            "d_d",
            0.05,
            1.0,
            0.12,
        ),
        ("tasks/fig1/rotation_1dof.tfa", "a_m", "a_d", 0.2, 1.0, 0.5),
        ("tasks/fig1/moment_1dof.tfa", "m_m", "m_d", 1.0, 50.0, 0.1),
    ];
    for (file, meas, setpoint, target, k, x_u_true) in cases {
        let task = load_task(examples_path(file)).unwrap();
        let mut ctl = Interpreted::new(&task).unwrap();
        ctl.set_input(setpoint, target).unwrap();
        let mut x_c = 0.0;
        let mut last = (0.0, 0.0);
        for _ in 0..5000 {
            ctl.set_input(meas, k * (x_u_true - x_c)).unwrap();
            let out = ctl.step(&[], DT).unwrap();
            x_c = out.x_v[0];
            last = (out.task_errors[0], out.xhat_u[0]);
        }
        let measured = k * (x_u_true - x_c);
        println!(
            "{file}: measured {measured:.6} (set-point {target}), xhat_u {:.6} (true {x_u_true})",
            last.1
        );
        assert!(
            (measured - target).abs() <= 1e-4 * target.abs().max(1.0),
            "{file}"
        );
        assert!(
            (last.1 - x_u_true).abs() <= 1e-4,
            "{file}: estimate {}",
            last.1
        );
    }
}
