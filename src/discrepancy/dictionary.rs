//! The discovery dictionary: generalised-force terms that no library effect
//! names, generated for a robot ([`crate::sim::terms`]), each with the
//! search parameters the workflow fits and the physical reading of a fitted
//! value (`docs/discrepancy.md`, "Discovery").
//!
//! - Per chamber i and coordinate (bend about x, bend about y, twist,
//!   axial): a constant, a term proportional to the coordinate's
//!   displacement from rest, one to its cube, one to its rate, and a smooth
//!   sign of its rate. The same five on every chamber at once.
//! - Per cable k and chamber i: cable k's tension into each coordinate of
//!   chamber i, and into every chamber at once.
//! - Per guider j: a constant force (three components) from the start of
//!   the run, and from each switch-on time given (the onset of the
//!   discrepancy).

use super::library::ParamSpec;
use crate::sim::terms::{Dof, Term, TermKind};
use crate::sim::{Model, multibody::MbConsts};

/// The chamber forms of the dictionary, in the order it lists them.
pub const CHAMBER_FORMS: [TermKind; 5] = [
    TermKind::Constant,
    TermKind::Linear,
    TermKind::Cubic,
    TermKind::Velocity,
    TermKind::SignVelocity,
];

/// Typical size of a guider force term's component, N: a tenth of a newton,
/// about a quarter of a 42 g guider's weight.
pub const FORCE_SCALE: f64 = 0.1;

/// Typical size of a tension gain: a tenth of the cable's own moment (holes
/// about 6° off, or a moment arm 10% off).
pub const TENSION_SCALE: f64 = 0.1;

/// One entry of the dictionary: a term (its values zero) and its fitted
/// parameters (one gain, or the three components of a force).
#[derive(Clone, Debug)]
pub struct Entry {
    pub term: Term,
    pub params: Vec<ParamSpec>,
    /// The chamber terms whose sum this one is (its chambers one by one),
    /// empty for a term on one chamber, a force or a tension into one
    /// chamber. The screening builds its column from theirs.
    pub parts: Vec<usize>,
}

/// Spring rate (N·m/rad or N/m) and damping (N·m·s/rad or N·s/m) of
/// coordinate `dof` of chamber `i` (0-based).
fn rates(c: &MbConsts, i: usize, dof: Dof) -> (f64, f64) {
    let k = c.joint_k(i)[dof.index()];
    let d = c.joint_of(i).d[dof.index()];
    (k, d)
}

/// The parameter of a chamber term of `kind` on `dof` with spring rate `k`
/// and damping `d`.
fn chamber_param(
    name: String,
    kind: TermKind,
    dof: Dof,
    k: f64,
    d: f64,
    unit: &'static str,
) -> ParamSpec {
    let angle = dof.is_angle();
    // Typical displacement and rate of the coordinate on this robot: a
    // degree of bend or twist, a millimetre of chord.
    let x = if angle { 0.02 } else { 1e-3 };
    let (scale, bounds, by) = match kind {
        TermKind::Constant => (
            k * x,
            (-50.0 * k * x, 50.0 * k * x),
            "any pose: a constant offset shows in every static pose",
        ),
        TermKind::Linear => (
            0.1 * k,
            (-5.0 * k, 0.8 * k),
            "poses at several loads (the offset grows with the displacement)",
        ),
        TermKind::Cubic => {
            let xl = if angle { 0.2 } else { 2e-3 };
            let s = 0.1 * k / (xl * xl);
            (
                s,
                (-100.0 * s, 10.0 * s),
                "large and small displacements (a term that grows with the cube)",
            )
        }
        TermKind::Velocity => {
            let s = if d > 0.0 { 0.5 * d } else { 1e-3 * k };
            (
                s,
                (-100.0 * s, 0.8 * d.max(0.0)),
                "transients (the response to steps and pushes)",
            )
        }
        TermKind::SignVelocity => {
            let s = 0.25 * k * x;
            (
                s,
                (-50.0 * s, 50.0 * s),
                "motion reversals (loading, then unloading)",
            )
        }
        TermKind::Tension | TermKind::Force => unreachable!("not a chamber form"),
    };
    ParamSpec {
        name,
        unit,
        off: 0.0,
        scale,
        starts: Vec::new(),
        bounds,
        prior_sd: None,
        identified_by: by.into(),
    }
}

