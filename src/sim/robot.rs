//! The robot file's geometry compiled for the chain: per-segment constants
//! of multi-section robots and the cable routing table (see
//! `docs/robots.md`).
//!
//! A robot is a chain of n guiders above a fixed base plate (guider 0),
//! grouped bottom to top into sections. Each cable has a hole in every
//! guider from the base plate up to the guider it is fixed to (its end),
//! given in polar form (radius m, angle rad) in the guider's frame; its
//! motor pulls it from below the base plate. Without `[[robot.section]]`
//! and `[[robot.cable]]` tables this is the SRC-Bot: one section, three
//! cables at 0°, 120°, 240° ending at the top guider.

use super::error::ParamError;
use super::multibody::{CableTable, JointConsts, SegmentConsts};
use super::params::{CableParams, MAX_CABLES, RobotParams};
use nalgebra::{Matrix3, Vector3};

/// Largest change of a cable's hole angle from one guider to the next, rad
/// (90°): a straight span between holes further apart would cut across the
/// guider's middle, where the backbone is.
pub const MAX_SPAN_TURN: f64 = std::f64::consts::FRAC_PI_2;

/// Per-segment values the model needs besides the chain's constants.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Natural length L0 of each segment, m (index 0 = segment 1).
    pub l0: Vec<f64>,
    /// Bending stiffness EI of each segment, N·m².
    pub bending: Vec<f64>,
    /// Axial stiffness K of each segment, N/m.
    pub axial: Vec<f64>,
    /// Torsional stiffness GA of each segment, N·m².
    pub torsional: Vec<f64>,
    /// Whether each segment locks when the lock is commanded.
    pub lockable: Vec<bool>,
    /// Section (0-based) of each guider 1..n (index 0 = guider 1).
    pub section: Vec<usize>,
}

impl Layout {
    /// Number of sections.
    pub fn sections(&self) -> usize {
        self.section.last().map_or(1, |s| s + 1)
    }
}

fn bad(key: String, value: String, expected: impl Into<String>) -> ParamError {
    ParamError {
        key,
        value,
        expected: expected.into(),
    }
}

fn positive(key: String, v: Option<f64>, what: &str) -> Result<(), ParamError> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(bad(key, crate::text::num(x), what)),
        _ => Ok(()),
    }
}

fn nonneg(key: String, v: Option<f64>) -> Result<(), ParamError> {
    match v {
        Some(x) if !(x.is_finite() && x >= 0.0) => {
            Err(bad(key, crate::text::num(x), "a number ≥ 0"))
        }
        _ => Ok(()),
    }
}

