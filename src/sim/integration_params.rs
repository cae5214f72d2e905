//! How a model is integrated in time: the step, the integrator and the
//! adaptive tolerances, apart from the physical parameters
//! ([`super::params::RobotParams`]) the model is compiled from.

use super::params::{IntegratorKind, SimSettings};

/// The integration parameters a [`crate::sim::Model`] is compiled with and
/// [`crate::sim::step`](fn@crate::sim::step) uses. Plain data; [`Default`] gives the values below.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegrationParameters {
    /// Step of the fixed-step integrators (ROS2, ROS2x, ROS23, ROS34PW2,
    /// RK4), or the interval between the outputs of DOPRI5, s (default
    /// 0.001). A model accepts (0, 0.1].
    pub dt: f64,
    /// The integrator (default [`IntegratorKind::Auto`]). A compiled model
    /// holds the integrator `Auto` stands for with its formulation
    /// ([`IntegratorKind::resolve`]), never `Auto` itself.
    pub integrator: IntegratorKind,
    /// Relative tolerance of DOPRI5's error control, dimensionless (default
    /// 1e-8; the fixed-step integrators ignore it).
    pub rtol: f64,
    /// Absolute tolerance of DOPRI5's error control, in the state's units
    /// (rad, m, rad/s, m/s) (default 1e-10; the fixed-step integrators ignore
    /// it).
    pub atol: f64,
}

impl Default for IntegrationParameters {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            integrator: IntegratorKind::Auto,
            rtol: 1e-8,
            atol: 1e-10,
        }
    }
}

impl From<&SimSettings> for IntegrationParameters {
    /// The `[sim]` table's integration keys (its duration and initial
    /// condition belong to a run, not to the model).
    fn from(s: &SimSettings) -> Self {
        Self {
            dt: s.dt,
            integrator: s.integrator,
            rtol: s.rtol,
            atol: s.atol,
        }
    }
}

impl IntegrationParameters {
    /// Settings of a run with these parameters and the other keys at their
    /// defaults (what a model validates its integration parameters as).
    pub fn settings(&self) -> SimSettings {
        SimSettings {
            dt: self.dt,
            integrator: self.integrator,
            rtol: self.rtol,
            atol: self.atol,
            ..SimSettings::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `[sim]` table's defaults are these parameters' defaults
    /// (reference: the two `Default` impls; exact).
    #[test]
    fn defaults_agree_with_the_sim_settings() {
        let d = IntegrationParameters::default();
        assert_eq!(IntegrationParameters::from(&SimSettings::default()), d);
        assert_eq!(IntegrationParameters::from(&d.settings()), d);
    }
}
