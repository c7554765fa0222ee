//! Fixed-size dense solver of the weighted, regularized least-squares QP of
//! the task function approach (paper II-C, eq. 15 and 20): [`solve`] on a
//! [`Problem`] with a [`Workspace`].
//!
//! Every generated controller calls it (`::tfa_runtime::solver::solve`).
//! It is available without the `std` feature: `core` and `libm::sqrt` only,
//! no `alloc`, no `unsafe`, no panicking paths (every loop is bounded by a
//! const size or by `max_iter`, every runtime index is checked or provably
//! below a const size), no recursion. Tests against the clarabel-based
//! reference `tfa_codegen::qp::solve`: `tests/tests/dense_qp.rs`.
//!
//! ```
//! use tfa_runtime::solver::{Problem, Workspace, solve};
//!
//! // Two unknowns, one hard row x0 + x1 = 1, regularization 1e-5 each.
//! let mut p = Problem::<2, 1>::new();
//! p.a[0] = [1.0, 1.0];
//! p.row_lower[0] = 1.0;
//! p.row_upper[0] = 1.0;
//! p.reg = [1e-5; 2];
//! let mut ws = Workspace::<2, { 1 + 2 }>::new();
//! let sol = solve(&p, 10, &mut ws);
//! assert!(!sol.status.infeasible);
//! assert!((sol.x[0] - 0.5).abs() < 1e-12 && (sol.x[1] - 0.5).abs() < 1e-12);
//! ```

/// An inequality side or bound counts as violated (and is added to the
/// active set) beyond this, relative to `|side| + ‖x‖₁ + |slack|` (rows are
/// equilibrated, so every coefficient is below 2 in magnitude). Generated
/// fast paths accept their equality solution only where every other side
/// and bound holds by this rule.
pub const FEASIBLE_TOL: f64 = <f64 as Real>::FEASIBLE_TOL;
/// Diagonal Hessian entries below this times the largest one are raised to
/// it (and `rank_deficient` is set). Generated fast paths leave a problem
/// that would be floored to [`solve`].
pub const HESSIAN_FLOOR: f64 = <f64 as Real>::HESSIAN_FLOOR;
/// In the least-violation compromise for infeasible hard constraints, the
/// weight of a hard row's violation (on the equilibrated row) relative to
/// the largest regularization or soft weight.
pub const RELAX_WEIGHT: f64 = <f64 as Real>::RELAX_WEIGHT;
/// Fast path: a Cholesky pivot of the Schur complement below this times its
/// diagonal entry (`sin²` of the angle of a row to the previous ones, in the
/// `H⁻¹` metric) hands the problem to the orthogonal method (generated fast
/// paths: to [`solve`]).
pub const SCHUR_PIVOT_TOL: f64 = <f64 as Real>::SCHUR_PIVOT_TOL;
/// Fast path: the equality residuals after the first solve must be below
/// this, relative to `|side| + Σ|a_j x_j|` (else the orthogonal method;
/// generated fast paths: [`solve`]).
pub const SCHUR_RESIDUAL_TOL: f64 = <f64 as Real>::SCHUR_RESIDUAL_TOL;
/// Iterative refinement steps on the final active set.
const REFINE_STEPS: usize = 2;

pub use crate::real::Real;

/// The QP data of one tick, for [`solve`]: `N` unknowns, `M` rows.
///
/// Row `i` is `row_lower[i] ≤ a[i] · x ≤ row_upper[i]` (an equality when
/// `row_lower == row_upper`, one-sided with an infinite side, no effect
/// with both sides infinite); it is hard when `hard[i]`, otherwise it may be
/// violated by a slack `s_i` at cost `½ weight[i] s_i²`. The bounds on the
/// unknowns are `x_lower[j] ≤ x_j ≤ x_upper[j]` (`±∞` for none) and the
/// regularization adds `½ reg[j] x_j²` (normally `μ r_j` with `μ ≈ 1e-5`).
///
/// Naming: `row_*` are the two sides of the rows `a x` (length `M`),
/// `x_*` the bounds on the unknowns `x` themselves (length `N`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Problem<const N: usize, const M: usize, T = f64> {
    /// The coefficients of the rows.
    pub a: [[T; N]; M],
    /// The lower sides of the rows `a x` (`-∞` for none).
    pub row_lower: [T; M],
    /// The upper sides of the rows `a x` (`+∞` for none).
    pub row_upper: [T; M],
    /// Whether each row is hard (exact) rather than soft (weighted).
    pub hard: [bool; M],
    /// Whether a hard row may be violated in the least-violation
    /// compromise of an infeasible problem (`false`: it stays hard then
    /// too, like the bounds; the joint position limits).
    pub relaxable: [bool; M],
    /// The weights of the soft rows (finite, `> 0`; ignored for hard rows).
    pub weight: [T; M],
    /// The lower bounds of the unknowns `x` (`-∞` for none).
    pub x_lower: [T; N],
    /// The upper bounds of the unknowns `x` (`+∞` for none).
    pub x_upper: [T; N],
    /// The regularization `reg_j ≥ 0` of each unknown.
    pub reg: [T; N],
}

impl<const N: usize, const M: usize, T: Real> Problem<N, M, T> {
    /// All coefficients zero, every row hard without sides (inactive), no
    /// bounds, unit weights and zero regularization (which [`solve`] floors
    /// and flags: set `reg` before solving).
    pub const fn new() -> Self {
        Self {
            a: [[T::ZERO; N]; M],
            row_lower: [T::NEG_INFINITY; M],
            row_upper: [T::INFINITY; M],
            hard: [true; M],
            relaxable: [true; M],
            weight: [T::ONE; M],
            x_lower: [T::NEG_INFINITY; N],
            x_upper: [T::INFINITY; N],
            reg: [T::ZERO; N],
        }
    }
}

impl<const N: usize, const M: usize, T: Real> Default for Problem<N, M, T> {
    fn default() -> Self {
        Self::new()
    }
}

/// How [`solve`] went. `infeasible`, `invalid_input` and `size_error` mean
/// that `x` does not solve the problem as posed (`infeasible` is set with
/// each of the other two, so checking it alone catches all of them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    /// Some bound or inequality side is active at the solution (some entry of
    /// [`Solution::row_active`] or [`Solution::bound_active`] is nonzero):
    /// saturation.
    pub bounds_active: bool,
    /// Dependent equalities were met (an equality row or fixed bound whose
    /// normal depends on the previous ones, with a consistent side, was
    /// skipped), or a regularization (or slack weight) below `1e-12` times
    /// the largest diagonal weight was raised to that floor.
    pub rank_deficient: bool,
    /// The active-set loop stopped at `max_iter` changes; `x` is the last
    /// iterate (the active rows hold), clamped to the bounds.
    pub iteration_cap: bool,
    /// The hard rows and bounds cannot all hold (or a row or bound has
    /// `lower > upper`, which is then replaced by its midpoint): `x` is the
    /// least-violation compromise in which the bounds hold and the hard rows
    /// are violated as little as possible (in the least-squares sense on
    /// rows divided by `‖a_i‖∞`). Also set with `invalid_input`,
    /// `size_error`, and when the arithmetic overflowed (then `x = 0`).
    pub infeasible: bool,
    /// Some datum is NaN or an infinity where none is allowed (coefficients,
    /// `+∞` lower or `-∞` upper sides, soft weights that are not finite and
    /// `> 0`, regularizations that are not finite and `≥ 0`); `x = 0`.
    pub invalid_input: bool,
    /// The workspace size `C` is smaller than `M + N`; `x = 0`.
    pub size_error: bool,
    /// Active-set changes (additions and removals of inequality sides and
    /// bounds) taken, the compromise solve included.
    pub iterations: u32,
}

