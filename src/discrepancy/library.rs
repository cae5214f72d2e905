//! The library of named, parameterised model extensions the workflow fits.
//! Each maps onto keys of the `[effects]` table ([`crate::sim::Effects`]).
//!
//! An effect's parameters depend on the robot (`segment_stiffness` has one
//! factor per chamber), so they are built by [`params`].

use crate::sim::effects::Viscoelastic;
use crate::sim::{Effects, RobotParams};

/// One fitted parameter of an effect.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    /// Name in reports (`coulomb_friction`, `stiffness_scale[1]`, ...).
    pub name: String,
    /// Unit, for reports ("" = dimensionless).
    pub unit: &'static str,
    /// The value that switches the effect off (and the nominal model's value).
    pub off: f64,
    /// Typical size of a real deviation: the screening step, and the yardstick
    /// of the identifiability rule (a parameter whose 95% interval is wider
    /// than this, or than its distance from `off`, is not informed).
    pub scale: f64,
    /// Values the fit may start from (the best of them is taken).
    pub starts: Vec<f64>,
    /// Box bounds of the fit (inside what [`Effects::validate`] accepts).
    pub bounds: (f64, f64),
    /// Standard deviation of a Gaussian prior toward `off` (same unit), for
    /// parameters that could otherwise soak up any structure; `None` = flat.
    pub prior_sd: Option<f64>,
    /// What excitation identifies this parameter, in words.
    pub identified_by: String,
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
    /// One sentence for the report.
    pub words: &'static str,
    pub exposure: Exposure,
    /// A nuisance of the measurement rather than a missing effect of the
    /// robot: not searched for, but fitted alongside every candidate when the
    /// user asks for it (`measurement_frame`, `--register`).
    pub nuisance: bool,
    /// Searched only when asked for (`Options::candidates`, `--only`): an
    /// effect with a parameter per chamber that, on a run observing only the
    /// top guider, mimics a static offset and crowds out the effects a pose
    /// error usually has (`natural_length` next to a payload and a stiffer
    /// robot).
    pub opt_in: bool,
}

const fn e(name: &'static str, words: &'static str, exposure: Exposure) -> EffectSpec {
    EffectSpec {
        name,
        words,
        exposure,
        nuisance: false,
        opt_in: false,
    }
}

