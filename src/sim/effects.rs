//! Model extensions ("effects") that the nominal model leaves out: the library
//! the discrepancy workflow (`srcbot discrepancy`, `docs/discrepancy.md`)
//! chooses from, as real, documented parameters of a scenario's `[effects]`
//! table.
//!
//! Every effect is off by default, and a model with every effect off runs bit
//! for bit as one built without this table. Two kinds:
//! - on the commanded cable forces before they reach the dynamics
//!   (`actuation_delay`, `actuator_lag`, `hysteresis`, `cable_slack`): the
//!   [`InputShaper`], applied in that order by [`crate::sim::run`] and the
//!   discrepancy workflow;
//! - in the dynamics (`coulomb_friction`, `viscous_damping`, `stiffness_scale`,
//!   `cubic_stiffness`, `payload_mass`, `base_tilt`, `cable_moment_arm`,
//!   `segment_stiffness`, `axial_stiffness_scale`, `mass_scale`,
//!   `eq37_friction`, and the TPU chamber's own: `viscoelastic`,
//!   `natural_length`, `rest_bend`, `hole_angle`; and the generalised-force
//!   terms of `[[effects.term]]`, [`crate::sim::terms`]), compiled into the model by
//!   [`crate::sim::Model::with_effects`] (multibody formulation only);
//! - on the observation, not the robot (`clock_offset`, `measurement_frame`):
//!   they describe how the measurement relates to the robot's own clock and
//!   base frame, and act where a run is sampled for comparison with measured
//!   data (`discrepancy::predict`). `srcbot simulate` writes the robot in its
//!   own clock and frame and ignores them.

use super::error::ParamError;
use super::params::RobotParams;
use super::terms::Term;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Sliding speed of a cable through a hole, m/s, at which the regularised
/// Coulomb friction reaches tanh(1) = 76% of its full capstan factor (a smooth
/// stand-in for stick/slip that keeps the equations non-stiff).
pub const COULOMB_SLIP_SPEED: f64 = 0.005;

