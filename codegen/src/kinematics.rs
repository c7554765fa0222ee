//! Symbolic link frames of a URDF robot.
//!
//! [`Kinematics::new`] declares one [`SymbolKind::Joint`] symbol per
//! independent movable joint (named as in the URDF), expresses every mimic
//! joint as `multiplier * q + offset` of the joint it follows, and builds the
//! pose of every link in the root link's frame as a product of constant
//! origins and joint motions. [`Kinematics::frame`] gives the pose of any
//! link in any other, through their common ancestor, so nothing above the
//! ancestor enters the expression.
//!
//! ```
//! use tfa_codegen::expr::Graph;
//! use tfa_codegen::interp::Tape;
//! use tfa_codegen::kinematics::Kinematics;
//! use tfa_codegen::urdf::Robot;
//! let urdf = r#"<robot name="r">
//!   <link name="a"/><link name="b"/>
//!   <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
//!     <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
//!     <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
//!   </robot>"#;
//! let robot = Robot::from_urdf_str(urdf, "r.urdf").unwrap();
//! let mut g = Graph::new();
//! let kin = Kinematics::new(&mut g, &robot).unwrap();
//! let b = robot.link("b").unwrap();
//! let a = robot.link("a").unwrap();
//! let f = kin.frame(&mut g, b, a);
//! let mut tape = Tape::compile(&g, &f.pos.0);
//! let mut values = vec![0.0; g.symbols().len()];
//! let mut p = [0.0; 3];
//! tape.eval(&values, &mut p).unwrap();
//! assert_eq!(p, [1.0, 0.0, 0.0]);
//! ```

use crate::expr::{ExprError, Graph, Id, SymId, SymbolKind};
use crate::geom::{Frame, Rotation, Vector3};
use crate::urdf::{JointIdx, JointKind, LinkIdx, Robot};

/// Symbolic kinematics of one robot in one graph.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Per URDF joint: its position as a node (`None` for fixed joints).
    joint_position: Vec<Option<Id>>,
    /// Independent movable joints and their symbols, in document order.
    actuated: Vec<(JointIdx, SymId)>,
    /// Per URDF joint: the pose of its child link in its parent link.
    local: Vec<Frame>,
    /// Per link: the pose in the root link.
    in_root: Vec<Frame>,
    /// Per link: the joints from the root down to the link.
    chain: Vec<Vec<JointIdx>>,
    root: LinkIdx,
}

impl Kinematics {
    /// Declares the joint symbols of `robot` in `g` and builds every link
    /// frame.
    ///
    /// # Errors
    /// [`ExprError::SymbolKindClash`] if a joint's name is already a symbol
    /// of another kind in `g`.
    pub fn new(g: &mut Graph, robot: &Robot) -> Result<Self, ExprError> {
        let n_joints = robot.joints().len();
        let mut joint_position = vec![None; n_joints];
        let mut actuated = Vec::new();
        for &j in robot.actuated_joints() {
            let joint = &robot.joints()[j.index()];
            let s = g.symbol(&joint.name, SymbolKind::Joint, None)?;
            actuated.push((j, s));
            joint_position[j.index()] = Some(g.sym(s));
        }
        for (i, joint) in robot.joints().iter().enumerate() {
            if let Some(m) = joint.mimic {
                // Mimics are resolved to independent joints at import.
                if let Some(q) = joint_position[m.joint.index()] {
                    let k = g.constant(m.multiplier);
                    let kq = g.mul(k, q);
                    let o = g.constant(m.offset);
                    joint_position[i] = Some(g.add(kq, o));
                }
            }
        }
        let mut local = Vec::with_capacity(n_joints);
        for (i, joint) in robot.joints().iter().enumerate() {
            let origin = Frame::from_origin(g, joint.origin.xyz, joint.origin.rpy);
            let motion = match (joint.kind, joint_position[i]) {
                (JointKind::Revolute | JointKind::Continuous, Some(q)) => {
                    let axis = Vector3::constant(g, joint.axis);
                    let rot = Rotation::rot_axis(g, &axis, q);
                    let zero = Vector3::zero(g);
                    Frame::new(rot, zero)
                }
                (JointKind::Prismatic, Some(q)) => {
                    let axis = Vector3::constant(g, joint.axis);
                    let d = axis.scale(g, q);
                    Frame::translation(g, d)
                }
                _ => Frame::identity(g),
            };
            local.push(origin.compose(g, &motion));
        }
        let n_links = robot.links().len();
        let mut chain = vec![Vec::new(); n_links];
        for (l, slot) in chain.iter_mut().enumerate() {
            let mut c = Vec::new();
            let mut link = LinkIdx(l);
            // Validated trees are acyclic; the bound guards the loop anyway.
            while let Some(j) = robot.links()[link.index()].parent_joint {
                if c.len() > n_joints {
                    break;
                }
                c.push(j);
                link = robot.joints()[j.index()].parent;
            }
            c.reverse();
            *slot = c;
        }
        let mut in_root = Vec::with_capacity(n_links);
        for c in &chain {
            let mut f = Frame::identity(g);
            for j in c {
                f = f.compose(g, &local[j.index()]);
            }
            in_root.push(f);
        }
        Ok(Kinematics {
            joint_position,
            actuated,
            local,
            in_root,
            chain,
            root: robot.root(),
        })
    }

