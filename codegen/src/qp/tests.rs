//! Tests of the task function approach QP against closed-form solutions.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::*;
use nalgebra::{DMatrix, DVector};

/// xorshift64* with values in [-1, 1).
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    fn vec(&mut self, len: usize) -> Vec<f64> {
        (0..len).map(|_| self.next()).collect()
    }

    /// In [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * 0.5 * (self.next() + 1.0)
    }
}

const HARD: Priority = Priority::Hard;

fn soft(weight: f64) -> Priority {
    Priority::Soft { weight }
}

fn rel_err(x: &[f64], y: &DVector<f64>) -> f64 {
    let diff: f64 = x
        .iter()
        .zip(y.iter())
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    diff / y.norm().max(1e-300)
}

fn matrix(rows: &[Vec<f64>], n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), n, |i, j| rows[i][j])
}

/// The hard-row residual |a·x - b| of every equality row, max.
fn max_eq_residual(problem: &Problem, x: &[f64]) -> f64 {
    (0..problem.num_rows())
        .filter_map(|i| problem.row(i))
        .filter(|r| r.priority == HARD && r.is_equality())
        .map(|r| (dot(r.a, x) - r.lower).abs())
        .fold(0.0, f64::max)
}

/// `min ½‖W^½(A_s x - b_s)‖² + ½ μ xᵀRx  s.t.  A_h x = b_h`, in closed form
/// by the null-space method: `x = x_p + N y` with `x_p` the minimum-norm
/// solution of the (row-equilibrated) hard rows and `N` a basis of their null
/// space (both by SVD), and `y` the least-squares solution of the stacked
/// system `[W^½ A_s; (μR)^½] (x_p + N y) ≈ [W^½ b_s; 0]` (by SVD, so that the
/// reference does not square the condition number).
fn kkt_reference(
    hard: &[(Vec<f64>, f64)],
    softs: &[(Vec<f64>, f64, f64)],
    reg: &[f64],
    mu: f64,
) -> DVector<f64> {
    let n = reg.len();
    let (xp, null) = if hard.is_empty() {
        (DVector::zeros(n), DMatrix::identity(n, n))
    } else {
        assert!(hard.len() <= n);
        // Pad to n × n so that the SVD has a full V.
        let mut ah = DMatrix::<f64>::zeros(n, n);
        let mut bh = DVector::<f64>::zeros(n);
        for (i, (a, b)) in hard.iter().enumerate() {
            let s = 1.0 / a.iter().fold(0.0f64, |m, c| m.max(c.abs()));
            for j in 0..n {
                ah[(i, j)] = s * a[j];
            }
            bh[i] = s * b;
        }
        let svd = ah.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let smax = svd.singular_values.max();
        let mut xp = DVector::<f64>::zeros(n);
        let mut null_cols = Vec::new();
        for k in 0..n {
            let sk = svd.singular_values[k];
            let vk = vt.row(k).transpose();
            if sk > 1e-12 * smax {
                xp += vk * (u.column(k).dot(&bh) / sk);
            } else {
                null_cols.push(vk);
            }
        }
        let null = if null_cols.is_empty() {
            DMatrix::zeros(n, 0)
        } else {
            DMatrix::from_columns(&null_cols)
        };
        (xp, null)
    };
    if null.ncols() == 0 {
        return xp;
    }
    let m = softs.len() + n;
    let mut stack = DMatrix::<f64>::zeros(m, n);
    let mut rhs = DVector::<f64>::zeros(m);
    for (i, (a, b, w)) in softs.iter().enumerate() {
        for j in 0..n {
            stack[(i, j)] = w.sqrt() * a[j];
        }
        rhs[i] = w.sqrt() * b;
    }
    for j in 0..n {
        stack[(softs.len() + j, j)] = (mu * reg[j]).sqrt();
    }
    let rhs = rhs - &stack * &xp;
    let y = (&stack * &null)
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .expect("reference least squares");
    xp + null * y
}

#[test]
fn square_hard_system() {
    let mut p = Problem::new(2);
    p.push_row(Row::equal("r0", &[1.0, 1.0], 3.0, HARD))
        .unwrap();
    p.push_row(Row::equal("r1", &[1.0, -1.0], 1.0, HARD))
        .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!(
        (s.x[0] - 2.0).abs() < 1e-10 && (s.x[1] - 1.0).abs() < 1e-10,
        "{:?}",
        s.x
    );
    assert_eq!(s.status, Status::Solved);
    assert_eq!(s.row_activity, vec![Activity::Equality; 2]);
    assert!(s.max_hard_violation < 1e-10);
}

