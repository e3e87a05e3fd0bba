//! Clarabel backend (in progress).
