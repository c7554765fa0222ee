//! Straight-line code for a set of DAG nodes: one immutable `let` per
//! needed operation node, constants inlined as round-trip literals,
//! `make_constant` aliased to its operand.

use proc_macro2::{Ident, Literal, TokenStream};
use quote::{format_ident, quote};

use crate::expr::{BinOp, Graph, Id, Node, SymId, UnOp};

/// A float literal that reads back to exactly `v` (NaN and infinities as
/// the `f64` constants, negative values parenthesized).
pub fn float(v: f64) -> TokenStream {
    if v.is_nan() {
        quote!(f64::NAN)
    } else if v == f64::INFINITY {
        quote!(f64::INFINITY)
    } else if v == f64::NEG_INFINITY {
        quote!(f64::NEG_INFINITY)
    } else if v.is_sign_negative() {
        let l = literal(-v);
        quote!(-#l)
    } else {
        let l = literal(v);
        quote!(#l)
    }
}

/// Rust's `Debug` form of a finite, non-negative `f64` is the shortest that
/// reads back to the same value, in exponent form when very small or large
/// (`6.123233995736766e-17`), always with a `.` or an exponent.
fn literal(v: f64) -> Literal {
    format!("{v:?}")
        .parse::<Literal>()
        .unwrap_or_else(|_| Literal::f64_unsuffixed(v))
}

/// The straight-line body computing `outputs`, and how to name each node.
pub struct Body {
    /// The `let` statements, children before parents (with chunks: the
    /// scratch array and the calls of the chunk functions).
    pub lets: TokenStream,
    /// Module-level items the `lets` call (the chunk functions; empty
    /// without chunks).
    pub items: TokenStream,
    /// Per graph node in the cone: its expression (an identifier, a
    /// scratch slot or a literal).
    names: Vec<Option<TokenStream>>,
    /// Number of `let`s emitted.
    pub n_lets: usize,
    /// Number of chunk functions (0: one straight-line block).
    pub n_chunks: usize,
}

/// How a long body is split into functions of bounded size: rustc nests
/// one debug-info scope per `let` (its stack overflows writing them for a
/// few thousand in one function) and LLVM's time grows faster than
/// linearly with a function's size, so a body of more than `max_lets`
/// `let`s becomes `#[inline(never)]` functions of at most `max_lets` each.
/// Values a later chunk or the caller needs go through one scratch array
/// `t` (constant indices: no bound checks); inside a chunk every node is
/// still one immutable `let`.
pub struct Chunking<'a> {
    /// The most `let`s in one function.
    pub max_lets: usize,
    /// The name stem of the chunk functions (`{prefix}{k}`).
    pub prefix: &'a str,
    /// The parameters the symbol reads need (`state: &State, ...`).
    pub params: TokenStream,
    /// The matching arguments at the call (`state, ...`).
    pub args: TokenStream,
}

/// An operation node's expression, its operands named by `name`.
fn op_expr(
    node: &Node,
    name: &dyn Fn(Id) -> TokenStream,
    symbol: &dyn Fn(SymId) -> TokenStream,
) -> TokenStream {
    match *node {
        Node::Sym(s) => symbol(s),
        Node::Un(op, a) => {
            let a = name(a);
            match op {
                UnOp::Neg => quote!(-#a),
                UnOp::Sin => quote!(libm::sin(#a)),
                UnOp::Cos => quote!(libm::cos(#a)),
                UnOp::Tan => quote!(libm::tan(#a)),
                UnOp::Asin => quote!(libm::asin(#a)),
                UnOp::Acos => quote!(libm::acos(#a)),
                UnOp::Atan => quote!(libm::atan(#a)),
                UnOp::Sqrt => quote!(libm::sqrt(#a)),
                UnOp::Exp => quote!(libm::exp(#a)),
                UnOp::Log => quote!(libm::log(#a)),
                UnOp::Abs => quote!(libm::fabs(#a)),
                UnOp::Sqr => quote!(#a * #a),
                UnOp::MakeConst => a,
            }
        }
        Node::Bin(op, a, b) => {
            let a = name(a);
            let b = name(b);
            match op {
                BinOp::Add => quote!(#a + #b),
                BinOp::Sub => quote!(#a - #b),
                BinOp::Mul => quote!(#a * #b),
                BinOp::Div => quote!(#a / #b),
                BinOp::Atan2 => quote!(libm::atan2(#a, #b)),
                BinOp::Hypot => quote!(::tfa_runtime::real::libm::hypot(#a, #b)),
                BinOp::Min => quote!(libm::fmin(#a, #b)),
                BinOp::Max => quote!(libm::fmax(#a, #b)),
                BinOp::AngleDiff => quote!(wrap_angle(#a - #b)),
            }
        }
        Node::Pow(a, c) => {
            let a = name(a);
            let c = float(c.get());
            quote!(libm::pow(#a, #c))
        }
        Node::Cond(c, a, b) => {
            let c = name(c);
            let a = name(a);
            let b = name(b);
            quote!(if #c >= 0.0 { #a } else { #b })
        }
        // Constants and `make_constant` are not operations (inlined and
        // aliased by the callers).
        Node::Const(c) => float(c.get()),
    }
}

impl Body {
    /// Emits the cone of `outputs`; `symbol` gives the expression that reads
    /// a symbol's value (a state, input or parameter field).
    pub fn new(g: &Graph, outputs: &[Id], symbol: &dyn Fn(SymId) -> TokenStream) -> Body {
        Body::build(g, outputs, symbol, None)
    }

    /// As [`Body::new`], split into chunk functions (see [`Chunking`]) when
    /// it has more than `chunking.max_lets` `let`s.
    pub fn chunked(
        g: &Graph,
        outputs: &[Id],
        symbol: &dyn Fn(SymId) -> TokenStream,
        chunking: &Chunking<'_>,
    ) -> Body {
        Body::build(g, outputs, symbol, Some(chunking))
    }

    fn build(
        g: &Graph,
        outputs: &[Id],
        symbol: &dyn Fn(SymId) -> TokenStream,
        chunking: Option<&Chunking<'_>>,
    ) -> Body {
        // Operation nodes in order (children first, depth first from the
        // outputs: each value computed near its use, fewer live at once);
        // constants and `make_constant` resolve to what they stand for.
        let cone = g.cone_depth_first(outputs);
        let mut alias: Vec<Option<Id>> = vec![None; g.len()];
        let mut ops: Vec<Id> = Vec::new();
        for &id in &cone {
            match *g.node(id) {
                Node::Const(_) => {}
                Node::Un(UnOp::MakeConst, a) => {
                    alias[id.index()] = Some(alias[a.index()].unwrap_or(a))
                }
                _ => ops.push(id),
            }
        }
        let resolve = |x: Id| alias[x.index()].unwrap_or(x);
        let max = chunking.map_or(usize::MAX, |c| c.max_lets.max(1));
        let split_by = chunking.filter(|_| ops.len() > max);
        let split = split_by.is_some();
        // Per operation node: its `let` number; with chunks, its scratch
        // slot if a later chunk or the caller reads it.
        let mut let_of: Vec<Option<usize>> = vec![None; g.len()];
        for (i, &id) in ops.iter().enumerate() {
            let_of[id.index()] = Some(i);
        }
        let chunk_of = |i: usize| i / max;
        let mut slot: Vec<Option<usize>> = vec![None; g.len()];
        let mut n_slots = 0usize;
        if split {
            let mut spill = |x: Id, slot: &mut Vec<Option<usize>>| {
                if slot[x.index()].is_none() {
                    slot[x.index()] = Some(n_slots);
                    n_slots += 1;
                }
            };
            for (i, &id) in ops.iter().enumerate() {
                for a in g.children(id) {
                    let a = resolve(a);
                    if let Some(j) = let_of[a.index()]
                        && chunk_of(j) != chunk_of(i)
                    {
                        spill(a, &mut slot);
                    }
                }
            }
            for &o in outputs {
                let o = resolve(o);
                if let_of[o.index()].is_some() {
                    spill(o, &mut slot);
                }
            }
        }
        // How code in chunk `here` (None: the caller) names node `x`.
        let name_in = |x: Id, here: Option<usize>| -> TokenStream {
            let x = resolve(x);
            if let Node::Const(c) = g.node(x) {
                return float(c.get());
            }
            let Some(i) = let_of[x.index()] else {
                return quote!(f64::NAN);
            };
            match (split, slot[x.index()]) {
                (true, Some(k)) if here != Some(chunk_of(i)) => {
                    let k = Literal::usize_unsuffixed(k);
                    quote!(t[#k])
                }
                _ => {
                    let ident: Ident = format_ident!("x{}", i);
                    quote!(#ident)
                }
            }
        };
        // `sin a` and `cos a` of the same `a` in one chunk: one `sincos`
        // call at the first of the two (one range reduction; bitwise the
        // two separate results), the second `let` then omitted.
        let mut partner: Vec<Option<usize>> = vec![None; ops.len()];
        {
            let mut sin_of = std::collections::HashMap::new();
            let mut cos_of = std::collections::HashMap::new();
            for (i, &id) in ops.iter().enumerate() {
                match *g.node(id) {
                    Node::Un(UnOp::Sin, a) => {
                        sin_of.insert(resolve(a), i);
                    }
                    Node::Un(UnOp::Cos, a) => {
                        cos_of.insert(resolve(a), i);
                    }
                    _ => {}
                }
            }
            for (a, &i) in &sin_of {
                if let Some(&j) = cos_of.get(a)
                    && (!split || chunk_of(i) == chunk_of(j))
                {
                    partner[i] = Some(j);
                    partner[j] = Some(i);
                }
            }
        }
        // The `let` of op `i` (with its partner's, for a sin/cos pair), or
        // nothing for the second of a pair.
        let let_of_op = |i: usize, here: Option<usize>| -> TokenStream {
            let id = ops[i];
            let ident: Ident = format_ident!("x{}", i);
            match (partner[i], g.node(id)) {
                (Some(j), _) if j < i => TokenStream::new(),
                (Some(j), &Node::Un(op, a)) => {
                    let a = name_in(a, here);
                    let other: Ident = format_ident!("x{}", j);
                    // `tfa_runtime`'s: libm's for `f64`, its own in `f32`
                    // arithmetic for `f32` (`sincosf`).
                    if op == UnOp::Sin {
                        quote!(let (#ident, #other) = ::tfa_runtime::real::libm::sincos(#a);)
                    } else {
                        quote!(let (#other, #ident) = ::tfa_runtime::real::libm::sincos(#a);)
                    }
                }
                _ => {
                    let expr = op_expr(g.node(id), &|a| name_in(a, here), symbol);
                    quote!(let #ident = #expr;)
                }
            }
        };
        let mut names: Vec<Option<TokenStream>> = vec![None; g.len()];
        for &id in &cone {
            names[id.index()] = Some(name_in(id, None));
        }
        let n_lets = ops.len();
        let Some(ch) = split_by else {
            let mut lets = TokenStream::new();
            for i in 0..ops.len() {
                lets.extend(let_of_op(i, None));
            }
            return Body {
                lets,
                items: TokenStream::new(),
                names,
                n_lets,
                n_chunks: 0,
            };
        };
        let (params, args) = (&ch.params, &ch.args);
        let n_slots_lit = Literal::usize_unsuffixed(n_slots);
        let mut items = TokenStream::new();
        let mut calls = TokenStream::new();
        let n_chunks = n_lets.div_ceil(max);
        for c in 0..n_chunks {
            let mut body = TokenStream::new();
            for (i, &id) in ops.iter().enumerate().skip(c * max).take(max) {
                body.extend(let_of_op(i, Some(c)));
                // A pair's second value exists from the first's `let` on;
                // its slot is written where its own `let` would have been.
                if let Some(k) = slot[id.index()] {
                    let k = Literal::usize_unsuffixed(k);
                    let ident: Ident = format_ident!("x{}", i);
                    body.extend(quote!(t[#k] = #ident;));
                }
            }
            let f = format_ident!("{}{}", ch.prefix, c);
            let doc = format!(
                " Part {} of {n_chunks} of the straight-line evaluation (lets {} to {}).",
                c + 1,
                c * max,
                ((c + 1) * max).min(n_lets) - 1
            );
            items.extend(quote! {
                #[doc = #doc]
                // Generated arithmetic (round-trip literals, some close to
                // pi); a chunk need not read every parameter it is given.
                #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, clippy::too_many_lines, unused_variables)]
                #[inline(never)]
                fn #f(#params, t: &mut [f64; #n_slots_lit]) {
                    #body
                }
            });
            calls.extend(quote!(#f(#args, &mut t);));
        }
        let lets = quote! {
            let mut t = [0.0f64; #n_slots_lit];
            #calls
        };
        Body {
            lets,
            items,
            names,
            n_lets,
            n_chunks,
        }
    }

    /// The expression of node `id` (which must be in the emitted cone).
    pub fn expr(&self, id: Id) -> TokenStream {
        self.names
            .get(id.index())
            .cloned()
            .flatten()
            .unwrap_or_else(|| quote!(f64::NAN))
    }
}

/// Whether `id` is the constant zero (a structural zero, never emitted).
pub fn is_zero(g: &Graph, id: Id) -> bool {
    g.as_const(id) == Some(0.0)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// `sin a` and `cos a` become one `sincos` call (bitwise the same
    /// values: `libm::sincos` shares `sin`'s and `cos`'s range reduction
    /// and kernels), also across a chunk split when both are in one chunk.
    #[test]
    fn a_sin_and_cos_of_one_angle_are_one_sincos() {
        let mut g = Graph::new();
        let q = g.symbol("q", crate::expr::SymbolKind::Joint, None).unwrap();
        let q = g.sym(q);
        let (s, c) = (g.sin(q), g.cos(q));
        let y = g.mul(s, c);
        let read = |_: SymId| quote!(q);
        let text = Body::new(&g, &[y], &read).lets.to_string();
        assert_eq!(text.matches("sincos").count(), 1, "{text}");
        assert!(
            !text.contains(":: sin (") && !text.contains(":: cos ("),
            "{text}"
        );
        for (v, want) in [
            (0.3f64, (0.3f64.sin(), 0.3f64.cos())),
            (1e6, (1e6f64.sin(), 1e6f64.cos())),
        ] {
            let (a, b) = libm::sincos(v);
            assert_eq!(
                (a.to_bits(), b.to_bits()),
                (libm::sin(v).to_bits(), libm::cos(v).to_bits())
            );
            assert!((a - want.0).abs() < 1e-15 && (b - want.1).abs() < 1e-15);
        }
    }

    #[test]
    fn float_literals_round_trip() {
        for v in [
            0.0,
            1.0,
            0.1,
            1e-5,
            6.123233995736766e-17,
            1e300,
            f64::MIN_POSITIVE,
            5e-324,
            std::f64::consts::PI,
            123456789.125,
        ] {
            let text = float(v).to_string();
            let back: f64 = text.replace(' ', "").parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v} -> {text}");
            let neg = float(-v).to_string().replace(' ', "");
            assert_eq!(
                neg.parse::<f64>().unwrap().to_bits(),
                (-v).to_bits(),
                "{neg}"
            );
        }
        assert_eq!(float(f64::NAN).to_string().replace(' ', ""), "f64::NAN");
        assert_eq!(
            float(f64::NEG_INFINITY).to_string().replace(' ', ""),
            "f64::NEG_INFINITY"
        );
    }
}