#[test]
fn dependent_consistent_hard_rows_solve() {
    // The same row twice, and a third row that is a combination of the others.
    let mut p = Problem::new(3);
    p.push_row(Row::equal("a", &[1.0, 2.0, 0.0], 1.0, HARD))
        .unwrap();
    p.push_row(Row::equal("a again", &[1.0, 2.0, 0.0], 1.0, HARD))
        .unwrap();
    p.push_row(Row::equal("b", &[0.0, 1.0, -1.0], 0.5, HARD))
        .unwrap();
    p.push_row(Row::equal("a + b", &[1.0, 3.0, -1.0], 1.5, HARD))
        .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    let res = max_eq_residual(&p, &s.x);
    eprintln!(
        "dependent rows: residual {res:e}, {} iterations",
        s.iterations
    );
    assert!(res < 1e-9, "{res:e}");
    // Minimum-norm solution of the two independent rows.
    let a = matrix(&[vec![1.0, 2.0, 0.0], vec![0.0, 1.0, -1.0]], 3);
    let b = DVector::from_vec(vec![1.0, 0.5]);
    let x = a.transpose() * (&a * a.transpose()).lu().solve(&b).unwrap();
    let err = rel_err(&s.x, &x);
    eprintln!("dependent rows: min-norm rel err {err:e}");
    assert!(err < 1e-7, "{err:e}");
}

#[test]
fn underdetermined_gives_min_weighted_norm() {
    let mut worst = (0.0f64, 0.0f64);
    for seed in 0..20 {
        let mut rng = Rng::new(seed);
        let n = 3 + (seed as usize % 6);
        let m = 1 + (seed as usize % (n - 1));
        let reg: Vec<f64> = (0..n).map(|_| rng.range(0.01, 2.0)).collect();
        let mut p = Problem::new(n);
        for (j, &r) in reg.iter().enumerate() {
            p.set_reg_weight(j, r).unwrap();
        }
        let rows: Vec<Vec<f64>> = (0..m).map(|_| rng.vec(n)).collect();
        let b = rng.vec(m);
        for (i, a) in rows.iter().enumerate() {
            p.push_row(Row::equal(&format!("r{i}"), a, b[i], HARD))
                .unwrap();
        }
        let s = solve(&p, &Options::default()).unwrap();
        // x = R⁻¹Aᵀ(AR⁻¹Aᵀ)⁻¹b
        let a = matrix(&rows, n);
        let rinv = DMatrix::from_diagonal(&DVector::from_iterator(n, reg.iter().map(|r| 1.0 / r)));
        let bv = DVector::from_vec(b);
        let lam = (&a * &rinv * a.transpose()).lu().solve(&bv).unwrap();
        let x = &rinv * a.transpose() * lam;
        let err = rel_err(&s.x, &x);
        let res = max_eq_residual(&p, &s.x);
        worst = (worst.0.max(err), worst.1.max(res));
        assert!(err < 1e-7, "seed {seed}: rel err {err:e}");
        assert!(res < 1e-9, "seed {seed}: residual {res:e}");
    }
    eprintln!(
        "min-norm: worst rel err {:e}, worst hard residual {:e}",
        worst.0, worst.1
    );
}

#[test]
fn cheap_virtual_state_takes_the_motion() {
    // x_q + x_v = 1 with r = [1, 0.01]: x = R⁻¹a/(aᵀR⁻¹a) = [1, 100]/101.
    let mut p = Problem::new(2);
    p.set_reg_weight(1, 0.01).unwrap();
    p.push_row(Row::equal("g", &[1.0, 1.0], 1.0, HARD)).unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!((s.x[0] - 1.0 / 101.0).abs() < 1e-10, "{:?}", s.x);
    assert!((s.x[1] - 100.0 / 101.0).abs() < 1e-10, "{:?}", s.x);
}

#[test]
fn soft_rows_match_weighted_least_squares() {
    for polish in [true, false] {
        let mut worst = 0.0f64;
        for seed in 0..20 {
            let mut rng = Rng::new(100 + seed);
            let n = 2 + (seed as usize % 6);
            // Over- and underdetermined both.
            let m = 1 + (seed as usize * 7 % (2 * n));
            let mu = if seed % 2 == 0 { 1e-5 } else { 1e-2 };
            let reg: Vec<f64> = (0..n).map(|_| rng.range(0.01, 2.0)).collect();
            let mut p = Problem::new(n);
            for (j, &r) in reg.iter().enumerate() {
                p.set_reg_weight(j, r).unwrap();
            }
            let softs: Vec<(Vec<f64>, f64, f64)> = (0..m)
                .map(|_| (rng.vec(n), rng.next() * 3.0, rng.range(0.1, 10.0)))
                .collect();
            for (i, (a, b, w)) in softs.iter().enumerate() {
                p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(*w)))
                    .unwrap();
            }
            let opts = Options {
                regularization: mu,
                polish,
                ..Options::default()
            };
            let s = solve(&p, &opts).unwrap();
            assert_eq!(s.polished, polish);
            let x = kkt_reference(&[], &softs, &reg, mu);
            let err = rel_err(&s.x, &x);
            worst = worst.max(err);
            assert!(err < 1e-7, "seed {seed} (n {n}, m {m}): rel err {err:e}");
            // Violations are the slacks a·x - b.
            for (i, (a, b, _)) in softs.iter().enumerate() {
                let v = dot(a, &s.x) - b;
                assert!((s.violations[i] - v).abs() < 1e-12);
            }
        }
        eprintln!("weighted least squares (polish {polish}): worst rel err {worst:e}");
    }
}