/// The dictionary for `model` (multibody formulation; empty for the paper
/// formulation), with guider forces switched on at t = 0 and at each time
/// of `switch_on` (s).
pub fn dictionary(model: &Model, switch_on: &[f64]) -> Vec<Entry> {
    let Some(c) = model.multibody_consts() else {
        return Vec::new();
    };
    let n = model.guiders();
    let nc = model.cable_count();
    let mut out: Vec<Entry> = Vec::new();
    let one = |term: Term, params: Vec<ParamSpec>| Entry {
        term,
        params,
        parts: Vec::new(),
    };
    for dof in Dof::ALL {
        for kind in CHAMBER_FORMS {
            let first = out.len();
            for i in 1..=n {
                let t = Term::chamber(kind, i, i, dof, 0.0);
                let (k, d) = rates(c, i - 1, dof);
                let p = chamber_param(t.name(), kind, dof, k, d, t.unit());
                out.push(one(t, vec![p]));
            }
            if n > 1 {
                // Every chamber at once: the sizes of the first chamber's.
                let t = Term::chamber(kind, 1, n, dof, 0.0);
                let (k, d) = rates(c, 0, dof);
                let p = chamber_param(t.name(), kind, dof, k, d, t.unit());
                out.push(Entry {
                    term: t,
                    params: vec![p],
                    parts: (first..first + n).collect(),
                });
            }
        }
    }
    for cable in 1..=nc {
        for dof in Dof::ALL {
            let first = out.len();
            for i in 1..=n {
                let t = Term::tension(cable, i, i, dof, 0.0);
                out.push(one(t.clone(), vec![tension_param(&t)]));
            }
            if n > 1 {
                let t = Term::tension(cable, 1, n, dof, 0.0);
                out.push(Entry {
                    params: vec![tension_param(&t)],
                    term: t,
                    parts: (first..first + n).collect(),
                });
            }
        }
    }
    let mut times = vec![0.0];
    for &t in switch_on {
        if t.is_finite() && t > 0.0 && !times.iter().any(|s| (s - t).abs() < 1e-9) {
            times.push(t);
        }
    }
    for &from in &times {
        for g in 1..=n {
            let t = Term::force(g, [0.0; 3], from);
            let name = t.name();
            let params = ["x", "y", "z"]
                .iter()
                .map(|a| ParamSpec {
                    name: format!("{name}[{a}]"),
                    unit: "N",
                    off: 0.0,
                    scale: FORCE_SCALE,
                    starts: Vec::new(),
                    bounds: (-50.0 * FORCE_SCALE, 50.0 * FORCE_SCALE),
                    prior_sd: None,
                    identified_by: format!(
                        "the poses after {} s, with the guider's position measured",
                        crate::text::num(from)
                    ),
                })
                .collect();
            out.push(one(t, params));
        }
    }
    out
}

fn tension_param(t: &Term) -> ParamSpec {
    ParamSpec {
        name: t.name(),
        unit: "",
        off: 0.0,
        scale: TENSION_SCALE,
        starts: Vec::new(),
        bounds: (-1.0, 1.0),
        prior_sd: None,
        identified_by: format!(
            "pulls of cable {} alone, in several directions of bend",
            t.cable.unwrap_or(0)
        ),
    }
}

/// `term` with its fitted values `x` (one gain, or a force's three
/// components).
pub fn with_values(term: &Term, x: &[f64]) -> Term {
    let mut t = term.clone();
    if t.kind == TermKind::Force {
        let mut f = [0.0; 3];
        for (a, v) in f.iter_mut().zip(x) {
            *a = *v;
        }
        t.force = Some(f);
    } else {
        t.value = x.first().copied();
    }
    t
}

/// The values of `term` as parameters (the inverse of [`with_values`]).
pub fn values(term: &Term) -> Vec<f64> {
    match term.kind {
        TermKind::Force => term.force.unwrap_or([0.0; 3]).to_vec(),
        _ => vec![term.value.unwrap_or(0.0)],
    }
}

