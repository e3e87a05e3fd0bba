//! Failures of a call and how they reach the caller's [`MptrackError`].

use std::any::Any;
use std::borrow::Cow;
use std::ffi::c_char;

use mptrack::error::Error;

use crate::{
    MPTRACK_ERR_NULL, MPTRACK_ERR_PANIC, MPTRACK_ERR_POISONED, MPTRACK_ERR_REFERENCE,
    MPTRACK_ERR_SETTINGS, MptrackError, MptrackStatus,
};

/// Why a call failed: the code and the contents of [`MptrackError`]. The static messages
/// of NULL pointers allocate nothing (the step may fail this way).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Failure {
    pub code: MptrackStatus,
    pub field: Cow<'static, str>,
    pub line: u32,
    pub row: usize,
    pub message: Cow<'static, str>,
}

impl Failure {
    /// A failure with `code` about `field`.
    pub fn new(
        code: MptrackStatus,
        field: impl Into<Cow<'static, str>>,
        message: impl Into<Cow<'static, str>>,
    ) -> Self {
        Self {
            code,
            field: field.into(),
            line: 0,
            row: 0,
            message: message.into(),
        }
    }

    /// A settings failure about `field`, set on `line` of the text (0: unknown).
    pub fn settings(
        field: impl Into<Cow<'static, str>>,
        line: u32,
        message: impl Into<Cow<'static, str>>,
    ) -> Self {
        Self {
            line,
            ..Self::new(MPTRACK_ERR_SETTINGS, field, message)
        }
    }

    /// The argument `name` was NULL or misaligned.
    pub fn null(name: &'static str) -> Self {
        let message = match name {
            "ctl" => "ctl: is NULL or misaligned",
            "out" => "out: is NULL or misaligned",
            "state" => "state: is NULL or misaligned",
            "x_est" => "x_est: is NULL or misaligned",
            "rows" => "rows: is NULL or misaligned (and n_rows > 0)",
            "toml" => "toml: is NULL or misaligned (and toml_len > 0)",
            "previous_inputs" => "previous_inputs: is NULL or misaligned (and n_previous > 0)",
            "has_error" => "has_error: is NULL or misaligned",
            "dt" => "dt: is misaligned",
            "optimizer_dt" => "optimizer_dt: is misaligned",
            _ => "a pointer argument is NULL or misaligned",
        };
        Self::new(MPTRACK_ERR_NULL, name, message)
    }

    /// The controller was poisoned by an earlier panic.
    pub fn poisoned() -> Self {
        Self::new(
            MPTRACK_ERR_POISONED,
            "ctl",
            "ctl: an earlier call panicked; the controller can only be freed",
        )
    }

    /// A panic, with its message when it has one.
    pub fn panic(payload: &(dyn Any + Send)) -> Self {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".to_string());
        Self::new(
            MPTRACK_ERR_PANIC,
            "",
            format!("mptrack panicked (a bug; please report it): {what}"),
        )
    }

    /// The same failure with the line of its field in the TOML `text`, when it is a
    /// settings failure whose field is written there.
    pub fn with_line_from(mut self, text: &[u8]) -> Self {
        if self.code == MPTRACK_ERR_SETTINGS && self.line == 0 && !self.field.is_empty() {
            self.line = crate::config::line_of(text, &self.field);
        }
        self
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        let message = e.to_string();
        match e {
            Error::Settings(s) => Self {
                line: s.line.map_or(0, line_u32),
                ..Self::new(MPTRACK_ERR_SETTINGS, s.field, message)
            },
            Error::NotStrictlyConvex(c) => Self::new(MPTRACK_ERR_SETTINGS, c.field, message),
            Error::Reference(r) => Self {
                row: r.row.unwrap_or(0),
                ..Self::new(MPTRACK_ERR_REFERENCE, r.field.unwrap_or_default(), message)
            },
            Error::ReferenceTooShort { .. } => Self::new(MPTRACK_ERR_REFERENCE, "", message),
            // A kind newer than this API (`Error` is non-exhaustive): bad input all the same.
            _ => Self::new(MPTRACK_ERR_SETTINGS, "", message),
        }
    }
}

/// A line number as the `u32` of [`MptrackError::line`] (saturating).
pub(crate) fn line_u32(line: usize) -> u32 {
    u32::try_from(line).unwrap_or(u32::MAX)
}

/// Copies `s` into `dst` as a NUL-terminated string, truncated at a UTF-8 character
/// boundary to fit.
fn copy_c_string(dst: &mut [c_char], s: &str) {
    let Some(room) = dst.len().checked_sub(1) else {
        return;
    };
    let mut n = s.len().min(room);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    for (d, b) in dst.iter_mut().zip(&s.as_bytes()[..n]) {
        *d = *b as c_char;
    }
    dst[n] = 0;
}

/// Writes `failure` to `err` (nothing when `err` is NULL or misaligned). Allocates nothing.
///
/// # Safety
/// A non-NULL `err` points to writable memory for one [`MptrackError`].
pub(crate) unsafe fn write_error(err: *mut MptrackError, failure: &Failure) {
    if err.is_null() || !err.is_aligned() {
        return;
    }
    let mut e = MptrackError {
        code: failure.code,
        line: failure.line,
        row: failure.row,
        field: [0; crate::MPTRACK_ERROR_FIELD_CAPACITY],
        message: [0; crate::MPTRACK_ERROR_MESSAGE_CAPACITY],
    };
    copy_c_string(&mut e.field, &failure.field);
    copy_c_string(&mut e.message, &failure.message);
    // SAFETY: non-NULL and aligned, and writable by the caller's contract; `write` does not
    // read the (possibly uninitialised) old value.
    unsafe { err.write(e) };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_message_is_cut_at_a_character_boundary_and_terminated() {
        let mut dst = [1 as c_char; 6];
        // "aéé": 1 + 2 + 2 bytes; with 5 bytes of room the second é fits, not a third.
        copy_c_string(&mut dst, "aééé");
        let bytes: Vec<u8> = dst.iter().map(|&c| c as u8).collect();
        assert_eq!(&bytes[..6], "aéé\0".as_bytes());
        let mut dst = [1 as c_char; 4];
        copy_c_string(&mut dst, "aé€");
        let bytes: Vec<u8> = dst.iter().map(|&c| c as u8).collect();
        assert_eq!(&bytes[..4], "aé\0".as_bytes());
    }
}
