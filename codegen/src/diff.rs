//! Symbolic differentiation into the same DAG.
//!
//! Forward mode, one variable at a time, but done once at build time: for a
//! variable `v`, one sweep over the cone of the requested outputs computes
//! the derivative node of every node in the cone, children first, from the
//! derivatives of its operands. Nodes that do not depend on `v` get the
//! constant 0, and the rewrite rules of [`Graph`] make products with it
//! vanish, so structural zeros never become nodes. Results are memoized in
//! the graph, and derivative nodes are ordinary hash-consed nodes, so they
//! share with the original expression and with each other.
//!
//! A node whose derivative is known in closed form can have it recorded
//! before any sweep (`seed_derivative`); the sweep then stops there. The
//! link poses of [`crate::kinematics::Kinematics::frame`] are recorded so:
//! differentiating the chain of compositions itself gives a pose plus full
//! Jacobian of `O(n^2)` nodes for `n` joints (each joint's derivative
//! redoes the compositions below it), the recorded `dR = [z]x R`,
//! `dp = z x (p - o)` give `O(n)`.
//!
//! Rules of note: `d conditional(c, a, b) = conditional(c, da, db)` (the
//! condition is not differentiated), `d make_constant(a) = 0`,
//! `d |a| = conditional(a, da, -da)`, `d min(a, b) = conditional(b - a,
//! da, db)`, `d max(a, b) = conditional(a - b, da, db)`, `d
//! angle_diff(a, b) = da - db` (away from the wrap-around). Inputs and
//! parameters are symbols like any other: their partial derivative with
//! respect to a state or time is zero, with respect to themselves one.
//!
//! ```
//! use tfa_codegen::expr::{Graph, SymbolKind};
//! let mut g = Graph::new();
//! let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
//! let x = g.sym(q);
//! let s = g.sin(x);
//! let ds = g.derivative(s, q);
//! assert_eq!(ds, g.cos(x));
//! ```

use crate::expr::{BinOp, Graph, Id, Node, SymId, UnOp};

impl Graph {
    /// The partial derivative of `f` with respect to the symbol `wrt`
    /// (a state, an input, a parameter or time).
    pub fn derivative(&mut self, f: Id, wrt: SymId) -> Id {
        self.sweep(&[f], wrt);
        self.cached_derivative(f, wrt)
    }

    /// The gradient of `f` with respect to each of `wrt`.
    pub fn gradient(&mut self, f: Id, wrt: &[SymId]) -> Vec<Id> {
        wrt.iter().map(|&v| self.derivative(f, v)).collect()
    }

    /// The Jacobian `d outputs / d wrt`, row-major: `result[i][j]` is
    /// `d outputs[i] / d wrt[j]`.
    pub fn jacobian(&mut self, outputs: &[Id], wrt: &[SymId]) -> Vec<Vec<Id>> {
        for &v in wrt {
            self.sweep(outputs, v);
        }
        outputs
            .iter()
            .map(|&f| wrt.iter().map(|&v| self.cached_derivative(f, v)).collect())
            .collect()
    }

    /// Records `d` as the partial derivative of `f` with respect to `wrt`,
    /// for a node whose derivative is known in closed form (a link pose's
    /// entries from the kinematic structure, see
    /// [`crate::kinematics::Kinematics::frame`]). Later sweeps take it as
    /// given and do not differentiate `f`'s operands. Returns whether it was
    /// recorded: a constant or a symbol keeps its own rule, and a derivative
    /// already known (perhaps built upon) is never replaced.
    ///
    /// `d` must equal the derivative of `f` wherever `f` is defined; the
    /// caller owns that.
    pub(crate) fn seed_derivative(&mut self, f: Id, wrt: SymId, d: Id) -> bool {
        if matches!(self.node(f), Node::Const(_) | Node::Sym(_))
            || self.derivatives.contains_key(&(f, wrt))
        {
            return false;
        }
        self.derivatives.insert((f, wrt), d);
        true
    }

    fn cached_derivative(&mut self, f: Id, wrt: SymId) -> Id {
        match self.derivatives.get(&(f, wrt)) {
            Some(&d) => d,
            // Every node of a swept cone is cached; this is unreachable for
            // `f` in the cone, and zero is the right answer for anything
            // else that has not been seen (it cannot depend on `wrt`).
            None => self.constant(0.0),
        }
    }

    /// Computes and caches the derivative of every node in the cone of
    /// `roots` with respect to `wrt`, children first.
    fn sweep(&mut self, roots: &[Id], wrt: SymId) {
        if roots
            .iter()
            .all(|&r| self.derivatives.contains_key(&(r, wrt)))
        {
            return;
        }
        let zero = self.constant(0.0);
        for id in self.unknown_cone(roots, wrt) {
            let d = self.derivative_of_node(id, wrt, zero);
            self.derivatives.insert((id, wrt), d);
        }
    }