/// The `[effects]` table: named, parameterised extensions of the model.
/// Keys are the effect names the discrepancy report uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Direction-dependent cable friction (capstan), coefficient μ,
    /// dimensionless (default 0 = off). Where a cable wraps by α at a hole
    /// (θ/2 of each adjacent segment), its tension changes across the hole by
    /// the factor exp(-μ α tanh(w / w0)), w the cable's sliding speed toward
    /// the motor (m/s), w0 = [`COULOMB_SLIP_SPEED`]: pulled in, the tension
    /// falls toward the top; paid out, it rises. At rest it vanishes. Adds to
    /// eq 37's `robot.friction`, which ignores the sliding direction.
    #[serde(skip_serializing_if = "zero")]
    pub coulomb_friction: f64,
    /// Extra bending damping Δdθ, N·m·s/rad, added to `robot.damping_bending`
    /// about both bending axes (default 0). May be negative down to
    /// -damping_bending.
    #[serde(skip_serializing_if = "zero")]
    pub viscous_damping: f64,
    /// Factors on the bending stiffness EI for the bending coordinates
    /// [u_x, u_y], dimensionless, each > 0 (default [1, 1]): a stiffness that
    /// differs with the bending direction.
    #[serde(skip_serializing_if = "ones2")]
    #[serde(deserialize_with = "exactly")]
    pub stiffness_scale: [f64; 2],
    /// Hardening of the bending springs k3, N·m/rad³ (default 0): each
    /// segment's bending torque becomes (EI/L0) u + k3 |u|² u.
    #[serde(skip_serializing_if = "zero")]
    pub cubic_stiffness: f64,
    /// Pure delay of the motor forces, s (default 0): the dynamics see the
    /// command of t - delay (linearly interpolated between steps).
    #[serde(skip_serializing_if = "zero")]
    pub actuation_delay: f64,
    /// Time constant of a first-order lag of each motor force, s (default 0):
    /// τ Ḟ_eff + F_eff = F (exact for forces held over a step).
    #[serde(skip_serializing_if = "zero")]
    pub actuator_lag: f64,
    /// Dead zone of the cable drive, N (default 0): the first `cable_slack`
    /// newtons of each motor force take up slack and never reach the robot:
    /// F_eff = max(F - slack, 0).
    #[serde(skip_serializing_if = "zero")]
    pub cable_slack: f64,
    /// Half-width h of a play (backlash) operator on each motor force, N
    /// (default 0): the force the robot sees follows the command only once it
    /// differs by more than h: F_eff = clamp(F_eff, F - h, F + h), ≥ 0.
    #[serde(skip_serializing_if = "zero")]
    pub hysteresis: f64,
    /// Unmodelled point mass at one guider's centre, kg (default 0): adds its
    /// weight and its translational inertia.
    #[serde(skip_serializing_if = "zero")]
    pub payload_mass: f64,
    /// Guider carrying `payload_mass`, 1 = bottom .. n = top; 0 means the top
    /// guider (default 0).
    #[serde(skip_serializing_if = "zero_usize")]
    pub payload_guider: usize,
    /// Tilt of the base [about world x, about world y], rad (default [0, 0]):
    /// the gravity vector in the base (= world, observation) frame becomes
    /// Rᵀ g with R = Ry(tilt_y) Rx(tilt_x).
    #[serde(skip_serializing_if = "zeros2")]
    #[serde(deserialize_with = "exactly")]
    pub base_tilt: [f64; 2],
    /// Factors on each cable's hole radius D_c/2 (its moment arm about the
    /// backbone), cables 1..3, dimensionless, each in [0.2, 3] (default
    /// [1, 1, 1]): holes drilled off the nominal circle.
    #[serde(skip_serializing_if = "ones3")]
    #[serde(deserialize_with = "exactly")]
    pub cable_moment_arm: [f64; 3],
    /// Factors on the bending stiffness EI of each chamber, segment 1 (bottom)
    /// to n (top), dimensionless, each in [0.2, 5]; empty (the default) means
    /// 1 for every chamber. Multiplies `stiffness_scale`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub segment_stiffness: Vec<f64>,
    /// Factor on the axial stiffness K of every chamber, dimensionless, in
    /// [0.05, 20] (default 1).
    #[serde(skip_serializing_if = "one")]
    pub axial_stiffness_scale: f64,
    /// Factor on every guider's mass and with it its rotational inertias (same
    /// shape, other material), dimensionless, in [0.1, 10] (default 1).
    #[serde(skip_serializing_if = "one")]
    pub mass_scale: f64,
    /// Extra friction coefficient η of eqs 36-37, added to `robot.friction`,
    /// dimensionless (default 0); the sum stays in [0, 1).
    #[serde(skip_serializing_if = "zero")]
    pub eq37_friction: f64,
    /// Creep and relaxation of the TPU chambers: a standard linear solid on
    /// each of every chamber's four coordinates (bend about x, bend about y,
    /// twist, axial). The chamber's spring rate k (EI/L0, GA/L0, K, with the
    /// other effects' factors) is its instantaneous stiffness k0; a Maxwell
    /// arm (spring (1 - r) k0 in series with a dashpot of relaxation time τ)
    /// in parallel with the relaxed spring r k0 makes it relax to r k0 under
    /// a held displacement and creep to F / (r k0) under a held load, with
    /// the creep time constant τ / r. Off when `ratio` = 1 (the default).
    /// See `docs/model.md` (viscoelastic chambers).
    #[serde(skip_serializing_if = "Viscoelastic::is_off")]
    pub viscoelastic: Viscoelastic,
    /// Rest chord of each chamber, m, segment 1 (bottom) to n (top): the
    /// chord at which its axial spring is relaxed, each within 0.5-1.5 times
    /// the segment's `segment_length` L0; empty (the default) means L0 for
    /// every chamber. A chamber printed or assembled shorter or longer than
    /// the robot file says.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub natural_length: Vec<f64>,
    /// Rest bending vector [u_x, u_y] of each chamber, rad, segment 1
    /// (bottom) to n (top), each |u| ≤ 1 rad: the bend at which its bending
    /// springs are relaxed (a chamber printed or set pre-curved). Empty (the
    /// default) means straight chambers.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    #[serde(deserialize_with = "pairs")]
    pub rest_bend: Vec<[f64; 2]>,
    /// Angular position error δ_k of each cable's holes, rad, one per cable
    /// in the robot's cable order, each within ±π/3: cable k's hole sits at
    /// angle β_k + δ_k on its circle in every guider, the base plate
    /// included (its routing's angles plus δ_k for a robot file's
    /// `[[robot.cable]]`). Empty (the default) means no error.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hole_angle: Vec<f64>,
    /// Offset of the measurement's clock, s (default 0): a sample stamped t
    /// was taken at robot time t - clock_offset (positive: the measured clock
    /// runs ahead). Shifts everything, external pushes included, unlike
    /// `actuation_delay`, which delays only the motor forces. Within ±1 s.
    #[serde(skip_serializing_if = "zero")]
    pub clock_offset: f64,
    /// Pose of the robot's base in the measurement (camera) frame: translation
    /// [x, y, z] in m (each within ±0.1 m), then rotation [about x, about y,
    /// about z] in rad (each within ±0.3 rad), applied as
    /// p_measured = Rz Ry Rx p + t to guider positions (default all 0).
    #[serde(skip_serializing_if = "zeros6")]
    #[serde(deserialize_with = "exactly")]
    pub measurement_frame: [f64; 6],
    /// Generalised-force terms (`[[effects.term]]`): places and forms rather
    /// than named effects, as the discrepancy workflow's discovery finds
    /// them ([`crate::sim::terms`]). Empty (the default) means none.
    #[serde(rename = "term", skip_serializing_if = "Vec::is_empty")]
    pub terms: Vec<Term>,
}

