//! Checks of robot parameters and integration settings, before a model is
//! compiled. Each error names the file key, the value and what was expected.

use super::error::ParamError;
use super::integration_params::SimSettings;
use super::params::{MAX_STEPS, RobotParams};
use super::robot;

fn check(key: &str, v: f64, ok: bool, expected: &str) -> Result<(), ParamError> {
    if ok && v.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            key: key.into(),
            value: crate::text::num(v),
            expected: expected.into(),
        })
    }
}

/// Largest number of guiders accepted (keeps a typo from allocating gigabytes).
pub const MAX_GUIDERS: usize = 10_000;

/// Validate robot parameters; the error names the file key.
pub fn validate_robot(p: &RobotParams) -> Result<(), ParamError> {
    if p.guiders < 1 || p.guiders > MAX_GUIDERS {
        return Err(ParamError {
            key: "robot.guiders".into(),
            value: p.guiders.to_string(),
            expected: format!("an integer from 1 to {MAX_GUIDERS}"),
        });
    }
    let pos = "a positive number";
    check(
        "robot.segment_length",
        p.segment_length,
        p.segment_length > 0.0,
        "a positive length in m",
    )?;
    check(
        "robot.cable_circle_diameter",
        p.cable_circle_diameter,
        p.cable_circle_diameter > 0.0,
        "a positive diameter in m",
    )?;
    check(
        "robot.guider_mass",
        p.guider_mass,
        p.guider_mass > 0.0,
        "a positive mass in kg",
    )?;
    check(
        "robot.inertia_bending",
        p.inertia_bending,
        p.inertia_bending > 0.0,
        pos,
    )?;
    check(
        "robot.inertia_rotation",
        p.inertia_rotation,
        p.inertia_rotation > 0.0,
        pos,
    )?;
    check(
        "robot.bending_stiffness",
        p.bending_stiffness,
        p.bending_stiffness > 0.0,
        pos,
    )?;
    check(
        "robot.torsional_stiffness",
        p.torsional_stiffness,
        p.torsional_stiffness > 0.0,
        pos,
    )?;
    check(
        "robot.linear_stiffness",
        p.linear_stiffness,
        p.linear_stiffness > 0.0,
        pos,
    )?;
    let nonneg = "a number ≥ 0";
    check(
        "robot.damping_bending",
        p.damping_bending,
        p.damping_bending >= 0.0,
        nonneg,
    )?;
    check(
        "robot.damping_rotation",
        p.damping_rotation,
        p.damping_rotation >= 0.0,
        nonneg,
    )?;
    check(
        "robot.damping_linear",
        p.damping_linear,
        p.damping_linear >= 0.0,
        nonneg,
    )?;
    check(
        "robot.friction",
        p.friction,
        (0.0..1.0).contains(&p.friction),
        "a coefficient in [0, 1)",
    )?;
    for g in p.gravity {
        check("robot.gravity", g, true, "a finite 3-vector in m/s²")?;
    }
    check(
        "robot.lock_gap",
        p.lock_gap,
        p.lock_gap >= 0.0 && p.lock_gap < p.segment_length,
        "a gap in m, ≥ 0 and below segment_length",
    )?;
    check(
        "robot.lock_stiffness_factor",
        p.lock_stiffness_factor,
        p.lock_stiffness_factor > 1.0,
        "a factor > 1 (a locked segment is that many times stiffer; 1 or less would not lock)",
    )?;
    // Magnitudes that pass the signs above but cannot make a finite model
    // (a 5e-324 kg guider, a 1e9 m cable circle): the rates k/m and d/m of
    // the dynamics overflow or the kinematics loses every digit.
    for (name, v) in [
        ("segment_length", p.segment_length),
        ("cable_circle_diameter", p.cable_circle_diameter),
        ("guider_mass", p.guider_mass),
        ("inertia_bending", p.inertia_bending),
        ("inertia_rotation", p.inertia_rotation),
        ("bending_stiffness", p.bending_stiffness),
        ("torsional_stiffness", p.torsional_stiffness),
        ("linear_stiffness", p.linear_stiffness),
        ("damping_bending", p.damping_bending),
        ("damping_rotation", p.damping_rotation),
        ("damping_linear", p.damping_linear),
        ("lock_stiffness_factor", p.lock_stiffness_factor),
    ] {
        check_magnitude("robot", name, v)?;
    }
    // The signs of the sections' overrides are checked with the layout;
    // their magnitudes by the robot-level ranges, under the section's key.
    let (layout, _) = robot::layout(p, 1.0, |k| k, |d| d)?;
    for (si, s) in p.sections.iter().enumerate() {
        let table = format!("robot.section[{si}]");
        for (name, v) in [
            ("segment_length", s.segment_length),
            ("guider_radius", s.guider_radius),
            ("guider_mass", s.guider_mass),
            ("inertia_bending", s.inertia_bending),
            ("inertia_rotation", s.inertia_rotation),
            ("bending_stiffness", s.bending_stiffness),
            ("torsional_stiffness", s.torsional_stiffness),
            ("linear_stiffness", s.linear_stiffness),
            ("damping_bending", s.damping_bending),
            ("damping_rotation", s.damping_rotation),
            ("damping_linear", s.damping_linear),
        ]
        .into_iter()
        .filter_map(|(name, v)| v.map(|v| (name, v)))
        {
            check_magnitude(&table, name, v)?;
        }
        if let Some(rod) = &s.backbone {
            check_magnitude(&format!("{table}.backbone"), "radius", rod.radius)?;
            // The rod's stiffnesses (E I, G J, E A / L0), in the ranges of
            // the keys they stand for.
            let l0 = s.segment_length.unwrap_or(p.segment_length);
            for (what, name, v) in [
                ("E I", "bending_stiffness", rod.bending_stiffness()),
                ("G J", "torsional_stiffness", rod.torsional_stiffness()),
                ("E A / L0", "linear_stiffness", rod.axial_stiffness(l0)),
            ] {
                let Some((lo, hi, unit)) = magnitude_range(name) else {
                    continue;
                };
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return Err(ParamError {
                        key: format!("{table}.backbone"),
                        value: format!("a rod with {what} = {} {unit}", crate::text::num(v)),
                        expected: format!(
                            "a rod whose {what} is from {} to {} {unit} (the range of `{name}`; outside, the model's rates are not finite)",
                            crate::text::num(lo),
                            crate::text::num(hi)
                        ),
                    });
                }
            }
        }
    }
    robot::cable_table(p, &layout, &[1.0; 3], &[])?;
    Ok(())
}

