//! Run-time side of tfa.
//!
//! Without default features the crate is `#![no_std]` (`core` and `libm`
//! only, no `alloc`) and holds what generated controllers and an embedded
//! target need:
//!
//! - [`solver`]: the fixed-size dense QP solver of both solves, generic
//!   over [`real::Real`] (`f64`, or `f32` for single-precision FPUs);
//! - [`real`]: the floating-point types and the solver's tolerances per type;
//! - [`Controller`]: the trait every generated controller implements;
//! - [`eval`]: the small helpers generated `evaluate` bodies call (angle
//!   wrap, refusal of non-finite rows, parameter checks);
//! - [`phase`]: the phase machine of a task (phases, transitions on
//!   monitors and time, stop and safe-stop actions), fixed size;
//! - [`signal`]: the device signals a task's inputs can be bound to, and
//!   where a UR controller streams each;
//! - [`deploy`]: what a controller's task says about running it (sensors,
//!   input bindings with their conditioning, set-points, the phase table);
//! - [`Error`], [`Side`], [`Status`]: the errors and solver status that
//!   generated controllers share.
//!
//! Generated code names this crate by path (`::tfa_runtime::...`), so a
//! crate holding generated controllers depends on `tfa-runtime` (without
//! default features on an embedded target). The `std` feature (default)
//! adds the robot and sensor I/O and the real-time plumbing:
//!
//! - [`proto`]: the wire formats (RTDE, dashboard, Net F/T RDT), no I/O;
//! - [`ur`]: the UR controller client (RTDE, dashboard, control script);
//! - [`ft`]: force/torque sources (ATI Net F/T, the UR built-in sensor);
//! - [`rt`]: real-time loop plumbing (pacing, signals, scheduling, logs);
//! - [`feedback`]: plausibility checks of the robot's joint feedback;
//! - [`filter`]: prefilters and bias estimation of measured signals;
//! - [`atomic_file`]: files that appear complete or not at all.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod controller;
pub mod deploy;
pub mod error;
pub mod eval;
pub mod phase;
pub mod real;
pub mod signal;
pub mod solver;

pub use controller::Controller;

/// Includes the module that `tfa_codegen::Config` generated from task
/// file `<name>.tfa` into `OUT_DIR` (as tonic's `include_proto!`): the
/// body of a `mod`, e.g. `mod wave { tfa_runtime::include_task!("wave"); }`
/// in a crate whose `build.rs` runs
/// `tfa_codegen::Config::new().task("tasks/wave.tfa").generate()`.
#[macro_export]
macro_rules! include_task {
    ($name:literal) => {
        include!(concat!(env!("OUT_DIR"), "/", $name, ".rs"));
    };
}
pub use error::{Described, Error, ErrorNames, Side, Status};

#[cfg(feature = "std")]
pub mod atomic_file;
#[cfg(feature = "std")]
pub mod feedback;
#[cfg(feature = "std")]
pub mod filter;
#[cfg(feature = "std")]
pub mod ft;
#[cfg(feature = "std")]
pub mod proto;
#[cfg(feature = "std")]
pub mod rt;
#[cfg(feature = "std")]
pub mod ur;
