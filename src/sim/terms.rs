//! Generalised-force terms: the `[[effects.term]]` entries of a scenario.
//!
//! A term is not a named effect but a place and a form: a generalised force
//! added to one coordinate of one or more chambers, a gain on a cable's
//! tension fed into a chamber coordinate, or a constant force on one guider
//! from a given time on. The discrepancy workflow's dictionary
//! (`docs/discrepancy.md`, "Discovery") is made of them, and writes the ones
//! it finds into `augmented.toml`, so the simulator runs them like any other
//! effect. Multibody formulation only (its four coordinates per chamber).
//!
//! With x the coordinate's displacement from its rest value (rad for the
//! bends u_x, u_y, toward the chamber's x and y axes, and the twist ψ, m for
//! the chord C) and v its rate, a
//! chamber term adds to the coordinate's generalised force (N·m for the
//! angles, N for the chord):
//!
//! | kind            | force            | unit of `value` (angle / chord)   |
//! |-----------------|------------------|-----------------------------------|
//! | `constant`      | value            | N·m / N                           |
//! | `linear`        | value · x        | N·m/rad / N/m                     |
//! | `cubic`         | value · x³       | N·m/rad³ / N/m³                   |
//! | `velocity`      | value · v        | N·m·s/rad / N·s/m                 |
//! | `sign_velocity` | value · tanh(v/w) | N·m / N                          |
//! | `tension`       | value · r_k · T_k (angles), value · T_k (chord) | dimensionless |
//!
//! w is [`SIGN_WIDTH_ANGLE`] or [`SIGN_WIDTH_CHORD`]; T_k is cable k's tension
//! in the chamber's span (N) and r_k its hole radius there (m), so a
//! `tension` gain is a fraction of the cable's own moment (or pull).

use super::error::ParamError;
use super::params::RobotParams;
use serde::{Deserialize, Serialize};

/// Rate of an angle (rad/s) at which a `sign_velocity` term reaches tanh(1)
/// = 76% of its value: sharp at the rates of a step response (0.1-1 rad/s),
/// smooth enough to keep the equations non-stiff at a 1-2 ms step (like the
/// capstan friction's [`super::effects::COULOMB_SLIP_SPEED`]).
pub const SIGN_WIDTH_ANGLE: f64 = 0.05;

/// Rate of a chord (m/s) at which a `sign_velocity` term reaches 76% of its
/// value: [`SIGN_WIDTH_ANGLE`] times a 10 mm lever.
pub const SIGN_WIDTH_CHORD: f64 = 5e-4;

/// Largest |value| of a term, in its own unit, and largest force component
/// of a `force` term, N: far beyond any robot of this size, small enough to
/// keep the model finite.
pub const MAX_TERM_VALUE: f64 = 1e6;

/// The form of a term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TermKind {
    Constant,
    Linear,
    Cubic,
    Velocity,
    SignVelocity,
    Tension,
    Force,
}

impl TermKind {
    pub fn as_str(self) -> &'static str {
        match self {
            TermKind::Constant => "constant",
            TermKind::Linear => "linear",
            TermKind::Cubic => "cubic",
            TermKind::Velocity => "velocity",
            TermKind::SignVelocity => "sign_velocity",
            TermKind::Tension => "tension",
            TermKind::Force => "force",
        }
    }
}

/// A chamber coordinate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dof {
    /// Bend toward the chamber's x axis (in its x-z plane), u_x (rad).
    BendX,
    /// Bend toward its y axis (in its y-z plane), u_y (rad).
    BendY,
    /// Twist ψ (rad).
    Twist,
    /// Chord C (m).
    Axial,
}

impl Dof {
    pub const ALL: [Dof; 4] = [Dof::BendX, Dof::BendY, Dof::Twist, Dof::Axial];

