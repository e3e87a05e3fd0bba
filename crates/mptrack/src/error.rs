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
    /// The offending value, when it is one number: set by [`positive`], [`in_range`],
    /// [`non_negative`], [`finite`] and [`SettingsError::with_value`], and by
    /// [`SettingsError::new`] from a message that ends `got <number>` (the convention of
    /// every validation message).
    pub value: Option<f64>,
    /// The 1-based line of the scenario text that sets the field, when the error came from
    /// parsing one and the key is written there (a default value has no line).
    pub line: Option<usize>,
}

impl SettingsError {
    /// A new error for `field`; `value` is the number after the message's last `got `.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        let message = message.into();
        let value = message.rsplit_once("got ").and_then(|(_, rest)| {
            let token = rest.split([' ', ',', ')', ';']).next()?;
            token.parse::<f64>().ok()
        });
        Self {
            field: field.into(),
            message,
            value,
            line: None,
        }
    }

    /// The same error carrying the offending value.
    pub fn with_value(mut self, value: f64) -> Self {
        self.value = Some(value);
        self
    }
}

/// A malformed reference trajectory: which row (1-based, of the rows given) and which
/// quantity, when the fault has one.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceError {
    /// The 1-based row of the reference.
    pub row: Option<usize>,
    /// The quantity (`t`, a state name, `curvature`, ...).
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl ReferenceError {
    /// An error about the reference as a whole.
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            row: None,
            field: None,
            message: message.into(),
        }
    }

    /// An error about `field` in row `row` (1-based).
    pub fn at(row: usize, field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            row: Some(row),
            field: Some(field.into()),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ReferenceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.row {
            Some(row) => write!(f, "row {row}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for ReferenceError {}

/// The Hessian is not positive definite: the input `input` (a name of
/// [`crate::model::idx::INPUT_NAMES`]) at stage `stage` is not penalised enough.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{message}")]
pub struct ConvexityError {
    /// The setting to change (`optimizer.input_weight[i]`).
    pub field: String,
    /// The input's name.
    pub input: &'static str,
    /// The stage of the failing pivot (0-based).
    pub stage: usize,
    /// The failing Cholesky pivot.
    pub pivot: f64,
    /// The whole message, with the weights and the advice.
    pub message: String,
}

/// Errors of the library. New kinds may be added: a `match` on it needs a wildcard arm.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting is out of its domain (shown as the setting's own message, once).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// A reference trajectory is malformed.
    /// (Not the error's `source`: its message is already part of this one's.)
    #[error("reference: {0}")]
    Reference(ReferenceError),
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
    NotStrictlyConvex(ConvexityError),
}

impl From<ReferenceError> for Error {
    fn from(e: ReferenceError) -> Self {
        Error::Reference(e)
    }
}

impl Error {
    /// A [`Error::Reference`] about the reference as a whole.
    pub fn reference(message: impl Into<String>) -> Self {
        Self::Reference(ReferenceError::new(message))
    }
}

/// `Ok` if `value` is finite and `> 0`, else an error naming `field`.
#[doc(hidden)]
pub fn positive(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be a finite positive number, got {value}"),
        )
        .with_value(value))
    }
}

/// `Ok` if `lo <= value <= hi` (and finite), else an error naming `field` and the range.
/// The caps of bounded work (see docs/reliability.md) are checked with it.
#[doc(hidden)]
pub fn in_range(
    field: impl Into<String>,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<(), SettingsError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(
            SettingsError::new(field, format!("must be in [{lo}, {hi}], got {value}"))
                .with_value(value),
        )
    }
}

/// `Ok` if `value` is finite and `>= 0`, else an error naming `field`.
#[doc(hidden)]
pub fn non_negative(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(
            SettingsError::new(field, format!("must be finite and >= 0, got {value}"))
                .with_value(value),
        )
    }
}

/// `Ok` if `value` is finite, else an error naming `field`.
#[doc(hidden)]
pub fn finite(field: impl Into<String>, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SettingsError::new(field, format!("must be finite, got {value}")).with_value(value))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_errors_carry_the_offending_number() {
        let cases = [
            (
                SettingsError::new("a", "must be in [0, 1], got 2"),
                Some(2.0),
            ),
            (
                SettingsError::new("a", "must divide 0.1 s, got 0.03 s"),
                Some(0.03),
            ),
            (
                SettingsError::new("a", "must be [lo, hi], got [1.0, 0.0]"),
                None,
            ),
            (SettingsError::new("a", "must not be empty"), None),
            (positive("a", -1.0).unwrap_err(), Some(-1.0)),
        ];
        for (e, v) in cases {
            assert_eq!(e.value, v, "{e}");
        }
        assert!(finite("a", f64::NAN).unwrap_err().value.unwrap().is_nan());
    }
}
