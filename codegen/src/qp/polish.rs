//! Active-set polishing of an interior point solution.
//!
//! An interior point solution stays a little inside every inequality: an
//! inactive side still pulls on `x` with a multiplier of the order of the
//! final barrier parameter, and in directions that only the tiny
//! regularization `μ` determines that pull is visible (about `1e-6` with
//! `μ = 1e-5` and clarabel's tolerances at `1e-10`). Polishing guesses the
//! active set from the interior point solution (a nonnegative-cone row is
//! active when its dual exceeds its slack), solves the equality-constrained
//! QP on that set exactly, corrects the guess where the point is not
//! optimal (adds the most violated row, drops the most negative
//! multiplier, as an active-set method does), and keeps the result only
//! if it is optimal: every KKT equation holds, the inactive rows still hold
//! and the multipliers of the active inequality rows have the right sign. The result is then the
//! same solution a dense factorization of the equality-constrained problem
//! gives (what the generated code computes where no inequality is active).
//!
//! The KKT matrix `[P A_actᵀ; A_act 0]` is factored as the quasi-definite
//! `[P + δI A_actᵀ; A_act -δI]` with a dense `LDLᵀ` (no pivoting needed for
//! quasi-definite matrices), and iterative refinement against the
//! unregularized matrix removes the effect of `δ`. Linearly dependent (but
//! consistent) active rows are fine: the regularized matrix stays regular
//! and the refinement converges to a solution of the singular system.

/// The standard-form data polishing works on: `min ½ zᵀ diag(p) z` subject to
/// `a z = b` on the first `m_eq` rows and `a z ≤ b` on the others (dense,
/// row-major, `nz` columns).
pub(super) struct Data<'a> {
    pub nz: usize,
    pub p: &'a [f64],
    pub eq_a: &'a [f64],
    pub eq_b: &'a [f64],
    pub in_a: &'a [f64],
    pub in_b: &'a [f64],
}

/// Relative regularization `δ` of the factorization.
const DELTA: f64 = 1e-10;
/// Maximum number of refinement steps.
const REFINE_MAX: usize = 30;
/// Tolerance of the optimality checks (relative, on normalized data).
const CHECK_TOL: f64 = 1e-9;

/// Polishes the interior point solution (`z` primal, `s` cone slacks, `y`
/// duals, all in the standard form of `data`). Returns the polished `z`, or
/// `None` if no active set near the guess yields an optimal point.
///
/// The guess (a row is active when its dual exceeds its slack) can be off
/// where the multipliers are of the order of the regularization (`μ`
/// small): a side the solution touches then has a dual no larger than the
/// interior point's slack. So the guess is corrected as an active-set
/// method would: the most violated inactive row is added, else the active
/// row with the most negative multiplier dropped, until the point is
/// optimal (at most `2 m_in + 2` solves).
pub(super) fn polish(data: &Data<'_>, s: &[f64], y: &[f64]) -> Option<Vec<f64>> {
    let nz = data.nz;
    let m_eq = data.eq_b.len();
    let m_in = data.in_b.len();
    let in_row = |k: usize| &data.in_a[k * nz..(k + 1) * nz];
    let mut active: Vec<bool> = (0..m_in).map(|k| y[m_eq + k] > s[m_eq + k]).collect();
    for _ in 0..2 * m_in + 2 {
        let (z, lambda) = solve_on(data, &active)?;
        let lambda_norm = inf_norm(&lambda).max(1.0);
        // The most violated inactive row.
        let mut worst: Option<(usize, f64)> = None;
        for k in (0..m_in).filter(|&k| !active[k]) {
            let value: f64 = in_row(k).iter().zip(&z).map(|(a, z)| a * z).sum();
            let b = data.in_b[k];
            if value.is_nan() {
                return None;
            }
            let over = (value - b) / b.abs().max(1.0);
            if over > CHECK_TOL && worst.is_none_or(|(_, w)| over > w) {
                worst = Some((k, over));
            }
        }
        if let Some((k, _)) = worst {
            active[k] = true;
            continue;
        }
        // The active inequality row with the most negative multiplier.
        let mut negative: Option<(usize, f64)> = None;
        let on = (0..m_in).filter(|&k| active[k]);
        for (k, &l) in on.zip(&lambda[m_eq..]) {
            if l < -CHECK_TOL * lambda_norm && negative.is_none_or(|(_, n)| l < n) {
                negative = Some((k, l));
            }
        }
        match negative {
            Some((k, _)) => active[k] = false,
            None => return Some(z),
        }
    }
    None
}

