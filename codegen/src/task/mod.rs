//! Tasks: declarations (robot, states, inputs, parameters) and constraints
//! over one expression graph, the common ground of the task language
//! ([`crate::lang`]) and of Rust users building tasks in `build.rs`.
//!
//! See [`TaskBuilder`] for an example.

mod builder;
mod error;
mod model;

pub use builder::{ConstraintSpec, TaskBuilder};
pub use error::TaskError;
pub use model::*;