    /// The independent movable joints and their symbols, in URDF document
    /// order (the robot's configuration vector).
    pub fn joints(&self) -> &[(JointIdx, SymId)] {
        &self.actuated
    }

    /// The symbols of [`Kinematics::joints`], in the same order.
    pub fn joint_symbols(&self) -> Vec<SymId> {
        self.actuated.iter().map(|&(_, s)| s).collect()
    }

    /// The position node of URDF joint `j` (a symbol, a mimic expression,
    /// or `None` for a fixed joint).
    pub fn joint_position(&self, j: JointIdx) -> Option<Id> {
        self.joint_position.get(j.index()).copied().flatten()
    }

    /// The root link.
    pub fn root(&self) -> LinkIdx {
        self.root
    }

    /// The pose of `link` in the root link's frame.
    pub fn frame_in_root(&self, link: LinkIdx) -> Frame {
        self.in_root[link.index()]
    }

    /// The pose of link `of` expressed in link `base` (`base_T_of`), built
    /// through their common ancestor.
    pub fn frame(&self, g: &mut Graph, of: LinkIdx, base: LinkIdx) -> Frame {
        let a = &self.chain[of.index()];
        let b = &self.chain[base.index()];
        let common = a.iter().zip(b).take_while(|(x, y)| x == y).count();
        let mut anc_t_of = Frame::identity(g);
        for j in &a[common..] {
            anc_t_of = anc_t_of.compose(g, &self.local[j.index()]);
        }
        let mut anc_t_base = Frame::identity(g);
        for j in &b[common..] {
            anc_t_base = anc_t_base.compose(g, &self.local[j.index()]);
        }
        let base_t_anc = anc_t_base.inverse(g);
        base_t_anc.compose(g, &anc_t_of)
    }
}

/// The geometric Jacobian of `frame` with respect to `wrt`: six rows per
/// column, `[v; w]`, the linear velocity of the frame's origin and the
/// angular velocity of its rotation, both expressed in the frame `frame` is
/// given in (so for `base_T_tip`, in `base`). Built from symbolic partial
/// derivatives: the linear part is `d p / d q_j`, the angular part is the
/// vee of `(d R / d q_j) R^T`. Result `[row][column]`.
pub fn geometric_jacobian(g: &mut Graph, frame: &Frame, wrt: &[SymId]) -> [Vec<Id>; 6] {
    let mut outs: Vec<Id> = frame.pos.0.to_vec();
    for row in &frame.rot.0 {
        outs.extend_from_slice(row);
    }
    let jac = g.jacobian(&outs, wrt);
    let mut rows: [Vec<Id>; 6] = Default::default();
    let r = &frame.rot.0;
    for (j, _) in wrt.iter().enumerate() {
        for (k, row) in rows.iter_mut().take(3).enumerate() {
            row.push(jac[k][j]);
        }
        // dR[a][b] is the derivative of r[a][b]; omega = vee(dR R^T).
        let dr = |a: usize, b: usize| jac[3 + 3 * a + b][j];
        let s = |a: usize, b: usize, g: &mut Graph| {
            let terms: Vec<Id> = (0..3)
                .map(|k| {
                    let x = dr(a, k);
                    g.mul(x, r[b][k])
                })
                .collect();
            g.sum(&terms)
        };
        let wx = s(2, 1, g);
        let wy = s(0, 2, g);
        let wz = s(1, 0, g);
        rows[3].push(wx);
        rows[4].push(wy);
        rows[5].push(wz);
    }
    rows
}
