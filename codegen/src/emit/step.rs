//! The code of a generated module: the evaluation of the dual problem's
//! rows (`evaluate`), the tick (`step`) with disturbance rejection, and the
//! helpers they call.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::body::{Body, Chunking, is_zero};
use super::module::lit_usize;
use super::ops::OpCount;
use super::shape::Shape;
use crate::dual::RowSet;
use crate::expr::{Graph, Id, SymId};
use crate::task::Priority;

/// The straight-line evaluation of every row, bound, weight, Jacobian
/// entry and monitor.
pub(super) struct EvaluationBody {
    /// `let` statements shared by all assignments.
    lets: TokenStream,
    /// Every value written into the rows, as a check that it is valid
    /// (finite; a side not the wrong infinity).
    checks: CheckList,
    /// The subset of `checks` the fused specialized solves do not make on
    /// their own (see [`Checks`]).
    fused_checks: CheckList,
    /// Assignments of the controller rows into `ev`.
    fill_controller: TokenStream,
    /// Assignments of the estimator rows into `ev`.
    fill_estimator: TokenStream,
    /// Assignments of the monitor events and named outputs into `ev`.
    fill_monitors: TokenStream,
    /// Assignments of the disturbance models' gains into `ev`, and the
    /// check that they are finite (empty without models).
    fill_models: TokenStream,
    /// `let model_gains = [..]` from the `let`s, for the fused step (empty
    /// without models).
    model_lets: TokenStream,
    /// The import of `wrap_angle` (`tfa_runtime::eval`), if the task uses
    /// `angle_diff`.
    pub wrap_angle: TokenStream,
    /// `let` statements (operation nodes).
    pub n_lets: usize,
    /// The chunk functions of a long evaluation (module-level items).
    pub items: TokenStream,
    /// How many.
    pub n_chunks: usize,
    /// Structurally nonzero Jacobian entries written.
    pub nonzeros: usize,
    /// The specialized solves fused into `step` (see [`fused_solves`]).
    fused: TokenStream,
    /// The task errors, prediction errors, monitor events and named
    /// outputs as array expressions of the `let`s (what `step` returns
    /// without building an `Evaluation`).
    direct_outputs: [TokenStream; 4],
}

/// The most `let`s of the evaluation in one function: a longer one is split
/// into `evaluate_part_*` functions (see [`Chunking`]). Above the 949 of
/// contour scenario 2, so the paper's tasks stay one block.
const EVALUATE_CHUNK_LETS: usize = 1000;

/// Every node `evaluate` computes, in a fixed order.
fn evaluated_nodes(s: &Shape) -> Vec<Id> {
    let mut outputs: Vec<Id> = Vec::new();
    let mut collect = |set: &RowSet| {
        for i in 0..set.len() {
            outputs.push(set.value[i]);
            outputs.push(set.error[i]);
            outputs.extend(set.lower[i]);
            outputs.extend(set.upper[i]);
            if let Priority::Soft(w) = set.rows[i].priority {
                outputs.push(w);
            }
            outputs.extend_from_slice(&set.jacobian[i]);
            outputs.extend_from_slice(&set.j_u[i]);
            outputs.extend(set.enabled[i]);
        }
    };
    collect(&s.dual.controller);
    collect(&s.dual.estimator);
    outputs.extend(s.dual.monitors.iter().map(|(_, m)| *m));
    outputs.extend(s.dual.named_outputs.iter().map(|(_, v)| *v));
    outputs.extend(s.dual.models.iter().flat_map(|m| m.nodes()));
    outputs
}