/// The physical reading of a fitted term on `model`, in words, with the
/// library effect that says the same where there is one: "a natural length
/// of 51.0 mm instead of 57.0 mm (the library's `natural_length`)".
pub fn reading(term: &Term, model: &Model) -> String {
    let num = crate::text::num;
    let Some(c) = model.multibody_consts() else {
        return String::new();
    };
    let n = model.guiders();
    let all = term.range() == Some((1, n)) && n > 1;
    let (a, _) = term.range().unwrap_or((1, 1));
    let i = a - 1;
    let v = term.value.unwrap_or(0.0);
    let every = if all {
        "every chamber's"
    } else {
        "the chamber's"
    };
    match (term.kind, term.dof) {
        (TermKind::Force, _) => {
            let f = term.force.unwrap_or([0.0; 3]);
            let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            format!(
                "an unmodelled load or contact: {} N on guider {} from {} s ([{}, {}, {}] N)",
                num(round3(norm)),
                term.guider.unwrap_or(0),
                num(term.from),
                num(round3(f[0])),
                num(round3(f[1])),
                num(round3(f[2]))
            )
        }
        (TermKind::Constant, Some(Dof::Axial)) => {
            let (k, _) = rates(c, i, Dof::Axial);
            let rest = model.rest_chord(i);
            format!(
                "{every} rest chord at {} mm instead of {} mm (the library's `natural_length`)",
                num(round3((rest + v / k) * 1e3)),
                num(round3(rest * 1e3))
            )
        }
        (TermKind::Constant, Some(d)) => {
            let (k, _) = rates(c, i, d);
            let what = if d == Dof::Twist {
                "a pre-twist".to_string()
            } else {
                format!("a rest {} (the library's `rest_bend`)", d.words())
            };
            format!(
                "{what} of {} rad ({}°) in {}",
                num(round3(v / k)),
                num(round3((v / k).to_degrees())),
                if all { "every chamber" } else { "that chamber" }
            )
        }
        (TermKind::Linear, Some(d)) => {
            let (k, _) = rates(c, i, d);
            let lib = match (d, all) {
                (Dof::Axial, true) => " (the library's `axial_stiffness_scale`)",
                (Dof::Axial, false) => "",
                (Dof::Twist, _) => "",
                (_, true) => " (the library's `stiffness_scale`)",
                (_, false) => " (the library's `segment_stiffness`)",
            };
            format!(
                "{every} {} stiffness × {}{lib}",
                d.words(),
                num(round3(1.0 - v / k))
            )
        }
        (TermKind::Cubic, Some(d)) => format!(
            "{} {} spring that {} with the displacement (k3 = {}{}; the library's `cubic_stiffness` for bends)",
            if all { "every chamber's" } else { "a" },
            d.words(),
            if v < 0.0 { "hardens" } else { "softens" },
            num(round3(-v)),
            if d.is_angle() {
                " N·m/rad³"
            } else {
                " N/m³"
            }
        ),
        (TermKind::Velocity, Some(d)) => {
            let (_, dd) = rates(c, i, d);
            format!(
                "{every} {} damping {} by {} {}{}",
                d.words(),
                if v < 0.0 { "raised" } else { "lowered" },
                num(round3(v.abs())),
                if d.is_angle() {
                    "N·m·s/rad"
                } else {
                    "N·s/m"
                },
                if dd > 0.0 {
                    format!(" (× {})", num(round3(1.0 - v / dd)))
                } else {
                    String::new()
                }
            )
        }
        (TermKind::SignVelocity, Some(d)) => {
            if v < 0.0 {
                format!(
                    "dry friction of {} {} in {every} {} (the pose sticks where the motion reverses)",
                    num(round3(-v)),
                    if d.is_angle() { "N·m" } else { "N" },
                    d.words()
                )
            } else {
                format!(
                    "a force along the motion of {} {} in {every} {} (no passive element does this)",
                    num(round3(v)),
                    if d.is_angle() { "N·m" } else { "N" },
                    d.words()
                )
            }
        }
        (TermKind::Tension, Some(d)) => {
            let k = term.cable.unwrap_or(1);
            let beta = hole_angle(model, i, k - 1);
            match d {
                Dof::BendX | Dof::BendY => {
                    // Cable k's nominal generalised force on the bend vector
                    // is T r (cos β, sin β) (it bends the chamber toward its
                    // hole); holes rotated by δ add T r δ (-sin β, cos β),
                    // a moment arm × (1 + a) adds T r a (cos β, sin β).
                    let (along_rot, along_arm) = if d == Dof::BendX {
                        (-beta.sin(), beta.cos())
                    } else {
                        (beta.cos(), beta.sin())
                    };
                    let mut parts = Vec::new();
                    if along_rot.abs() > 0.3 {
                        let delta = (v / along_rot).clamp(-1.0, 1.0).asin();
                        parts.push(format!(
                            "holes rotated by about {}° (the library's `hole_angle` when every hole is)",
                            num(round3(delta.to_degrees()))
                        ));
                    }
                    if along_arm.abs() > 0.3 {
                        parts.push(format!(
                            "a moment arm × {} (the library's `cable_moment_arm`)",
                            num(round3(1.0 + v / along_arm))
                        ));
                    }
                    format!(
                        "cable {k} bends {} in another direction or by another amount than its holes' nominal place gives: {}",
                        if all { "every chamber" } else { "the chamber" },
                        parts.join(", or ")
                    )
                }
                Dof::Twist => format!(
                    "cable {k}'s pull twists {} ({}% of its moment): holes off their line, as on a helix",
                    if all { "every chamber" } else { "the chamber" },
                    num(round3(100.0 * v))
                ),
                Dof::Axial => format!(
                    "{}% of cable {k}'s pull {} {} (friction or routing)",
                    num(round3(100.0 * v.abs())),
                    if v < 0.0 { "compresses" } else { "relieves" },
                    if all { "every chamber" } else { "the chamber" }
                ),
            }
        }
        (_, None) => String::new(),
    }
}

/// Angle of cable `k`'s hole (0-based) at the top of chamber `i` (0-based),
/// rad.
fn hole_angle(model: &Model, i: usize, k: usize) -> f64 {
    let h = model.cables().hole(i + 1, k);
    h.y.atan2(h.x)
}

/// `v` to 4 significant digits, for words.
fn round3(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let p = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}
