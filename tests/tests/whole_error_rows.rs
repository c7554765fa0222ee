//! Rows are derived from the whole constraint (issue 14, item 1): the
//! Jacobians of a row are those of its error `y - y_d` (or of `y - bound`),
//! so a target or a bound that depends on the states enters them as the
//! expression does. Before, they came from the left side alone: an
//! uncertainty in the target was never fed forward, a target depending on
//! a controllable state gave a wrong `J_c`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::lang::parse_task;
use tfa_runtime::controller::{DynController, NameList, Slotted};
use tfa_tests::{rng, uniform};

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod target_side_1dof {
    include!("../../codegen/tests/fixtures/target_side_1dof.rs");
}

/// Steps `c` once from the state `x_v`, `xhat_u` with the inputs `named`
/// (by slot name; `dt` 1 ms) and switches `on`; `(u_v, xhat_u_dot, dhat)`.
fn step(
    c: &mut dyn DynController,
    x_v: &[f64],
    xhat_u: &[f64],
    named: &[(&str, f64)],
    on: &[(&str, bool)],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    values[c.index_of(NameList::InputValues, "dt").unwrap()] = 1e-3;
    for (n, v) in named {
        values[c.index_of(NameList::InputValues, n).unwrap()] = *v;
    }
    for (n, v) in on {
        switches[c.index_of(NameList::Switches, n).unwrap()] = *v;
    }
    c.reset();
    c.set_state(x_v, xhat_u, 0.0).unwrap();
    c.step_slots(&values, &switches).unwrap();
    let o = c.outputs().unwrap();
    (o.u_v.to_vec(), o.xhat_u_dot.to_vec(), o.dhat.to_vec())
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs()))
}

/// Mirrored spellings of one constraint give the same controller and the
/// same estimator: `d -> d_d`, `d - d_d -> 0`, `-d -> -d_d`, `d_d -> d`
/// for the task; `d -> d_m`, `d - d_m -> 0`, `d_m -> d` for the
/// measurement (paper Fig. 1a), at 40 random states and inputs.
#[test]
fn mirrored_spellings_give_the_same_controller_and_estimator() {
    let tasks = ["d -> d_d", "d - d_d -> 0", "-d -> -d_d", "d_d -> d"];
    let measures = ["d -> d_m", "d - d_m -> 0", "d_m -> d"];
    let make = |t: &str, m: &str| {
        let text = format!(
            "param K = 3;\nparam L = 5;\ninput d_d = 0.05;\ninput d_m = 0.05;\n\
             virtual x_c = 0;\nuncontrollable x_u = 0.1;\nlet d = x_u - x_c;\n\
             task distance: {t}, K = K;\nmeasure seen: {m}, L = L;\n"
        );
        let task = parse_task(&text, "mirror.tfa", std::path::Path::new("."))
            .unwrap_or_else(|d| panic!("{t} / {m}: {d}"));
        InterpretedTask::new(&task).unwrap()
    };
    let mut base = make(tasks[0], measures[0]);
    let mut r = rng(14);
    let mut worst: f64 = 0.0;
    for _ in 0..40 {
        let x_c = uniform(&mut r, -1.0, 1.0);
        let x_u = uniform(&mut r, -1.0, 1.0);
        let inputs = [
            ("d_d", uniform(&mut r, -0.2, 0.2)),
            ("d_m", uniform(&mut r, -1.0, 1.0)),
        ];
        let want = step(&mut base, &[x_c], &[x_u], &inputs, &[]);
        for t in tasks {
            for m in measures {
                let got = step(&mut make(t, m), &[x_c], &[x_u], &inputs, &[]);
                assert!(
                    close(&got.0, &want.0, 1e-12) && close(&got.1, &want.1, 1e-12),
                    "`{t}` / `{m}`: {got:?} vs {want:?}"
                );
                worst = worst
                    .max((got.0[0] - want.0[0]).abs())
                    .max((got.1[0] - want.1[0]).abs());
            }
        }
    }
    println!("mirrored spellings: u and xhat_u_dot within {worst:.1e}");
}

