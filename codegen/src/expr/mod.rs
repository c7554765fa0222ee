//! The hash-consed expression DAG.
//!
//! Nodes live in one arena and are named by [`Id`]s; children always come
//! before their parents. Every constructor goes through one interning step,
//! so a structurally identical subexpression is stored once, and through a
//! small set of rewrite rules (constant folding and identities), so the
//! graph that differentiation and code generation see is already simplified.
//!
//! # Rewrite rules, and what they do with `-0.0` and NaN
//!
//! 1. **Constant subtrees are folded** by evaluating the operator with the
//!    very same scalar function the interpreter uses ([`node::apply_un`],
//!    [`node::apply_bin`], libm for transcendental functions). Folding is
//!    therefore exact in the IEEE sense: a folded `log(-1.0)` is a NaN
//!    constant, a folded `1.0 / -0.0` is `-inf`. Parameters are symbols and
//!    are never folded.
//! 2. **Identities** are applied algebraically, as in CasADi and eTaSL's
//!    expression graphs: `x + 0 → x`, `x - 0 → x`, `0 - x → -x`, `x - x → 0`,
//!    `x * 1 → x`, `x * -1 → -x`, `x * 0 → 0`, `0 / x → 0`, `x / 1 → x`,
//!    `-(-x) → x`, `a + (-b) → a - b`, `a - (-b) → a + b`, `x^1 → x`,
//!    `x^0 → 1`, `x^2 → sqr(x)`, `sqr(-x) → sqr(x)`, `|-x| → |x|`,
//!    `conditional(const, a, b)` → the selected branch,
//!    `conditional(c, a, a) → a`, `make_constant` of a constant or of a
//!    `make_constant` collapses. They assume **finite operands**: `x * 0`
//!    becomes `0` although IEEE gives NaN for an infinite or NaN `x`, and
//!    `x - x` becomes `0` likewise. tfa rejects non-finite inputs before
//!    evaluation, so this never changes a value that reaches a solver; it
//!    is what lets structural zeros of Jacobians vanish.
//! 3. **Signed zero**: constants are keyed by bit pattern, so `0.0` and
//!    `-0.0` are distinct nodes, but the identity rules treat both as zero
//!    and do not preserve the sign of a zero result (`x * 0 → +0.0` even for
//!    negative `x`). Nothing in tfa branches on the sign of a zero except
//!    `atan2` of exact zeros, which no kinematic expression produces.
//! 4. **NaN**: every NaN constant is stored as one canonical quiet NaN, so
//!    all NaN constants share a node. Comparisons in `conditional`, `min`
//!    and `max` are IEEE: `conditional(NaN, a, b) = b`, `min(NaN, b) = b`.
//! 5. Operands of commutative operators (`+ * hypot min max`) are put in
//!    id order, so `a + b` and `b + a` are one node.
//!
//! # Example
//!
//! ```
//! use tfa_codegen::expr::{Graph, SymbolKind};
//! let mut g = Graph::new();
//! let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
//! let x = g.sym(q);
//! let s = g.sin(x);
//! let a = g.mul(s, x);
//! let b = g.mul(x, s);
//! assert_eq!(a, b); // hash-consed, commutative operands ordered
//! let zero = g.constant(0.0);
//! assert_eq!(g.add(a, zero), a); // identity rule
//! ```

pub mod node;

use std::collections::HashMap;

pub use node::{BinOp, Const, Id, Node, SymId, Symbol, SymbolKind, UnOp};
use node::{apply_bin, apply_cond, apply_pow, apply_un};

/// Errors from building a graph.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExprError {
    /// A symbol of that name already exists with another kind.
    #[error("symbol `{name}` already exists as {existing:?}, cannot redeclare it as {requested:?}")]
    SymbolKindClash {
        /// The symbol's name.
        name: String,
        /// Its existing kind.
        existing: SymbolKind,
        /// The kind asked for.
        requested: SymbolKind,
    },
    /// The graph has reached `u32::MAX` nodes or symbols.
    #[error("expression graph is full ({0} entries)")]
    Full(usize),
}

