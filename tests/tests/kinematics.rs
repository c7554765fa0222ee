//! Symbolic kinematics against independent references: the UR10 DH closed
//! form, an independently coded geometric Jacobian, and central finite
//! differences of the generated values.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    missing_docs
)]

use nalgebra::Matrix4;
use tfa_codegen::urdf::Robot;
use tfa_tests::{
    PoseValues, SymbolicPose, angular_fd, examples_path, numeric_fk, numeric_geometric_jacobian,
    rng, uniform, ur10_dh_fk, ur10_dh_jacobian,
};

const TAU: f64 = std::f64::consts::TAU;
/// Central-difference step; the truncation error is O(h^2) ~ 1e-12 times
/// third derivatives of order one, the rounding error ~ 1e-16 / h ~ 1e-10.
const H: f64 = 1e-6;

fn ur10() -> Robot {
    Robot::from_file(examples_path("robots/ur10.urdf")).unwrap()
}

fn mixed() -> Robot {
    Robot::from_file(examples_path("robots/test_mixed.urdf")).unwrap()
}

fn max_abs(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
    (a - b).abs().max()
}

/// Largest difference between the Jacobian by differentiation and the one
/// from the kinematic structure.
fn screw_vs_diff(v: &PoseValues) -> f64 {
    let mut worst = 0.0f64;
    for (a, b) in v.jac.iter().zip(&v.screw_jac) {
        for (x, y) in a.iter().zip(b) {
            worst = worst.max((x - y).abs());
        }
    }
    worst
}

/// Checks the symbolic Jacobians at `q` against central finite differences
/// of the symbolic pose; returns the largest deviation (linear, angular,
/// rotation vector).
fn fd_check(sp: &mut SymbolicPose, q: &[f64], at: &PoseValues) -> (f64, f64, f64) {
    let (mut lin, mut ang, mut rv) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[j] += H;
        qm[j] -= H;
        let p = sp.eval(&qp);
        let m = sp.eval(&qm);
        for k in 0..3 {
            let fd = (p.pose[(k, 3)] - m.pose[(k, 3)]) / (2.0 * H);
            lin = lin.max((fd - at.jac[k][j]).abs());
        }
        let w = angular_fd(&p.pose, &m.pose, &at.pose, H);
        for k in 0..3 {
            ang = ang.max((w[k] - at.jac[3 + k][j]).abs());
        }
        for k in 0..3 {
            let fd = (p.rotvec[k] - m.rotvec[k]) / (2.0 * H);
            rv = rv.max((fd - at.rotvec_jac[k][j]).abs());
        }
    }
    (lin, ang, rv)
}

#[test]
fn ur10_tool0_matches_dh_closed_form() {
    let robot = ur10();
    let mut sp = SymbolicPose::new(&robot, "tool0", "base_link");
    assert_eq!(sp.n, 6);
    let mut r = rng(1);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|_| uniform(&mut r, -TAU, TAU));
        let v = sp.eval(&q);
        worst = worst.max(max_abs(&v.pose, &ur10_dh_fk(&q)));
    }
    println!("UR10 FK vs DH, 1000 configurations: max |error| = {worst:.3e}");
    assert!(worst <= 1e-12, "max error {worst:e}");
}

