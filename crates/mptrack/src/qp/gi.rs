//! Goldfarb-Idnani dual active-set solver (in progress).
