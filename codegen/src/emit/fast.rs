//! The solve specialized to the task at build time: the common tick, in
//! which only the equality rows hold at their sides, as straight-line code.
//!
//! Which rows are equalities (`y -> y_d`: lower and upper the same node)
//! and which Jacobian entries are structural zeros is known when the code
//! is generated. For those rows the emitted function forms the Schur
//! complement `S = A R⁻¹ Aᵀ + diag(1/w_soft)` of the equality-constrained
//! least-squares problem (`R = diag(reg)`; a soft row's slack `s = -y/w`
//! eliminated), factors it by Cholesky, solves `S y = b`, sets
//! `x = R⁻¹ Aᵀ y` and refines once against the residual — every product a
//! structural zero makes vanish skipped, every index a constant. It is the
//! range-space method of the runtime solver's fast path
//! ([`tfa_runtime::solver::solve`], step 1) without its equilibration
//! (power-of-two row scaling commutes with rounding), its slack variables
//! and its loops.
//!
//! It answers `None` wherever the runtime solver's own fast path would not
//! serve or its result could differ beyond rounding: more hard equality
//! rows than unknowns, a row that is an
//! equality at generation but not now (disabled by its switch), a row or
//! bound that is an equality now but was not at generation, a soft weight
//! that is not finite and positive, a regularization the runtime solver
//! would floor, a Cholesky pivot below `SCHUR_PIVOT_TOL` of its diagonal,
//! a residual above `SCHUR_RESIDUAL_TOL` after the first solve, or a
//! non-finite result; and, after the solve, wherever some other side or
//! bound does not hold by the general solver's rule (`FEASIBLE_TOL`
//! relative on the equilibrated row: the general solver would make it
//! active), or a datum of those rows is invalid. The caller then runs the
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

