//! Symbolic differentiation into the same DAG.
//!
//! Forward mode, one variable at a time, but done once at build time: for a
//! variable `v`, one sweep over the cone of the requested outputs computes
//! the derivative node of every node in the cone, children first, from the
//! derivatives of its operands. Nodes that do not depend on `v` get the
//! constant 0, and the rewrite rules of [`Graph`] make products with it
//! vanish, so structural zeros never become nodes. Results are memoized in
//! the graph, and derivative nodes are ordinary hash-consed nodes, so they
//! share with the original expression and with each other (a kinematic
//! chain of `n` joints gives a pose plus full Jacobian of `O(n^2)` nodes,
//! never exponential growth).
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
        for id in self.cone(roots) {
            if self.derivatives.contains_key(&(id, wrt)) {
                continue;
            }
            let d = self.derivative_of_node(id, wrt, zero);
            self.derivatives.insert((id, wrt), d);
        }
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
                        let q = self.div(da, s);
                        if op == UnOp::Asin { q } else { self.neg(q) }
                    }
                    UnOp::Atan => {
                        let a2 = self.sqr(a);
                        let one = self.constant(1.0);
                        let den = self.add(one, a2);
                        self.div(da, den)
                    }
                    UnOp::Sqrt => {
                        let two = self.constant(2.0);
                        let den = self.mul(two, id);
                        self.div(da, den)
                    }
                    UnOp::Exp => self.mul(id, da),
                    UnOp::Log => self.div(da, a),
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
                        self.div(num, b)
                    }
                    BinOp::Atan2 => {
                        // atan2(y = a, x = b): (x dy - y dx) / (x^2 + y^2)
                        let l = self.mul(b, da);
                        let r = self.mul(a, db);
                        let num = self.sub(l, r);
                        let a2 = self.sqr(a);
                        let b2 = self.sqr(b);
                        let den = self.add(a2, b2);
                        self.div(num, den)
                    }
                    BinOp::Hypot => {
                        let l = self.mul(a, da);
                        let r = self.mul(b, db);
                        let num = self.add(l, r);
                        self.div(num, id)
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