/// The fixture's rows against their closed form at one state: the target
/// offset `b` fed forward while its switch is on (and not when off), the
/// target `0.5 x2` and the moving band in the Jacobians, the measurement
/// written with its model on the right; generated and interpreted alike.
#[test]
fn targets_and_bounds_that_depend_on_the_states_enter_the_rows() {
    let task = tfa_codegen::lang::load_task(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../codegen/tests/fixtures/target_side_1dof.tfa"),
    )
    .unwrap_or_else(|d| panic!("{d}"));
    let x_v = [0.2, 1.0, 2.5, 0.1];
    let xhat = [0.05];
    let inputs = [("p_d", 0.3), ("b_m", 0.25)];
    // see_b: bdot = L (b_m - b) = 1. pos: u4 - J_u dhat = -K (x4 - p_d - b)
    // with J_u = -1: u4 = 0.5 + 1 with rejection, 0.5 without. ratio and
    // the violated upper side of band (x3 - x2 <= 1) by their multipliers:
    // u1 = 0.48 - 0.4 l, u2 = -0.5 u1 - l, u3 = l, l = -1.24 / 1.8.
    let l = -1.24 / 1.8;
    let u1 = 0.48 - 0.4 * l;
    let want_rest = [u1, -0.5 * u1 - l, l];
    for (reject, u4) in [(true, 1.5), (false, 0.5)] {
        let on = [("reject_b", reject)];
        let mut generated = Slotted::new(target_side_1dof::Controller::new());
        let mut interp = InterpretedTask::new(&task).unwrap();
        let g = step(&mut generated, &x_v, &xhat, &inputs, &on);
        let i = step(&mut interp, &x_v, &xhat, &inputs, &on);
        println!("reject {reject}: generated {g:?}, interpreted {i:?}");
        assert!((g.1[0] - 1.0).abs() < 1e-12, "{g:?}");
        assert_eq!(g.2[0], if reject { g.1[0] } else { 0.0 });
        assert!((g.0[3] - u4).abs() < 1e-9, "{g:?}");
        assert!(close(&g.0[..3], &want_rest, 1e-9), "{g:?} vs {want_rest:?}");
        assert!(
            close(&g.0, &i.0, 1e-12) && close(&g.1, &i.1, 1e-12),
            "{g:?} vs {i:?}"
        );
    }
    // The band is two rows, one per side.
    let names = target_side_1dof::TASK_ROW_NAMES;
    assert!(names[2].starts_with("band.lower ") && names[3].starts_with("band.upper "));
}

/// Generated and interpreted agree on the fixture's rows at 200 random
/// states, inputs and switch settings (u and the estimator's solution
/// within 1e-12 relative).
#[test]
fn target_side_rows_generated_equal_interpreted_at_random_states() {
    let task = tfa_codegen::lang::load_task(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../codegen/tests/fixtures/target_side_1dof.tfa"),
    )
    .unwrap_or_else(|d| panic!("{d}"));
    let mut interp = InterpretedTask::new(&task).unwrap();
    let mut generated = Slotted::new(target_side_1dof::Controller::new());
    let mut r = rng(141);
    for _ in 0..200 {
        let x_v: Vec<f64> = (0..4).map(|_| uniform(&mut r, -2.0, 2.0)).collect();
        let xhat = [uniform(&mut r, -1.0, 1.0)];
        let inputs = [
            ("p_d", uniform(&mut r, -1.0, 1.0)),
            ("b_m", uniform(&mut r, -1.0, 1.0)),
        ];
        let on = [("reject_b", uniform(&mut r, 0.0, 1.0) > 0.5)];
        let g = step(&mut generated, &x_v, &xhat, &inputs, &on);
        let i = step(&mut interp, &x_v, &xhat, &inputs, &on);
        assert!(
            close(&g.0, &i.0, 1e-12) && close(&g.1, &i.1, 1e-12),
            "{g:?} vs {i:?}"
        );
    }
}
