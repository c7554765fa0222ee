//! Shared helpers for tfa's workspace-level integration tests: paths of the
//! bundled robots, a seeded random source, and reference kinematics written
//! independently of the code generator (nalgebra, numeric), so that a
//! generator error shows up as a mismatch instead of cancelling out.

// Test support code: a failed lookup is a failed test.
#![allow(clippy::expect_used, clippy::needless_range_loop)]

pub mod alloc;

use nalgebra::{Matrix3, Matrix4, Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tfa_codegen::urdf::{JointKind, LinkIdx, Robot};

/// Path of a file under the workspace's `examples/` folder.
pub fn examples_path(rel: &str) -> std::path::PathBuf {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("examples")
        .join(rel);
    p.canonicalize().unwrap_or(p)
}

/// A seeded random source, so that every run sees the same samples.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A uniform sample in `[lo, hi)`.
pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// The published UR10 DH parameters `(d, a, alpha)` per joint.
pub const UR10_DH: [(f64, f64, f64); 6] = [
    (0.1273, 0.0, std::f64::consts::FRAC_PI_2),
    (0.0, -0.612, 0.0),
    (0.0, -0.5723, 0.0),
    (0.163941, 0.0, std::f64::consts::FRAC_PI_2),
    (0.1157, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0922, 0.0, 0.0),
];

/// One standard DH transform `Rz(theta) Tz(d) Tx(a) Rx(alpha)`, closed form.
pub fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Frames `base_T_i` for `i = 0..=6` of the UR10 DH chain (0 is the base).
pub fn ur10_dh_frames(q: &[f64; 6]) -> [Matrix4<f64>; 7] {
    let mut frames = [Matrix4::identity(); 7];
    for i in 0..6 {
        let (d, a, alpha) = UR10_DH[i];
        frames[i + 1] = frames[i] * dh(q[i], d, a, alpha);
    }
    frames
}

/// The UR10 flange pose `base_T_tool0` from the DH closed form.
pub fn ur10_dh_fk(q: &[f64; 6]) -> Matrix4<f64> {
    ur10_dh_frames(q)[6]
}

/// The UR10 geometric Jacobian `[v; w]` in the base frame, from the DH
/// frames: column `i` is `[z_i x (p_6 - p_i); z_i]` with `z_i`, `p_i` the
/// axis and origin of DH frame `i` (the axis of joint `i + 1`).
pub fn ur10_dh_jacobian(q: &[f64; 6]) -> [[f64; 6]; 6] {
    let f = ur10_dh_frames(q);
    let pe = f[6].fixed_view::<3, 1>(0, 3).into_owned();
    let mut j = [[0.0; 6]; 6];
    for i in 0..6 {
        let z = f[i].fixed_view::<3, 1>(0, 2).into_owned();
        let p = f[i].fixed_view::<3, 1>(0, 3).into_owned();
        let v = z.cross(&(pe - p));
        for k in 0..3 {
            j[k][i] = v[k];
            j[3 + k][i] = z[k];
        }
    }
    j
}

/// A numeric pose `base_T_link` of a URDF robot at configuration `q`
/// (ordered as [`Robot::actuated_joints`]), by nalgebra, walking the tree.
pub fn numeric_fk(robot: &Robot, q: &[f64], link: LinkIdx) -> Matrix4<f64> {
    numeric_chain(robot, q, link)
        .last()
        .map_or(Matrix4::identity(), |(_, t)| *t)
}

/// The poses, in the root link, of every joint frame (after its origin,
/// before its motion) along the chain to `link`, and after the motion.
/// Entry `k` is `(joint frame pose, child link pose)`.
fn numeric_chain(robot: &Robot, q: &[f64], link: LinkIdx) -> Vec<(Matrix4<f64>, Matrix4<f64>)> {
    let mut t = Matrix4::identity();
    let mut out = Vec::new();
    for j in robot.path_to_root(link).into_iter().rev() {
        let joint = &robot.joints()[j.index()];
        let o = origin_matrix(joint.origin.xyz, joint.origin.rpy);
        let jf = t * o;
        let pos = robot.joint_position(j, q).unwrap_or(0.0);
        let axis = Vector3::from(joint.axis);
        let motion = match joint.kind {
            JointKind::Revolute | JointKind::Continuous => {
                Rotation3::from_axis_angle(&Unit::new_normalize(axis), pos).to_homogeneous()
            }
            JointKind::Prismatic => Matrix4::new_translation(&(axis * pos)),
            JointKind::Fixed => Matrix4::identity(),
        };
        t = jf * motion;
        out.push((jf, t));
    }
    out
}

/// The homogeneous matrix of a URDF origin (`Rz(y) Ry(p) Rx(r)`, then xyz).
pub fn origin_matrix(xyz: [f64; 3], rpy: [f64; 3]) -> Matrix4<f64> {
    let r = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    let mut m = r.to_homogeneous();
    m[(0, 3)] = xyz[0];
    m[(1, 3)] = xyz[1];
    m[(2, 3)] = xyz[2];
    m
}

/// The geometric Jacobian `[v; w]` (6 x n, in the root frame) of `link`'s
/// origin, computed numerically from joint axes and origins: for a
/// rotational joint with world axis `z` through `p`, `[z x (p_e - p); z]`;
/// for a prismatic joint `[z; 0]`; a mimic joint adds `multiplier` times its
/// column to the joint it follows.
pub fn numeric_geometric_jacobian(robot: &Robot, q: &[f64], link: LinkIdx) -> Vec<[f64; 6]> {
    let n = robot.actuated_joints().len();
    let mut cols = vec![[0.0; 6]; n];
    let chain = numeric_chain(robot, q, link);
    let pe = chain.last().map_or(Vector3::zeros(), |(_, t)| {
        t.fixed_view::<3, 1>(0, 3).into_owned()
    });
    for (j, (jf, _)) in robot.path_to_root(link).into_iter().rev().zip(&chain) {
        let joint = &robot.joints()[j.index()];
        let (col, factor) = match joint.mimic {
            Some(m) => (robot.actuated_index(m.joint), m.multiplier),
            None => (robot.actuated_index(j), 1.0),
        };
        let Some(col) = col else { continue };
        let rot: Matrix3<f64> = jf.fixed_view::<3, 3>(0, 0).into_owned();
        let z = rot * Vector3::from(joint.axis);
        let p = jf.fixed_view::<3, 1>(0, 3).into_owned();
        let (v, w) = match joint.kind {
            JointKind::Revolute | JointKind::Continuous => (z.cross(&(pe - p)), z),
            JointKind::Prismatic => (z, Vector3::zeros()),
            JointKind::Fixed => continue,
        };
        for k in 0..3 {
            cols[col][k] += factor * v[k];
            cols[col][3 + k] += factor * w[k];
        }
    }
    cols
}

mod chain;
pub use chain::{
    CHAIN_SIZES, COMPILED_CHAIN_SIZES, chain_configuration, chain_pose_task, chain_seed, chain_urdf,
};

/// A compiled symbolic pose of `tip` in `base` with its Jacobians, through
/// the code generator's kinematics and the reference interpreter.
pub struct SymbolicPose {
    /// The graph everything was built in.
    pub graph: tfa_codegen::expr::Graph,
    /// Joint symbols, ordered like [`Robot::actuated_joints`].
    pub joints: Vec<tfa_codegen::expr::SymId>,
    /// Tape of: position (3), rotation row-major (9), rotation vector (3),
    /// geometric Jacobian by differentiation (6 x n, row-major),
    /// rotation-vector Jacobian (3 x n, row-major), geometric Jacobian from
    /// the kinematic structure (6 x n, row-major).
    pub tape: tfa_codegen::tape::Tape,
    /// Number of joints `n`.
    pub n: usize,
    /// Number of distinct nodes the outputs depend on.
    pub cone_nodes: usize,
    symbols: Vec<f64>,
    out: Vec<f64>,
}

/// Values of a [`SymbolicPose`] at one configuration.
#[derive(Clone, Debug)]
pub struct PoseValues {
    /// Homogeneous pose.
    pub pose: Matrix4<f64>,
    /// Rotation vector (axis times angle).
    pub rotvec: Vector3<f64>,
    /// Geometric Jacobian `[v; w]`, `jac[row][col]`.
    pub jac: Vec<Vec<f64>>,
    /// Jacobian of the rotation vector, `[row][col]`.
    pub rotvec_jac: Vec<Vec<f64>>,
    /// Geometric Jacobian from
    /// [`Kinematics::geometric_jacobian`](tfa_codegen::kinematics::Kinematics::geometric_jacobian),
    /// `[row][col]`.
    pub screw_jac: Vec<Vec<f64>>,
}

impl SymbolicPose {
    /// Builds the pose of `tip` in `base` of `robot`.
    ///
    /// # Panics
    /// On unknown link names (test code).
    pub fn new(robot: &Robot, tip: &str, base: &str) -> Self {
        use tfa_codegen::expr::Graph;
        use tfa_codegen::kinematics::{Kinematics, geometric_jacobian};
        let mut g = Graph::new();
        let kin = Kinematics::new(&mut g, robot).expect("kinematics");
        let tip = robot.link(tip).expect("tip link");
        let base = robot.link(base).expect("base link");
        let f = kin.frame(&mut g, tip, base);
        let joints = kin.joint_symbols();
        let n = joints.len();
        let mut outs = f.pos.0.to_vec();
        for row in &f.rot.0 {
            outs.extend_from_slice(row);
        }
        let rv = f.rot.rotation_vector(&mut g);
        outs.extend_from_slice(&rv.0);
        let jac = geometric_jacobian(&mut g, &f, &joints);
        for row in &jac {
            outs.extend_from_slice(row);
        }
        let rvj = g.jacobian(&rv.0, &joints);
        for row in &rvj {
            outs.extend_from_slice(row);
        }
        for row in kin.geometric_jacobian(&mut g, tip, base) {
            outs.extend_from_slice(&row);
        }
        let cone_nodes = g.cone(&outs).len();
        let tape = tfa_codegen::tape::Tape::compile(&g, &outs);
        let symbols = vec![0.0; g.symbols().len()];
        let out = vec![0.0; outs.len()];
        SymbolicPose {
            graph: g,
            joints,
            tape,
            n,
            cone_nodes,
            symbols,
            out,
        }
    }

    /// Evaluates at configuration `q` (length `n`).
    ///
    /// # Panics
    /// If `q` has the wrong length (test code).
    pub fn eval(&mut self, q: &[f64]) -> PoseValues {
        assert_eq!(q.len(), self.n);
        for (s, &v) in self.joints.iter().zip(q) {
            self.symbols[s.index()] = v;
        }
        self.tape.eval(&self.symbols, &mut self.out).expect("eval");
        let o = &self.out;
        let mut pose = Matrix4::identity();
        for r in 0..3 {
            pose[(r, 3)] = o[r];
            for c in 0..3 {
                pose[(r, c)] = o[3 + 3 * r + c];
            }
        }
        let rotvec = Vector3::new(o[12], o[13], o[14]);
        let n = self.n;
        let jac = (0..6)
            .map(|r| o[15 + r * n..15 + (r + 1) * n].to_vec())
            .collect();
        let b = 15 + 6 * n;
        let rotvec_jac = (0..3)
            .map(|r| o[b + r * n..b + (r + 1) * n].to_vec())
            .collect();
        let c = b + 3 * n;
        let screw_jac = (0..6)
            .map(|r| o[c + r * n..c + (r + 1) * n].to_vec())
            .collect();
        PoseValues {
            pose,
            rotvec,
            jac,
            rotvec_jac,
            screw_jac,
        }
    }
}

/// `vee(dR R^T)` for a small finite-difference rotation change: the
/// angular velocity that turns `r_minus` into `r_plus` over `2 h`.
pub fn angular_fd(
    r_plus: &Matrix4<f64>,
    r_minus: &Matrix4<f64>,
    r: &Matrix4<f64>,
    h: f64,
) -> Vector3<f64> {
    let dr = (r_plus - r_minus).fixed_view::<3, 3>(0, 0) / (2.0 * h);
    let rt = r.fixed_view::<3, 3>(0, 0).transpose();
    let s = dr * rt;
    Vector3::new(s[(2, 1)], s[(0, 2)], s[(1, 0)])
}

/// The UR10 kinematics used by the interpreter and generated-code
/// benchmarks and by `generated/src/ur10_kinematics.rs`: `tool0` in
/// `base_link`, 48 outputs — position (3), rotation row-major (9), geometric
/// Jacobian `[v; w]` from the kinematic structure, row-major (6 x 6).
/// Returns the graph, the joint symbols (in URDF order) and the outputs.
///
/// # Panics
/// If the bundled UR10 does not load (test code).
pub fn ur10_pose_jacobian() -> (
    tfa_codegen::expr::Graph,
    Vec<tfa_codegen::expr::SymId>,
    Vec<tfa_codegen::expr::Id>,
) {
    use tfa_codegen::kinematics::Kinematics;
    let robot = Robot::from_file(examples_path("robots/ur10.urdf")).expect("bundled UR10");
    let mut g = tfa_codegen::expr::Graph::new();
    let kin = Kinematics::new(&mut g, &robot).expect("kinematics");
    let tip = robot.link("tool0").expect("tool0");
    let base = robot.link("base_link").expect("base_link");
    let f = kin.frame(&mut g, tip, base);
    let mut outs = f.pos.0.to_vec();
    for row in &f.rot.0 {
        outs.extend_from_slice(row);
    }
    for row in kin.geometric_jacobian(&mut g, tip, base) {
        outs.extend_from_slice(&row);
    }
    (g, kin.joint_symbols(), outs)
}

/// The rows of a task's dual problem, compiled into their own tape: an
/// evaluation independent of the interpreted tick, for checking it.
pub struct DualRows {
    /// The dual problem (built on a clone of the task's graph).
    pub dual: tfa_codegen::dual::DualProblem,
    /// Positions of the controller rows' values in [`DualRows::out`].
    pub lc: tfa_codegen::dual::RowLayout,
    /// Positions of the estimator rows' values in [`DualRows::out`].
    pub le: tfa_codegen::dual::RowLayout,
    /// The values of the last [`DualRows::eval_at`].
    pub out: Vec<f64>,
    tape: tfa_codegen::tape::Tape,
}

impl DualRows {
    /// Builds and compiles the rows of `task`.
    pub fn new(task: &tfa_codegen::task::Task) -> Self {
        let mut graph = task.graph.clone();
        let dual = tfa_codegen::dual::DualProblem::new(task, &mut graph);
        // Compiled from the clone that holds the derivative nodes.
        let (nodes, lc, le, _, _) = dual.outputs();
        let tape = tfa_codegen::tape::Tape::compile(&graph, &nodes);
        DualRows {
            dual,
            lc,
            le,
            out: vec![0.0; nodes.len()],
            tape,
        }
    }

    /// Evaluates the rows at the state `ctl` holds (its states, inputs,
    /// parameters and time) with the joints at `q`: what its next `step(q)`
    /// sees.
    ///
    /// # Panics
    /// If the tape rejects the value count (test code).
    pub fn eval_at(
        &mut self,
        task: &tfa_codegen::task::Task,
        ctl: &tfa_codegen::interpreted::Interpreted,
        q: &[f64],
    ) {
        let g = &task.graph;
        let mut values: Vec<f64> = g
            .symbols()
            .iter()
            .map(|s| ctl.value(g, &s.name).unwrap_or(0.0))
            .collect();
        for (j, v) in task.joints.iter().zip(q) {
            values[j.sym.index()] = *v;
        }
        self.tape.eval(&values, &mut self.out).expect("row tape");
    }
}
