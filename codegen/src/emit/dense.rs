// Fixed-size dense solver of the weighted, regularized least-squares QP of
// the task function approach (paper II-C, eq. 15 and 20).
//
// The code generator pastes this file verbatim into every generated
// controller (inside a `mod solve { ... }`), so it is self-contained: `core`
// and `libm::sqrt` only, no `std`, no `alloc`, no `unsafe`, no panicking
// paths (every loop is bounded by a const size or by `max_iter`, every
// runtime index is checked or provably below a const size), no recursion.
// It is also compiled and tested as the normal module
// `tfa_codegen::emit::dense` (tests: `codegen/tests/dense_qp.rs`).

/// Two constraint normals are linearly dependent when `sin²` of their angle
/// (in the metric of the inverse Hessian) is below this.
const DEPENDENT_TOL: f64 = 1e-20;
/// A dependent equality row is consistent (and skipped) when its residual is
/// below this, relative to `|side| + Σ|a_j x_j|` of its equilibrated row.
const CONSISTENT_TOL: f64 = 1e-9;
/// An inequality side or bound counts as violated (and is added to the
/// active set) beyond this, relative to `|side| + ‖x‖₁ + |slack|` (rows are
/// equilibrated, so every coefficient is at most 1 in magnitude).
const FEASIBLE_TOL: f64 = 1e-12;
/// Diagonal Hessian entries below this times the largest one are raised to
/// it (and `rank_deficient` is set).
const HESSIAN_FLOOR: f64 = 1e-12;
/// In the least-violation compromise for infeasible hard constraints, the
/// weight of a hard row's violation (on the equilibrated row) relative to
/// the largest regularization or soft weight.
const RELAX_WEIGHT: f64 = 1e6;
/// Iterative refinement steps on the final active set.
const REFINE_STEPS: usize = 2;
/// Activity reporting: a side is active when the (equilibrated) row value is
/// within `ACTIVE_TOL · max(1, |side|)` of it (the reference's rule).
const ACTIVE_TOL: f64 = 1e-7;

/// The QP data of one tick, for [`solve`]: `N` unknowns, `M` rows.
///
/// Row `i` is `lower[i] ≤ a[i] · x ≤ upper[i]` (an equality when
/// `lower == upper`, one-sided with an infinite side, no effect with both
/// sides infinite); it is hard when `hard[i]`, otherwise it may be violated
/// by a slack `s_i` at cost `½ weight[i] s_i²`. The bounds are
/// `lo[j] ≤ x_j ≤ hi[j]` (`±∞` for none) and the regularization adds
/// `½ reg[j] x_j²` (normally `μ r_j` with `μ ≈ 1e-5`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Problem<const N: usize, const M: usize> {
    /// The coefficients of the rows.
    pub a: [[f64; N]; M],
    /// The lower sides of the rows (`-∞` for none).
    pub lower: [f64; M],
    /// The upper sides of the rows (`+∞` for none).
    pub upper: [f64; M],
    /// Whether each row is hard (exact) rather than soft (weighted).
    pub hard: [bool; M],
    /// The weights of the soft rows (finite, `> 0`; ignored for hard rows).
    pub weight: [f64; M],
    /// The lower bounds of the unknowns (`-∞` for none).
    pub lo: [f64; N],
    /// The upper bounds of the unknowns (`+∞` for none).
    pub hi: [f64; N],
    /// The regularization `reg_j ≥ 0` of each unknown.
    pub reg: [f64; N],
}

impl<const N: usize, const M: usize> Problem<N, M> {
    /// All coefficients zero, every row hard without sides (inactive), no
    /// bounds, unit weights and zero regularization (which [`solve`] floors
    /// and flags: set `reg` before solving).
    pub const fn new() -> Self {
        Self {
            a: [[0.0; N]; M],
            lower: [f64::NEG_INFINITY; M],
            upper: [f64::INFINITY; M],
            hard: [true; M],
            weight: [1.0; M],
            lo: [f64::NEG_INFINITY; N],
            hi: [f64::INFINITY; N],
            reg: [0.0; N],
        }
    }
}

