//! A row that evaluates to NaN is refused by the generated tick, which
//! names it (`Error::NonFiniteRow`), and the state stays as it was. The
//! tick checks the values it wrote in one pass and searches the rows for
//! the bad one only then, so this is the path a NaN takes.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[allow(dead_code, unused, clippy::all, clippy::pedantic)]
mod nan_row {
    include!(concat!(env!("OUT_DIR"), "/nan_row.rs"));
}

use nan_row::{Controller, Inputs, M_C, TASK_ROW_NAMES};
use tfa_runtime::{Error, Side};

#[test]
fn a_nan_row_is_refused_and_named() {
    let mut ctl = Controller::new();
    let inputs = Inputs {
        dt: 0.01,
        ..Inputs::DEFAULT
    };
    // sqrt(1): fine.
    ctl.step(&inputs).unwrap();
    let root = (0..M_C)
        .find(|&i| TASK_ROW_NAMES[i].starts_with("root"))
        .unwrap();
    ctl.state.x_v[1] = -0.5;
    let before = ctl.state;
    let err = ctl.step(&inputs).unwrap_err();
    assert_eq!(
        err,
        Error::NonFiniteRow {
            side: Side::Controller,
            row: root
        }
    );
    assert_eq!(ctl.state, before, "the state changed on an error");
    // Back to a valid state, the tick runs again.
    ctl.state.x_v[1] = 0.25;
    ctl.step(&inputs).unwrap();
}