/// A hash-consed arena of expression nodes with a symbol table.
#[derive(Clone, Debug)]
pub struct Graph {
    nodes: Vec<Node>,
    interned: HashMap<Node, Id>,
    symbols: Vec<Symbol>,
    symbol_by_name: HashMap<String, SymId>,
    time: SymId,
    /// Memoized partial derivatives: `(node, variable) -> derivative`.
    pub(crate) derivatives: HashMap<(Id, SymId), Id>,
    /// Known motions of frames, by their twelve entries (see
    /// `geom::twist`).
    pub(crate) frame_twists: HashMap<[Id; 12], Vec<crate::geom::twist::Twist>>,
    /// Hash-consing lookups made (see [`Graph::lookups`]).
    lookups: u64,
    /// Known time rates of input symbols (see [`Graph::set_rate`]).
    rates: HashMap<SymId, Id>,
}

impl Default for Graph {
    fn default() -> Self {
        Self::new()
    }
}

impl Graph {
    /// An empty graph holding only the time symbol `t`.
    pub fn new() -> Self {
        let time = SymId(0);
        let mut symbol_by_name = HashMap::new();
        symbol_by_name.insert("t".to_owned(), time);
        Graph {
            nodes: Vec::new(),
            interned: HashMap::new(),
            symbols: vec![Symbol {
                name: "t".to_owned(),
                kind: SymbolKind::Time,
                default: Some(0.0),
            }],
            symbol_by_name,
            time,
            derivatives: HashMap::new(),
            frame_twists: HashMap::new(),
            lookups: 0,
            rates: HashMap::new(),
        }
    }

    /// Number of nodes in the arena.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the arena holds no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The node behind `id`.
    pub fn node(&self, id: Id) -> &Node {
        &self.nodes[id.index()]
    }

    /// All nodes, children before parents.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The symbol table, indexed by [`SymId::index`].
    pub fn symbols(&self) -> &[Symbol] {
        &self.symbols
    }

    /// The symbol behind `s`.
    pub fn symbol_info(&self, s: SymId) -> &Symbol {
        &self.symbols[s.index()]
    }

    /// Looks a symbol up by name.
    pub fn symbol_by_name(&self, name: &str) -> Option<SymId> {
        self.symbol_by_name.get(name).copied()
    }

    /// The time symbol.
    pub fn time_symbol(&self) -> SymId {
        self.time
    }

    /// The node of time `t`.
    pub fn time(&mut self) -> Id {
        self.sym(self.time)
    }

    /// Declares a symbol, or returns the existing one of that name and kind.
    ///
    /// # Errors
    /// [`ExprError::SymbolKindClash`] if the name exists with another kind.
    pub fn symbol(
        &mut self,
        name: &str,
        kind: SymbolKind,
        default: Option<f64>,
    ) -> Result<SymId, ExprError> {
        if let Some(&s) = self.symbol_by_name.get(name) {
            let existing = self.symbols[s.index()].kind;
            if existing != kind {
                return Err(ExprError::SymbolKindClash {
                    name: name.to_owned(),
                    existing,
                    requested: kind,
                });
            }
            return Ok(s);
        }
        let index =
            u32::try_from(self.symbols.len()).map_err(|_| ExprError::Full(self.symbols.len()))?;
        let s = SymId(index);
        self.symbols.push(Symbol {
            name: name.to_owned(),
            kind,
            default,
        });
        self.symbol_by_name.insert(name.to_owned(), s);
        Ok(s)
    }

    /// The leaf node of symbol `s`.
    pub fn sym(&mut self, s: SymId) -> Id {
        self.intern(Node::Sym(s))
    }

    /// The constant `v` (see the module docs for NaN and `-0.0`).
    pub fn constant(&mut self, v: f64) -> Id {
        self.intern(Node::Const(Const::new(v)))
    }

    /// The value of `id` if it is a constant node.
    pub fn as_const(&self, id: Id) -> Option<f64> {
        match self.nodes[id.index()] {
            Node::Const(c) => Some(c.get()),
            _ => None,
        }
    }