/// The solution `(z, multipliers)` of the equality-constrained QP with the
/// equality rows and the `active` inequality rows held as equalities;
/// `None` if the factorization fails or the refined residual is not small.
fn solve_on(data: &Data<'_>, active: &[bool]) -> Option<(Vec<f64>, Vec<f64>)> {
    let nz = data.nz;
    let m_eq = data.eq_b.len();
    let m_in = data.in_b.len();
    let in_row = |k: usize| &data.in_a[k * nz..(k + 1) * nz];
    // Active rows: all equality rows, then the active inequality rows.
    let rows: Vec<(&[f64], f64)> = (0..m_eq)
        .map(|r| (&data.eq_a[r * nz..(r + 1) * nz], data.eq_b[r]))
        .chain(
            (0..m_in)
                .filter(|&k| active[k])
                .map(|k| (in_row(k), data.in_b[k])),
        )
        .collect();
    let n = nz + rows.len();
    let mut kkt = vec![0.0; n * n];
    let mut rhs = vec![0.0; n];
    for (j, &pj) in data.p.iter().enumerate() {
        kkt[j * n + j] = pj;
    }
    for (i, (a, b)) in rows.iter().enumerate() {
        for (j, &c) in a.iter().enumerate() {
            kkt[(nz + i) * n + j] = c;
            kkt[j * n + nz + i] = c;
        }
        rhs[nz + i] = *b;
    }
    let scale = kkt.iter().fold(1.0, |m: f64, v| m.max(v.abs()));
    let delta = DELTA * scale;
    let mut factor = kkt.clone();
    for j in 0..n {
        factor[j * n + j] += if j < nz { delta } else { -delta };
    }
    if !ldl_factor(&mut factor, n) {
        return None;
    }
    let mut v = rhs.clone();
    ldl_solve(&factor, n, &mut v);
    let mut res = residual(&kkt, n, &v, &rhs);
    // Stop on the size of the correction, not of the residual: near the
    // solution the residual is at the floor that rounding `v` to f64 leaves
    // (`ε |K| |v|`), which a remaining error in the directions only the
    // small regularization determines (`P ≈ μ`) matches in size, so a
    // residual that no longer falls does not mean the error no longer does.
    let mut last = f64::INFINITY;
    for _ in 0..REFINE_MAX {
        let mut d = res.clone();
        ldl_solve(&factor, n, &mut d);
        let size = inf_norm(&d);
        if size.is_nan() || size >= last {
            break;
        }
        last = size;
        for (v, d) in v.iter_mut().zip(&d) {
            *v += d;
        }
        res = residual(&kkt, n, &v, &rhs);
        if size <= f64::EPSILON * inf_norm(&v) {
            break;
        }
    }
    let norm = inf_norm(&res);
    let rhs_norm = inf_norm(&rhs).max(1.0);
    if norm.is_nan() || norm > CHECK_TOL * rhs_norm {
        return None;
    }
    let lambda = v.split_off(nz);
    Some((v, lambda))
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, c| m.max(c.abs()))
}

/// `rhs - K v` for the dense symmetric `n × n` matrix `k`.
fn residual(k: &[f64], n: usize, v: &[f64], rhs: &[f64]) -> Vec<f64> {
    // In twice the working precision (error-free sums and products,
    // Ogita, Rump and Oishi's Dot2), so that refinement is limited by the
    // factorization's convergence, not by the residual's rounding.
    (0..n)
        .map(|i| {
            let (mut s, mut c) = (rhs[i], 0.0);
            for (a, b) in k[i * n..(i + 1) * n].iter().zip(v) {
                let p = -a * b;
                let ep = (-a).mul_add(*b, -p);
                let t = s + p;
                let bb = t - s;
                let es = (s - (t - bb)) + (p - bb);
                s = t;
                c += es + ep;
            }
            s + c
        })
        .collect()
}

