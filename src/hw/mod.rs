//! Hardware mode (issue 6).