/// The per-segment layout and constants of `p` (validated). The constants
/// are empty for a one-section robot (the chain's uniform constants apply);
/// `stiffness` maps a segment's (EI/L0, EI/L0, GA/L0, K) to the
/// rates the chain uses (the effects' scale factors).
pub fn layout(
    p: &RobotParams,
    mass_scale: f64,
    stiffness: impl Fn([f64; 4]) -> [f64; 4],
    damping: impl Fn([f64; 4]) -> [f64; 4],
) -> Result<(Layout, Vec<SegmentConsts>), ParamError> {
    let n = p.guiders;
    if p.sections.is_empty() {
        let l = Layout {
            l0: vec![p.segment_length; n],
            bending: vec![p.bending_stiffness; n],
            axial: vec![p.linear_stiffness; n],
            torsional: vec![p.torsional_stiffness; n],
            lockable: vec![true; n],
            section: vec![0; n],
        };
        return Ok((l, Vec::new()));
    }
    let total: usize = p.sections.iter().map(|s| s.guiders).sum();
    if total != n {
        return Err(bad(
            "robot.guiders".into(),
            n.to_string(),
            format!(
                "the sum of the sections' guider counts ({total}), or no `guiders` key with sections"
            ),
        ));
    }
    let mut l = Layout {
        l0: Vec::with_capacity(n),
        bending: Vec::with_capacity(n),
        axial: Vec::with_capacity(n),
        torsional: Vec::with_capacity(n),
        lockable: Vec::with_capacity(n),
        section: Vec::with_capacity(n),
    };
    let mut segs = Vec::with_capacity(n);
    for (si, s) in p.sections.iter().enumerate() {
        let key = |k: &str| format!("robot.section[{si}].{k}");
        if s.guiders < 1 {
            return Err(bad(
                key("guiders"),
                s.guiders.to_string(),
                "at least 1 guider per section",
            ));
        }
        let len = "a positive length in m";
        let pos = "a positive number";
        positive(key("segment_length"), s.segment_length, len)?;
        positive(key("bending_stiffness"), s.bending_stiffness, pos)?;
        positive(key("torsional_stiffness"), s.torsional_stiffness, pos)?;
        positive(key("linear_stiffness"), s.linear_stiffness, pos)?;
        positive(key("guider_mass"), s.guider_mass, "a positive mass in kg")?;
        positive(key("inertia_bending"), s.inertia_bending, pos)?;
        positive(key("inertia_rotation"), s.inertia_rotation, pos)?;
        positive(key("guider_radius"), s.guider_radius, len)?;
        nonneg(key("damping_bending"), s.damping_bending)?;
        nonneg(key("damping_rotation"), s.damping_rotation)?;
        nonneg(key("damping_linear"), s.damping_linear)?;
        let l0 = s.segment_length.unwrap_or(p.segment_length);
        let (ei, ga, k) = match &s.backbone {
            Some(rod) => {
                if s.bending_stiffness.is_some()
                    || s.torsional_stiffness.is_some()
                    || s.linear_stiffness.is_some()
                {
                    return Err(bad(
                        key("backbone"),
                        "a rod with stiffness keys".into(),
                        "either `backbone` or bending_stiffness/torsional_stiffness/linear_stiffness, not both",
                    ));
                }
                positive(
                    key("backbone.youngs_modulus"),
                    Some(rod.youngs_modulus),
                    "a modulus in Pa",
                )?;
                positive(
                    key("backbone.shear_modulus"),
                    Some(rod.shear_modulus),
                    "a modulus in Pa",
                )?;
                positive(key("backbone.radius"), Some(rod.radius), "a radius in m")?;
                (
                    rod.bending_stiffness(),
                    rod.torsional_stiffness(),
                    rod.axial_stiffness(l0),
                )
            }
            None => (
                s.bending_stiffness.unwrap_or(p.bending_stiffness),
                s.torsional_stiffness.unwrap_or(p.torsional_stiffness),
                s.linear_stiffness.unwrap_or(p.linear_stiffness),
            ),
        };
        if p.lock_gap >= l0 {
            return Err(bad(
                "robot.lock_gap".into(),
                crate::text::num(p.lock_gap),
                format!(
                    "a gap below every section's segment_length (section {} has {l0} m)",
                    si + 1
                ),
            ));
        }
        let d = [
            s.damping_bending.unwrap_or(p.damping_bending),
            s.damping_bending.unwrap_or(p.damping_bending),
            s.damping_rotation.unwrap_or(p.damping_rotation),
            s.damping_linear.unwrap_or(p.damping_linear),
        ];
        let mass = s.guider_mass.unwrap_or(p.guider_mass) * mass_scale;
        let jb = s.inertia_bending.unwrap_or(p.inertia_bending) * mass_scale;
        let jr = s.inertia_rotation.unwrap_or(p.inertia_rotation) * mass_scale;
        for _ in 0..s.guiders {
            l.l0.push(l0);
            l.bending.push(ei);
            l.axial.push(k);
            l.torsional.push(ga);
            l.lockable.push(s.lock.unwrap_or(true));
            l.section.push(si);
            segs.push(SegmentConsts {
                joint: JointConsts {
                    k: stiffness([ei / l0, ei / l0, ga / l0, k]),
                    d: damping(d),
                    q0: [0.0, 0.0, 0.0, l0],
                },
                mass,
                inertia: Matrix3::from_diagonal(&Vector3::new(jb, jb, jr)),
                axial_on_arc: s.backbone.is_some(),
            });
        }
    }
    Ok((l, segs))
}

/// Outer radius of guider g (0 = base plate, which belongs to the first
/// section), m, if its section gives one.
fn guider_radius(p: &RobotParams, layout: &Layout, g: usize) -> Option<f64> {
    let s = if g == 0 { 0 } else { layout.section[g - 1] };
    p.sections.get(s).and_then(|s| s.guider_radius)
}