/// Hard equality rows `(a, b)`.
type HardRows = Vec<(Vec<f64>, f64)>;
/// Soft equality rows `(a, b, w)`.
type SoftRows = Vec<(Vec<f64>, f64, f64)>;

/// A random problem with hard and soft equality rows (interleaved).
fn random_mixed(seed: u64) -> (Problem, HardRows, SoftRows) {
    let mut rng = Rng::new(200 + seed);
    let n = 3 + (seed as usize % 6);
    let mh = 1 + (seed as usize % (n - 1));
    let ms = 1 + (seed as usize * 5 % (2 * n));
    let reg: Vec<f64> = (0..n).map(|_| rng.range(0.01, 2.0)).collect();
    let hard: Vec<(Vec<f64>, f64)> = (0..mh).map(|_| (rng.vec(n), rng.next())).collect();
    let softs: Vec<(Vec<f64>, f64, f64)> = (0..ms)
        .map(|_| (rng.vec(n), rng.next() * 3.0, rng.range(0.1, 10.0)))
        .collect();
    let mut p = Problem::new(n);
    for (j, &r) in reg.iter().enumerate() {
        p.set_reg_weight(j, r).unwrap();
    }
    for i in 0..mh.max(ms) {
        if let Some((a, b)) = hard.get(i) {
            p.push_row(Row::equal(&format!("h{i}"), a, *b, HARD))
                .unwrap();
        }
        if let Some((a, b, w)) = softs.get(i) {
            p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(*w)))
                .unwrap();
        }
    }
    (p, hard, softs)
}

#[test]
fn mixed_hard_and_soft_match_null_space_solution() {
    for polish in [true, false] {
        let mut worst = (0.0f64, 0.0f64);
        for seed in 0..20 {
            let (p, hard, softs) = random_mixed(seed);
            let reg: Vec<f64> = (0..p.n()).map(|j| p.reg_weight(j).unwrap()).collect();
            let opts = Options {
                polish,
                ..Options::default()
            };
            let s = solve(&p, &opts).unwrap();
            let x = kkt_reference(&hard, &softs, &reg, 1e-5);
            let err = rel_err(&s.x, &x);
            let res = max_eq_residual(&p, &s.x);
            worst = (worst.0.max(err), worst.1.max(res));
            assert!(err < 1e-7, "seed {seed}: rel err {err:e}");
            assert!(res < 1e-9, "seed {seed}: hard residual {res:e}");
        }
        eprintln!(
            "mixed (polish {polish}): worst rel err {:e}, worst hard residual {:e}",
            worst.0, worst.1
        );
    }
}

#[test]
fn random_inequality_problems_match_their_active_set() {
    // Hard and soft equality rows, hard inequality rows and box bounds; the
    // soft targets are pushed out so that several sides become active. The
    // solution must be feasible, and equal the closed-form solution of the
    // problem with the reported active sides turned into hard equalities.
    let mut worst = (0.0f64, 0.0f64, 0usize, 0.0f64);
    for seed in 0..30 {
        let mut rng = Rng::new(500 + seed);
        let n = 6;
        let mut p = Problem::new(n);
        for j in 0..n {
            p.set_bounds(j, -0.5, 0.5).unwrap();
        }
        let hard: Vec<(Vec<f64>, f64)> = (0..2).map(|_| (rng.vec(n), 0.2 * rng.next())).collect();
        let softs: Vec<(Vec<f64>, f64, f64)> = (0..4)
            .map(|_| (rng.vec(n), 3.0 * rng.next(), rng.range(0.5, 2.0)))
            .collect();
        let ineq: Vec<(Vec<f64>, f64)> = (0..2).map(|_| (rng.vec(n), 0.3)).collect();
        for (i, (a, b)) in hard.iter().enumerate() {
            p.push_row(Row::equal(&format!("h{i}"), a, *b, HARD))
                .unwrap();
        }
        for (i, (a, b, w)) in softs.iter().enumerate() {
            p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(*w)))
                .unwrap();
        }
        for (i, (a, hi)) in ineq.iter().enumerate() {
            p.push_row(Row::at_most(&format!("i{i}"), a, *hi, HARD))
                .unwrap();
        }
        let s = solve(&p, &Options::default()).unwrap();
        assert!(s.polished, "seed {seed}");
        let mut eqs = hard.clone();
        for (i, (a, hi)) in ineq.iter().enumerate() {
            assert!(s.row_values[6 + i] <= hi + 1e-9, "seed {seed}");
            if s.row_activity[6 + i] == Activity::AtUpper {
                eqs.push((a.clone(), *hi));
            }
        }
        for j in 0..n {
            assert!(s.x[j].abs() <= 0.5 + 1e-9, "seed {seed}");
            match s.bound_activity[j] {
                Activity::AtUpper => eqs.push((unit(n, j), 0.5)),
                Activity::AtLower => eqs.push((unit(n, j), -0.5)),
                _ => {}
            }
        }
        let x = kkt_reference(&eqs, &softs, &[1.0; 6], 1e-5);
        let err = rel_err(&s.x, &x);
        let res = max_eq_residual(&p, &s.x);
        worst = (
            worst.0.max(err),
            worst.1.max(res),
            worst.2 + eqs.len() - 2,
            worst.3,
        );
        assert!(err < 1e-7, "seed {seed}: rel err {err:e}");
        assert!(res < 1e-9, "seed {seed}: hard residual {res:e}");
        // Without polishing, the interior point solution is close to it.
        let ipm = solve(
            &p,
            &Options {
                polish: false,
                ..Options::default()
            },
        )
        .unwrap();
        let ipm_err = rel_err(&ipm.x, &x);
        worst.3 = worst.3.max(ipm_err);
        assert!(
            ipm_err < 1e-5,
            "seed {seed}: interior point rel err {ipm_err:e}"
        );
    }
    eprintln!(
        "inequalities: worst rel err {:e}, worst hard residual {:e}, {} active sides in all; \
         without polish: worst rel err {:e}",
        worst.0, worst.1, worst.2, worst.3
    );
}

