//! The library of named, parameterised model extensions the workflow fits.
//! Each maps onto keys of the `[effects]` table ([`crate::sim::Effects`]).

use crate::sim::{Effects, RobotParams};

/// One fitted parameter of an effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamSpec {
    /// Name in reports (`coulomb_friction`, `stiffness_scale[0]`, ...).
    pub name: &'static str,
    /// Unit, for reports.
    pub unit: &'static str,
    /// The value that switches the effect off.
    pub off: f64,
    /// Typical size: the finite-difference step is 1% of it.
    pub scale: f64,
    /// Values the fit may start from (the best of them is taken).
    pub starts: &'static [f64],
}

/// What exposes an effect in the residual (for the report's plot).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exposure {
    /// The nominal speed of the observed guider along the residual's axis.
    Velocity,
    /// The nominal displacement of the observed guider from its start.
    Displacement,
    /// The total commanded cable force.
    Force,
}

/// An effect of the library.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffectSpec {
    /// The name used in files and reports (= its `[effects]` key).
    pub name: &'static str,
    pub params: &'static [ParamSpec],
    /// One sentence for the report.
    pub words: &'static str,
    pub exposure: Exposure,
}

const fn p(
    name: &'static str,
    unit: &'static str,
    off: f64,
    scale: f64,
    starts: &'static [f64],
) -> ParamSpec {
    ParamSpec {
        name,
        unit,
        off,
        scale,
        starts,
    }
}

/// Every effect, in the order reports list them.
pub const LIBRARY: &[EffectSpec] = &[
    EffectSpec {
        name: "coulomb_friction",
        params: &[p("coulomb_friction", "", 0.0, 0.1, &[0.05, 0.3])],
        words: "cable friction that depends on the sliding direction (capstan): pulled-in cables lose tension toward the top, paid-out cables gain it, so the robot lags behind both loading and unloading",
        exposure: Exposure::Velocity,
    },
    EffectSpec {
        name: "viscous_damping",
        params: &[p("viscous_damping", "N·m·s/rad", 0.0, 0.01, &[0.02, -0.01])],
        words: "a bending damping different from the model's: transients are slower (or faster) than simulated, static poses agree",
        exposure: Exposure::Velocity,
    },
    EffectSpec {
        name: "stiffness_scale",
        params: &[
            p("stiffness_scale[0]", "", 1.0, 0.05, &[1.0]),
            p("stiffness_scale[1]", "", 1.0, 0.05, &[1.0]),
        ],
        words: "a bending stiffness different from the identified EI, per bending direction: static deflections are off in proportion to the load",
        exposure: Exposure::Displacement,
    },
    EffectSpec {
        name: "cubic_stiffness",
        params: &[p("cubic_stiffness", "N·m/rad³", 0.0, 5.0, &[5.0, 30.0])],
        words: "bending springs that harden with the angle: small bends agree, large bends fall short of the model",
        exposure: Exposure::Displacement,
    },
    EffectSpec {
        name: "actuation_delay",
        params: &[p("actuation_delay", "s", 0.0, 0.01, &[0.01, 0.04, 0.1])],
        words: "a pure delay between the commanded and the applied cable forces: the response to every command is shifted in time",
        exposure: Exposure::Velocity,
    },
    EffectSpec {
        name: "actuator_lag",
        params: &[p("actuator_lag", "s", 0.0, 0.01, &[0.01, 0.04, 0.1])],
        words: "a first-order lag of the cable forces behind the commands: responses to commands are smoothed, responses to external loads are not",
        exposure: Exposure::Velocity,
    },
    EffectSpec {
        name: "cable_slack",
        params: &[p("cable_slack", "N", 0.0, 0.2, &[0.5, 2.0])],
        words: "a dead zone in the cable drive: the first newtons of every cable force are lost, small commands do nothing",
        exposure: Exposure::Force,
    },
    EffectSpec {
        name: "hysteresis",
        params: &[p("hysteresis", "N", 0.0, 0.2, &[0.5, 2.0])],
        words: "play (backlash) between commanded and applied cable forces: the robot bends less when loading and springs back less when unloading",
        exposure: Exposure::Force,
    },
    EffectSpec {
        name: "payload_mass",
        params: &[p("payload_mass", "kg", 0.0, 0.01, &[0.02, 0.1])],
        words: "an unmodelled mass on the top guider: the robot sags more the more it is bent",
        exposure: Exposure::Displacement,
    },
    EffectSpec {
        name: "base_tilt",
        params: &[
            p("base_tilt[0]", "rad", 0.0, 0.01, &[0.0]),
            p("base_tilt[1]", "rad", 0.0, 0.01, &[0.0]),
        ],
        words: "a base tilted against gravity (or a gravity direction off vertical): a steady lean of the whole robot in one direction",
        exposure: Exposure::Displacement,
    },
];

