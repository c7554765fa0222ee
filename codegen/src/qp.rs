//! The weighted, regularized least-squares QP of the task function approach,
//! solved with [clarabel](https://clarabel.org).
//!
//! Each control tick the controller (paper eq. 15) and the estimator
//! (eq. 20) resolve a small dense problem in the unknowns `x ∈ R^n`:
//!
//! | kind                 | constraint                                   | cost          |
//! |----------------------|----------------------------------------------|---------------|
//! | hard equality row    | `a_i · x = b_i`                              |               |
//! | soft equality row    | `a_i · x - s_i = b_i`                        | `½ w_i s_i²`  |
//! | hard inequality row  | `lo_i ≤ a_i · x ≤ hi_i` (one side may be ∞)  |               |
//! | soft inequality row  | `lo_i ≤ a_i · x - s_i ≤ hi_i`                | `½ w_i s_i²`  |
//! | bound on an unknown  | `lo_j ≤ x_j ≤ hi_j` (±∞ allowed)             |               |
//! | regularization       |                                              | `½ μ r_j x_j²`|
//!
//! and the objective is `½ Σ_soft w_i s_i² + ½ μ Σ_j r_j x_j²` with `μ`
//! ([`Options::regularization`], `1e-5` by default like eTaSL) and the
//! per-unknown weights `r_j` ([`Problem::set_reg_weight`], `1` by default;
//! the paper's code gives a cheap virtual state `0.01`). An underdetermined
//! problem therefore yields the minimum `R`-weighted-norm solution, an
//! overdetermined soft one the weighted least-squares solution.
//!
//! # Formulation for clarabel
//!
//! Variables `z = [x; s̃]` with one slack per soft row, entering as
//! `s = s̃ / √w` so that every slack costs `½ s̃²` whatever the weights;
//! `P = diag(μ r_j, 1)` divided by its largest entry (the minimizer does not
//! change; with hard rows only it keeps clarabel's gap tolerance meaningful
//! although `μ` is tiny), `q = 0`. Equality rows and fixed bounds
//! (`lo == hi`) go to a zero cone; every finite side of an inequality row or
//! bound becomes one row of a nonnegative cone (`a·x ≤ hi` as
//! `a·x + s = hi`, `a·x ≥ lo` as `-a·x + s = -lo`, `s ≥ 0`); infinite sides
//! are dropped. Each constraint row (with its slack coefficient) is first
//! divided by `‖a_i‖∞` ([`Options::equilibrate_rows`]), so that rows in
//! newtons and rows in metres enter with comparable magnitudes; clarabel's
//! own Ruiz equilibration then works on top. Dense rows become CSC without
//! the exact zeros. None of this changes the solution, and everything
//! reported is in the caller's units.
//!
//! The interior point solution is then *polished* ([`Options::polish`]):
//! the equality-constrained QP on the active set clarabel found is solved by
//! a dense `LDLᵀ` with iterative refinement and kept if it is optimal (see
//! [`Solution::polished`]). This removes the pull that inactive inequalities
//! still exert on an interior point, which is visible (`~1e-6`) in the
//! directions only `μ = 1e-5` determines, and makes the result agree with a
//! dense factorization of the same equality-constrained problem (what the
//! generated code computes) to rounding.
//!
//! # Tolerances
//!
//! The defaults ([`Options::default`]) set clarabel's gap, feasibility and
//! infeasibility tolerances to `1e-10` (its own defaults are `1e-8`) and its
//! iterative refinement tolerances to `1e-16`, i.e. "refine until it stops
//! improving" (with its defaults, `1e-12`/`1e-13`, the directions that only
//! `μ` determines come out wrong by up to `~1e-7` relative). The tests of
//! this module measure (well-scaled random problems, n ≤ 10, up to 16 rows,
//! and rows with coefficients of 1e3 and 1e-3 side by side):
//!
//! - hard equality rows hold to `≤ 2e-15` absolute (`≤ 5e-16` relative to
//!   their scale for the mixed-scale rows); `1e-9` was asked for;
//! - `x` matches the closed-form min-norm, weighted least-squares and
//!   null-space (hard + soft) solutions to `≤ 2e-10` relative, and the
//!   closed-form solution on the reported active set to `≤ 3e-15` (asked:
//!   `1e-7`); the reference itself is only good to the conditioning of the
//!   problem (`~1e-16 · w/μ`);
//! - active bounds and inequality rows hold to rounding;
//! - without polishing the interior point solution alone is within `4e-10`
//!   of the equality-only references and within `2e-9` on problems with
//!   active inequalities;
//! - a tick of the paper's size (10 unknowns, 9 hard rows, 3 soft rows,
//!   bounds on 6 joints) takes about 8 iterations and 0.1 ms.
//!
//! Equality-only problems take clarabel 0 iterations (its initial point
//! already satisfies the termination criteria).
//!
//! # Infeasibility
//!
//! When clarabel certifies primal infeasibility, [`solve`] names the hard rows
//! and bounds involved by solving a diagnostic relaxation: every hard row and
//! bound gets a slack `t` with unit weight (on the equilibrated row, so `t` is
//! measured in the units of `x`), soft rows are dropped and the regularization
//! is divided by [`Options::diagnostic_weight`]. The rows whose relaxed
//! violation `|t|` exceeds [`Options::infeasibility_tol`] are reported,
//! largest violation first. Because the relaxation minimizes the sum of
//! squared violations, a conflict is spread over all the rows that take part
//! in it, while rows that can be satisfied without harming the others (even
//! if they share unknowns with the conflict) end up with `t ≈ 0`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