/// Every effect, in the order reports list them.
pub const LIBRARY: &[EffectSpec] = &[
    e(
        "coulomb_friction",
        "cable friction that depends on the sliding direction (capstan): pulled-in cables lose tension toward the top, paid-out cables gain it, so the robot lags behind both loading and unloading",
        Exposure::Velocity,
    ),
    e(
        "viscous_damping",
        "a bending damping different from the model's: transients are slower (or faster) than simulated, static poses agree",
        Exposure::Velocity,
    ),
    e(
        "stiffness_scale",
        "a bending stiffness different from the identified EI, per bending direction: static deflections are off in proportion to the load",
        Exposure::Displacement,
    ),
    e(
        "cubic_stiffness",
        "bending springs that harden with the angle: small bends agree, large bends fall short of the model",
        Exposure::Displacement,
    ),
    e(
        "actuation_delay",
        "a pure delay between the commanded and the applied cable forces: the response to every command is shifted in time",
        Exposure::Velocity,
    ),
    e(
        "actuator_lag",
        "a first-order lag of the cable forces behind the commands: responses to commands are smoothed, responses to external loads are not",
        Exposure::Velocity,
    ),
    e(
        "cable_slack",
        "a dead zone in the cable drive: the first newtons of every cable force are lost, small commands do nothing",
        Exposure::Force,
    ),
    e(
        "hysteresis",
        "play (backlash) between commanded and applied cable forces: the robot bends less when loading and springs back less when unloading",
        Exposure::Force,
    ),
    e(
        "payload_mass",
        "an unmodelled mass on the top guider: the robot sags more the more it is bent",
        Exposure::Displacement,
    ),
    e(
        "base_tilt",
        "a base tilted against gravity (or a gravity direction off vertical): a steady lean of the whole robot in one direction",
        Exposure::Displacement,
    ),
    e(
        "cable_moment_arm",
        "cable holes off the nominal circle (D_c wrong, per cable): each cable bends the robot more or less than modelled, external loads agree",
        Exposure::Force,
    ),
    e(
        "segment_stiffness",
        "one chamber (or a few) stiffer or softer than the others: the bend is distributed differently along the robot",
        Exposure::Displacement,
    ),
    e(
        "axial_stiffness_scale",
        "an axial chamber stiffness K different from the identified one: the robot shortens more or less under cable forces and weight",
        Exposure::Force,
    ),
    e(
        "mass_scale",
        "guiders heavier or lighter than modelled: more or less sag and slower or faster oscillations",
        Exposure::Displacement,
    ),
    e(
        "eq37_friction",
        "the paper's eq 36-37 hole friction η: tension falls along the robot whatever the sliding direction, so the top bends less than the bottom",
        Exposure::Force,
    ),
    e(
        "viscoelastic",
        "TPU chambers that creep and relax (a standard linear solid): a held load keeps deflecting the robot for seconds after the fast response, and a released one springs back slowly",
        Exposure::Displacement,
    ),
    EffectSpec {
        name: "natural_length",
        words: "a chamber printed or assembled shorter or longer than the robot file says: its guiders sit lower or higher, whatever the load",
        exposure: Exposure::Displacement,
        nuisance: false,
        opt_in: true,
    },
    e(
        "rest_bend",
        "a chamber printed or set pre-curved: the robot leans even with no load, and every pose is offset by that bend",
        Exposure::Displacement,
    ),
    e(
        "hole_angle",
        "a cable's holes drilled off their angle on the cable circle: pulling that cable bends the robot in a rotated direction",
        Exposure::Force,
    ),
    e(
        "clock_offset",
        "the measurement's clock runs ahead of or behind the commands: every response, external pushes included, is shifted in time",
        Exposure::Velocity,
    ),
    EffectSpec {
        name: "measurement_frame",
        words: "the camera's frame is offset from the robot's base by a small rigid transform",
        exposure: Exposure::Displacement,
        nuisance: true,
        opt_in: false,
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

/// The effects searched for by default: all but the nuisances and the
/// opt-in ones ([`EffectSpec::opt_in`]).
pub fn candidate_names() -> Vec<&'static str> {
    LIBRARY
        .iter()
        .filter(|e| !e.nuisance && !e.opt_in)
        .map(|e| e.name)
        .collect()
}

/// Every effect that can be searched for: the default ones and the opt-in
/// ones.
pub fn searchable_names() -> Vec<&'static str> {
    LIBRARY
        .iter()
        .filter(|e| !e.nuisance)
        .map(|e| e.name)
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn p(
    name: impl Into<String>,
    unit: &'static str,
    off: f64,
    scale: f64,
    starts: &[f64],
    bounds: (f64, f64),
    identified_by: impl Into<String>,
) -> ParamSpec {
    ParamSpec {
        name: name.into(),
        unit,
        off,
        scale,
        starts: starts.to_vec(),
        bounds,
        prior_sd: None,
        identified_by: identified_by.into(),
    }
}

const COMMAND_STEPS: &str = "cable-force steps (their transients)";

/// The parameters of effect `e` for `robot`, in the order [`set`] and [`get`]
/// use.
pub fn params(e: &EffectSpec, robot: &RobotParams) -> Vec<ParamSpec> {
    match e.name {
        "coulomb_friction" => vec![p(
            "coulomb_friction",
            "",
            0.0,
            0.1,
            &[0.05, 0.3],
            (0.0, 2.0),
            "cable forces stepped up and down again (loading and unloading)",
        )],
        "viscous_damping" => vec![p(
            "viscous_damping",
            "N·m·s/rad",
            0.0,
            0.01,
            &[0.02, -0.01],
            (-0.9 * robot.damping_bending, 1.0),
            "fast transients: cable-force steps or pushes released suddenly",
        )],
        "stiffness_scale" => vec![
            p(
                "stiffness_scale[0]",
                "",
                1.0,
                0.05,
                &[1.0],
                (0.2, 5.0),
                "bending about x (u_x): pull cable 1 alone, or push along x",
            ),
            p(
                "stiffness_scale[1]",
                "",
                1.0,
                0.05,
                &[1.0],
                (0.2, 5.0),
                "bending in y (u_y): pull cables 2 or 3 unequally, or push along y",
            ),
        ],
        "cubic_stiffness" => vec![p(
            "cubic_stiffness",
            "N·m/rad³",
            0.0,
            5.0,
            &[5.0, 30.0],
            (0.0, 1e4),
            "large bends next to small ones (cable forces at several levels)",
        )],
        "actuation_delay" => vec![p(
            "actuation_delay",
            "s",
            0.0,
            0.01,
            &[0.01, 0.04, 0.1],
            (0.0, 1.0),
            COMMAND_STEPS,
        )],
        "actuator_lag" => vec![p(
            "actuator_lag",
            "s",
            0.0,
            0.01,
            &[0.01, 0.04, 0.1],
            (0.0, 2.0),
            COMMAND_STEPS,
        )],
        "cable_slack" => vec![p(
            "cable_slack",
            "N",
            0.0,
            0.2,
            &[0.5, 2.0],
            (0.0, 20.0),
            "cable forces at several levels, small ones included",
        )],
        "hysteresis" => vec![p(
            "hysteresis",
            "N",
            0.0,
            0.2,
            &[0.5, 2.0],
            (0.0, 20.0),
            "cable forces stepped up and then down (unloading)",
        )],
        "payload_mass" => vec![p(
            "payload_mass",
            "kg",
            0.0,
            0.01,
            &[0.02, 0.1],
            (0.0, 5.0),
            "the robot bent to several angles (weight acts across the bend)",
        )],
        "base_tilt" => vec![
            p(
                "base_tilt[0]",
                "rad",
                0.0,
                0.01,
                &[0.0],
                (-0.5, 0.5),
                "the robot straight and bent (the lean about x changes with the pose)",
            ),
            p(
                "base_tilt[1]",
                "rad",
                0.0,
                0.01,
                &[0.0],
                (-0.5, 0.5),
                "the robot straight and bent (the lean about y changes with the pose)",
            ),
        ],
        "cable_moment_arm" => (1..=3)
            .map(|k| {
                p(
                    format!("cable_moment_arm[{}]", k - 1),
                    "",
                    1.0,
                    0.05,
                    &[1.0],
                    (0.3, 2.0),
                    format!(
                        "cable {k} pulled on its own, next to an external push that sets the bending stiffness apart"
                    ),
                )
            })
            .collect(),
        "segment_stiffness" => (1..=robot.guiders)
            .map(|i| ParamSpec {
                prior_sd: Some(0.3),
                ..p(
                    format!("segment_stiffness[{}]", i - 1),
                    "",
                    1.0,
                    0.1,
                    &[1.0],
                    (0.2, 5.0),
                    format!(
                        "the shape along the robot: guider {i} and its neighbours observed, or pushes at several guiders"
                    ),
                )
            })
            .collect(),
        "axial_stiffness_scale" => vec![p(
            "axial_stiffness_scale",
            "",
            1.0,
            0.1,
            &[1.0],
            (0.1, 10.0),
            "all three cables pulled together (they compress the chambers), observed along z",
        )],
        "mass_scale" => vec![p(
            "mass_scale",
            "",
            1.0,
            0.1,
            &[1.0],
            (0.2, 5.0),
            "the robot bent to several angles, and its oscillation after a step",
        )],
        "eq37_friction" => vec![p(
            "eq37_friction",
            "",
            0.0,
            0.05,
            &[0.05, 0.2],
            (0.0, (0.99 - robot.friction).max(0.0)),
            "a bend observed at several guiders, or cable tensions next to the shape",
        )],
        "viscoelastic" => vec![
            p(
                "viscoelastic[ratio]",
                "",
                1.0,
                0.05,
                &[0.9, 0.7],
                (0.2, 1.0),
                "a cable force (or push) held for several seconds after a step: the slow creep after the fast response",
            ),
            p(
                "viscoelastic[time_constant]",
                "s",
                1.0,
                0.5,
                &[0.3, 1.0, 3.0],
                (0.01, 50.0),
                "holds longer than the creep time after steps (the creep's time course)",
            ),
        ],
        "natural_length" => segment_lengths(robot)
            .into_iter()
            .enumerate()
            .map(|(i, l0)| ParamSpec {
                prior_sd: Some(0.01),
                ..p(
                    format!("natural_length[{i}]"),
                    "m",
                    l0,
                    0.001,
                    &[l0],
                    (0.55 * l0, 1.45 * l0),
                    format!(
                        "guider {} and the one below it observed along the robot's axis (their distance)",
                        i + 1
                    ),
                )
            })
            .collect(),
        "rest_bend" => (0..robot.guiders)
            .flat_map(|i| {
                ["u_x", "u_y"].map(|axis| ParamSpec {
                    prior_sd: Some(0.1),
                    ..p(
                        format!("rest_bend[{i}].{axis}"),
                        "rad",
                        0.0,
                        0.01,
                        &[0.0],
                        (-0.7, 0.7),
                        format!(
                            "the unloaded pose: guider {} and its neighbours observed with the cables slack",
                            i + 1
                        ),
                    )
                })
            })
            .collect(),
        "hole_angle" => (1..=robot.cable_count())
            .map(|k| {
                p(
                    format!("hole_angle[{}]", k - 1),
                    "rad",
                    0.0,
                    0.05,
                    &[0.0],
                    (-1.0, 1.0),
                    format!(
                        "cable {k} pulled on its own, the bend's direction observed (x and y of a guider)"
                    ),
                )
            })
            .collect(),
        "clock_offset" => vec![p(
            "clock_offset",
            "s",
            0.0,
            0.01,
            &[0.0, 0.03, -0.03],
            (-0.5, 0.5),
            "external pushes next to cable-force steps (only the clock shifts both)",
        )],
        "measurement_frame" => {
            let names = ["x", "y", "z", "rx", "ry", "rz"];
            (0..6)
                .map(|i| {
                    let (unit, scale, lim) = if i < 3 {
                        ("m", 0.002, 0.1)
                    } else {
                        ("rad", 0.01, 0.3)
                    };
                    p(
                        format!("measurement_frame[{}]", names[i]),
                        unit,
                        0.0,
                        scale,
                        &[0.0],
                        (-lim, lim),
                        "the robot seen in several poses (straight, bent in two directions)",
                    )
                })
                .collect()
        }
        _ => Vec::new(),
    }
}

/// Set the effect's parameters in `fx` (`v` in the order of [`params`]).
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
        "cable_moment_arm" => fx.cable_moment_arm = [v[0], v[1], v[2]],
        "segment_stiffness" => {
            fx.segment_stiffness = if v.iter().all(|&f| f == 1.0) {
                Vec::new()
            } else {
                v.to_vec()
            }
        }
        "axial_stiffness_scale" => fx.axial_stiffness_scale = v[0],
        "mass_scale" => fx.mass_scale = v[0],
        "eq37_friction" => fx.eq37_friction = v[0],
        "viscoelastic" => {
            fx.viscoelastic = Viscoelastic {
                ratio: v[0],
                time_constant: v[1],
            }
        }
        "natural_length" => fx.natural_length = v.to_vec(),
        "rest_bend" => {
            fx.rest_bend = if v.iter().all(|&u| u == 0.0) {
                Vec::new()
            } else {
                v.chunks(2)
                    .map(|c| [c[0], c.get(1).copied().unwrap_or(0.0)])
                    .collect()
            }
        }
        "hole_angle" => {
            fx.hole_angle = if v.iter().all(|&a| a == 0.0) {
                Vec::new()
            } else {
                v.to_vec()
            }
        }
        "clock_offset" => fx.clock_offset = v[0],
        "measurement_frame" => fx.measurement_frame.copy_from_slice(&v[..6]),
        _ => {}
    }
}

