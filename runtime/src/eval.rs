//! Small helpers that generated `evaluate` and `check` bodies call: one
//! tested copy here instead of one per generated module. Each is `#[inline]`
//! (they are called across the crate boundary on every tick), allocation-free
//! and panic-free.

use crate::error::{Error, Side};
use crate::real::Real;
use crate::solver::Problem;

/// `d` wrapped into `[-pi, pi)`: the wrap-around of the task language's
/// `angle_diff(a, b)` (generated as `wrap_angle(a - b)`).
///
/// ```
/// use tfa_runtime::eval::wrap_angle;
/// let d = wrap_angle(3.0 * core::f64::consts::PI / 2.0);
/// assert!((d + core::f64::consts::FRAC_PI_2).abs() < 1e-15);
/// ```
#[inline]
#[must_use]
pub fn wrap_angle<T: Real>(d: T) -> T {
    d - T::TAU * ((d + T::PI) / T::TAU).floor()
}

/// The first row of `p` that cannot be solved as posed: a non-finite
/// coefficient, soft weight or error (`errors`, one per row), a NaN side,
/// a lower side of `+inf` or an upper side of `-inf`.
///
/// ```
/// use tfa_runtime::eval::first_bad_row;
/// use tfa_runtime::solver::Problem;
/// let mut p = Problem::<2, 3>::new();
/// assert_eq!(first_bad_row(&p, &[0.0; 3]), None);
/// p.a[1][0] = f64::NAN;
/// assert_eq!(first_bad_row(&p, &[0.0; 3]), Some(1));
/// ```
#[inline]
#[must_use]
pub fn first_bad_row<T: Real, const N: usize, const M: usize>(
    p: &Problem<N, M, T>,
    errors: &[T; M],
) -> Option<usize> {
    (0..M).find(|&i| {
        p.a[i].iter().any(|v| !v.is_finite())
            || p.row_lower[i].is_nan()
            || p.row_lower[i] == T::INFINITY
            || p.row_upper[i].is_nan()
            || p.row_upper[i] == T::NEG_INFINITY
            || !p.weight[i].is_finite()
            || !errors[i].is_finite()
    })
}

/// `Err(NonFiniteRow)` naming the first row of `p` that
/// [`first_bad_row`] refuses, or of `extra` (further coefficients per row,
/// such as `J_y,xu`) that is not finite.
///
/// # Errors
/// [`Error::NonFiniteRow`] on `side`.
#[inline]
pub fn check_rows<T: Real, const N: usize, const M: usize, const K: usize>(
    side: Side,
    p: &Problem<N, M, T>,
    errors: &[T; M],
    extra: &[[T; K]; M],
) -> Result<(), Error> {
    let bad = first_bad_row(p, errors)
        .or_else(|| extra.iter().position(|r| r.iter().any(|v| !v.is_finite())));
    match bad {
        Some(row) => Err(Error::NonFiniteRow { side, row }),
        None => Ok(()),
    }
}

/// `Ok` if `value` (a gain or soft weight computed from parameters) is
/// positive and finite, else [`Error::InvalidParam`] with `index` (into
/// `PARAM_NAMES`) and `check` (into `PARAM_CHECK_NAMES`).
///
/// # Errors
/// As above.
///
/// ```
/// use tfa_runtime::eval::positive;
/// use tfa_runtime::Error;
/// assert_eq!(positive(2.0, 0, 0), Ok(()));
/// assert_eq!(positive(0.0, 3, 1), Err(Error::InvalidParam { index: 3, check: 1 }));
/// assert!(positive(f64::NAN, 0, 0).is_err());
/// ```
#[inline]
pub fn positive<T: Real>(value: T, index: usize, check: usize) -> Result<(), Error> {
    if value > T::ZERO && value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidParam { index, check })
    }
}

