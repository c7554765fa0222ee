//! Node, operator and identifier types of the expression DAG, and the scalar
//! semantics of every operator (shared by constant folding and the
//! interpreter, so the two can never disagree).

use core::f64::consts::{PI, TAU};

/// Index of a node in a [`Graph`](super::Graph) arena.
///
/// Children always have smaller ids than their parents, so iterating ids in
/// increasing order visits every node after its operands. An `Id` is only
/// meaningful in the graph that made it.
#[derive(Copy, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct Id(pub(crate) u32);

impl Id {
    /// Position of the node in the arena.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl core::fmt::Display for Id {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "%{}", self.0)
    }
}

/// Index of a symbol (a leaf variable) in a [`Graph`](super::Graph).
#[derive(Copy, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct SymId(pub(crate) u32);

impl SymId {
    /// Position of the symbol in the graph's symbol table, which is also its
    /// position in the value slice given to the interpreter.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What a leaf variable stands for.
#[derive(Copy, Clone, PartialEq, Eq, Hash, Debug)]
pub enum SymbolKind {
    /// A robot joint position `x_q` (known from the encoders).
    Joint,
    /// A virtual state `x_v` (integrated by the controller, eq. 3).
    Virtual,
    /// An uncontrollable state `x_u` (estimated, eq. 16).
    Uncontrollable,
    /// A run-time input: a measured signal, a set-point or a switch. Treated
    /// as constant by differentiation with respect to states and time.
    Input,
    /// A named parameter: a constant with a default that a user may
    /// override at run time. Never folded into the graph.
    Parameter,
    /// Time `t`. Every graph has exactly one, [`Graph::time`](super::Graph::time).
    Time,
}

/// A leaf variable of the graph.
#[derive(Clone, PartialEq, Debug)]
pub struct Symbol {
    /// Unique name within the graph.
    pub name: String,
    /// What the variable stands for.
    pub kind: SymbolKind,
    /// Default value (parameters; initial values of states), if any.
    pub default: Option<f64>,
}

/// A constant, keyed by its bit pattern so that `0.0` and `-0.0` are
/// distinct nodes; every NaN is stored as one canonical quiet NaN.
#[derive(Copy, Clone, PartialEq, Eq, Hash, Debug)]
pub struct Const(u64);

impl Const {
    /// The canonical constant for `v`.
    pub fn new(v: f64) -> Self {
        if v.is_nan() {
            Const(f64::NAN.to_bits())
        } else {
            Const(v.to_bits())
        }
    }

    /// The value.
    pub fn get(self) -> f64 {
        f64::from_bits(self.0)
    }
}

/// Operators with one operand.
#[derive(Copy, Clone, PartialEq, Eq, Hash, Debug)]
pub enum UnOp {
    /// `-x`
    Neg,
    /// `sin x`
    Sin,
    /// `cos x`
    Cos,
    /// `tan x`
    Tan,
    /// `asin x`
    Asin,
    /// `acos x`
    Acos,
    /// `atan x`
    Atan,
    /// `sqrt x`
    Sqrt,
    /// `exp x`
    Exp,
    /// natural logarithm
    Log,
    /// `|x|`
    Abs,
    /// `x * x`
    Sqr,
    /// Value passes unchanged; the derivative with respect to everything is
    /// zero (eTaSL's `make_constant`).
    MakeConst,
}

/// Operators with two operands.
#[derive(Copy, Clone, PartialEq, Eq, Hash, Debug)]
pub enum BinOp {
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `atan2(a, b)`: the angle of the point `(x = b, y = a)`.
    Atan2,
    /// `sqrt(a^2 + b^2)` without undue overflow.
    Hypot,
    /// IEEE minNum: the smaller operand, a NaN operand ignored.
    Min,
    /// IEEE maxNum: the larger operand, a NaN operand ignored.
    Max,
    /// `a - b` wrapped into `[-pi, pi)`: the relative angle of two angles.
    AngleDiff,
}

impl BinOp {
    /// Whether `op(a, b) == op(b, a)` for all operands, so that operands may
    /// be put in a canonical order for hash-consing.
    pub fn is_commutative(self) -> bool {
        matches!(
            self,
            BinOp::Add | BinOp::Mul | BinOp::Hypot | BinOp::Min | BinOp::Max
        )
    }
}

/// A node of the DAG. Operands are ids of earlier nodes.
#[derive(Copy, Clone, PartialEq, Eq, Hash, Debug)]
pub enum Node {
    /// A constant.
    Const(Const),
    /// A leaf variable.
    Sym(SymId),
    /// A unary operation.
    Un(UnOp, Id),
    /// A binary operation.
    Bin(BinOp, Id, Id),
    /// `x ^ c` with a constant exponent `c`.
    Pow(Id, Const),
    /// `conditional(c, a, b)`: `a` if `c >= 0`, else `b` (a NaN `c` selects
    /// `b`). A select, not arithmetic: the branch not taken never affects
    /// the value, even if it is NaN.
    Cond(Id, Id, Id),
}

/// Scalar semantics of a unary operator (libm, as in generated code).
// Inlined so that each interpreter arm specializes on its operator.
#[inline(always)]
pub fn apply_un(op: UnOp, x: f64) -> f64 {
    match op {
        UnOp::Neg => -x,
        UnOp::Sin => libm::sin(x),
        UnOp::Cos => libm::cos(x),
        UnOp::Tan => libm::tan(x),
        UnOp::Asin => libm::asin(x),
        UnOp::Acos => libm::acos(x),
        UnOp::Atan => libm::atan(x),
        UnOp::Sqrt => libm::sqrt(x),
        UnOp::Exp => libm::exp(x),
        UnOp::Log => libm::log(x),
        UnOp::Abs => libm::fabs(x),
        UnOp::Sqr => x * x,
        UnOp::MakeConst => x,
    }
}

/// Scalar semantics of a binary operator (libm, as in generated code).
// Inlined so that each interpreter arm specializes on its operator.
#[inline(always)]
pub fn apply_bin(op: BinOp, a: f64, b: f64) -> f64 {
    match op {
        BinOp::Add => a + b,
        BinOp::Sub => a - b,
        BinOp::Mul => a * b,
        BinOp::Div => a / b,
        BinOp::Atan2 => libm::atan2(a, b),
        BinOp::Hypot => tfa_runtime::real::libm::hypot(a, b),
        BinOp::Min => libm::fmin(a, b),
        BinOp::Max => libm::fmax(a, b),
        BinOp::AngleDiff => wrap_angle(a - b),
    }
}

/// `x ^ c`.
#[inline]
pub fn apply_pow(x: f64, c: f64) -> f64 {
    libm::pow(x, c)
}

/// `a` if `c >= 0`, else `b`.
#[inline]
pub fn apply_cond(c: f64, a: f64, b: f64) -> f64 {
    if c >= 0.0 { a } else { b }
}

/// Wraps an angle into `[-pi, pi)`.
#[inline]
pub fn wrap_angle(d: f64) -> f64 {
    d - TAU * libm::floor((d + PI) / TAU)
}
