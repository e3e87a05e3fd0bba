//! Error types. `Err` is for misuse and bad input; a solver that fails at run time reports
//! a status instead (see [`crate::qp::SolveStatus`]).

use thiserror::Error;

/// A setting or input value that is out of its domain. `field` is the dotted path of the
/// offending value as it is spelled in a scenario file (for example `optimizer.beta`).
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {message}")]
pub struct SettingsError {
    /// Dotted path of the offending field.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl SettingsError {
    /// A new error for `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Errors of the library.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A setting is out of its domain (shown as the setting's own message, once).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// A reference trajectory is malformed.
    #[error("reference: {0}")]
    Reference(String),
    /// The reference does not cover the window `[needed_start, needed_end]` \[s\] of a
    /// horizon: it covers `[start, end]`.
    #[error(
        "reference: covers [{start:.3}, {end:.3}] s but the horizon needs [{needed_start:.3}, {needed_end:.3}] s"
    )]
    ReferenceTooShort {
        /// First time of the reference \[s\].
        start: f64,
        /// Last time of the reference \[s\].
        end: f64,
        /// First time the horizon needs \[s\].
        needed_start: f64,
        /// Last time the horizon needs \[s\].
        needed_end: f64,
    },
    /// The QP Hessian is not positive definite: the weights do not make the problem strictly
    /// convex (Proposition 1 needs `H = R0 + sum E^i' R_i E^i + B' Q B` positive definite).
    #[error("the QP is not strictly convex: {0}")]
    NotStrictlyConvex(String),
    /// A scenario or data text could not be parsed.
    #[error("{0}")]
    Parse(String),
}

/// `Ok` if `value` is finite and `> 0`, else an error naming `field`.
pub fn positive(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be a finite positive number, got {value}"),
        ))
    }
}

/// `Ok` if `lo <= value <= hi` (and finite), else an error naming `field` and the range.
/// The caps of bounded work (see docs/reliability.md) are checked with it.
pub fn in_range(
    field: impl Into<String>,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<(), SettingsError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be in [{lo}, {hi}], got {value}"),
        ))
    }
}

/// `Ok` if `value` is finite and `>= 0`, else an error naming `field`.
pub fn non_negative(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be finite and >= 0, got {value}"),
        ))
    }
}

/// `Ok` if `value` is finite, else an error naming `field`.
pub fn finite(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be finite, got {value}"),
        ))
    }
}