    /// The nodes of the cone of `roots` whose derivative with respect to
    /// `wrt` is not known yet, children first; the walk does not go below
    /// a node whose derivative is known (computed or seeded), so a seeded
    /// link pose's chain is never differentiated.
    fn unknown_cone(&self, roots: &[Id], wrt: SymId) -> Vec<Id> {
        self.cone_above(roots, |id| self.derivatives.contains_key(&(id, wrt)))
    }

    /// `num / den` in a derivative: times the reciprocal of `den` where it
    /// is not a constant. The same denominator serves every variable's
    /// derivative (an `atan2`'s `x^2 + y^2` in each column of its row), so
    /// the reciprocal is one node and each column a multiplication: one
    /// division per node differentiated instead of one per column, at one
    /// more rounding (the quotient within about 1.5 ulp instead of 0.5).
    fn over(&mut self, num: Id, den: Id) -> Id {
        if self.as_const(den).is_some() {
            return self.div(num, den);
        }
        let one = self.constant(1.0);
        let r = self.div(one, den);
        self.mul(num, r)
    }

    fn d(&self, id: Id, wrt: SymId, zero: Id) -> Id {
        self.derivatives.get(&(id, wrt)).copied().unwrap_or(zero)
    }

    /// One step of the forward sweep: the derivative of node `id`, given
    /// the (cached) derivatives of its operands.
    fn derivative_of_node(&mut self, id: Id, wrt: SymId, zero: Id) -> Id {
        let node = *self.node(id);
        match node {
            Node::Const(_) => zero,
            Node::Sym(s) => {
                if s == wrt {
                    self.constant(1.0)
                } else if wrt == self.time_symbol()
                    && let Some(r) = self.rate(s)
                {
                    r
                } else {
                    zero
                }
            }
            Node::Un(op, a) => {
                let da = self.d(a, wrt, zero);
                if da == zero {
                    return zero;
                }
                match op {
                    UnOp::Neg => self.neg(da),
                    UnOp::Sin => {
                        let c = self.cos(a);
                        self.mul(c, da)
                    }
                    UnOp::Cos => {
                        let s = self.sin(a);
                        let sd = self.mul(s, da);
                        self.neg(sd)
                    }
                    UnOp::Tan => {
                        // (1 + tan^2 a) da, reusing the node itself.
                        let t2 = self.sqr(id);
                        let one = self.constant(1.0);
                        let f = self.add(one, t2);
                        self.mul(f, da)
                    }
                    UnOp::Asin | UnOp::Acos => {
                        let a2 = self.sqr(a);
                        let one = self.constant(1.0);
                        let r = self.sub(one, a2);
                        let s = self.sqrt(r);
                        let q = self.over(da, s);
                        if op == UnOp::Asin { q } else { self.neg(q) }
                    }
                    UnOp::Atan => {
                        let a2 = self.sqr(a);
                        let one = self.constant(1.0);
                        let den = self.add(one, a2);
                        self.over(da, den)
                    }
                    UnOp::Sqrt => {
                        let two = self.constant(2.0);
                        let den = self.mul(two, id);
                        self.over(da, den)
                    }
                    UnOp::Exp => self.mul(id, da),
                    UnOp::Log => self.over(da, a),
                    UnOp::Abs => {
                        let nda = self.neg(da);
                        self.conditional(a, da, nda)
                    }
                    UnOp::Sqr => {
                        let two = self.constant(2.0);
                        let ta = self.mul(two, a);
                        self.mul(ta, da)
                    }
                    UnOp::MakeConst => zero,
                }
            }
            Node::Bin(op, a, b) => {
                let da = self.d(a, wrt, zero);
                let db = self.d(b, wrt, zero);
                if da == zero && db == zero {
                    return zero;
                }
                match op {
                    BinOp::Add => self.add(da, db),
                    BinOp::Sub | BinOp::AngleDiff => self.sub(da, db),
                    BinOp::Mul => {
                        let l = self.mul(da, b);
                        let r = self.mul(a, db);
                        self.add(l, r)
                    }
                    BinOp::Div => {
                        // (da - (a/b) db) / b, reusing the quotient node.
                        let qdb = self.mul(id, db);
                        let num = self.sub(da, qdb);
                        self.over(num, b)
                    }
                    BinOp::Atan2 => {
                        // atan2(y = a, x = b): (x dy - y dx) / (x^2 + y^2)
                        let l = self.mul(b, da);
                        let r = self.mul(a, db);
                        let num = self.sub(l, r);
                        let a2 = self.sqr(a);
                        let b2 = self.sqr(b);
                        let den = self.add(a2, b2);
                        self.over(num, den)
                    }
                    BinOp::Hypot => {
                        let l = self.mul(a, da);
                        let r = self.mul(b, db);
                        let num = self.add(l, r);
                        self.over(num, id)
                    }
                    BinOp::Min => {
                        let c = self.sub(b, a);
                        self.conditional(c, da, db)
                    }
                    BinOp::Max => {
                        let c = self.sub(a, b);
                        self.conditional(c, da, db)
                    }
                }
            }
            Node::Pow(a, c) => {
                let da = self.d(a, wrt, zero);
                if da == zero {
                    return zero;
                }
                let e = c.get();
                let k = self.constant(e);
                let p = self.pow(a, e - 1.0);
                let kp = self.mul(k, p);
                self.mul(kp, da)
            }
            Node::Cond(c, a, b) => {
                let da = self.d(a, wrt, zero);
                let db = self.d(b, wrt, zero);
                self.conditional(c, da, db)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use crate::expr::{Graph, Id, SymId, SymbolKind};
    use crate::tape::Tape;

    fn eval(g: &Graph, outs: &[Id], vals: &[(SymId, f64)]) -> Vec<f64> {
        let mut tape = Tape::compile(g, outs);
        let mut v = vec![0.0; g.symbols().len()];
        for &(s, x) in vals {
            v[s.index()] = x;
        }
        let mut out = vec![0.0; outs.len()];
        tape.eval(&v, &mut out).unwrap();
        out
    }

    type Build = fn(&mut Graph, Id, Id) -> Id;

    /// Every operator's derivative against central finite differences, at
    /// points where the function is smooth.
    #[test]
    fn every_rule_matches_finite_differences() {
        let cases: &[(&str, Build, f64, f64)] = &[
            ("add", |g, a, b| g.add(a, b), 0.3, -0.7),
            ("sub", |g, a, b| g.sub(a, b), 0.3, -0.7),
            ("mul", |g, a, b| g.mul(a, b), 0.3, -0.7),
            ("div", |g, a, b| g.div(a, b), 0.3, -0.7),
            ("neg", |g, a, _| g.neg(a), 0.3, 0.0),
            ("sin", |g, a, _| g.sin(a), 0.3, 0.0),
            ("cos", |g, a, _| g.cos(a), 0.3, 0.0),
            ("tan", |g, a, _| g.tan(a), 0.3, 0.0),
            ("asin", |g, a, _| g.asin(a), 0.3, 0.0),
            ("acos", |g, a, _| g.acos(a), 0.3, 0.0),
            ("atan", |g, a, _| g.atan(a), 0.3, 0.0),
            ("atan2", |g, a, b| g.atan2(a, b), 0.3, -0.7),
            ("sqrt", |g, a, _| g.sqrt(a), 0.3, 0.0),
            ("exp", |g, a, _| g.exp(a), 0.3, 0.0),
            ("log", |g, a, _| g.log(a), 0.3, 0.0),
            ("abs+", |g, a, _| g.abs(a), 0.3, 0.0),
            ("abs-", |g, a, _| g.abs(a), -0.3, 0.0),
            ("sqr", |g, a, _| g.sqr(a), 0.3, 0.0),
            ("pow", |g, a, _| g.pow(a, 2.5), 0.3, 0.0),
            ("pow-", |g, a, _| g.pow(a, -1.5), 0.3, 0.0),
            ("hypot", |g, a, b| g.hypot(a, b), 0.3, -0.7),
            ("min", |g, a, b| g.min(a, b), 0.3, -0.7),
            ("max", |g, a, b| g.max(a, b), 0.3, -0.7),
            ("angle_diff", |g, a, b| g.angle_diff(a, b), 3.0, -3.0),
            (
                "conditional",
                |g, a, b| {
                    let s = g.sin(a);
                    let c = g.cos(b);
                    g.conditional(a, s, c)
                },
                0.3,
                -0.7,
            ),
            (
                "chain",
                |g, a, b| {
                    let m = g.mul(a, b);
                    let e = g.exp(m);
                    let s = g.sin(e);
                    g.div(s, a)
                },
                0.3,
                -0.7,
            ),
        ];
        let h = 1e-6;
        for &(name, build, x0, y0) in cases {
            let mut g = Graph::new();
            let x = g.symbol("x", SymbolKind::Joint, None).unwrap();
            let y = g.symbol("y", SymbolKind::Virtual, None).unwrap();
            let (xn, yn) = (g.sym(x), g.sym(y));
            let f = build(&mut g, xn, yn);
            let dfx = g.derivative(f, x);
            let dfy = g.derivative(f, y);
            let at = |dx: f64, dy: f64| eval(&g, &[f], &[(x, x0 + dx), (y, y0 + dy)])[0];
            let fdx = (at(h, 0.0) - at(-h, 0.0)) / (2.0 * h);
            let fdy = (at(0.0, h) - at(0.0, -h)) / (2.0 * h);
            let d = eval(&g, &[dfx, dfy], &[(x, x0), (y, y0)]);
            assert!((d[0] - fdx).abs() <= 1e-7, "{name}: d/dx {} vs {fdx}", d[0]);
            assert!((d[1] - fdy).abs() <= 1e-7, "{name}: d/dy {} vs {fdy}", d[1]);
        }
    }

    #[test]
    fn time_inputs_parameters_and_make_constant() {
        let mut g = Graph::new();
        let t = g.time_symbol();
        let tn = g.time();
        let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
        let qn = g.sym(q);
        let vd = g.symbol("v_d", SymbolKind::Input, None).unwrap();
        let vdn = g.sym(vd);
        let k = g.symbol("K", SymbolKind::Parameter, Some(2.0)).unwrap();
        let kn = g.sym(k);
        // y = K * q - v_d * t
        let kq = g.mul(kn, qn);
        let vt = g.mul(vdn, tn);
        let y = g.sub(kq, vt);
        let dt = g.derivative(y, t);
        assert_eq!(dt, g.neg(vdn));
        assert_eq!(g.derivative(y, q), kn);
        assert_eq!(g.derivative(y, k), qn);
        let zero = g.constant(0.0);
        // make_constant blocks every derivative but keeps the value.
        let m = g.make_constant(y);
        assert_eq!(g.derivative(m, q), zero);
        assert_eq!(g.derivative(m, t), zero);
        let v = eval(&g, &[m, y], &[(q, 1.5), (vd, 0.5), (k, 2.0), (t, 4.0)]);
        assert_eq!(v[0], v[1]);
        assert_eq!(v[0], 1.0);
        // Something independent of q has a structurally zero derivative.
        let s = g.sin(tn);
        assert_eq!(g.derivative(s, q), zero);
    }

    #[test]
    fn derivatives_are_memoized_and_shared() {
        let mut g = Graph::new();
        let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
        let qn = g.sym(q);
        let s = g.sin(qn);
        let c = g.cos(qn);
        let p = g.mul(s, c);
        let d1 = g.derivative(p, q);
        let n = g.len();
        let d2 = g.derivative(p, q);
        assert_eq!(d1, d2);
        assert_eq!(g.len(), n, "second request adds no node");
        let j = g.jacobian(&[p, s], &[q]);
        assert_eq!(j[0][0], d1);
        assert_eq!(j[1][0], c, "d sin = cos reuses the existing cos node");
    }

    #[test]
    fn a_recorded_derivative_is_used_and_its_operands_not_differentiated() {
        let mut g = Graph::new();
        let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
        let qn = g.sym(q);
        let s = g.sin(qn);
        let c = g.cos(qn);
        let one = g.constant(1.0);
        // Constants and symbols keep their own rules.
        assert!(!g.seed_derivative(one, q, c));
        assert!(!g.seed_derivative(qn, q, c));
        // s * s recorded as 2 s c (its derivative), then used above it.
        let ss = g.mul(s, s);
        let two = g.constant(2.0);
        let sc = g.mul(s, c);
        let d = g.mul(two, sc);
        assert!(g.seed_derivative(ss, q, d));
        assert!(!g.seed_derivative(ss, q, one), "never replaced");
        let f = g.exp(ss);
        let df = g.derivative(f, q);
        assert_eq!(df, g.mul(f, d));
        // The sweep did not go below the recorded node.
        assert!(!g.derivatives.contains_key(&(s, q)));
        assert_eq!(g.symbols_of(&[ss]), vec![q]);
        assert!(g.symbols_of(&[one]).is_empty());
    }

    #[test]
    fn conditional_branch_not_taken_never_leaks() {
        // sqrt(x) is NaN for x < 0, and so is its derivative; the select
        // keeps both out.
        let mut g = Graph::new();
        let x = g.symbol("x", SymbolKind::Joint, None).unwrap();
        let xn = g.sym(x);
        let r = g.sqrt(xn);
        let sq = g.sqr(xn);
        let f = g.conditional(xn, r, sq);
        let df = g.derivative(f, x);
        let v = eval(&g, &[f, df], &[(x, -2.0)]);
        assert_eq!(v, vec![4.0, -4.0]);
    }
}
