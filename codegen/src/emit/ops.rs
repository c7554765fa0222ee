//! Operation counts of the code a tick runs, read off the emitted tokens.

use proc_macro2::{Spacing, TokenStream, TokenTree};

/// Floating-point operations in the straight-line code of one tick
/// (`evaluate`, the specialized solves and their acceptance, disturbance
/// rejection, integration), counted in the emitted source: every
/// operation written once is executed once, so this is the tick's cost
/// where the specialized solve serves. Not included: the general solver
/// (`tfa_runtime::solver::solve`, iterative: the fallback where a side is
/// active, a row disabled or the rows are infeasible) and the runtime's
/// finiteness checks of the rows (one comparison per entry). A unary
/// minus counts as an addition (an upper bound: it is a sign flip).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCount {
    /// Additions and subtractions (`+`, `-`, `+=`, `-=`).
    pub add: usize,
    /// Multiplications (`*`, `*=`).
    pub mul: usize,
    /// Divisions (`/`).
    pub div: usize,
    /// Square roots (`libm::sqrt`).
    pub sqrt: usize,
    /// Trigonometric and other transcendental functions (`sin`, `cos`,
    /// `tan`, `asin`, `acos`, `atan`, `atan2`, `hypot`, `exp`, `log`,
    /// `pow`; `sincos`, one range reduction for both, counts once).
    pub transcendental: usize,
    /// `fabs`, `fmin`, `fmax` (cheap: a bit operation or a comparison).
    pub abs_min_max: usize,
}

impl OpCount {
    /// The counts of `tokens`.
    pub(super) fn of(tokens: &TokenStream) -> OpCount {
        let mut c = OpCount::default();
        c.scan(tokens.clone());
        c
    }

    /// The sum of two counts.
    #[must_use]
    pub fn plus(self, o: OpCount) -> OpCount {
        OpCount {
            add: self.add + o.add,
            mul: self.mul + o.mul,
            div: self.div + o.div,
            sqrt: self.sqrt + o.sqrt,
            transcendental: self.transcendental + o.transcendental,
            abs_min_max: self.abs_min_max + o.abs_min_max,
        }
    }

    fn scan(&mut self, tokens: TokenStream) {
        let trees: Vec<TokenTree> = tokens.into_iter().collect();
        for (k, t) in trees.iter().enumerate() {
            let next = trees.get(k + 1);
            match t {
                TokenTree::Group(g) => self.scan(g.stream()),
                TokenTree::Punct(p) => {
                    // `->` (a return type) and `=>` are not arithmetic;
                    // `+=` is one addition.
                    let joined_to = |ch: char| {
                        p.spacing() == Spacing::Joint
                            && matches!(next, Some(TokenTree::Punct(q)) if q.as_char() == ch)
                    };
                    match p.as_char() {
                        '+' => self.add += 1,
                        '-' if !joined_to('>') => self.add += 1,
                        '*' => self.mul += 1,
                        '/' => self.div += 1,
                        _ => {}
                    }
                }
                TokenTree::Ident(i) => {
                    // A function of libm (`libm :: name`).
                    let after_libm =
                        k >= 3 && matches!(&trees[k - 3], TokenTree::Ident(l) if l == "libm");
                    if !after_libm {
                        continue;
                    }
                    match i.to_string().as_str() {
                        "sqrt" => self.sqrt += 1,
                        "sin" | "cos" | "sincos" | "tan" | "asin" | "acos" | "atan" | "atan2"
                        | "hypot" | "exp" | "log" | "pow" => self.transcendental += 1,
                        "fabs" | "fmin" | "fmax" => self.abs_min_max += 1,
                        _ => {}
                    }
                }
                TokenTree::Literal(_) => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use quote::quote;

    #[test]
    fn counts_what_is_written() {
        let t = quote! {
            fn f(a: f64, b: f64) -> f64 {
                let x = a * b + libm::sin(a) - -b / 2.0;
                let mut y = libm::sqrt(x) * libm::fabs(a);
                y += libm::atan2(y, x);
                if y > 0.0 { y } else { -y }
            }
        };
        let c = OpCount::of(&t);
        assert_eq!(
            c,
            OpCount {
                add: 5,
                mul: 2,
                div: 1,
                sqrt: 1,
                transcendental: 2,
                abs_min_max: 1,
            }
        );
    }
}