/// `segment_length` of every segment of `robot`, m (its sections' where
/// their guider counts add up to the robot's).
fn segment_lengths(robot: &RobotParams) -> Vec<f64> {
    let mut out = Vec::with_capacity(robot.guiders);
    for s in &robot.sections {
        for _ in 0..s.guiders {
            out.push(s.segment_length.unwrap_or(robot.segment_length));
        }
    }
    if out.len() != robot.guiders {
        out = vec![robot.segment_length; robot.guiders];
    }
    out
}

/// The effect's parameters in `fx` for `robot`, one per entry of [`params`]
/// (lists that are not given read as their off values: each chamber's L0,
/// straight chambers, holes at their angles).
pub fn get_for(fx: &Effects, name: &str, robot: &RobotParams) -> Vec<f64> {
    match name {
        "natural_length" => segment_lengths(robot)
            .into_iter()
            .enumerate()
            .map(|(i, l0)| fx.rest_chord(i, l0))
            .collect(),
        "rest_bend" => (0..robot.guiders)
            .flat_map(|i| fx.rest_bend_of(i))
            .collect(),
        "hole_angle" => (0..robot.cable_count())
            .map(|k| fx.hole_angle_of(k))
            .collect(),
        _ => get_n(fx, name, robot.guiders),
    }
}

