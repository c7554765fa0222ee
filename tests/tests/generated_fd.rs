//! Symbolic Jacobians of the generated code against central finite
//! differences of the generated values: for every controller and estimator
//! row, the derivative of its model value (`Evaluation::task_values`,
//! `Evaluation::predictions`) with respect to each joint, virtual state and
//! uncertainty. Rows whose model uses `make_constant` (g6 and the x_v2
//! bookkeeping row freeze the direction of {tf}'s axes on purpose) have a
//! Jacobian that is not the derivative of their value, and are skipped.
#![allow(
    clippy::approx_constant,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    missing_docs
)]

use tfa_codegen::expr::{Node, UnOp};
use tfa_codegen::lang::load_task;
use tfa_generated::contour_scenario2 as s2;
use tfa_tests::{examples_path, rng, uniform};

const H: f64 = 1e-6;

#[test]
fn generated_jacobians_match_finite_differences() {
    let task = load_task(examples_path("tasks/contour_scenario2.tfa")).unwrap();
    let g = &task.graph;
    let frozen = |name: &str| {
        task.constraint(name).is_some_and(|c| {
            g.cone(&[c.expr])
                .iter()
                .any(|&id| matches!(g.node(id), Node::Un(UnOp::MakeConst, _)))
        })
    };
    // Generated row names carry the file position: "g6 (path:58:6)".
    let row_name = |k: usize| s2::TASK_ROW_NAMES[k].split(' ').next().unwrap_or("");
    let skip: Vec<bool> = (0..s2::M_C).map(|k| frozen(row_name(k))).collect();
    assert_eq!(skip.iter().filter(|&&s| s).count(), 2, "{skip:?}");

    let mut r = rng(31);
    let mut ctl = s2::Controller::new();
    let (mut worst_c, mut worst_u, mut worst_e) = (0.0f64, 0.0f64, 0.0f64);
    let mut checked = 0usize;
    for _ in 0..200 {
        let base = s2::Inputs {
            q: [
                uniform(&mut r, -0.3, 0.3),
                -1.5708 + uniform(&mut r, -0.3, 0.3),
                1.5708 + uniform(&mut r, -0.3, 0.3),
                -1.5708 + uniform(&mut r, -0.3, 0.3),
                -1.5708 + uniform(&mut r, -0.3, 0.3),
                uniform(&mut r, -0.3, 0.3),
            ],
            dt: 0.005,
            f_s: [uniform(&mut r, 2.0, 20.0), uniform(&mut r, -3.0, 3.0), 0.0],
            ..s2::Inputs::DEFAULT
        };
        ctl.state.x_v = [uniform(&mut r, -0.5, 0.5), uniform(&mut r, -0.01, 0.01)];
        ctl.state.xhat_u = [
            std::f64::consts::FRAC_PI_2 + uniform(&mut r, -0.5, 0.5),
            uniform(&mut r, -0.01, 0.01),
        ];
        let ev = ctl.evaluate(&base).unwrap();
        // Controllable states: joints then virtual states.
        for j in 0..s2::N_C {
            let at = |ctl: &mut s2::Controller, d: f64| {
                let mut i = base;
                let mut c = ctl.clone();
                if j < s2::N_Q {
                    i.q[j] += d;
                } else {
                    c.state.x_v[j - s2::N_Q] += d;
                }
                c.evaluate(&i).unwrap()
            };
            let p = at(&mut ctl, H);
            let m = at(&mut ctl, -H);
            for k in 0..s2::M_C {
                if skip[k] {
                    continue;
                }
                let fd = (p.task_values[k] - m.task_values[k]) / (2.0 * H);
                let a = ev.controller.a[k][j];
                worst_c = worst_c.max((fd - a).abs() / a.abs().max(1.0));
                checked += 1;
            }
        }
        // Uncertainties: J_u of the controller rows and the estimator's J.
        for u in 0..s2::N_U {
            let at = |ctl: &s2::Controller, d: f64| {
                let mut c = ctl.clone();
                c.state.xhat_u[u] += d;
                c.evaluate(&base).unwrap()
            };
            let p = at(&ctl, H);
            let m = at(&ctl, -H);
            for k in 0..s2::M_C {
                if skip[k] {
                    continue;
                }
                let fd = (p.task_values[k] - m.task_values[k]) / (2.0 * H);
                let a = ev.j_u[k][u];
                worst_u = worst_u.max((fd - a).abs() / a.abs().max(1.0));
            }
            for k in 0..s2::M_E {
                let fd = (p.predictions[k] - m.predictions[k]) / (2.0 * H);
                let a = ev.estimator.a[k][u];
                worst_e = worst_e.max((fd - a).abs() / a.abs().max(1.0));
            }
        }
    }
    println!(
        "generated Jacobians vs central differences (h = {H:e}), 200 states, {checked} entries: \
         J_c {worst_c:.2e}, J_u {worst_u:.2e}, estimator {worst_e:.2e} (relative to max(1, |J|))"
    );
    assert!(worst_c <= 1e-6 && worst_u <= 1e-6 && worst_e <= 1e-6);
}