/// The result of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution<const N: usize, const M: usize, T = f64> {
    /// The unknowns (always finite).
    pub x: [T; N],
    /// Per row: `-1` at (or, for a soft row, below) its lower side, `+1` at
    /// (or above) its upper side, `0` inactive or an equality row.
    pub row_active: [i8; M],
    /// Per unknown: `-1` at its lower bound, `+1` at its upper bound, `0`
    /// inactive or fixed (`lo == hi`).
    pub bound_active: [i8; N],
    /// Flags and iteration count.
    pub status: Status,
}

impl<const N: usize, const M: usize, T: Real> Solution<N, M, T> {
    /// `x = 0`, nothing active, all flags clear.
    pub const fn new() -> Self {
        Self {
            x: [T::ZERO; N],
            row_active: [0; M],
            bound_active: [0; N],
            status: Status {
                bounds_active: false,
                rank_deficient: false,
                iteration_cap: false,
                infeasible: false,
                invalid_input: false,
                size_error: false,
                iterations: 0,
            },
        }
    }
}

impl<const N: usize, const M: usize, T: Real> Default for Solution<N, M, T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Fixed-size storage of [`solve`] for `N` unknowns and `C ≥ M + N` (rows
/// plus bounds; the generator passes `C = M + N`). It holds no state between
/// calls that affects the result; keep one per problem size, e.g. in the
/// controller struct (its size is about `3 C² + C (N + 14)` words: 14 KB
/// for `N = 8, C = 21`, 347 KB for `N = 50, C = 110`).
#[derive(Clone, Debug)]
pub struct Workspace<const N: usize, const C: usize, T = f64> {
    /// Equilibrated rows (first `m` used), divided by a power of two.
    a: [[T; N]; C],
    /// Per row, `max_j |a_ij|` after equilibration (in `[1, 2)`; 1 for a
    /// zero row).
    amax: [T; C],
    /// Equilibrated lower sides of the rows, then the lower bounds.
    lo: [T; C],
    /// Equilibrated upper sides of the rows, then the upper bounds.
    up: [T; C],
    /// Per row, the index of its slack in `z`, or `C` for none.
    slack: [usize; C],
    /// Diagonal of the Hessian in `z = [x; slacks]`.
    h: [T; C],
    /// `1 / √h`.
    dinv: [T; C],
    /// Householder vectors of the equality QR; rows of the Cholesky factor
    /// in the fast path.
    hh: [[T; C]; C],
    /// Householder factors `β` (0: no reflection); `1 / L_kk` in the fast
    /// path.
    hb: [T; C],
    /// The iterate `z`.
    z: [T; C],
    /// Columns of `J = D⁻¹ Q` (`H = D²`, `D⁻¹ N_activeᵀ = Q [R; 0]`).
    jt: [[T; C]; C],
    /// Columns of the upper triangular `R`.
    rt: [[T; C]; C],
    /// `Jᵀ n` of the constraint being added.
    d: [T; C],
    /// The primal step direction `J₂ d₂`.
    dir: [T; C],
    /// Scratch vector of the Householder update.
    w: [T; C],
    /// `R⁻¹ d₁`, the change of the active multipliers per unit step.
    rv: [T; C],
    /// Multipliers by active position (position `q`: the pending one).
    u: [T; C],
    /// Constraint index by active position.
    act: [usize; C],
    /// Per constraint (rows, then bounds): 0 not active, -1 lower side
    /// active, 1 upper side active, 2 equality in the active set, 3
    /// dependent consistent equality skipped.
    sel: [i8; C],
    /// Number of rows `M`.
    m: usize,
    /// Number of variables in `z`.
    nz: usize,
    /// Number of active constraints.
    q: usize,
    /// Whether `jt` holds `J` (built on the first inequality addition).
    j_ready: bool,
}

impl<const N: usize, const C: usize, T: Real> Workspace<N, C, T> {
    /// Zeroed storage.
    pub const fn new() -> Self {
        Self {
            a: [[T::ZERO; N]; C],
            amax: [T::ZERO; C],
            lo: [T::ZERO; C],
            up: [T::ZERO; C],
            slack: [C; C],
            h: [T::ZERO; C],
            dinv: [T::ZERO; C],
            hh: [[T::ZERO; C]; C],
            hb: [T::ZERO; C],
            z: [T::ZERO; C],
            jt: [[T::ZERO; C]; C],
            rt: [[T::ZERO; C]; C],
            d: [T::ZERO; C],
            dir: [T::ZERO; C],
            w: [T::ZERO; C],
            rv: [T::ZERO; C],
            u: [T::ZERO; C],
            act: [0; C],
            sel: [0; C],
            m: 0,
            nz: 0,
            q: 0,
            j_ready: false,
        }
    }
}

impl<const N: usize, const C: usize, T: Real> Default for Workspace<N, C, T> {
    fn default() -> Self {
        Self::new()
    }
}

/// How one active-set run ended.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Optimal,
    Capped,
    Infeasible,
}

// The small non-generic helpers are `#[inline]`: `solve` is monomorphized
// in each generated controller's crate, and without the attribute these
// would be called out of line across the crate boundary (no LTO).

/// The power of two a row of largest coefficient `v` is divided by in
/// equilibration (1 for 0, a subnormal or a non-finite `v`): the row's
/// slack weights are measured on the row divided by it.
#[inline]
#[must_use]
pub fn equilibration_scale<T: Real>(v: T) -> T {
    v.pow2_scale().1
}

#[inline]
fn max_u64(a: u64, b: u64) -> u64 {
    if a > b { a } else { b }
}

/// The magnitude's bit pattern of a row side or bound `v`, 0 if `v` is the
/// allowed infinity `inf` (NaN and the other infinity stay at or above
/// +∞'s pattern).
#[inline]
fn side_bits<T: Real>(v: T, inf: T) -> u64 {
    if v == inf { 0 } else { v.abs_bits() }
}

/// `(max_j |v_j|, Σ_j 0·v_j)`, four lanes at a time; the second is 0 if all
/// `v_j` are finite and NaN otherwise.
#[inline]
fn max_abs<T: Real>(v: &[T]) -> (T, T) {
    let (chunks, rest) = v.as_chunks::<4>();
    let (mut m, mut z) = ([T::ZERO; 4], [T::ZERO; 4]);
    for c in chunks {
        for ((m, z), v) in m.iter_mut().zip(z.iter_mut()).zip(c) {
            let a = abs(*v);
            *m = if a > *m { a } else { *m };
            *z += T::ZERO * *v;
        }
    }
    let [m0, m1, m2, m3] = m;
    let (m01, m23) = (if m1 > m0 { m1 } else { m0 }, if m3 > m2 { m3 } else { m2 });
    let mut norm = if m23 > m01 { m23 } else { m01 };
    let [z0, z1, z2, z3] = z;
    let mut probe = (z0 + z1) + (z2 + z3);
    for v in rest {
        let a = abs(*v);
        norm = if a > norm { a } else { norm };
        probe += T::ZERO * *v;
    }
    (norm, probe)
}