/// The effect's parameters in `fx` (`segment_stiffness`: the list as
/// stored, empty when every factor is 1; [`get_n`] gives one per chamber).
pub fn get(fx: &Effects, name: &str) -> Vec<f64> {
    if name == "segment_stiffness" {
        return fx.segment_stiffness.clone();
    }
    get_n(fx, name, 0)
}

/// [`get`] with the guider count given (an empty `segment_stiffness` reads as
/// `guiders` ones).
pub fn get_n(fx: &Effects, name: &str, guiders: usize) -> Vec<f64> {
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
        "cable_moment_arm" => fx.cable_moment_arm.to_vec(),
        "segment_stiffness" => (0..guiders).map(|i| fx.segment_factor(i)).collect(),
        "axial_stiffness_scale" => vec![fx.axial_stiffness_scale],
        "mass_scale" => vec![fx.mass_scale],
        "eq37_friction" => vec![fx.eq37_friction],
        "viscoelastic" => vec![fx.viscoelastic.ratio, fx.viscoelastic.time_constant],
        // Without the robot's segment lengths an absent list has no values
        // ([`get_for`] gives them).
        "natural_length" => fx.natural_length.clone(),
        "rest_bend" => (0..guiders.max(fx.rest_bend.len()))
            .flat_map(|i| fx.rest_bend_of(i))
            .collect(),
        "hole_angle" => fx.hole_angle.clone(),
        "clock_offset" => vec![fx.clock_offset],
        "measurement_frame" => fx.measurement_frame.to_vec(),
        _ => Vec::new(),
    }
}

