//! [`Frame`]: a rigid transformation (rotation and position) of scalar
//! nodes.

use super::rotation::rpy_matrix;
use super::{Rotation, Vector3};
use crate::expr::Graph;

/// A rigid transformation: `p -> rot * p + pos`.
///
/// As in KDL, `a_T_b` (the pose of frame `b` expressed in frame `a`) has
/// `rot` the axes of `b` in `a` and `pos` the origin of `b` in `a`, and
/// `a_T_b.compose(g, &b_T_c)` is `a_T_c`.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub struct Frame {
    /// The orientation.
    pub rot: Rotation,
    /// The position of the origin.
    pub pos: Vector3,
}

impl Frame {
    /// The identity transformation.
    pub fn identity(g: &mut Graph) -> Self {
        let rot = Rotation::identity(g);
        let pos = Vector3::zero(g);
        Frame { rot, pos }
    }

    /// The frame of orientation `rot` and origin `pos`.
    pub fn new(rot: Rotation, pos: Vector3) -> Self {
        Frame { rot, pos }
    }

    /// A pure translation by `v`.
    pub fn translation(g: &mut Graph, v: Vector3) -> Self {
        let rot = Rotation::identity(g);
        Frame { rot, pos: v }
    }

    /// A pure rotation `rot` (origin at zero).
    pub fn from_rotation(g: &mut Graph, rot: Rotation) -> Self {
        let pos = Vector3::zero(g);
        Frame { rot, pos }
    }

    /// The constant frame of a URDF `<origin xyz=".." rpy=".."/>`.
    ///
    /// The rotation `Rz(yaw) Ry(pitch) Rx(roll)` is computed numerically in
    /// `f64` (with libm, as constant folding does) and stored as nine
    /// constants, so a zero origin gives the constants 0 and 1 that fold
    /// away in [`Frame::compose`]. Signed zeros are normalized to `+0.0`;
    /// tiny entries such as `cos(pi/2) = 6e-17` are kept as computed.
    pub fn from_origin(g: &mut Graph, xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let m = rpy_matrix(rpy[0], rpy[1], rpy[2]);
        let rot = Rotation::constant(g, m);
        let pos = Vector3::constant(g, xyz.map(|v| v + 0.0));
        Frame { rot, pos }
    }

    /// The composition `self * other`: `(R1 R2, R1 p2 + p1)`.
    ///
    /// Where the operands' motions with a symbol are known (link poses
    /// from [`Kinematics::frame`](crate::kinematics::Kinematics::frame),
    /// and frames built from them), the result's is derived (`V_A + Ad_A
    /// V_B`) and recorded with it, with the derivatives of its entries.
    pub fn compose(&self, g: &mut Graph, other: &Frame) -> Frame {
        let rot = self.rot.compose(g, &other.rot);
        let rp = self.rot.apply(g, &other.pos);
        let pos = rp.add(g, &self.pos);
        let f = Frame { rot, pos };
        super::twist::compose(g, self, other, &f);
        f
    }

    /// The inverse `(R^T, -R^T p)` (with its motions, `-Ad_(A^-1) V_A`,
    /// as [`Frame::compose`]).
    pub fn inverse(&self, g: &mut Graph) -> Frame {
        let rot = self.rot.transpose();
        let rp = rot.apply(g, &self.pos);
        let f = Frame {
            rot,
            pos: rp.neg(g),
        };
        super::twist::inverse(g, self, &f);
        f
    }

    /// The image of the point `v`: `R v + p`.
    pub fn apply_point(&self, g: &mut Graph, v: &Vector3) -> Vector3 {
        let rv = self.rot.apply(g, v);
        rv.add(g, &self.pos)
    }

    /// The image of the free vector `v` (rotation only): `R v`.
    pub fn apply_vector(&self, g: &mut Graph, v: &Vector3) -> Vector3 {
        self.rot.apply(g, v)
    }

    /// The origin `p`.
    pub fn origin(&self) -> Vector3 {
        self.pos
    }

    /// The orientation `R`.
    pub fn rotation(&self) -> Rotation {
        self.rot
    }
}
