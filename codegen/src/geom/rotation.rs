//! [`Rotation`]: a 3x3 rotation matrix of scalar nodes, and its
//! constructors (elementary rotations, Rodrigues, roll-pitch-yaw).

use super::Vector3;
use crate::expr::{Graph, Id};

/// Below this value of `cos(pitch) = hypot(r00, r10)`, [`Rotation::rpy`]
/// treats the rotation as a gimbal lock (KDL's `GetRPY` uses the same
/// `1e-12`, on `pi/2 - |pitch|`).
const GIMBAL_LOCK_EPS: f64 = 1e-12;

/// A rotation matrix of scalar nodes, row-major: `r.0[i][j]` is row `i`,
/// column `j`.
///
/// As in KDL, the columns are the unit axes of the rotated frame expressed
/// in the reference frame ([`Rotation::unit_x`] ...), [`Rotation::compose`]
/// is the matrix product and [`Rotation::apply`] maps coordinates in the
/// rotated frame to coordinates in the reference frame. Nothing checks or
/// enforces orthonormality: a constant or symbolic matrix is taken as
/// given.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub struct Rotation(pub [[Id; 3]; 3]);

impl Rotation {
    /// The identity rotation.
    pub fn identity(g: &mut Graph) -> Self {
        Self::constant(g, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    }

    /// The constant matrix `m` (row-major), taken as given.
    pub fn constant(g: &mut Graph, m: [[f64; 3]; 3]) -> Self {
        Rotation(m.map(|row| row.map(|v| g.constant(v))))
    }

    /// The matrix whose columns are `x`, `y` and `z`: the axes of the
    /// rotated frame expressed in the reference frame.
    pub fn from_columns(x: Vector3, y: Vector3, z: Vector3) -> Self {
        let c = [x.0, y.0, z.0];
        Rotation([0, 1, 2].map(|i| [c[0][i], c[1][i], c[2][i]]))
    }

    /// Column `j` (0, 1 or 2).
    ///
    /// # Panics
    /// If `j > 2`.
    pub fn col(&self, j: usize) -> Vector3 {
        Vector3([self.0[0][j], self.0[1][j], self.0[2][j]])
    }

    /// Row `i` (0, 1 or 2).
    ///
    /// # Panics
    /// If `i > 2`.
    pub fn row(&self, i: usize) -> Vector3 {
        Vector3(self.0[i])
    }

    /// The x axis of the rotated frame (column 0).
    pub fn unit_x(&self) -> Vector3 {
        self.col(0)
    }

    /// The y axis of the rotated frame (column 1).
    pub fn unit_y(&self) -> Vector3 {
        self.col(1)
    }

    /// The z axis of the rotated frame (column 2).
    pub fn unit_z(&self) -> Vector3 {
        self.col(2)
    }

    /// The product `self * other` (first `other`, then `self`: for
    /// `a_R_b.compose(g, &b_R_c)` the result is `a_R_c`).
    pub fn compose(&self, g: &mut Graph, other: &Rotation) -> Rotation {
        let a = &self.0;
        let b = &other.0;
        Rotation([0, 1, 2].map(|i| {
            [0, 1, 2].map(|j| {
                let p = [0, 1, 2].map(|k| g.mul(a[i][k], b[k][j]));
                g.sum(&p)
            })
        }))
    }

    /// The transpose. Adds no node.
    pub fn transpose(&self) -> Rotation {
        let m = &self.0;
        Rotation([0, 1, 2].map(|i| [m[0][i], m[1][i], m[2][i]]))
    }

    /// The inverse of a rotation, which is its [transpose](Self::transpose).
    /// Adds no node.
    pub fn inverse(&self) -> Rotation {
        self.transpose()
    }

    /// The product `self * v`.
    pub fn apply(&self, g: &mut Graph, v: &Vector3) -> Vector3 {
        Vector3(self.0.map(|row| Vector3(row).dot(g, v)))
    }

    /// Rotation by `angle` about the x axis.
    pub fn rot_x(g: &mut Graph, angle: Id) -> Rotation {
        let (c, s, ns, zero, one) = trig(g, angle);
        Rotation([[one, zero, zero], [zero, c, ns], [zero, s, c]])
    }

    /// Rotation by `angle` about the y axis.
    pub fn rot_y(g: &mut Graph, angle: Id) -> Rotation {
        let (c, s, ns, zero, one) = trig(g, angle);
        Rotation([[c, zero, s], [zero, one, zero], [ns, zero, c]])
    }

    /// Rotation by `angle` about the z axis.
    pub fn rot_z(g: &mut Graph, angle: Id) -> Rotation {
        let (c, s, ns, zero, one) = trig(g, angle);
        Rotation([[c, ns, zero], [s, c, zero], [zero, zero, one]])
    }

    /// Rotation by `angle` about `axis` (Rodrigues' formula
    /// `R = c I + s [a]x + (1 - c) a a^T`); `axis` is assumed to be a unit
    /// vector and is not normalized.
    ///
    /// Entries are built so that constant axis components fold away: with
    /// the constant axis `(0, 0, 1)` the result is node for node
    /// [`Rotation::rot_z`] (likewise x and y, and the negated axes give the
    /// elementary rotation by `-angle` without a `neg` of the angle). A
    /// diagonal entry whose `a_i^2` is the constant 1 is the constant 1
    /// (exact for a unit axis), and `1 - c` is only built if used.
    pub fn rot_axis(g: &mut Graph, axis: &Vector3, angle: Id) -> Rotation {
        let c = g.cos(angle);
        let s = g.sin(angle);
        let a = axis.0;
        let mut t_node = None;
        // `(1 - c) * p`, where `p` is a product of axis components.
        let mut t_times = |g: &mut Graph, p: Id| -> Id {
            if g.as_const(p) == Some(0.0) {
                return p;
            }
            let t = *t_node.get_or_insert_with(|| {
                let one = g.constant(1.0);
                g.sub(one, c)
            });
            g.mul(t, p)
        };
        let mut m = [[c; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, e) in row.iter_mut().enumerate() {
                let p = g.mul(a[i], a[j]);
                *e = if i == j {
                    if g.as_const(p) == Some(1.0) {
                        p
                    } else {
                        let tp = t_times(g, p);
                        g.add(c, tp)
                    }
                } else {
                    // The skew term s [a]x: entry (i, j) is -s a_k for
                    // (i, j, k) an even permutation, +s a_k for an odd one.
                    let k = 3 - i - j;
                    let sa = g.mul(s, a[k]);
                    let tp = t_times(g, p);
                    if (i + 1) % 3 == j {
                        g.sub(tp, sa)
                    } else {
                        g.add(tp, sa)
                    }
                };
            }
        }
        Rotation(m)
    }

    /// The rotation of roll-pitch-yaw angles in the URDF/KDL convention,
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)` (roll about the fixed x axis
    /// The rotation of the quaternion `x i + y j + z k + w` (ROS's and
    /// KDL's order), normalized first: any non-zero quaternion is a
    /// rotation, `q` and `-q` the same one.
    pub fn from_quaternion(g: &mut Graph, x: Id, y: Id, z: Id, w: Id) -> Rotation {
        let n2 = {
            let (a, b, c, d) = (g.sqr(x), g.sqr(y), g.sqr(z), g.sqr(w));
            let ab = g.add(a, b);
            let cd = g.add(c, d);
            g.add(ab, cd)
        };
        let two = g.constant(2.0);
        let s = g.div(two, n2);
        let m = |g: &mut Graph, a: Id, b: Id| {
            let p = g.mul(a, b);
            g.mul(s, p)
        };
        let (xx, yy, zz) = (m(g, x, x), m(g, y, y), m(g, z, z));
        let (xy, xz, yz) = (m(g, x, y), m(g, x, z), m(g, y, z));
        let (wx, wy, wz) = (m(g, w, x), m(g, w, y), m(g, w, z));
        let one = g.constant(1.0);
        let diag = |g: &mut Graph, a: Id, b: Id| {
            let ab = g.add(a, b);
            g.sub(one, ab)
        };
        let r00 = diag(g, yy, zz);
        let r11 = diag(g, xx, zz);
        let r22 = diag(g, xx, yy);
        let r01 = g.sub(xy, wz);
        let r10 = g.add(xy, wz);
        let r02 = g.add(xz, wy);
        let r20 = g.sub(xz, wy);
        let r12 = g.sub(yz, wx);
        let r21 = g.add(yz, wx);
        Rotation([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]])
    }

    /// The unit quaternion `(x, y, z, w)` of this rotation with `w >= 0`:
    /// `w = sqrt(1 + trace) / 2`, the vector part `(r21 - r12, r02 - r20,
    /// r10 - r01) / (4 w)` where `w > 0.1`, and Shepperd's square roots
    /// with their signs from those differences nearer a half turn.
    pub fn quaternion(&self, g: &mut Graph) -> [Id; 4] {
        let r = &self.0;
        let zero = g.constant(0.0);
        let one = g.constant(1.0);
        let half = g.constant(0.5);
        let quarter = g.constant(0.25);
        let root = |g: &mut Graph, a: Id, b: Id, c: Id| {
            let ab = g.add(a, b);
            let abc = g.add(ab, c);
            let s = g.add(one, abc);
            let s = g.max(s, zero);
            let q = g.sqrt(s);
            g.mul(half, q)
        };
        let (n00, n11, n22) = (g.neg(r[0][0]), g.neg(r[1][1]), g.neg(r[2][2]));
        let w = root(g, r[0][0], r[1][1], r[2][2]);
        let diffs = [
            g.sub(r[2][1], r[1][2]),
            g.sub(r[0][2], r[2][0]),
            g.sub(r[1][0], r[0][1]),
        ];
        let roots = [
            root(g, r[0][0], n11, n22),
            root(g, n00, r[1][1], n22),
            root(g, n00, n11, r[2][2]),
        ];
        let tenth = g.constant(0.1);
        let w_big = g.sub(w, tenth);
        let mut v = [zero; 3];
        for k in 0..3 {
            let by_w = {
                let q = g.div(quarter, w);
                g.mul(diffs[k], q)
            };
            let neg = g.neg(roots[k]);
            let signed = g.conditional(diffs[k], roots[k], neg);
            v[k] = g.conditional(w_big, by_w, signed);
        }
        [v[0], v[1], v[2], w]
    }

    /// The rotation of roll, pitch and yaw (fixed axes: roll about fixed x
    /// first, then pitch about fixed y, then yaw about fixed z). The same
    /// convention as nalgebra's `Rotation3::from_euler_angles(roll, pitch,
    /// yaw)`.
    pub fn from_rpy(g: &mut Graph, roll: Id, pitch: Id, yaw: Id) -> Rotation {
        let rx = Self::rot_x(g, roll);
        let ry = Self::rot_y(g, pitch);
        let rz = Self::rot_z(g, yaw);
        let ryx = ry.compose(g, &rx);
        rz.compose(g, &ryx)
    }

    /// Roll, pitch and yaw `[roll, pitch, yaw]` with
    /// `self = Rz(yaw) Ry(pitch) Rx(roll)`, as KDL's `GetRPY`:
    /// `pitch = atan2(-r20, hypot(r00, r10))` in `[-pi/2, pi/2]`,
    /// `roll = atan2(r21, r22)`, `yaw = atan2(r10, r00)`.
    ///
    /// At a gimbal lock (`hypot(r00, r10) < 1e-12`, i.e. pitch within about
    /// `1e-12` of `±pi/2`, where only `yaw ∓ roll` is defined) the result
    /// is, as in KDL, `roll = 0` and `yaw = atan2(-r01, r11)`; the matrix
    /// rebuilt by [`Rotation::from_rpy`] then matches `self`. Derivatives
    /// are unbounded near the gimbal lock.
    pub fn rpy(&self, g: &mut Graph) -> [Id; 3] {
        let r = &self.0;
        let cp = g.hypot(r[0][0], r[1][0]);
        let nr20 = g.neg(r[2][0]);
        let pitch = g.atan2(nr20, cp);
        let roll_regular = g.atan2(r[2][1], r[2][2]);
        let yaw_regular = g.atan2(r[1][0], r[0][0]);
        let nr01 = g.neg(r[0][1]);
        let yaw_locked = g.atan2(nr01, r[1][1]);
        let eps = g.constant(GIMBAL_LOCK_EPS);
        let regular = g.sub(cp, eps);
        let zero = g.constant(0.0);
        let roll = g.conditional(regular, roll_regular, zero);
        let yaw = g.conditional(regular, yaw_regular, yaw_locked);
        [roll, pitch, yaw]
    }
}

/// `(cos a, sin a, -sin a, 0, 1)`
fn trig(g: &mut Graph, angle: Id) -> (Id, Id, Id, Id, Id) {
    let (c, s) = match g.as_const(angle) {
        // A constant angle: snapped entries keep the structural zeros of
        // rotations by multiples of pi/2 (see `snap`).
        Some(a) => (
            g.constant(snap(libm::cos(a))),
            g.constant(snap(libm::sin(a))),
        ),
        None => (g.cos(angle), g.sin(angle)),
    };
    let ns = g.neg(s);
    (c, s, ns, g.constant(0.0), g.constant(1.0))
}

/// Entries of constant rotation matrices within `1e-15` of `0` or `±1` are
/// made exactly `0` or `±1` (`cos(pi/2)` is `6.1e-17` in floating point).
/// This keeps the structural zeros of URDF origins and of rotations by
/// constant multiples of pi/2, so that they cost no arithmetic, and moves a
/// unit-norm entry by less than `1e-15`. Signed zeros become `+0.0`.
pub(crate) fn snap(v: f64) -> f64 {
    if v.abs() < 1e-15 {
        0.0
    } else if (v.abs() - 1.0).abs() < 1e-15 {
        v.signum()
    } else {
        v
    }
}

/// The roll-pitch-yaw matrix `Rz(yaw) Ry(pitch) Rx(roll)` in `f64`, with
/// the libm functions that constant folding uses, entries snapped (see
/// [`snap`]) so that a zero entry is the one zero constant.
pub(crate) fn rpy_matrix(roll: f64, pitch: f64, yaw: f64) -> [[f64; 3]; 3] {
    let (sr, cr) = (libm::sin(roll), libm::cos(roll));
    let (sp, cp) = (libm::sin(pitch), libm::cos(pitch));
    let (sy, cy) = (libm::sin(yaw), libm::cos(yaw));
    let m = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ];
    m.map(|row| row.map(snap))
}
