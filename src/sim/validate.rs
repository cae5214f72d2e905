//! Checks of robot parameters and integration settings, before a model is
//! compiled. Each error names the file key, the value and what was expected.

use super::error::ParamError;
use super::params::{MAX_STEPS, RobotParams, SimSettings};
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
    for (key, v, lo, hi, unit) in [
        (
            "robot.segment_length",
            p.segment_length,
            1e-6,
            MAX_LENGTH_M,
            "m",
        ),
        (
            "robot.cable_circle_diameter",
            p.cable_circle_diameter,
            1e-6,
            MAX_LENGTH_M,
            "m",
        ),
        ("robot.guider_mass", p.guider_mass, MIN_MASS_KG, 1e6, "kg"),
        (
            "robot.inertia_bending",
            p.inertia_bending,
            1e-24,
            1e6,
            "kg·m²",
        ),
        (
            "robot.inertia_rotation",
            p.inertia_rotation,
            1e-24,
            1e6,
            "kg·m²",
        ),
        (
            "robot.bending_stiffness",
            p.bending_stiffness,
            0.0,
            MAX_RATE,
            "N·m²",
        ),
        (
            "robot.torsional_stiffness",
            p.torsional_stiffness,
            0.0,
            MAX_RATE,
            "N·m²",
        ),
        (
            "robot.linear_stiffness",
            p.linear_stiffness,
            0.0,
            MAX_RATE,
            "N/m",
        ),
        (
            "robot.damping_bending",
            p.damping_bending,
            0.0,
            MAX_RATE,
            "N·m·s/rad",
        ),
        (
            "robot.damping_rotation",
            p.damping_rotation,
            0.0,
            MAX_RATE,
            "N·m·s/rad",
        ),
        (
            "robot.damping_linear",
            p.damping_linear,
            0.0,
            MAX_RATE,
            "N·s/m",
        ),
        (
            "robot.lock_stiffness_factor",
            p.lock_stiffness_factor,
            1.0,
            1e6,
            "",
        ),
    ] {
        check(
            key,
            v,
            v >= lo && v <= hi,
            &format!(
                "a value from {} to {} {unit} (outside, the model's rates are not finite)",
                crate::text::num(lo),
                crate::text::num(hi)
            ),
        )?;
    }
    let (layout, _) = robot::layout(p, 1.0, |k| k, |d| d)?;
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

/// Validate integration settings; the error names the file key.
pub fn validate_settings(s: &SimSettings) -> Result<(), ParamError> {
    check(
        "sim.dt",
        s.dt,
        s.dt > 0.0 && s.dt <= 0.1,
        "a step in s, in (0, 0.1]",
    )?;
    check(
        "sim.duration",
        s.duration,
        s.duration >= 0.0,
        "a duration in s, ≥ 0",
    )?;
    let steps = s.duration / s.dt;
    if steps > MAX_STEPS as f64 {
        return Err(ParamError {
            key: "sim.dt".into(),
            value: format!(
                "{} s with sim.duration = {} s",
                crate::text::num(s.dt),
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
        s.rtol,
        s.rtol > 0.0 && s.rtol < 1.0,
        "a tolerance in (0, 1)",
    )?;
    check("sim.atol", s.atol, s.atol > 0.0, "a positive tolerance")?;
    Ok(())
}