impl Default for Effects {
    fn default() -> Self {
        Self {
            coulomb_friction: 0.0,
            viscous_damping: 0.0,
            stiffness_scale: [1.0, 1.0],
            cubic_stiffness: 0.0,
            actuation_delay: 0.0,
            actuator_lag: 0.0,
            cable_slack: 0.0,
            hysteresis: 0.0,
            payload_mass: 0.0,
            payload_guider: 0,
            base_tilt: [0.0, 0.0],
            cable_moment_arm: [1.0; 3],
            segment_stiffness: Vec::new(),
            axial_stiffness_scale: 1.0,
            mass_scale: 1.0,
            eq37_friction: 0.0,
            viscoelastic: Viscoelastic::default(),
            natural_length: Vec::new(),
            rest_bend: Vec::new(),
            hole_angle: Vec::new(),
            clock_offset: 0.0,
            measurement_frame: [0.0; 6],
            terms: Vec::new(),
        }
    }
}

/// The standard linear solid of [`Effects::viscoelastic`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Viscoelastic {
    /// Relaxed-to-instantaneous stiffness ratio r = k_r / k0, dimensionless,
    /// in [0.05, 1] (default 1 = off).
    pub ratio: f64,
    /// Relaxation time τ of the Maxwell arm (dashpot over its spring), s, in
    /// [0.001, 100] (default 1 s; no effect while `ratio` = 1, the value the
    /// discrepancy workflow starts its search from).
    pub time_constant: f64,
}

impl Default for Viscoelastic {
    fn default() -> Self {
        Self {
            ratio: 1.0,
            time_constant: 1.0,
        }
    }
}

impl Viscoelastic {
    /// Whether the chambers are purely elastic (`ratio` = 1).
    pub fn is_off(&self) -> bool {
        self.ratio == 1.0
    }

    /// The Maxwell arm's share of the instantaneous stiffness, 1 - r.
    pub fn arm(&self) -> f64 {
        1.0 - self.ratio
    }
}

/// A list of [u_x, u_y] pairs that refuses a pair of another length.
fn pairs<'de, D>(d: D) -> Result<Vec<[f64; 2]>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    let v: Vec<Vec<f64>> = Vec::deserialize(d)?;
    v.iter()
        .enumerate()
        .map(|(i, p)| {
            <[f64; 2]>::try_from(p.as_slice()).map_err(|_| {
                serde::de::Error::custom(format!(
                    "chamber {}: {} numbers: expected exactly 2 ([u_x, u_y] in rad)",
                    i + 1,
                    p.len()
                ))
            })
        })
        .collect()
}

/// A fixed-length list of numbers that refuses a list of another length
/// (serde's arrays would drop extra elements without a word).
fn exactly<'de, D, const N: usize>(d: D) -> Result<[f64; N], D::Error>
where
    D: serde::Deserializer<'de>,
{
    let v: Vec<f64> = Vec::deserialize(d)?;
    <[f64; N]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::custom(format!("{} numbers: expected exactly {N}", v.len())))
}

// Only the keys of effects that are on are written.
fn zero(v: &f64) -> bool {
    *v == 0.0
}
fn zero_usize(v: &usize) -> bool {
    *v == 0
}
fn ones2(v: &[f64; 2]) -> bool {
    *v == [1.0, 1.0]
}
fn zeros2(v: &[f64; 2]) -> bool {
    *v == [0.0, 0.0]
}
fn one(v: &f64) -> bool {
    *v == 1.0
}
fn ones3(v: &[f64; 3]) -> bool {
    *v == [1.0; 3]
}
fn zeros6(v: &[f64; 6]) -> bool {
    *v == [0.0; 6]
}