impl EvaluationBody {
    pub fn new(s: &Shape) -> Self {
        let g = &s.g;
        let outputs = evaluated_nodes(s);
        let read = |sym: SymId| s.read[sym.index()].clone();
        let chunking = Chunking {
            max_lets: EVALUATE_CHUNK_LETS,
            prefix: "evaluate_part_",
            params: quote!(state: &State, params: &Params, inputs: &Inputs),
            args: quote!(state, params, inputs),
        };
        let body = Body::chunked(g, &outputs, &read, &chunking);
        // The wrap-around of angle_diff, only where the task uses it (the
        // same formula as the interpreter's).
        let uses_wrap = g.cone(&outputs).iter().any(|&id| {
            matches!(
                g.node(id),
                crate::expr::Node::Bin(crate::expr::BinOp::AngleDiff, _, _)
            )
        });
        let wrap_angle = if uses_wrap {
            quote!(
                use ::tfa_runtime::eval::wrap_angle;
            )
        } else {
            TokenStream::new()
        };
        let mut nonzeros = 0usize;
        let mut checks = Checks::default();
        let fill_controller = fill_rows(
            s,
            &body,
            &mut nonzeros,
            &mut checks,
            &s.dual.controller,
            quote!(ev.controller),
            quote!(ev.task_errors),
            quote!(ev.task_values),
            Some(quote!(ev.j_u)),
        );
        let fill_estimator = fill_rows(
            s,
            &body,
            &mut nonzeros,
            &mut checks,
            &s.dual.estimator,
            quote!(ev.estimator),
            quote!(ev.prediction_errors),
            quote!(ev.predictions),
            None,
        );
        let fill_monitors = s.dual.monitors.iter().enumerate().map(|(k, (_, m))| {
            let k = lit_usize(k);
            let m = body.expr(*m);
            quote!(ev.events[#k] = #m > 0.0;)
        });
        let fill_named = s.dual.named_outputs.iter().enumerate().map(|(k, (_, v))| {
            let k = lit_usize(k);
            let v = body.expr(*v);
            quote!(ev.named[#k] = #v;)
        });
        let fill_monitors = quote!(#(#fill_monitors)* #(#fill_named)*);
        let fill_models = model_gains(s, &body);
        let model_lets = fused_model_gains(s, &body);
        let fused = fused_solves(s, &body);
        let errors = |set: &RowSet| {
            let e = set.error.iter().map(|&e| body.expr(e));
            quote!([#(#e),*])
        };
        let events = s.dual.monitors.iter().map(|(_, m)| {
            let m = body.expr(*m);
            quote!(#m > 0.0)
        });
        let named = s.dual.named_outputs.iter().map(|(_, v)| body.expr(*v));
        let direct_outputs = [
            errors(&s.dual.controller),
            errors(&s.dual.estimator),
            quote!([#(#events),*]),
            quote!([#(#named),*]),
        ];
        let Checks {
            all: checks,
            uncovered: fused_checks,
        } = checks;
        EvaluationBody {
            fill_models,
            model_lets,
            fused_checks,
            fused,
            direct_outputs,
            checks,
            lets: body.lets.clone(),
            items: body.items.clone(),
            n_chunks: body.n_chunks,
            fill_controller,
            fill_estimator,
            fill_monitors,
            wrap_angle,
            n_lets: body.n_lets,
            nonzeros,
        }
    }
}

/// The disturbance models' gains written into `ev.model_gains`, then
/// refused with [`Error::NonFiniteModel`](tfa_runtime::Error) if one is
/// not finite (they depend on inputs and parameters only).
fn model_gains(s: &Shape, body: &Body) -> TokenStream {
    let mut ts = TokenStream::new();
    for (m, model) in s.dual.models.iter().enumerate() {
        let mm = lit_usize(m);
        let k = lit_usize(model.uncertainty);
        let g = model.nodes().map(|n| body.expr(n));
        ts.extend(quote! {
            ev.model_gains[#mm] = [#(#g),*];
            if !ev.model_gains[#mm].iter().all(|g| g.is_finite()) {
                return Err(Error::NonFiniteModel { uncertainty: #k });
            }
        });
    }
    ts
}

/// `let model_gains = [[c0, k1, k2, omega^2], ..];` from the `let`s (the
/// fused step's; the general path reads `ev.model_gains`), empty without
/// models.
fn fused_model_gains(s: &Shape, body: &Body) -> TokenStream {
    if s.dual.models.is_empty() {
        return TokenStream::new();
    }
    let rows = s.dual.models.iter().map(|m| {
        let g = m.nodes().map(|n| body.expr(n));
        quote!([#(#g),*])
    });
    quote!(let model_gains: [[f64; 4]; N_MODELS] = [#(#rows),*];)
}

/// The validity checks of the values written into the rows.
///
/// `uncovered` are those the fused specialized solves do not make on
/// their own, which `step` tests before them: every other datum enters a
/// solve whose result is then not finite, or a comparison that is then
/// false (a coefficient of an equality row its pivot, of another row
/// with sides that row's value `a x`; a side `lo == up` or `lo < up`; a
/// soft weight `0 < w < ∞`), so that the solve declines and the general
/// path, which tests them all, reports the error. Not covered: the task
/// errors (no solve reads them), the entries of `J_y,xu` (a shift by an
/// infinity can open a one-sided row), the data of rows without sides
/// and the sides of rows behind a switch (which may replace them by
/// `∓∞`).
#[derive(Default)]
struct Checks {
    all: CheckList,
    uncovered: CheckList,
}

impl Checks {
    /// `value` must be finite (a constant is decided here; a value already
    /// in a list is not added again).
    fn finite(&mut self, g: &Graph, body: &Body, value: Id, covered: bool) {
        match g.as_const(value) {
            Some(c) if c.is_finite() => {}
            Some(_) => self.push(quote!(false), covered),
            None => {
                if !covered {
                    self.uncovered.add_finite(body, value);
                }
                self.all.add_finite(body, value);
            }
        }
    }

    /// Any other test (a side not `+∞` or not `-∞`).
    fn push(&mut self, check: TokenStream, covered: bool) {
        if !covered {
            self.uncovered.other.push(check.clone());
        }
        self.all.other.push(check);
    }
}

/// One set of checks: values that must be finite, tested together with
/// [`all_finite`](tfa_runtime::eval::all_finite) (a product with zero and
/// a sum each, which the compiler vectorizes, rather than a bit test and
/// a branch each), and other tests.
#[derive(Default, Clone)]
struct CheckList {
    finite: Vec<(Id, TokenStream)>,
    other: Vec<TokenStream>,
}

impl CheckList {
    fn add_finite(&mut self, body: &Body, value: Id) {
        if !self.finite.iter().any(|&(id, _)| id == value) {
            self.finite.push((value, body.expr(value)));
        }
    }
}

/// Assignments of the rows of `set`: errors, values, sides, soft weights,
/// Jacobian entries (structural zeros skipped, counted in `nonzeros`) and,
/// with `ju`, the entries of `J_y,xu`.
#[allow(clippy::too_many_arguments)]
fn fill_rows(
    s: &Shape,
    body: &Body,
    nonzeros: &mut usize,
    checks: &mut Checks,
    set: &RowSet,
    p: TokenStream,
    errors: TokenStream,
    values: TokenStream,
    ju: Option<TokenStream>,
) -> TokenStream {
    let g = &s.g;
    let mut ts = TokenStream::new();
    for i in 0..set.len() {
        let ii = lit_usize(i);
        let has_side = set.lower[i].is_some() || set.upper[i].is_some();
        // Sides a switch may set to ∓∞ hide their value from the solve.
        let switched = set.enabled[i].is_some();
        let e = body.expr(set.error[i]);
        let y = body.expr(set.value[i]);
        ts.extend(quote!(#errors[#ii] = #e; #values[#ii] = #y;));
        checks.finite(g, body, set.error[i], false);
        // An equality row's one side is both: below +∞ and above -∞ is
        // finite.
        let equality = set.lower[i].is_some() && set.lower[i] == set.upper[i];
        match (set.lower[i], equality) {
            (Some(lo), true) => checks.finite(g, body, lo, !switched),
            (Some(lo), false) => {
                let lo = body.expr(lo);
                checks.push(quote!(((#lo) < f64::INFINITY)), !switched);
            }
            (None, _) => {}
        }
        if let (Some(hi), false) = (set.upper[i], equality) {
            let hi = body.expr(hi);
            checks.push(quote!(((#hi) > f64::NEG_INFINITY)), !switched);
        }
        if let Some(lo) = set.lower[i] {
            let lo = body.expr(lo);
            ts.extend(quote!(#p.row_lower[#ii] = #lo;));
        }
        if let Some(hi) = set.upper[i] {
            let hi = body.expr(hi);
            ts.extend(quote!(#p.row_upper[#ii] = #hi;));
        }
        if let Some(on) = set.enabled[i] {
            // A disabled row has no sides: it takes no part in the solve.
            // (The switch reads as exactly 0 or 1.)
            let on = body.expr(on);
            ts.extend(quote! {
                if #on <= 0.0 {
                    #p.row_lower[#ii] = f64::NEG_INFINITY;
                    #p.row_upper[#ii] = f64::INFINITY;
                }
            });
        }
        if let Priority::Soft(w) = set.rows[i].priority {
            checks.finite(g, body, w, has_side);
            let w = body.expr(w);
            ts.extend(quote!(#p.hard[#ii] = false; #p.weight[#ii] = #w;));
        }
        if !set.rows[i].relaxable {
            ts.extend(quote!(#p.relaxable[#ii] = false;));
        }
        for (j, &a) in set.jacobian[i].iter().enumerate() {
            if is_zero(g, a) {
                continue;
            }
            *nonzeros += 1;
            let jj = lit_usize(j);
            checks.finite(g, body, a, has_side);
            let a = body.expr(a);
            ts.extend(quote!(#p.a[#ii][#jj] = #a;));
        }
        if let Some(ju) = &ju {
            for (k, &a) in set.j_u[i].iter().enumerate() {
                if is_zero(g, a) {
                    continue;
                }
                let kk = lit_usize(k);
                checks.finite(g, body, a, false);
                let a = body.expr(a);
                ts.extend(quote!(#ju[#ii][#kk] = #a;));
            }
        }
    }
    ts
}

/// The common tick without a `Problem`: the specialized estimator solve,
/// disturbance rejection and the specialized controller solve, reading
/// the evaluation's `let`s directly (sides where a switch disables their
/// row at `∓∞`, as `evaluate` writes them; the controller's sides shifted
/// by `J_u dhat` in the same operations as [`rejection`]), the
/// regularization and velocity bounds as the module's constants. A
/// labelled block, `'fast`, whose value is `Some((est, dhat, sol))`, or
/// `None` wherever a solve declines or a value is not `fine` (then `step`
/// builds the `Evaluation` and runs the general path, whose results these
/// are bitwise where it serves: the same arithmetic as `fast_estimator`
/// and `fast_controller` on the same values).
fn fused_solves(s: &Shape, body: &Body) -> TokenStream {
    let decline = quote!(break 'fast None);
    // The sides as `evaluate` leaves them, bound to `let`s.
    let mut sides = TokenStream::new();
    let side_lets = |sides: &mut TokenStream,
                     set: &RowSet,
                     tag: &str,
                     shift: &dyn Fn(usize) -> Option<TokenStream>| {
        for i in 0..set.len() {
            for (node, lower) in [(set.lower[i], true), (set.upper[i], false)] {
                let Some(node) = node else { continue };
                let name = format_ident!("{}_{}{}", if lower { "lo" } else { "up" }, tag, i);
                let v = body.expr(node);
                sides.extend(quote!(let #name = #v;));
                if let Some(on) = set.enabled[i] {
                    let on = body.expr(on);
                    let off = if lower {
                        quote!(f64::NEG_INFINITY)
                    } else {
                        quote!(f64::INFINITY)
                    };
                    sides.extend(quote!(let #name = if #on <= 0.0 { #off } else { #name };));
                }
                if let Some(shift) = shift(i) {
                    sides.extend(quote!(let #name = #name - #shift;));
                }
            }
        }
    };
    let side = |set: &RowSet, tag: &'static str, lower: bool| {
        let has: Vec<bool> = (0..set.len())
            .map(|i| {
                if lower {
                    set.lower[i].is_some()
                } else {
                    set.upper[i].is_some()
                }
            })
            .collect();
        move |i: usize| {
            if has[i] {
                let name = format_ident!("{}_{}{}", if lower { "lo" } else { "up" }, tag, i);
                quote!(#name)
            } else if lower {
                quote!(f64::NEG_INFINITY)
            } else {
                quote!(f64::INFINITY)
            }
        }
    };
    let (est_set, ctl_set) = (&s.dual.estimator, &s.dual.controller);
    // Never read for a hard row, which has no weight.
    let weight_of = |set: &RowSet, i: usize| match set.rows[i].priority {
        Priority::Soft(w) => body.expr(w),
        Priority::Hard => quote!(1.0),
    };
    side_lets(&mut sides, est_set, "e", &|_| None);
    let neg_inf = |_: usize| quote!(f64::NEG_INFINITY);
    let pos_inf = |_: usize| quote!(f64::INFINITY);
    let reg_e = |j: usize| {
        let jj = lit_usize(j);
        quote!(REG_E[#jj])
    };
    let a_e = |i: usize, j: usize| body.expr(est_set.jacobian[i][j]);
    let w_e = |i: usize| weight_of(est_set, i);
    let (lo_e, up_e) = (side(est_set, "e", true), side(est_set, "e", false));
    let est = super::fast::fast_block(
        &s.g,
        est_set,
        s.n_u,
        &super::fast::Source {
            a: &a_e,
            lower: &lo_e,
            upper: &up_e,
            weight: &w_e,
            x_lower: &neg_inf,
            x_upper: &pos_inf,
            reg: &reg_e,
            decline: decline.clone(),
            near_declines: true,
        },
    );
    // Disturbance rejection on the controller's sides.
    let mut shifts = TokenStream::new();
    let mut shifted = vec![false; s.m_c];
    for (i, shifted) in shifted.iter_mut().enumerate() {
        let terms: Vec<TokenStream> = ctl_set.j_u[i]
            .iter()
            .enumerate()
            .filter(|(_, a)| !is_zero(&s.g, **a))
            .map(|(k, &a)| {
                let kk = lit_usize(k);
                let a = body.expr(a);
                quote!(#a * dhat[#kk])
            })
            .collect();
        if terms.is_empty() {
            continue;
        }
        *shifted = true;
        let name = format_ident!("shift_c{}", i);
        shifts.extend(quote!(let #name = #(#terms)+*;));
    }
    let mut ctl_sides = TokenStream::new();
    side_lets(&mut ctl_sides, ctl_set, "c", &|i| {
        shifted[i].then(|| {
            let name = format_ident!("shift_c{}", i);
            quote!(#name)
        })
    });
    let x_lo = |j: usize| {
        let jj = lit_usize(j);
        quote!(-VELOCITY_LIMIT[#jj])
    };
    let x_up = |j: usize| {
        let jj = lit_usize(j);
        quote!(VELOCITY_LIMIT[#jj])
    };
    let reg_c = |j: usize| {
        let jj = lit_usize(j);
        quote!(REG_C[#jj])
    };
    let a_c = |i: usize, j: usize| body.expr(ctl_set.jacobian[i][j]);
    let w_c = |i: usize| weight_of(ctl_set, i);
    let (lo_c, up_c) = (side(ctl_set, "c", true), side(ctl_set, "c", false));
    let ctl = super::fast::fast_block(
        &s.g,
        ctl_set,
        s.n_c,
        &super::fast::Source {
            a: &a_c,
            lower: &lo_c,
            upper: &up_c,
            weight: &w_c,
            x_lower: &x_lo,
            x_upper: &x_up,
            reg: &reg_c,
            decline,
            near_declines: true,
        },
    );
    let (Some(est), Some(ctl)) = (est, ctl) else {
        // One of the two can never serve: every tick takes the general path.
        return quote! {
            let fast: Option<(::tfa_runtime::solver::Solution<N_U, M_E, f64>, [f64; N_U], ::tfa_runtime::solver::Solution<N_C, M_C, f64>)> = None;
        };
    };
    let dhat_items = dhat_items(s);
    let (pre_e, post_e, pre_c, post_c) = (est.pre, est.post, ctl.pre, ctl.post);
    // The controller's factorization first: it reads no side, so it does
    // not wait for the estimator, and the estimator's solve runs beside
    // its chain of divisions.
    // A model's gains that are not finite: the general path reports it.
    let (model_rates, _) = model_steps(s);
    let model_check = if s.dual.models.is_empty() {
        TokenStream::new()
    } else {
        quote! {
            if !model_gains.iter().all(|g| g.iter().all(|v| v.is_finite())) { break 'fast None; }
        }
    };
    quote! {
        let fast = 'fast: {
            if !fine { break 'fast None; }
            #model_check
            #pre_c
            #sides
            let est = { #pre_e #post_e };
            let xhat_u_dot = est.x;
            #model_rates
            let dhat: [f64; N_U] = [#(#dhat_items),*];
            #shifts
            #ctl_sides
            let sol = { #post_c };
            Some((est, dhat, sol))
        };
    }
}

/// Disturbance rejection: the controller's sides shifted by `J_u dhat`,
/// structural zeros skipped.
fn rejection(s: &Shape) -> TokenStream {
    let mut reject = TokenStream::new();
    for i in 0..s.m_c {
        let terms: Vec<TokenStream> = s.dual.controller.j_u[i]
            .iter()
            .enumerate()
            .filter(|(_, a)| !is_zero(&s.g, **a))
            .map(|(k, _)| {
                let ii = lit_usize(i);
                let kk = lit_usize(k);
                quote!(ev.j_u[#ii][#kk] * dhat[#kk])
            })
            .collect();
        if terms.is_empty() {
            continue;
        }
        let ii = lit_usize(i);
        reject.extend(quote! {
            let shift = #(#terms)+*;
            ctl.row_lower[#ii] -= shift;
            ctl.row_upper[#ii] -= shift;
        });
    }
    reject
}

/// The items of `dhat`: `xhat_u_dot` where rejection is on (always, or
/// behind its switch), 0 where it is off.
fn dhat_items(s: &Shape) -> Vec<TokenStream> {
    s.dual
        .reject
        .iter()
        .enumerate()
        .map(|(k, sw)| {
            let kk = lit_usize(k);
            match sw {
                None => quote!(xhat_u_dot[#kk]),
                Some(sym) => match s.switch_field(*sym) {
                    Some(f) => {
                        let f = format_ident!("{}", f);
                        quote!(if inputs.#f { xhat_u_dot[#kk] } else { 0.0 })
                    }
                    // The builder only accepts declared switches.
                    None => quote!(xhat_u_dot[#kk]),
                },
            }
        })
        .collect()
}

/// `let fine: bool`: every value written into the rows valid, in one pass
/// (the entries not written are the valid constants of `Problem::new`).
fn fine_let(checks: &CheckList) -> TokenStream {
    let mut parts = Vec::new();
    if !checks.finite.is_empty() {
        let finite = checks.finite.iter().map(|(_, v)| v);
        parts.push(quote!(::tfa_runtime::eval::all_finite(&[#(#finite),*])));
    }
    parts.extend(checks.other.iter().cloned());
    let fine = if parts.is_empty() {
        quote!(true)
    } else {
        quote!(#(#parts)&*)
    };
    quote!(let fine: bool = #fine;)
}

/// `let mut ev = Evaluation { .. }` filled in from the `let`s, velocity
/// bounds and regularization set, non-finite rows refused (`fine` from
/// [`fine_let`] in scope).
fn fill_evaluation(ev: &EvaluationBody) -> TokenStream {
    let EvaluationBody {
        fill_controller,
        fill_estimator,
        fill_monitors,
        fill_models,
        ..
    } = ev;
    let model_init = if fill_models.is_empty() {
        TokenStream::new()
    } else {
        quote!(model_gains: [[0.0; 4]; N_MODELS],)
    };
    // Only when a value is bad does the runtime search the rows for the
    // first bad one, to name it.
    quote! {
        let mut ev = Evaluation {
            controller: ::tfa_runtime::solver::Problem::new(),
            j_u: [[0.0; N_U]; M_C],
            estimator: ::tfa_runtime::solver::Problem::new(),
            task_errors: [0.0; M_C],
            task_values: [0.0; M_C],
            prediction_errors: [0.0; M_E],
            predictions: [0.0; M_E],
            events: [false; N_MONITORS],
            named: [0.0; N_NAMED_OUTPUTS],
            #model_init
        };
        #fill_controller
        #fill_estimator
        #fill_monitors
        #fill_models
        for j in 0..N_C {
            ev.controller.x_lower[j] = -VELOCITY_LIMIT[j];
            ev.controller.x_upper[j] = VELOCITY_LIMIT[j];
        }
        ev.controller.reg = REG_C;
        ev.estimator.reg = REG_E;
        if !fine {
            ::tfa_runtime::eval::check_rows(Side::Estimator, &ev.estimator, &ev.prediction_errors, &[[]; M_E])?;
            ::tfa_runtime::eval::check_rows(Side::Controller, &ev.controller, &ev.task_errors, &ev.j_u)?;
        }
    }
}

/// The body of `Controller::evaluate` after the check: the evaluation
/// filled in, velocity bounds and regularization set, non-finite rows
/// refused.
fn evaluate_body(ev: &EvaluationBody) -> TokenStream {
    let lets = &ev.lets;
    let fine = fine_let(&ev.checks);
    let fill = fill_evaluation(ev);
    quote! {
        let state = &self.state;
        let params = &self.params;
        #lets
        #fine
        #fill
        Ok(ev)
    }
}

/// What a solve `sol` of `problem` does when its hard rows cannot all
/// hold, by the task's `on_infeasible` policy; it binds `flags` (the
/// relaxed rows, `[bool; m]`).
fn on_infeasible(
    s: &Shape,
    sol: TokenStream,
    problem: TokenStream,
    side: TokenStream,
    flags: TokenStream,
    m: TokenStream,
) -> TokenStream {
    match s.task.options.on_infeasible {
        crate::task::OnInfeasible::Error => quote! {
            let #flags = [false; #m];
            if #sol.status.infeasible {
                let mut relaxed = [false; #m];
                let (worst, kept) = ::tfa_runtime::eval::relaxed_rows(&#problem, &#sol.x, &mut relaxed);
                let row = kept.or(worst).or_else(|| ::tfa_runtime::eval::worst_hard_row(&#problem, &#sol.x));
                return Err(Error::Infeasible { side: #side, row: row.unwrap_or(usize::MAX) });
            }
        },
        // The least-violation compromise, unless even the rows that may
        // not be relaxed (the joint limits) fail, or the data did.
        crate::task::OnInfeasible::Relax => quote! {
            let mut #flags = [false; #m];
            if #sol.status.infeasible {
                let (worst, kept) = ::tfa_runtime::eval::relaxed_rows(&#problem, &#sol.x, &mut #flags);
                if kept.is_some() || worst.is_none() || #sol.status.invalid_input || #sol.status.size_error {
                    let row = kept.or(worst).or_else(|| ::tfa_runtime::eval::worst_hard_row(&#problem, &#sol.x));
                    return Err(Error::Infeasible { side: #side, row: row.unwrap_or(usize::MAX) });
                }
            }
        },
    }
}

/// The body of the private `step_fused`: the evaluation's `let`s, then
/// the common tick fused ([`fused_solves`]: no `Problem` built); outputs,
/// integration (`Ok`), or `Err(Error::Declined)` where a specialized solve
/// declines.
fn step_body(s: &Shape, ev: &EvaluationBody) -> TokenStream {
    let lets = &ev.lets;
    // What the fused solves do not test themselves (see `Checks`).
    let fine = fine_let(&ev.fused_checks);
    let fused = &ev.fused;
    let model_lets = &ev.model_lets;
    let [task_errors, prediction_errors, events, named] = &ev.direct_outputs;
    let tail = step_tail(s, &quote!(Ok(out)));
    quote! {
        self.check(inputs)?;
        let state = &self.state;
        let params = &self.params;
        #lets
        #fine
        #model_lets
        #fused
        let Some((est, dhat, sol)) = fast else {
            return Err(Error::Declined);
        };
        let (task_errors, prediction_errors, events, named) = (#task_errors, #prediction_errors, #events, #named);
        let (relaxed_task_rows, relaxed_measurement_rows) = ([false; M_C], [false; M_E]);
        #tail
    }
}

/// The body of the private `step_general`: `evaluate`, the specialized
/// solves on the `Evaluation`, else the general solver; outputs,
/// integration.
fn general_step_body(s: &Shape) -> TokenStream {
    let (model_rates, _) = model_steps(s);
    let model_from_ev = if s.dual.models.is_empty() {
        TokenStream::new()
    } else {
        quote!(let model_gains = ev.model_gains;)
    };
    let dhat_items = dhat_items(s);
    let reject = rejection(s);
    let est_check = on_infeasible(
        s,
        quote!(est),
        quote!(ev.estimator),
        quote!(Side::Estimator),
        quote!(relaxed_measurement_rows),
        quote!(M_E),
    );
    let ctl_check = on_infeasible(
        s,
        quote!(sol),
        quote!(*ctl),
        quote!(Side::Controller),
        quote!(relaxed_task_rows),
        quote!(M_C),
    );
    let tail = step_tail(s, &quote!(Ok(out)));
    quote! {
        let mut ev = self.evaluate(inputs)?;
        // The build-time specialized equality solve where it is the
        // solution, else the general solver.
        let est = match fast_estimator(&ev.estimator) {
            Some(sol) => sol,
            None => ::tfa_runtime::solver::solve(&ev.estimator, MAX_ITER, &mut self.est_work),
        };
        #est_check
        #model_from_ev
        let xhat_u_dot = est.x;
        #model_rates
        let dhat: [f64; N_U] = [#(#dhat_items),*];
        // The rows as evaluated are shifted in place (no copy).
        let ctl = &mut ev.controller;
        #reject
        let sol = match fast_controller(ctl) {
            Some(sol) => sol,
            None => ::tfa_runtime::solver::solve(ctl, MAX_ITER, &mut self.ctl_work),
        };
        #ctl_check
        let (task_errors, prediction_errors, events, named) = (ev.task_errors, ev.prediction_errors, ev.events, ev.named);
        #tail
    }
}

/// The end of `step`: the outputs from both solutions, the integration
/// of the virtual states, estimates and time.
fn step_tail(s: &Shape, result: &TokenStream) -> TokenStream {
    let (model_rates, model_update) = model_steps(s);
    quote! {
        let xhat_u_dot = est.x;
        #model_rates
        let mut out = Outputs {
            u_q: [0.0; N_Q],
            u_v: [0.0; N_V],
            xhat_u_dot,
            dhat,
            xhat_u: [0.0; N_U],
            x_v: [0.0; N_V],
            task_errors,
            prediction_errors,
            events,
            named,
            relaxed_task_rows,
            relaxed_measurement_rows,
            saturated: [false; N_C],
            status: Status { estimator: est.status, controller: sol.status },
            time: self.state.t,
        };
        out.u_q.copy_from_slice(&sol.x[..N_Q]);
        out.u_v.copy_from_slice(&sol.x[N_Q..]);
        for j in 0..N_C {
            out.saturated[j] = sol.bound_active[j] != 0;
        }
        let dt = inputs.dt;
        for k in 0..N_V {
            self.state.x_v[k] += dt * out.u_v[k];
        }
        for k in 0..N_U {
            self.state.xhat_u[k] += dt * xhat_u_dot[k];
        }
        #model_update
        self.state.t += dt;
        out.x_v = self.state.x_v;
        out.xhat_u = self.state.xhat_u;
        #result
    }
}

/// The disturbance models in the tick (empty without models): the
/// estimates' rates `c0 delta + v` from the estimator's correction
/// `delta`, and the update of the models' states `[v, a]` (the
/// interpreter's arithmetic, in its order).
fn model_steps(s: &Shape) -> (TokenStream, TokenStream) {
    if s.dual.models.is_empty() {
        return (TokenStream::new(), TokenStream::new());
    }
    let mut rates = TokenStream::new();
    let mut update = TokenStream::new();
    for (m, model) in s.dual.models.iter().enumerate() {
        let mm = lit_usize(m);
        let k = lit_usize(model.uncertainty);
        rates.extend(quote! {
            xhat_u_dot[#k] = model_gains[#mm][0] * delta[#k] + self.state.model[#mm][0];
        });
        update.extend(quote! {
            {
                let [_, k1, k2, w2] = model_gains[#mm];
                let [v, a] = self.state.model[#mm];
                let d = delta[#k];
                self.state.model[#mm] = [v + dt * (a + k1 * d), a + dt * (k2 * d - w2 * v)];
            }
        });
    }
    (
        quote! {
            let delta = xhat_u_dot;
            let mut xhat_u_dot = delta;
            #rates
        },
        update,
    )
}

/// The arithmetic of `step` besides the evaluation and the specialized
/// solves: disturbance rejection and integration (for the operation
/// count).
fn step_own_ops(s: &Shape) -> TokenStream {
    let reject = rejection(s);
    let tail = step_tail(s, &quote!(Ok(out)));
    quote!(#reject #tail)
}

/// The body of the inherent `start`: the task's start values at `q` and
/// `held`, then the parameters and estimates they set (all or nothing).
fn start_body(s: &Shape) -> TokenStream {
    use crate::task::deploy::StartTarget;
    let starts = &s.task.deployment.start;
    let nodes: Vec<Id> = starts.iter().map(|d| d.value).collect();
    let read = |sym: SymId| s.read[sym.index()].clone();
    let body = Body::new(&s.g, &nodes, &read);
    let lets = &body.lets;
    let values = nodes.iter().map(|&n| body.expr(n));
    let n = lit_usize(nodes.len());
    let mut param_sets = Vec::new();
    let mut estimate_sets = Vec::new();
    for (i, d) in starts.iter().enumerate() {
        let i = lit_usize(i);
        match &d.target {
            StartTarget::Param(name) => {
                if let Some((f, _)) = s.param_fields.iter().find(|(_, p)| &p.name == name) {
                    let f = format_ident!("{}", f);
                    param_sets.push(quote!(params.#f = values[#i];));
                }
            }
            StartTarget::Estimate(name) => {
                if let Some(k) = s.task.uncertainties.iter().position(|u| &u.name == name) {
                    let k = lit_usize(k);
                    estimate_sets.push(quote!(self.state.xhat_u[#k] = values[#i];));
                }
            }
        }
    }
    quote! {
        let inputs = Inputs { q: *q, held: *held, ..Inputs::DEFAULT };
        let params = self.params;
        let state = self.state;
        #lets
        let values: [f64; #n] = [#(#values),*];
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFiniteStart { index });
        }
        let mut params = self.params;
        #(#param_sets)*
        params.check()?;
        self.params = params;
        #(#estimate_sets)*
        Ok(())
    }
}

/// The inherent `sensor_rotation` and the trait's, for a task with a
/// sensor frame (`sensor .., frame = ..`); nothing otherwise (the trait's
/// default says `None`).
pub(super) fn sensor_rotation(s: &Shape) -> (TokenStream, TokenStream) {
    let frames: Vec<(usize, [Id; 9])> = s
        .task
        .deployment
        .sensors
        .iter()
        .enumerate()
        .filter_map(|(k, d)| d.frame.map(|f| (k, f)))
        .collect();
    if frames.is_empty() {
        return (TokenStream::new(), TokenStream::new());
    }
    let read = |sym: SymId| s.read[sym.index()].clone();
    let arms = frames.iter().map(|(k, f)| {
        let body = Body::new(&s.g, f, &read);
        let lets = &body.lets;
        let e: Vec<TokenStream> = f.iter().map(|&n| body.expr(n)).collect();
        let (r0, r1, r2) = (&e[0..3], &e[3..6], &e[6..9]);
        let k = lit_usize(*k);
        quote! {
            #k => {
                #lets
                [[#(#r0),*], [#(#r1),*], [#(#r2),*]]
            }
        }
    });
    let inherent = quote! {
        #[doc = " The orientation of sensor `sensor` (index into `DEPLOYMENT.sensors`) in the robot's base frame at the joint positions `q` and `held`, from the task's `sensor .., frame = ..`: rows are the base axes, columns the sensor's. `None` for a sensor without a frame or a value that is not finite."]
        #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, unused_variables)]
        pub fn sensor_rotation(&self, sensor: usize, q: &[f64; N_Q], held: &[f64; N_HELD]) -> Option<[[f64; 3]; 3]> {
            let inputs = Inputs { q: *q, held: *held, ..Inputs::DEFAULT };
            let params = self.params;
            let state = self.state;
            let r: [[f64; 3]; 3] = match sensor {
                #(#arms)*
                _ => return None,
            };
            r.iter().flatten().all(|v| v.is_finite()).then_some(r)
        }
    };
    let in_trait = quote! {
        // A task without joints has `N_Q + N_HELD = 0`.
        #[allow(clippy::absurd_extreme_comparisons)]
        fn sensor_rotation(&self, sensor: usize, q: &[f64]) -> Option<[[f64; 3]; 3]> {
            if q.len() < N_Q + N_HELD {
                return None;
            }
            let held = q.get(N_Q..).unwrap_or(&[]);
            Controller::sensor_rotation(self, sensor, &::tfa_runtime::controller::array_from_slots(q, 0.0), &::tfa_runtime::controller::array_from_slots(held, 0.0))
        }
    };
    (inherent, in_trait)
}

/// The inherent `impl Controller` (`new`, `reset`, `start`, `check`,
/// `evaluate`, `step`) with the module-level functions it calls, and the
/// operation count of one tick's straight-line code.
pub(super) fn controller_impl(s: &Shape, ev: &EvaluationBody) -> (TokenStream, OpCount) {
    let checked_exprs = s.checked.iter().map(|(e, _)| e);
    let start = start_body(s);
    let evaluate = evaluate_body(ev);
    let step = step_body(s, ev);
    let step_general = general_step_body(s);
    let fast_ctl = super::fast::fast_solve(
        &s.g,
        &s.dual.controller,
        s.n_c,
        &format_ident!("fast_controller"),
        &quote!(N_C),
        &quote!(M_C),
    );
    let fast_est = super::fast::fast_solve(
        &s.g,
        &s.dual.estimator,
        s.n_u,
        &format_ident!("fast_estimator"),
        &quote!(N_U),
        &quote!(M_E),
    );
    let parts = &ev.items;
    // What a tick runs where the specialized solves serve: the evaluation,
    // the two solves (counted once, from their functions: `step` fuses
    // the same code) and `step`'s own arithmetic.
    let ops = [&evaluate, &step_own_ops(s), &fast_ctl, &fast_est, parts]
        .into_iter()
        .fold(OpCount::default(), |c, t| c.plus(OpCount::of(t)));
    let tokens = quote! {
        #parts
        #fast_ctl
        #fast_est

        // Generated arithmetic: literals are exact round-trip values (some
        // happen to be close to pi), loops index several arrays at once.
        // Tasks without virtual states, uncertainties or parameters leave
        // some of the uniform code unused or looping over empty ranges.
        #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, clippy::needless_range_loop, clippy::too_many_lines, clippy::reversed_empty_ranges, unused_variables, unused_mut)]
        impl Controller {
            #[doc = " State at its initial values, default parameters."]
            pub const fn new() -> Self {
                Controller { state: State::INITIAL, params: Params::DEFAULT, est_work: ::tfa_runtime::solver::Workspace::new(), ctl_work: ::tfa_runtime::solver::Workspace::new() }
            }

            #[doc = " Resets the state to its initial values (parameters are kept)."]
            pub fn reset(&mut self) {
                self.state = State::INITIAL;
            }

            #[doc = " Takes the task's start values (`at_start = ..`) at the joint positions `q` and `held`: what a deploy loop calls at the first robot state. All or nothing: a non-finite value or a parameter check that fails leaves the controller as it was."]
            pub fn start(&mut self, q: &[f64; N_Q], held: &[f64; N_HELD]) -> Result<(), Error> {
                #start
            }

            #[doc = " Checks every input, state and parameter for finiteness, and the gains and weights that depend on parameters ([`Params::check`])."]
            #[inline]
            pub fn check(&self, inputs: &Inputs) -> Result<(), Error> {
                // (Two comparisons, false for NaN, rather than a bit test.)
                if !(inputs.dt > 0.0 && inputs.dt < f64::INFINITY) {
                    return Err(Error::TimeStep);
                }
                let values: [f64; N_CHECKED] = [#(#checked_exprs),*];
                // One branch where all is well (every tick).
                if !::tfa_runtime::eval::all_finite(&values) {
                    let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
                    return Err(Error::NonFiniteInput { index });
                }
                self.params.check()
            }

            #[doc = " Evaluates the rows of both solves at the current state (no solve, no state change)."]
            pub fn evaluate(&self, inputs: &Inputs) -> Result<Evaluation, Error> {
                self.check(inputs)?;
                #evaluate
            }

            #[doc = " One tick: evaluate, solve the estimator (eq. 20), then the controller (eq. 15) with disturbance rejection, integrate (eq. 3 and 16). No allocation, no panic; on error the state is unchanged."]
            // Its own function (the no-panic check walks the call graph
            // from it); the two paths in two others, so that the stack of
            // the fallback does not come on top of the common tick's. The
            // common tick returns this type (`Error::Declined` where it
            // declines), so that it writes its outputs in place.
            #[inline(never)]
            pub fn step(&mut self, inputs: &Inputs) -> Result<Outputs, Error> {
                match self.step_fused(inputs) {
                    Err(Error::Declined) => self.step_general(inputs),
                    result => result,
                }
            }

            #[doc = " The common tick: the evaluation with the specialized solves fused into it (no `Problem` built); `Err(Error::Declined)` where one declines."]
            // The fused solves: NaN-aware negated comparisons, and
            // coefficients and bounds that are literals or constants here.
            #[allow(clippy::neg_cmp_op_on_partial_ord, clippy::nonminimal_bool, clippy::neg_multiply, clippy::identity_op, clippy::eq_op, clippy::overly_complex_bool_expr)]
            #[inline(never)]
            fn step_fused(&mut self, inputs: &Inputs) -> Result<Outputs, Error> {
                #step
            }

            #[doc = " The tick where a specialized solve declines (a side or bound active, a row disabled, a value not finite): [`Controller::evaluate`], then the solves on the `Evaluation`."]
            #[cold]
            #[inline(never)]
            fn step_general(&mut self, inputs: &Inputs) -> Result<Outputs, Error> {
                #step_general
            }
        }
    };
    (tokens, ops)
}
