//! [`Vector3`]: a 3-vector of scalar nodes.

use crate::expr::{Graph, Id};

/// A 3-vector of scalar nodes `(x, y, z)`.
///
/// A plain value: copying it copies three ids, and every operation adds
/// (hash-consed, folded) nodes to the graph it is given.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub struct Vector3(pub [Id; 3]);

impl Vector3 {
    /// The vector `(x, y, z)` of existing nodes.
    pub fn new(x: Id, y: Id, z: Id) -> Self {
        Vector3([x, y, z])
    }

    /// The constant vector `v`.
    pub fn constant(g: &mut Graph, v: [f64; 3]) -> Self {
        Vector3(v.map(|c| g.constant(c)))
    }

    /// The zero vector.
    pub fn zero(g: &mut Graph) -> Self {
        Self::constant(g, [0.0; 3])
    }

    /// `(1, 0, 0)`
    pub fn unit_x(g: &mut Graph) -> Self {
        Self::constant(g, [1.0, 0.0, 0.0])
    }

    /// `(0, 1, 0)`
    pub fn unit_y(g: &mut Graph) -> Self {
        Self::constant(g, [0.0, 1.0, 0.0])
    }

    /// `(0, 0, 1)`
    pub fn unit_z(g: &mut Graph) -> Self {
        Self::constant(g, [0.0, 0.0, 1.0])
    }

    /// The x component.
    pub fn x(&self) -> Id {
        self.0[0]
    }

    /// The y component.
    pub fn y(&self) -> Id {
        self.0[1]
    }

    /// The z component.
    pub fn z(&self) -> Id {
        self.0[2]
    }

    /// `self + other`
    pub fn add(&self, g: &mut Graph, other: &Vector3) -> Vector3 {
        Vector3([0, 1, 2].map(|i| g.add(self.0[i], other.0[i])))
    }

    /// `self - other`
    pub fn sub(&self, g: &mut Graph, other: &Vector3) -> Vector3 {
        Vector3([0, 1, 2].map(|i| g.sub(self.0[i], other.0[i])))
    }

    /// `-self`
    pub fn neg(&self, g: &mut Graph) -> Vector3 {
        Vector3(self.0.map(|c| g.neg(c)))
    }

    /// `s * self` for a scalar node `s`.
    pub fn scale(&self, g: &mut Graph, s: Id) -> Vector3 {
        Vector3(self.0.map(|c| g.mul(s, c)))
    }

    /// The dot product `self . other`.
    pub fn dot(&self, g: &mut Graph, other: &Vector3) -> Id {
        let p = [0, 1, 2].map(|i| g.mul(self.0[i], other.0[i]));
        g.sum(&p)
    }

    /// The cross product `self x other`.
    pub fn cross(&self, g: &mut Graph, other: &Vector3) -> Vector3 {
        let [a0, a1, a2] = self.0;
        let [b0, b1, b2] = other.0;
        let mut det = |p: Id, q: Id, r: Id, s: Id| {
            let l = g.mul(p, q);
            let r = g.mul(r, s);
            g.sub(l, r)
        };
        Vector3([
            det(a1, b2, a2, b1),
            det(a2, b0, a0, b2),
            det(a0, b1, a1, b0),
        ])
    }

    /// `self . self` (sum of `sqr` of the components).
    pub fn squared_norm(&self, g: &mut Graph) -> Id {
        self.dot(g, self)
    }

    /// The Euclidean norm `sqrt(self . self)`. Its derivative is undefined
    /// (NaN) at the zero vector.
    pub fn norm(&self, g: &mut Graph) -> Id {
        let n2 = self.squared_norm(g);
        g.sqrt(n2)
    }

    /// `self / |self|` (each component divided by the norm). NaN for the
    /// zero vector.
    pub fn normalized(&self, g: &mut Graph) -> Vector3 {
        let n = self.norm(g);
        Vector3(self.0.map(|c| g.div(c, n)))
    }
}
