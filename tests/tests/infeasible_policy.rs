//! Infeasible hard rows (issue 14, item 2): the error names the row the
//! least-violation compromise violates most, generated and interpreted
//! alike; under `options on_infeasible = relax` the tick goes on with that
//! compromise, the joint position limits and velocity bounds still exact,
//! the relaxed rows flagged. On the UR10 pose task of `tests/tasks/`
//! (six hard rows, the URDF limits, K = 20/s) at random states.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::lang::parse_task;
use tfa_runtime::Error;
use tfa_runtime::controller::{DynController, NameList, Slotted};
use tfa_tests::{rng, uniform};

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod ur10_pose_error {
    include!(concat!(env!("OUT_DIR"), "/ur10_pose_error.rs"));
}
#[allow(dead_code, clippy::all, clippy::pedantic)]
mod ur10_pose_relax {
    include!(concat!(env!("OUT_DIR"), "/ur10_pose_relax.rs"));
}

fn interpreted(policy: &str) -> InterpretedTask {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks");
    let text = std::fs::read_to_string(dir.join("ur10_pose.tfa")).unwrap();
    let with = format!("{text}\noptions on_infeasible = {policy};\n");
    let task = parse_task(&with, "ur10_pose.tfa", &dir).unwrap_or_else(|d| panic!("{d}"));
    InterpretedTask::new(&task).unwrap()
}

/// One random state: joints within ±2.5 rad of zero, a random set-point;
/// the gain `K` (set on `c`) from 0.03 to 20 1/s, so that some states ask
/// for more than the velocity limits allow and some do not.
fn random_state(
    c: &mut dyn DynController,
    r: &mut rand_chacha::ChaCha8Rng,
) -> (Vec<f64>, Vec<bool>, f64) {
    let k = 10f64.powf(uniform(r, -1.5, 1.3));
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    for v in values.iter_mut().take(6) {
        *v = uniform(r, -2.5, 2.5);
    }
    values[c.index_of(NameList::InputValues, "dt").unwrap()] = 0.002;
    // The set-point within reach or not.
    for (n, lo, hi) in [
        ("p_d.x", -0.9, 0.9),
        ("p_d.y", -0.9, 0.9),
        ("p_d.z", -0.2, 1.0),
        ("rpy_d.x", -3.1, 3.1),
        ("rpy_d.y", -1.0, 1.0),
        ("rpy_d.z", -3.1, 3.1),
    ] {
        values[c.index_of(NameList::InputValues, n).unwrap()] = uniform(r, lo, hi);
    }
    (values, switches, k)
}

fn with_gain(c: &mut dyn DynController, k: f64) {
    let i = c.index_of(NameList::Params, "K").unwrap();
    c.set_param(i, k).unwrap();
}

/// Generated (active set) and interpreted (clarabel, polished) solutions
/// of the compromise, whose relaxed rows weigh 1e6 times the largest other
/// weight, relative.
const RELAXED_TOL: f64 = 1e-12;

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs().max(y.abs())))
}

/// `relax`: generated and interpreted give the same joint velocities at
/// 300 random states, feasible or not; where the hard rows cannot all
/// hold, both flag the same relaxed rows (never a joint limit) and every
/// joint velocity is within its URDF bound.
#[test]
fn relax_goes_on_with_the_compromise_generated_equal_interpreted() {
    let mut generated = Slotted::new(ur10_pose_relax::Controller::new());
    let mut interp = interpreted("relax");
    let limits = <ur10_pose_relax::Controller as tfa_runtime::Controller>::VELOCITY_LIMIT;
    let names = ur10_pose_relax::TASK_ROW_NAMES;
    let mut r = rng(142);
    let (mut infeasible, mut worst_feasible, mut worst_relaxed) = (0, 0.0_f64, 0.0_f64);
    for k in 0..300 {
        let (values, switches, gain) = random_state(&mut generated, &mut r);
        generated.reset();
        interp.reset();
        with_gain(&mut generated, gain);
        with_gain(&mut interp, gain);
        let g = generated.step_slots(&values, &switches);
        let i = interp.step_slots(&values, &switches);
        assert_eq!(g.is_ok(), i.is_ok(), "state {k}: {g:?} vs {i:?}");
        if g.is_err() {
            // Only when the limits themselves conflict.
            assert_eq!(g, i, "state {k}");
            continue;
        }
        let (og, oi) = (generated.outputs().unwrap(), interp.outputs().unwrap());
        assert_eq!(og.relaxed_task_rows, oi.relaxed_task_rows, "state {k}");
        let relaxed = og.relaxed_task_rows.iter().any(|&f| f);
        if relaxed {
            infeasible += 1;
            for (f, n) in og.relaxed_task_rows.iter().zip(names) {
                assert!(
                    !(*f && n.starts_with("joint_limit.")),
                    "state {k}: {n} relaxed"
                );
            }
        }
        for (u, lim) in og.u_q.iter().zip(limits) {
            assert!(
                u.abs() <= lim * (1.0 + 1e-12),
                "state {k}: {u} beyond {lim}"
            );
        }
        let d = og.u_q.iter().zip(oi.u_q).fold(0.0_f64, |m, (a, b)| {
            m.max((a - b).abs() / (1.0 + a.abs().max(b.abs())))
        });
        if relaxed {
            worst_relaxed = worst_relaxed.max(d);
        } else {
            worst_feasible = worst_feasible.max(d);
        }
        let tol = if relaxed { RELAXED_TOL } else { 1e-12 };
        assert!(
            close(og.u_q, oi.u_q, tol),
            "state {k}: {:?} vs {:?}",
            og.u_q,
            oi.u_q
        );
    }
    println!(
        "relax: {infeasible} of 300 random states infeasible; generated vs interpreted u within {worst_feasible:.1e} (feasible), {worst_relaxed:.1e} (relaxed), relative"
    );
    assert!(
        (30..270).contains(&infeasible),
        "{infeasible} infeasible states of 300: the test does not test both cases"
    );
}