mod polish;
#[cfg(test)]
mod tests;

/// How strongly a [`Row`] is enforced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Priority {
    /// The row must hold exactly (up to the solver tolerance); if it cannot,
    /// [`solve`] reports [`QpError::Infeasible`].
    Hard,
    /// The row may be violated by a slack `s` at cost `½ weight s²`.
    Soft {
        /// The weight of the squared violation; must be finite and `> 0`.
        weight: f64,
    },
}

/// One linear constraint row `lower ≤ a · x ≤ upper` of a [`Problem`].
///
/// An equality row has `lower == upper`; a one-sided row has `-∞` as its
/// `lower` or `+∞` as its `upper`. A row with both sides infinite is
/// accepted and has no effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row<'a> {
    /// The name reported in errors (e.g. `"g2: contact force"`).
    pub name: &'a str,
    /// The coefficients, one per unknown (length [`Problem::n`]).
    pub a: &'a [f64],
    /// The lower side; `-∞` for none. NaN and `+∞` are rejected.
    pub lower: f64,
    /// The upper side; `+∞` for none. NaN and `-∞` are rejected.
    pub upper: f64,
    /// Hard or soft (weighted).
    pub priority: Priority,
}

impl<'a> Row<'a> {
    /// The equality row `a · x = target`.
    pub fn equal(name: &'a str, a: &'a [f64], target: f64, priority: Priority) -> Self {
        Self::between(name, a, target, target, priority)
    }

    /// The two-sided row `lower ≤ a · x ≤ upper`.
    pub fn between(
        name: &'a str,
        a: &'a [f64],
        lower: f64,
        upper: f64,
        priority: Priority,
    ) -> Self {
        Self {
            name,
            a,
            lower,
            upper,
            priority,
        }
    }

    /// The one-sided row `a · x ≤ upper`.
    pub fn at_most(name: &'a str, a: &'a [f64], upper: f64, priority: Priority) -> Self {
        Self::between(name, a, f64::NEG_INFINITY, upper, priority)
    }

    /// The one-sided row `a · x ≥ lower`.
    pub fn at_least(name: &'a str, a: &'a [f64], lower: f64, priority: Priority) -> Self {
        Self::between(name, a, lower, f64::INFINITY, priority)
    }

    /// Whether this is an equality row (`lower == upper`).
    pub fn is_equality(&self) -> bool {
        self.lower == self.upper
    }
}

/// Solver settings for [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// The regularization `μ` in `½ μ Σ_j r_j x_j²`; `1e-5` by default (as in
    /// eTaSL). Must be finite and `≥ 0`.
    pub regularization: f64,
    /// Absolute duality-gap tolerance (clarabel `tol_gap_abs`); `1e-10`.
    pub eps_abs: f64,
    /// Relative duality-gap tolerance (clarabel `tol_gap_rel`); `1e-10`.
    pub eps_rel: f64,
    /// Relative primal/dual residual tolerance (clarabel `tol_feas`);
    /// `1e-10`.
    pub eps_feas: f64,
    /// Tolerance of the infeasibility certificates (clarabel
    /// `tol_infeas_abs` and `tol_infeas_rel`); `1e-10`.
    pub eps_infeas: f64,
    /// Maximum number of interior point iterations; `100`.
    pub max_iter: u32,
    /// Divide every constraint row by `‖a_i‖∞` before handing it to clarabel
    /// (undone for everything reported); `true`.
    pub equilibrate_rows: bool,
    /// An inequality side or bound is reported active when the row value is
    /// within `active_tol · max(1, |side|)` of it (measured on the row divided
    /// by `‖a_i‖∞`); `1e-7`.
    pub active_tol: f64,
    /// A solution (also an `AlmostSolved` one) is accepted only if every hard
    /// row and bound holds to `accept_tol · max(1, ‖x‖∞)` (measured on the row
    /// divided by `‖a_i‖∞`); otherwise [`QpError::SolverFailed`]. `1e-7`.
    pub accept_tol: f64,
    /// In the infeasibility diagnosis, hard rows and bounds whose relaxed
    /// violation (divided by `‖a_i‖∞`) exceeds this are reported; `1e-6`.
    pub infeasibility_tol: f64,
    /// In the infeasibility diagnosis, the weight of the relaxed hard rows
    /// relative to the regularization (the regularization is divided by this);
    /// `1e6`.
    pub diagnostic_weight: f64,
    /// Polish the interior point solution on its active set (see
    /// [`Solution::polished`]); `true`.
    pub polish: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            regularization: 1e-5,
            eps_abs: 1e-10,
            eps_rel: 1e-10,
            eps_feas: 1e-10,
            eps_infeas: 1e-10,
            max_iter: 100,
            equilibrate_rows: true,
            active_tol: 1e-7,
            accept_tol: 1e-7,
            infeasibility_tol: 1e-6,
            diagnostic_weight: 1e6,
            polish: true,
        }
    }
}

