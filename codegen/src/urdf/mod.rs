//! URDF import: plain URDF text (no xacro) into a validated kinematic tree.
//!
//! urdf-rs parses the XML; [`Robot`] is the validated result, an index
//! arena of [`Link`]s and [`Joint`]s addressed by [`LinkIdx`] and
//! [`JointIdx`]. Import never panics and never silently repairs a
//! document: anything that is not one tree of revolute, continuous,
//! prismatic and fixed joints with finite parameters is a [`UrdfError`]
//! naming the source file and the joint or link.
//!
//! Conventions (URDF's): a joint's [`Origin`] is `Trans(xyz) * Rz(yaw) *
//! Ry(pitch) * Rx(roll)`; the axis defaults to `(1, 0, 0)` and is
//! normalized; a mimic joint's position is `multiplier * q + offset`
//! (defaults 1 and 0), with mimic chains resolved to the independent joint
//! (see [`Mimic`]); continuous joints get position limits `-inf..+inf`
//! (see [`Limits`]).
//!
//! ```
//! use tfa_codegen::urdf::{JointKind, Robot};
//!
//! let text = r#"
//!     <robot name="arm">
//!       <link name="base"/>
//!       <link name="hand"/>
//!       <joint name="shoulder" type="revolute">
//!         <parent link="base"/>
//!         <child link="hand"/>
//!         <origin xyz="0 0 0.5" rpy="0 0 0"/>
//!         <axis xyz="0 0 2"/>
//!         <limit lower="-1" upper="1" velocity="2" effort="10"/>
//!       </joint>
//!     </robot>"#;
//! let robot = Robot::from_urdf_str(text, "arm.urdf")?;
//! let shoulder = robot.joint("shoulder").ok_or("no shoulder")?;
//! assert_eq!(robot[shoulder].kind, JointKind::Revolute);
//! assert_eq!(robot[shoulder].axis, [0.0, 0.0, 1.0]);
//! assert_eq!(robot.actuated_joints(), &[shoulder]);
//! let hand = robot.link("hand").ok_or("no hand")?;
//! assert_eq!(robot.path_to_root(hand), vec![shoulder]);
//! assert_eq!(robot.root(), robot.link("base").ok_or("no base")?);
//!
//! // Errors name the file and the joint.
//! let bad = text.replace(r#"xyz="0 0 2""#, r#"xyz="0 0 0""#);
//! let err = Robot::from_urdf_str(&bad, "arm.urdf").err().ok_or("accepted")?;
//! assert_eq!(
//!     err.to_string(),
//!     "arm.urdf: joint `shoulder`: axis (0, 0, 0) has zero length (norm < 1e-12)"
//! );
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod bundled;
mod dh;
mod error;
mod load;
mod model;
mod nesting;
mod robot;
mod validate;

#[cfg(test)]
mod tests;

pub use bundled::{TEST_MIXED_URDF, UR10_URDF};
pub use dh::{DhParams, dh_urdf};
pub use error::UrdfError;
pub use load::{MAX_FILE_BYTES, MAX_NESTING_DEPTH, ReadError, read_file_limited};
pub use model::{Joint, JointIdx, JointKind, Limits, Link, LinkIdx, Mimic, Origin};
pub use robot::Robot;
pub use validate::IN_MEMORY_SOURCE;
