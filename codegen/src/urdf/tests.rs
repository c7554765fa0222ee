//! Unit tests: the bundled robots load as documented, and the UR10 URDF
//! reproduces the DH forward kinematics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::*;

type M4 = [[f64; 4]; 4];

fn identity() -> M4 {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

fn mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn trans(x: f64, y: f64, z: f64) -> M4 {
    let mut m = identity();
    m[0][3] = x;
    m[1][3] = y;
    m[2][3] = z;
    m
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
fn rot(axis: [f64; 3], angle: f64) -> M4 {
    let [x, y, z] = axis;
    let (s, c) = angle.sin_cos();
    let v = 1.0 - c;
    [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s, 0.0],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s, 0.0],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

fn origin_matrix(o: &Origin) -> M4 {
    let [r, p, y] = o.rpy;
    let rpy = mul(
        &rot([0.0, 0.0, 1.0], y),
        &mul(&rot([0.0, 1.0, 0.0], p), &rot([1.0, 0.0, 0.0], r)),
    );
    mul(&trans(o.xyz[0], o.xyz[1], o.xyz[2]), &rpy)
}

/// Pose of `link` in the root frame for actuated joint values `q`.
fn fk(robot: &Robot, link: LinkIdx, q: &[f64]) -> M4 {
    let mut t = identity();
    for &j in robot.path_to_root(link).iter().rev() {
        let joint = &robot[j];
        let motion = match joint.kind {
            JointKind::Fixed => identity(),
            JointKind::Revolute | JointKind::Continuous => {
                rot(joint.axis, robot.joint_position(j, q).unwrap())
            }
            JointKind::Prismatic => {
                let d = robot.joint_position(j, q).unwrap();
                trans(d * joint.axis[0], d * joint.axis[1], d * joint.axis[2])
            }
        };
        t = mul(&t, &mul(&origin_matrix(&joint.origin), &motion));
    }
    t
}

const UR10_D: [f64; 6] = [0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922];
const UR10_A: [f64; 6] = [0.0, -0.612, -0.5723, 0.0, 0.0, 0.0];
const UR10_ALPHA: [f64; 6] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

fn dh_fk(q: &[f64; 6]) -> M4 {
    let z = [0.0, 0.0, 1.0];
    let x = [1.0, 0.0, 0.0];
    let mut t = identity();
    for i in 0..6 {
        let row = mul(
            &mul(&rot(z, q[i]), &trans(0.0, 0.0, UR10_D[i])),
            &mul(&trans(UR10_A[i], 0.0, 0.0), &rot(x, UR10_ALPHA[i])),
        );
        t = mul(&t, &row);
    }
    t
}

/// xorshift64*, uniform in [-1, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        (bits as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn max_abs_diff(a: &M4, b: &M4) -> f64 {
    let mut m = 0.0_f64;
    for i in 0..4 {
        for j in 0..4 {
            m = m.max((a[i][j] - b[i][j]).abs());
        }
    }
    m
}

fn ur10() -> Robot {
    Robot::from_urdf_str(UR10_URDF, "ur10.urdf").unwrap()
}

fn mixed() -> Robot {
    Robot::from_urdf_str(TEST_MIXED_URDF, "test_mixed.urdf").unwrap()
}

#[test]
fn urdf_ur10_matches_dh_forward_kinematics() {
    let robot = ur10();
    let tool0 = robot.link("tool0").unwrap();
    assert_eq!(robot.root(), robot.link("base_link").unwrap());
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut worst = 0.0_f64;
    for case in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|_| 2.0 * std::f64::consts::TAU * rng.next());
        let diff = max_abs_diff(&fk(&robot, tool0, &q), &dh_fk(&q));
        assert!(
            diff < 1e-12,
            "case {case}: q = {q:?}, max difference {diff}"
        );
        worst = worst.max(diff);
    }
    // Zero configuration: the well-known UR10 home pose (arm stretched
    // along -x).
    let home = fk(&robot, tool0, &[0.0; 6]);
    let expected = [-1.1843, -0.256141, 0.0116];
    for (axis, &e) in expected.iter().enumerate() {
        assert!((home[axis][3] - e).abs() < 1e-12, "home {home:?}");
    }
    assert!(worst < 1e-12);
}