/// Whether every value is finite, without a test and branch per value:
/// `0·v` is `±0` for a finite `v` and NaN for an infinite or NaN one, and
/// a sum with a NaN term is NaN (four running sums, so the additions need
/// not wait for each other; the compiler vectorizes them). Where `T` is
/// computed in software ([`Real::SOFT_FLOAT`]), the values' exponent bits
/// are tested instead, an integer operation each.
///
/// ```
/// use tfa_runtime::eval::all_finite;
/// assert!(all_finite(&[1.0, -0.0, f64::MAX, f64::MIN_POSITIVE / 2.0, 3.0]));
/// assert!(!all_finite(&[1.0, 2.0, f64::INFINITY]));
/// assert!(!all_finite(&[f64::NAN]));
/// assert!(all_finite::<f64, 0>(&[]));
/// ```
#[inline(always)]
#[must_use]
pub fn all_finite<T: Real, const N: usize>(values: &[T; N]) -> bool {
    if T::SOFT_FLOAT {
        return values.iter().fold(true, |all, v| all & v.is_finite());
    }
    let mut z = [T::ZERO; 4];
    for (k, v) in values.iter().enumerate() {
        z[k % 4] += T::ZERO * *v;
    }
    (z[0] + z[1]) + (z[2] + z[3]) == T::ZERO
}

/// How far the hard rows of `p` are from holding at `x`, per row: the
/// violation of its sides divided by `‖a_i‖∞` (soft rows and rows that
/// hold: 0), what [`relaxed_rows`] flags.
#[inline]
#[must_use]
pub fn hard_violation<T: Real, const N: usize, const M: usize>(
    p: &Problem<N, M, T>,
    x: &[T; N],
    i: usize,
) -> T {
    let (Some(a), Some(&lo), Some(&up), Some(&hard)) = (
        p.a.get(i),
        p.row_lower.get(i),
        p.row_upper.get(i),
        p.hard.get(i),
    ) else {
        return T::ZERO;
    };
    if !hard {
        return T::ZERO;
    }
    row_violation(a, lo, up, x)
}

/// How far `lo <= a · x <= up` is from holding, divided by `‖a‖∞`; 0 if it
/// holds to [`RELAXED_TOL`] (relative to the side, also divided). The rule
/// of [`hard_violation`], for rows of any length (the interpreter's).
///
/// ```
/// use tfa_runtime::eval::row_violation;
/// assert_eq!(row_violation(&[2.0, 0.0], 1.0, 1.0, &[1.0, 5.0]), 0.5);
/// assert_eq!(row_violation(&[2.0, 0.0], 1.0, 3.0, &[1.0, 5.0]), 0.0);
/// ```
#[inline]
#[must_use]
pub fn row_violation<T: Real>(a: &[T], lo: T, up: T, x: &[T]) -> T {
    let (d, side, scale) = scaled_violation(a, lo, up, x);
    // The compromise misses every relaxed row by about 1e-6 of its rate
    // (the regularization against the relaxation weight, 1e6 times
    // larger); only a miss well above that is a conflict.
    let tol = T::RELAXED_TOL
        * (T::ONE
            + if side.is_finite() {
                side.abs() / scale
            } else {
                T::ZERO
            });
    if d > tol { d } else { T::ZERO }
}

/// How far `lo <= a · x <= up` is from holding, divided by `‖a‖∞` (1 for
/// a zero row), with no tolerance; with the side it is measured from and
/// that divisor: `(violation, side, scale)`.
#[inline]
fn scaled_violation<T: Real>(a: &[T], lo: T, up: T, x: &[T]) -> (T, T, T) {
    let mut v = T::ZERO;
    let mut norm: T = T::ZERO;
    for (aj, xj) in a.iter().zip(x) {
        v += *aj * *xj;
        let a = aj.abs();
        if a > norm {
            norm = a;
        }
    }
    let over = if v > up {
        v - up
    } else if v < lo {
        lo - v
    } else {
        T::ZERO
    };
    let side = if v > up { up } else { lo };
    let scale = if norm > T::ZERO { norm } else { T::ONE };
    (over / scale, side, scale)
}

