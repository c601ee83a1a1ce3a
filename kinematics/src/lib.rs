//! # zenarm-kinematics
//!
//! The kinematics library of zenarm: spatial math, robot models, forward
//! kinematics and Jacobians for serial arms, written after the thesis
//! *Design, Implementation and Construction of a Controller for a 6-DOF Serial
//! Robot* (Kollment, 2014) and corrected where its printed formulas are wrong.
//!
//! Pure math: no I/O beyond parsing text handed in, no threads, no network.
//! Units are SI throughout: metres, radians, seconds.
//!
//! # Layout
//! | module | what |
//! |---|---|
//! | [`rotation`] | R_x/R_y/R_z, Euler ZYX/ZYZ, roll-pitch-yaw, axis-angle, quaternions (thesis 1.1) |
//! | [`transform`] | homogeneous transforms in both layouts, fast inverse, composition (thesis 1.2) |
//! | [`screw`] | twists, exp/log on SE(3), Plücker lines, screw parameters (thesis 1.3) |
//! | [`model`] | robot models: DH, modified DH, POE; TOML and URDF loading; presets (thesis 2) |
//! | [`fk`] | forward kinematics: flange, TCP, link frames (thesis 3) |
//! | [`jacobian`] | space, body and geometric Jacobians, manipulability |
//! | [`ik`] | inverse kinematics: the solver trait, closed-form and iterative solvers (thesis 4, 8) |
//! | [`structure`] | detection of the articulated-arm-with-spherical-wrist class |
//! | [`singularity`] | wrist / elbow / shoulder singularities with distances |
//! | [`registration`] | the tool by pivoting, a frame from matched points (Kabsch, Horn), a user frame from three points |
//! | [`workspace`] | the theoretical workspace of thesis fig. 8.1 |
//! | [`error`] | the error type |
//!
//! # Example
//! ```
//! use approx::assert_relative_eq;
//! use zenarm_kinematics::model::presets;
//! let rx60 = presets::rx60();
//! let q = [0.1, -0.4, 1.2, 0.3, 0.7, -0.2];
//! let flange = rx60.fk(&q).unwrap();
//! let j = rx60.jacobian_geometric(&q).unwrap();
//! assert_eq!(j.ncols(), 6);
//! assert!(flange.translation.vector.norm() < 1.0);
//! ```

mod atan;
pub mod error;
pub mod fk;
pub mod ik;
pub mod jacobian;
pub mod model;
pub mod registration;
pub mod rotation;
pub mod screw;
pub mod singularity;
pub mod structure;
pub mod transform;
pub mod workspace;

pub use error::{KinematicsError, Result};
pub use model::RobotModel;
pub use transform::Pose;