/// Errors of [`solve`] and of filling a [`Problem`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum QpError {
    /// A coefficient, side, bound or weight is NaN or infinite where that is
    /// not allowed (checked before the solver runs).
    #[error("non-finite {what} in `{row}`")]
    NonFinite {
        /// The row name, or `bounds of <unknown>`, `regularization weight of
        /// <unknown>`, `options`.
        row: String,
        /// What is non-finite, e.g. `coefficient 3`, `lower side`, `weight`.
        what: String,
    },
    /// A soft-row weight is `≤ 0`, or a regularization weight (or `μ`) is
    /// negative.
    #[error("invalid weight {weight} in `{row}`")]
    InvalidWeight {
        /// The row name, `regularization weight of <unknown>` or
        /// `regularization`.
        row: String,
        /// The offending weight.
        weight: f64,
    },
    /// The hard rows and bounds cannot all hold. `rows` names those involved
    /// (largest violation in the diagnostic relaxation first); bounds appear
    /// as `bounds of <unknown>`. It is empty if the diagnosis failed.
    #[error("{}", infeasible_message(rows))]
    Infeasible {
        /// The hard rows and bounds involved in the conflict.
        rows: Vec<String>,
    },
    /// clarabel stopped without a usable solution (iteration limit, numerical
    /// error, insufficient progress, or a solution whose hard rows do not
    /// hold to [`Options::accept_tol`]).
    #[error("QP solver failed: {status}")]
    SolverFailed {
        /// clarabel's status and details.
        status: String,
    },
    /// A row has the wrong length, or an unknown index is out of range.
    #[error("dimension mismatch in `{what}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// The row name or `unknown index`.
        what: String,
        /// The expected length (or the number of unknowns).
        expected: usize,
        /// The length (or index) given.
        got: usize,
    },
    /// An [`Options`] field is out of range (tolerances must be finite and
    /// `> 0`, `max_iter ≥ 1`).
    #[error("invalid option `{option}`: {value}")]
    InvalidOption {
        /// The field name.
        option: &'static str,
        /// The value given.
        value: f64,
    },
}

fn infeasible_message(rows: &[String]) -> String {
    if rows.is_empty() {
        "infeasible hard constraints (the rows involved could not be isolated)".to_string()
    } else {
        format!("infeasible hard constraints: {}", rows.join(", "))
    }
}

/// The QP data of one tick: rows, bounds and regularization weights over `n`
/// unknowns.
///
/// Fill it every tick: [`Problem::clear`] removes the rows but keeps the
/// allocated storage, the bounds, the regularization weights and the names
/// of the unknowns.
#[derive(Clone, Debug, Default)]
pub struct Problem {
    n: usize,
    coeffs: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    priority: Vec<Priority>,
    names: String,
    name_ends: Vec<usize>,
    bound_lower: Vec<f64>,
    bound_upper: Vec<f64>,
    reg: Vec<f64>,
    unknown_names: Vec<String>,
}

