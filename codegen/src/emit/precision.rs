//! The floating-point type of a generated module: [`Precision`], and the
//! token rewrite that turns the emitter's `f64` module into an `f32` one.
//!
//! The emitter writes every module in `f64`. For [`Precision::F32`] the
//! module's tokens (all but its `DEPLOYMENT` table, which is host-side data
//! in `f64`) are rewritten: the type `f64` becomes `f32` (in types, paths
//! such as `f64::INFINITY` and `<f64 as Real>::FEASIBLE_TOL`, casts), each
//! float literal becomes the shortest literal of its nearest `f32` value,
//! and each `libm` function its single-precision twin (`libm::sqrt` to
//! `libm::sqrtf`). The structure, the `let`s and the operations stay those
//! of the `f64` module, so the operation counts hold for both.

use proc_macro2::{Group, Ident, Literal, Spacing, TokenStream, TokenTree};

/// The floating-point type a module computes in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// `f64` throughout (the default; the interpreter's arithmetic).
    #[default]
    F64,
    /// `f32` throughout: for single-precision FPUs (Cortex-M4F, M33,
    /// M7-SP), where `f64` is a software library call per operation. The
    /// task's constants are rounded to `f32`; the solver runs with the
    /// `f32` tolerances of `tfa_runtime::real::Real`.
    F32,
}

impl Precision {
    /// The Rust type name, `"f64"` or `"f32"`.
    #[must_use]
    pub fn type_name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

/// A float literal that has no `f32` value (beyond `f32::MAX`), found while
/// rewriting a module to `f32`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OutOfRange(pub f64);

/// `tokens` with `f64` made `f32` (see the module doc).
pub(super) fn to_f32(tokens: TokenStream) -> Result<TokenStream, OutOfRange> {
    let mut out = TokenStream::new();
    // The last two tokens, to see `libm ::` before a function name.
    let mut after_libm = 0u8;
    for tt in tokens {
        let next = match tt {
            TokenTree::Group(g) => {
                after_libm = 0;
                let mut ng = Group::new(g.delimiter(), to_f32(g.stream())?);
                ng.set_span(g.span());
                TokenTree::Group(ng)
            }
            TokenTree::Ident(id) => {
                let name = id.to_string();
                let renamed = if after_libm == 2 {
                    format!("{name}f")
                } else if name == "f64" {
                    "f32".to_string()
                } else {
                    name.clone()
                };
                after_libm = u8::from(name == "libm");
                TokenTree::Ident(Ident::new(&renamed, id.span()))
            }
            TokenTree::Punct(p) => {
                after_libm = match (after_libm, p.as_char(), p.spacing()) {
                    (1, ':', Spacing::Joint) => 1,
                    (1, ':', Spacing::Alone) => 2,
                    _ => 0,
                };
                // `libm` then the first `:` stays at 1, the second makes 2.
                TokenTree::Punct(p)
            }
            TokenTree::Literal(l) => {
                after_libm = 0;
                TokenTree::Literal(literal_to_f32(l)?)
            }
        };
        out.extend([next]);
    }
    Ok(out)
}

/// A float literal as the shortest literal of its nearest `f32`; a string
/// literal with `f64` in it (a doc line) says `f32`; others unchanged.
/// The literal is read by syn (`syn::Lit`), which knows Rust's literal
/// grammar: suffixes, escapes, integers that look like floats.
fn literal_to_f32(l: Literal) -> Result<Literal, OutOfRange> {
    let span = l.span();
    let mut nl = match syn::Lit::new(l.clone()) {
        syn::Lit::Str(s) if s.value().contains("f64") => {
            Literal::string(&s.value().replace("f64", "f32"))
        }
        syn::Lit::Float(f) if matches!(f.suffix(), "" | "f64") => {
            let Ok(v) = f.base10_parse::<f64>() else {
                return Ok(l);
            };
            #[allow(clippy::cast_possible_truncation)]
            let w = v as f32;
            if !w.is_finite() {
                return Err(OutOfRange(v));
            }
            // `Debug` of a finite non-negative f32: shortest round trip,
            // with a `.` or an exponent (`1e-5`, `0.1`, `1.0`).
            format!("{w:?}")
                .parse::<Literal>()
                .unwrap_or_else(|_| Literal::f32_unsuffixed(w))
        }
        _ => return Ok(l),
    };
    nl.set_span(span);
    Ok(nl)
}

/// Whether `tokens` still hold an `f64` (a test of the rewrite).
#[cfg(test)]
fn mentions_f64(tokens: &TokenStream) -> bool {
    tokens.clone().into_iter().any(|tt| match tt {
        TokenTree::Ident(id) => id == "f64",
        TokenTree::Group(g) => mentions_f64(&g.stream()),
        _ => false,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use quote::quote;

    #[test]
    fn types_literals_and_libm_calls_become_single_precision() {
        let t = quote! {
            pub const G: f64 = 0.1;
            fn f(x: &[f64; 3]) -> f64 {
                let a = libm::sqrt(x[0] * 2.5e-7) + ::libm::sincos(x[1]).0;
                let b: [f64; 2] = [f64::INFINITY, <f64 as Real>::FEASIBLE_TOL];
                a * 3.141592653589793 + x[2usize] + 1e-300 + 7 as f64
            }
            #[doc = " The `f64` rows."]
            struct S;
        };
        let r = to_f32(t).unwrap();
        assert!(!mentions_f64(&r));
        let text = r.to_string();
        assert!(text.contains("libm :: sqrtf"), "{text}");
        assert!(text.contains("libm :: sincosf"), "{text}");
        assert!(text.contains("0.1"), "{text}");
        assert!(text.contains("2.5e-7"), "{text}");
        assert!(text.contains("3.1415927"), "{text}");
        assert!(text.contains("2usize"), "{text}");
        // 1e-300 has no normal f32: it rounds to zero.
        assert!(text.contains("+ 0.0 +"), "{text}");
        assert!(text.contains("The `f32` rows."), "{text}");
        assert!(text.contains("f32 :: INFINITY"), "{text}");
    }

    #[test]
    fn a_literal_beyond_the_f32_range_is_an_error() {
        assert_eq!(
            to_f32(quote!(let a = 1e300;)).err(),
            Some(OutOfRange(1e300))
        );
    }
}
