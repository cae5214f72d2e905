//! The workflow's settings: how the judging samples are chosen, and the
//! thresholds of the choice.

use super::super::library;

/// How the judging (held-out) samples are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValidationScheme {
    /// Windows around every input event (the default; see the module docs).
    Events,
    /// The last `fraction` of the run.
    Tail(f64),
}

/// Settings of the workflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Which samples judge the fits (default [`ValidationScheme::Events`]).
    pub validation: ValidationScheme,
    /// Effects to try (default: the whole library but the nuisances).
    pub candidates: Vec<&'static str>,
    /// Effects named at most, 1 to 3 (default 3).
    pub max_effects: usize,
    /// Fit the camera frame (`measurement_frame`) alongside every model
    /// (default false).
    pub register: bool,
    /// Worker threads (default 2). The result does not depend on it.
    pub threads: usize,
    /// Required ΔBIC (default 10).
    pub bic_threshold: f64,
    /// Required relative fall of the held-out mean square error (default 0.05).
    pub holdout_gain: f64,
    /// Difference of N ln(SSE/SSE₀) within which two sets of the same size
    /// explain the data equally (default 10).
    pub ambiguity: f64,
    /// Levenberg-Marquardt iterations per fit (default 8).
    pub max_iter: usize,
    /// Seconds after an input event counted as its transient (default 0.5).
    pub settle: f64,
    /// Sets fitted after the screening, per size: singles, pairs, triples
    /// (default [5, 4, 3]).
    pub shortlist: [usize; 3],
    /// Search the discovery dictionary (generated generalised-force terms,
    /// [`crate::discrepancy::dictionary`]) when no library set explains the
    /// run (default true).
    pub discover: bool,
    /// Set by the caller to stop the run: it ends with
    /// [`super::WorkflowError::Cancelled`] (default: never set).
    pub cancel: super::super::predict::Cancel,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            validation: ValidationScheme::Events,
            candidates: library::candidate_names(),
            max_effects: 3,
            register: false,
            threads: 2,
            bic_threshold: 10.0,
            holdout_gain: 0.05,
            ambiguity: 10.0,
            max_iter: 8,
            settle: 0.5,
            shortlist: [5, 4, 3],
            discover: true,
            cancel: Default::default(),
        }
    }
}