impl Problem {
    /// An empty problem in `n` unknowns named `x[0]`, `x[1]`, …, without
    /// bounds and with regularization weights `1`.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            bound_lower: vec![f64::NEG_INFINITY; n],
            bound_upper: vec![f64::INFINITY; n],
            reg: vec![1.0; n],
            unknown_names: (0..n).map(|j| format!("x[{j}]")).collect(),
            ..Self::default()
        }
    }

    /// The number of unknowns.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The number of rows pushed since the last [`Problem::clear`].
    pub fn num_rows(&self) -> usize {
        self.lower.len()
    }

    /// Removes all rows (keeping bounds, regularization weights, names and
    /// the allocated storage).
    pub fn clear(&mut self) {
        self.coeffs.clear();
        self.lower.clear();
        self.upper.clear();
        self.priority.clear();
        self.names.clear();
        self.name_ends.clear();
    }

    /// Removes all bounds (every unknown becomes free).
    pub fn clear_bounds(&mut self) {
        self.bound_lower.fill(f64::NEG_INFINITY);
        self.bound_upper.fill(f64::INFINITY);
    }

    /// Appends a row and returns its index. The data is copied; only the
    /// length of `row.a` is checked here, everything else in [`solve`].
    pub fn push_row(&mut self, row: Row<'_>) -> Result<usize, QpError> {
        if row.a.len() != self.n {
            return Err(QpError::DimensionMismatch {
                what: row.name.to_string(),
                expected: self.n,
                got: row.a.len(),
            });
        }
        self.coeffs.extend_from_slice(row.a);
        self.lower.push(row.lower);
        self.upper.push(row.upper);
        self.priority.push(row.priority);
        self.names.push_str(row.name);
        self.name_ends.push(self.names.len());
        Ok(self.lower.len() - 1)
    }

    /// The row with index `i`, if any.
    pub fn row(&self, i: usize) -> Option<Row<'_>> {
        if i >= self.num_rows() {
            return None;
        }
        Some(Row {
            name: self.row_name(i),
            a: self.coeffs_of(i),
            lower: self.lower[i],
            upper: self.upper[i],
            priority: self.priority[i],
        })
    }

    /// Sets the bounds `lower ≤ x_j ≤ upper` (`±∞` for none).
    pub fn set_bounds(&mut self, j: usize, lower: f64, upper: f64) -> Result<(), QpError> {
        self.check_index(j)?;
        self.bound_lower[j] = lower;
        self.bound_upper[j] = upper;
        Ok(())
    }

    /// The bounds `(lower, upper)` of unknown `j`, if it exists.
    pub fn bounds(&self, j: usize) -> Option<(f64, f64)> {
        Some((*self.bound_lower.get(j)?, *self.bound_upper.get(j)?))
    }

    /// Sets the regularization weight `r_j ≥ 0` of unknown `j` (default `1`).
    pub fn set_reg_weight(&mut self, j: usize, weight: f64) -> Result<(), QpError> {
        self.check_index(j)?;
        self.reg[j] = weight;
        Ok(())
    }

    /// The regularization weight of unknown `j`, if it exists.
    pub fn reg_weight(&self, j: usize) -> Option<f64> {
        self.reg.get(j).copied()
    }

    /// Names unknown `j` (used in error messages about its bounds).
    pub fn set_unknown_name(&mut self, j: usize, name: &str) -> Result<(), QpError> {
        self.check_index(j)?;
        name.clone_into(&mut self.unknown_names[j]);
        Ok(())
    }

    /// The name of unknown `j`, if it exists.
    pub fn unknown_name(&self, j: usize) -> Option<&str> {
        self.unknown_names.get(j).map(String::as_str)
    }

    fn check_index(&self, j: usize) -> Result<(), QpError> {
        if j < self.n {
            Ok(())
        } else {
            Err(QpError::DimensionMismatch {
                what: "unknown index".to_string(),
                expected: self.n,
                got: j,
            })
        }
    }

    /// The name of row `i` (`""` if there is none).
    pub fn row_name(&self, i: usize) -> &str {
        let start = match i.checked_sub(1) {
            None => 0,
            Some(k) => self.name_ends.get(k).copied().unwrap_or(0),
        };
        let end = self.name_ends.get(i).copied().unwrap_or(start);
        self.names.get(start..end).unwrap_or("")
    }

    fn coeffs_of(&self, i: usize) -> &[f64] {
        &self.coeffs[i * self.n..(i + 1) * self.n]
    }

    fn bound_label(&self, j: usize) -> String {
        format!("bounds of {}", self.unknown_names[j])
    }
}

/// How close a row or bound is to its sides at the solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activity {
    /// An equality row or fixed bound (`lower == upper`).
    Equality,
    /// Strictly between its sides (or without finite sides).
    Inactive,
    /// At (or, for a soft row, beyond) its lower side.
    AtLower,
    /// At (or, for a soft row, beyond) its upper side.
    AtUpper,
}

/// Which of clarabel's success statuses a [`Solution`] came with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Converged to the requested tolerances.
    Solved,
    /// Converged to clarabel's reduced tolerances, and the hard rows still
    /// hold to [`Options::accept_tol`].
    AlmostSolved,
}

/// The result of [`solve`]; everything in the caller's units.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// The unknowns.
    pub x: Vec<f64>,
    /// `a_i · x` per row.
    pub row_values: Vec<f64>,
    /// Per row, by how much `a_i · x` lies outside `[lower, upper]`: positive
    /// above `upper`, negative below `lower`, zero inside. For a soft row this
    /// is its slack `s_i`; for a hard row it is the (tiny) solver error.
    pub violations: Vec<f64>,
    /// Per row, which side is active.
    pub row_activity: Vec<Activity>,
    /// Per unknown, which bound is active.
    pub bound_activity: Vec<Activity>,
    /// `½ Σ_soft w_i s_i² + ½ μ Σ_j r_j x_j²` at the solution.
    pub objective: f64,
    /// The largest violation of a hard row or bound, each divided by `‖a_i‖∞`
    /// (bounds: by 1).
    pub max_hard_violation: f64,
    /// Solved or almost solved.
    pub status: Status,
    /// Interior point iterations taken.
    pub iterations: u32,
    /// Whether `x` comes from the active-set polish: the equality-constrained
    /// QP on the active rows and bounds solved by a dense `LDLᵀ` factorization
    /// with iterative refinement, accepted because it is optimal (the
    /// inactive rows hold, the active inequality multipliers are `≥ 0`). If
    /// `false`, `x` is clarabel's interior point solution.
    pub polished: bool,
}

