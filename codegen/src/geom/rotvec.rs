//! The rotation vector (logarithm of a rotation, axis times angle) and its
//! inverse, the exponential map.

use super::{Rotation, Vector3};
use crate::expr::{Graph, Id};

/// Below this `s2 = sin^2(theta)` (`theta < ~1e-3`) the small-angle branch
/// of [`Rotation::rotation_vector`] uses the series of `asin(s)/s` in `s2`
/// instead of `theta / sqrt(s2)`; the first omitted term is
/// `35/1152 s2^4 < 4e-26` (relative).
const LOG_SERIES_BELOW: f64 = 1e-6;

/// Below this `theta^2` (`theta < 1e-2`) [`Rotation::from_rotation_vector`]
/// uses the Taylor series of `sin(theta)/theta` and
/// `(1 - cos(theta))/theta^2` in `theta^2`; the first omitted terms are
/// `theta^8/9! < 3e-22` and `theta^8/10! < 3e-23`.
const EXP_SERIES_BELOW: f64 = 1e-4;

impl Rotation {
    /// The rotation vector `theta * axis` of `self`, with the angle `theta`
    /// in `[0, pi]` (the logarithm map of SO(3); at exactly `pi` either sign
    /// of the axis may come out). `self` is assumed to be a rotation matrix.
    ///
    /// # Construction
    ///
    /// With `v = (r21 - r12, r02 - r20, r10 - r01) / 2 = sin(theta) axis`,
    /// `s2 = v . v` and `c = (trace - 1) / 2 = cos(theta)`, two branches are
    /// selected with `conditional`s (all branches are evaluated; a select
    /// never lets a NaN of the branch not taken through, neither in the
    /// value nor in the derivative). Angles come from `atan2(sin, cos)`,
    /// accurate at every angle, unlike `acos` or `asin` alone.
    ///
    /// - `c >= 0` (`theta <= pi/2`): `v * f` with `f = theta / sin(theta)`.
    ///   For `s2 < 1e-6` (`theta < ~1e-3`), `f` is the series
    ///   `1 + s2/6 + 3 s2^2/40 + 5 s2^3/112` of `asin(s)/s` (first omitted
    ///   term below `4e-26`), smooth in `s2`, so that value and derivative
    ///   are exact at the identity (the derivative there is `dv`: for
    ///   `rot_axis(a, q)` at `q = 0` it is `a`); otherwise
    ///   `f = atan2(sqrt(s2), c) / sqrt(s2)`.
    /// - `c < 0` (near pi the antisymmetric part `v` vanishes and no longer
    ///   defines the axis): the symmetric part
    ///   `B = (R + R^T)/2 - c I = (1 - c) a a^T` gives the axis from its
    ///   column `k` of largest diagonal (chosen with `conditional`s;
    ///   `B_kk >= (1 - c)/3`): `a_j = B_jk / sqrt(B_kk (1 - c))`. The sign
    ///   of `a` is chosen so that `a . v >= 0`, and the result is
    ///   `atan2(|a . v|, c) * a`. Taking `sin(theta) = |a . v|` rather than
    ///   `sqrt(s2)` keeps the derivative accurate up to pi: the derivative
    ///   of `sqrt(s2)` divides by the vanishing `sin(theta)`.
    ///
    /// Both branches are the same smooth function where they meet
    /// (`theta = pi/2`) and at the series threshold, so the derivative is
    /// continuous on `[0, pi)`. At exactly `pi`, where the map is not
    /// differentiable, the derivative is still finite.
    ///
    /// # Accuracy
    ///
    /// Measured in this module's tests against `theta * axis` for matrices
    /// built in `f64` by nalgebra's `Rotation3::from_axis_angle` (so the
    /// reference is exact up to the rounding of the matrix itself), over 47
    /// axes (coordinate, diagonal and random) and 2000 random rotations:
    /// the maximum absolute error is `2e-19` near 0 (`theta` = 0, 1e-12,
    /// 1e-9, 1e-6, 1e-4, 1e-3 ± 1e-6), `9e-16` near pi (pi - 1e-3,
    /// pi - 1e-6, pi - 1e-9, pi - 1e-12) and `9e-16` elsewhere (random
    /// angles, `pi/2` and `pi/2 ± 1e-9`); at `pi` the angle and the
    /// rebuilt rotation are within `1.4e-15`. (nalgebra's own
    /// `scaled_axis` uses `acos` and is only good to about
    /// `1e-16 / sin(theta)`.) The derivative with respect to `q` of
    /// `rotation_vector(R0 rot_axis(d, q))` matches the closed form
    /// `Jr^-1(w) d` (inverse right Jacobian) to `1.1e-15` at every angle
    /// tried from 0 to pi - 1e-12, and central finite differences (step
    /// `1e-6`) to `4e-10`, their rounding error.
    ///
    /// # Cost
    ///
    /// For a matrix of 9 independent entries the result depends on 100
    /// nodes: the 9 entries, 6 constants and 85 operations (4 `sqrt`,
    /// 2 `atan2`, 10 divisions, 16 conditionals, the rest `+ - * neg sqr
    /// abs`). Constant or structurally zero entries fold this down.
    pub fn rotation_vector(&self, g: &mut Graph) -> Vector3 {
        let r = &self.0;
        let half = g.constant(0.5);
        let one = g.constant(1.0);

        // Antisymmetric part: v = sin(theta) axis.
        let skew = |g: &mut Graph, a: Id, b: Id| {
            let d = g.sub(a, b);
            g.mul(half, d)
        };
        let v = Vector3([
            skew(g, r[2][1], r[1][2]),
            skew(g, r[0][2], r[2][0]),
            skew(g, r[1][0], r[0][1]),
        ]);
        let s2 = v.squared_norm(g);
        let trace = g.sum(&[r[0][0], r[1][1], r[2][2]]);
        let tm1 = g.sub(trace, one);
        let c = g.mul(half, tm1);
        let sin_theta = g.sqrt(s2);
        let theta = g.atan2(sin_theta, c);

        // Small angles: v * theta / sin(theta).
        let series = {
            // Horner: 1 + s2 (1/6 + s2 (3/40 + s2 5/112)).
            let k3 = g.constant(5.0 / 112.0);
            let k2 = g.constant(3.0 / 40.0);
            let k1 = g.constant(1.0 / 6.0);
            let p = g.mul(s2, k3);
            let p = g.add(k2, p);
            let p = g.mul(s2, p);
            let p = g.add(k1, p);
            let p = g.mul(s2, p);
            g.add(one, p)
        };
        let ratio = g.div(theta, sin_theta);
        let threshold = g.constant(LOG_SERIES_BELOW);
        let use_ratio = g.sub(s2, threshold);
        let f = g.conditional(use_ratio, ratio, series);
        let small = v.scale(g, f);

        // Large angles: axis from the symmetric part.
        let omc = g.sub(one, c);
        let sym = |g: &mut Graph, j: usize, k: usize| {
            if j == k {
                g.sub(r[k][k], c)
            } else {
                let s = g.add(r[j][k], r[k][j]);
                g.mul(half, s)
            }
        };
        let b = [0, 1, 2].map(|j| [0, 1, 2].map(|k| sym(g, j, k)));
        let candidates = [0, 1, 2].map(|k| {
            let p = g.mul(b[k][k], omc);
            let m = g.sqrt(p);
            [0, 1, 2].map(|j| g.div(b[j][k], m))
        });
        let d01 = g.sub(r[0][0], r[1][1]);
        let d02 = g.sub(r[0][0], r[2][2]);
        let d12 = g.sub(r[1][1], r[2][2]);
        let axis = Vector3([0, 1, 2].map(|j| {
            let from0 = g.conditional(d02, candidates[0][j], candidates[2][j]);
            let from1 = g.conditional(d12, candidates[1][j], candidates[2][j]);
            g.conditional(d01, from0, from1)
        }));
        let along = axis.dot(g, &v);
        let flipped = axis.neg(g);
        let axis = Vector3([0, 1, 2].map(|j| g.conditional(along, axis.0[j], flipped.0[j])));
        // sin(theta) = |a . v|: unlike sqrt(s2), its derivative has no
        // division by the vanishing sin(theta).
        let sin_large = g.abs(along);
        let theta_large = g.atan2(sin_large, c);
        let large = axis.scale(g, theta_large);

        Vector3([0, 1, 2].map(|j| g.conditional(c, small.0[j], large.0[j])))
    }

