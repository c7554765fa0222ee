//! The code generator: dual problem to no_std, allocation-free Rust.

/// The fixed-size dense QP solve that generated code embeds verbatim (it is
/// also compiled and tested here, as a normal module).
pub mod dense;