/// The hard row of `p` that `x` violates most (its sides' violation
/// divided by `‖a_i‖∞`, with no tolerance), `None` if every hard row holds
/// exactly: the row an infeasible tick names when none is violated beyond
/// [`RELAXED_TOL`] (a conflict at the rounding level, as in `f32`).
///
/// ```
/// use tfa_runtime::eval::worst_hard_row;
/// use tfa_runtime::solver::Problem;
/// let mut p = Problem::<1, 2>::new();
/// p.a = [[1.0], [2.0]];
/// p.row_lower = [1.0, 3.0];
/// p.row_upper = [1.0, 3.0];
/// assert_eq!(worst_hard_row(&p, &[1.0]), Some(1));
/// assert_eq!(worst_hard_row(&p, &[1.5]), Some(0));
/// ```
#[inline]
#[must_use]
pub fn worst_hard_row<T: Real, const N: usize, const M: usize>(
    p: &Problem<N, M, T>,
    x: &[T; N],
) -> Option<usize> {
    let mut worst: Option<(usize, T)> = None;
    for i in 0..M {
        if !p.hard[i] {
            continue;
        }
        let (d, _, _) = scaled_violation(&p.a[i], p.row_lower[i], p.row_upper[i], x);
        if d > T::ZERO && worst.is_none_or(|(_, w)| d > w) {
            worst = Some((i, d));
        }
    }
    worst.map(|(i, _)| i)
}

/// Violation (of a row divided by `‖a_i‖∞`, relative to `1 + |side|`)
/// below which a hard row counts as holding in [`relaxed_rows`]: ten times
/// what the least-violation compromise misses on every relaxed row (its
/// relaxation weight is `RELAX_WEIGHT = 1e6` times the regularization).
pub const RELAXED_TOL: f64 = <f64 as Real>::RELAXED_TOL;

/// The hard rows of `p` that the solution `x` of its least-violation
/// compromise violates: `relaxed[i]` per row, and the row violated most
/// among those that may be relaxed, and the first violated among those
/// that may not (`relaxable[i] == false`: the compromise failed).
///
/// ```
/// use tfa_runtime::eval::relaxed_rows;
/// use tfa_runtime::solver::Problem;
/// // x0 = 1 and x0 = 3, both hard: the compromise x0 = 2 violates both.
/// let mut p = Problem::<1, 2>::new();
/// p.a = [[1.0], [1.0]];
/// p.row_lower = [1.0, 3.0];
/// p.row_upper = [1.0, 3.0];
/// let mut flags = [false; 2];
/// let (worst, kept) = relaxed_rows(&p, &[2.0], &mut flags);
/// assert_eq!(flags, [true, true]);
/// assert_eq!((worst, kept), (Some(0), None));
/// ```
#[inline]
pub fn relaxed_rows<T: Real, const N: usize, const M: usize>(
    p: &Problem<N, M, T>,
    x: &[T; N],
    relaxed: &mut [bool; M],
) -> (Option<usize>, Option<usize>) {
    classify_relaxed(
        (0..M).map(|i| (hard_violation(p, x, i), p.relaxable[i])),
        relaxed,
    )
}