/// `|v|` without a branch (random signs would defeat branch prediction).
#[inline]
fn abs<T: Real>(v: T) -> T {
    v.abs()
}

/// `Σ a_t b_t` over the common length, with four partial sums (so that the
/// compiler can keep them in vector registers; with a length known at
/// compile time the loop is unrolled).
#[inline]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let (ac, ar) = a.as_chunks::<4>();
    let (bc, br) = b.as_chunks::<4>();
    let mut acc = [T::ZERO; 4];
    for (x, y) in ac.iter().zip(bc) {
        for ((s, x), y) in acc.iter_mut().zip(x).zip(y) {
            *s += *x * *y;
        }
    }
    let [a0, a1, a2, a3] = acc;
    let mut s = (a0 + a2) + (a1 + a3);
    for (x, y) in ar.iter().zip(br) {
        s += *x * *y;
    }
    s
}

/// `y += alpha x` over the common length.
#[inline]
fn axpy<T: Real>(y: &mut [T], alpha: T, x: &[T]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * *x;
    }
}

/// `Σ a_t b_t` over `t ∈ lo..hi` (0 for an empty or invalid range).
fn dot_in<T: Real, const C: usize>(a: &[T; C], b: &[T; C], lo: usize, hi: usize) -> T {
    match (a.get(lo..hi), b.get(lo..hi)) {
        (Some(a), Some(b)) => dot(a, b),
        _ => T::ZERO,
    }
}

/// `Σ a_t b_t` over `t < nz`: the `N` unknowns with a length known at
/// compile time, then the slacks.
fn dot_z<T: Real, const N: usize, const C: usize>(a: &[T; C], b: &[T; C], nz: usize) -> T {
    let x = dot_in(a, b, 0, N);
    if N < nz { x + dot_in(a, b, N, nz) } else { x }
}

/// `y_t += alpha x_t` over `t < nz` (split like [`dot_z`]).
fn axpy_z<T: Real, const N: usize, const C: usize>(
    y: &mut [T; C],
    alpha: T,
    x: &[T; C],
    nz: usize,
) {
    if let (Some(y), Some(x)) = (y.get_mut(..N), x.get(..N)) {
        axpy(y, alpha, x);
    }
    if let (true, Some(y), Some(x)) = (N < nz, y.get_mut(N..nz), x.get(N..nz)) {
        axpy(y, alpha, x);
    }
}

/// `y_t = 0` over `t ∈ lo..hi`.
fn zero_in<T: Real, const C: usize>(y: &mut [T; C], lo: usize, hi: usize) {
    if let Some(y) = y.get_mut(lo..hi).filter(|y| !y.is_empty()) {
        for v in y {
            *v = T::ZERO;
        }
    }
}

/// `y_t = 0` over `t < nz` (split like [`dot_z`]).
fn zero_z<T: Real, const N: usize, const C: usize>(y: &mut [T; C], nz: usize) {
    zero_in(y, 0, N);
    zero_in(y, N, nz);
}

/// `y_t = x_t` over `t < nz` (split like [`dot_z`]).
fn copy_z<T: Real, const N: usize, const C: usize>(y: &mut [T; C], x: &[T; C], nz: usize) {
    if let (Some(y), Some(x)) = (y.get_mut(..N), x.get(..N)) {
        y.copy_from_slice(x);
    }
    if let (true, Some(y), Some(x)) = (N < nz, y.get_mut(N..nz), x.get(N..nz)) {
        y.copy_from_slice(x);
    }
}

/// `sign · n_c · v` where `n_c` is constraint `c` in `z` space: an
/// equilibrated row with `-1` at its slack (rows `c < m`), or the unit
/// vector of unknown `c - m` (bounds).
fn ndot<T: Real, const N: usize, const C: usize>(
    ws: &Workspace<N, C, T>,
    c: usize,
    sign: T,
    v: &[T; C],
) -> T {
    if c < ws.m {
        let (Some(row), Some(x)) = (ws.a.get(c), v.get(..N)) else {
            return T::ZERO;
        };
        let mut s = dot(row, x);
        if let Some(sv) = ws.slack.get(c).and_then(|&k| v.get(k)) {
            s -= *sv;
        }
        sign * s
    } else {
        sign * v.get(c - ws.m).copied().unwrap_or(T::ZERO)
    }
}

/// `Σ |n_c,k v_k|` over the unknowns and the slack of constraint `c`.
fn nabs<T: Real, const N: usize, const C: usize>(
    ws: &Workspace<N, C, T>,
    c: usize,
    v: &[T; C],
) -> T {
    if c < ws.m {
        let Some(row) = ws.a.get(c) else {
            return T::ZERO;
        };
        let mut s = T::ZERO;
        for (a, x) in row.iter().zip(v.iter()) {
            s += abs(*a * *x);
        }
        if let Some(sv) = ws.slack.get(c).and_then(|&k| v.get(k)) {
            s += abs(*sv);
        }
        s
    } else {
        abs(v.get(c - ws.m).copied().unwrap_or(T::ZERO))
    }
}

/// Orientation of constraint `c` with side `side` as `sign · n_c · z ≥ b`:
/// `(sign, b)`. Side `1` is the upper side, anything else the lower side
/// (equalities use the lower side, which equals the upper one).
fn orient<T: Real, const N: usize, const C: usize>(
    ws: &Workspace<N, C, T>,
    c: usize,
    side: i8,
) -> (T, T) {
    if side == 1 {
        (-T::ONE, -ws.up.get(c).copied().unwrap_or(T::ZERO))
    } else {
        (T::ONE, ws.lo.get(c).copied().unwrap_or(T::ZERO))
    }
}

/// Givens rotation `(c, s, h)` with `c a + s b = h`, `c b - s a = 0`.
#[inline]
fn givens<T: Real>(a: T, b: T) -> (T, T, T) {
    let m = if abs(a) > abs(b) { abs(a) } else { abs(b) };
    if m == T::ZERO {
        return (T::ONE, T::ZERO, T::ZERO);
    }
    let (x, y) = (a / m, b / m);
    let h = m * T::sqrt(x * x + y * y);
    (a / h, b / h, h)
}

/// Columns `i < k` of `jt`: `(col_i, col_k) ← (c col_i + s col_k, c col_k -
/// s col_i)` over the first `len` entries.
fn rotate_columns<T: Real, const C: usize>(
    jt: &mut [[T; C]; C],
    i: usize,
    k: usize,
    c: T,
    s: T,
    len: usize,
) {
    let Some((left, right)) = jt.split_at_mut_checked(k) else {
        return;
    };
    let (Some(ci), Some(ck)) = (left.get_mut(i), right.first_mut()) else {
        return;
    };
    let (Some(ci), Some(ck)) = (ci.get_mut(..len), ck.get_mut(..len)) else {
        return;
    };
    for (x, y) in ci.iter_mut().zip(ck.iter_mut()) {
        let (a, b) = (*x, *y);
        *x = c * a + s * b;
        *y = c * b - s * a;
    }
}