#[test]
fn active_bound_is_respected_and_reported() {
    // Soft targets x0 = 2, x1 = -3, x2 = 0.5 with |x_j| ≤ 1.
    let mut p = Problem::new(3);
    for j in 0..3 {
        p.set_bounds(j, -1.0, 1.0).unwrap();
    }
    let targets = [2.0, -3.0, 0.5];
    for (j, t) in targets.iter().enumerate() {
        let a = unit(3, j);
        p.push_row(Row::equal(&format!("t{j}"), &a, *t, soft(1.0)))
            .unwrap();
    }
    let s = solve(&p, &Options::default()).unwrap();
    eprintln!("active bounds: x = {:?}", s.x);
    for &xj in &s.x {
        assert!(xj.abs() <= 1.0 + 1e-9, "{:?}", s.x);
    }
    assert!((s.x[0] - 1.0).abs() < 1e-9 && (s.x[1] + 1.0).abs() < 1e-9);
    let mu = 1e-5;
    assert!((s.x[2] - 0.5 / (1.0 + mu)).abs() < 1e-9);
    assert_eq!(
        s.bound_activity,
        vec![Activity::AtUpper, Activity::AtLower, Activity::Inactive]
    );
    // The soft rows are at their (only) side: equality.
    assert!((s.violations[0] - (s.x[0] - 2.0)).abs() < 1e-15);
}

#[test]
fn inactive_inequality_changes_nothing() {
    for seed in 0..10 {
        let mut rng = Rng::new(300 + seed);
        let n = 4;
        let mut p = Problem::new(n);
        let rows: Vec<(Vec<f64>, f64)> = (0..2).map(|_| (rng.vec(n), rng.next())).collect();
        let softs: Vec<(Vec<f64>, f64)> = (0..3).map(|_| (rng.vec(n), rng.next())).collect();
        for (i, (a, b)) in rows.iter().enumerate() {
            p.push_row(Row::equal(&format!("h{i}"), a, *b, HARD))
                .unwrap();
        }
        for (i, (a, b)) in softs.iter().enumerate() {
            p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(1.0)))
                .unwrap();
        }
        let base = solve(&p, &Options::default()).unwrap();
        let a = rng.vec(n);
        let v = dot(&a, &base.x);
        p.push_row(Row::at_most("inactive upper", &a, v + 1.0, HARD))
            .unwrap();
        p.push_row(Row::between("inactive range", &a, v - 2.0, v + 0.5, HARD))
            .unwrap();
        p.push_row(Row::at_least("inactive soft", &a, v - 1.0, soft(5.0)))
            .unwrap();
        p.set_bounds(0, base.x[0] - 1.0, base.x[0] + 1.0).unwrap();
        let with = solve(&p, &Options::default()).unwrap();
        let diff = base
            .x
            .iter()
            .zip(&with.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-9, "seed {seed}: {diff:e}");
        assert_eq!(&with.row_activity[5..], &[Activity::Inactive; 3]);
        assert_eq!(with.bound_activity[0], Activity::Inactive);
    }
}

