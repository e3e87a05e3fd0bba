//! Errors of the world's file formats: a scenario (TOML), a reference (CSV) or a CommonRoad
//! scenario (XML) that could not be parsed, beside the controller's own [`mptrack::Error`]
//! (settings out of their domain, a malformed reference), which the controller crate keeps
//! free of file formats.

use thiserror::Error;

/// A text that could not be parsed: its format, and where in it the fault is.
/// `Display` is the message alone (it already says the line, as the format's parser words
/// it); the fields are for programs.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{message}")]
pub struct ParseError {
    /// `"toml"`, `"csv"` or `"xml"`.
    pub format: &'static str,
    /// The 1-based line of the text.
    pub line: Option<usize>,
    /// The 1-based column (in characters) of the text.
    pub column: Option<usize>,
    /// The key or column the fault is in (a dotted path for TOML, a column name for CSV,
    /// an element or attribute for XML).
    pub field: Option<String>,
    /// The offending text.
    pub value: Option<String>,
    /// The whole message.
    pub message: String,
}

impl ParseError {
    /// An error with a message and no position.
    pub fn new(format: &'static str, message: impl Into<String>) -> Self {
        Self {
            format,
            line: None,
            column: None,
            field: None,
            value: None,
            message: message.into(),
        }
    }

    /// The same error at `line` (1-based).
    pub fn at_line(mut self, line: usize) -> Self {
        self.line = Some(line);
        self
    }

    /// The same error in `field`, with the offending text `value`.
    pub fn in_field(mut self, field: impl Into<String>, value: Option<String>) -> Self {
        self.field = Some(field.into());
        self.value = value;
        self
    }
}

/// What reading a scenario or a reference text can fail with. `Display` is the inner
/// error's message, unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// The controller's error: a setting out of its domain, a malformed reference.
    #[error(transparent)]
    Controller(#[from] mptrack::Error),
    /// The text could not be parsed.
    #[error(transparent)]
    Parse(#[from] ParseError),
}

impl From<mptrack::SettingsError> for Error {
    fn from(e: mptrack::SettingsError) -> Self {
        Error::Controller(e.into())
    }
}

impl From<mptrack::ReferenceError> for Error {
    fn from(e: mptrack::ReferenceError) -> Self {
        Error::Controller(e.into())
    }
}