/// `d = Jᵀ (sign n_c)`; returns `(‖d‖², ‖d₂‖²)` with `d₂ = d[q..nz]`.
fn compute_d<T: Real, const N: usize, const C: usize>(
    ws: &mut Workspace<N, C, T>,
    c: usize,
    sign: T,
) -> (T, T) {
    let (nz, q) = (ws.nz, ws.q);
    let (mut all, mut free) = (T::ZERO, T::ZERO);
    for k in 0..nz.min(C) {
        let v = ndot(ws, c, sign, &ws.jt[k]);
        ws.d[k] = v;
        all += v * v;
        if k >= q {
            free += v * v;
        }
    }
    (all, free)
}

/// `dir = J₂ d₂` (the step direction in the null space of the active set).
fn compute_dir<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>) {
    let nz = ws.nz.min(C);
    zero_z::<T, N, C>(&mut ws.dir, nz);
    for k in ws.q..nz {
        let dk = ws.d[k];
        if dk != T::ZERO {
            axpy_z::<T, N, C>(&mut ws.dir, dk, &ws.jt[k], nz);
        }
    }
}

/// `rv = R⁻¹ d₁` (back substitution).
fn compute_rv<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>) {
    let q = ws.q.min(C);
    for i in (0..q).rev() {
        let mut s = ws.d[i];
        for k in i + 1..q {
            s -= ws.rt[k][i] * ws.rv[k];
        }
        ws.rv[i] = s / ws.rt[i][i];
    }
}

/// Appends constraint `c` (side `side`) to the active set. Needs `q < nz`,
/// and `d = Jᵀ n` and `dir = J₂ d₂` computed for it with the current `J`.
///
/// A Householder reflection `P` (one square root, no rotation chain) maps
/// `d₂` to `∓‖d₂‖ e₁`; `J₂ ← J₂ P` then uses `J₂ v = dir + σ J₂ e₁`, and
/// skips the columns where `v` is zero (untouched slacks).
fn add_constraint<T: Real, const N: usize, const C: usize>(
    ws: &mut Workspace<N, C, T>,
    c: usize,
    side: i8,
) {
    let (nz, q) = (ws.nz.min(C), ws.q);
    if q >= nz {
        return;
    }
    let tail = dot_in(&ws.d, &ws.d, q + 1, nz);
    if tail > T::ZERO {
        let dq = ws.d[q];
        let norm = T::sqrt(dq * dq + tail);
        let sigma = if dq < T::ZERO { -norm } else { norm };
        let v0 = dq + sigma;
        // P = I - v vᵀ / (σ v₀) with v = d₂ + σ e₁ (vᵀv = 2 σ v₀).
        let beta = T::ONE / (sigma * v0);
        copy_z::<T, N, C>(&mut ws.w, &ws.dir, nz);
        axpy_z::<T, N, C>(&mut ws.w, sigma, &ws.jt[q], nz);
        for k in q..nz {
            let vk = if k == q { v0 } else { ws.d[k] };
            if vk == T::ZERO {
                continue;
            }
            axpy_z::<T, N, C>(&mut ws.jt[k], -beta * vk, &ws.w, nz);
            ws.d[k] = T::ZERO;
        }
        ws.d[q] = -sigma;
    }
    if let (Some(r), Some(d)) = (ws.rt[q].get_mut(..=q), ws.d.get(..=q)) {
        r.copy_from_slice(d);
    }
    ws.act[q] = c;
    if let Some(s) = ws.sel.get_mut(c) {
        *s = side;
    }
    ws.q = q + 1;
}

/// Removes the active constraint at position `l < q`, shifting the later
/// ones (and the pending multiplier at position `q`) down and restoring `R`
/// to triangular form.
fn delete_constraint<T: Real, const N: usize, const C: usize>(
    ws: &mut Workspace<N, C, T>,
    l: usize,
) {
    // `q ≤ C` always; the `min` lets the compiler see it (no bound checks).
    let (nz, q) = (ws.nz.min(C), ws.q.min(C));
    if l >= q {
        return;
    }
    if let Some(s) = ws.act.get(l).and_then(|&c| ws.sel.get_mut(c)) {
        *s = 0;
    }
    for i in l..q - 1 {
        ws.act[i] = ws.act[i + 1];
        ws.u[i] = ws.u[i + 1];
        ws.rt[i] = ws.rt[i + 1];
    }
    // The pending multiplier (position q) moves down with the others.
    if q < C {
        ws.u[q - 1] = ws.u[q];
    }
    let q = q - 1;
    ws.q = q;
    // Columns l..q of R are upper Hessenberg now: rotate rows j, j + 1.
    for j in l..q {
        let (a, b) = (ws.rt[j][j], ws.rt[j][j + 1]);
        if b == T::ZERO {
            continue;
        }
        let (cs, sn, h) = givens(a, b);
        ws.rt[j][j] = h;
        ws.rt[j][j + 1] = T::ZERO;
        for k in j + 1..q {
            let (x, y) = (ws.rt[k][j], ws.rt[k][j + 1]);
            ws.rt[k][j] = cs * x + sn * y;
            ws.rt[k][j + 1] = cs * y - sn * x;
        }
        rotate_columns(&mut ws.jt, j, j + 1, cs, sn, nz);
    }
}