/// Hole radius (m) and angle (rad) of cable `c` in guiders 0..=end.
fn routing(
    p: &RobotParams,
    layout: &Layout,
    ci: usize,
    c: &CableParams,
    end: usize,
) -> Result<Vec<(f64, f64)>, ParamError> {
    let key = |k: &str| format!("robot.cable[{ci}].{k}");
    let count = end + 1;
    let list_len = |k: &str, v: &[f64]| -> Result<(), ParamError> {
        if v.len() > count {
            return Err(bad(
                key(k),
                format!("{} values", v.len()),
                format!(
                    "one value per guider from the base plate (0) to the cable's end guider {end}: {count} values (the cable ends at guider {end}, below guiders {}..{} its list passes)",
                    count,
                    v.len() - 1
                ),
            ));
        }
        if v.len() < count {
            return Err(bad(
                key(k),
                format!("{} values", v.len()),
                format!(
                    "one value per guider from the base plate (0) to the end guider {end}: {count} values"
                ),
            ));
        }
        Ok(())
    };
    // Rest arc length of each guider from the base, m.
    let mut s_at = vec![0.0; count];
    for g in 1..count {
        s_at[g] = s_at[g - 1] + layout.l0[g - 1];
    }
    let given = [
        c.angle_deg.is_some(),
        !c.angles_deg.is_empty(),
        c.helix.is_some(),
    ]
    .iter()
    .filter(|&&b| b)
    .count();
    if given != 1 {
        return Err(bad(
            key("angle_deg"),
            format!("{given} angle keys"),
            "exactly one of angle_deg, angles_deg (one per guider) or helix",
        ));
    }
    let angles: Vec<f64> = if let Some(a) = c.angle_deg {
        vec![a.to_radians(); count]
    } else if let Some(h) = c.helix {
        if !(h.start_deg.is_finite() && h.pitch_deg_per_m.is_finite()) {
            return Err(bad(
                key("helix"),
                format!(
                    "{{ start_deg = {}, pitch_deg_per_m = {} }}",
                    crate::text::num(h.start_deg),
                    crate::text::num(h.pitch_deg_per_m)
                ),
                "finite start_deg and pitch_deg_per_m",
            ));
        }
        s_at.iter()
            .map(|s| (h.start_deg + h.pitch_deg_per_m * s).to_radians())
            .collect()
    } else {
        list_len("angles_deg", &c.angles_deg)?;
        c.angles_deg.iter().map(|a| a.to_radians()).collect()
    };
    if let Some(a) = angles.iter().find(|a| !a.is_finite()) {
        return Err(bad(
            key("angle_deg"),
            crate::text::num(*a),
            "finite angles in degrees",
        ));
    }
    if c.radius.is_some() && !c.radii.is_empty() {
        return Err(bad(
            key("radius"),
            "radius and radii".into(),
            "either radius or radii (one per guider), not both",
        ));
    }
    let radii: Vec<f64> = if !c.radii.is_empty() {
        list_len("radii", &c.radii)?;
        c.radii.clone()
    } else {
        vec![c.radius.unwrap_or(p.cable_circle_diameter / 2.0); count]
    };
    let rkey = if c.radii.is_empty() {
        "radius"
    } else {
        "radii"
    };
    for (g, &r) in radii.iter().enumerate() {
        if !(r.is_finite() && r > 0.0) {
            return Err(bad(
                key(rkey),
                crate::text::num(r),
                "a positive hole radius in m",
            ));
        }
        if let Some(rg) = guider_radius(p, layout, g)
            && r > rg
        {
            return Err(bad(
                key(rkey),
                crate::text::num(r),
                format!(
                    "a hole radius within guider {g}'s radius {} m (its section's guider_radius)",
                    crate::text::num(rg)
                ),
            ));
        }
    }
    for g in 1..count {
        let turn = angles[g] - angles[g - 1];
        if turn.abs() >= MAX_SPAN_TURN {
            return Err(bad(
                key(if c.helix.is_some() {
                    "helix"
                } else {
                    "angles_deg"
                }),
                format!("{:.1}° from guider {} to {g}", turn.to_degrees(), g - 1),
                "a routing that turns by less than 90° between adjacent guiders (a span turning further crosses the guider's middle and the other spans)",
            ));
        }
    }
    Ok(radii.into_iter().zip(angles).collect())
}

/// The cable table of `p`: the SRC-Bot's three cables without
/// `[[robot.cable]]` tables (cable j's radius scaled by `scale[j]`), else
/// each table's routing, checked: 1..=12 cables, ends within the robot,
/// holes inside their guider, no span turning by 90° or more. Two cables
/// may share a hole (one guided above the other, as in a two-section robot
/// whose sections use the same hole pattern). `hole_angle` (rad, one per
/// cable, or empty) turns every hole of cable j by `hole_angle[j]` about
/// its guider's axis (`effects.hole_angle`).
pub fn cable_table(
    p: &RobotParams,
    layout: &Layout,
    scale: &[f64; 3],
    hole_angle: &[f64],
) -> Result<CableTable, ParamError> {
    let n = p.guiders;
    let turn = |j: usize| hole_angle.get(j).copied().unwrap_or(0.0);
    if p.cables.is_empty() {
        let mut t = CableTable::srcbot(n, p.cable_circle_diameter / 2.0, scale);
        if hole_angle.iter().any(|&a| a != 0.0) {
            for (idx, h) in t.holes.iter_mut().enumerate() {
                let j = idx % t.count;
                let r = p.cable_circle_diameter / 2.0 * scale[j];
                let a = super::kinematics::CABLE_ANGLES[j] + turn(j);
                *h = Vector3::new(r * a.cos(), r * a.sin(), 0.0);
            }
        }
        return Ok(t);
    }
    if p.cables.len() > MAX_CABLES {
        return Err(bad(
            "robot.cable".into(),
            format!("{} cables", p.cables.len()),
            format!("1 to {MAX_CABLES} cables"),
        ));
    }
    let count = p.cables.len();
    let mut holes = vec![Vector3::zeros(); (n + 1) * count];
    let mut ends = Vec::with_capacity(count);
    for (ci, c) in p.cables.iter().enumerate() {
        let end = c.end.unwrap_or(n);
        if end < 1 || end > n {
            return Err(bad(
                format!("robot.cable[{ci}].end"),
                end.to_string(),
                format!("a guider from 1 to {n}"),
            ));
        }
        let f = scale.get(ci).copied().unwrap_or(1.0);
        for (g, (r, a)) in routing(p, layout, ci, c, end)?.into_iter().enumerate() {
            let a = if turn(ci) != 0.0 { a + turn(ci) } else { a };
            holes[g * count + ci] = Vector3::new(a.cos(), a.sin(), 0.0) * (r * f);
        }
        ends.push(end);
    }
    Ok(CableTable { count, holes, ends })
}
