//! One interpreted tick (estimator QP + controller QP, clarabel) of contour
//! following scenario 2, in contact, with both disturbances rejected.
#![allow(
    clippy::approx_constant,
    clippy::unwrap_used,
    clippy::expect_used,
    missing_docs
)]

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tfa_codegen::interpreted::Interpreted;
use tfa_codegen::lang::load_task;
use tfa_tests::examples_path;

fn scenario2_tick(c: &mut Criterion) {
    let task = load_task(examples_path("tasks/contour_scenario2.tfa")).unwrap();
    let mut ctl = Interpreted::new(&task).unwrap();
    ctl.set_input_vector("f_s", [9.0, 1.0, 0.0]).unwrap();
    ctl.set_switch("reject_d1", true).unwrap();
    ctl.set_switch("reject_d2", true).unwrap();
    let q = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
    c.bench_function("interpreted/contour_scenario2_tick", |b| {
        b.iter(|| {
            // Same state every tick: the robot does not move here.
            for v in ["x_v1", "x_v2"] {
                ctl.set_virtual(v, 0.0).unwrap();
            }
            for u in ["x_u1", "x_u2"] {
                ctl.set_estimate(u, 0.0).unwrap();
            }
            let out = ctl.step(black_box(&q), 0.005).unwrap();
            black_box(out.u_q[0])
        })
    });
}

criterion_group!(benches, scenario2_tick);
criterion_main!(benches);