/// Checks the data and fills the workspace from it (equilibration, slacks,
/// Hessian, `D⁻¹`, `z = 0`). In `relaxed` mode every hard row with a finite
/// side also gets a slack (the least-violation compromise). Returns
/// `(valid, floored, conflicting_sides)`; the workspace content is
/// meaningless (but harmless) when the data is not valid.
fn setup<T: Real, const N: usize, const M: usize, const C: usize>(
    p: &Problem<N, M, T>,
    ws: &mut Workspace<N, C, T>,
    relaxed: bool,
) -> (bool, bool, bool) {
    // Validity (the checks of the reference's `validate`) is accumulated
    // without branches or early exits: `bad` is the largest bit pattern of a
    // value that must be finite, or of an offending one; all is well if it
    // stays below the pattern of +∞.
    let mut bad = 0u64;
    let mut conflict = false;
    ws.m = M;
    ws.q = 0;
    ws.j_ready = false;
    let mut nz = N;
    // Regularization first, then one slack per soft row with a finite side.
    let mut hmax = T::ZERO;
    for j in 0..N {
        let r = p.reg[j];
        // Finite and ≥ 0 (-0 included): the bit pattern is below +∞'s.
        bad = max_u64(bad, if r == T::ZERO { 0 } else { r.bits() });
        ws.h[j] = r;
        if r > hmax {
            hmax = r;
        }
    }
    for i in 0..M {
        let (norm, probe) = max_abs(&p.a[i]);
        // `probe` is NaN iff some coefficient is not finite.
        bad = max_u64(bad, if probe == T::ZERO { 0 } else { u64::MAX });
        // Equilibrate by the power of two nearest below ‖a_i‖∞: exact, and
        // no division.
        let (inv, scale) = norm.pow2_scale();
        ws.amax[i] = if norm > T::ZERO { norm * inv } else { T::ONE };
        let (l, u, w) = (p.row_lower[i], p.row_upper[i], p.weight[i]);
        bad = max_u64(bad, side_bits(l, T::NEG_INFINITY));
        bad = max_u64(bad, side_bits(u, T::INFINITY));
        // Soft weights finite and > 0 (+0 is mapped above +∞, negative
        // values have the sign bit).
        let wbits = if p.hard[i] { 1 } else { w.bits() };
        bad = max_u64(bad, if wbits == 0 { u64::MAX } else { wbits });
        for (dst, &v) in ws.a[i].iter_mut().zip(p.a[i].iter()) {
            *dst = v * inv;
        }
        let (mut lo, mut up) = (p.row_lower[i] * inv, p.row_upper[i] * inv);
        if lo > up {
            conflict = true;
            lo = T::HALF * lo + T::HALF * up;
            up = lo;
        }
        ws.lo[i] = lo;
        ws.up[i] = up;
        ws.slack[i] = C;
        let has_side = lo.is_finite() || up.is_finite();
        if has_side && !p.hard[i] && nz < C {
            let hk = w * scale * scale;
            ws.h[nz] = hk;
            if hk.is_finite() && hk > hmax {
                hmax = hk;
            }
            ws.slack[i] = nz;
            nz += 1;
        }
    }
    if relaxed {
        let weight = T::RELAX_WEIGHT * if hmax > T::ZERO { hmax } else { T::ONE };
        for i in 0..M {
            let has_side = ws.lo[i].is_finite() || ws.up[i].is_finite();
            if p.hard[i] && p.relaxable[i] && has_side && nz < C {
                // The violation measured on the row divided by ‖a_i‖∞.
                ws.h[nz] = weight / (ws.amax[i] * ws.amax[i]);
                ws.slack[i] = nz;
                nz += 1;
            }
        }
    }
    for j in 0..N {
        let (mut lo, mut hi) = (p.x_lower[j], p.x_upper[j]);
        bad = max_u64(bad, side_bits(lo, T::NEG_INFINITY));
        bad = max_u64(bad, side_bits(hi, T::INFINITY));
        if lo > hi {
            conflict = true;
            lo = T::HALF * lo + T::HALF * hi;
            hi = lo;
        }
        if let (Some(l), Some(u)) = (ws.lo.get_mut(M + j), ws.up.get_mut(M + j)) {
            *l = lo;
            *u = hi;
        }
    }
    let floor = T::HESSIAN_FLOOR
        * if hmax > T::ZERO && hmax.is_finite() {
            hmax
        } else {
            T::ONE
        };
    let mut floored = false;
    let nz = nz.min(C);
    ws.nz = nz;
    // Straight loop (vectorizable): `!(h >= floor)` also catches NaN.
    for (h, di) in ws.h.iter_mut().zip(ws.dinv.iter_mut()).take(nz) {
        // `h < floor` or NaN.
        let fine = *h >= floor;
        let low = !fine;
        floored |= low;
        if low {
            *h = floor;
        }
        *di = T::ONE / T::sqrt(*h);
    }
    zero_z::<T, N, C>(&mut ws.z, nz);
    for s in ws.sel.iter_mut() {
        *s = 0;
    }
    (bad < T::INFINITY.bits(), floored, conflict)
}

/// Applies reflection `k` of the equality QR, `I - β_k v_k v_kᵀ` (`v_k` is
/// zero before entry `k`), to `x`.
fn reflect<T: Real, const N: usize, const C: usize>(
    hh: &[[T; C]; C],
    hb: &[T; C],
    k: usize,
    nz: usize,
    x: &mut [T; C],
) {
    let (Some(v), Some(&beta)) = (hh.get(k), hb.get(k)) else {
        return;
    };
    if beta != T::ZERO {
        let f = beta * dot_z::<T, N, C>(v, x, nz);
        axpy_z::<T, N, C>(x, -f, v, nz);
    }
}

/// Adds all equality rows (hard and soft) and fixed bounds by a Householder
/// QR of their scaled normals `D⁻¹ n` (`D = diag(√h)`), skipping dependent
/// ones, and sets `z` to the minimizer on them: `z = D⁻¹ Q [R⁻ᵀ b; 0]`.
/// Returns `false` if a skipped dependent row is inconsistent.
fn equality_phase<T: Real, const N: usize, const C: usize>(
    ws: &mut Workspace<N, C, T>,
    rank_deficient: &mut bool,
) -> bool {
    let (m, nz) = (ws.m, ws.nz.min(C));
    let ncon = (m + N).min(C);
    let mut k = 0;
    let mut skipped = false;
    for c in 0..ncon {
        if ws.lo[c] != ws.up[c] {
            continue;
        }
        let Some(col) = ws.rt.get_mut(k).filter(|_| k < nz) else {
            ws.sel[c] = 3;
            skipped = true;
            continue;
        };
        zero_z::<T, N, C>(col, nz);
        if c < m {
            for ((v, a), di) in col.iter_mut().zip(ws.a[c].iter()).zip(ws.dinv.iter()) {
                *v = *a * *di;
            }
            let slack = ws.slack[c];
            if let (Some(v), Some(di)) = (col.get_mut(slack), ws.dinv.get(slack)) {
                *v = -*di;
            }
        } else if let (Some(v), Some(di)) = (col.get_mut(c - m), ws.dinv.get(c - m)) {
            *v = *di;
        }
        let all = dot_z::<T, N, C>(col, col, nz);
        for i in 0..k {
            reflect::<T, N, C>(&ws.hh, &ws.hb, i, nz, col);
        }
        let tail = dot_in(col, col, k + 1, nz);
        let head = col[k];
        let free = head * head + tail;
        // Dependent (also when NaN).
        let independent = free > T::DEPENDENT_TOL * all;
        if !independent {
            ws.sel[c] = 3;
            skipped = true;
            continue;
        }
        ws.hb[k] = T::ZERO;
        if tail > T::ZERO {
            // v = (0, …, 0, head + σ, tail), R_kk = -σ.
            let norm = T::sqrt(free);
            let sigma = if head < T::ZERO { -norm } else { norm };
            let v0 = head + sigma;
            let v = &mut ws.hh[k];
            copy_z::<T, N, C>(v, col, nz);
            zero_in(v, 0, k);
            v[k] = v0;
            ws.hb[k] = T::ONE / (sigma * v0);
            zero_in(col, k + 1, nz);
            col[k] = -sigma;
        }
        ws.act[k] = c;
        ws.sel[c] = 2;
        ws.u[k] = T::ZERO;
        k += 1;
    }
    ws.q = k;
    // w = [R⁻ᵀ b; 0] (forward substitution), then z = D⁻¹ Q w.
    for i in 0..nz {
        if i >= k {
            ws.w[i] = T::ZERO;
            continue;
        }
        let b = ws.lo.get(ws.act[i]).copied().unwrap_or(T::ZERO);
        let mut s = b;
        for l in 0..i {
            s -= ws.rt[i][l] * ws.w[l];
        }
        ws.w[i] = s / ws.rt[i][i];
    }
    for i in (0..k).rev() {
        reflect::<T, N, C>(&ws.hh, &ws.hb, i, nz, &mut ws.w);
    }
    for ((z, w), di) in
        ws.z.iter_mut()
            .zip(ws.w.iter())
            .zip(ws.dinv.iter())
            .take(nz)
    {
        *z = *w * *di;
    }
    if skipped {
        *rank_deficient = true;
        // A dependent row depends on the rows added before it, so its
        // residual is the same at this z as when it was met.
        for c in 0..ncon {
            if ws.sel[c] != 3 {
                continue;
            }
            let (sign, b) = orient(ws, c, 0);
            let s = ndot(ws, c, sign, &ws.z) - b;
            let mag = abs(b) + nabs(ws, c, &ws.z);
            let consistent = abs(s) <= T::CONSISTENT_TOL * mag;
            if !consistent {
                return false;
            }
        }
    }
    true
}

