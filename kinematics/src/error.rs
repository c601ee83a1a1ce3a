//! The one error type of the kinematics library.

use thiserror::Error;

/// Everything that can go wrong in the kinematics library.
///
/// Every variant carries enough context to say *what* was wrong and *where*;
/// none of the library's functions panics on bad input.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// A numeric input was NaN or infinite.
    #[error("{what} is not finite (NaN or infinite)")]
    NotFinite {
        /// Which input was not finite.
        what: &'static str,
    },
    /// A 3×3 matrix that should be a rotation is not orthonormal or not right-handed.
    #[error("matrix is not a rotation: max |R·Rᵀ − I| = {orthogonality_error:.3e}, det R = {determinant:.6}")]
    NotARotation {
        /// Largest entry of |R·Rᵀ − I|.
        orthogonality_error: f64,
        /// The determinant (a rotation has +1).
        determinant: f64,
    },
    /// A 4×4 matrix does not have the structure of a homogeneous transform.
    #[error("matrix is not a homogeneous transform: {reason}")]
    NotATransform {
        /// What part of the structure is wrong.
        reason: &'static str,
    },
    /// A quaternion that should have unit norm does not.
    #[error("quaternion is not a unit quaternion: norm = {norm}")]
    NotUnitQuaternion {
        /// The norm that was found.
        norm: f64,
    },
    /// A direction vector has (nearly) zero length.
    #[error("{what} has zero length")]
    ZeroVector {
        /// Which vector.
        what: &'static str,
    },
    /// The number of joint values does not match the model.
    #[error("expected {expected} joint values, got {got}")]
    JointCount {
        /// Joints in the model.
        expected: usize,
        /// Values supplied.
        got: usize,
    },
    /// A robot model is inconsistent; `field` names the offending entry.
    #[error("invalid robot model: `{field}`: {message}")]
    InvalidModel {
        /// Path of the offending field, e.g. `joints[2].min_deg`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A model file (TOML) could not be parsed; the message names the field and position.
    #[error("model file: {message}")]
    ModelFile {
        /// The parser's message, which names the field, line and column.
        message: String,
    },
    /// A URDF document could not be read or does not describe a serial chain.
    #[error("URDF: {message}")]
    Urdf {
        /// What is wrong.
        message: String,
    },
    /// Measurements that cannot register a tool or a frame (too few, degenerate, not finite).
    #[error("registration: {message}")]
    Registration {
        /// What is wrong with the measurements, and what would do.
        message: String,
    },
    /// The model does not have the structure an algorithm needs
    /// (for example a spherical wrist).
    #[error("model structure: {message}")]
    Structure {
        /// What structure is missing.
        message: String,
    },
}

/// Result type of the kinematics library.
pub type Result<T> = std::result::Result<T, KinematicsError>;

/// Checks that every value is finite.
pub(crate) fn ensure_finite(values: &[f64], what: &'static str) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(KinematicsError::NotFinite { what }) }
}