fn bad(key: &str, value: String, expected: &str) -> ParamError {
    ParamError {
        key: format!("effects.{key}"),
        value,
        expected: expected.into(),
    }
}

fn check(key: &str, v: f64, ok: bool, expected: &str) -> Result<(), ParamError> {
    if ok && v.is_finite() {
        Ok(())
    } else {
        Err(bad(key, format!("{v}"), expected))
    }
}

impl Effects {
    /// Every effect off (the defaults).
    pub fn is_off(&self) -> bool {
        *self == Self::default()
    }

    /// Whether any effect acts on the commanded motor forces.
    pub fn shapes_inputs(&self) -> bool {
        self.actuation_delay != 0.0
            || self.actuator_lag != 0.0
            || self.cable_slack != 0.0
            || self.hysteresis != 0.0
    }

    /// Whether any effect changes the dynamics (needs the multibody formulation).
    pub fn changes_dynamics(&self) -> bool {
        let mut d = self.clone();
        d.actuation_delay = 0.0;
        d.actuator_lag = 0.0;
        d.cable_slack = 0.0;
        d.hysteresis = 0.0;
        d.clock_offset = 0.0;
        d.measurement_frame = [0.0; 6];
        // A list of ones is the same robot as no list, and so on.
        if d.segment_stiffness.iter().all(|&f| f == 1.0) {
            d.segment_stiffness.clear();
        }
        if d.viscoelastic.is_off() {
            d.viscoelastic = Viscoelastic::default();
        }
        if d.rest_bend.iter().all(|u| *u == [0.0, 0.0]) {
            d.rest_bend.clear();
        }
        if d.hole_angle.iter().all(|&a| a == 0.0) {
            d.hole_angle.clear();
        }
        d.terms.retain(|t| !t.is_off());
        !d.is_off()
    }

    /// Bending-stiffness factor of segment `i` (0-based) from
    /// `segment_stiffness` (1 where the list is empty).
    pub fn segment_factor(&self, i: usize) -> f64 {
        self.segment_stiffness.get(i).copied().unwrap_or(1.0)
    }

    /// Rest chord of segment `i` (0-based), m, where `l0` is its
    /// `segment_length`: `natural_length[i]`, or `l0` without the list.
    pub fn rest_chord(&self, i: usize, l0: f64) -> f64 {
        self.natural_length.get(i).copied().unwrap_or(l0)
    }

    /// Rest bending vector of segment `i` (0-based), rad: `rest_bend[i]`,
    /// or straight without the list.
    pub fn rest_bend_of(&self, i: usize) -> [f64; 2] {
        self.rest_bend.get(i).copied().unwrap_or([0.0, 0.0])
    }

    /// Hole-angle error of cable `k` (0-based), rad (0 without the list).
    pub fn hole_angle_of(&self, k: usize) -> f64 {
        self.hole_angle.get(k).copied().unwrap_or(0.0)
    }

    /// Whether any chamber's rest pose differs from straight at L0
    /// (`natural_length` or `rest_bend` given).
    pub fn moves_rest(&self) -> bool {
        !self.natural_length.is_empty() || self.rest_bend.iter().any(|u| *u != [0.0, 0.0])
    }

    /// Where the robot time `t` (s) of a sample stamped `t` by the
    /// measurement's clock lies: t - clock_offset.
    pub fn robot_time(&self, t: f64) -> f64 {
        t - self.clock_offset
    }

    /// The measurement frame as a rigid map from the robot's base frame:
    /// p ↦ R p + t, R = Rz Ry Rx of `measurement_frame`'s angles (rad), t
    /// its offset (m).
    pub fn measurement_isometry(&self) -> nalgebra::IsometryMatrix3<f64> {
        let f = &self.measurement_frame;
        let r = elementary_zyx(f[3], f[4], f[5]);
        nalgebra::IsometryMatrix3::from_parts(
            nalgebra::Translation3::new(f[0], f[1], f[2]),
            nalgebra::Rotation3::from_matrix_unchecked(r),
        )
    }

    /// A guider position in the robot's base frame (m) as the measurement
    /// sees it under `measurement_frame`: Rz Ry Rx p + t.
    pub fn to_measurement_frame(&self, p: [f64; 3]) -> [f64; 3] {
        if self.measurement_frame == [0.0; 6] {
            return p;
        }
        let v = self.measurement_isometry() * nalgebra::Point3::from(p);
        [v.x, v.y, v.z]
    }