#[test]
fn active_inequality_row_acts_as_equality() {
    // Soft targets x = (2, 2) with the hard row x0 + x1 ≤ 1: the solution is
    // that of the equality-constrained problem.
    let mut p = Problem::new(2);
    p.push_row(Row::equal("t0", &[1.0, 0.0], 2.0, soft(1.0)))
        .unwrap();
    p.push_row(Row::equal("t1", &[0.0, 1.0], 2.0, soft(3.0)))
        .unwrap();
    p.push_row(Row::at_most("limit", &[1.0, 1.0], 1.0, HARD))
        .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    let x = kkt_reference(
        &[(vec![1.0, 1.0], 1.0)],
        &[(vec![1.0, 0.0], 2.0, 1.0), (vec![0.0, 1.0], 2.0, 3.0)],
        &[1.0, 1.0],
        1e-5,
    );
    let err = rel_err(&s.x, &x);
    eprintln!(
        "active inequality: rel err {err:e}, violation {:e}",
        s.violations[2]
    );
    assert!(err < 1e-7, "{err:e}");
    assert!(s.row_values[2] <= 1.0 + 1e-9);
    assert_eq!(s.row_activity[2], Activity::AtUpper);
    // Lower-side activity of a two-sided row.
    let mut p = Problem::new(1);
    p.push_row(Row::equal("t", &[1.0], -5.0, soft(1.0)))
        .unwrap();
    p.push_row(Row::between("range", &[2.0], -1.0, 3.0, HARD))
        .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!((s.x[0] + 0.5).abs() < 1e-9, "{:?}", s.x);
    assert_eq!(s.row_activity[1], Activity::AtLower);
}

#[test]
fn soft_inequality_row_penalizes_only_outside() {
    // Hard x0 = 3 and soft x0 ≤ 1 (weight 2): the soft row is violated by 2.
    let mut p = Problem::new(2);
    p.push_row(Row::equal("pin", &[1.0, 0.0], 3.0, HARD))
        .unwrap();
    p.push_row(Row::at_most("soft limit", &[1.0, 0.0], 1.0, soft(2.0)))
        .unwrap();
    // Soft 0 ≤ x0 + x1 ≤ 10, satisfiable with x1 = 0: no effect.
    p.push_row(Row::between(
        "soft range",
        &[1.0, 1.0],
        0.0,
        10.0,
        soft(2.0),
    ))
    .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!(
        (s.x[0] - 3.0).abs() < 1e-9 && s.x[1].abs() < 1e-9,
        "{:?}",
        s.x
    );
    assert!((s.violations[1] - 2.0).abs() < 1e-9);
    assert_eq!(s.violations[2], 0.0);
    assert_eq!(s.row_activity[1], Activity::AtUpper);
    assert_eq!(s.row_activity[2], Activity::Inactive);
    let expected = 0.5 * 2.0 * 4.0 + 0.5 * 1e-5 * 9.0;
    assert!((s.objective - expected).abs() < 1e-9, "{}", s.objective);
}

#[test]
fn fixed_bound_is_an_equality() {
    let mut p = Problem::new(2);
    p.set_bounds(0, 0.25, 0.25).unwrap();
    p.push_row(Row::equal("sum", &[1.0, 1.0], 1.0, HARD))
        .unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!((s.x[0] - 0.25).abs() < 1e-10 && (s.x[1] - 0.75).abs() < 1e-10);
    assert_eq!(s.bound_activity[0], Activity::Equality);
    assert_eq!(s.bound_activity[1], Activity::Inactive);
}

#[test]
fn wildly_different_row_scales() {
    // Rows in newtons (coefficients ~1e3, targets ~10) next to rows in
    // metres (coefficients ~1e-3, targets ~1e-3), hard and soft.
    for equilibrate in [true, false] {
        let mut worst = (0.0f64, 0.0f64);
        for seed in 0..20 {
            let mut rng = Rng::new(400 + seed);
            let n = 6;
            let big = |rng: &mut Rng| rng.vec(n).iter().map(|c| 1e3 * c).collect::<Vec<_>>();
            let small = |rng: &mut Rng| rng.vec(n).iter().map(|c| 1e-3 * c).collect::<Vec<_>>();
            let hard = vec![
                (big(&mut rng), 10.0 * rng.next()),
                (small(&mut rng), 1e-3 * rng.next()),
                (small(&mut rng), 1e-3 * rng.next()),
            ];
            // Soft rows weighted the way a user normalizes units: weights of
            // 1e-6 on newton rows, 1e6 on metre rows.
            let softs = vec![
                (big(&mut rng), 10.0 * rng.next(), 1e-6),
                (small(&mut rng), 1e-3 * rng.next(), 1e6),
                (rng.vec(n), rng.next(), 1.0),
            ];
            let mut p = Problem::new(n);
            for (i, (a, b)) in hard.iter().enumerate() {
                p.push_row(Row::equal(&format!("h{i}"), a, *b, HARD))
                    .unwrap();
            }
            for (i, (a, b, w)) in softs.iter().enumerate() {
                p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(*w)))
                    .unwrap();
            }
            let opts = Options {
                equilibrate_rows: equilibrate,
                ..Options::default()
            };
            let s = match solve(&p, &opts) {
                Ok(s) => s,
                Err(e) if !equilibrate => {
                    eprintln!("without row equilibration, seed {seed}: {e}");
                    continue;
                }
                Err(e) => panic!("seed {seed}: {e}"),
            };
            let x = kkt_reference(&hard, &softs, &[1.0; 6], 1e-5);
            let err = rel_err(&s.x, &x);
            let xn = s.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let res = hard
                .iter()
                .map(|(a, b)| (dot(a, &s.x) - b).abs() / (inf_norm(a) * xn + b.abs()))
                .fold(0.0, f64::max);
            worst = (worst.0.max(err), worst.1.max(res));
            if equilibrate {
                assert!(res < 1e-9, "seed {seed}: scaled residual {res:e}");
                assert!(err < 1e-7, "seed {seed}: rel err {err:e}");
            }
        }
        eprintln!(
            "scales (equilibrate_rows {equilibrate}): worst rel err {:e}, worst scaled hard residual {:e}",
            worst.0, worst.1
        );
    }
}