/// Solves `problem` (see the [module documentation](self)).
///
/// All data are checked before clarabel runs: NaN or infinite coefficients,
/// NaN sides, `+∞` lower or `-∞` upper sides, non-finite weights give
/// [`QpError::NonFinite`]; soft weights `≤ 0` and negative regularization
/// weights [`QpError::InvalidWeight`]; a hard or soft row or a bound with
/// `lower > upper` is reported as [`QpError::Infeasible`] naming it.
pub fn solve(problem: &Problem, opts: &Options) -> Result<Solution, QpError> {
    validate_options(opts)?;
    validate(problem)?;
    let scales = row_scales(problem, opts.equilibrate_rows);
    let (standard, slack_of) = build_main(problem, opts, &scales);
    let outcome = run(&standard, opts)?;
    match outcome.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            finish(problem, opts, &outcome, &slack_of)
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Err(QpError::Infeasible {
                rows: diagnose(problem, opts),
            })
        }
        other => Err(QpError::SolverFailed {
            status: format!("{other:?} after {} iterations", outcome.iterations),
        }),
    }
}

fn validate_options(opts: &Options) -> Result<(), QpError> {
    let mu = opts.regularization;
    if !mu.is_finite() {
        return Err(QpError::NonFinite {
            row: "options".to_string(),
            what: "regularization".to_string(),
        });
    }
    if mu < 0.0 {
        return Err(QpError::InvalidWeight {
            row: "regularization".to_string(),
            weight: mu,
        });
    }
    let positive = [
        ("eps_abs", opts.eps_abs),
        ("eps_rel", opts.eps_rel),
        ("eps_feas", opts.eps_feas),
        ("eps_infeas", opts.eps_infeas),
        ("active_tol", opts.active_tol),
        ("accept_tol", opts.accept_tol),
        ("infeasibility_tol", opts.infeasibility_tol),
        ("diagnostic_weight", opts.diagnostic_weight),
    ];
    for (option, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(QpError::InvalidOption { option, value });
        }
    }
    if opts.max_iter == 0 {
        return Err(QpError::InvalidOption {
            option: "max_iter",
            value: 0.0,
        });
    }
    Ok(())
}

/// Checks the sides `lower`/`upper` of a row or bound named `name`.
fn check_sides(name: &str, lower: f64, upper: f64) -> Result<(), QpError> {
    let bad = |what: &str| {
        Err(QpError::NonFinite {
            row: name.to_string(),
            what: what.to_string(),
        })
    };
    if lower.is_nan() || lower == f64::INFINITY {
        return bad("lower side");
    }
    if upper.is_nan() || upper == f64::NEG_INFINITY {
        return bad("upper side");
    }
    if lower > upper {
        return Err(QpError::Infeasible {
            rows: vec![name.to_string()],
        });
    }
    Ok(())
}

fn validate(problem: &Problem) -> Result<(), QpError> {
    for i in 0..problem.num_rows() {
        let name = problem.row_name(i);
        if let Some(k) = problem.coeffs_of(i).iter().position(|c| !c.is_finite()) {
            return Err(QpError::NonFinite {
                row: name.to_string(),
                what: format!("coefficient {k}"),
            });
        }
        if let Priority::Soft { weight } = problem.priority[i] {
            if !weight.is_finite() {
                return Err(QpError::NonFinite {
                    row: name.to_string(),
                    what: "weight".to_string(),
                });
            }
            if weight <= 0.0 {
                return Err(QpError::InvalidWeight {
                    row: name.to_string(),
                    weight,
                });
            }
        }
        check_sides(name, problem.lower[i], problem.upper[i])?;
    }
    for j in 0..problem.n {
        check_sides(
            &problem.bound_label(j),
            problem.bound_lower[j],
            problem.bound_upper[j],
        )?;
        let r = problem.reg[j];
        let label = || format!("regularization weight of {}", problem.unknown_names[j]);
        if !r.is_finite() {
            return Err(QpError::NonFinite {
                row: label(),
                what: "weight".to_string(),
            });
        }
        if r < 0.0 {
            return Err(QpError::InvalidWeight {
                row: label(),
                weight: r,
            });
        }
    }
    Ok(())
}

/// `1/‖a_i‖∞` per row (1 for a zero row or without equilibration).
fn row_scales(problem: &Problem, equilibrate: bool) -> Vec<f64> {
    (0..problem.num_rows())
        .map(|i| {
            let norm = inf_norm(problem.coeffs_of(i));
            if equilibrate && norm > 0.0 {
                1.0 / norm
            } else {
                1.0
            }
        })
        .collect()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, c| m.max(c.abs()))
}