    /// A position the measurement reports (m, its frame) in the robot's base
    /// frame: the inverse of [`Effects::to_measurement_frame`], Rᵀ (p − t).
    pub fn from_measurement_frame(&self, p: [f64; 3]) -> [f64; 3] {
        if self.measurement_frame == [0.0; 6] {
            return p;
        }
        let v = self
            .measurement_isometry()
            .inverse_transform_point(&nalgebra::Point3::from(p));
        [v.x, v.y, v.z]
    }

    /// Check the values for `robot` (its guider count, bending damping,
    /// segment lengths and cable count); the error names the file key and
    /// the offending value.
    pub fn validate(&self, robot: &RobotParams) -> Result<(), ParamError> {
        let guiders = robot.guiders;
        let damping_bending = robot.damping_bending;
        check(
            "coulomb_friction",
            self.coulomb_friction,
            (0.0..=2.0).contains(&self.coulomb_friction),
            "a capstan coefficient in [0, 2]",
        )?;
        check(
            "viscous_damping",
            self.viscous_damping,
            self.viscous_damping >= -damping_bending && self.viscous_damping <= 1e12,
            "extra bending damping in N·m·s/rad, from -robot.damping_bending to 1e12",
        )?;
        for s in self.stiffness_scale {
            check(
                "stiffness_scale",
                s,
                s > 0.0 && s <= 100.0,
                "two factors in (0, 100]",
            )?;
        }
        check(
            "cubic_stiffness",
            self.cubic_stiffness,
            self.cubic_stiffness >= 0.0,
            "a hardening coefficient in N·m/rad³, ≥ 0",
        )?;
        check(
            "actuation_delay",
            self.actuation_delay,
            (0.0..=10.0).contains(&self.actuation_delay),
            "a delay in s, in [0, 10]",
        )?;
        check(
            "actuator_lag",
            self.actuator_lag,
            (0.0..=10.0).contains(&self.actuator_lag),
            "a time constant in s, in [0, 10]",
        )?;
        check(
            "cable_slack",
            self.cable_slack,
            self.cable_slack >= 0.0,
            "a dead zone in N, ≥ 0",
        )?;
        check(
            "hysteresis",
            self.hysteresis,
            self.hysteresis >= 0.0,
            "a play half-width in N, ≥ 0",
        )?;
        check(
            "payload_mass",
            self.payload_mass,
            self.payload_mass >= 0.0,
            "a mass in kg, ≥ 0",
        )?;
        if self.payload_guider > guiders {
            return Err(bad(
                "payload_guider",
                self.payload_guider.to_string(),
                &format!("a guider from 1 (bottom) to {guiders} (top), or 0 for the top"),
            ));
        }
        for a in self.base_tilt {
            check(
                "base_tilt",
                a,
                a.abs() <= std::f64::consts::FRAC_PI_2,
                "two angles in rad, each within ±π/2",
            )?;
        }
        for s in self.cable_moment_arm {
            check(
                "cable_moment_arm",
                s,
                (0.2..=3.0).contains(&s),
                "three factors on the hole radius, each in [0.2, 3]",
            )?;
        }
        if !self.segment_stiffness.is_empty() && self.segment_stiffness.len() != guiders {
            return Err(bad(
                "segment_stiffness",
                format!("{} values", self.segment_stiffness.len()),
                &format!("one factor per chamber: {guiders} values (or none)"),
            ));
        }
        for &s in &self.segment_stiffness {
            check(
                "segment_stiffness",
                s,
                (0.2..=5.0).contains(&s),
                "factors on each chamber's EI, each in [0.2, 5]",
            )?;
        }
        check(
            "axial_stiffness_scale",
            self.axial_stiffness_scale,
            (0.05..=20.0).contains(&self.axial_stiffness_scale),
            "a factor on K in [0.05, 20]",
        )?;
        check(
            "mass_scale",
            self.mass_scale,
            (0.1..=10.0).contains(&self.mass_scale),
            "a factor on the guider mass in [0.1, 10]",
        )?;
        check(
            "eq37_friction",
            self.eq37_friction,
            (0.0..1.0).contains(&self.eq37_friction),
            "an extra eq 37 coefficient η in [0, 1) (with robot.friction below 1)",
        )?;
        self.validate_tpu(robot)?;
        for (i, t) in self.terms.iter().enumerate() {
            t.validate(i, robot)?;
        }
        check(
            "clock_offset",
            self.clock_offset,
            self.clock_offset.abs() <= 1.0,
            "a clock offset in s, within ±1",
        )?;
        for (i, v) in self.measurement_frame.iter().enumerate() {
            let (lim, what) = if i < 3 { (0.1, "m") } else { (0.3, "rad") };
            check(
                "measurement_frame",
                *v,
                v.abs() <= lim,
                &format!(
                    "[x, y, z] in m within ±0.1, then [rx, ry, rz] in rad within ±0.3 (element {} is in {what})",
                    i + 1
                ),
            )?;
        }
        Ok(())
    }

