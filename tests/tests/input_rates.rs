//! A target's rate fed forward (issue 14, item 4; eTaSL's derivative input
//! ports): `input p_d = .., rate = p_d_dot` makes `p_d_dot` the input's
//! time derivative in the row's `de/dt`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_runtime::controller::{DynController, NameList, Slotted};

#[allow(dead_code, clippy::all, clippy::pedantic)]
mod rate_feedforward_1dof {
    include!("../../codegen/tests/fixtures/rate_feedforward_1dof.rs");
}

/// Tracking `sin(w t)` (w = 1 rad/s, K = 2/s) for 10 s at 1 kHz: with its
/// rate the error is what the integration step leaves (2.2e-4 m, the
/// one-step Euler error at dt = 1 ms); without, it settles at the lag
/// `w / sqrt(K² + w²)` = 0.447 m of amplitude. Generated and interpreted
/// step alike the whole way.
#[test]
fn a_known_rate_removes_the_tracking_lag() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = tfa_codegen::lang::load_task(
        dir.join("../codegen/tests/fixtures/rate_feedforward_1dof.tfa"),
    )
    .unwrap_or_else(|d| panic!("{d}"));
    let mut interp = InterpretedTask::new(&task).unwrap();
    let mut generated = Slotted::new(rate_feedforward_1dof::Controller::new());
    let dt = 1e-3;
    let slot = |c: &dyn DynController, n: &str| c.index_of(NameList::InputValues, n).unwrap();
    let (mut worst_with, mut worst_without, mut worst_diff) = (0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..10_000 {
        let t = k as f64 * dt;
        for c in [&mut generated as &mut dyn DynController, &mut interp] {
            let mut values = vec![0.0; c.count(NameList::InputValues)];
            let mut switches = vec![false; c.count(NameList::Switches)];
            c.default_slots(&mut values, &mut switches);
            values[slot(c, "dt")] = dt;
            values[slot(c, "p_d")] = t.sin();
            values[slot(c, "p_d_dot")] = t.cos();
            values[slot(c, "p_free")] = t.sin();
            c.step_slots(&values, &switches).unwrap();
        }
        let (og, oi) = (generated.outputs().unwrap(), interp.outputs().unwrap());
        worst_diff = worst_diff
            .max((og.x_v[0] - oi.x_v[0]).abs())
            .max((og.x_v[1] - oi.x_v[1]).abs());
        let tn = t + dt;
        if tn > 5.0 {
            worst_with = worst_with.max((og.x_v[0] - tn.sin()).abs());
            worst_without = worst_without.max((og.x_v[1] - tn.sin()).abs());
        }
    }
    println!(
        "rate feed-forward: error after 5 s {worst_with:.1e} m with the rate, {worst_without:.3} m without; generated vs interpreted {worst_diff:.1e}"
    );
    assert!(worst_with < 5e-4, "{worst_with}");
    let lag = 1.0 / (4.0_f64 + 1.0).sqrt();
    assert!(
        (worst_without - lag).abs() < 0.01,
        "{worst_without} vs {lag}"
    );
    assert!(worst_diff < 1e-9, "{worst_diff}");
}

/// `rate` names another input of the same shape.
#[test]
fn a_rate_is_another_input_of_the_same_shape() {
    let check = |opts: &str, want: &str| {
        let text = format!(
            "virtual x = 0;\ninput v: vector = vector(0, 0, 0);\ninput p = 0, {opts};\ntask g: x -> p, K = 1;"
        );
        let d = tfa_codegen::lang::parse_task(&text, "r.tfa", std::path::Path::new("."))
            .map(|_| String::new())
            .unwrap_or_else(|d| d.to_string());
        assert!(d.contains(want), "`{opts}`: {d}");
    };
    check("rate = x", "the `rate` of input `p` is another input");
    check("rate = p", "the `rate` of input `p` is another input");
    check(
        "rate = v",
        "the `rate` of input `p` must be a scalar like the input, found vector",
    );
    check("rate = 2 * v", "is another input");
}