/// Standard form `min ½ zᵀ diag(p) z` s.t. `A z + s = b` with `s = 0` on the
/// equality rows (`eq_a z = eq_b`) and `s ≥ 0` on the inequality rows
/// (`in_a z ≤ in_b`); the matrices are dense, row-major, `nz` columns.
#[derive(Debug, Default)]
struct Standard {
    nz: usize,
    p: Vec<f64>,
    eq_a: Vec<f64>,
    eq_b: Vec<f64>,
    in_a: Vec<f64>,
    in_b: Vec<f64>,
}

impl Standard {
    fn new(nz: usize, p: Vec<f64>) -> Self {
        Self {
            nz,
            p,
            ..Self::default()
        }
    }

    /// Adds `lower ≤ coeffs·x + slack_coeff·z[slack] ≤ upper` (coefficients
    /// over the first unknowns, all multiplied by `scale`).
    fn add(
        &mut self,
        coeffs: &[f64],
        slack: Option<(usize, f64)>,
        lower: f64,
        upper: f64,
        scale: f64,
    ) {
        let push = |a: &mut Vec<f64>, b: &mut Vec<f64>, sign: f64, rhs: f64| {
            let start = a.len();
            a.resize(start + self.nz, 0.0);
            for (dst, c) in a[start..].iter_mut().zip(coeffs) {
                *dst = sign * scale * c;
            }
            if let Some((k, c)) = slack {
                a[start + k] = sign * scale * c;
            }
            b.push(sign * scale * rhs);
        };
        if lower == upper {
            push(&mut self.eq_a, &mut self.eq_b, 1.0, upper);
            return;
        }
        if upper.is_finite() {
            push(&mut self.in_a, &mut self.in_b, 1.0, upper);
        }
        if lower.is_finite() {
            push(&mut self.in_a, &mut self.in_b, -1.0, lower);
        }
    }
}

fn unit(n: usize, j: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[j] = 1.0;
    e
}

/// The QP proper.
///
/// A soft row's slack enters as `s = s̃ / √w` so that its cost is `½ s̃²`:
/// all slacks have unit curvature, whatever the weights (normalizing a `P`
/// with weights of 1e-6 and 1e6 side by side would push the regularization
/// below the solver's own static regularization). Each soft row comes with
/// its slack's index and `1/√w`.
fn build_main(
    problem: &Problem,
    opts: &Options,
    scales: &[f64],
) -> (Standard, Vec<Option<(usize, f64)>>) {
    let n = problem.n;
    let mut p: Vec<f64> = problem
        .reg
        .iter()
        .map(|r| opts.regularization * r)
        .collect();
    let mut slack_of = Vec::with_capacity(problem.num_rows());
    for &priority in &problem.priority {
        match priority {
            Priority::Hard => slack_of.push(None),
            Priority::Soft { weight } => {
                slack_of.push(Some((p.len(), 1.0 / weight.sqrt())));
                p.push(1.0);
            }
        }
    }
    let mut std = Standard::new(p.len(), p);
    for (i, &scale) in scales.iter().enumerate() {
        std.add(
            problem.coeffs_of(i),
            slack_of[i].map(|(k, f)| (k, -f)),
            problem.lower[i],
            problem.upper[i],
            scale,
        );
    }
    for j in 0..n {
        std.add(
            &unit(n, j),
            None,
            problem.bound_lower[j],
            problem.bound_upper[j],
            1.0,
        );
    }
    (std, slack_of)
}

struct Outcome {
    status: SolverStatus,
    z: Vec<f64>,
    iterations: u32,
    polished: bool,
}

