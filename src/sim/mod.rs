//! The dynamic model of the SRC-Bot (paper eqs 1-38, read as `docs/model.md`
//! says), stepped at a fixed dt, deterministic.
//!
//! Shape: an immutable, validated [`Model`], a plain-data [`State`], per-step
//! [`Inputs`], and one entry point [`step`](fn@step)`(&Model, &mut State, &Inputs,
//! &mut Workspace)`. Scratch memory ([`Workspace`]) is not part of the state.
//! This module knows nothing of rendering, UI or files other than its own
//! scenario format.
//!
//! Units: SI throughout (m, kg, N, s, rad).

// Numeric kernels index several arrays with one loop variable (row i of a
// matrix, coordinate k of a segment); iterator chains would hide the maths.
#![allow(clippy::needless_range_loop)]

pub mod effects;
pub mod error;
pub mod integrate;
pub mod integration_params;
pub mod inverse;
pub mod kinematics;
pub mod krylov;
pub mod math;
pub mod model;
pub mod multibody;
pub mod observe;
pub mod paper;
pub mod params;
pub mod robot;
pub mod run;
pub mod runner;
pub mod scenario;
pub mod solve;
pub mod state;
pub mod statics;
pub mod step;
pub mod terms;
pub mod validate;

pub use effects::{Effects, InputShaper};
pub use integration_params::{IntegrationParameters, SimSettings};
pub use model::{
    Energy, ExternalForce, ExternalMoment, Inputs, Model, Observation, ParamError, Pose,
    SegmentObs, SimError, State, Workspace,
};
pub use params::{Formulation, InitialCondition, IntegratorKind, RobotParams};
pub use runner::{Runner, Sampler, ScenarioRun};
pub use scenario::{Scenario, ScenarioError};
pub use statics::StaticSolver;
pub use step::step;
