//! Constraints directly on a rotation (three rows on the rotation vector of
//! `inverse(R_d) * R`) and on a frame (six rows: position, then rotation),
//! issue 14 item 4: the same rows as written out by hand, named
//! `name.x .. name.rz`, and a closed loop on the UR10 that reaches the
//! pose.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use tfa_codegen::interpreted_task::InterpretedTask;
use tfa_codegen::lang::parse_task;
use tfa_runtime::controller::{DynController, NameList};
use tfa_tests::{examples_path, rng, uniform};

const HEAD: &str = r#"robot ur10 = urdf("ur10.urdf", base = "base_link");
param K = 2;
input p_d: vector = vector(0.5, 0.3, 0.4);
input rpy_d: vector = vector(3.0, 0.2, 0.5);
let flange = link(ur10, "tool0");
let R_d = rpy(rpy_d.x, rpy_d.y, rpy_d.z);
"#;

fn load(rows: &str) -> InterpretedTask {
    let text = format!("{HEAD}{rows}");
    let task =
        parse_task(&text, "pose.tfa", &examples_path("robots")).unwrap_or_else(|d| panic!("{d}"));
    InterpretedTask::new(&task).unwrap()
}

fn step(c: &mut dyn DynController, q: &[f64; 6]) -> Vec<f64> {
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    values[..6].copy_from_slice(q);
    values[c.index_of(NameList::InputValues, "dt").unwrap()] = 0.002;
    c.reset();
    c.step_slots(&values, &switches).unwrap();
    c.outputs().unwrap().u_q.to_vec()
}

/// `rotation(flange) -> R_d` and `flange -> frame(R_d, p_d)` are the rows
/// written out by hand, at 50 random joint positions (u within 1e-12).
#[test]
fn rotation_and_frame_constraints_are_their_rows_written_out() {
    let pairs = [
        (
            "task ori: rotation(flange) -> R_d, K = K;",
            "task ori: rotation_vector(inverse(R_d) * rotation(flange)) -> 0, K = K;",
        ),
        (
            "task pose: flange -> frame(R_d, p_d), K = K;",
            "task pose_p: origin(flange) - p_d -> 0, K = K;\ntask pose_r: rotation_vector(inverse(R_d) * rotation(flange)) -> 0, K = K;",
        ),
    ];
    let mut r = rng(143);
    // Without the URDF limits: random states would often be infeasible.
    let free = "options joint_limits = off;\n";
    for (short, long) in pairs {
        let (mut a, mut b) = (
            load(&format!("{free}{short}")),
            load(&format!("{free}{long}")),
        );
        for _ in 0..50 {
            let q: [f64; 6] = std::array::from_fn(|_| uniform(&mut r, -2.0, 2.0));
            let (ua, ub) = (step(&mut a, &q), step(&mut b, &q));
            for (x, y) in ua.iter().zip(&ub) {
                assert!(
                    (x - y).abs() <= 1e-12 * (1.0 + x.abs()),
                    "`{short}`: {ua:?} vs {ub:?}"
                );
            }
        }
    }
    let pose = load("task pose: flange -> frame(R_d, p_d), K = K;");
    let rows: Vec<&str> = (0..6)
        .map(|k| pose.name(NameList::TaskRows, k).unwrap())
        .collect();
    for (row, sfx) in rows.iter().zip(["x", "y", "z", "rx", "ry", "rz"]) {
        assert!(
            row.starts_with(&format!("pose.{sfx} (pose.tfa:7:6)")),
            "{rows:?}"
        );
    }
}

