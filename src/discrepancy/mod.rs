//! The discrepancy workflow (`docs/discrepancy.md`): given what was
//! commanded (a scenario) and what was measured (a CSV of guider positions),
//! find where and how the simulation is wrong, name the missing effect from a
//! library of model extensions ([`crate::sim::effects`]), add it, and show the
//! gap shrink.
//!
//! Code map:
//! - [`measured`]: the measured-run CSV format (reader, writer, errors with
//!   line and column);
//! - [`predict`]: the simulation sampled at the measured times;
//! - [`synth`]: measured-like data from a truth model with a hidden effect;
//! - [`library`]: the named effects and their parameters, bounds, start values;
//! - [`dictionary`]: the discovery's generated terms (places and forms that
//!   no library effect names), their parameters and physical readings;
//! - [`fit`]: Levenberg-Marquardt on a few parameters, with confidence intervals;
//! - [`analysis`]: gaps, localisation (guiders, axes, phases), whiteness,
//!   lagged correlations;
//! - [`blocks`]: where and when on every channel: the blocks between input
//!   events and the onset of the disagreement;
//! - [`workflow`]: the whole workflow (fit every candidate, choose with
//!   safeguards, a second round when the residual stays structured);
//! - [`report`] and [`plot`]: Markdown, `summary.json`, PNG plots, the augmented
//!   scenario file, and the runs as plain data ([`report::ReportRuns`]);
//! - [`stiffness`]: the paper's §6.2 identification (eq 38);
//! - [`matrix`]: the hidden-effect matrix (cases, scoring, tallies) that
//!   `cargo bench --bench discrepancy` and the Python package run;
//! - [`cli`]: the `discrepancy`, `synth` and `identify-stiffness` subcommands.
//!
//! The core computes and does not print; the progress bar is a callback.

pub mod analysis;
pub mod blocks;
pub mod cli;
pub mod dictionary;
pub mod fit;
pub mod library;
pub mod matrix;
pub mod measured;
pub mod memory;
pub mod plot;
pub mod predict;
pub mod quantised;
pub mod report;
pub mod stiffness;
pub mod synth;
pub mod workflow;

pub use measured::{Channel, Measured, MeasuredError, Quantity};
pub use workflow::{Options, Outcome, run_workflow};
