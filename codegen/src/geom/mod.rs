//! Vectors, rotations and frames over scalar nodes (the geometric layer of
//! eTaSL and KDL, on the expression DAG).
//!
//! [`Vector3`], [`Rotation`] and [`Frame`] are plain `Copy` structs of
//! [`Id`](crate::expr::Id)s; every operation takes the
//! [`Graph`](crate::expr::Graph) explicitly and adds hash-consed, folded
//! nodes to it, so building with constant zeros and ones (identity
//! rotations, elementary axes, URDF origins) costs nothing, and the same
//! subexpression built twice is one node.
//!
//! Conventions are KDL's and URDF's: rotations are row-major matrices whose
//! columns are the axes of the rotated frame; `a_T_b.compose(g, &b_T_c)` is
//! `a_T_c`; roll-pitch-yaw is `Rz(yaw) Ry(pitch) Rx(roll)`.
//! [`Rotation::rotation_vector`] is the logarithm map (accurate to about
//! `1e-15` and with finite derivatives at every angle, including the
//! identity and half turns), [`Rotation::from_rotation_vector`] its
//! inverse.
//!
//! # Example
//!
//! A revolute joint about z, 0.5 m above the base, with a tool point 1 m
//! along the link's x axis:
//!
//! ```
//! use tfa_codegen::expr::{Graph, SymbolKind};
//! use tfa_codegen::geom::{Frame, Rotation, Vector3};
//! use tfa_codegen::tape::Tape;
//!
//! let mut g = Graph::new();
//! let q = g.symbol("q", SymbolKind::Joint, None).unwrap();
//! let qn = g.sym(q);
//!
//! let base_t_joint = Frame::from_origin(&mut g, [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]);
//! let rz = Rotation::rot_z(&mut g, qn);
//! let joint = Frame::from_rotation(&mut g, rz);
//! let base_t_link = base_t_joint.compose(&mut g, &joint);
//! let tool = Vector3::constant(&mut g, [1.0, 0.0, 0.0]);
//! let p = base_t_link.apply_point(&mut g, &tool);
//! // The constant origin folded away: z is the constant 0.5.
//! assert_eq!(g.as_const(p.z()), Some(0.5));
//!
//! let mut tape = Tape::compile(&g, &p.0);
//! let mut values = vec![0.0; g.symbols().len()];
//! values[q.index()] = std::f64::consts::FRAC_PI_2;
//! let mut out = [0.0; 3];
//! tape.eval(&values, &mut out).unwrap();
//! assert!(out[0].abs() < 1e-15 && (out[1] - 1.0).abs() < 1e-15 && out[2] == 0.5);
//! ```

mod frame;
mod rotation;
mod rotvec;
pub(crate) mod twist;
mod vector;

pub use frame::Frame;
pub use rotation::Rotation;
pub use vector::Vector3;

#[cfg(test)]
mod tests;
