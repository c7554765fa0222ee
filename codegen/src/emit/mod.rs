//! The code generator: dual problem to `no_std`, allocation-free Rust.
//!
//! [`emit_task`] turns a [`Task`](crate::task::Task) into one Rust source
//! file (sizes, index constants, `Params`, `State`, `Inputs`,
//! `Outputs`, `Controller::step` and its `tfa_runtime::Controller` impl),
//! formatted with prettyplease and stamped `@generated`. The generated code
//! names the `tfa-runtime` crate by path (`::tfa_runtime::solver`, its
//! `Error`, `Side`, `Status` and `Controller`), like prost's generated code
//! names `prost`: a crate that compiles it depends on `tfa-runtime`.

mod body;
mod deploy;
mod fast;
mod ident;
mod items;
mod module;
mod ops;
mod precision;
mod shape;
mod step;

#[cfg(feature = "interpreter")]
pub(crate) use shape::Shape;

pub use module::{
    EmitError, EmitOptions, EmitStats, GeneratedPart, emit_function, emit_task, format_file,
};
pub use ops::OpCount;
pub use precision::Precision;
