//! Node counts of pose plus full Jacobian grow linearly with the number of
//! joints of a serial chain: the pose's derivatives come from the kinematic
//! structure (a few products per joint and entry), not from differentiating
//! the chain of compositions (which grew quadratically).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    missing_docs
)]

use tfa_codegen::urdf::Robot;
use tfa_tests::{SymbolicPose, chain_urdf, numeric_geometric_jacobian, rng, uniform};

#[test]
fn pose_and_jacobian_grow_linearly() {
    let sizes = [6usize, 12, 24, 48];
    let mut counts = Vec::new();
    println!("joints | cone nodes | tape length | nodes / joints");
    for &n in &sizes {
        let text = chain_urdf(n, 100 + n as u64);
        let robot = Robot::from_urdf_str(&text, "chain.urdf").unwrap();
        let mut sp = SymbolicPose::new(&robot, &format!("l{n}"), "l0");
        assert_eq!(sp.n, n);
        // The chain is generic: check its Jacobian once, so the counts are
        // counts of a correct expression.
        let mut r = rng(n as u64);
        let q: Vec<f64> = (0..n).map(|_| uniform(&mut r, -3.0, 3.0)).collect();
        let v = sp.eval(&q);
        let tip = robot.link(&format!("l{n}")).unwrap();
        let cols = numeric_geometric_jacobian(&robot, &q, tip);
        for (c, col) in cols.iter().enumerate() {
            for row in 0..6 {
                let e = (v.jac[row][c] - col[row]).abs();
                assert!(e <= 1e-11, "n={n} J[{row}][{c}] off by {e:e}");
            }
        }
        println!(
            "{n:6} | {:10} | {:11} | {:.1}",
            sp.cone_nodes,
            sp.tape.len(),
            sp.cone_nodes as f64 / n as f64
        );
        counts.push(sp.cone_nodes);
    }
    // Doubling the joints about doubles the nodes (linear growth gives 2;
    // differentiating the chain itself gave 3.0, 3.3 and 3.6 here).
    for w in counts.windows(2) {
        let ratio = w[1] as f64 / w[0] as f64;
        assert!(ratio <= 2.2, "growth ratio {ratio:.2} between {:?}", w);
    }
}