/// Longest segment or widest cable circle accepted, m.
pub const MAX_LENGTH_M: f64 = 10.0;
/// Lightest guider accepted, kg (a microgram).
pub const MIN_MASS_KG: f64 = 1e-9;
/// Largest stiffness or damping accepted, in its key's unit: far above any
/// real robot, low enough that the rates the dynamics divide stay finite.
pub const MAX_RATE: f64 = 1e12;

/// The magnitudes accepted for a robot value, by its key's last part
/// (`segment_length`, at robot level or in a section): (lowest, highest,
/// unit). Outside, the rates k/m and d/m the dynamics divide are not finite
/// or the kinematics loses every digit.
fn magnitude_range(name: &str) -> Option<(f64, f64, &'static str)> {
    Some(match name {
        "segment_length" | "cable_circle_diameter" | "guider_radius" | "radius" => {
            (1e-6, MAX_LENGTH_M, "m")
        }
        "guider_mass" => (MIN_MASS_KG, 1e6, "kg"),
        "inertia_bending" | "inertia_rotation" => (1e-24, 1e6, "kg·m²"),
        "bending_stiffness" | "torsional_stiffness" => (0.0, MAX_RATE, "N·m²"),
        "linear_stiffness" => (0.0, MAX_RATE, "N/m"),
        "damping_bending" | "damping_rotation" => (0.0, MAX_RATE, "N·m·s/rad"),
        "damping_linear" => (0.0, MAX_RATE, "N·s/m"),
        "lock_stiffness_factor" => (1.0, 1e6, ""),
        _ => return None,
    })
}

/// Checks `table.name` = `v` against [`magnitude_range`]; the error names
/// the whole key (`robot.section[1].segment_length`).
fn check_magnitude(table: &str, name: &str, v: f64) -> Result<(), ParamError> {
    let Some((lo, hi, unit)) = magnitude_range(name) else {
        return Ok(());
    };
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    check(
        &format!("{table}.{name}"),
        v,
        v >= lo && v <= hi,
        &format!(
            "a value from {} to {}{unit} (outside, the model's rates are not finite)",
            crate::text::num(lo),
            crate::text::num(hi)
        ),
    )
}

/// Validate integration settings; the error names the file key.
pub fn validate_settings(s: &SimSettings) -> Result<(), ParamError> {
    check(
        "sim.dt",
        s.integration.dt,
        s.integration.dt > 0.0 && s.integration.dt <= 0.1,
        "a step in s, in (0, 0.1]",
    )?;
    check(
        "sim.duration",
        s.duration,
        s.duration >= 0.0,
        "a duration in s, ≥ 0",
    )?;
    let steps = s.duration / s.integration.dt;
    if steps > MAX_STEPS as f64 {
        return Err(ParamError {
            key: "sim.dt".into(),
            value: format!(
                "{} s with sim.duration = {} s",
                crate::text::num(s.integration.dt),
                crate::text::num(s.duration)
            ),
            expected: format!(
                "at most {} steps, but dt and duration give {} steps (a larger dt or a shorter duration)",
                crate::text::num(MAX_STEPS as f64),
                crate::text::num(steps)
            ),
        });
    }
    check(
        "sim.rtol",
        s.integration.rtol,
        s.integration.rtol > 0.0 && s.integration.rtol < 1.0,
        "a tolerance in (0, 1)",
    )?;
    check(
        "sim.atol",
        s.integration.atol,
        s.integration.atol > 0.0,
        "a positive tolerance",
    )?;
    Ok(())
}
