//! Simulators of tfa, for running tasks and the deploy path without
//! hardware.
//!
//! - [`plant`]: the physics: a UR10 tracking joint velocities (transport
//!   delay, velocity lag, acceleration limit), a roller against a planar
//!   contour, the contact and a force sensor with bias and noise;
//! - [`cell`]: the contour-following cell built from those ([`cell::build_world`]);
//! - [`server`]: the protocol-level simulator: the cell behind a simulated
//!   UR controller (RTDE, dashboard, realtime and secondary script ports)
//!   and, optionally, a simulated Net F/T box ([`netft_server`]). The
//!   `tfa-sim` binary runs it.
//!
//! The plant is truth the controller does not see: nothing in
//! `tfa-runtime` depends on this crate.

pub mod calibration;
pub mod cell;
pub mod netft_server;
pub mod plant;
pub mod server;

#[cfg(test)]
mod netft_tests;