/// Forms `J = D⁻¹ Q` from the equality QR (`Q = H₀ ⋯ H_{q-1}`; column `k`
/// only needs `H_i` with `i ≤ k`).
fn build_j<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>) {
    let (nz, q) = (ws.nz.min(C), ws.q.min(C));
    for k in 0..nz {
        let col = &mut ws.jt[k];
        zero_z::<T, N, C>(col, nz);
        col[k] = T::ONE;
        let top = if k + 1 < q { k + 1 } else { q };
        for i in (0..top).rev() {
            reflect::<T, N, C>(&ws.hh, &ws.hb, i, nz, col);
        }
        for (v, di) in col.iter_mut().zip(ws.dinv.iter()).take(nz) {
            *v *= *di;
        }
    }
    ws.j_ready = true;
}

/// The most violated inequality side or bound not in the active set (beyond
/// `FEASIBLE_TOL`), as `(constraint, side)`.
fn most_violated<T: Real, const N: usize, const C: usize>(
    ws: &Workspace<N, C, T>,
) -> Option<(usize, i8)> {
    let m = ws.m;
    let ncon = (m + N).min(C);
    let mut xnorm = T::ZERO;
    for v in ws.z.iter().take(N) {
        xnorm += abs(*v);
    }
    let mut best: Option<(usize, i8)> = None;
    let mut worst = T::ZERO;
    for c in 0..ncon {
        let (lo, up) = (ws.lo[c], ws.up[c]);
        if ws.sel[c] != 0 || lo == up {
            continue;
        }
        let (v, mag) = if c < m {
            let sv = ws.z.get(ws.slack[c]).copied().unwrap_or(T::ZERO);
            (ndot(ws, c, T::ONE, &ws.z), xnorm + abs(sv))
        } else {
            let x = ws.z.get(c - m).copied().unwrap_or(T::ZERO);
            (x, abs(x))
        };
        let s_lo = v - lo;
        if s_lo < -T::FEASIBLE_TOL * (abs(lo) + mag) && s_lo < worst {
            worst = s_lo;
            best = Some((c, -1));
        }
        let s_up = up - v;
        if s_up < -T::FEASIBLE_TOL * (abs(up) + mag) && s_up < worst {
            worst = s_up;
            best = Some((c, 1));
        }
    }
    best
}

/// Writes `D⁻¹ n_c` (constraint `c` in `z` space, scaled by `1/√h`) to
/// `col[..nz]`.
fn scaled_normal<T: Real, const N: usize, const C: usize>(
    a: &[[T; N]; C],
    slack: &[usize; C],
    dinv: &[T; C],
    m: usize,
    nz: usize,
    c: usize,
    col: &mut [T; C],
) {
    if c < m {
        if let (Some(dst), Some(row), Some(di)) = (col.get_mut(..N), a.get(c), dinv.get(..N)) {
            for ((v, a), di) in dst.iter_mut().zip(row).zip(di) {
                *v = *a * *di;
            }
        }
        zero_in(col, N, nz);
        let s = slack.get(c).copied().unwrap_or(C);
        if let (Some(v), Some(di)) = (col.get_mut(s), dinv.get(s)) {
            *v = -*di;
        }
    } else {
        zero_z::<T, N, C>(col, nz);
        if let (Some(v), Some(di)) = (col.get_mut(c - m), dinv.get(c - m)) {
            *v = *di;
        }
    }
}

/// Solves `S y = r` in place (`y` in `rv`, overwritten from `r`) with the
/// Cholesky factor `S = L Lᵀ` of [`schur_path`] (`L` in the rows of `hh`,
/// `1/L_kk` in `hb`).
fn schur_solve<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>, q: usize) {
    let q = q.min(C);
    for k in 0..q {
        let (Some(l), Some(y)) = (ws.hh[k].get(..k), ws.rv.get(..k)) else {
            return;
        };
        ws.rv[k] = (ws.rv[k] - dot(l, y)) * ws.hb[k];
    }
    for k in (0..q).rev() {
        let mut s = ws.rv[k];
        for l in k + 1..q {
            s -= ws.hh[l][k] * ws.rv[l];
        }
        ws.rv[k] = s * ws.hb[k];
    }
}

/// The fast path for the common case: the equality rows (and fixed bounds)
/// only, by the Schur complement `S = N D⁻² Nᵀ` (`D = diag(√h)`) and its
/// Cholesky factor, `z = D⁻² Nᵀ S⁻¹ b`, with one step of iterative
/// refinement. Returns `false` (and leaves the work to the orthogonal
/// method) when there are more equalities than unknowns, a pivot is below
/// `SCHUR_PIVOT_TOL` times its diagonal entry (nearly dependent rows, where
/// `S` squares a bad conditioning), or the residual before refinement
/// exceeds `SCHUR_RESIDUAL_TOL`.
fn schur_path<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>) -> bool {
    let (m, nz) = (ws.m, ws.nz.min(C));
    let ncon = (m + N).min(C);
    let mut q = 0;
    for c in 0..ncon {
        if ws.lo[c] != ws.up[c] {
            continue;
        }
        if q >= nz {
            return false;
        }
        scaled_normal(&ws.a, &ws.slack, &ws.dinv, m, nz, c, &mut ws.rt[q]);
        ws.act[q] = c;
        q += 1;
    }
    // Row k of L: L_kl = (S_kl - Σ_{p<l} L_kp L_lp) / L_ll.
    for k in 0..q {
        let skk = dot_z::<T, N, C>(&ws.rt[k], &ws.rt[k], nz);
        for l in 0..k {
            let s = dot_z::<T, N, C>(&ws.rt[k], &ws.rt[l], nz);
            let (Some(lk), Some(ll)) = (ws.hh[k].get(..l), ws.hh[l].get(..l)) else {
                return false;
            };
            ws.hh[k][l] = (s - dot(lk, ll)) * ws.hb[l];
        }
        let Some(lk) = ws.hh[k].get(..k) else {
            return false;
        };
        let pivot = skk - dot(lk, lk);
        let regular = pivot > T::SCHUR_PIVOT_TOL * skk;
        if !regular {
            return false;
        }
        let lkk = T::sqrt(pivot);
        ws.hh[k][k] = lkk;
        ws.hb[k] = T::ONE / lkk;
    }
    // z = D⁻¹ B S⁻¹ b with the columns B = D⁻¹ Nᵀ in rt, then refine once.
    zero_z::<T, N, C>(&mut ws.z, nz);
    for step in 0..2 {
        let mut ok = true;
        for k in 0..q {
            let c = ws.act[k];
            // `c` is a constraint index (below `m + N ≤ C`); `get` keeps
            // the bound check from being a panic path.
            let Some(&b) = ws.lo.get(c) else {
                return false;
            };
            let r = b - ndot(ws, c, T::ONE, &ws.z);
            if step == 1 {
                ok &= abs(r) <= T::SCHUR_RESIDUAL_TOL * (abs(b) + nabs(ws, c, &ws.z));
            }
            ws.rv[k] = r;
        }
        if !ok {
            return false;
        }
        schur_solve(ws, q);
        zero_z::<T, N, C>(&mut ws.w, nz);
        for k in 0..q {
            axpy_z::<T, N, C>(&mut ws.w, ws.rv[k], &ws.rt[k], nz);
        }
        for ((z, w), di) in
            ws.z.iter_mut()
                .zip(ws.w.iter())
                .zip(ws.dinv.iter())
                .take(nz)
        {
            *z += *w * *di;
        }
    }
    true
}