#[test]
fn urdf_ur10_joints_and_limits() {
    let robot = ur10();
    assert_eq!(robot.name(), "ur10");
    assert_eq!(robot.source(), "ur10.urdf");
    let names = robot.actuated_joint_names();
    assert_eq!(
        names,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    // UR's published 120 and 180 deg/s, to 4 decimals (not pi).
    #[allow(clippy::approx_constant)]
    let velocity = [2.0944, 2.0944, 3.1416, 3.1416, 3.1416, 3.1416];
    let effort = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0];
    for (k, &j) in robot.actuated_joints().iter().enumerate() {
        let joint = &robot[j];
        assert_eq!(joint.kind, JointKind::Revolute);
        assert_eq!(joint.axis, [0.0, 0.0, 1.0]);
        assert_eq!(joint.mimic, None);
        assert_eq!(robot.actuated_index(j), Some(k));
        let limits = joint.limits.unwrap();
        assert_eq!(limits.lower, -std::f64::consts::TAU);
        assert_eq!(limits.upper, std::f64::consts::TAU);
        assert_eq!(limits.velocity, velocity[k]);
        assert_eq!(limits.effort, effort[k]);
    }
    for name in [
        "base_link",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
        "tool0",
        "base",
    ] {
        assert!(robot.link(name).is_some(), "{name}");
    }
    let tool0 = robot.link("tool0").unwrap();
    let path = robot.path_to_root(tool0);
    assert_eq!(path.len(), 7);
    assert_eq!(robot[path[0]].kind, JointKind::Fixed);
    assert_eq!(robot[path[0]].limits, None);
    assert_eq!(path[6], robot.joint("shoulder_pan_joint").unwrap());
    let base_children: Vec<&str> = robot
        .children(robot.root())
        .map(|l| robot[l].name.as_str())
        .collect();
    assert_eq!(base_children, ["shoulder_link", "base"]);
    assert_eq!(robot.parent_joint(robot.root()), None);
}

#[test]
fn urdf_test_mixed_structure() {
    let robot = mixed();
    let j = |n: &str| robot.joint(n).unwrap();
    let names = robot.actuated_joint_names();
    assert_eq!(
        names,
        [
            "j1_revolute",
            "j2_prismatic",
            "j4_continuous",
            "side_revolute"
        ]
    );

    let j1 = &robot[j("j1_revolute")];
    assert_eq!(j1.kind, JointKind::Revolute);
    let expected = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0];
    for (a, e) in j1.axis.iter().zip(expected) {
        assert!((a - e).abs() < 1e-15);
    }
    assert_eq!(j1.origin.rpy, [0.3, -0.4, 0.5]);
    assert_eq!(j1.origin.xyz, [0.1, -0.2, 0.3]);

    let j2 = &robot[j("j2_prismatic")];
    assert_eq!(j2.kind, JointKind::Prismatic);
    assert_eq!(
        j2.limits,
        Some(Limits {
            lower: -0.1,
            upper: 0.4,
            velocity: 0.25,
            effort: 100.0
        })
    );

    let j3 = &robot[j("j3_fixed")];
    assert_eq!(j3.kind, JointKind::Fixed);
    assert_eq!(j3.limits, None);
    assert!(!j3.is_actuated());

    let j4 = &robot[j("j4_continuous")];
    assert_eq!(j4.kind, JointKind::Continuous);
    assert_eq!(j4.axis, [0.0, -1.0, 0.0]);
    let l4 = j4.limits.unwrap();
    assert_eq!((l4.lower, l4.upper), (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!((l4.velocity, l4.effort), (3.0, 5.0));
    assert!(!l4.has_position_limits());

    let j5 = &robot[j("j5_mimic")];
    assert_eq!(
        j5.mimic,
        Some(Mimic {
            joint: j("j1_revolute"),
            multiplier: -0.5,
            offset: 0.2
        })
    );
    assert!(!j5.is_actuated());
    assert_eq!(robot.actuated_index(j("j5_mimic")), None);
    let q = [0.8, 0.1, -0.3, 0.5];
    assert_eq!(
        robot.joint_position(j("j5_mimic"), &q),
        Some(-0.5 * 0.8 + 0.2)
    );
    assert_eq!(robot.joint_position(j("j4_continuous"), &q), Some(-0.3));
    assert_eq!(robot.joint_position(j("j3_fixed"), &q), None);
    assert_eq!(robot.joint_position(j("j4_continuous"), &q[..2]), None);

    let side = &robot[j("side_revolute")];
    assert!((side.axis[1] + 0.6).abs() < 1e-15 && (side.axis[2] - 0.8).abs() < 1e-15);

    let tip = robot.link("tip").unwrap();
    let path: Vec<&str> = robot
        .path_to_root(tip)
        .iter()
        .map(|&j| robot[j].name.as_str())
        .collect();
    assert_eq!(
        path,
        [
            "j5_mimic",
            "j4_continuous",
            "j3_fixed",
            "j2_prismatic",
            "j1_revolute"
        ]
    );
    let link1 = robot.link("link1").unwrap();
    assert_eq!(
        robot.child_joints(link1),
        &[j("j2_prismatic"), j("side_revolute")]
    );

    // The FK helper runs through every joint kind (smoke test of the data).
    let t = fk(&robot, tip, &q);
    assert!(t.iter().flatten().all(|v| v.is_finite()));
}

#[test]
fn urdf_mimic_chain_is_composed() {
    let text = r#"<robot name="chain">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="ind" type="continuous">
        <parent link="a"/><child link="b"/>
      </joint>
      <joint name="m2" type="continuous">
        <parent link="c"/><child link="d"/>
        <mimic joint="m1" multiplier="3" offset="0.5"/>
      </joint>
      <joint name="m1" type="prismatic">
        <parent link="b"/><child link="c"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/>
        <mimic joint="ind" multiplier="-2" offset="0.25"/>
      </joint>
    </robot>"#;
    let robot = Robot::from_urdf_str(text, "chain.urdf").unwrap();
    let ind = robot.joint("ind").unwrap();
    // q_m1 = -2 q + 0.25; q_m2 = 3 q_m1 + 0.5 = -6 q + 1.25.
    assert_eq!(
        robot[robot.joint("m2").unwrap()].mimic,
        Some(Mimic {
            joint: ind,
            multiplier: -6.0,
            offset: 1.25
        })
    );
    assert_eq!(robot.actuated_joints(), &[ind]);
    // A continuous joint without <limit> is unlimited.
    assert_eq!(
        robot[ind].limits,
        Some(Limits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
            effort: f64::INFINITY
        })
    );
    // Default mimic multiplier and offset.
    let text = text.replace(
        r#"<mimic joint="m1" multiplier="3" offset="0.5"/>"#,
        r#"<mimic joint="ind"/>"#,
    );
    let robot = Robot::from_urdf_str(&text, "chain.urdf").unwrap();
    assert_eq!(
        robot[robot.joint("m2").unwrap()].mimic,
        Some(Mimic {
            joint: ind,
            multiplier: 1.0,
            offset: 0.0
        })
    );
}