/// Dense row-major `m × nz` to clarabel CSC, skipping exact zeros.
fn dense_to_csc(rows: &[&[f64]], nz: usize) -> CscMatrix<f64> {
    let m: usize = rows.iter().map(|r| r.len() / nz.max(1)).sum();
    let mut colptr = Vec::with_capacity(nz + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..nz {
        let mut r0 = 0;
        for block in rows {
            let mb = block.len() / nz;
            for r in 0..mb {
                let v = block[r * nz + j];
                if v != 0.0 {
                    rowval.push(r0 + r);
                    nzval.push(v);
                }
            }
            r0 += mb;
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, nz, colptr, rowval, nzval)
}

fn run(std: &Standard, opts: &Options) -> Result<Outcome, QpError> {
    let nz = std.nz;
    let m_eq = std.eq_b.len();
    let m_in = std.in_b.len();
    if m_eq + m_in == 0 {
        // Without constraints the minimizer of ½ zᵀPz (P ⪰ 0) is z = 0.
        return Ok(Outcome {
            status: SolverStatus::Solved,
            z: vec![0.0; nz],
            iterations: 0,
            polished: false,
        });
    }
    // P = diag(p) / max(p), upper triangular CSC without stored zeros.
    let pmax = std.p.iter().fold(0.0, |m: f64, &v| m.max(v));
    let pscale = if pmax > 0.0 { 1.0 / pmax } else { 1.0 };
    let p_normalized: Vec<f64> = std.p.iter().map(|v| v * pscale).collect();
    let mut colptr = Vec::with_capacity(nz + 1);
    let mut rowval = Vec::with_capacity(nz);
    let mut nzval = Vec::with_capacity(nz);
    colptr.push(0);
    for (j, &v) in p_normalized.iter().enumerate() {
        if v != 0.0 {
            rowval.push(j);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(nz, nz, colptr, rowval, nzval);
    let a = dense_to_csc(&[&std.eq_a, &std.in_a], nz);
    let mut b = Vec::with_capacity(m_eq + m_in);
    b.extend_from_slice(&std.eq_b);
    b.extend_from_slice(&std.in_b);
    let q = vec![0.0; nz];
    let mut cones = Vec::with_capacity(2);
    if m_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(m_eq));
    }
    if m_in > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(m_in));
    }
    let settings = DefaultSettings {
        verbose: false,
        max_iter: opts.max_iter,
        tol_gap_abs: opts.eps_abs,
        tol_gap_rel: opts.eps_rel,
        tol_feas: opts.eps_feas,
        tol_infeas_abs: opts.eps_infeas,
        tol_infeas_rel: opts.eps_infeas,
        // Refine each KKT solve until it stops improving (clarabel's
        // defaults, 1e-12 absolute and 1e-13 relative, limit the accuracy of
        // directions that only the tiny regularization determines to ~1e-7).
        iterative_refinement_abstol: 1e-16,
        iterative_refinement_reltol: 1e-16,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| {
        QpError::SolverFailed {
            status: format!("setup: {e}"),
        }
    })?;
    solver.solve();
    let sol = &solver.solution;
    let mut outcome = Outcome {
        status: sol.status,
        z: sol.x.clone(),
        iterations: sol.iterations,
        polished: false,
    };
    if opts.polish
        && matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    {
        let data = polish::Data {
            nz,
            p: &p_normalized,
            eq_a: &std.eq_a,
            eq_b: &std.eq_b,
            in_a: &std.in_a,
            in_b: &std.in_b,
        };
        if let Some(z) = polish::polish(&data, &sol.s, &sol.z) {
            outcome.z = z;
            outcome.polished = true;
        }
    }
    Ok(outcome)
}

fn dot(a: &[f64], x: &[f64]) -> f64 {
    a.iter().zip(x).map(|(a, x)| a * x).sum()
}

/// Signed distance of `v` outside `[lower, upper]`.
fn outside(v: f64, lower: f64, upper: f64) -> f64 {
    if v > upper {
        v - upper
    } else if v < lower {
        v - lower
    } else {
        0.0
    }
}

/// Activity of `lower ≤ v ≤ upper`, distances multiplied by `scale`.
fn activity(v: f64, lower: f64, upper: f64, scale: f64, tol: f64) -> Activity {
    if lower == upper {
        return Activity::Equality;
    }
    let near = |side: f64, dist: f64| {
        side.is_finite() && dist * scale <= tol * (side * scale).abs().max(1.0)
    };
    let d_up = upper - v;
    let d_lo = v - lower;
    match (near(upper, d_up), near(lower, d_lo)) {
        (true, true) if d_lo < d_up => Activity::AtLower,
        (true, _) => Activity::AtUpper,
        (false, true) => Activity::AtLower,
        (false, false) => Activity::Inactive,
    }
}

fn finish(
    problem: &Problem,
    opts: &Options,
    outcome: &Outcome,
    slack_of: &[Option<(usize, f64)>],
) -> Result<Solution, QpError> {
    let n = problem.n;
    let x = outcome.z[..n].to_vec();
    let xnorm = inf_norm(&x).max(1.0);
    let m = problem.num_rows();
    let mut row_values = Vec::with_capacity(m);
    let mut violations = Vec::with_capacity(m);
    let mut row_activity = Vec::with_capacity(m);
    let mut objective = 0.0;
    let mut worst = (0.0, String::new());
    for (i, &slack_of) in slack_of.iter().enumerate() {
        let a = problem.coeffs_of(i);
        let (lower, upper) = (problem.lower[i], problem.upper[i]);
        let measure = row_measure(a);
        let value = dot(a, &x);
        let violation = outside(value, lower, upper);
        // A soft row is judged at `a·x - s`, so that "beyond its side"
        // counts as active.
        let slack = slack_of.map_or(0.0, |(k, f)| f * outcome.z[k]);
        row_activity.push(activity(
            value - slack,
            lower,
            upper,
            measure,
            opts.active_tol,
        ));
        match problem.priority[i] {
            Priority::Soft { weight } => objective += 0.5 * weight * violation * violation,
            Priority::Hard => {
                let v = violation.abs() * measure;
                if v > worst.0 {
                    worst = (v, problem.row_name(i).to_string());
                }
            }
        }
        row_values.push(value);
        violations.push(violation);
    }
    let mut bound_activity = Vec::with_capacity(n);
    for (j, &xj) in x.iter().enumerate() {
        let (lower, upper) = (problem.bound_lower[j], problem.bound_upper[j]);
        let v = outside(xj, lower, upper).abs();
        if v > worst.0 {
            worst = (v, problem.bound_label(j));
        }
        bound_activity.push(activity(xj, lower, upper, 1.0, opts.active_tol));
        objective += 0.5 * opts.regularization * problem.reg[j] * xj * xj;
    }
    if worst.0 > opts.accept_tol * xnorm {
        return Err(QpError::SolverFailed {
            status: format!(
                "{:?} but hard constraint `{}` is violated by {:e} (relative to its scale)",
                outcome.status, worst.1, worst.0
            ),
        });
    }
    let status = if outcome.status == SolverStatus::Solved {
        Status::Solved
    } else {
        Status::AlmostSolved
    };
    Ok(Solution {
        x,
        row_values,
        violations,
        row_activity,
        bound_activity,
        objective,
        max_hard_violation: worst.0,
        status,
        iterations: outcome.iterations,
        polished: outcome.polished,
    })
}