#[test]
fn non_finite_data_names_the_row() {
    let base = || {
        let mut p = Problem::new(2);
        p.push_row(Row::equal("fine", &[1.0, 0.0], 1.0, HARD))
            .unwrap();
        p
    };
    let opts = Options::default();
    let nonfinite = |p: &Problem| match solve(p, &opts) {
        Err(QpError::NonFinite { row, what }) => (row, what),
        other => panic!("{other:?}"),
    };

    let mut p = base();
    p.push_row(Row::equal("nan row", &[1.0, f64::NAN], 0.0, HARD))
        .unwrap();
    assert_eq!(nonfinite(&p), ("nan row".into(), "coefficient 1".into()));

    let mut p = base();
    p.push_row(Row::equal("inf coeff", &[f64::INFINITY, 0.0], 0.0, HARD))
        .unwrap();
    assert_eq!(nonfinite(&p).0, "inf coeff");

    let mut p = base();
    p.push_row(Row::equal("w", &[1.0, 1.0], 0.0, soft(f64::INFINITY)))
        .unwrap();
    assert_eq!(nonfinite(&p), ("w".into(), "weight".into()));

    let mut p = base();
    p.push_row(Row::equal("nan target", &[1.0, 1.0], f64::NAN, HARD))
        .unwrap();
    assert_eq!(nonfinite(&p).0, "nan target");

    let mut p = base();
    p.push_row(Row::at_least(
        "lower +inf",
        &[1.0, 1.0],
        f64::INFINITY,
        HARD,
    ))
    .unwrap();
    assert_eq!(nonfinite(&p), ("lower +inf".into(), "lower side".into()));

    let mut p = base();
    p.set_unknown_name(1, "q2").unwrap();
    p.set_bounds(1, f64::NAN, 1.0).unwrap();
    assert_eq!(nonfinite(&p), ("bounds of q2".into(), "lower side".into()));

    let mut p = base();
    p.set_reg_weight(0, f64::NAN).unwrap();
    assert_eq!(nonfinite(&p).0, "regularization weight of x[0]");

    let p = base();
    let bad = Options {
        regularization: f64::NAN,
        ..Options::default()
    };
    assert!(matches!(solve(&p, &bad), Err(QpError::NonFinite { .. })));
}

#[test]
fn invalid_weights_and_options() {
    let mut p = Problem::new(1);
    p.push_row(Row::equal("zero weight", &[1.0], 1.0, soft(0.0)))
        .unwrap();
    assert_eq!(
        solve(&p, &Options::default()),
        Err(QpError::InvalidWeight {
            row: "zero weight".into(),
            weight: 0.0
        })
    );
    let mut p = Problem::new(1);
    p.set_reg_weight(0, -1.0).unwrap();
    assert!(matches!(
        solve(&p, &Options::default()),
        Err(QpError::InvalidWeight { row, .. }) if row == "regularization weight of x[0]"
    ));
    let p = Problem::new(1);
    let bad = Options {
        eps_abs: 0.0,
        ..Options::default()
    };
    assert!(matches!(
        solve(&p, &bad),
        Err(QpError::InvalidOption {
            option: "eps_abs",
            ..
        })
    ));
}

