//! How a model is integrated in time: the step, the integrator and the
//! adaptive tolerances ([`IntegrationParameters`]), apart from the physical
//! parameters ([`super::params::RobotParams`]) the model is compiled from;
//! and a scenario's `[sim]` table ([`SimSettings`]), which holds them with
//! the length and start of a run.

use super::params::{InitialCondition, IntegratorKind};
use serde::{Deserialize, Serialize};

/// The integration parameters a [`crate::sim::Model`] is compiled with and
/// [`crate::sim::step`](fn@crate::sim::step) uses. Plain data; [`Default`] gives the values below.
/// A scenario's `[sim]` table writes them as its keys `dt`, `integrator`,
/// `rtol` and `atol` ([`SimSettings::integration`]).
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

impl IntegrationParameters {
    /// Settings of a run with these parameters and the other keys at their
    /// defaults (what a model validates its integration parameters as).
    pub fn settings(&self) -> SimSettings {
        SimSettings {
            integration: *self,
            ..SimSettings::default()
        }
    }
}

/// The `[sim]` table of a scenario: the integration parameters a model is
/// compiled with and the length and start of a run. In the file it is one
/// flat table, `dt`, `duration`, `integrator`, `rtol`, `atol`, `initial`, in
/// that order; each key's unit and default is documented where its field
/// lives.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "SimTable", into = "SimTable")]
pub struct SimSettings {
    /// The keys `dt`, `integrator`, `rtol`, `atol` (defaults:
    /// [`IntegrationParameters::default`]).
    pub integration: IntegrationParameters,
    /// Length of a scripted run, s (default 15).
    pub duration: f64,
    /// Initial condition (default `gravity`).
    pub initial: InitialCondition,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            integration: IntegrationParameters::default(),
            duration: 15.0,
            initial: InitialCondition::Gravity,
        }
    }
}

/// The `[sim]` table as the file writes it, for serde only: one flat table
/// whose keys keep the order and the messages of a plain derived struct
/// (`#[serde(flatten)]` of [`IntegrationParameters`] would move `duration`
/// after `atol` when written, and serde's message for an unknown key of a
/// struct with a flattened field is "unknown field `x`", without the list
/// of the known keys that a plain struct gives). Its name in serde's messages
/// is `SimSettings`, the public type's name. Its defaults are
/// [`SimSettings::default`]'s; the two conversions name every field, so a
/// field added to one side and not the other does not compile.
#[derive(Serialize, Deserialize)]
#[serde(
    rename = "SimSettings",
    expecting = "struct SimSettings",
    deny_unknown_fields,
    default
)]
struct SimTable {
    dt: f64,
    duration: f64,
    integrator: IntegratorKind,
    rtol: f64,
    atol: f64,
    initial: InitialCondition,
}

impl Default for SimTable {
    fn default() -> Self {
        SimSettings::default().into()
    }
}

impl From<SimSettings> for SimTable {
    fn from(s: SimSettings) -> Self {
        let SimSettings {
            integration:
                IntegrationParameters {
                    dt,
                    integrator,
                    rtol,
                    atol,
                },
            duration,
            initial,
        } = s;
        Self {
            dt,
            duration,
            integrator,
            rtol,
            atol,
            initial,
        }
    }
}

impl From<SimTable> for SimSettings {
    fn from(t: SimTable) -> Self {
        let SimTable {
            dt,
            duration,
            integrator,
            rtol,
            atol,
            initial,
        } = t;
        Self {
            integration: IntegrationParameters {
                dt,
                integrator,
                rtol,
                atol,
            },
            duration,
            initial,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `[sim]` table of the defaults, written: one flat table, keys in
    /// the file's order, values the defaults (reference: the text below,
    /// exact).
    #[test]
    fn the_sim_table_is_written_flat_in_its_order() {
        let text = toml::to_string(&SimSettings::default()).unwrap();
        assert_eq!(
            text,
            "dt = 0.001\nduration = 15.0\nintegrator = \"auto\"\nrtol = 0.00000001\natol = 0.0000000001\ninitial = \"gravity\"\n"
        );
    }

    /// Keys left out take the defaults; keys given land in their fields
    /// (reference: the values written; exact).
    #[test]
    fn the_sim_table_reads_into_the_integration_parameters() {
        let empty: SimSettings = toml::from_str("").unwrap();
        assert_eq!(empty, SimSettings::default());
        assert_eq!(empty.integration, IntegrationParameters::default());
        let s: SimSettings =
            toml::from_str("dt = 0.002\nintegrator = \"ros2\"\natol = 1e-9\nduration = 3.0")
                .unwrap();
        assert_eq!(
            s.integration,
            IntegrationParameters {
                dt: 0.002,
                integrator: IntegratorKind::Ros2,
                rtol: 1e-8,
                atol: 1e-9,
            }
        );
        assert_eq!(s.duration, 3.0);
        assert_eq!(s.initial, InitialCondition::Gravity);
        assert_eq!(s.integration.settings().integration, s.integration);
    }

    /// An unknown key is refused with serde's message for a plain struct:
    /// the key and the list of the table's keys.
    #[test]
    fn an_unknown_sim_key_names_the_known_ones() {
        let e = toml::from_str::<SimSettings>("dtt = 0.002").unwrap_err();
        assert!(
            e.message().contains(
                "unknown field `dtt`, expected one of `dt`, `duration`, `integrator`, `rtol`, `atol`, `initial`"
            ),
            "{e}"
        );
        let e = toml::from_str::<std::collections::BTreeMap<String, SimSettings>>("sim = 5")
            .unwrap_err();
        assert!(e.message().contains("expected struct SimSettings"), "{e}");
    }
}