    fn is_zero(&self, id: Id) -> bool {
        self.as_const(id) == Some(0.0)
    }

    fn is_one(&self, id: Id) -> bool {
        self.as_const(id) == Some(1.0)
    }

    fn neg_operand(&self, id: Id) -> Option<Id> {
        match self.nodes[id.index()] {
            Node::Un(UnOp::Neg, a) => Some(a),
            _ => None,
        }
    }

    /// Stores `node` unless an identical one exists; no rewriting.
    /// The number of hash-consing lookups made so far (one per operation
    /// node asked for, found or new): a measure of the work of building
    /// expressions, independent of the machine (tests hold the URDF
    /// import to a linear count).
    pub fn lookups(&self) -> u64 {
        self.lookups
    }

    fn intern(&mut self, node: Node) -> Id {
        self.lookups += 1;
        if let Some(&id) = self.interned.get(&node) {
            return id;
        }
        // An arena of 2^32 nodes would need hundreds of GiB; saturating
        // here keeps the constructor infallible without a panic path.
        let id = Id(u32::try_from(self.nodes.len()).unwrap_or(u32::MAX));
        self.nodes.push(node);
        self.interned.insert(node, id);
        id
    }

    /// A unary operation, folded and simplified.
    pub fn unary(&mut self, op: UnOp, a: Id) -> Id {
        if let Some(x) = self.as_const(a) {
            return self.constant(apply_un(op, x));
        }
        match (op, self.nodes[a.index()]) {
            (UnOp::Neg, Node::Un(UnOp::Neg, inner)) => return inner,
            (UnOp::Sqr | UnOp::Abs, Node::Un(UnOp::Neg, inner)) => {
                return self.unary(op, inner);
            }
            (UnOp::MakeConst, Node::Un(UnOp::MakeConst, _)) => return a,
            _ => {}
        }
        self.intern(Node::Un(op, a))
    }

    /// A binary operation, folded and simplified.
    pub fn binary(&mut self, op: BinOp, a: Id, b: Id) -> Id {
        if let (Some(x), Some(y)) = (self.as_const(a), self.as_const(b)) {
            return self.constant(apply_bin(op, x, y));
        }
        match op {
            BinOp::Add => {
                if self.is_zero(a) {
                    return b;
                }
                if self.is_zero(b) {
                    return a;
                }
                if let Some(nb) = self.neg_operand(b) {
                    return self.binary(BinOp::Sub, a, nb);
                }
                if let Some(na) = self.neg_operand(a) {
                    return self.binary(BinOp::Sub, b, na);
                }
            }
            BinOp::Sub => {
                if self.is_zero(b) {
                    return a;
                }
                if self.is_zero(a) {
                    return self.unary(UnOp::Neg, b);
                }
                if a == b {
                    return self.constant(0.0);
                }
                if let Some(nb) = self.neg_operand(b) {
                    return self.binary(BinOp::Add, a, nb);
                }
            }
            BinOp::Mul => {
                if self.is_zero(a) || self.is_zero(b) {
                    return self.constant(0.0);
                }
                if self.is_one(a) {
                    return b;
                }
                if self.is_one(b) {
                    return a;
                }
                if self.as_const(a) == Some(-1.0) {
                    return self.unary(UnOp::Neg, b);
                }
                if self.as_const(b) == Some(-1.0) {
                    return self.unary(UnOp::Neg, a);
                }
                if a == b {
                    return self.unary(UnOp::Sqr, a);
                }
            }
            BinOp::Div => {
                if self.is_zero(a) {
                    return self.constant(0.0);
                }
                if self.is_one(b) {
                    return a;
                }
            }
            _ => {}
        }
        let (a, b) = if op.is_commutative() && b < a {
            (b, a)
        } else {
            (a, b)
        };
        self.intern(Node::Bin(op, a, b))
    }