/// Why an effect assignment `NAME=VALUE[,VALUE]` was refused
/// ([`parse_assignment`]). The message starts with the text as written (or
/// the name); the caller puts the option's name before it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    /// There is no `=`.
    #[error("`{text}`: expected NAME=VALUE with NAME one of {}", names().join(", "))]
    NoValue {
        /// The assignment as written.
        text: String,
    },
    /// The name is no effect of the library.
    #[error("`{name}`: unknown effect: expected one of {}", names().join(", "))]
    UnknownEffect {
        /// The name, trimmed.
        name: String,
    },
    /// A value after `=` is not a number.
    #[error("`{text}`: expected numbers after `=`")]
    NotNumbers {
        /// The assignment as written.
        text: String,
    },
    /// The count of values is not the effect's parameter count.
    #[error("`{text}`: {name} takes {} value(s) ({})", params.len(), param_list(params))]
    ValueCount {
        /// The assignment as written.
        text: String,
        /// The effect's name.
        name: String,
        /// The count of values given.
        given: usize,
        /// The effect's parameters for the robot: name and unit (`""` for
        /// dimensionless).
        params: Vec<(String, &'static str)>,
    },
}

/// `name in unit, ...` of an effect's parameters, `1` for a dimensionless one.
fn param_list(params: &[(String, &'static str)]) -> String {
    params
        .iter()
        .map(|(name, unit)| format!("{name} in {}", if unit.is_empty() { "1" } else { unit }))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parse `NAME=VALUE[,VALUE]` (e.g. `actuation_delay=0.03`,
/// `stiffness_scale=0.8,1.0`) into `fx`, for `robot`.
pub fn parse_assignment(
    fx: &mut Effects,
    text: &str,
    robot: &RobotParams,
) -> Result<(), AssignmentError> {
    let Some((name, value)) = text.split_once('=') else {
        return Err(AssignmentError::NoValue { text: text.into() });
    };
    let name = name.trim();
    let Some(e) = spec(name) else {
        return Err(AssignmentError::UnknownEffect { name: name.into() });
    };
    let vals: Result<Vec<f64>, _> = value.split(',').map(|v| v.trim().parse::<f64>()).collect();
    let vals = vals.map_err(|_| AssignmentError::NotNumbers { text: text.into() })?;
    let ps = params(e, robot);
    if vals.len() != ps.len() {
        return Err(AssignmentError::ValueCount {
            text: text.into(),
            name: name.into(),
            given: vals.len(),
            params: ps.into_iter().map(|p| (p.name, p.unit)).collect(),
        });
    }
    set(fx, name, &vals);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments_say_what_is_wrong() {
        let robot = RobotParams::default();
        let mut fx = Effects::default();
        parse_assignment(&mut fx, "actuation_delay = 0.03", &robot).unwrap();
        assert_eq!(fx.actuation_delay, 0.03);
        let e = parse_assignment(&mut fx, "viscoelastic=0.1", &robot).unwrap_err();
        assert!(
            matches!(&e, AssignmentError::ValueCount { name, given: 1, params, .. }
                if name == "viscoelastic" && params.len() == 2),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "`viscoelastic=0.1`: viscoelastic takes 2 value(s) \
             (viscoelastic[ratio] in 1, viscoelastic[time_constant] in s)"
        );
        let e = parse_assignment(&mut fx, "frobnication=1", &robot).unwrap_err();
        assert_eq!(
            e,
            AssignmentError::UnknownEffect {
                name: "frobnication".into()
            }
        );
        assert_eq!(
            e.to_string(),
            format!(
                "`frobnication`: unknown effect: expected one of {}",
                names().join(", ")
            )
        );
        let e = parse_assignment(&mut fx, "hysteresis=lots", &robot).unwrap_err();
        assert!(matches!(e, AssignmentError::NotNumbers { .. }), "{e:?}");
        assert_eq!(
            e.to_string(),
            "`hysteresis=lots`: expected numbers after `=`"
        );
        let e = parse_assignment(&mut fx, "hysteresis", &robot).unwrap_err();
        assert!(matches!(e, AssignmentError::NoValue { .. }), "{e:?}");
        assert!(
            e.to_string().starts_with(
                "`hysteresis`: expected NAME=VALUE with NAME one of coulomb_friction, "
            ),
            "{e}"
        );
    }
}