/// The rule of [`relaxed_rows`] on per-row `(violation, relaxable)` pairs
/// (violation 0 for a row that holds or is soft): sets `relaxed[i]` where
/// row `i` is violated and returns the relaxable row violated most and the
/// first violated row that may not be relaxed. For rows of any number (the
/// interpreter's).
#[inline]
pub fn classify_relaxed<T: Real>(
    rows: impl Iterator<Item = (T, bool)>,
    relaxed: &mut [bool],
) -> (Option<usize>, Option<usize>) {
    let mut worst: Option<(usize, T)> = None;
    let mut kept = None;
    for ((i, flag), (d, relaxable)) in relaxed.iter_mut().enumerate().zip(rows) {
        *flag = d > T::ZERO;
        if d > T::ZERO {
            if relaxable {
                if worst.is_none_or(|(_, w)| d > w) {
                    worst = Some((i, d));
                }
            } else if kept.is_none() {
                kept = Some(i);
            }
        }
    }
    (worst.map(|(i, _)| i), kept)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_is_every_value_finite() {
        // Every placement of each special value among finite ones, at
        // every length up to 9 (all four running sums and the remainder).
        let specials = [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN];
        let finite = [0.0, -0.0, 1.5, -f64::MAX, f64::MIN_POSITIVE / 4.0, 1e300];
        fn check<const N: usize>(v: [f64; N]) {
            assert_eq!(all_finite(&v), v.iter().all(|x| x.is_finite()), "{v:?}");
            let v32 = v.map(|x| x as f32);
            assert_eq!(
                all_finite(&v32),
                v32.iter().all(|x| x.is_finite()),
                "{v32:?}"
            );
        }
        macro_rules! lengths {
            ($($n:literal)*) => {$(
                for k in 0..$n {
                    let base: [f64; $n] = core::array::from_fn(|i| finite[i % finite.len()]);
                    check(base);
                    for s in specials {
                        let mut v = base;
                        v[k] = s;
                        check(v);
                    }
                }
            )*};
        }
        check::<0>([]);
        lengths!(1 2 3 4 5 6 7 8 9);
    }

    #[test]
    fn wrap_angle_maps_into_minus_pi_to_pi() {
        use core::f64::consts::PI;
        for k in -20..=20 {
            let d = f64::from(k) * 0.7;
            let w = wrap_angle(d);
            assert!((-PI..PI).contains(&w), "{d} -> {w}");
            let turns = (d - w) / (2.0 * PI);
            assert!((turns - turns.round()).abs() < 1e-12, "{d} -> {w}");
        }
        assert_eq!(wrap_angle(PI), -PI);
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn every_kind_of_bad_row_is_named() {
        let ok = Problem::<2, 3>::new();
        assert_eq!(first_bad_row(&ok, &[0.0; 3]), None);
        let cases: [fn(&mut Problem<2, 3>, &mut [f64; 3]); 7] = [
            |p, _| p.a[2][1] = f64::INFINITY,
            |p, _| p.row_lower[2] = f64::NAN,
            |p, _| p.row_lower[2] = f64::INFINITY,
            |p, _| p.row_upper[2] = f64::NAN,
            |p, _| p.row_upper[2] = f64::NEG_INFINITY,
            |p, _| p.weight[2] = f64::NAN,
            |_, e| e[2] = f64::NAN,
        ];
        for (k, spoil) in cases.iter().enumerate() {
            let (mut p, mut e) = (ok, [0.0; 3]);
            spoil(&mut p, &mut e);
            assert_eq!(first_bad_row(&p, &e), Some(2), "case {k}");
            assert_eq!(
                check_rows(Side::Estimator, &p, &e, &[[0.0; 1]; 3]),
                Err(Error::NonFiniteRow {
                    side: Side::Estimator,
                    row: 2
                }),
                "case {k}"
            );
        }
        // Infinite sides that only disable a side are fine.
        let mut p = ok;
        p.row_lower[0] = f64::NEG_INFINITY;
        p.row_upper[0] = f64::INFINITY;
        assert_eq!(first_bad_row(&p, &[0.0; 3]), None);
        let mut extra = [[0.0; 2]; 3];
        extra[1][1] = f64::NAN;
        assert_eq!(
            check_rows(Side::Controller, &ok, &[0.0; 3], &extra),
            Err(Error::NonFiniteRow {
                side: Side::Controller,
                row: 1
            })
        );
    }

    #[test]
    fn positive_refuses_zero_negative_and_non_finite() {
        for v in [0.0, -0.0, -1.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            assert_eq!(
                positive(v, 4, 2),
                Err(Error::InvalidParam { index: 4, check: 2 }),
                "{v}"
            );
        }
        assert_eq!(positive(f64::MIN_POSITIVE, 4, 2), Ok(()));
    }
}