/// The diagnostic relaxation: names the hard rows and bounds that take part
/// in an infeasibility (see the module documentation). If no relaxed
/// violation exceeds [`Options::infeasibility_tol`] (a conflict smaller than
/// the tolerance that clarabel still certified), the rows within a factor
/// 1000 of the largest violation are named; none if that is at the level of
/// rounding (`1e-12 · max(1, ‖x‖∞)`) or the relaxation fails.
fn diagnose(problem: &Problem, opts: &Options) -> Vec<String> {
    let n = problem.n;
    let mut p: Vec<f64> = problem
        .reg
        .iter()
        .map(|r| opts.regularization * r / opts.diagnostic_weight)
        .collect();
    // (label, index of its relaxation variable t)
    let mut items: Vec<(String, usize)> = Vec::new();
    let has_side = |lower: f64, upper: f64| lower.is_finite() || upper.is_finite();
    for i in 0..problem.num_rows() {
        if problem.priority[i] == Priority::Hard && has_side(problem.lower[i], problem.upper[i]) {
            items.push((problem.row_name(i).to_string(), p.len()));
            p.push(1.0);
        }
    }
    let first_bound_item = items.len();
    for j in 0..n {
        if has_side(problem.bound_lower[j], problem.bound_upper[j]) {
            items.push((problem.bound_label(j), p.len()));
            p.push(1.0);
        }
    }
    let mut std = Standard::new(p.len(), p);
    let mut k = 0;
    for (i, &priority) in problem.priority.iter().enumerate() {
        let (lower, upper) = (problem.lower[i], problem.upper[i]);
        if priority == Priority::Hard && has_side(lower, upper) {
            // `add` multiplies the slack coefficient by `scale` too: on the
            // equilibrated row `t` has coefficient -1, i.e. it is measured in
            // the units of `x`.
            let scale = row_measure(problem.coeffs_of(i));
            std.add(
                problem.coeffs_of(i),
                Some((items[k].1, -1.0 / scale)),
                lower,
                upper,
                scale,
            );
            k += 1;
        }
    }
    debug_assert_eq!(k, first_bound_item);
    for j in 0..n {
        let (lower, upper) = (problem.bound_lower[j], problem.bound_upper[j]);
        if has_side(lower, upper) {
            std.add(&unit(n, j), Some((items[k].1, -1.0)), lower, upper, 1.0);
            k += 1;
        }
    }
    let Ok(outcome) = run(&std, opts) else {
        return Vec::new();
    };
    if !matches!(
        outcome.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Vec::new();
    }
    let mut viol: Vec<(f64, String)> = items
        .into_iter()
        .map(|(label, t)| (outcome.z[t].abs(), label))
        .collect();
    viol.sort_by(|a, b| b.0.total_cmp(&a.0));
    let largest = viol.first().map_or(0.0, |v| v.0);
    let mut threshold = opts.infeasibility_tol;
    if largest <= threshold {
        // clarabel certified infeasibility, but the conflict is smaller than
        // the tolerance: report the rows carrying most of it, unless even
        // the largest violation is rounding noise.
        let noise = 1e-12 * inf_norm(&outcome.z[..n]).max(1.0);
        if largest <= noise {
            return Vec::new();
        }
        threshold = 1e-3 * largest;
    }
    viol.into_iter()
        .take_while(|v| v.0 > threshold)
        .map(|v| v.1)
        .collect()
}

/// `1/‖a_i‖∞` (1 for a zero row), independent of
/// [`Options::equilibrate_rows`]: the factor by which hard-row violations are
/// measured (acceptance, diagnosis), so that rows in different units compare.
fn row_measure(a: &[f64]) -> f64 {
    let norm = inf_norm(a);
    if norm > 0.0 { 1.0 / norm } else { 1.0 }
}
