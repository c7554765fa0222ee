//! Build time of pose plus full geometric Jacobian of synthetic serial
//! chains (URDF import, symbolic kinematics, differentiation, tape
//! compilation), 6 to 48 revolute joints.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    missing_docs
)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use tfa_codegen::urdf::Robot;
use tfa_tests::{SymbolicPose, chain_urdf};

fn chains(c: &mut Criterion) {
    let mut group = c.benchmark_group("build/chain_pose_jacobian");
    group.sample_size(10);
    for n in [6usize, 12, 24, 48] {
        let text = chain_urdf(n, 100 + n as u64);
        group.bench_with_input(BenchmarkId::from_parameter(n), &text, |b, text| {
            b.iter(|| {
                let robot = Robot::from_urdf_str(text, "chain.urdf").unwrap();
                SymbolicPose::new(&robot, &format!("l{n}"), "l0").cone_nodes
            })
        });
    }
    group.finish();
}

criterion_group!(benches, chains);
criterion_main!(benches);
