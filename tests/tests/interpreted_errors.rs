//! Infeasible and non-finite ticks are errors that name the rows involved;
//! bad run-time values are refused before they reach a solve.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted::{Interpreted, Side, StepError};
use tfa_codegen::qp::QpError;
use tfa_codegen::task::{Constraint, Origin, Target, TaskBuilder};

#[test]
fn contradicting_hard_rows_are_named() {
    let mut b = TaskBuilder::new("conflict");
    let x = b.virtual_state("x", 0.0, 1.0).unwrap();
    let y = b.virtual_state("y", 0.0, 1.0).unwrap();
    let (one, two, k) = {
        let g = b.graph();
        (g.constant(1.0), g.constant(2.0), g.constant(1.0))
    };
    b.at(Origin::new("conflict.tfa", 3, 1));
    b.constraint(Constraint::task("want_one", x, Target::Value(one)).with_gain(k))
        .unwrap();
    b.at(Origin::new("conflict.tfa", 4, 1));
    b.constraint(Constraint::task("want_two", x, Target::Value(two)).with_gain(k))
        .unwrap();
    b.at(Origin::new("conflict.tfa", 5, 1));
    b.constraint(Constraint::task("unrelated", y, Target::Value(one)).with_gain(k))
        .unwrap();
    let mut ctl = Interpreted::new(&b.build().unwrap()).unwrap();
    let err = ctl.step(&[], 0.01).unwrap_err();
    let msg = err.to_string();
    println!("{msg}");
    match &err {
        StepError::Qp {
            side: Side::Controller,
            source: QpError::Infeasible { rows },
        } => {
            assert_eq!(rows.len(), 2, "{rows:?}");
            assert!(msg.contains("want_one (conflict.tfa:3:1)"), "{msg}");
            assert!(msg.contains("want_two (conflict.tfa:4:1)"), "{msg}");
            assert!(!msg.contains("unrelated"), "{msg}");
        }
        other => panic!("expected an infeasibility, got {other:?}"),
    }
}

#[test]
fn non_finite_rows_are_named() {
    let mut b = TaskBuilder::new("nan");
    let x = b.virtual_state("x", -1.0, 1.0).unwrap();
    let (r, zero, k) = {
        let g = b.graph();
        (g.sqrt(x), g.constant(0.0), g.constant(1.0))
    };
    b.at(Origin::new("nan.tfa", 7, 5));
    b.constraint(Constraint::task("root", r, Target::Value(zero)).with_gain(k))
        .unwrap();
    let mut ctl = Interpreted::new(&b.build().unwrap()).unwrap();
    let err = ctl.step(&[], 0.01).unwrap_err();
    assert!(
        matches!(&err, StepError::NonFiniteRow { side: Side::Controller, row, .. } if row == "root (nan.tfa:7:5)"),
        "{err}"
    );
}

#[test]
fn bad_runtime_values_are_refused() {
    let mut b = TaskBuilder::new("inputs");
    let f = b.input("f", 0.0).unwrap();
    let x = b.virtual_state("x", 0.0, 1.0).unwrap();
    let k = b.graph().constant(1.0);
    let e = b.graph().sub(x, f);
    let zero = b.graph().constant(0.0);
    b.constraint(Constraint::task("track", e, Target::Value(zero)).with_gain(k))
        .unwrap();
    let mut ctl = Interpreted::new(&b.build().unwrap()).unwrap();
    assert!(matches!(
        ctl.set_input("f", f64::NAN),
        Err(StepError::NonFiniteInput { .. })
    ));
    assert!(matches!(
        ctl.set_input("nope", 1.0),
        Err(StepError::Unknown { what: "input", .. })
    ));
    assert!(matches!(ctl.step(&[], 0.0), Err(StepError::TimeStep(_))));
    assert!(matches!(
        ctl.step(&[], f64::NAN),
        Err(StepError::TimeStep(_))
    ));
    assert!(matches!(
        ctl.step(&[1.0], 0.01),
        Err(StepError::JointCount { expected: 0, .. })
    ));
    // A refused value leaves the previous one in place.
    ctl.set_input("f", 2.0).unwrap();
    let _ = ctl.set_input("f", f64::INFINITY);
    let out = ctl.step(&[], 0.01).unwrap();
    assert!((out.u_v[0] - 2.0).abs() < 1e-6, "u = {}", out.u_v[0]);
}