/// The dual active-set method on the data in `ws` (see [`solve`]). Adds to
/// `iterations`; sets `rank_deficient` when a dependent equality is skipped.
fn run<T: Real, const N: usize, const C: usize>(
    ws: &mut Workspace<N, C, T>,
    max_iter: u32,
    iterations: &mut u32,
    rank_deficient: &mut bool,
) -> Outcome {
    if schur_path(ws) && most_violated(ws).is_none() {
        return Outcome::Optimal;
    }
    if !equality_phase(ws, rank_deficient) {
        return Outcome::Infeasible;
    }
    // Inequality sides and bounds, Goldfarb-Idnani.
    let mut count: u32 = 0;
    let mut pending: Option<(usize, i8)> = None;
    loop {
        let (p, side) = match pending {
            Some(ps) => ps,
            None => {
                let best = most_violated(ws);
                let Some(ps) = best else {
                    *iterations = iterations.saturating_add(count);
                    return Outcome::Optimal;
                };
                if let Some(u) = ws.u.get_mut(ws.q) {
                    *u = T::ZERO;
                }
                pending = Some(ps);
                ps
            }
        };
        if count >= max_iter {
            *iterations = iterations.saturating_add(count);
            return Outcome::Capped;
        }
        if !ws.j_ready {
            build_j(ws);
        }
        let (sign, b) = orient(ws, p, side);
        let (all, free) = compute_d(ws, p, sign);
        let q = ws.q;
        let independent = free > T::DEPENDENT_TOL * all;
        let mut dependent = q >= ws.nz || !independent;
        let mut ndir = T::ZERO;
        if !dependent {
            compute_dir(ws);
            ndir = ndot(ws, p, sign, &ws.dir);
            let positive = ndir > T::ZERO;
            dependent = !positive;
        }
        compute_rv(ws);
        // Partial (dual) step: the first active inequality whose multiplier
        // would reach zero.
        let mut t1 = T::INFINITY;
        let mut drop = None;
        for k in 0..q.min(C) {
            let sk = ws.sel.get(ws.act[k]).copied().unwrap_or(0);
            if (sk == 1 || sk == -1) && ws.rv[k] > T::ZERO {
                let ratio = ws.u[k] / ws.rv[k];
                if ratio < t1 {
                    t1 = ratio;
                    drop = Some(k);
                }
            }
        }
        let s = ndot(ws, p, sign, &ws.z) - b;
        let t2 = if dependent { T::INFINITY } else { -s / ndir };
        count += 1;
        let Some(l) = drop.filter(|_| t1 < t2) else {
            if !t2.is_finite() {
                *iterations = iterations.saturating_add(count);
                return Outcome::Infeasible;
            }
            // Full step: constraint p becomes active.
            axpy_z::<T, N, C>(&mut ws.z, t2, &ws.dir, ws.nz);
            for k in 0..q.min(C) {
                ws.u[k] -= t2 * ws.rv[k];
            }
            if q < C {
                ws.u[q] += t2;
            }
            add_constraint(ws, p, side);
            pending = None;
            continue;
        };
        // Partial step, then drop constraint l and retry p.
        if !dependent {
            axpy_z::<T, N, C>(&mut ws.z, t1, &ws.dir, ws.nz);
        }
        for k in 0..q.min(C) {
            ws.u[k] -= t1 * ws.rv[k];
        }
        if q < C {
            ws.u[q] += t1;
        }
        delete_constraint(ws, l);
    }
}

/// Iterative refinement on the active set: `z += J₁ R⁻ᵀ (b_A - N_Aᵀ z)`
/// (keeps `z` in the range of `H⁻¹ N_A`, i.e. optimal, and makes the active
/// constraints hold to rounding).
fn refine<T: Real, const N: usize, const C: usize>(ws: &mut Workspace<N, C, T>) {
    let (nz, q) = (ws.nz.min(C), ws.q.min(C));
    for _ in 0..REFINE_STEPS {
        // rv = R⁻ᵀ residual (forward substitution).
        for i in 0..q {
            let c = ws.act[i];
            let side = ws.sel.get(c).copied().unwrap_or(0);
            let (sign, b) = orient(ws, c, side);
            let mut s = b - ndot(ws, c, sign, &ws.z);
            for k in 0..i {
                s -= ws.rt[i][k] * ws.rv[k];
            }
            ws.rv[i] = s / ws.rt[i][i];
        }
        for k in 0..q {
            let y = ws.rv[k];
            if !y.is_finite() {
                return;
            }
            axpy_z::<T, N, C>(&mut ws.z, y, &ws.jt[k], nz);
        }
    }
}

/// The activity flag [`solve`] reports for a row value `v` (or a bound's
/// unknown) with sides `lo`, `up` and largest coefficient `amax` (1 for a
/// bound or a zero row): `-1`/`1` when `v` is within
/// `ACTIVE_TOL · max(amax, |side|)` of its lower/upper side, `0` otherwise
/// or for an equality (the reference's rule). With `amax` the largest
/// coefficient of the (power-of-two) equilibrated row this is
/// `ACTIVE_TOL · max(1, |side|)` on the row divided by `‖a_i‖∞` exactly;
/// it is unchanged when `v`, the sides and `amax` are scaled by one power
/// of two, so it also serves rows that are not equilibrated (generated
/// fast paths).
#[inline(always)]
#[must_use]
pub fn side_activity<T: Real>(v: T, lo: T, up: T, amax: T) -> i8 {
    if lo == up {
        return 0;
    }
    let near = |side: T, dist: T| {
        side.is_finite() && dist <= T::ACTIVE_TOL * if abs(side) > amax { abs(side) } else { amax }
    };
    let (d_up, d_lo) = (up - v, v - lo);
    match (near(up, d_up), near(lo, d_lo)) {
        (true, true) if d_lo < d_up => -1,
        (true, _) => 1,
        (false, true) => -1,
        (false, false) => 0,
    }
}