    /// The rotation of rotation vector `w` (the exponential map, inverse of
    /// [`Rotation::rotation_vector`]):
    /// `R = I + A [w]x + B [w]x^2` with `A = sin(theta)/theta`,
    /// `B = (1 - cos(theta))/theta^2 = 2 sin^2(theta/2)/theta^2` and
    /// `theta^2 = w . w`. For `theta^2 < 1e-4` both factors are their
    /// Taylor series in `theta^2` (truncation below `3e-22`), so value and derivative are exact at
    /// `w = 0`.
    pub fn from_rotation_vector(g: &mut Graph, w: &Vector3) -> Rotation {
        let t2 = w.squared_norm(g);
        let theta = g.sqrt(t2);
        let one = g.constant(1.0);
        // Horner in t2 with the given coefficients (highest last).
        let series = |g: &mut Graph, k: [f64; 4]| {
            let mut acc = g.constant(k[3]);
            for &kk in k[..3].iter().rev() {
                let p = g.mul(t2, acc);
                let kk = g.constant(kk);
                acc = g.add(kk, p);
            }
            acc
        };
        let a_series = series(g, [1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0]);
        let b_series = series(g, [0.5, -1.0 / 24.0, 1.0 / 720.0, -1.0 / 40320.0]);
        let sin_t = g.sin(theta);
        let a_exact = g.div(sin_t, theta);
        let half = g.constant(0.5);
        let half_t = g.mul(half, theta);
        let sh = g.sin(half_t);
        let sh2 = g.sqr(sh);
        let two = g.constant(2.0);
        let num = g.mul(two, sh2);
        let b_exact = g.div(num, t2);
        let threshold = g.constant(EXP_SERIES_BELOW);
        let use_exact = g.sub(t2, threshold);
        let a = g.conditional(use_exact, a_exact, a_series);
        let b = g.conditional(use_exact, b_exact, b_series);

        let w = w.0;
        let mut m = [[one; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, e) in row.iter_mut().enumerate() {
                *e = if i == j {
                    // 1 + B (w_i^2 - theta^2) = 1 - B (w_j^2 + w_k^2)
                    let (p, q) = ((i + 1) % 3, (i + 2) % 3);
                    let wp = g.sqr(w[p]);
                    let wq = g.sqr(w[q]);
                    let s = g.add(wp, wq);
                    let bs = g.mul(b, s);
                    g.sub(one, bs)
                } else {
                    let k = 3 - i - j;
                    let ww = g.mul(w[i], w[j]);
                    let bww = g.mul(b, ww);
                    let aw = g.mul(a, w[k]);
                    if (i + 1) % 3 == j {
                        g.sub(bww, aw)
                    } else {
                        g.add(bww, aw)
                    }
                };
            }
        }
        Rotation(m)
    }
}
