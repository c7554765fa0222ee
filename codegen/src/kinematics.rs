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
    /// Per URDF joint: its motion (rotation or translation by the joint
    /// position; identity for fixed joints). The child link's pose in the
    /// parent link is `origin * motion`.
    motions: Vec<Frame>,
    /// Per URDF joint: its origin (the joint frame at zero position) in its
    /// parent link.
    origins: Vec<Frame>,
    /// Per URDF joint: `(column in joints(), factor)` of its position, for
    /// an actuated joint `(k, 1)`, for a mimic `(k of the followed, m)`.
    column: Vec<Option<(usize, f64)>>,
    /// Per URDF joint: kind and unit axis.
    axes: Vec<(JointKind, [f64; 3])>,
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
        let mut motions = Vec::with_capacity(n_joints);
        let mut origins = Vec::with_capacity(n_joints);
        for (i, joint) in robot.joints().iter().enumerate() {
            let origin = Frame::from_origin(g, joint.origin.xyz, joint.origin.rpy);
            origins.push(origin);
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
            motions.push(motion);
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
                // (f * origin) * motion: the joint frame f * origin is a
                // node the geometric Jacobian reuses.
                let jf = f.compose(g, &origins[j.index()]);
                f = jf.compose(g, &motions[j.index()]);
            }
            in_root.push(f);
        }
        let column = robot
            .joints()
            .iter()
            .enumerate()
            .map(|(i, joint)| {
                let col = |j: JointIdx| actuated.iter().position(|&(a, _)| a == j);
                match joint.mimic {
                    Some(m) => col(m.joint).map(|k| (k, m.multiplier)),
                    None => col(JointIdx(i)).map(|k| (k, 1.0)),
                }
            })
            .collect();
        let axes = robot.joints().iter().map(|j| (j.kind, j.axis)).collect();
        Ok(Kinematics {
            joint_position,
            actuated,
            motions,
            origins,
            column,
            axes,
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
        self.frame_and_joints(g, of, base, false).0
    }

    /// `base_T_of`, and for every joint on the path the pose of its joint
    /// frame in `base` with the sign of its motion's effect (+1 on the
    /// branch down to `of`, -1 on the branch down to `base`).
    fn frame_and_joints(
        &self,
        g: &mut Graph,
        of: LinkIdx,
        base: LinkIdx,
        with_joints: bool,
    ) -> (Frame, Vec<(JointIdx, Frame, f64)>) {
        let a = &self.chain[of.index()];
        let b = &self.chain[base.index()];
        let common = a.iter().zip(b).take_while(|(x, y)| x == y).count();
        let walk = |g: &mut Graph, path: &[JointIdx]| {
            let mut f = Frame::identity(g);
            let mut joints = Vec::with_capacity(path.len());
            for j in path {
                let jf = f.compose(g, &self.origins[j.index()]);
                joints.push((*j, jf));
                f = jf.compose(g, &self.motions[j.index()]);
            }
            (f, joints)
        };
        let (anc_t_of, down_of) = walk(g, &a[common..]);
        let (anc_t_base, down_base) = walk(g, &b[common..]);
        let base_t_anc = anc_t_base.inverse(g);
        let base_t_of = base_t_anc.compose(g, &anc_t_of);
        let mut joints = Vec::with_capacity(down_of.len() + down_base.len());
        if !with_joints {
            return (base_t_of, joints);
        }
        for (list, sign) in [(down_of, 1.0), (down_base, -1.0)] {
            for (j, anc_t_j) in list {
                joints.push((j, base_t_anc.compose(g, &anc_t_j), sign));
            }
        }
        (base_t_of, joints)
    }

    /// The geometric Jacobian `[v; w]` of `base_T_of` with respect to
    /// [`Kinematics::joints`], built from the kinematic structure rather
    /// than by differentiation: a revolute joint with axis `z` through `p`
    /// (in `base`) contributes `[z x (p_of - p); z]`, a prismatic one
    /// `[z; 0]`, a mimic joint its multiplier times that to the joint it
    /// follows, and joints between the common ancestor and `base` the
    /// opposite. Equal to [`geometric_jacobian`] of the same frame (the
    /// tests hold them to 1e-12), with far fewer nodes. Result `[row][col]`.
    pub fn geometric_jacobian(&self, g: &mut Graph, of: LinkIdx, base: LinkIdx) -> [Vec<Id>; 6] {
        let (f, joints) = self.frame_and_joints(g, of, base, true);
        let n = self.actuated.len();
        let zero = g.constant(0.0);
        let mut rows: [Vec<Id>; 6] = std::array::from_fn(|_| vec![zero; n]);
        for (j, jf, sign) in joints {
            let Some((col, factor)) = self.column[j.index()] else {
                continue;
            };
            let (kind, axis) = self.axes[j.index()];
            let a = Vector3::constant(g, axis.map(|v| v * factor * sign));
            let z = jf.rot.apply(g, &a);
            let (v, w) = match kind {
                JointKind::Revolute | JointKind::Continuous => {
                    let r = f.pos.sub(g, &jf.pos);
                    (z.cross(g, &r), z)
                }
                JointKind::Prismatic => (z, Vector3::zero(g)),
                JointKind::Fixed => continue,
            };
            for k in 0..3 {
                rows[k][col] = g.add(rows[k][col], v.0[k]);
                rows[3 + k][col] = g.add(rows[3 + k][col], w.0[k]);
            }
        }
        rows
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