#[test]
fn dimension_mismatch() {
    let mut p = Problem::new(3);
    assert_eq!(
        p.push_row(Row::equal("short", &[1.0, 2.0], 0.0, HARD)),
        Err(QpError::DimensionMismatch {
            what: "short".into(),
            expected: 3,
            got: 2
        })
    );
    assert!(matches!(
        p.set_bounds(3, 0.0, 1.0),
        Err(QpError::DimensionMismatch { .. })
    ));
    assert!(p.set_reg_weight(7, 1.0).is_err());
    assert!(p.set_unknown_name(3, "q").is_err());
    assert_eq!(p.num_rows(), 0);
}

fn infeasible_rows(p: &Problem) -> Vec<String> {
    match solve(p, &Options::default()) {
        Err(QpError::Infeasible { rows }) => rows,
        other => panic!("expected infeasible, got {other:?}"),
    }
}

#[test]
fn contradicting_hard_rows_are_named() {
    let mut p = Problem::new(3);
    p.push_row(Row::equal("x0 = 1", &[1.0, 0.0, 0.0], 1.0, HARD))
        .unwrap();
    p.push_row(Row::equal("unrelated", &[0.0, 1.0, 1.0], 4.0, HARD))
        .unwrap();
    p.push_row(Row::equal("shares x0", &[1.0, 1.0, 0.0], 3.0, HARD))
        .unwrap();
    p.push_row(Row::equal("x0 = 2", &[1.0, 0.0, 0.0], 2.0, HARD))
        .unwrap();
    p.push_row(Row::equal("soft", &[1.0, 1.0, 1.0], 7.0, soft(1.0)))
        .unwrap();
    let rows = infeasible_rows(&p);
    eprintln!("contradicting rows: {rows:?}");
    let mut sorted = rows.clone();
    sorted.sort();
    assert_eq!(sorted, vec!["x0 = 1".to_string(), "x0 = 2".to_string()]);
    let msg = QpError::Infeasible { rows }.to_string();
    assert!(msg.contains("x0 = 1") && msg.contains("x0 = 2"), "{msg}");
}

