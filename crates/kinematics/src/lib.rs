//! motiongen-kinematics: rotations, Cardan and reciprocal residuals, serial (DH/MDH/URDF) and
//! 6-UPS hexapod models, the constraints Φ/Ψ with their derivatives, and the criteria (condition
//! number, joint-limit potentials).
//!
//! Everything here is a pure function on fixed-size nalgebra types: no I/O, no allocation, no
//! panics in the numeric code. Units are SI (m, rad, s) throughout. The loaders ([`config`] for
//! robot TOML files, [`urdf`] for URDF chains) are the exceptions: cold start-up code that
//! allocates and reads one file each.

pub mod ball;
pub mod config;
pub mod criteria;
pub mod hexapod;
pub mod pointing;
pub mod rotation;
pub mod serial;
pub mod urdf;

/// Why a kinematic evaluation failed. Small, `Copy`, with a stable numeric code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum KinError {
    /// An input was NaN or infinite.
    NonFinite = 1,
    /// φy within the gimbal-lock margin of ±90° (Cardan angles undefined).
    GimbalLock = 2,
    /// A leg of zero length (platform point on a base point).
    DegenerateLeg = 3,
    /// A leg chain (or serial chain) is singular: its joint axes are aligned (type I).
    LegSingular = 4,
    /// A matrix that had to be inverted is singular.
    Singular = 5,
    /// An iteration did not converge within its cap.
    NoConvergence = 6,
}

impl KinError {
    /// Stable numeric code (travels in status messages).
    pub const fn code(self) -> u16 {
        self as u16
    }
    /// One-line description.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::NonFinite => "input not finite",
            Self::GimbalLock => "Cardan gimbal lock (phi_y near +-90 deg)",
            Self::DegenerateLeg => "degenerate leg (zero length)",
            Self::LegSingular => "leg chain singular (type-I singularity)",
            Self::Singular => "singular matrix",
            Self::NoConvergence => "iteration did not converge",
        }
    }
}

impl core::fmt::Display for KinError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.describe())
    }
}

impl std::error::Error for KinError {}