    /// The checks of `viscoelastic`, `natural_length`, `rest_bend` and
    /// `hole_angle` against `robot`.
    fn validate_tpu(&self, robot: &RobotParams) -> Result<(), ParamError> {
        let guiders = robot.guiders;
        let ve = &self.viscoelastic;
        check(
            "viscoelastic.ratio",
            ve.ratio,
            (0.05..=1.0).contains(&ve.ratio),
            "a relaxed-to-instantaneous stiffness ratio in [0.05, 1]",
        )?;
        check(
            "viscoelastic.time_constant",
            ve.time_constant,
            (0.001..=100.0).contains(&ve.time_constant),
            "a relaxation time in s, in [0.001, 100]",
        )?;
        let per_chamber = |key: &str, len: usize| -> Result<(), ParamError> {
            if len != 0 && len != guiders {
                return Err(bad(
                    key,
                    format!("{len} values"),
                    &format!("one per chamber: {guiders} values (or none)"),
                ));
            }
            Ok(())
        };
        per_chamber("natural_length", self.natural_length.len())?;
        let l0 = segment_lengths(robot);
        for (i, &c) in self.natural_length.iter().enumerate() {
            let l = l0.get(i).copied().unwrap_or(robot.segment_length);
            check(
                "natural_length",
                c,
                c >= 0.5 * l && c <= 1.5 * l,
                &format!(
                    "a rest chord in m within 0.5-1.5 times the segment length (chamber {} has L0 = {} m)",
                    i + 1,
                    crate::text::num(l)
                ),
            )?;
        }
        per_chamber("rest_bend", self.rest_bend.len())?;
        for (i, u) in self.rest_bend.iter().enumerate() {
            let norm = (u[0] * u[0] + u[1] * u[1]).sqrt();
            if !(u[0].is_finite() && u[1].is_finite() && norm <= 1.0) {
                return Err(bad(
                    "rest_bend",
                    format!("[{}, {}]", crate::text::num(u[0]), crate::text::num(u[1])),
                    &format!(
                        "[u_x, u_y] in rad with |u| ≤ 1 for every chamber (chamber {} is not)",
                        i + 1
                    ),
                ));
            }
        }
        let cables = robot.cable_count();
        if !self.hole_angle.is_empty() && self.hole_angle.len() != cables {
            return Err(bad(
                "hole_angle",
                format!("{} values", self.hole_angle.len()),
                &format!("one angle per cable: {cables} values (or none)"),
            ));
        }
        for &a in &self.hole_angle {
            check(
                "hole_angle",
                a,
                a.abs() <= std::f64::consts::FRAC_PI_3,
                "angles in rad, each within ±π/3",
            )?;
        }
        Ok(())
    }

    /// The payload's guider, 1-based, for a robot of `guiders` guiders.
    pub fn payload_guider_index(&self, guiders: usize) -> usize {
        if self.payload_guider == 0 {
            guiders
        } else {
            self.payload_guider
        }
    }

    /// The gravity vector in the base frame under `base_tilt`, m/s².
    pub fn tilted_gravity(&self, g: [f64; 3]) -> [f64; 3] {
        if self.base_tilt == [0.0, 0.0] {
            return g;
        }
        let (sx, cx) = self.base_tilt[0].sin_cos();
        let (sy, cy) = self.base_tilt[1].sin_cos();
        let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
        let ry = nalgebra::Matrix3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
        // Ry Rx as the product of the elementary rotations (not nalgebra's
        // `Rotation3::from_euler_angles(x, y, 0)`: see `elementary_zyx`).
        let r = ry * rx;
        let v = r.transpose() * nalgebra::Vector3::from(g);
        [v.x, v.y, v.z]
    }
}