/// Solves the weighted, regularized least-squares QP of one tick:
///
/// ```text
/// minimize   ½ Σ_soft w_i s_i² + ½ Σ_j reg_j x_j²
/// subject to row_lower_i ≤ a_i·x ≤ row_upper_i        (hard rows)
///            row_lower_i ≤ a_i·x − s_i ≤ row_upper_i  (soft rows)
///            x_lower_j ≤ x_j ≤ x_upper_j              (bounds)
/// ```
///
/// (the formulation of `tfa_codegen::qp`, whose clarabel-based solver is the
/// reference this is tested against). `C` must be at least `M + N`;
/// `work` is scratch storage. Never panics; the returned `x` is always
/// finite (see [`Status`] for what the flags mean).
///
/// # Method
///
/// Rows are first equilibrated: divided by the power of two at or below
/// `‖a_i‖∞` (exact, so equilibration adds no rounding; a zero row is left
/// alone), so that rows in newtons and in metres compare; everything
/// reported is in the caller's units. Every soft row with a finite side
/// gets a slack variable (scaled with its row), giving a strictly convex QP
/// in `z = [x; s]` with the *diagonal* Hessian `H = D² = diag(reg, w_i σ_i²)`
/// and no linear term, whose unconstrained minimum is `z = 0`. Diagonal
/// entries below `1e-12` times the largest are raised to that floor
/// (`rank_deficient`).
///
/// 1. **Fast path** (the common tick: no bound or inequality side active).
///    The equality rows (hard and soft) and fixed bounds alone are solved by
///    the range-space method: the Schur complement `S = N D⁻² Nᵀ` of their
///    normals, its Cholesky factor, `z = D⁻² Nᵀ S⁻¹ b` (optimal for them by
///    construction) and one step of iterative refinement. If every other
///    side and bound holds (to `1e-12` relative) this is the solution, found
///    in straight loops with no iteration. The fast path is abandoned (for
///    step 2) when a Cholesky pivot is below `1e-8` times its diagonal entry
///    (nearly dependent rows: `S` squares their conditioning), when the
///    residual after the first solve exceeds `1e-9` relative, when there are
///    more equalities than variables, or when some side is violated.
/// 2. **Equalities, orthogonally.** The same equalities by a Householder QR
///    `D⁻¹ Nᵀ = Q [R; 0]` (never squaring the conditioning), one row at a
///    time: a row whose scaled normal depends on the previous ones (`sin²`
///    of the angle below `1e-20`) is skipped if its residual is below `1e-9`
///    relative (`rank_deficient`), otherwise the problem is infeasible.
///    `z = D⁻¹ Q [R⁻ᵀ b; 0]`.
/// 3. **Inequalities**: the dual active-set method of Goldfarb and Idnani
///    (Math. Programming 27, 1983; as in `quadprog`), which starts from the
///    optimum on the equalities and keeps `J = D⁻¹ Q` and `R`. Repeatedly,
///    the most violated inequality side or bound (beyond `1e-12` relative)
///    is added: a step along `J₂ d₂` (the null space of the active set) of
///    the length that satisfies it, cut short by the first active
///    inequality whose multiplier would turn negative (that one is dropped,
///    by Givens rotations, and the step resumed); an addition updates `J`
///    and `R` by one Householder reflection (`O(nz²)`, `nz = N +` slacks).
///    Every iterate is optimal for its active set; the loop ends when no
///    side is violated. A violated side that depends on the active set and
///    cannot be reached by dropping constraints proves infeasibility. The
///    final active set's equations are then refined twice
///    (`z += J₁ R⁻ᵀ (b_A − N_Aᵀ z)`).
///
/// Finally `x` is clamped to the bounds (an active bound then holds exactly).
///
/// # Termination
///
/// In exact arithmetic the dual objective increases strictly with every
/// addition, so no active set repeats and step 3 terminates. In any case
/// every loop is bounded: steps 1 and 2 by `M + N`, step 3 by `max_iter`
/// active-set changes (additions and removals). When `max_iter` is reached
/// `iteration_cap` is set and `x` is the last iterate (the equalities and
/// active sides hold), clamped to the bounds. Each active side or bound at
/// the solution usually costs one change; the tests see at most 12 changes
/// for `N = 8`, 21 for `N = 6, M = 8` ranges, 78 for `N = 50, M = 60` with
/// many active sides, so `max_iter = 2 (M + N)` (or more) is a safe choice.
///
/// # Infeasibility
///
/// If the hard rows and bounds cannot all hold, the problem is solved again
/// (with a fresh `max_iter` budget; `iterations` counts both runs) with
/// every hard row made soft, with a weight of `1e6` times the largest
/// regularization or soft weight on the violation of the row divided by
/// `‖a_i‖∞`; the bounds stay hard. That problem is always feasible; its
/// solution is returned with `infeasible` set. Rows or bounds with
/// `lower > upper` are replaced by their midpoint (as equalities) and
/// flagged `infeasible` too.
///
/// # Accuracy
///
/// On the tests' random problems (`tests/tests/dense_qp.rs`), `x` agrees
/// with an independent dense solution of the KKT system on its active set
/// to `≤ 1e-12` relative, and with the reference to `≤ 3e-10` (the
/// reference's own accuracy) where the reference's active-set polish
/// succeeded. The activity flags follow the reference's rule: a side is
/// active when the row value divided by `‖a_i‖∞` (for a soft row: clamped
/// into `[lower, upper]`) is within `1e-7 · max(1, |side|)` of its side.
pub fn solve<T: Real, const N: usize, const M: usize, const C: usize>(
    p: &Problem<N, M, T>,
    max_iter: u32,
    work: &mut Workspace<N, C, T>,
) -> Solution<N, M, T> {
    let mut sol = Solution::new();
    if C < M.saturating_add(N) {
        sol.status.size_error = true;
        sol.status.infeasible = true;
        return sol;
    }
    let (valid, floored, conflict) = setup(p, work, false);
    if !valid {
        sol.status.invalid_input = true;
        sol.status.infeasible = true;
        return sol;
    }
    let st = &mut sol.status;
    st.rank_deficient = floored;
    st.infeasible = conflict;
    let mut outcome = run(work, max_iter, &mut st.iterations, &mut st.rank_deficient);
    if outcome == Outcome::Infeasible {
        st.infeasible = true;
        let (_, floored, _) = setup(p, work, true);
        st.rank_deficient |= floored;
        outcome = run(work, max_iter, &mut st.iterations, &mut st.rank_deficient);
    }
    match outcome {
        // Without inequality changes z is the direct QR solution already.
        Outcome::Optimal if work.j_ready => refine(work),
        Outcome::Optimal => {}
        Outcome::Capped => st.iteration_cap = true,
        Outcome::Infeasible => {}
    }
    let mut finite = true;
    for j in 0..N {
        let (lo, hi) = (work.lo[M + j], work.up[M + j]);
        let mut v = work.z[j];
        if v < lo {
            v = lo;
        }
        if v > hi {
            v = hi;
        }
        finite &= v.is_finite();
        sol.x[j] = v;
    }
    if !finite {
        sol.x = [T::ZERO; N];
        sol.status.infeasible = true;
    }
    let mut any = false;
    for i in 0..M {
        let (lo, up) = (work.lo[i], work.up[i]);
        let mut v = dot(&work.a[i], &sol.x);
        if work.slack[i] < C {
            // A row with a slack counts as active beyond its side.
            if v < lo {
                v = lo;
            }
            if v > up {
                v = up;
            }
        }
        sol.row_active[i] = side_activity(v, lo, up, work.amax[i]);
        any |= sol.row_active[i] != 0;
    }
    for j in 0..N {
        sol.bound_active[j] = side_activity(sol.x[j], work.lo[M + j], work.up[M + j], T::ONE);
        any |= sol.bound_active[j] != 0;
    }
    sol.status.bounds_active = any;
    sol
}
