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
//! use tfa_codegen::tape::Tape;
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
use crate::geom::twist::{self, Twist};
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
    /// Per link: the joint to its parent link (`None` for the root).
    parent_joint: Vec<Option<JointIdx>>,
    /// Per joint: its parent link.
    joint_parent: Vec<LinkIdx>,
    /// Per link: the number of joints between it and the root.
    depth: Vec<usize>,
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
        let parent_joint: Vec<Option<JointIdx>> =
            robot.links().iter().map(|l| l.parent_joint).collect();
        let joint_parent: Vec<LinkIdx> = robot.joints().iter().map(|j| j.parent).collect();
        // Every link's pose in the root and its depth, each from its
        // parent's (memoized, so a chain costs one composition per joint,
        // not one per joint and link below it).
        let mut in_root: Vec<Option<Frame>> = vec![None; n_links];
        let mut depth = vec![0usize; n_links];
        for l in 0..n_links {
            let mut pending: Vec<(LinkIdx, JointIdx)> = Vec::new();
            let mut link = LinkIdx(l);
            let mut top = loop {
                if let Some(f) = in_root[link.index()] {
                    break f;
                }
                // Validated trees are acyclic; the bound guards the loop
                // anyway.
                match parent_joint[link.index()] {
                    Some(j) if pending.len() <= n_joints => {
                        pending.push((link, j));
                        link = joint_parent[j.index()];
                    }
                    _ => {
                        let f = Frame::identity(g);
                        in_root[link.index()] = Some(f);
                        break f;
                    }
                }
            };
            let mut d = depth[link.index()];
            for &(child, j) in pending.iter().rev() {
                // (f * origin) * motion: the joint frame f * origin is a
                // node the geometric Jacobian reuses.
                let jf = top.compose(g, &origins[j.index()]);
                top = jf.compose(g, &motions[j.index()]);
                d += 1;
                in_root[child.index()] = Some(top);
                depth[child.index()] = d;
            }
        }
        let identity = Frame::identity(g);
        let in_root: Vec<Frame> = in_root.into_iter().map(|f| f.unwrap_or(identity)).collect();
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
            parent_joint,
            joint_parent,
            depth,
            root: robot.root(),
        })
    }

    /// For each joint of `joints` (from [`Kinematics::frame_and_joints`])
    /// that moves a column: the column,
    /// the joint's kind, its axis in the base scaled by its factor and
    /// sign (a mimic's multiplier, -1 on the base's branch), and the joint
    /// frame's origin in the base.
    fn joint_axes(
        &self,
        g: &mut Graph,
        joints: &[(JointIdx, Frame, f64)],
    ) -> Vec<(usize, JointKind, Vector3, Vector3)> {
        let mut out = Vec::with_capacity(joints.len());
        for (j, jf, sign) in joints {
            let (Some((col, factor)), (kind, axis)) =
                (self.column[j.index()], self.axes[j.index()])
            else {
                continue;
            };
            let a = Vector3::constant(g, axis.map(|v| v * factor * sign));
            out.push((col, kind, jf.rot.apply(g, &a), jf.pos));
        }
        out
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
    ///
    /// Its derivatives with respect to the joints are known from the
    /// kinematic structure, and are recorded in `g` with the frame: a
    /// revolute joint with axis `z` through `o` (both in `base`) moves the
    /// rotation by `dR = [z]x R` and the origin by `z x (p - o)`, a
    /// prismatic one the origin by `z`. So a row built on this frame is
    /// differentiated from the frame's entries up, at a cost per joint of a
    /// few products per entry it uses, instead of through the whole chain
    /// of compositions (which grows with the joints below it). An entry
    /// that does not depend on a joint keeps its structural zero. The
    /// motion is recorded as a twist per joint, which [`Frame::compose`]
    /// and [`Frame::inverse`] carry to the frames built on this one (a
    /// tool frame, a task frame), so those are differentiated from their
    /// own entries too.
    pub fn frame(&self, g: &mut Graph, of: LinkIdx, base: LinkIdx) -> Frame {
        let (f, joints) = self.frame_and_joints(g, of, base, true);
        self.record_motion(g, &f, &joints);
        f
    }

    /// Records the motion of `f` with every joint symbol (see
    /// [`Kinematics::frame`]).
    fn record_motion(&self, g: &mut Graph, f: &Frame, joints: &[(JointIdx, Frame, f64)]) {
        let n = self.actuated.len();
        // Per column: the twist, summed over the joints that move with it
        // (a joint and its mimics).
        let mut per_col: Vec<Option<(Vector3, Vector3)>> = vec![None; n];
        for (col, kind, z, o) in self.joint_axes(g, joints) {
            let (w, v) = match kind {
                // dp = z x (p - o) = z x p + o x z.
                JointKind::Revolute | JointKind::Continuous => (z, o.cross(g, &z)),
                JointKind::Prismatic => (Vector3::zero(g), z),
                JointKind::Fixed => continue,
            };
            per_col[col] = Some(match per_col[col] {
                None => (w, v),
                Some((w0, v0)) => (w0.add(g, &w), v0.add(g, &v)),
            });
        }
        let twists = per_col
            .into_iter()
            .zip(&self.actuated)
            .filter_map(|(t, &(_, sym))| t.map(|(w, v)| Twist { sym, w, v }))
            .collect();
        twist::record(g, f, twists);
    }

    /// The parent link of `link` (itself for the root).
    fn parent_link(&self, link: LinkIdx) -> LinkIdx {
        self.parent_joint[link.index()].map_or(link, |j| self.joint_parent[j.index()])
    }

    /// The deepest link that is an ancestor of both `a` and `b` (or one of
    /// them).
    fn common_ancestor(&self, mut a: LinkIdx, mut b: LinkIdx) -> LinkIdx {
        while self.depth[a.index()] > self.depth[b.index()] {
            a = self.parent_link(a);
        }
        while self.depth[b.index()] > self.depth[a.index()] {
            b = self.parent_link(b);
        }
        // Equal depths: step both up together (at most depth steps).
        for _ in 0..=self.depth[a.index()] {
            if a == b {
                break;
            }
            a = self.parent_link(a);
            b = self.parent_link(b);
        }
        a
    }

    /// The joints from the ancestor of `link` at depth `depth` down to
    /// `link`, in that order.
    fn path_from(&self, depth: usize, mut link: LinkIdx) -> Vec<JointIdx> {
        let mut path = Vec::with_capacity(self.depth[link.index()].saturating_sub(depth));
        while self.depth[link.index()] > depth {
            let Some(j) = self.parent_joint[link.index()] else {
                break;
            };
            path.push(j);
            link = self.joint_parent[j.index()];
        }
        path.reverse();
        path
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
        let common = self.depth[self.common_ancestor(of, base).index()];
        let a = self.path_from(common, of);
        let b = self.path_from(common, base);
        let walk = |g: &mut Graph, path: &[JointIdx]| {
            let mut f = Frame::identity(g);
            let mut joints = Vec::with_capacity(path.len());
            for j in path {
                let jf = f.compose(g, &self.origins[j.index()]);
                if self.column[j.index()].is_some() {
                    joints.push((*j, jf));
                }
                f = jf.compose(g, &self.motions[j.index()]);
            }
            (f, joints)
        };
        let (anc_t_of, down_of) = walk(g, &a);
        let (anc_t_base, down_base) = walk(g, &b);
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
        for (col, kind, z, o) in self.joint_axes(g, &joints) {
            let (v, w) = match kind {
                JointKind::Revolute | JointKind::Continuous => {
                    let r = f.pos.sub(g, &o);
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::Kinematics;
    use crate::expr::{Graph, Id, SymbolKind};
    use crate::geom::twist::entries;
    use crate::geom::{Frame, Rotation};
    use crate::tape::Tape;
    use crate::urdf::Robot;

    /// A base joint about z, a prismatic one, a joint about y on an offset
    /// origin, a mimic of it and a tilted one: every case of the recorded
    /// derivatives.
    const ARM: &str = r#"<robot name="r">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <link name="e"/><link name="f"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
        <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
        <origin xyz="0.1 0 0" rpy="0.2 0 0"/><axis xyz="1 0 0"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
      <joint name="j3" type="revolute"><parent link="c"/><child link="d"/>
        <origin xyz="0.4 0.1 0" rpy="0 0.3 0.1"/><axis xyz="0 1 0"/>
        <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="j4" type="revolute"><parent link="d"/><child link="e"/>
        <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
        <mimic joint="j3" multiplier="-0.5" offset="0.1"/>
        <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="j5" type="continuous"><parent link="e"/><child link="f"/>
        <origin xyz="0.1 0.2 0.3" rpy="0.4 0.5 0.6"/><axis xyz="0.6 0 0.8"/></joint>
    </robot>"#;

    /// Frames derived from link poses in `g`: the pose of `of` in `base`,
    /// it times a frame that turns with a symbol `x` of its own, the
    /// inverse of each, and one inverse times the pose of link `e`; with
    /// `plain`, the link poses are built without their motions (so every
    /// derivative comes from differentiating the compositions).
    fn derived(
        g: &mut Graph,
        k: &Kinematics,
        robot: &Robot,
        of: &str,
        base: &str,
        plain: bool,
    ) -> Vec<Frame> {
        let (of, base) = (robot.link(of).unwrap(), robot.link(base).unwrap());
        let e = robot.link("e").unwrap();
        let x = g.symbol("x", SymbolKind::Virtual, None).unwrap();
        let xn = g.sym(x);
        let link = |g: &mut Graph, l| {
            if plain {
                k.frame_and_joints(g, l, base, false).0
            } else {
                k.frame(g, l, base)
            }
        };
        let f0 = link(g, of);
        let off = Frame::from_origin(g, [0.1, -0.2, 0.3], [0.3, 0.0, -0.4]);
        let rz = Rotation::rot_z(g, xn);
        let turn = Frame::from_rotation(g, rz);
        let tool = off.compose(g, &turn);
        let f1 = f0.compose(g, &tool);
        let (i0, i1) = (f0.inverse(g), f1.inverse(g));
        let fe = link(g, e);
        let f3 = i1.compose(g, &fe);
        vec![f0, f1, i0, i1, f3]
    }

    /// The derivatives of link poses and of frames derived from them, from
    /// their recorded motions, equal those of differentiating the chains
    /// of compositions (both directions through the tree), no structural
    /// zero is lost, and over the whole chain the Jacobian has fewer nodes.
    #[test]
    fn recorded_frame_derivatives_equal_the_differentiated_chain() {
        let robot = Robot::from_urdf_str(ARM, "arm.urdf").unwrap();
        for (of, base) in [("f", "a"), ("a", "f"), ("f", "c"), ("b", "e")] {
            let mut seeded = Graph::new();
            let ks = Kinematics::new(&mut seeded, &robot).unwrap();
            let fs = derived(&mut seeded, &ks, &robot, of, base, false);
            let mut plain = Graph::new();
            let kp = Kinematics::new(&mut plain, &robot).unwrap();
            let fp = derived(&mut plain, &kp, &robot, of, base, true);
            assert!(plain.frame_twists.is_empty());
            let es: Vec<Id> = fs.iter().flat_map(entries).collect();
            let ep: Vec<Id> = fp.iter().flat_map(entries).collect();
            let wrt = |g: &Graph, k: &Kinematics| {
                let mut w = k.joint_symbols();
                w.push(g.symbol_by_name("x").unwrap());
                w
            };
            let (ws, wp) = (wrt(&seeded, &ks), wrt(&plain, &kp));
            let js = seeded.jacobian(&es, &ws);
            let jp = plain.jacobian(&ep, &wp);
            let zero_s = seeded.constant(0.0);
            let zero_p = plain.constant(0.0);
            for (i, (rs, rp)) in js.iter().zip(&jp).enumerate() {
                for (j, (&s, &p)) in rs.iter().zip(rp).enumerate() {
                    // Every structural zero stays; the recorded motions
                    // can find more (in `inverse(f1) * fe`, which does not
                    // depend on the joints above `f`, the twists cancel).
                    assert!(
                        p != zero_p || s == zero_s,
                        "{of} in {base}: frame {} entry {} column {j}: a structural zero lost",
                        i / 12,
                        i % 12
                    );
                }
            }
            let flat_s: Vec<Id> = js.concat();
            let flat_p: Vec<Id> = jp.concat();
            if of == "f" && base == "a" {
                let (ns, np) = (seeded.cone(&flat_s).len(), plain.cone(&flat_p).len());
                assert!(ns < np, "{ns} nodes against {np}");
            }
            let mut ts = Tape::compile(&seeded, &flat_s);
            let mut tp = Tape::compile(&plain, &flat_p);
            let mut out_s = vec![0.0; flat_s.len()];
            let mut out_p = vec![0.0; flat_p.len()];
            for k in 0..50 {
                let q: Vec<f64> = (0..=ks.joints().len())
                    .map(|i| ((k * 7 + i * 3) as f64 * 0.37).sin() * 2.5)
                    .collect();
                // Symbols are the time, the joints, then x, in both graphs.
                let mut sym = vec![0.0];
                sym.extend_from_slice(&q);
                ts.eval(&sym, &mut out_s).unwrap();
                tp.eval(&sym, &mut out_p).unwrap();
                for (s, p) in out_s.iter().zip(&out_p) {
                    assert!((s - p).abs() <= 1e-13, "{s} vs {p}");
                }
            }
        }
    }
}
