//! Build-time side of tfa.
//!
//! - [`urdf`]: URDF import into a validated kinematic tree (never panics).
//! - [`expr`]: the hash-consed expression DAG (`Id(u32)`, children before
//!   parents) with constant folding.
//! - [`diff`]: symbolic differentiation into the same DAG.
//! - [`geom`]: vectors, rotations and frames over scalar nodes.
//! - [`kinematics`]: symbolic link frames of a URDF robot.
//! - [`interp`]: the reference interpreter (flat tape, allocation-free
//!   evaluation).

pub mod config;
pub mod diff;
pub mod emit;
pub mod expr;
pub mod geom;
pub mod interp;
pub mod interpreted;
pub mod ir;
pub mod kinematics;
pub mod lang;
pub mod qp;
pub mod task;
pub mod urdf;

pub use config::{BuildError, Config, compile_tasks};