/// `max_j |p.a[i][j]|` over row `i`'s `pattern`, as an expression.
fn max_abs(i: usize, pattern: &[usize]) -> TokenStream {
    let ii = lit_usize(i);
    pattern.iter().fold(quote!(0.0), |acc, &j| {
        let jj = lit_usize(j);
        quote!(max(#acc, libm::fabs(p.a[#ii][#jj])))
    })
}

/// The function `fn #name(p: &Problem<#n_const, #m_const>) ->
/// Option<Solution<#n_const, #m_const>>` solving the equality rows of `set`
/// (`n` unknowns) as described in the module documentation.
// Index loops: the factorization's symbolic pattern is read by row and
// column of several matrices at once.
#[allow(clippy::needless_range_loop)]
pub(super) fn fast_solve(
    g: &Graph,
    set: &RowSet,
    n: usize,
    name: &Ident,
    n_const: &TokenStream,
    m_const: &TokenStream,
) -> TokenStream {
    let eq = equality_rows(set);
    let m = eq.len();
    let sig = quote! {
        #[doc = " The solve specialized at build time: the equality rows alone, accepted where every other side and bound holds (`None`: leave it to the general solver)."]
        // Generated arithmetic and NaN-aware negated comparisons.
        #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, clippy::too_many_lines, clippy::neg_cmp_op_on_partial_ord, clippy::nonminimal_bool, unused_variables)]
        #[inline]
        fn #name(p: &::tfa_runtime::solver::Problem<#n_const, #m_const, f64>) -> Option<::tfa_runtime::solver::Solution<#n_const, #m_const, f64>>
    };
    // A soft row brings its own slack, so only more *hard* equalities than
    // unknowns make `S` singular: then the general solver's QR decides.
    let hard = eq.iter().filter(|&&i| !is_soft(set, i)).count();
    if hard > n {
        return quote!(#sig { None });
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
        let ii = lit_usize(i);
        if eq.contains(&i) {
            same_kind.push(quote!(p.row_lower[#ii] == p.row_upper[#ii]));
        } else if set.lower[i].is_some() || set.upper[i].is_some() {
            // Also false for NaN and for conflicting sides.
            same_kind.push(quote!(p.row_lower[#ii] < p.row_upper[#ii]));
        }
    }
    for j in 0..n {
        let jj = lit_usize(j);
        same_kind.push(quote!(p.x_lower[#jj] < p.x_upper[#jj]));
    }
    if !same_kind.is_empty() {
        body.extend(quote!(if !(#(#same_kind)&&*) { return None; }));
    }
    // Structural pattern of each equality row.
    let pattern: Vec<Vec<usize>> = eq.iter().map(|&i| row_pattern(g, set, i, n)).collect();
    let a = |k: usize, j: usize| {
        let (ii, jj) = (lit_usize(eq[k]), lit_usize(j));
        quote!(p.a[#ii][#jj])
    };
    let soft: Vec<bool> = eq.iter().map(|&i| is_soft(set, i)).collect();
    // Weights: finite and > 0, their inverses; the regularization: no
    // entry the runtime solver would floor (below 1e-12 of the largest
    // diagonal weight; `w ‖a‖∞²` bounds a slack's weight from above).
    let mut hmax = vec![quote!(0.0)];
    for j in 0..n {
        let jj = lit_usize(j);
        hmax.push(quote!(p.reg[#jj]));
    }
    for k in (0..m).filter(|&k| soft[k]) {
        let ii = lit_usize(eq[k]);
        let w = format_ident!("w{}", k);
        let iw = format_ident!("iw{}", k);
        let an = format_ident!("an{}", k);
        let norm = max_abs(eq[k], &pattern[k]);
        body.extend(quote! {
            let #w = p.weight[#ii];
            if !(#w > 0.0 && #w < f64::INFINITY) { return None; }
            let #iw = 1.0 / #w;
            let #an = #norm;
        });
        hmax.push(quote!(#w * #an * #an));
    }
    let mut regs = Vec::new();
    for j in 0..n {
        let jj = lit_usize(j);
        let d = format_ident!("d{}", j);
        regs.push(quote!(p.reg[#jj] >= floor && p.reg[#jj] < f64::INFINITY));
        body.extend(quote!(let #d = 1.0 / p.reg[#jj];));
    }
    let hmax_expr = hmax
        .iter()
        .skip(1)
        .fold(hmax[0].clone(), |acc, h| quote!(max(#acc, #h)));
    if !regs.is_empty() {
        body.extend(quote! {
            let floor = <f64 as ::tfa_runtime::real::Real>::HESSIAN_FLOOR * #hmax_expr;
            if !(#(#regs)&&*) { return None; }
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
    let mut s_nz = vec![vec![false; m]; m];
    for k in 0..m {
        for l in 0..=k {
            let common: Vec<usize> = pattern[k]
                .iter()
                .copied()
                .filter(|j| pattern[l].contains(j))
                .collect();
            let mut terms: Vec<TokenStream> = common
                .iter()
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
            s_nz[k][l] = true;
            let s = format_ident!("s{}_{}", k, l);
            body.extend(quote!(let #s = #(#terms)+*;));
        }
    }
    // Cholesky S = L Lᵀ, row by row, with the symbolic fill.
    let mut l_nz = vec![vec![false; m]; m];
    for k in 0..m {
        for l in 0..k {
            let inner: Vec<usize> = (0..l).filter(|&q| l_nz[k][q] && l_nz[l][q]).collect();
            if !s_nz[k][l] && inner.is_empty() {
                continue;
            }
            l_nz[k][l] = true;
            let s = if s_nz[k][l] {
                let s = format_ident!("s{}_{}", k, l);
                quote!(#s)
            } else {
                quote!(0.0)
            };
            let sub = inner.iter().map(|&q| {
                let (x, y) = (format_ident!("l{}_{}", k, q), format_ident!("l{}_{}", l, q));
                quote!(- #x * #y)
            });
            let lk = format_ident!("l{}_{}", k, l);
            let il = format_ident!("il{}", l);
            body.extend(quote!(let #lk = (#s #(#sub)*) * #il;));
        }
        let skk = format_ident!("s{}_{}", k, k);
        if !s_nz[k][k] {
            // A zero row: no equality to factor (its side decides
            // feasibility, which the general solver reports).
            return quote!(#sig { let _ = p; None });
        }
        let sub = (0..k).filter(|&q| l_nz[k][q]).map(|q| {
            let x = format_ident!("l{}_{}", k, q);
            quote!(- #x * #x)
        });
        let piv = format_ident!("piv{}", k);
        let lkk = format_ident!("l{}_{}", k, k);
        let ik = format_ident!("il{}", k);
        body.extend(quote! {
            let #piv = #skk #(#sub)*;
            if !(#piv > <f64 as ::tfa_runtime::real::Real>::SCHUR_PIVOT_TOL * #skk) { return None; }
            let #lkk = libm::sqrt(#piv);
            let #ik = 1.0 / #lkk;
        });
    }
    // Two solves of S y = r: r = b, then the residual.
    let solve = |body: &mut TokenStream, r: &dyn Fn(usize) -> TokenStream, tag: &str| {
        for k in 0..m {
            let t = format_ident!("t{}_{}", tag, k);
            let rk = r(k);
            let sub = (0..k).filter(|&q| l_nz[k][q]).map(|q| {
                let (l, tq) = (
                    format_ident!("l{}_{}", k, q),
                    format_ident!("t{}_{}", tag, q),
                );
                quote!(- #l * #tq)
            });
            let ik = format_ident!("il{}", k);
            body.extend(quote!(let #t = (#rk #(#sub)*) * #ik;));
        }
        for k in (0..m).rev() {
            let y = format_ident!("y{}_{}", tag, k);
            let t = format_ident!("t{}_{}", tag, k);
            let sub = (k + 1..m).filter(|&q| l_nz[q][k]).map(|q| {
                let (l, yq) = (
                    format_ident!("l{}_{}", q, k),
                    format_ident!("y{}_{}", tag, q),
                );
                quote!(- #l * #yq)
            });
            let ik = format_ident!("il{}", k);
            body.extend(quote!(let #y = (#t #(#sub)*) * #ik;));
        }
    };
    let x_from = |body: &mut TokenStream, y: &dyn Fn(usize) -> TokenStream, tag: &str| {
        for j in 0..n {
            let terms: Vec<TokenStream> = (0..m)
                .filter(|&k| pattern[k].contains(&j))
                .map(|k| {
                    let a = a(k, j);
                    let yk = y(k);
                    quote!(#a * #yk)
                })
                .collect();
            let x = format_ident!("x{}_{}", tag, j);
            let d = format_ident!("d{}", j);
            if terms.is_empty() {
                body.extend(quote!(let #x = 0.0;));
            } else {
                body.extend(quote!(let #x = #d * (#(#terms)+*);));
            }
        }
    };
    let side = |k: usize| {
        let ii = lit_usize(eq[k]);
        quote!(p.row_lower[#ii])
    };
    solve(&mut body, &side, "a");
    x_from(
        &mut body,
        &|k| {
            let y = format_ident!("ya_{}", k);
            quote!(#y)
        },
        "a",
    );
    // Residual of each row against the runtime solver's tolerance: row `k`
    // of `S y = b` is `a_k x + y_k / w_k = b_k` (a soft row's slack is
    // `s = -y_k / w_k` in `a_k x - s = b_k`).
    let mut checks = Vec::new();
    for k in 0..m {
        let r = format_ident!("r{}", k);
        let bk = side(k);
        let prods: Vec<TokenStream> = pattern[k]
            .iter()
            .map(|&j| {
                let a = a(k, j);
                let x = format_ident!("xa_{}", j);
                quote!(#a * #x)
            })
            .collect();
        let abs_prods = prods.iter().map(|t| quote!(libm::fabs(#t)));
        let (slack, abs_slack) = if soft[k] {
            let (y, iw) = (format_ident!("ya_{}", k), format_ident!("iw{}", k));
            (quote!(+ #y * #iw), quote!(+ libm::fabs(#y * #iw)))
        } else {
            (quote!(), quote!())
        };
        body.extend(quote!(let #r = #bk - (0.0 #(+ #prods)* #slack);));
        checks.push(quote! {
            libm::fabs(#r) <= <f64 as ::tfa_runtime::real::Real>::SCHUR_RESIDUAL_TOL * (libm::fabs(#bk) #(+ #abs_prods)* #abs_slack)
        });
    }
    if !checks.is_empty() {
        body.extend(quote!(if !(#(#checks)&&*) { return None; }));
    }
    solve(
        &mut body,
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
    x_from(
        &mut body,
        &|k| {
            let yb = format_ident!("yb_{}", k);
            quote!(#yb)
        },
        "c",
    );
    for j in 0..n {
        let (xa, xc, xb) = (
            format_ident!("xa_{}", j),
            format_ident!("xc_{}", j),
            format_ident!("xb_{}", j),
        );
        body.extend(quote!(let #xb = #xa + #xc;));
    }
    body.extend(acceptance(g, set, n, &eq));
    quote!(#sig { #body })
}

/// Accepts the equality solution `xb_*` where it is the solution: every
/// bound and every side of the other rows holds by the runtime solver's
/// rule (`FEASIBLE_TOL` relative, on the row divided by its power-of-two
/// equilibration), then reports activity as it does and returns the
/// `Solution`.
fn acceptance(g: &Graph, set: &RowSet, n: usize, eq: &[usize]) -> TokenStream {
    let mut body = TokenStream::new();
    let xs: Vec<Ident> = (0..n).map(|j| format_ident!("xb_{}", j)).collect();
    let norm1 = xs
        .iter()
        .fold(quote!(0.0), |acc, x| quote!(#acc + libm::fabs(#x)));
    body.extend(quote! {
        let tol = <f64 as ::tfa_runtime::real::Real>::FEASIBLE_TOL;
        let xn: f64 = #norm1;
        if !xn.is_finite() { return None; }
    });
    let mut cs = Vec::new();
    let mut bounds = Vec::new();
    for (j, x) in xs.iter().enumerate() {
        let jj = lit_usize(j);
        let c = format_ident!("c{}", j);
        body.extend(quote! {
            let lo = p.x_lower[#jj];
            let hi = p.x_upper[#jj];
            if #x - lo < -tol * (libm::fabs(lo) + libm::fabs(#x)) || hi - #x < -tol * (libm::fabs(hi) + libm::fabs(#x)) {
                return None;
            }
            let #c = if #x < lo { lo } else if #x > hi { hi } else { #x };
        });
        bounds.push(
            quote!(::tfa_runtime::solver::side_activity(#c, p.x_lower[#jj], p.x_upper[#jj], 1.0)),
        );
        cs.push(c);
    }
    let mut rows = Vec::new();
    for i in 0..set.len() {
        let has_side = set.lower[i].is_some() || set.upper[i].is_some();
        if eq.contains(&i) || !has_side {
            rows.push(quote!(0));
            continue;
        }
        let ii = lit_usize(i);
        let pattern = row_pattern(g, set, i, n);
        let dot = |v: &[Ident]| {
            pattern.iter().fold(quote!(0.0), |acc, &j| {
                let jj = lit_usize(j);
                let x = &v[j];
                quote!(#acc + p.a[#ii][#jj] * #x)
            })
        };
        let norm = max_abs(i, &pattern);
        let (v, vc) = (dot(&xs), dot(&cs));
        let act = format_ident!("act{}", i);
        let soft = is_soft(set, i);
        let weight = if soft {
            quote! {
                let w = p.weight[#ii];
                if !(w > 0.0 && w < f64::INFINITY) { return None; }
            }
        } else {
            quote!()
        };
        // A soft row counts as active beyond its side.
        let clamp = if soft {
            quote!(let vc = if vc < lo { lo } else if vc > up { up } else { vc };)
        } else {
            quote!()
        };
        body.extend(quote! {
            let #act = {
                #weight
                let lo = p.row_lower[#ii];
                let up = p.row_upper[#ii];
                let norm = #norm;
                let v = #v;
                if !v.is_finite() { return None; }
                let mag = xn * ::tfa_runtime::solver::equilibration_scale(norm);
                if v - lo < -tol * (libm::fabs(lo) + mag) || up - v < -tol * (libm::fabs(up) + mag) {
                    return None;
                }
                let vc = #vc;
                #clamp
                ::tfa_runtime::solver::side_activity(vc, lo, up, if norm > 0.0 { norm } else { 1.0 })
            };
        });
        rows.push(quote!(#act));
    }
    body.extend(quote! {
        let row_active = [#(#rows),*];
        let bound_active = [#(#bounds),*];
        let bounds_active = row_active.iter().any(|&a| a != 0) || bound_active.iter().any(|&a| a != 0);
        Some(::tfa_runtime::solver::Solution {
            x: [#(#cs),*],
            row_active,
            bound_active,
            status: ::tfa_runtime::solver::Status { bounds_active, ..::tfa_runtime::solver::Status::default() },
        })
    });
    body
}