/// A closed loop of the frame constraint on an integrated UR10 reaches
/// the target pose: position within 1e-6 m and orientation within 1e-6 rad
/// after 10 s at 500 Hz (K = 2/s) from a start 0.29 m and 0.5 rad away.
#[test]
fn a_frame_constraint_drives_the_flange_to_the_pose() {
    let mut c = load("task pose: flange -> frame(R_d, p_d), K = K;");
    let model = tfa_examples::robot_model::RobotModel::tool0_of(None).unwrap();
    let mut q = [0.3, -1.2, 1.4, -1.8, -1.5, 0.4];
    // The target: the start pose moved and turned.
    let start = model.fk(&q).unwrap();
    let p_d = start.translation.vector + nalgebra::Vector3::new(0.2, -0.15, 0.15);
    let turn = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.3);
    let r_d = turn * start.rotation;
    let (roll, pitch, yaw) = r_d.euler_angles();
    let mut values = vec![0.0; c.count(NameList::InputValues)];
    let mut switches = vec![false; c.count(NameList::Switches)];
    c.default_slots(&mut values, &mut switches);
    let slot = |n: &str| c.index_of(NameList::InputValues, n).unwrap();
    let dt = 0.002;
    values[slot("dt")] = dt;
    for (n, v) in [
        ("p_d.x", p_d.x),
        ("p_d.y", p_d.y),
        ("p_d.z", p_d.z),
        ("rpy_d.x", roll),
        ("rpy_d.y", pitch),
        ("rpy_d.z", yaw),
    ] {
        values[slot(n)] = v;
    }
    for _ in 0..5000 {
        values[..6].copy_from_slice(&q);
        c.step_slots(&values, &switches).unwrap();
        let u = c.outputs().unwrap().u_q.to_vec();
        for (qj, uj) in q.iter_mut().zip(&u) {
            *qj += dt * uj;
        }
    }
    let end = model.fk(&q).unwrap();
    let dp = (end.translation.vector - p_d).norm();
    let dr = (r_d.inverse() * end.rotation).angle();
    println!("frame constraint: after 10 s, {dp:.2e} m and {dr:.2e} rad from the pose");
    assert!(dp < 1e-6 && dr < 1e-6, "{dp} m, {dr} rad");
}

/// Misuse is an error at its place: a range or a velocity on a rotation,
/// a target of another type, `meas` on a rotation constraint.
#[test]
fn rotation_constraint_errors() {
    for (row, col, msg) in [
        (
            "task a: rotation(flange) ->vel 0;",
            9,
            "a rotation is constrained to a target rotation",
        ),
        (
            "task a: rotation(flange) -> p_d, K = 1;",
            29,
            "the target of a rotation constraint must be a rotation, found vector",
        ),
        (
            "task a: flange -> R_d, K = 1;",
            19,
            "the target of a frame constraint must be a frame, found rotation",
        ),
        (
            "task a: rotation(flange) -> R_d, K = 1, meas = R_d;",
            9,
            "`meas` is for scalar and vector constraints",
        ),
    ] {
        let text = format!("{HEAD}{row}");
        let d = match parse_task(&text, "pose.tfa", &examples_path("robots")) {
            Ok(_) => panic!("accepted `{row}`"),
            Err(d) => d.to_string(),
        };
        assert!(
            d.contains(&format!("pose.tfa:7:{col}")) && d.contains(msg),
            "`{row}`: {d}"
        );
    }
}

/// A target orientation given as a quaternion (`rot_quat`, ROS order) is
/// the same constraint as the same rotation given by roll, pitch, yaw; and
/// `quat_w`/`quat_vec` give the quaternion back (named outputs).
#[test]
fn quaternion_targets_and_outputs() {
    let (roll, pitch, yaw) = (3.0, 0.2, 0.5);
    let uq = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let c = uq.coords;
    let free = "options joint_limits = off;\n";
    let by_quat = format!(
        "{free}task ori: rotation(flange) -> rot_quat({:?}, {:?}, {:?}, {:?}), K = K;\noutput w = quat_w(R_d);\noutput v = quat_vec(R_d);",
        c[0], c[1], c[2], c[3]
    );
    let (mut a, mut b) = (
        load(&by_quat),
        load(&format!("{free}task ori: rotation(flange) -> R_d, K = K;")),
    );
    let q = [0.3, -1.2, 1.4, -1.8, -1.5, 0.4];
    let (ua, ub) = (step(&mut a, &q), step(&mut b, &q));
    for (x, y) in ua.iter().zip(&ub) {
        assert!((x - y).abs() <= 1e-12 * (1.0 + x.abs()), "{ua:?} vs {ub:?}");
    }
    let named = a.outputs().unwrap().named.to_vec();
    let sign = if c[3] < 0.0 { -1.0 } else { 1.0 };
    let want = [c[3] * sign, c[0] * sign, c[1] * sign, c[2] * sign];
    for (g, w) in named.iter().zip(want) {
        assert!((g - w).abs() < 1e-12, "{named:?} vs {want:?}");
    }
}