#[test]
fn urdf_try_from_and_defaults() {
    let text = r#"<robot name="r">
      <link name="a"/><link name="b"/>
      <joint name="j" type="revolute">
        <parent link="a"/><child link="b"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/>
      </joint>
    </robot>"#;
    let parsed = urdf_rs::read_from_string(text).unwrap();
    let robot = Robot::try_from(&parsed).unwrap();
    assert_eq!(robot.source(), IN_MEMORY_SOURCE);
    let j = &robot[robot.joint("j").unwrap()];
    assert_eq!(j.axis, [1.0, 0.0, 0.0]);
    assert_eq!(j.origin, Origin::default());
    assert_eq!(robot.get_joint(JointIdx(7)), None);
    assert_eq!(robot.get_link(LinkIdx(7)), None);
    assert!(robot.path_to_root(LinkIdx(7)).is_empty());
    assert!(robot.child_joints(LinkIdx(7)).is_empty());
}

#[allow(clippy::needless_range_loop)]
fn dh_fk_of(p: &DhParams, q: &[f64; 6]) -> M4 {
    let z = [0.0, 0.0, 1.0];
    let x = [1.0, 0.0, 0.0];
    let mut t = identity();
    for i in 0..6 {
        let row = mul(
            &mul(&rot(z, q[i] + p.theta[i]), &trans(0.0, 0.0, p.d[i])),
            &mul(&trans(p.a[i], 0.0, 0.0), &rot(x, p.alpha[i])),
        );
        t = mul(&t, &row);
    }
    t
}

/// The URDF written from DH rows (the calibrated URDF of `tfa-calibrate`
/// and the simulator's perturbed arm) reproduces the DH product, with
/// every row perturbed (theta offsets included, which `ur10.urdf` has
/// none of), within 1e-12; and the nominal rows give the bundled UR10.
#[test]
fn dh_urdf_matches_the_dh_product_with_offsets() {
    let nominal = DhParams {
        theta: [0.0; 6],
        a: UR10_A,
        d: UR10_D,
        alpha: UR10_ALPHA,
    };
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    let mut perturbed = nominal;
    for j in 0..6 {
        perturbed.theta[j] += 0.01 * rng.next();
        perturbed.a[j] += 0.005 * rng.next();
        perturbed.d[j] += 0.005 * rng.next();
        perturbed.alpha[j] += 0.01 * rng.next();
    }
    for (params, label) in [(nominal, "nominal"), (perturbed, "perturbed")] {
        let text = dh_urdf("ur10_calibrated", &params, &["a comment".to_owned()]);
        let robot = Robot::from_urdf_str(&text, "dh.urdf").unwrap();
        let tool0 = robot.link("tool0").unwrap();
        for case in 0..500 {
            let q: [f64; 6] = std::array::from_fn(|_| std::f64::consts::TAU * rng.next());
            let diff = max_abs_diff(&fk(&robot, tool0, &q), &dh_fk_of(&params, &q));
            assert!(diff < 1e-12, "{label} case {case}: {diff}");
            if label == "nominal" {
                let bundled = ur10();
                let b0 = bundled.link("tool0").unwrap();
                assert!(max_abs_diff(&fk(&bundled, b0, &q), &fk(&robot, tool0, &q)) < 1e-12);
            }
        }
        assert!(text.contains("<!-- a comment -->"));
    }
}
