//! The solve specialized to the task at build time: the common tick, in
//! which only the equality rows hold at their sides, as straight-line code.
//!
//! Which rows are equalities (`y -> y_d`: lower and upper the same node)
//! and which Jacobian entries are structural zeros is known when the code
//! is generated. For those rows the emitted function forms the Schur
//! complement `S = A R⁻¹ Aᵀ + diag(1/w_soft)` of the equality-constrained
//! least-squares problem (`R = diag(reg)`; a soft row's slack `s = -y/w`
//! eliminated), factors it as `L D Lᵀ` (see [`Factor`]), solves
//! `S y = b` and sets `x = R⁻¹ Aᵀ y` — every product a structural zero
//! makes vanish skipped, every index a constant. That `x` is served as it
//! is where the rows' conditioning, bounded from the factors, certifies
//! it to `SEMINORMAL_TOL` relative ([`Factor::certificate`]); otherwise
//! its residual is tested and it is refined once against `A` itself (the
//! corrected seminormal equations, as accurate as a QR solve). It is the
//! range-space method of the runtime solver's fast path
//! ([`tfa_runtime::solver::solve`], step 1; Cholesky there) without
//! its equilibration (power-of-two row scaling commutes with rounding), its
//! slack variables and its loops. The same code is emitted twice: as the
//! functions `fast_controller` and `fast_estimator` on a `Problem`, and
//! fused into `step` on the evaluation's values ([`Source`]).
//!
//! It answers `None` wherever the runtime solver's own fast path would not
//! serve or its result could differ beyond rounding: more hard equality
//! rows than unknowns, a row that is an
//! equality at generation but not now (disabled by its switch), a row or
//! bound that is an equality now but was not at generation, a soft weight
//! that is not finite and positive, a regularization the runtime solver
//! would floor, a Cholesky pivot below `SCHUR_PIVOT_TOL` of its diagonal,
//! where refinement is needed a residual above `SCHUR_RESIDUAL_TOL` after
//! the first solve, or a
//! non-finite result; and, after the solve, wherever some other side or
//! bound does not hold by the general solver's rule (`FEASIBLE_TOL`
//! relative on the equilibrated row: the general solver would make it
//! active), or a datum of those rows is invalid; fused into `step`, also
//! wherever a value is within the activity margin of a side. The caller then runs the
//! general solver. Otherwise it returns the `Solution` the general solver
//! would: `x` clamped to the bounds, its activity flags
//! (`solver::side_activity`), no status flag but `bounds_active`.

use proc_macro2::{Ident, TokenStream};
use quote::{format_ident, quote};

use super::body::is_zero;
use super::module::lit_usize;
use crate::dual::RowSet;
use crate::expr::Graph;
use crate::task::Priority;

/// The rows of `set` that are equalities by construction (both sides the
/// same node).
fn equality_rows(set: &RowSet) -> Vec<usize> {
    (0..set.len())
        .filter(|&i| set.lower[i].is_some() && set.lower[i] == set.upper[i])
        .collect()
}

/// The columns `j < n` of row `i`'s structurally nonzero Jacobian
/// entries.
fn row_pattern(g: &Graph, set: &RowSet, i: usize, n: usize) -> Vec<usize> {
    (0..n)
        .filter(|&j| !is_zero(g, set.jacobian[i][j]))
        .collect()
}

fn is_soft(set: &RowSet, i: usize) -> bool {
    matches!(set.rows[i].priority, Priority::Soft(_))
}

/// Where the specialized solve reads its problem, and how it declines.
///
/// Two readers: [`Source::problem`], the fields of a `Problem` `p` (the
/// functions `fast_controller` and `fast_estimator`), and the expressions
/// of the evaluation itself, fused into `step` (no `Problem` is built:
/// the `let`s are read where they are, the regularization and velocity
/// bounds are the module's constants and fold at compile time).
pub(super) struct Source<'a> {
    /// Entry `(i, j)` of the rows' coefficients.
    pub a: &'a dyn Fn(usize, usize) -> TokenStream,
    /// The lower side of row `i` (`-∞` for none).
    pub lower: &'a dyn Fn(usize) -> TokenStream,
    /// The upper side of row `i` (`+∞` for none).
    pub upper: &'a dyn Fn(usize) -> TokenStream,
    /// The weight of soft row `i`.
    pub weight: &'a dyn Fn(usize) -> TokenStream,
    /// The lower bound of unknown `j`.
    pub x_lower: &'a dyn Fn(usize) -> TokenStream,
    /// The upper bound of unknown `j`.
    pub x_upper: &'a dyn Fn(usize) -> TokenStream,
    /// The regularization of unknown `j`.
    pub reg: &'a dyn Fn(usize) -> TokenStream,
    /// The statement that leaves without a solution (`return None`, or a
    /// `break` out of a labelled block).
    pub decline: TokenStream,
    /// Decline as soon as some value is near or beyond a side, instead of
    /// testing and flagging each side (the fused step: its fallback, the
    /// functions on a `Problem`, gives the same answer there, and the
    /// common tick's code is about 4 kB shorter without those tests,
    /// which it never runs).
    pub near_declines: bool,
}