/// Rz(z) Ry(y) Rx(x) as the product of the three elementary rotations
/// (nalgebra's 3x3 product, left to right).
///
/// Not nalgebra's `Rotation3::from_euler_angles(x, y, z)` (nalgebra 0.35,
/// `geometry/rotation_specialization.rs`), which writes each entry of the
/// same product as a closed form: the values are equal, but where an entry
/// is zero the signs differ, e.g. its (1, 0) entry at z = 0 is
/// sin z · cos y = −0 for cos y < 0 where the product gives +0 (the test
/// below checks both over 10⁵ angle triples), and the results must not
/// change by one bit.
fn elementary_zyx(x: f64, y: f64, z: f64) -> nalgebra::Matrix3<f64> {
    let (sx, cx) = x.sin_cos();
    let (sy, cy) = y.sin_cos();
    let (sz, cz) = z.sin_cos();
    let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
    let ry = nalgebra::Matrix3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
    let rz = nalgebra::Matrix3::new(cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// `segment_length` of every segment of `robot`, m (its sections', where it
/// has sections whose guider counts add up; else the robot's own).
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

/// The input-side effects as a filter with memory, stepped once per
/// integration step: delay, then lag, then play (hysteresis), then dead zone
/// (slack), on every cable's motor force. Identity (returns its input
/// unchanged) when they are all off.
#[derive(Clone, Debug)]
pub struct InputShaper {
    delay: f64,
    lag: f64,
    slack: f64,
    play: f64,
    active: bool,
    /// (time, command) of past steps, oldest first, enough to cover the delay.
    history: VecDeque<(f64, Vec<f64>)>,
    /// The command before the first step (the robot's past), N.
    before: Vec<f64>,
    lag_state: Vec<f64>,
    play_state: Vec<f64>,
    /// The step of the latest [`InputShaper::apply`], s: the past's command
    /// is taken to hold until one step before the first one, and the delayed
    /// command is linear in between.
    dt: f64,
}

/// `v` padded with zeros to `len` entries.
fn padded(v: &[f64], len: usize) -> Vec<f64> {
    let mut out = v.to_vec();
    if out.len() < len {
        out.resize(len, 0.0);
    }
    out
}

impl InputShaper {
    /// A shaper whose past (t < 0) held the motor forces `past` (N, one per
    /// cable): the forces of the initial equilibrium (zeros when the run
    /// starts under gravity).
    pub fn new(e: &Effects, past: impl Into<Vec<f64>>) -> Self {
        let past: Vec<f64> = past.into().into_iter().map(|f| f.max(0.0)).collect();
        let play_state = past.iter().map(|u| (u - e.hysteresis).max(0.0)).collect();
        Self {
            delay: e.actuation_delay,
            lag: e.actuator_lag,
            slack: e.cable_slack,
            play: e.hysteresis,
            active: e.shapes_inputs(),
            history: VecDeque::new(),
            lag_state: past.clone(),
            before: past,
            play_state,
            dt: 0.0,
        }
    }

    /// Whether the shaper changes anything.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// The forces the robot felt in its past (for the initial equilibrium), N.
    pub fn past_output(&self) -> Vec<f64> {
        if !self.active {
            return self.before.clone();
        }
        self.play_state
            .iter()
            .map(|y| (y - self.slack).max(0.0))
            .collect()
    }

    /// The command at time `t` (s) seen through the delay, `len` entries.
    fn delayed(&self, t: f64, len: usize) -> Vec<f64> {
        let td = t - self.delay;
        let Some(first) = self.history.front() else {
            return padded(&self.before, len);
        };
        if td < first.0 {
            // Between the past (held until one step before the first
            // command) and the first command, linear like the steps after
            // it: a delay of a fraction of a step moves the command by that
            // fraction, and one of 1e-300 s changes nothing.
            let start = first.0 - self.dt;
            if self.dt > 0.0 && td > start {
                let s = (td - start) / self.dt;
                let (a, b) = (padded(&self.before, len), padded(&first.1, len));
                return (0..len).map(|k| a[k] + s * (b[k] - a[k])).collect();
            }
            return padded(&self.before, len);
        }
        // Piecewise linear between the step commands: continuous in the delay.
        for w in self.history.iter().zip(self.history.iter().skip(1)) {
            let ((t0, a), (t1, b)) = (w.0, w.1);
            if td <= *t1 {
                let s = if t1 > t0 { (td - t0) / (t1 - t0) } else { 1.0 };
                let (a, b) = (padded(a, len), padded(b, len));
                return (0..len)
                    .map(|k| a[k] + s.clamp(0.0, 1.0) * (b[k] - a[k]))
                    .collect();
            }
        }
        padded(
            self.history
                .back()
                .map(|h| &h.1[..])
                .unwrap_or(&self.before),
            len,
        )
    }

    /// The motor forces the dynamics see over the step [t, t + dt] (N), given
    /// the commanded ones. Call once per step, in time order.
    pub fn apply(&mut self, t: f64, dt: f64, command: impl Into<Vec<f64>>) -> Vec<f64> {
        let command: Vec<f64> = command.into();
        // Non-finite commands pass through for the model to reject.
        if !self.active || command.iter().any(|f| !f.is_finite()) {
            return command;
        }
        let len = command.len().max(self.before.len());
        let command = padded(&command, len)
            .into_iter()
            .map(|f| f.max(0.0))
            .collect::<Vec<_>>();
        let mut u = command.clone();
        self.dt = dt;
        if self.delay > 0.0 {
            self.history.push_back((t, command));
            // Keep one entry at or before t - delay.
            while self.history.len() > 2 && self.history[1].0 <= t - self.delay {
                self.history.pop_front();
            }
            u = self.delayed(t, len);
        }
        if self.lag > 0.0 {
            let a = (-dt / self.lag).exp();
            if self.lag_state.len() < len {
                self.lag_state.resize(len, 0.0);
            }
            for k in 0..len {
                self.lag_state[k] = u[k] + (self.lag_state[k] - u[k]) * a;
            }
            u.copy_from_slice(&self.lag_state[..len]);
        }
        if self.play > 0.0 {
            if self.play_state.len() < len {
                self.play_state.resize(len, 0.0);
            }
            for k in 0..len {
                self.play_state[k] = self.play_state[k].clamp(u[k] - self.play, u[k] + self.play);
            }
            u.copy_from_slice(&self.play_state[..len]);
        }
        u.into_iter().map(|f| (f - self.slack).max(0.0)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A command that steps from the past's 0 N to 10 N at t = 0, seen
    /// through a delay `d`: the shaped command is piecewise linear between
    /// step commands (the past held until t = -dt), so at t = 0 it reads
    /// 10·(1 - d/dt) N. Exact in floating point for these fractions.
    #[test]
    fn a_delay_of_a_fraction_of_a_step_is_interpolated() {
        let dt = 0.001;
        let first = |d: f64| {
            let e = Effects {
                actuation_delay: d,
                ..Effects::default()
            };
            let mut s = InputShaper::new(&e, vec![0.0]);
            let u0 = s.apply(0.0, dt, vec![10.0])[0];
            let u1 = s.apply(dt, dt, vec![10.0])[0];
            (u0, u1)
        };
        // 1e-300 s is no delay at all.
        assert_eq!(first(1e-300), (10.0, 10.0));
        // A whole step: the past for one step, then the command.
        assert_eq!(first(dt), (0.0, 10.0));
        // A quarter step: a quarter of the way back towards the past.
        let (u0, u1) = first(dt / 4.0);
        assert!((u0 - 7.5).abs() < 1e-9, "{u0}");
        assert_eq!(u1, 10.0);
    }
    /// 10⁵ angle triples: uniform in (-π, π), one in six replaced by an
    /// edge value (±0, ±π/2, ±π, a subnormal, the ±0.3 rad bound).
    fn angle_triples() -> Vec<[f64; 3]> {
        use rand::{Rng, SeedableRng};
        let edges = [
            0.0,
            -0.0,
            std::f64::consts::FRAC_PI_2,
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::PI,
            -std::f64::consts::PI,
            5e-324,
            0.3,
            -0.3,
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
        (0..100_000)
            .map(|_| {
                std::array::from_fn(|_| {
                    if rng.random_range(0..6) == 0 {
                        edges[rng.random_range(0..edges.len())]
                    } else {
                        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
                    }
                })
            })
            .collect()
    }

    /// What `elementary_zyx`'s doc says of nalgebra's
    /// `Rotation3::from_euler_angles`: equal values over [`angle_triples`]
    /// (exact `==`), and yet a different sign of some zero entry for some
    /// of them (reference: `elementary_zyx`; if the second assertion fails,
    /// nalgebra's form agrees bit for bit and may replace it).
    #[test]
    fn nalgebra_euler_angles_differ_from_the_product_only_in_signed_zeros() {
        let mut sign_only = 0;
        for [x, y, z] in angle_triples() {
            let ours = elementary_zyx(x, y, z);
            let theirs = *nalgebra::Rotation3::from_euler_angles(x, y, z).matrix();
            assert_eq!(ours, theirs, "({x:e}, {y:e}, {z:e})");
            if ours
                .iter()
                .zip(theirs.iter())
                .any(|(a, b)| a.to_bits() != b.to_bits())
            {
                sign_only += 1;
            }
        }
        assert!(
            sign_only > 0,
            "nalgebra's Euler angles now match bit for bit"
        );
    }
}