    /// Index of the coordinate within a chamber's (u_x, u_y, ψ, C).
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Dof::BendX => "bend_x",
            Dof::BendY => "bend_y",
            Dof::Twist => "twist",
            Dof::Axial => "axial",
        }
    }

    /// In words, for reports.
    pub fn words(self) -> &'static str {
        match self {
            Dof::BendX => "bend toward x",
            Dof::BendY => "bend toward y",
            Dof::Twist => "twist",
            Dof::Axial => "axial",
        }
    }

    /// Whether the coordinate is an angle (rad) rather than a length (m).
    pub fn is_angle(self) -> bool {
        self != Dof::Axial
    }
}

/// One `[[effects.term]]` entry; see the module doc for what each kind adds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Term {
    pub kind: TermKind,
    /// The chamber it acts on, 1 (bottom) to n (top); or `chambers`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chamber: Option<usize>,
    /// The first and last chamber it acts on (inclusive), the same value on
    /// each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chambers: Option<[usize; 2]>,
    /// The coordinate (chamber and tension terms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dof: Option<Dof>,
    /// The cable whose tension is fed in, 1-based (`tension` terms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cable: Option<usize>,
    /// The gain (chamber and tension terms), in the unit of its kind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The guider a `force` term pushes, 1 (bottom) to n (top).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guider: Option<usize>,
    /// A `force` term's force on the guider's centre, world frame, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<[f64; 3]>,
    /// When a `force` term switches on, s (it acts from the step that starts
    /// at or after this time to the end of the run; 0 = from the start,
    /// the initial equilibrium included).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub from: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Term {
    /// A chamber term of `kind` on chambers `first..=last` (1-based).
    pub fn chamber(kind: TermKind, first: usize, last: usize, dof: Dof, value: f64) -> Self {
        let (chamber, chambers) = if first == last {
            (Some(first), None)
        } else {
            (None, Some([first, last]))
        };
        Self {
            kind,
            chamber,
            chambers,
            dof: Some(dof),
            cable: None,
            value: Some(value),
            guider: None,
            force: None,
            from: 0.0,
        }
    }

    /// Cable `cable`'s tension (1-based) into `dof` of chambers
    /// `first..=last`, with gain `value`.
    pub fn tension(cable: usize, first: usize, last: usize, dof: Dof, value: f64) -> Self {
        Self {
            cable: Some(cable),
            ..Self::chamber(TermKind::Tension, first, last, dof, value)
        }
    }

    /// A force `force` (N, world frame) on guider `guider` (1-based) from
    /// `from` s on.
    pub fn force(guider: usize, force: [f64; 3], from: f64) -> Self {
        Self {
            kind: TermKind::Force,
            chamber: None,
            chambers: None,
            dof: None,
            cable: None,
            value: None,
            guider: Some(guider),
            force: Some(force),
            from,
        }
    }

    /// The chambers it acts on, 1-based and inclusive (`chamber` or
    /// `chambers`); `None` for a `force` term or when neither is given.
    pub fn range(&self) -> Option<(usize, usize)> {
        match (self.chamber, self.chambers) {
            (Some(c), None) => Some((c, c)),
            (None, Some([a, b])) => Some((a, b)),
            _ => None,
        }
    }

    /// Where it acts, in words: "chamber 2", "chambers 1-5", "guider 5".
    pub fn place(&self) -> String {
        if self.kind == TermKind::Force {
            return format!("guider {}", self.guider.unwrap_or(0));
        }
        let ch = match self.range() {
            Some((a, b)) if a == b => format!("chamber {a}"),
            Some((a, b)) => format!("chambers {a}-{b}"),
            None => "no chamber".into(),
        };
        match self.cable {
            Some(k) => format!("cable {k} into {ch}"),
            None => ch,
        }
    }

    /// A short name for reports and the search: `axial.constant@chamber 1`,
    /// `bend_y.tension@cable 3 into chambers 1-5`,
    /// `force@guider 5 from 8 s`.
    pub fn name(&self) -> String {
        match self.kind {
            TermKind::Force => format!(
                "force@guider {} from {} s",
                self.guider.unwrap_or(0),
                crate::text::num(self.from)
            ),
            k => format!(
                "{}.{}@{}",
                self.dof.map_or("?", |d| d.as_str()),
                k.as_str(),
                self.place()
            ),
        }
    }

    /// The unit of `value` (or of `force`), for reports.
    pub fn unit(&self) -> &'static str {
        let angle = self.dof.is_none_or(|d| d.is_angle());
        match (self.kind, angle) {
            (TermKind::Force, _) => "N",
            (TermKind::Tension, _) => "",
            (TermKind::Constant | TermKind::SignVelocity, true) => "N·m",
            (TermKind::Constant | TermKind::SignVelocity, false) => "N",
            (TermKind::Linear, true) => "N·m/rad",
            (TermKind::Linear, false) => "N/m",
            (TermKind::Cubic, true) => "N·m/rad³",
            (TermKind::Cubic, false) => "N/m³",
            (TermKind::Velocity, true) => "N·m·s/rad",
            (TermKind::Velocity, false) => "N·s/m",
        }
    }

    /// Whether the term adds nothing (a zero gain or force).
    pub fn is_off(&self) -> bool {
        match self.kind {
            TermKind::Force => self.force.is_none_or(|f| f == [0.0; 3]),
            _ => self.value.is_none_or(|v| v == 0.0),
        }
    }

    /// Check the entry against `robot` (its chamber, guider and cable
    /// counts); `i` is its 0-based index, for the key the error names
    /// (`effects.term[i].chamber`).
    pub fn validate(&self, i: usize, robot: &RobotParams) -> Result<(), ParamError> {
        let key = |k: &str| format!("effects.term[{i}].{k}");
        let bad = |k: &str, value: String, expected: String| ParamError {
            key: key(k),
            value,
            expected,
        };
        let n = robot.guiders;
        let nc = robot.cable_count();
        let finite_value = |v: f64, k: &str| -> Result<(), ParamError> {
            if v.is_finite() && v.abs() <= MAX_TERM_VALUE {
                Ok(())
            } else {
                Err(bad(
                    k,
                    crate::text::num(v),
                    format!(
                        "a finite number within ±{}",
                        crate::text::num(MAX_TERM_VALUE)
                    ),
                ))
            }
        };
        let kind = self.kind.as_str();
        if self.kind == TermKind::Force {
            for (k, given) in [
                ("chamber", self.chamber.is_some()),
                ("chambers", self.chambers.is_some()),
                ("dof", self.dof.is_some()),
                ("cable", self.cable.is_some()),
                ("value", self.value.is_some()),
            ] {
                if given {
                    return Err(bad(
                        k,
                        "given".into(),
                        "no such key on a `force` term (it takes guider, force and from)".into(),
                    ));
                }
            }
            match self.guider {
                Some(g) if (1..=n).contains(&g) => {}
                g => {
                    return Err(bad(
                        "guider",
                        g.map_or("missing".into(), |g| g.to_string()),
                        format!("the guider pushed, 1 (bottom) to {n} (top)"),
                    ));
                }
            }
            let Some(f) = self.force else {
                return Err(bad(
                    "force",
                    "missing".into(),
                    "[fx, fy, fz] in N (world frame)".into(),
                ));
            };
            for v in f {
                finite_value(v, "force")?;
            }
            if !(self.from.is_finite() && self.from >= 0.0) {
                return Err(bad(
                    "from",
                    crate::text::num(self.from),
                    "a switch-on time in s, ≥ 0".into(),
                ));
            }
            return Ok(());
        }
        for (k, given) in [
            ("guider", self.guider.is_some()),
            ("force", self.force.is_some()),
            ("from", self.from != 0.0),
        ] {
            if given {
                return Err(bad(
                    k,
                    "given".into(),
                    format!(
                        "no such key on a `{kind}` term (it takes chamber or chambers, dof, {}value)",
                        if self.kind == TermKind::Tension {
                            "cable, "
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        let (a, b) = match (self.chamber, self.chambers) {
            (Some(c), None) => (c, c),
            (None, Some([a, b])) => (a, b),
            (Some(_), Some(_)) => {
                return Err(bad(
                    "chambers",
                    "given with chamber".into(),
                    "one of chamber = i or chambers = [first, last]".into(),
                ));
            }
            (None, None) => {
                return Err(bad(
                    "chamber",
                    "missing".into(),
                    format!("chamber = i or chambers = [first, last], chambers 1 to {n}"),
                ));
            }
        };
        if !(1 <= a && a <= b && b <= n) {
            let (k, v) = if self.chamber.is_some() {
                ("chamber", a.to_string())
            } else {
                ("chambers", format!("[{a}, {b}]"))
            };
            return Err(bad(
                k,
                v,
                format!("chambers of this robot, 1 (bottom) to {n} (top), first ≤ last"),
            ));
        }
        if self.dof.is_none() {
            return Err(bad(
                "dof",
                "missing".into(),
                "the chamber coordinate: bend_x, bend_y, twist or axial".into(),
            ));
        }
        match (self.kind, self.cable) {
            (TermKind::Tension, Some(k)) if (1..=nc).contains(&k) => {}
            (TermKind::Tension, k) => {
                return Err(bad(
                    "cable",
                    k.map_or("missing".into(), |k| k.to_string()),
                    format!("the cable whose tension is fed in, 1 to {nc}"),
                ));
            }
            (_, Some(_)) => {
                return Err(bad(
                    "cable",
                    "given".into(),
                    format!("no such key on a `{kind}` term (only `tension` terms take a cable)"),
                ));
            }
            _ => {}
        }
        match self.value {
            Some(v) => finite_value(v, "value"),
            None => Err(bad(
                "value",
                "missing".into(),
                format!("the term's gain, in {}", {
                    let u = self.unit();
                    if u.is_empty() { "a fraction" } else { u }
                }),
            )),
        }
    }
}

/// A chamber or tension term as the multibody dynamics applies it.
#[derive(Clone, Debug, PartialEq)]
pub struct ChamberTerm {
    pub kind: TermKind,
    /// Chambers, 0-based, inclusive.
    pub first: usize,
    pub last: usize,
    /// Coordinate index within a chamber.
    pub dof: usize,
    /// The cable, 0-based (`tension` terms).
    pub cable: usize,
    pub value: f64,
    /// Lever of a `tension` term on each chamber `first..=last`: the cable's
    /// hole radius r_k (m) for an angle, 1 for the chord.
    pub lever: Vec<f64>,
    /// The sign width w (rad/s or m/s).
    pub width: f64,
}

impl ChamberTerm {
    /// The generalised force on chamber `i` (0-based) at displacement `x`
    /// from rest and rate `v`, with `tension` the cable's tension in that
    /// chamber's span (N).
    #[inline]
    pub fn force(&self, i: usize, x: f64, v: f64, tension: f64) -> f64 {
        match self.kind {
            TermKind::Constant => self.value,
            TermKind::Linear => self.value * x,
            TermKind::Cubic => self.value * x * x * x,
            TermKind::Velocity => self.value * v,
            TermKind::SignVelocity => self.value * (v / self.width).tanh(),
            TermKind::Tension => self.value * self.lever[i - self.first] * tension,
            TermKind::Force => 0.0,
        }
    }
}

/// The chamber and tension terms of `terms`, compiled; `hole_radius(i, k)`
/// is cable k's hole radius at the top of chamber i (0-based), m.
pub fn compile(terms: &[Term], hole_radius: impl Fn(usize, usize) -> f64) -> Vec<ChamberTerm> {
    terms
        .iter()
        .filter(|t| t.kind != TermKind::Force && !t.is_off())
        .filter_map(|t| {
            let (a, b) = t.range()?;
            let dof = t.dof?;
            let cable = t.cable.unwrap_or(1).saturating_sub(1);
            let lever = (a - 1..b)
                .map(|i| {
                    if dof.is_angle() {
                        hole_radius(i, cable)
                    } else {
                        1.0
                    }
                })
                .collect();
            Some(ChamberTerm {
                kind: t.kind,
                first: a - 1,
                last: b - 1,
                dof: dof.index(),
                cable,
                value: t.value?,
                lever,
                width: if dof.is_angle() {
                    SIGN_WIDTH_ANGLE
                } else {
                    SIGN_WIDTH_CHORD
                },
            })
        })
        .collect()
}
