//! A URDF from the six rows of standard DH parameters of a UR arm (the
//! robot's factory calibration as its controller reports it): what
//! `tfa-calibrate` writes and the simulator builds its perturbed arm
//! from.
//!
//! Row `i` is `T_i = Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, and
//! the pose of `tool0` in `base_link` is their product, for every `q`.
//! Every joint rotates about the z axis of its child link; since
//! `Rz(theta)`, `Rz(q)` and `Tz(d)` commute,
//! - `shoulder_pan_joint`'s origin is `Tz(d_1) Rz(theta_1)`;
//! - the origin of joint `i+1` is `Tx(a_i) Rx(alpha_i) Tz(d_{i+1})
//!   Rz(theta_{i+1})`: `xyz = (a_i, -sin(alpha_i) d_{i+1}, cos(alpha_i)
//!   d_{i+1})`, `rpy` that of `Rx(alpha_i) Rz(theta_{i+1})`;
//! - the fixed `tool0` joint is `Tx(a_6) Rx(alpha_6)`.
//!
//! With theta = 0 this is `robots/ur10.urdf`'s construction. The joint
//! names, links and limits are the bundled UR10's.

use std::fmt::Write as _;

/// Standard DH parameters of a six-joint arm (theta and alpha in rad, a
/// and d in m), base first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhParams {
    /// Joint angle offsets.
    pub theta: [f64; 6],
    /// Link lengths.
    pub a: [f64; 6],
    /// Link offsets.
    pub d: [f64; 6],
    /// Link twists.
    pub alpha: [f64; 6],
}

/// The joints of the bundled UR10: name, velocity limit (rad/s), effort
/// limit (N m).
const JOINTS: [(&str, &str, &str); 6] = [
    ("shoulder_pan_joint", "2.0944", "330"),
    ("shoulder_lift_joint", "2.0944", "330"),
    ("elbow_joint", "3.1416", "150"),
    ("wrist_1_joint", "3.1416", "56"),
    ("wrist_2_joint", "3.1416", "56"),
    ("wrist_3_joint", "3.1416", "56"),
];

const LINKS: [&str; 7] = [
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
];

/// `x` in shortest round-trip form.
fn num(x: f64) -> String {
    let s = format!("{x}");
    if s == "-0" { "0".to_owned() } else { s }
}

/// URDF `rpy` (`R = Rz(yaw) Ry(pitch) Rx(roll)`) of `Rx(alpha) Rz(theta)`.
fn rpy_of(alpha: f64, theta: f64) -> [f64; 3] {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    if theta == 0.0 {
        return [alpha, 0.0, 0.0];
    }
    // R = [[ct, -st, 0], [ca st, ca ct, -sa], [sa st, sa ct, ca]].
    let (r00, r10, r20, r21, r22) = (ct, ca * st, sa * st, sa * ct, ca);
    let roll = r21.atan2(r22);
    let pitch = (-r20).atan2((r21 * r21 + r22 * r22).sqrt());
    let yaw = r10.atan2(r00);
    [roll, pitch, yaw]
}

/// The URDF text (links `base_link` ... `wrist_3_link`, `tool0`, `base`)
/// whose `tool0` pose is the DH product of `dh`; `comments` are written
/// as XML comments after the declaration (each must not contain `--`;
/// such a line is dropped).
pub fn dh_urdf(robot_name: &str, dh: &DhParams, comments: &[String]) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n");
    for c in comments {
        if !c.contains("--") {
            let _ = writeln!(s, "<!-- {c} -->");
        }
    }
    let name: String = robot_name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
        .collect();
    let _ = writeln!(s, "<robot name=\"{name}\">");
    for l in LINKS.iter().chain(&["tool0", "base"]) {
        let _ = writeln!(s, "  <link name=\"{l}\"/>");
    }
    for (i, (joint, velocity, effort)) in JOINTS.iter().enumerate() {
        let (xyz, rpy) = if i == 0 {
            ([0.0, 0.0, dh.d[0]], [0.0, 0.0, dh.theta[0]])
        } else {
            let (sa, ca) = dh.alpha[i - 1].sin_cos();
            let d = dh.d[i];
            (
                [dh.a[i - 1], -sa * d, ca * d],
                rpy_of(dh.alpha[i - 1], dh.theta[i]),
            )
        };
        let parent = LINKS.get(i).copied().unwrap_or("base_link");
        let child = LINKS.get(i + 1).copied().unwrap_or("wrist_3_link");
        let _ = write!(
            s,
            "  <joint name=\"{joint}\" type=\"revolute\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>\n    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"-6.283185307179586\" upper=\"6.283185307179586\" velocity=\"{velocity}\" effort=\"{effort}\"/>\n  </joint>\n",
            num(xyz[0]),
            num(xyz[1]),
            num(xyz[2]),
            num(rpy[0]),
            num(rpy[1]),
            num(rpy[2]),
        );
    }
    let _ = write!(
        s,
        "  <joint name=\"wrist_3_link-tool0_fixed_joint\" type=\"fixed\">\n    <parent link=\"wrist_3_link\"/>\n    <child link=\"tool0\"/>\n    <origin xyz=\"{} 0 0\" rpy=\"{} 0 0\"/>\n  </joint>\n  <joint name=\"base_link-base_fixed_joint\" type=\"fixed\">\n    <parent link=\"base_link\"/>\n    <child link=\"base\"/>\n    <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n  </joint>\n</robot>\n",
        num(dh.a[5]),
        num(dh.alpha[5]),
    );
    s
}
