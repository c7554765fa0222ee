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
    /// The `let` statements, children before parents.
    pub lets: TokenStream,
    /// Per graph node in the cone: its expression (an identifier or a
    /// literal).
    names: Vec<Option<TokenStream>>,
    /// Number of `let`s emitted.
    pub n_lets: usize,
}

impl Body {
    /// Emits the cone of `outputs`; `symbol` gives the expression that reads
    /// a symbol's value (a state, input or parameter field).
    pub fn new(g: &Graph, outputs: &[Id], symbol: &dyn Fn(SymId) -> TokenStream) -> Body {
        let mut names: Vec<Option<TokenStream>> = vec![None; g.len()];
        let mut lets = TokenStream::new();
        let mut n_lets = 0usize;
        for id in g.cone(outputs) {
            let name = |x: Id, names: &[Option<TokenStream>]| {
                names[x.index()].clone().unwrap_or_else(|| quote!(f64::NAN))
            };
            let expr = match *g.node(id) {
                Node::Const(c) => {
                    names[id.index()] = Some(float(c.get()));
                    continue;
                }
                Node::Un(UnOp::MakeConst, a) => {
                    names[id.index()] = Some(name(a, &names));
                    continue;
                }
                Node::Sym(s) => symbol(s),
                Node::Un(op, a) => {
                    let a = name(a, &names);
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
                    let a = name(a, &names);
                    let b = name(b, &names);
                    match op {
                        BinOp::Add => quote!(#a + #b),
                        BinOp::Sub => quote!(#a - #b),
                        BinOp::Mul => quote!(#a * #b),
                        BinOp::Div => quote!(#a / #b),
                        BinOp::Atan2 => quote!(libm::atan2(#a, #b)),
                        BinOp::Hypot => quote!(libm::hypot(#a, #b)),
                        BinOp::Min => quote!(libm::fmin(#a, #b)),
                        BinOp::Max => quote!(libm::fmax(#a, #b)),
                        BinOp::AngleDiff => quote!(wrap_angle(#a - #b)),
                    }
                }
                Node::Pow(a, c) => {
                    let a = name(a, &names);
                    let c = float(c.get());
                    quote!(libm::pow(#a, #c))
                }
                Node::Cond(c, a, b) => {
                    let c = name(c, &names);
                    let a = name(a, &names);
                    let b = name(b, &names);
                    quote!(if #c >= 0.0 { #a } else { #b })
                }
            };
            let ident: Ident = format_ident!("x{}", n_lets);
            n_lets += 1;
            lets.extend(quote!(let #ident = #expr;));
            names[id.index()] = Some(quote!(#ident));
        }
        Body {
            lets,
            names,
            n_lets,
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