/// The effect named `name`.
pub fn spec(name: &str) -> Option<&'static EffectSpec> {
    LIBRARY.iter().find(|e| e.name == name)
}

/// All names, for messages.
pub fn names() -> Vec<&'static str> {
    LIBRARY.iter().map(|e| e.name).collect()
}

/// Bounds of each parameter for a robot (so the fit stays inside what
/// [`Effects::validate`] accepts).
pub fn bounds(e: &EffectSpec, robot: &RobotParams) -> Vec<(f64, f64)> {
    match e.name {
        "coulomb_friction" => vec![(0.0, 2.0)],
        "viscous_damping" => vec![(-0.9 * robot.damping_bending, 10.0)],
        "stiffness_scale" => vec![(0.2, 5.0), (0.2, 5.0)],
        "cubic_stiffness" => vec![(0.0, 1e4)],
        "actuation_delay" => vec![(0.0, 1.0)],
        "actuator_lag" => vec![(0.0, 2.0)],
        "cable_slack" | "hysteresis" => vec![(0.0, 20.0)],
        "payload_mass" => vec![(0.0, 5.0)],
        "base_tilt" => vec![(-0.5, 0.5), (-0.5, 0.5)],
        _ => vec![(f64::NEG_INFINITY, f64::INFINITY); e.params.len()],
    }
}

/// Set the effect's parameters in `fx`.
pub fn set(fx: &mut Effects, name: &str, v: &[f64]) {
    match name {
        "coulomb_friction" => fx.coulomb_friction = v[0],
        "viscous_damping" => fx.viscous_damping = v[0],
        "stiffness_scale" => fx.stiffness_scale = [v[0], v[1]],
        "cubic_stiffness" => fx.cubic_stiffness = v[0],
        "actuation_delay" => fx.actuation_delay = v[0],
        "actuator_lag" => fx.actuator_lag = v[0],
        "cable_slack" => fx.cable_slack = v[0],
        "hysteresis" => fx.hysteresis = v[0],
        "payload_mass" => fx.payload_mass = v[0],
        "base_tilt" => fx.base_tilt = [v[0], v[1]],
        _ => {}
    }
}

/// The effect's parameters in `fx`.
pub fn get(fx: &Effects, name: &str) -> Vec<f64> {
    match name {
        "coulomb_friction" => vec![fx.coulomb_friction],
        "viscous_damping" => vec![fx.viscous_damping],
        "stiffness_scale" => fx.stiffness_scale.to_vec(),
        "cubic_stiffness" => vec![fx.cubic_stiffness],
        "actuation_delay" => vec![fx.actuation_delay],
        "actuator_lag" => vec![fx.actuator_lag],
        "cable_slack" => vec![fx.cable_slack],
        "hysteresis" => vec![fx.hysteresis],
        "payload_mass" => vec![fx.payload_mass],
        "base_tilt" => fx.base_tilt.to_vec(),
        _ => Vec::new(),
    }
}

/// Parse `NAME=VALUE[,VALUE]` (e.g. `actuation_delay=0.03`,
/// `stiffness_scale=0.8,1.0`) into `fx`.
pub fn parse_assignment(fx: &mut Effects, text: &str) -> Result<(), String> {
    let Some((name, value)) = text.split_once('=') else {
        return Err(format!(
            "`{text}`: expected NAME=VALUE with NAME one of {}",
            names().join(", ")
        ));
    };
    let name = name.trim();
    let Some(e) = spec(name) else {
        return Err(format!(
            "`{name}`: unknown effect: expected one of {}",
            names().join(", ")
        ));
    };
    let vals: Result<Vec<f64>, _> = value.split(',').map(|v| v.trim().parse::<f64>()).collect();
    let vals = vals.map_err(|_| format!("`{text}`: expected numbers after `=`"))?;
    if vals.len() != e.params.len() {
        return Err(format!(
            "`{text}`: {name} takes {} value(s) ({})",
            e.params.len(),
            e.params
                .iter()
                .map(|p| format!(
                    "{} in {}",
                    p.name,
                    if p.unit.is_empty() { "1" } else { p.unit }
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    set(fx, name, &vals);
    Ok(())
}