impl<const N: usize, const M: usize> Default for Problem<N, M> {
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
    /// Dependent hard rows were met (a consistent dependent equality row was
    /// skipped), or a regularization below `1e-12` times the largest
    /// diagonal weight was raised to that floor.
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
pub struct Solution<const N: usize, const M: usize> {
    /// The unknowns (always finite).
    pub x: [f64; N],
    /// Per row: `-1` at (or, for a soft row, below) its lower side, `+1` at
    /// (or above) its upper side, `0` inactive or an equality row.
    pub row_active: [i8; M],
    /// Per unknown: `-1` at its lower bound, `+1` at its upper bound, `0`
    /// inactive or fixed (`lo == hi`).
    pub bound_active: [i8; N],
    /// Flags and iteration count.
    pub status: Status,
}

impl<const N: usize, const M: usize> Solution<N, M> {
    /// `x = 0`, nothing active, all flags clear.
    pub const fn new() -> Self {
        Self {
            x: [0.0; N],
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

impl<const N: usize, const M: usize> Default for Solution<N, M> {
    fn default() -> Self {
        Self::new()
    }
}

/// Fixed-size storage of [`solve`] for `N` unknowns and `C ≥ M + N` (rows
/// plus bounds; the generator passes `C = M + N`). It holds no state between
/// calls that affects the result; keep one per problem size, e.g. in the
/// controller struct (its size is about `2 C² + C (N + 10)` words).
#[derive(Clone, Debug)]
pub struct Workspace<const N: usize, const C: usize> {
    /// Equilibrated rows (first `m` used).
    a: [[f64; N]; C],
    /// Equilibrated lower sides of the rows, then the lower bounds.
    lo: [f64; C],
    /// Equilibrated upper sides of the rows, then the upper bounds.
    up: [f64; C],
    /// Per row, the index of its slack in `z`, or `C` for none.
    slack: [usize; C],
    /// Diagonal of the Hessian in `z = [x; slacks]`.
    h: [f64; C],
    /// The iterate `z`.
    z: [f64; C],
    /// Columns of `J = L⁻ᵀ Q` (`H = L Lᵀ`, `L⁻¹ N_active = Q [R; 0]`).
    jt: [[f64; C]; C],
    /// Columns of the upper triangular `R`.
    rt: [[f64; C]; C],
    /// `Jᵀ n` of the constraint being added.
    d: [f64; C],
    /// The primal step direction `J₂ d₂`.
    dir: [f64; C],
    /// `R⁻¹ d₁`, the change of the active multipliers per unit step.
    rv: [f64; C],
    /// Multipliers by active position (position `q`: the pending one).
    u: [f64; C],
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
}

impl<const N: usize, const C: usize> Workspace<N, C> {
    /// Zeroed storage.
    pub const fn new() -> Self {
        Self {
            a: [[0.0; N]; C],
            lo: [0.0; C],
            up: [0.0; C],
            slack: [C; C],
            h: [0.0; C],
            z: [0.0; C],
            jt: [[0.0; C]; C],
            rt: [[0.0; C]; C],
            d: [0.0; C],
            dir: [0.0; C],
            rv: [0.0; C],
            u: [0.0; C],
            act: [0; C],
            sel: [0; C],
            m: 0,
            nz: 0,
            q: 0,
        }
    }
}

impl<const N: usize, const C: usize> Default for Workspace<N, C> {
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

fn abs(v: f64) -> f64 {
    if v < 0.0 { -v } else { v }
}

/// `sign · n_c · v` where `n_c` is constraint `c` in `z` space: an
/// equilibrated row with `-1` at its slack (rows `c < m`), or the unit
/// vector of unknown `c - m` (bounds).
fn ndot<const N: usize, const C: usize>(
    ws: &Workspace<N, C>,
    c: usize,
    sign: f64,
    v: &[f64; C],
) -> f64 {
    if c < ws.m {
        let Some(row) = ws.a.get(c) else {
            return 0.0;
        };
        let mut s = 0.0;
        for (a, x) in row.iter().zip(v.iter()) {
            s += a * x;
        }
        if let Some(sv) = ws.slack.get(c).and_then(|&k| v.get(k)) {
            s -= sv;
        }
        sign * s
    } else {
        sign * v.get(c - ws.m).copied().unwrap_or(0.0)
    }
}

/// `Σ |n_c,k v_k|` over the unknowns and the slack of constraint `c`.
fn nabs<const N: usize, const C: usize>(ws: &Workspace<N, C>, c: usize, v: &[f64; C]) -> f64 {
    if c < ws.m {
        let Some(row) = ws.a.get(c) else {
            return 0.0;
        };
        let mut s = 0.0;
        for (a, x) in row.iter().zip(v.iter()) {
            s += abs(a * x);
        }
        if let Some(sv) = ws.slack.get(c).and_then(|&k| v.get(k)) {
            s += abs(*sv);
        }
        s
    } else {
        abs(v.get(c - ws.m).copied().unwrap_or(0.0))
    }
}

/// Orientation of constraint `c` with side `side` as `sign · n_c · z ≥ b`:
/// `(sign, b)`. Side `1` is the upper side, anything else the lower side
/// (equalities use the lower side, which equals the upper one).
fn orient<const N: usize, const C: usize>(ws: &Workspace<N, C>, c: usize, side: i8) -> (f64, f64) {
    if side == 1 {
        (-1.0, -ws.up.get(c).copied().unwrap_or(0.0))
    } else {
        (1.0, ws.lo.get(c).copied().unwrap_or(0.0))
    }
}

/// Givens rotation `(c, s, h)` with `c a + s b = h`, `c b - s a = 0`.
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let m = if abs(a) > abs(b) { abs(a) } else { abs(b) };
    if m == 0.0 {
        return (1.0, 0.0, 0.0);
    }
    let (x, y) = (a / m, b / m);
    let h = m * libm::sqrt(x * x + y * y);
    (a / h, b / h, h)
}

/// Columns `i < k` of `jt`: `(col_i, col_k) ← (c col_i + s col_k, c col_k -
/// s col_i)` over the first `len` entries.
fn rotate_columns<const C: usize>(
    jt: &mut [[f64; C]; C],
    i: usize,
    k: usize,
    c: f64,
    s: f64,
    len: usize,
) {
    let Some((left, right)) = jt.split_at_mut_checked(k) else {
        return;
    };
    let (Some(ci), Some(ck)) = (left.get_mut(i), right.first_mut()) else {
        return;
    };
    for (x, y) in ci.iter_mut().zip(ck.iter_mut()).take(len) {
        let (a, b) = (*x, *y);
        *x = c * a + s * b;
        *y = c * b - s * a;
    }
}

/// `d = Jᵀ (sign n_c)`; returns `(‖d‖², ‖d₂‖²)` with `d₂ = d[q..nz]`.
fn compute_d<const N: usize, const C: usize>(
    ws: &mut Workspace<N, C>,
    c: usize,
    sign: f64,
) -> (f64, f64) {
    let (nz, q) = (ws.nz, ws.q);
    let (mut all, mut free) = (0.0, 0.0);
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
fn compute_dir<const N: usize, const C: usize>(ws: &mut Workspace<N, C>) {
    let nz = ws.nz.min(C);
    for v in ws.dir.iter_mut().take(nz) {
        *v = 0.0;
    }
    for k in ws.q..nz {
        let dk = ws.d[k];
        if dk == 0.0 {
            continue;
        }
        for (v, j) in ws.dir.iter_mut().zip(ws.jt[k].iter()).take(nz) {
            *v += dk * j;
        }
    }
}

/// `rv = R⁻¹ d₁` (back substitution).
fn compute_rv<const N: usize, const C: usize>(ws: &mut Workspace<N, C>) {
    let q = ws.q.min(C);
    for i in (0..q).rev() {
        let mut s = ws.d[i];
        for k in i + 1..q {
            s -= ws.rt[k][i] * ws.rv[k];
        }
        ws.rv[i] = s / ws.rt[i][i];
    }
}

/// Appends constraint `c` (side `side`) to the active set, with `d = Jᵀ n`
/// computed for it; needs `q < nz`.
fn add_constraint<const N: usize, const C: usize>(ws: &mut Workspace<N, C>, c: usize, side: i8) {
    let (nz, q) = (ws.nz.min(C), ws.q);
    if q >= nz {
        return;
    }
    for k in (q + 1..nz).rev() {
        let b = ws.d[k];
        if b == 0.0 {
            continue;
        }
        let (cs, sn, h) = givens(ws.d[q], b);
        ws.d[q] = h;
        ws.d[k] = 0.0;
        rotate_columns(&mut ws.jt, q, k, cs, sn, nz);
    }
    for (r, d) in ws.rt[q].iter_mut().zip(ws.d.iter()).take(q + 1) {
        *r = *d;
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
#[allow(clippy::needless_range_loop)]
fn delete_constraint<const N: usize, const C: usize>(ws: &mut Workspace<N, C>, l: usize) {
    let (nz, q) = (ws.nz.min(C), ws.q);
    if l >= q {
        return;
    }
    if let Some(s) = ws.sel.get_mut(ws.act[l]) {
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
        if b == 0.0 {
            continue;
        }
        let (cs, sn, h) = givens(a, b);
        ws.rt[j][j] = h;
        ws.rt[j][j + 1] = 0.0;
        for k in j + 1..q {
            let (x, y) = (ws.rt[k][j], ws.rt[k][j + 1]);
            ws.rt[k][j] = cs * x + sn * y;
            ws.rt[k][j + 1] = cs * y - sn * x;
        }
        rotate_columns(&mut ws.jt, j, j + 1, cs, sn, nz);
    }
}

/// Fills the workspace from the problem (equilibration, slacks, Hessian,
/// `J = L⁻ᵀ`, `z = 0`). In `relaxed` mode every hard row with a finite side
/// also gets a slack (the least-violation compromise). Returns
/// `(rank_deficient, conflicting_sides)`.
#[allow(clippy::needless_range_loop)]
fn setup<const N: usize, const M: usize, const C: usize>(
    p: &Problem<N, M>,
    ws: &mut Workspace<N, C>,
    relaxed: bool,
) -> (bool, bool) {
    let mut conflict = false;
    ws.m = M;
    ws.q = 0;
    let mut nz = N;
    // Regularization first, then one slack per soft row with a finite side.
    let mut hmax = 0.0;
    for j in 0..N {
        ws.h[j] = p.reg[j];
        if p.reg[j] > hmax {
            hmax = p.reg[j];
        }
    }
    for i in 0..M {
        let mut norm = 0.0;
        for &v in p.a[i].iter() {
            if abs(v) > norm {
                norm = abs(v);
            }
        }
        let mut inv = 1.0 / norm;
        if !inv.is_finite() {
            inv = 1.0;
        }
        for (dst, &v) in ws.a[i].iter_mut().zip(p.a[i].iter()) {
            *dst = v * inv;
        }
        let (mut lo, mut up) = (p.lower[i] * inv, p.upper[i] * inv);
        if lo > up {
            conflict = true;
            lo = 0.5 * lo + 0.5 * up;
            up = lo;
        }
        ws.lo[i] = lo;
        ws.up[i] = up;
        ws.slack[i] = C;
        let has_side = lo.is_finite() || up.is_finite();
        if has_side && !p.hard[i] && nz < C {
            let scale = 1.0 / inv;
            let hk = p.weight[i] * scale * scale;
            ws.h[nz] = hk;
            if hk.is_finite() && hk > hmax {
                hmax = hk;
            }
            ws.slack[i] = nz;
            nz += 1;
        }
    }
    if relaxed {
        let weight = RELAX_WEIGHT * if hmax > 0.0 { hmax } else { 1.0 };
        for i in 0..M {
            let has_side = ws.lo[i].is_finite() || ws.up[i].is_finite();
            if p.hard[i] && has_side && nz < C {
                ws.h[nz] = weight;
                ws.slack[i] = nz;
                nz += 1;
            }
        }
    }
    for j in 0..N {
        let (mut lo, mut hi) = (p.lo[j], p.hi[j]);
        if lo > hi {
            conflict = true;
            lo = 0.5 * lo + 0.5 * hi;
            hi = lo;
        }
        if let (Some(l), Some(u)) = (ws.lo.get_mut(M + j), ws.up.get_mut(M + j)) {
            *l = lo;
            *u = hi;
        }
    }
    let floor = HESSIAN_FLOOR
        * if hmax > 0.0 && hmax.is_finite() {
            hmax
        } else {
            1.0
        };
    let mut floored = false;
    let nz = nz.min(C);
    ws.nz = nz;
    for k in 0..nz {
        // `!(h >= floor)` also catches NaN.
        if !(ws.h[k] >= floor) {
            ws.h[k] = floor;
            floored = true;
        }
        for v in ws.jt[k].iter_mut().take(nz) {
            *v = 0.0;
        }
        ws.jt[k][k] = 1.0 / libm::sqrt(ws.h[k]);
        ws.z[k] = 0.0;
    }
    for s in ws.sel.iter_mut() {
        *s = 0;
    }
    (floored, conflict)
}

/// The dual active-set method on the data in `ws` (see [`solve`]). Adds to
/// `iterations`; sets `rank_deficient` when a dependent equality is skipped.
fn run<const N: usize, const C: usize>(
    ws: &mut Workspace<N, C>,
    max_iter: u32,
    iterations: &mut u32,
    rank_deficient: &mut bool,
) -> Outcome {
    let m = ws.m;
    let ncon = (m + N).min(C);
    // Equality rows (hard and soft) and fixed bounds: always active.
    for c in 0..ncon {
        if ws.lo[c] != ws.up[c] {
            continue;
        }
        let (sign, b) = orient(ws, c, 0);
        let (all, free) = compute_d(ws, c, sign);
        let s = ndot(ws, c, sign, &ws.z) - b;
        if ws.q >= ws.nz || !(free > DEPENDENT_TOL * all) {
            let mag = abs(b) + nabs(ws, c, &ws.z);
            if abs(s) <= CONSISTENT_TOL * mag {
                *rank_deficient = true;
                ws.sel[c] = 3;
                continue;
            }
            return Outcome::Infeasible;
        }
        compute_dir(ws);
        let t = -s / ndot(ws, c, sign, &ws.dir);
        for (z, d) in ws.z.iter_mut().zip(ws.dir.iter()).take(ws.nz) {
            *z += t * d;
        }
        ws.u[ws.q] = t;
        add_constraint(ws, c, 2);
    }
    // Inequality sides and bounds, Goldfarb-Idnani.
    let mut count: u32 = 0;
    let mut pending: Option<(usize, i8)> = None;
    loop {
        let (p, side) = match pending {
            Some(ps) => ps,
            None => {
                let mut xnorm = 0.0;
                for v in ws.z.iter().take(N) {
                    xnorm += abs(*v);
                }
                let mut best: Option<(usize, i8)> = None;
                let mut worst = 0.0;
                for c in 0..ncon {
                    if ws.sel[c] != 0 || ws.lo[c] == ws.up[c] {
                        continue;
                    }
                    let (v, mag) = if c < m {
                        let slack = ws.slack[c];
                        let sv = ws.z.get(slack).copied().unwrap_or(0.0);
                        (ndot(ws, c, 1.0, &ws.z), xnorm + abs(sv))
                    } else {
                        let x = ws.z.get(c - m).copied().unwrap_or(0.0);
                        (x, abs(x))
                    };
                    let (lo, up) = (ws.lo[c], ws.up[c]);
                    let s_lo = v - lo;
                    if s_lo < -FEASIBLE_TOL * (abs(lo) + mag) && s_lo < worst {
                        worst = s_lo;
                        best = Some((c, -1));
                    }
                    let s_up = up - v;
                    if s_up < -FEASIBLE_TOL * (abs(up) + mag) && s_up < worst {
                        worst = s_up;
                        best = Some((c, 1));
                    }
                }
                let Some(ps) = best else {
                    *iterations = iterations.saturating_add(count);
                    return Outcome::Optimal;
                };
                if let Some(u) = ws.u.get_mut(ws.q) {
                    *u = 0.0;
                }
                pending = Some(ps);
                ps
            }
        };
        if count >= max_iter {
            *iterations = iterations.saturating_add(count);
            return Outcome::Capped;
        }
        let (sign, b) = orient(ws, p, side);
        let (all, free) = compute_d(ws, p, sign);
        let q = ws.q;
        let mut dependent = q >= ws.nz || !(free > DEPENDENT_TOL * all);
        let mut ndir = 0.0;
        if !dependent {
            compute_dir(ws);
            ndir = ndot(ws, p, sign, &ws.dir);
            dependent = !(ndir > 0.0);
        }
        compute_rv(ws);
        // Partial (dual) step: the first active inequality whose multiplier
        // would reach zero.
        let mut t1 = f64::INFINITY;
        let mut drop = None;
        for k in 0..q.min(C) {
            let sk = ws.sel.get(ws.act[k]).copied().unwrap_or(0);
            if (sk == 1 || sk == -1) && ws.rv[k] > 0.0 {
                let ratio = ws.u[k] / ws.rv[k];
                if ratio < t1 {
                    t1 = ratio;
                    drop = Some(k);
                }
            }
        }
        let s = ndot(ws, p, sign, &ws.z) - b;
        let t2 = if dependent { f64::INFINITY } else { -s / ndir };
        count += 1;
        let Some(l) = drop.filter(|_| t1 < t2) else {
            if !t2.is_finite() {
                *iterations = iterations.saturating_add(count);
                return Outcome::Infeasible;
            }
            // Full step: constraint p becomes active.
            for (z, d) in ws.z.iter_mut().zip(ws.dir.iter()).take(ws.nz) {
                *z += t2 * d;
            }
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
            for (z, d) in ws.z.iter_mut().zip(ws.dir.iter()).take(ws.nz) {
                *z += t1 * d;
            }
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
#[allow(clippy::needless_range_loop)]
fn refine<const N: usize, const C: usize>(ws: &mut Workspace<N, C>) {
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
            for (z, j) in ws.z.iter_mut().zip(ws.jt[k].iter()).take(nz) {
                *z += y * j;
            }
        }
    }
}

/// Reference activity rule: `-1`/`1` when `v` is within
/// `ACTIVE_TOL · max(1, |side|)` of its lower/upper side, `0` otherwise or
/// for an equality.
fn activity(v: f64, lo: f64, up: f64) -> i8 {
    if lo == up {
        return 0;
    }
    let near = |side: f64, dist: f64| {
        side.is_finite() && dist <= ACTIVE_TOL * if abs(side) > 1.0 { abs(side) } else { 1.0 }
    };
    let (d_up, d_lo) = (up - v, v - lo);
    match (near(up, d_up), near(lo, d_lo)) {
        (true, true) if d_lo < d_up => -1,
        (true, _) => 1,
        (false, true) => -1,
        (false, false) => 0,
    }
}

fn valid<const N: usize, const M: usize>(p: &Problem<N, M>) -> bool {
    for i in 0..M {
        for v in p.a[i].iter() {
            if !v.is_finite() {
                return false;
            }
        }
        let (lo, up) = (p.lower[i], p.upper[i]);
        if lo.is_nan() || up.is_nan() || lo == f64::INFINITY || up == f64::NEG_INFINITY {
            return false;
        }
        if !p.hard[i] && !(p.weight[i].is_finite() && p.weight[i] > 0.0) {
            return false;
        }
    }
    for j in 0..N {
        let (lo, hi) = (p.lo[j], p.hi[j]);
        if lo.is_nan() || hi.is_nan() || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
            return false;
        }
        if !(p.reg[j].is_finite() && p.reg[j] >= 0.0) {
            return false;
        }
    }
    true
}

/// Solves the weighted, regularized least-squares QP of one tick:
///
/// ```text
/// minimize   ½ Σ_soft w_i s_i² + ½ Σ_j reg_j x_j²
/// subject to lower_i ≤ a_i·x ≤ upper_i        (hard rows)
///            lower_i ≤ a_i·x − s_i ≤ upper_i  (soft rows)
///            lo_j ≤ x_j ≤ hi_j                 (bounds)
/// ```
///
/// (the formulation of `tfa_codegen::qp`, whose clarabel-based solver is the
/// reference this is tested against). `C` must be at least `M + N`;
/// `work` is scratch storage. Never panics; the returned `x` is always
/// finite (see [`Status`] for what the flags mean).
///
/// # Method
///
/// Rows are first equilibrated (divided by `‖a_i‖∞`, a zero row by 1), so
/// that rows in newtons and in metres compare; everything reported is in the
/// caller's units. Every soft row with a finite side gets a slack variable
/// (scaled with its row), giving a strictly convex QP in `z = [x; s]` with
/// the *diagonal* Hessian `H = diag(reg, w_i ‖a_i‖∞²)` and no linear term,
/// whose unconstrained minimum is `z = 0`. Diagonal entries below `1e-12`
/// times the largest are raised to that floor (`rank_deficient`).
///
/// That QP is solved by the dual active-set method of Goldfarb and Idnani
/// (Math. Programming 27, 1983), as in `quadprog`: with `H = L Lᵀ` (here
/// `L = diag(√h)`) it keeps `J = L⁻ᵀ Q` and the triangular `R` of the QR
/// factorization `L⁻¹ N_A = Q [R; 0]` of the active constraint normals,
/// updated by Givens rotations when a constraint is added or removed
/// (`O(nz²)` each, `nz = N +` number of slacks). This is the range-space
/// (Schur complement) method in orthogonal form: it never forms
/// `N_Aᵀ H⁻¹ N_A`, so it does not square the conditioning of the rows.
///
/// 1. All equality rows (hard and soft) are added first; an equality whose
///    normal depends on the active ones (`sin²` of the angle below `1e-20`
///    in the `H⁻¹` metric) is skipped if its residual is below `1e-9`
///    relative (`rank_deficient`), and otherwise the problem is infeasible.
/// 2. Then, repeatedly, the most violated inequality side or bound (beyond
///    `1e-12` relative) is added: a step along `J₂ d₂` (the null space of
///    the active set) of the length that satisfies it, limited by the first
///    active inequality multiplier that would turn negative (that constraint
///    is dropped and the step resumed). Every iterate is optimal for the
///    constraints in its active set (dual feasible); the loop ends when no
///    side is violated. A violated side that depends on the active set
///    and cannot be reached by dropping constraints proves infeasibility.
/// 3. The final active set's equations are refined twice
///    (`z += J₁ R⁻ᵀ (b_A − N_Aᵀ z)`), and `x` is clamped to the bounds
///    (an active bound then holds exactly).
///
/// The dual objective increases strictly with every addition, so no active
/// set repeats and the method terminates in exact arithmetic; in any case
/// every loop is bounded: step 1 by `M`, step 2 by `max_iter` active-set
/// changes (additions or removals; `iteration_cap` is set when it is
/// reached, and `x` is the last iterate, which satisfies the equalities and
/// active sides, clamped to the bounds). Without active inequalities step 2
/// takes no iteration; each active side or bound at the solution usually
/// costs one, so `max_iter = 2 (M + N)` is ample.
///
/// If the hard rows and bounds cannot all hold, the problem is solved again
/// with every hard row made soft with a weight of `1e6` times the largest
/// regularization or soft weight (on the equilibrated row); the bounds stay
/// hard. That problem is always feasible; its solution is returned with
/// `infeasible` set. Rows or bounds with `lower > upper` are replaced by
/// their midpoint (as equalities) and flagged `infeasible` too.
///
/// # Accuracy
///
/// Against the reference (`tfa_codegen::qp::solve`) on random well-scaled
/// problems: `≤ 1e-12` relative without active inequalities, `≤ 1e-10`
/// with some (see the tests in `codegen/tests/dense_qp.rs`). The activity
/// flags follow the reference's rule: a side is active when the
/// equilibrated row value (for a soft row: clamped into `[lower, upper]`) is
/// within `1e-7 · max(1, |side|)` of it.
#[allow(clippy::needless_range_loop)]
pub fn solve<const N: usize, const M: usize, const C: usize>(
    p: &Problem<N, M>,
    max_iter: u32,
    work: &mut Workspace<N, C>,
) -> Solution<N, M> {
    let mut sol = Solution::new();
    if C < M.saturating_add(N) {
        sol.status.size_error = true;
        sol.status.infeasible = true;
        return sol;
    }
    if !valid(p) {
        sol.status.invalid_input = true;
        sol.status.infeasible = true;
        return sol;
    }
    let st = &mut sol.status;
    let (floored, conflict) = setup(p, work, false);
    st.rank_deficient = floored;
    st.infeasible = conflict;
    let mut outcome = run(work, max_iter, &mut st.iterations, &mut st.rank_deficient);
    if outcome == Outcome::Infeasible {
        st.infeasible = true;
        let (floored, _) = setup(p, work, true);
        st.rank_deficient |= floored;
        outcome = run(work, max_iter, &mut st.iterations, &mut st.rank_deficient);
    }
    match outcome {
        Outcome::Optimal => refine(work),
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
        sol.x = [0.0; N];
        sol.status.infeasible = true;
    }
    let mut any = false;
    for i in 0..M {
        let (lo, up) = (work.lo[i], work.up[i]);
        let mut v = 0.0;
        for (a, x) in work.a[i].iter().zip(sol.x.iter()) {
            v += a * x;
        }
        if work.slack[i] < C {
            // A row with a slack counts as active beyond its side.
            if v < lo {
                v = lo;
            }
            if v > up {
                v = up;
            }
        }
        sol.row_active[i] = activity(v, lo, up);
        any |= sol.row_active[i] != 0;
    }
    for j in 0..N {
        sol.bound_active[j] = activity(sol.x[j], work.lo[M + j], work.up[M + j]);
        any |= sol.bound_active[j] != 0;
    }
    sol.status.bounds_active = any;
    sol
}