/// `error` (the default): the same infeasible states fail the tick, and
/// the generated and the interpreted error name the same row; the error
/// text names it (with its file position).
#[test]
fn error_names_the_row_violated_most_generated_equal_interpreted() {
    type C = ur10_pose_error::Controller;
    let mut generated = Slotted::new(C::new());
    let mut interp = interpreted("error");
    let mut relax = Slotted::new(ur10_pose_relax::Controller::new());
    let mut r = rng(142);
    let (mut failed, mut same) = (0, 0);
    for k in 0..300 {
        let (values, switches, gain) = random_state(&mut generated, &mut r);
        generated.reset();
        interp.reset();
        relax.reset();
        with_gain(&mut generated, gain);
        with_gain(&mut interp, gain);
        with_gain(&mut relax, gain);
        let g = generated.step_slots(&values, &switches);
        let i = interp.step_slots(&values, &switches);
        let x = relax.step_slots(&values, &switches);
        let relaxed = x.is_ok()
            && relax
                .outputs()
                .unwrap()
                .relaxed_task_rows
                .iter()
                .any(|&f| f);
        match g {
            Ok(()) => {
                assert!(i.is_ok() && !relaxed, "state {k}: {i:?}");
            }
            Err(e) => {
                failed += 1;
                let Error::Infeasible { row, .. } = e else {
                    panic!("state {k}: {e:?}")
                };
                assert!(row < ur10_pose_error::M_C, "state {k}: row {row}");
                let text = <C as tfa_runtime::Controller>::describe(e).to_string();
                assert!(
                    text.contains(ur10_pose_error::TASK_ROW_NAMES[row]),
                    "{text}"
                );
                if i == Err(e) {
                    same += 1;
                }
                assert!(
                    matches!(i, Err(Error::Infeasible { .. })),
                    "state {k}: {i:?}"
                );
            }
        }
    }
    println!("error: {failed} of 300 states failed; the same row named by both in {same}");
    assert!((30..270).contains(&failed), "{failed}");
    assert_eq!(
        same, failed,
        "the generated and the interpreted error name different rows"
    );
}

/// The flags name the conflict, not every row: `x -> 1` and `x -> -1`
/// are relaxed (the compromise meets them halfway, u_x = 0), `y -> 1`
/// holds; under `error` the error's row is one of the two and the message
/// names both, not the third.
#[test]
fn only_the_conflicting_rows_are_flagged() {
    let text = |policy: &str| {
        format!(
            "virtual x = 0;\nvirtual y = 0;\ntask one: x -> 1, K = 1;\ntask minus: x -> -1, K = 1;\n\
             task other: y -> 1, K = 2;\noptions on_infeasible = {policy};\n"
        )
    };
    let load = |policy: &str| {
        let t = parse_task(&text(policy), "conflict.tfa", std::path::Path::new("."))
            .unwrap_or_else(|d| panic!("{d}"));
        InterpretedTask::new(&t).unwrap()
    };
    let mut c = load("relax");
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    values[c.index_of(NameList::InputValues, "dt").unwrap()] = 0.01;
    c.step_slots(&values, &switches).unwrap();
    let o = c.outputs().unwrap();
    assert_eq!(o.relaxed_task_rows, &[true, true, false]);
    assert!(
        o.u_v[0].abs() < 1e-12 && (o.u_v[1] - 2.0).abs() < 1e-5,
        "{:?}",
        o.u_v
    );
    let mut e = load("error");
    let err = e.step_slots(&values, &switches).unwrap_err();
    assert!(
        matches!(err, Error::Infeasible { row: 0 | 1, .. }),
        "{err:?}"
    );
    let mut text = String::new();
    e.describe_error(err, &mut text).unwrap();
    assert!(
        text.contains("one (conflict.tfa:3:6)") && text.contains("minus (conflict.tfa:4:6)"),
        "{text}"
    );
    assert!(!text.contains("other"), "{text}");
}