impl Source<'_> {
    /// Calls `f` with the source reading the fields of `p: &Problem`,
    /// declining with `return None`.
    pub fn problem<R>(f: impl FnOnce(&Source<'_>) -> R) -> R {
        let two = |field: &'static str| {
            let field = format_ident!("{}", field);
            move |i: usize| {
                let ii = lit_usize(i);
                quote!(p.#field[#ii])
            }
        };
        let (lower, upper, weight) = (two("row_lower"), two("row_upper"), two("weight"));
        let (x_lower, x_upper, reg) = (two("x_lower"), two("x_upper"), two("reg"));
        let a = |i: usize, j: usize| {
            let (ii, jj) = (lit_usize(i), lit_usize(j));
            quote!(p.a[#ii][#jj])
        };
        f(&Source {
            a: &a,
            lower: &lower,
            upper: &upper,
            weight: &weight,
            x_lower: &x_lower,
            x_upper: &x_upper,
            reg: &reg,
            decline: quote!(return None),
            near_declines: false,
        })
    }
}

/// `max_j |a_ij|` over row `i`'s `pattern`, as an expression.
fn max_abs(src: &Source<'_>, i: usize, pattern: &[usize]) -> TokenStream {
    pattern.iter().fold(quote!(0.0), |acc, &j| {
        let a = (src.a)(i, j);
        quote!(max(#acc, libm::fabs(#a)))
    })
}

/// The function `fn #name(p: &Problem<#n_const, #m_const>) ->
/// Option<Solution<#n_const, #m_const>>` solving the equality rows of `set`
/// (`n` unknowns) as described in the module documentation.
pub(super) fn fast_solve(
    g: &Graph,
    set: &RowSet,
    n: usize,
    name: &Ident,
    n_const: &TokenStream,
    m_const: &TokenStream,
) -> TokenStream {
    let block = Source::problem(|src| fast_block(g, set, n, src));
    let body = match block {
        Some(Block { pre, post }) => quote!(#pre let sol = { #post }; Some(sol)),
        None => quote!(let _ = p; None),
    };
    quote! {
        #[doc = " The solve specialized at build time: the equality rows alone, accepted where every other side and bound holds (`None`: leave it to the general solver)."]
        // Generated arithmetic and NaN-aware negated comparisons. Out of
        // line: `step` has the same solve fused in; this is its fallback
        // (after the general estimator) and what the tests compare.
        #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, clippy::too_many_lines, clippy::neg_cmp_op_on_partial_ord, clippy::nonminimal_bool, unused_variables)]
        #[inline(never)]
        fn #name(p: &::tfa_runtime::solver::Problem<#n_const, #m_const, f64>) -> Option<::tfa_runtime::solver::Solution<#n_const, #m_const, f64>> {
            #body
        }
    }
}

/// The specialized solve as emitted: `pre`, statements that read only the
/// coefficients, weights and regularization (through the factorization),
/// then `post`, the statements of a block whose value is the `Solution`
/// (reading the sides and bounds too). Every other way out is the
/// source's `decline`.
pub(super) struct Block {
    pub pre: TokenStream,
    pub post: TokenStream,
}

/// The specialized solve of `set`'s equality rows (`n` unknowns) read
/// from `src` (see [`Block`]); `None` where it can never serve (more hard
/// equalities than unknowns, an equality row without coefficients).
// Index loops: the factorization's symbolic pattern is read by row and
// column of several matrices at once.
#[allow(clippy::needless_range_loop, clippy::too_many_lines)]
pub(super) fn fast_block(g: &Graph, set: &RowSet, n: usize, src: &Source<'_>) -> Option<Block> {
    let decline = &src.decline;
    let eq = equality_rows(set);
    let m = eq.len();
    // A soft row brings its own slack, so only more *hard* equalities than
    // unknowns make `S` singular: then the general solver's QR decides.
    let hard = eq.iter().filter(|&&i| !is_soft(set, i)).count();
    if hard > n {
        return None;
    }
    // The larger of two values known not to be NaN where it matters (a NaN
    // datum fails a later check), without a call.
    // (Unused by a task whose rows have no soft equality or inequality.)
    let mut body = quote! {
        #[allow(dead_code)]
        #[inline(always)]
        fn max(a: f64, b: f64) -> f64 { if a > b { a } else { b } }
    };
    // The equality set now is the one at generation.
    let mut same_kind = Vec::new();
    for i in 0..set.len() {
        let (lo, up) = ((src.lower)(i), (src.upper)(i));
        if eq.contains(&i) {
            same_kind.push(quote!(#lo == #up));
        } else if set.lower[i].is_some() || set.upper[i].is_some() {
            // Also false for NaN and for conflicting sides.
            same_kind.push(quote!(#lo < #up));
        }
    }
    for j in 0..n {
        let (lo, up) = ((src.x_lower)(j), (src.x_upper)(j));
        same_kind.push(quote!(#lo < #up));
    }
    // Tested after the factorization, which does not read the sides (the
    // fused solve factors before the sides are shifted).
    let same_kind = if same_kind.is_empty() {
        TokenStream::new()
    } else {
        quote!(if !(#(#same_kind)&&*) { #decline; })
    };
    // Structural pattern of each equality row.
    let pattern: Vec<Vec<usize>> = eq.iter().map(|&i| row_pattern(g, set, i, n)).collect();
    let a = |k: usize, j: usize| (src.a)(eq[k], j);
    let soft: Vec<bool> = eq.iter().map(|&i| is_soft(set, i)).collect();
    // Weights: finite and > 0, their inverses; the regularization: no
    // entry the runtime solver would floor (below 1e-12 of the largest
    // diagonal weight; `w ‖a‖∞²` bounds a slack's weight from above).
    let mut hmax = vec![quote!(0.0)];
    for j in 0..n {
        hmax.push((src.reg)(j));
    }
    for k in (0..m).filter(|&k| soft[k]) {
        let w = format_ident!("w{}", k);
        let iw = format_ident!("iw{}", k);
        let an = format_ident!("an{}", k);
        let norm = max_abs(src, eq[k], &pattern[k]);
        let weight = (src.weight)(eq[k]);
        body.extend(quote! {
            let #w = #weight;
            if !(#w > 0.0 && #w < f64::INFINITY) { #decline; }
            let #iw = 1.0 / #w;
            let #an = #norm;
        });
        hmax.push(quote!(#w * #an * #an));
    }
    let mut regs = Vec::new();
    for j in 0..n {
        let reg = (src.reg)(j);
        let d = format_ident!("d{}", j);
        regs.push(quote!(#reg >= floor && #reg < f64::INFINITY));
        body.extend(quote!(let #d = 1.0 / #reg;));
    }
    let hmax_expr = hmax
        .iter()
        .skip(1)
        .fold(hmax[0].clone(), |acc, h| quote!(max(#acc, #h)));
    if !regs.is_empty() {
        body.extend(quote! {
            let floor = <f64 as ::tfa_runtime::real::Real>::HESSIAN_FLOOR * #hmax_expr;
            if !(#(#regs)&&*) { #decline; }
        });
    }
    // B = A R⁻¹ (nonzeros only).
    for k in 0..m {
        for &j in &pattern[k] {
            let b = format_ident!("b{}_{}", k, j);
            let (a, d) = (a(k, j), format_ident!("d{}", j));
            body.extend(quote!(let #b = #a * #d;));
        }
    }
    // S = B Aᵀ + diag(1/w), lower triangle; `None` for a structural zero.
    // `longest`: the most terms of one entry (the certificate's rounding).
    let mut s_nz = vec![vec![false; m]; m];
    let mut longest = 1;
    for k in 0..m {
        for l in 0..=k {
            let mut terms: Vec<TokenStream> = pattern[k]
                .iter()
                .filter(|j| pattern[l].contains(j))
                .map(|&j| {
                    let b = format_ident!("b{}_{}", k, j);
                    let a = a(l, j);
                    quote!(#b * #a)
                })
                .collect();
            if k == l && soft[k] {
                let iw = format_ident!("iw{}", k);
                terms.push(quote!(#iw));
            }
            if terms.is_empty() {
                continue;
            }
            longest = longest.max(terms.len());
            s_nz[k][l] = true;
            let s = format_ident!("s{}_{}", k, l);
            let sum = tree_sum(terms);
            body.extend(quote!(let #s = #sum;));
        }
    }
    let Some(f) = factor(&s_nz, &mut body, decline) else {
        // A zero row: no equality to factor (its side decides
        // feasibility, which the general solver reports).
        return None;
    };
    let pre = std::mem::replace(&mut body, same_kind);
    let side = |k: usize| (src.lower)(eq[k]);
    f.solve(&mut body, &side, "a");
    let x_from = |body: &mut TokenStream, tag: &str, out: &str| {
        for j in 0..n {
            let terms: Vec<TokenStream> = (0..m)
                .filter(|&k| pattern[k].contains(&j))
                .map(|k| {
                    let a = a(k, j);
                    let yk = format_ident!("y{}_{}", tag, k);
                    quote!(#a * #yk)
                })
                .collect();
            let x = format_ident!("x{}_{}", out, j);
            let d = format_ident!("d{}", j);
            if terms.is_empty() {
                body.extend(quote!(let #x = 0.0;));
            } else {
                let sum = tree_sum(terms);
                body.extend(quote!(let #x = #d * (#sum);));
            }
        }
    };
    x_from(&mut body, "a", "a");
    // Served as it is where the first-order bound on its error is below
    // `SEMINORMAL_TOL` (see [`Factor::certificate`]); refined once
    // otherwise.
    let certified = if m == 0 {
        TokenStream::new()
    } else {
        f.certificate(&mut body, longest)
    };
    let mut refine = TokenStream::new();
    // Residual of each row against the runtime solver's tolerance: row `k`
    // of `S y = b` is `a_k x + y_k / w_k = b_k` (a soft row's slack is
    // `s = -y_k / w_k` in `a_k x - s = b_k`).
    let mut checks = Vec::new();
    for k in 0..m {
        let r = format_ident!("r{}", k);
        let bk = side(k);
        let mut prods: Vec<TokenStream> = pattern[k]
            .iter()
            .map(|&j| {
                let a = a(k, j);
                let x = format_ident!("xa_{}", j);
                quote!(#a * #x)
            })
            .collect();
        if soft[k] {
            let (y, iw) = (format_ident!("ya_{}", k), format_ident!("iw{}", k));
            prods.push(quote!(#y * #iw));
        }
        let mut abs: Vec<TokenStream> = vec![quote!(libm::fabs(#bk))];
        abs.extend(prods.iter().map(|t| quote!(libm::fabs(#t))));
        let (sum, abs) = (tree_sum(prods), tree_sum(abs));
        refine.extend(quote!(let #r = #bk - (#sum);));
        checks.push(quote! {
            libm::fabs(#r) <= <f64 as ::tfa_runtime::real::Real>::SCHUR_RESIDUAL_TOL * (#abs)
        });
    }
    if !checks.is_empty() {
        // `&` binds tighter than `<=`: each comparison parenthesized.
        let all = if checks.len() == 1 {
            checks.remove(0)
        } else {
            quote!(#((#checks))&*)
        };
        refine.extend(quote!(if !(#all) { #decline; }));
    }
    f.solve(
        &mut refine,
        &|k| {
            let r = format_ident!("r{}", k);
            quote!(#r)
        },
        "b",
    );
    // The correction in x itself, `x = x_a + R⁻¹ Aᵀ y_b`: summed in y
    // (`y_a + y_b`) it would be lost where `x` is a small difference of
    // large multipliers (soft rows pulling against each other over a small
    // regularization), which is what refinement is for.
    x_from(&mut refine, "b", "c");
    let name = |tag: &str, j: usize| format_ident!("x{}_{}", tag, j);
    let xb: Vec<Ident> = (0..n).map(|j| name("b", j)).collect();
    let xa: Vec<Ident> = (0..n).map(|j| name("a", j)).collect();
    let xc: Vec<Ident> = (0..n).map(|j| name("c", j)).collect();
    body.extend(if m == 0 {
        // No row: nothing to refine.
        quote!(#(let #xb = #xa;)*)
    } else if n == 0 {
        quote!(if !(#certified) { #refine })
    } else {
        quote!(let [#(#xb),*] = if #certified { [#(#xa),*] } else { #refine [#(#xa + #xc),*] };)
    });
    body.extend(acceptance(g, set, n, &eq, src));
    Some(Block { pre, post: body })
}

/// `terms` summed pairwise, as a balanced tree: the same additions as a
/// chain, in about `log2(len)` steps of latency instead of `len` (the
/// solve is a chain of dependent steps; nothing else runs beside it).
fn tree_sum(terms: Vec<TokenStream>) -> TokenStream {
    // Halves, each parenthesized where it is itself a sum.
    fn half(terms: &[TokenStream], top: bool) -> TokenStream {
        match terms {
            [] => quote!(0.0),
            [t] => t.clone(),
            _ => {
                let (a, b) = terms.split_at(terms.len().div_ceil(2));
                let (a, b) = (half(a, false), half(b, false));
                if top {
                    quote!(#a + #b)
                } else {
                    quote!((#a + #b))
                }
            }
        }
    }
    half(&terms, true)
}

/// `s - Σ terms`, the terms in the order their inputs become ready (each
/// reads the pivot of its index): the last one, which reads the newest
/// pivot, is subtracted last, after the others' balanced sum, so that
/// the chain of dependent steps through the pivots has one subtraction
/// per step here.
fn latest_last(s: TokenStream, mut terms: Vec<TokenStream>) -> TokenStream {
    match terms.pop() {
        None => s,
        Some(last) if terms.is_empty() => quote!(#s - #last),
        Some(last) => {
            let rest = tree_sum(terms);
            quote!((#s - (#rest)) - #last)
        }
    }
}

/// The factorization `S = L D Lᵀ` (`L` unit lower triangular, with the
/// symbolic fill known here) and the inverse `X = L⁻¹`, emitted as `let`s:
/// `l{k}_{q}`, `iv{k} = 1 / D_k`, `m{i}_{k}` (`X`'s entries below the
/// diagonal).
///
/// No square root: a pivot costs one division on the chain of dependent
/// steps (Cholesky `L Lᵀ` costs a square root and a division). With `X`
/// a solve `S y = r` is `y = Xᵀ D⁻¹ X r`: two products whose entries are
/// independent sums, instead of two substitutions of `m` dependent steps
/// each; `X` itself is formed while the factorization proceeds.
struct Factor {
    m: usize,
    /// Structure of `X` below the diagonal (that of `L` and its fill).
    x_nz: Vec<Vec<bool>>,
}

/// Emits the factorization of `S` (lower triangle `s{k}_{l}`, pattern
/// `s_nz`) into `body`, declining where a pivot is below
/// `SCHUR_PIVOT_TOL` of its diagonal; `None` for a zero diagonal.
fn factor(s_nz: &[Vec<bool>], body: &mut TokenStream, decline: &TokenStream) -> Option<Factor> {
    let m = s_nz.len();
    let mut l_nz = vec![vec![false; m]; m];
    for k in 0..m {
        for l in 0..k {
            let inner: Vec<usize> = (0..l).filter(|&q| l_nz[k][q] && l_nz[l][q]).collect();
            if !s_nz[k][l] && inner.is_empty() {
                continue;
            }
            l_nz[k][l] = true;
            // u_kl = L_kl D_l = s_kl - Σ_q L_kq u_lq.
            let sub: Vec<TokenStream> = inner
                .iter()
                .map(|&q| {
                    let (x, y) = (format_ident!("l{}_{}", k, q), format_ident!("u{}_{}", l, q));
                    quote!(#x * #y)
                })
                .collect();
            let s = if s_nz[k][l] {
                let s = format_ident!("s{}_{}", k, l);
                quote!(#s)
            } else {
                quote!(0.0)
            };
            let (u, lk, iv) = (
                format_ident!("u{}_{}", k, l),
                format_ident!("l{}_{}", k, l),
                format_ident!("iv{}", l),
            );
            let value = latest_last(s, sub);
            body.extend(quote!(let #u = #value;));
            body.extend(quote!(let #lk = #u * #iv;));
        }
        if !s_nz[k][k] {
            return None;
        }
        let skk = format_ident!("s{}_{}", k, k);
        // L_kq u_kq as u_kq² / D_q: the square is ready before the pivot
        // `iv_q`, so the newest pivot's term costs one multiplication and
        // the subtraction (not two multiplications and a sum tree) on the
        // chain from pivot to pivot.
        let sub: Vec<TokenStream> = (0..k)
            .filter(|&q| l_nz[k][q])
            .map(|q| {
                let (u, iv) = (format_ident!("u{}_{}", k, q), format_ident!("iv{}", q));
                quote!((#u * #u) * #iv)
            })
            .collect();
        let (dg, iv) = (format_ident!("dg{}", k), format_ident!("iv{}", k));
        let dg_value = latest_last(quote!(#skk), sub);
        body.extend(quote!(let #dg = #dg_value;));
        body.extend(quote! {
            if !(#dg > <f64 as ::tfa_runtime::real::Real>::SCHUR_PIVOT_TOL * #skk) { #decline; }
            let #iv = 1.0 / #dg;
        });
    }
    // X = L⁻¹: X_ik = -(L_ik + Σ_{k<q<i} L_iq X_qk).
    let mut x_nz = vec![vec![false; m]; m];
    for i in 0..m {
        for k in 0..i {
            let mut terms: Vec<TokenStream> = Vec::new();
            if l_nz[i][k] {
                let l = format_ident!("l{}_{}", i, k);
                terms.push(quote!(#l));
            }
            for q in k + 1..i {
                if l_nz[i][q] && x_nz[q][k] {
                    let (l, x) = (format_ident!("l{}_{}", i, q), format_ident!("m{}_{}", q, k));
                    terms.push(quote!(#l * #x));
                }
            }
            if terms.is_empty() {
                continue;
            }
            x_nz[i][k] = true;
            let x = format_ident!("m{}_{}", i, k);
            let sum = tree_sum(terms);
            body.extend(quote!(let #x = -(#sum);));
        }
    }
    Some(Factor { m, x_nz })
}

impl Factor {
    /// Emits `cert_t`, the trace of `Ŝ⁻¹` for `Ŝ = Δ S Δ` (`Δ` the
    /// diagonal that makes `Ŝ`'s diagonal 1): `Σ_k s_kk (S⁻¹)_kk`, with
    /// `(S⁻¹)_kk = Σ_{i≥k} X_ik² / D_i` from the factors (`X = L⁻¹`,
    /// `X_kk = 1`); returns the test that the solution needs no refinement.
    ///
    /// `cert_t` bounds `‖Ŝ⁻¹‖₂` from above (by at most `m` times). To first
    /// order the seminormal solution `x = R⁻¹ Aᵀ S⁻¹ b` has a relative
    /// error (in the norm `‖R^½ x‖` with the soft rows' slacks) of at most
    /// `‖Δ E Δ‖₂ ‖Ŝ⁻¹‖₂`, where `E` is the rounding in `S` and its
    /// factors: entries of `Δ E Δ` below `(p + 2) u` from forming `S`
    /// (products and pairwise sums of at most `2^p` terms) and
    /// `3 (m + 1) u` from the factorization and the two products with `X`
    /// (`u` the unit roundoff), so `‖Δ E Δ‖₂ ≤ m (p + 3 m + 5) u`. The test
    /// is that bound times `cert_t` at most `SEMINORMAL_TOL`. Where it
    /// holds, refinement would change `x` by less than that; elsewhere the
    /// rows may be conditioned badly enough to need it.
    fn certificate(&self, body: &mut TokenStream, terms: usize) -> TokenStream {
        let m = self.m;
        let mut sum = Vec::new();
        for i in 0..m {
            let (iv, sii) = (format_ident!("iv{}", i), format_ident!("s{}_{}", i, i));
            let mut inner = vec![quote!(#sii)];
            for k in (0..i).filter(|&k| self.x_nz[i][k]) {
                let (skk, x) = (format_ident!("s{}_{}", k, k), format_ident!("m{}_{}", i, k));
                inner.push(quote!(#skk * (#x * #x)));
            }
            sum.push(if inner.len() == 1 {
                quote!(#iv * #sii)
            } else {
                let inner = tree_sum(inner);
                quote!(#iv * (#inner))
            });
        }
        let t = tree_sum(sum);
        body.extend(quote!(let cert_t = #t;));
        let p = terms.next_power_of_two().trailing_zeros() as usize;
        let c = (m * (p + 3 * m + 5)) as f64;
        let c = proc_macro2::Literal::f64_unsuffixed(c);
        quote! {
            cert_t * (#c * (0.5 * <f64 as ::tfa_runtime::real::Real>::EPSILON)) <= <f64 as ::tfa_runtime::real::Real>::SEMINORMAL_TOL
        }
    }

    /// Emits `y{tag}_{k}`, the solution of `S y = r` (`r(k)` the right-hand
    /// side's entries): `z = X r`, `w = D⁻¹ z`, `y = Xᵀ w`.
    fn solve(&self, body: &mut TokenStream, r: &dyn Fn(usize) -> TokenStream, tag: &str) {
        let m = self.m;
        for i in 0..m {
            let mut terms = vec![r(i)];
            for k in (0..i).filter(|&k| self.x_nz[i][k]) {
                let (x, rk) = (format_ident!("m{}_{}", i, k), r(k));
                terms.push(quote!(#x * #rk));
            }
            let (z, w, iv) = (
                format_ident!("z{}_{}", tag, i),
                format_ident!("w{}_{}", tag, i),
                format_ident!("iv{}", i),
            );
            let sum = tree_sum(terms);
            body.extend(quote!(let #z = #sum; let #w = #z * #iv;));
        }
        for k in 0..m {
            let mut terms = vec![{
                let w = format_ident!("w{}_{}", tag, k);
                quote!(#w)
            }];
            for i in (k + 1..m).filter(|&i| self.x_nz[i][k]) {
                let (x, w) = (
                    format_ident!("m{}_{}", i, k),
                    format_ident!("w{}_{}", tag, i),
                );
                terms.push(quote!(#x * #w));
            }
            let y = format_ident!("y{}_{}", tag, k);
            let sum = tree_sum(terms);
            body.extend(quote!(let #y = #sum;));
        }
    }
}

/// Accepts the equality solution `xb_*` where it is the solution: every
/// bound and every side of the other rows holds by the runtime solver's
/// rule (`FEASIBLE_TOL` relative, on the row divided by its power-of-two
/// equilibration), then reports activity as it does; the `Solution` is
/// the value.
///
/// The common tick has every value well inside its sides: farther from
/// each than `solver::side_activity`'s `ACTIVE_TOL` margin, which implies
/// every feasibility test (a positive distance) and activity 0 on the
/// unclamped value. That is tested first, one subtraction and comparison
/// per side; only when some value is near or beyond a side are the tests
/// and flags computed one by one (the same result either way). Fused into
/// `step` ([`Source::near_declines`]), it declines there instead.
fn acceptance(g: &Graph, set: &RowSet, n: usize, eq: &[usize], src: &Source<'_>) -> TokenStream {
    let decline = &src.decline;
    let mut body = TokenStream::new();
    let xs: Vec<Ident> = (0..n).map(|j| format_ident!("xb_{}", j)).collect();
    // `-0.0 + t` is `t` exactly (and folds); `0.0 + t` is not for `t = -0`.
    let norm1 = xs
        .iter()
        .fold(quote!(-0.0), |acc, x| quote!(#acc + libm::fabs(#x)));
    body.extend(quote!(let xn: f64 = #norm1;));
    // Farther than side_activity's margin from `side` (or no finite side):
    // `dist` as side_activity computes it.
    let clear = |side: &Ident, dist: TokenStream, amax: TokenStream| {
        quote! {
            (!#side.is_finite() | (#dist > <f64 as ::tfa_runtime::real::Real>::ACTIVE_TOL * max(libm::fabs(#side), #amax)))
        }
    };
    // Every test that declines and every margin, each joined with `&` (not
    // `&&`) and tested once: the values are pure.
    let mut holds = vec![quote!(xn.is_finite())];
    let mut inside = vec![quote!(xn.is_finite())];
    let mut cs = Vec::new();
    let mut c_names = Vec::new();
    let mut bounds = Vec::new();
    for (j, x) in xs.iter().enumerate() {
        let (xl, xu) = ((src.x_lower)(j), (src.x_upper)(j));
        let (c, lo, hi) = (
            format_ident!("c{}", j),
            format_ident!("xl{}", j),
            format_ident!("xu{}", j),
        );
        body.extend(quote! {
            let #lo = #xl;
            let #hi = #xu;
        });
        inside.push(clear(&hi, quote!((#hi - #x)), quote!(1.0)));
        inside.push(clear(&lo, quote!((#x - #lo)), quote!(1.0)));
        holds.push(quote! {
            !(#x - #lo < -tol * (libm::fabs(#lo) + libm::fabs(#x)))
                & !(#hi - #x < -tol * (libm::fabs(#hi) + libm::fabs(#x)))
        });
        cs.push(quote!(let #c = if #x < #lo { #lo } else if #x > #hi { #hi } else { #x };));
        bounds.push(quote!(::tfa_runtime::solver::side_activity(#c, #lo, #hi, 1.0)));
        c_names.push(c);
    }
    let mut rows = Vec::new();
    let mut acts = Vec::new();
    for i in 0..set.len() {
        let has_side = set.lower[i].is_some() || set.upper[i].is_some();
        if eq.contains(&i) || !has_side {
            rows.push(quote!(0));
            continue;
        }
        let pattern = row_pattern(g, set, i, n);
        let dot = |v: &[Ident]| {
            pattern.iter().fold(quote!(-0.0), |acc, &j| {
                let a = (src.a)(i, j);
                let x = &v[j];
                quote!(#acc + #a * #x)
            })
        };
        let norm = max_abs(src, i, &pattern);
        let (v, vc) = (dot(&xs), dot(&c_names));
        let [act, lo, up, nm, val, mag] =
            ["act", "rl", "ru", "rn", "rv", "rm"].map(|p| format_ident!("{}{}", p, i));
        let soft = is_soft(set, i);
        if soft {
            let w = format_ident!("rw{}", i);
            let weight = (src.weight)(i);
            body.extend(quote!(let #w = #weight;));
            let ok = quote!((#w > 0.0) & (#w < f64::INFINITY));
            holds.push(ok.clone());
            inside.push(ok);
        }
        // A soft row counts as active beyond its side.
        let clamp = if soft {
            quote!(let vc = if vc < #lo { #lo } else if vc > #up { #up } else { vc };)
        } else {
            quote!()
        };
        let (lo_e, up_e) = ((src.lower)(i), (src.upper)(i));
        body.extend(quote! {
            let #lo = #lo_e;
            let #up = #up_e;
            let #nm = #norm;
            let #val = #v;
        });
        let amax = quote!(if #nm > 0.0 { #nm } else { 1.0 });
        inside.push(clear(&up, quote!((#up - #val)), amax.clone()));
        inside.push(clear(&lo, quote!((#val - #lo)), amax.clone()));
        acts.push(quote! {
            let #mag = xn * ::tfa_runtime::solver::equilibration_scale(#nm);
            let #act = {
                let vc = #vc;
                #clamp
                ::tfa_runtime::solver::side_activity(vc, #lo, #up, #amax)
            };
        });
        holds.push(quote! {
            #val.is_finite()
                & !(#val - #lo < -tol * (libm::fabs(#lo) + #mag))
                & !(#up - #val < -tol * (libm::fabs(#up) + #mag))
        });
        rows.push(quote!(#act));
    }
    let zeros = vec![quote!(0); rows.len()];
    let bound_zeros = vec![quote!(0); n];
    let near = if src.near_declines {
        quote!(#decline;)
    } else {
        quote! {
            let tol = <f64 as ::tfa_runtime::real::Real>::FEASIBLE_TOL;
            #(#cs)*
            #(#acts)*
            if !(#(#holds)&*) { #decline; }
            ([#(#c_names),*], [#(#rows),*], [#(#bounds),*])
        }
    };
    body.extend(quote! {
        // Inside: each value its own clamp, every flag 0.
        let (x_sol, row_active, bound_active) = if #(#inside)&* {
            ([#(#xs),*], [#(#zeros),*], [#(#bound_zeros),*])
        } else {
            #near
        };
        let bounds_active = row_active.iter().any(|&a| a != 0) || bound_active.iter().any(|&a| a != 0);
        ::tfa_runtime::solver::Solution {
            x: x_sol,
            row_active,
            bound_active,
            status: ::tfa_runtime::solver::Status { bounds_active, ..::tfa_runtime::solver::Status::default() },
        }
    });
    body
}