#[test]
fn ur10_jacobians_match_geometric_and_finite_differences() {
    let robot = ur10();
    let mut sp = SymbolicPose::new(&robot, "tool0", "base_link");
    let mut r = rng(2);
    let (mut geo, mut lin, mut ang, mut rv) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut screw = 0.0f64;
    let mut checked_rv = 0;
    for _ in 0..300 {
        let q: [f64; 6] = std::array::from_fn(|_| uniform(&mut r, -TAU, TAU));
        let v = sp.eval(&q);
        let reference = ur10_dh_jacobian(&q);
        screw = screw.max(screw_vs_diff(&v));
        for row in 0..6 {
            for col in 0..6 {
                geo = geo.max((v.jac[row][col] - reference[row][col]).abs());
            }
        }
        let (l, a, rvd) = fd_check(&mut sp, &q, &v);
        lin = lin.max(l);
        ang = ang.max(a);
        // The rotation vector is not differentiable at an angle of pi;
        // near it the finite difference itself is meaningless.
        if v.rotvec.norm() < std::f64::consts::PI - 1e-2 {
            rv = rv.max(rvd);
            checked_rv += 1;
        }
    }
    println!(
        "UR10 Jacobian, 300 configurations: vs geometric {geo:.3e}, vs FD linear {lin:.3e}, \
         angular {ang:.3e}, rotation vector {rv:.3e} ({checked_rv} configurations)"
    );
    println!("UR10 Jacobian from the kinematic structure vs by differentiation: {screw:.3e}");
    assert!(geo <= 1e-12, "geometric {geo:e}");
    assert!(screw <= 1e-12, "structural vs differentiated {screw:e}");
    assert!(lin <= 1e-6 && ang <= 1e-6, "fd {lin:e} {ang:e}");
    assert!(rv <= 1e-6, "rotvec fd {rv:e}");
    assert!(checked_rv > 200);
}

#[test]
fn mixed_joint_types_match_numeric_kinematics() {
    let robot = mixed();
    let mut sp = SymbolicPose::new(&robot, "tip", &robot.links()[robot.root().index()].name);
    let tip = robot.link("tip").unwrap();
    assert!(sp.n >= 3, "test robot has {} independent joints", sp.n);
    let mut r = rng(3);
    let (mut fk, mut geo, mut lin, mut ang) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for _ in 0..500 {
        let q: Vec<f64> = (0..sp.n).map(|_| uniform(&mut r, -2.0, 2.0)).collect();
        let v = sp.eval(&q);
        assert!(screw_vs_diff(&v) <= 1e-12);
        fk = fk.max(max_abs(&v.pose, &numeric_fk(&robot, &q, tip)));
        let cols = numeric_geometric_jacobian(&robot, &q, tip);
        for (c, col) in cols.iter().enumerate() {
            for row in 0..6 {
                geo = geo.max((v.jac[row][c] - col[row]).abs());
            }
        }
        let (l, a, _) = fd_check(&mut sp, &q, &v);
        lin = lin.max(l);
        ang = ang.max(a);
    }
    println!(
        "mixed URDF, 500 configurations: FK {fk:.3e}, Jacobian vs geometric {geo:.3e}, \
         vs FD linear {lin:.3e}, angular {ang:.3e}"
    );
    assert!(fk <= 1e-12 && geo <= 1e-12, "fk {fk:e} geo {geo:e}");
    assert!(lin <= 1e-6 && ang <= 1e-6, "fd {lin:e} {ang:e}");
}

#[test]
fn frame_between_arbitrary_links_is_consistent() {
    // base_T_tool0 = base_T_forearm * forearm_T_tool0, and a link in itself
    // is the identity.
    let robot = ur10();
    let mut a = SymbolicPose::new(&robot, "forearm_link", "base_link");
    let mut b = SymbolicPose::new(&robot, "tool0", "forearm_link");
    let mut c = SymbolicPose::new(&robot, "tool0", "base_link");
    let mut d = SymbolicPose::new(&robot, "base_link", "tool0");
    let mut e = SymbolicPose::new(&robot, "wrist_2_link", "wrist_2_link");
    let mut r = rng(4);
    for _ in 0..100 {
        let q: [f64; 6] = std::array::from_fn(|_| uniform(&mut r, -TAU, TAU));
        // Both Jacobians agree also across the tree (joints on the base's
        // branch count negatively).
        for sp in [&mut a, &mut b, &mut d] {
            let v = sp.eval(&q);
            assert!(screw_vs_diff(&v) <= 1e-12, "{:e}", screw_vs_diff(&v));
        }
        let ab = a.eval(&q).pose * b.eval(&q).pose;
        let cp = c.eval(&q).pose;
        assert!(max_abs(&ab, &cp) <= 1e-12);
        let inv = d.eval(&q).pose * cp;
        assert!(max_abs(&inv, &Matrix4::identity()) <= 1e-12);
        assert!(max_abs(&e.eval(&q).pose, &Matrix4::identity()) == 0.0);
    }
}