    /// `x ^ c` with constant exponent `c`.
    pub fn pow(&mut self, x: Id, c: f64) -> Id {
        if let Some(v) = self.as_const(x) {
            return self.constant(apply_pow(v, c));
        }
        if c == 1.0 {
            return x;
        }
        if c == 0.0 {
            return self.constant(1.0);
        }
        if c == 2.0 {
            return self.unary(UnOp::Sqr, x);
        }
        self.intern(Node::Pow(x, Const::new(c)))
    }

    /// `conditional(c, a, b)`: `a` if `c >= 0`, else `b` (eTaSL semantics).
    pub fn conditional(&mut self, c: Id, a: Id, b: Id) -> Id {
        if let Some(v) = self.as_const(c) {
            return if apply_cond(v, 1.0, 0.0) == 1.0 { a } else { b };
        }
        if a == b {
            return a;
        }
        self.intern(Node::Cond(c, a, b))
    }

    /// `a + b`
    pub fn add(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Add, a, b)
    }
    /// `a - b`
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Sub, a, b)
    }
    /// Declares `rate` the time derivative of the input symbol `s`: the
    /// partial derivative with respect to time (`d/dt` with the states
    /// held) then carries it, so that a row's `de/dt` feeds a target's
    /// known rate forward (eTaSL's derivative input ports). Set it before
    /// derivatives are taken.
    pub fn set_rate(&mut self, s: SymId, rate: Id) {
        self.rates.insert(s, rate);
    }

    /// The time rate declared for symbol `s`, if any.
    pub fn rate(&self, s: SymId) -> Option<Id> {
        self.rates.get(&s).copied()
    }

    /// `a * b`
    pub fn mul(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Mul, a, b)
    }
    /// `a / b`
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Div, a, b)
    }
    /// `-a`
    pub fn neg(&mut self, a: Id) -> Id {
        self.unary(UnOp::Neg, a)
    }
    /// `sin a`
    pub fn sin(&mut self, a: Id) -> Id {
        self.unary(UnOp::Sin, a)
    }
    /// `cos a`
    pub fn cos(&mut self, a: Id) -> Id {
        self.unary(UnOp::Cos, a)
    }
    /// `tan a`
    pub fn tan(&mut self, a: Id) -> Id {
        self.unary(UnOp::Tan, a)
    }
    /// `asin a`
    pub fn asin(&mut self, a: Id) -> Id {
        self.unary(UnOp::Asin, a)
    }
    /// `acos a`
    pub fn acos(&mut self, a: Id) -> Id {
        self.unary(UnOp::Acos, a)
    }
    /// `atan a`
    pub fn atan(&mut self, a: Id) -> Id {
        self.unary(UnOp::Atan, a)
    }
    /// `atan2(y, x)`
    pub fn atan2(&mut self, y: Id, x: Id) -> Id {
        self.binary(BinOp::Atan2, y, x)
    }
    /// `sqrt a`
    pub fn sqrt(&mut self, a: Id) -> Id {
        self.unary(UnOp::Sqrt, a)
    }
    /// `exp a`
    pub fn exp(&mut self, a: Id) -> Id {
        self.unary(UnOp::Exp, a)
    }
    /// natural logarithm of `a`
    pub fn log(&mut self, a: Id) -> Id {
        self.unary(UnOp::Log, a)
    }
    /// `|a|`
    pub fn abs(&mut self, a: Id) -> Id {
        self.unary(UnOp::Abs, a)
    }
    /// `a * a`
    pub fn sqr(&mut self, a: Id) -> Id {
        self.unary(UnOp::Sqr, a)
    }
    /// `sqrt(a^2 + b^2)`
    pub fn hypot(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Hypot, a, b)
    }
    /// `min(a, b)` (IEEE minNum)
    pub fn min(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Min, a, b)
    }
    /// `max(a, b)` (IEEE maxNum)
    pub fn max(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::Max, a, b)
    }
    /// The value of `a` with a zero derivative (eTaSL's `make_constant`).
    pub fn make_constant(&mut self, a: Id) -> Id {
        self.unary(UnOp::MakeConst, a)
    }
    /// `a - b` wrapped into `[-pi, pi)`: eTaSL's relative angle.
    pub fn angle_diff(&mut self, a: Id, b: Id) -> Id {
        self.binary(BinOp::AngleDiff, a, b)
    }

    /// The sum of `terms` (0 when empty).
    pub fn sum(&mut self, terms: &[Id]) -> Id {
        let mut acc = self.constant(0.0);
        for &t in terms {
            acc = self.add(acc, t);
        }
        acc
    }

    /// The operands of `id`, in order.
    pub fn children(&self, id: Id) -> impl Iterator<Item = Id> {
        let (n, ch): (usize, [Id; 3]) = match self.nodes[id.index()] {
            Node::Const(_) | Node::Sym(_) => (0, [id; 3]),
            Node::Un(_, a) | Node::Pow(a, _) => (1, [a, a, a]),
            Node::Bin(_, a, b) => (2, [a, b, b]),
            Node::Cond(c, a, b) => (3, [c, a, b]),
        };
        ch.into_iter().take(n)
    }

    /// Every node that `roots` depend on (roots included), children before
    /// parents, in the order a depth-first walk from `roots` (in their
    /// order, children in theirs) finishes them: what one root needs comes
    /// together, close to where it is used, instead of spread in the order
    /// the nodes were made.
    ///
    /// ```
    /// use tfa_codegen::expr::{Graph, SymbolKind};
    /// let mut g = Graph::new();
    /// let a = g.symbol("a", SymbolKind::Joint, None).unwrap();
    /// let b = g.symbol("b", SymbolKind::Joint, None).unwrap();
    /// let (a, b) = (g.sym(a), g.sym(b));
    /// let (sa, sb) = (g.sin(a), g.sin(b));
    /// let (ca, cb) = (g.cos(a), g.cos(b));
    /// let (x, y) = (g.mul(sb, cb), g.mul(sa, ca));
    /// assert_eq!(g.cone_depth_first(&[x, y]), [b, sb, cb, x, a, sa, ca, y]);
    /// ```
    pub fn cone_depth_first(&self, roots: &[Id]) -> Vec<Id> {
        let mut done = vec![false; self.nodes.len()];
        let mut out = Vec::new();
        // (node, its children already pushed)
        let mut stack: Vec<(Id, bool)> = Vec::new();
        for &root in roots {
            stack.push((root, false));
            while let Some((id, expanded)) = stack.pop() {
                if done[id.index()] {
                    continue;
                }
                if expanded {
                    done[id.index()] = true;
                    out.push(id);
                    continue;
                }
                stack.push((id, true));
                let children: Vec<Id> = self.children(id).collect();
                stack.extend(
                    children
                        .into_iter()
                        .rev()
                        .filter(|c| !done[c.index()])
                        .map(|c| (c, false)),
                );
            }
        }
        out
    }

    /// Every node that `roots` depend on (roots included), in increasing id
    /// order: children before parents.
    pub fn cone(&self, roots: &[Id]) -> Vec<Id> {
        self.cone_above(roots, |_| false)
    }

    /// [`Graph::cone`] without the nodes where `stop` holds and what only
    /// they lead to: the walk does not enter them.
    pub(crate) fn cone_above(&self, roots: &[Id], stop: impl Fn(Id) -> bool) -> Vec<Id> {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack: Vec<Id> = roots.to_vec();
        let mut out = Vec::new();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut seen[id.index()], true) || stop(id) {
                continue;
            }
            out.push(id);
            stack.extend(self.children(id));
        }
        // Ids are made children first, so increasing ids are an order in
        // which every operand comes before its user.
        out.sort_unstable();
        out
    }

    /// The symbols in the cone of `roots` (each once, a symbol being one
    /// node): those a derivative of theirs is not structurally zero for.
    pub(crate) fn symbols_of(&self, roots: &[Id]) -> Vec<SymId> {
        self.cone(roots)
            .into_iter()
            .filter_map(|id| match self.nodes[id.index()] {
                Node::Sym(s) => Some(s),
                _ => None,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