#[test]
fn tiny_conflicts() {
    // A conflict of 1e-7 (below `infeasibility_tol`, above clarabel's
    // tolerances) is still infeasible, and both rows are named.
    let mut p = Problem::new(2);
    p.push_row(Row::equal("a", &[1.0, 0.0], 1.0, HARD)).unwrap();
    p.push_row(Row::equal("b", &[1.0, 0.0], 1.0 + 1e-7, HARD))
        .unwrap();
    p.push_row(Row::equal("c", &[0.0, 1.0], 1.0, HARD)).unwrap();
    let mut rows = infeasible_rows(&p);
    rows.sort();
    assert_eq!(rows, vec!["a".to_string(), "b".to_string()]);
    // A conflict of 1e-13 is rounding: solved, with the rows split evenly.
    let mut p = Problem::new(1);
    p.push_row(Row::equal("a", &[1.0], 1.0, HARD)).unwrap();
    p.push_row(Row::equal("b", &[1.0], 1.0 + 1e-13, HARD))
        .unwrap();
    match solve(&p, &Options::default()) {
        Ok(s) => assert!(s.max_hard_violation < 1e-12, "{s:?}"),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn hard_row_against_bound_is_named() {
    let mut p = Problem::new(2);
    p.set_unknown_name(0, "q1").unwrap();
    p.set_bounds(0, -1.0, 1.0).unwrap();
    p.set_bounds(1, -1.0, 1.0).unwrap();
    p.push_row(Row::equal("q1 = 2", &[1.0, 0.0], 2.0, HARD))
        .unwrap();
    p.push_row(Row::equal("free", &[0.0, 1.0], 0.5, HARD))
        .unwrap();
    let mut rows = infeasible_rows(&p);
    eprintln!("row vs bound: {rows:?}");
    rows.sort();
    assert_eq!(rows, vec!["bounds of q1".to_string(), "q1 = 2".to_string()]);
}

#[test]
fn conflicting_inequalities_are_named() {
    // x0 + x1 ≥ 3 with x0, x1 ≤ 1; x2 = 5 is unrelated.
    let mut p = Problem::new(3);
    p.set_bounds(0, f64::NEG_INFINITY, 1.0).unwrap();
    p.set_bounds(1, 0.0, 1.0).unwrap();
    p.set_bounds(2, -10.0, 10.0).unwrap();
    p.push_row(Row::at_least("reach", &[1.0, 1.0, 0.0], 3.0, HARD))
        .unwrap();
    p.push_row(Row::equal("x2", &[0.0, 0.0, 1.0], 5.0, HARD))
        .unwrap();
    let mut rows = infeasible_rows(&p);
    eprintln!("inequalities: {rows:?}");
    rows.sort();
    assert_eq!(rows, vec!["bounds of x[0]", "bounds of x[1]", "reach"]);
}

#[test]
fn zero_rows() {
    // A zero soft row only costs its target; a zero hard row with a nonzero
    // target is infeasible, with a zero target harmless.
    let mut p = Problem::new(2);
    p.push_row(Row::equal("zero soft", &[0.0, 0.0], 2.0, soft(1.0)))
        .unwrap();
    p.push_row(Row::equal("zero hard ok", &[0.0, 0.0], 0.0, HARD))
        .unwrap();
    p.push_row(Row::equal("x", &[1.0, 1.0], 1.0, HARD)).unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    assert!((s.x[0] - 0.5).abs() < 1e-12 && (s.violations[0] + 2.0).abs() < 1e-12);
    p.push_row(Row::equal("zero hard", &[0.0, 0.0], 1.0, HARD))
        .unwrap();
    assert_eq!(infeasible_rows(&p), vec!["zero hard".to_string()]);
}

#[test]
fn empty_interval_is_infeasible() {
    let mut p = Problem::new(1);
    p.push_row(Row::between("backwards", &[1.0], 2.0, 1.0, soft(1.0)))
        .unwrap();
    assert_eq!(infeasible_rows(&p), vec!["backwards".to_string()]);
    let mut p = Problem::new(1);
    p.set_bounds(0, 1.0, 0.0).unwrap();
    assert_eq!(infeasible_rows(&p), vec!["bounds of x[0]".to_string()]);
}

#[test]
fn no_rows_gives_zero_and_reuse_is_consistent() {
    let mut p = Problem::new(3);
    let s = solve(&p, &Options::default()).unwrap();
    assert_eq!(s.x, vec![0.0; 3]);
    assert_eq!(s.iterations, 0);
    // Fill, solve, clear, refill: the same answer.
    let fill = |p: &mut Problem| {
        p.push_row(Row::equal("a", &[1.0, 2.0, 3.0], 1.0, HARD))
            .unwrap();
        p.push_row(Row::equal("b", &[0.0, 1.0, 0.0], 2.0, soft(2.0)))
            .unwrap();
    };
    fill(&mut p);
    let first = solve(&p, &Options::default()).unwrap();
    p.clear();
    assert_eq!(p.num_rows(), 0);
    fill(&mut p);
    assert_eq!(p.row(1).unwrap().name, "b");
    assert_eq!(p.row(0).unwrap().a, &[1.0, 2.0, 3.0]);
    assert!(p.row(2).is_none());
    let second = solve(&p, &Options::default()).unwrap();
    assert_eq!(first, second);
    // A row without finite sides has no effect.
    p.push_row(Row::between(
        "free",
        &[5.0, 5.0, 5.0],
        f64::NEG_INFINITY,
        f64::INFINITY,
        HARD,
    ))
    .unwrap();
    let third = solve(&p, &Options::default()).unwrap();
    assert_eq!(first.x, third.x);
    assert_eq!(third.row_activity[2], Activity::Inactive);
}

#[test]
fn iteration_limit_is_a_solver_failure() {
    let mut p = Problem::new(2);
    p.set_bounds(0, -1.0, 1.0).unwrap();
    p.push_row(Row::equal("t", &[1.0, 1.0], 5.0, soft(1.0)))
        .unwrap();
    let opts = Options {
        max_iter: 1,
        ..Options::default()
    };
    assert!(matches!(
        solve(&p, &opts),
        Err(QpError::SolverFailed { .. })
    ));
}

#[test]
fn typical_tick_size() {
    // The paper's combined controller/estimator: 10 unknowns, 9 hard rows,
    // plus 3 soft rows and position-derived velocity bounds on 6 joints.
    let mut rng = Rng::new(900);
    let n = 10;
    let mut p = Problem::new(n);
    p.set_reg_weight(6, 0.01).unwrap();
    let rows: Vec<(Vec<f64>, f64)> = (0..9).map(|_| (rng.vec(n), rng.next())).collect();
    let softs: Vec<(Vec<f64>, f64)> = (0..3).map(|_| (rng.vec(n), rng.next())).collect();
    let solve_tick = |p: &mut Problem| {
        p.clear();
        for (i, (a, b)) in rows.iter().enumerate() {
            p.push_row(Row::equal(&format!("g{i}"), a, *b, HARD))
                .unwrap();
        }
        for (i, (a, b)) in softs.iter().enumerate() {
            p.push_row(Row::equal(&format!("s{i}"), a, *b, soft(0.1)))
                .unwrap();
        }
        for j in 0..6 {
            p.set_bounds(j, -3.0, 3.0).unwrap();
        }
        solve(p, &Options::default()).unwrap()
    };
    let first = solve_tick(&mut p);
    assert!(first.max_hard_violation < 1e-9);
    let reps = 200;
    let start = std::time::Instant::now();
    for _ in 0..reps {
        let s = solve_tick(&mut p);
        assert_eq!(s.x, first.x);
    }
    eprintln!(
        "typical tick: {:.1} us per solve, {} iterations, polished {}",
        start.elapsed().as_secs_f64() * 1e6 / reps as f64,
        first.iterations,
        first.polished
    );
}
