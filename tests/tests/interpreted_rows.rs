//! Row kinds in the interpreted tick: hard ranges, weighted soft rows,
//! velocity-level rows.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted::Interpreted;
use tfa_codegen::lang::load_task;

#[test]
fn ranges_soft_weights_and_velocity_rows() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/rows.tfa");
    let task = load_task(path).unwrap();
    let mut ctl = Interpreted::new(&task).unwrap();
    let dt = 0.01;
    let mut x_v = vec![0.0; 3];
    for _ in 0..1000 {
        x_v = ctl.step(&[], dt).unwrap().x_v.clone();
    }
    let (x, y, z) = (x_v[0], x_v[1], x_v[2]);
    println!("after 10 s: x = {x:.9}, y = {y:.9}, z = {z:.9}");
    // The hard range wins over the soft pull: x approaches 0.5 from below
    // as exp(-K t) and never exceeds it.
    assert!(x <= 0.5 + 1e-9 && x > 0.5 - 1e-6, "x = {x}");
    // Soft rows with weights 3 and 1 on targets 1 and -1: the weighted
    // mean 0.5 (regularization 1e-5 shifts it by far less than 1e-6).
    assert!((y - 0.5).abs() < 1e-6, "y = {y}");
    // Velocity level: z = v t exactly (forward Euler of a constant).
    assert!((z - 0.3 * 10.0).abs() < 1e-6, "z = {z}");
}
