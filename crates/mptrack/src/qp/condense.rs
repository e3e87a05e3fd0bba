//! Condensing (in progress).