/// In-place dense `LDLᵀ` of the symmetric `n × n` matrix `k` (row-major, the
/// lower triangle is used): afterwards the strict lower triangle holds `L`,
/// the diagonal `D`. Returns `false` on a zero or non-finite pivot.
fn ldl_factor(k: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = k[j * n + j];
        for l in 0..j {
            d -= k[j * n + l] * k[j * n + l] * k[l * n + l];
        }
        if d == 0.0 || !d.is_finite() {
            return false;
        }
        k[j * n + j] = d;
        for i in j + 1..n {
            let mut v = k[i * n + j];
            for l in 0..j {
                v -= k[i * n + l] * k[j * n + l] * k[l * n + l];
            }
            k[i * n + j] = v / d;
        }
    }
    true
}

/// Solves `L D Lᵀ x = b` in place with the output of [`ldl_factor`].
fn ldl_solve(f: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut v = x[i];
        for l in 0..i {
            v -= f[i * n + l] * x[l];
        }
        x[i] = v;
    }
    for i in 0..n {
        x[i] /= f[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for l in i + 1..n {
            v -= f[l * n + i] * x[l];
        }
        x[i] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ldl_solves_a_quasi_definite_system() {
        // [2 0 1; 0 3 1; 1 1 -1]
        let k = vec![2.0, 0.0, 1.0, 0.0, 3.0, 1.0, 1.0, 1.0, -1.0];
        let mut f = k.clone();
        assert!(ldl_factor(&mut f, 3));
        let mut x = vec![1.0, 2.0, 3.0];
        ldl_solve(&f, 3, &mut x);
        let r = residual(&k, 3, &x, &[1.0, 2.0, 3.0]);
        assert!(inf_norm(&r) < 1e-14, "{r:?}");
    }

    /// `min ½ z²` subject to the one inequality row `c z ≤ b`.
    fn one_row(c: f64, b: f64) -> Data<'static> {
        Data {
            nz: 1,
            p: &[1.0],
            eq_a: &[],
            eq_b: &[],
            in_a: Box::leak(Box::new([c])),
            in_b: Box::leak(Box::new([b])),
        }
    }

    #[test]
    fn a_right_active_set_is_accepted() {
        // z ≥ 1 (as -z ≤ -1) is active at z = 1.
        assert_eq!(
            polish(&one_row(-1.0, -1.0), &[0.0], &[1.0]),
            Some(vec![1.0])
        );
        // z ≤ 1 is inactive at z = 0.
        assert_eq!(polish(&one_row(1.0, 1.0), &[1.0], &[0.0]), Some(vec![0.0]));
    }

    #[test]
    fn a_wrong_active_set_is_corrected() {
        // z ≤ 1 guessed active: z = 1 with a negative multiplier, so the
        // row is dropped and z = 0.
        assert_eq!(polish(&one_row(1.0, 1.0), &[0.0], &[1.0]), Some(vec![0.0]));
        // z ≥ 1 guessed inactive: z = 0 violates it, so it is added: z = 1.
        assert_eq!(
            polish(&one_row(-1.0, -1.0), &[1.0], &[0.0]),
            Some(vec![1.0])
        );
    }

    #[test]
    fn contradicting_rows_are_rejected() {
        // z ≤ -1 and -z ≤ -1 (z ≥ 1): no active set is optimal.
        let data = Data {
            nz: 1,
            p: &[1.0],
            eq_a: &[],
            eq_b: &[],
            in_a: &[1.0, -1.0],
            in_b: &[-1.0, -1.0],
        };
        assert_eq!(polish(&data, &[0.0, 0.0], &[0.0, 0.0]), None);
    }
}
