//! The errors of the model: invalid parameters and failed steps. A leaf of
//! `src/sim`: it imports only the integrators' own error.

use super::integrate;

/// Invalid parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid parameter `{key}` = {value}: expected {expected}")]
pub struct ParamError {
    /// The file key of the parameter (e.g. `robot.guider_mass`).
    pub key: String,
    /// The offending value, as text.
    pub value: String,
    /// What was expected.
    pub expected: String,
}

/// Failures of a simulation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A quantity became NaN or infinite.
    #[error("non-finite {quantity} of guider {guider} at t = {t:.6} s")]
    NonFinite {
        t: f64,
        guider: usize,
        quantity: &'static str,
    },
    /// The state left the physically meaningful range (the integration blew up).
    #[error(
        "state diverged at t = {t:.6} s: {quantity} of guider {guider} = {value:.6e} ({limit})"
    )]
    Diverged {
        t: f64,
        guider: usize,
        quantity: &'static str,
        value: f64,
        limit: &'static str,
    },
    /// The static equilibrium's Newton step could not be solved: the
    /// Jacobian is singular (a direction without stiffness at this pose).
    #[error(
        "static equilibrium: singular Jacobian at Newton iteration {iteration} (residual {residual:.3e}); the pose or the loads leave a direction without stiffness"
    )]
    EquilibriumSingular { iteration: usize, residual: f64 },
    /// The static equilibrium's matrix-free Newton step ([`StaticSolver::Krylov`])
    /// could not reduce the linear residual.
    #[error(
        "static equilibrium: the linear solve of Newton iteration {iteration} (GMRES, {products} Jacobian-vector products) left {relative:.3e} of its residual (static residual {residual:.3e}); the pose or the loads leave a direction without stiffness"
    )]
    EquilibriumKrylov {
        iteration: usize,
        residual: f64,
        products: usize,
        relative: f64,
    },
    /// The static equilibrium solve did not converge.
    #[error(
        "static equilibrium did not converge after {iterations} Newton iterations (residual {residual:.3e})"
    )]
    Equilibrium { iterations: usize, residual: f64 },
    /// The static equilibrium converged to a pose outside the physical range
    /// (the loads need more than the chambers can carry).
    #[error(
        "static equilibrium has no physical solution: {quantity} of guider {guider} would be {value:.6e} ({limit}); the loads (or gravity on this many guiders) are more than the chambers carry"
    )]
    EquilibriumUnphysical {
        guider: usize,
        quantity: &'static str,
        value: f64,
        limit: &'static str,
    },
    /// The adaptive solver failed.
    #[error(transparent)]
    Adaptive(#[from] integrate::AdaptiveError),
    /// Inputs that do not fit the model.
    #[error("bad input: {0}")]
    Input(String),
    /// The caller asked the run to stop (a [`crate::discrepancy::predict::Cancel`]).
    #[error("cancelled")]
    Cancelled,
}
