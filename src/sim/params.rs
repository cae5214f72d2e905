//! Robot parameters: the paper's Table I, the identified stiffness of §6.2, and
//! the values the paper does not give (documented as our assumptions).
//!
//! Every quantity is SI: metres, kilograms, newtons, seconds, radians.

use serde::{Deserialize, Serialize};

/// Physical parameters of one SRC-Bot. Plain data; [`crate::sim::Model::new`]
/// validates it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Number of guiders above the base, n ≥ 1 (default 5). Segment i is the
    /// chamber between guider i-1 and guider i; guider 0 is the fixed base.
    pub guiders: usize,
    /// Natural length L0 of each chamber, m (default 0.057, Table I).
    pub segment_length: f64,
    /// Diameter D_c of the circle of cable holes, m (default 0.04). The paper
    /// does not give it: 0.04 m is our assumption (Jφ = m R²/2 gives a guider
    /// radius of about 25 mm).
    pub cable_circle_diameter: f64,
    /// Mass m of each guider, kg (default 0.042, Table I).
    pub guider_mass: f64,
    /// Moment of inertia Jθ of a guider about an axis in its plane through its
    /// centre, kg·m² (default 7.4e-6, Table I).
    pub inertia_bending: f64,
    /// Moment of inertia Jφ of a guider about its own axis, kg·m² (default
    /// 13.1e-6, Table I).
    pub inertia_rotation: f64,
    /// Equivalent bending stiffness EI, N·m² (default 0.1006, §6.2). A segment's
    /// bending spring is EI/L0 in N·m/rad.
    pub bending_stiffness: f64,
    /// Equivalent torsional stiffness GA, N·m² (default 0.2106, §6.2): a torsional
    /// stiffness per unit length; the twist spring is GA/L0 in N·m/rad.
    pub torsional_stiffness: f64,
    /// Linear (axial) stiffness K of a chamber along its chord, N/m (default 5136).
    pub linear_stiffness: f64,
    /// Bending damping dθ, N·m·s/rad (default 0.03, Table I).
    pub damping_bending: f64,
    /// Twist damping dφ, N·m·s/rad (default 0.03, Table I).
    pub damping_rotation: f64,
    /// Axial damping dL, N·s/m (default 0.03, Table I).
    pub damping_linear: f64,
    /// Cable/guider friction coefficient η of eqs 36-37, dimensionless
    /// (default 0: the paper does not give it).
    pub friction: f64,
    /// Gravity vector in the world frame, m/s² (default [0, 0, -9.81]).
    pub gravity: [f64; 3],
    /// Compression of a chamber's chord, m, at which adjacent guiders' skewed
    /// slots engage when the lock is commanded (default 0.004; not in the paper,
    /// our assumption).
    pub lock_gap: f64,
    /// Stiffness and damping of an engaged lock relative to the chamber's own,
    /// dimensionless factor (default 100). A locked segment is held to the pose
    /// it had when it engaged by springs this many times stiffer than the
    /// chamber, so switching moves no guider discontinuously.
    pub lock_stiffness_factor: f64,
    /// Sections of the robot, bottom to top (`[[robot.section]]`; see
    /// `docs/robots.md`). Empty (the default): one section of `guiders`
    /// guiders with the parameters above. When given, `guiders` is the sum of
    /// the sections' guider counts.
    #[serde(rename = "section", skip_serializing_if = "Vec::is_empty")]
    pub sections: Vec<SectionParams>,
    /// Cables in motor order (`[[robot.cable]]`). Empty (the default): the
    /// SRC-Bot's three cables at 0°, 120°, 240° on the circle of diameter
    /// `cable_circle_diameter`, each ending at the top guider.
    #[serde(rename = "cable", skip_serializing_if = "Vec::is_empty")]
    pub cables: Vec<CableParams>,
}

impl RobotParams {
    /// Number of cables: 3 for the SRC-Bot (no `[[robot.cable]]` tables),
    /// else one per table.
    pub fn cable_count(&self) -> usize {
        if self.cables.is_empty() {
            3
        } else {
            self.cables.len()
        }
    }
}

/// Most cables a robot may have.
pub const MAX_CABLES: usize = 12;

/// A rod backbone (nitinol wire, spring-steel rod) instead of the SRC-Bot's
/// elastic chamber: the segment stiffnesses follow from the material and
/// the radius of a solid circular rod. Each disk interval is one
/// constant-curvature segment of the chain (see `docs/robots.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RodBackbone {
    /// Young's modulus E, Pa.
    pub youngs_modulus: f64,
    /// Shear modulus G, Pa.
    pub shear_modulus: f64,
    /// Rod radius r, m.
    pub radius: f64,
}

impl RodBackbone {
    /// Second moment of area I = π r⁴ / 4, m⁴.
    pub fn area_moment(&self) -> f64 {
        std::f64::consts::PI * self.radius.powi(4) / 4.0
    }
    /// Bending stiffness EI, N·m².
    pub fn bending_stiffness(&self) -> f64 {
        self.youngs_modulus * self.area_moment()
    }
    /// Torsional stiffness per unit length G J = G π r⁴ / 2, N·m² (the
    /// quantity the SRC-Bot calls GA).
    pub fn torsional_stiffness(&self) -> f64 {
        self.shear_modulus * 2.0 * self.area_moment()
    }
    /// Axial stiffness E A / L0 of one segment of natural length L0 (m), N/m.
    pub fn axial_stiffness(&self, l0: f64) -> f64 {
        self.youngs_modulus * std::f64::consts::PI * self.radius * self.radius / l0
    }
}

/// One section: a run of guiders with its own segment parameters. Every
/// key left out takes the `[robot]` value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SectionParams {
    /// Number of guiders in this section, ≥ 1.
    pub guiders: usize,
    /// Natural length L0 of each of its segments, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segment_length: Option<f64>,
    /// Bending stiffness EI, N·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bending_stiffness: Option<f64>,
    /// Torsional stiffness per unit length GA, N·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torsional_stiffness: Option<f64>,
    /// Axial stiffness K of one segment, N/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_stiffness: Option<f64>,
    /// A rod backbone: gives EI, GA and K (exclusive with those three keys).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backbone: Option<RodBackbone>,
    /// Bending damping dθ, N·m·s/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_bending: Option<f64>,
    /// Twist damping dφ, N·m·s/rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_rotation: Option<f64>,
    /// Axial damping dL, N·s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_linear: Option<f64>,
    /// Mass of each guider, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guider_mass: Option<f64>,
    /// Jθ of each guider, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_bending: Option<f64>,
    /// Jφ of each guider, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_rotation: Option<f64>,
    /// Outer radius of this section's guiders, m: no cable hole may lie
    /// beyond it (default: no limit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guider_radius: Option<f64>,
    /// Whether this section's chambers lock when the lock is commanded
    /// (default true).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lock: Option<bool>,
}

/// A cable helix: the hole angle at arc length s along the robot at rest
/// is `start_deg + pitch_deg_per_m · s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Helix {
    /// Angle at the base, degrees.
    pub start_deg: f64,
    /// Turn per metre of arc length, degrees/m.
    pub pitch_deg_per_m: f64,
}

/// One cable's routing: where its hole sits in every guider it passes
/// (polar, in the guider's frame) and the guider it ends at. One of
/// `angle_deg`, `angles_deg`, `helix`; one of `radius`, `radii` or neither.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CableParams {
    /// Hole radius, m, the same in every guider (default
    /// `cable_circle_diameter / 2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Hole radius per guider, m, from the base plate (guider 0) to the end
    /// guider: `end + 1` values.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub radii: Vec<f64>,
    /// Hole angle in every guider, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_deg: Option<f64>,
    /// Hole angle per guider, degrees, base plate to end guider (`end + 1`
    /// values).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub angles_deg: Vec<f64>,
    /// Helical routing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub helix: Option<Helix>,
    /// The guider the cable is fixed to, 1..n (default n, the top guider).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<usize>,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            guiders: 5,
            segment_length: 0.057,
            cable_circle_diameter: 0.04,
            guider_mass: 0.042,
            inertia_bending: 7.4e-6,
            inertia_rotation: 13.1e-6,
            bending_stiffness: 0.1006,
            torsional_stiffness: 0.2106,
            linear_stiffness: 5136.0,
            damping_bending: 0.03,
            damping_rotation: 0.03,
            damping_linear: 0.03,
            friction: 0.0,
            gravity: [0.0, 0.0, -9.81],
            lock_gap: 0.004,
            lock_stiffness_factor: 100.0,
            sections: Vec::new(),
            cables: Vec::new(),
        }
    }
}

/// Which equations of motion to integrate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// Energy-consistent Lagrangian chain (`docs/model.md`): four coordinates
    /// per segment (bending vector u_x, u_y, twist ψ, chord C), solved in O(n)
    /// by the articulated-body algorithm.
    #[default]
    Multibody,
    /// The paper's eqs 21/22, 28 and 33 read as `docs/model.md` says, with
    /// three coordinates per segment (θ, φ, L), for comparison with the paper's
    /// SIMULINK model. Dense: O(n²) memory and O(n³) time per step.
    Paper,
}

impl Formulation {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Multibody => "multibody",
            Formulation::Paper => "paper",
        }
    }
}

/// Which integrator advances the state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorKind {
    /// The default: `ros34pw2` for the multibody formulation, `ros2` with
    /// Verwer's γ for the paper formulation (whose matrix is too poor a
    /// Jacobian for ROS34PW2). [`IntegratorKind::resolve`] names the choice.
    #[default]
    Auto,
    /// Two-stage linearly implicit Rosenbrock-W method ROS2 (Verwer et al. 1999):
    /// second order, L-stable, with the elastic and damping terms (and engaged
    /// locks) in its matrix. Stable at dt = 1-5 ms; 0.9 mm from the reference
    /// over Fig 6(b) at 1 ms. The cheapest stable choice.
    Ros2,
    /// ROS2 with Richardson extrapolation (two half steps and a full step):
    /// third order, same stability, three times the cost. Keeps the lightly
    /// damped axial ringing in phase at dt = 1 ms (0.013 mm at the tip over
    /// Fig 6(b)). Not robust: it diverges with engaged locks at 1 ms and at
    /// 5 ms; use it for smooth runs without locks.
    Ros2x,
    /// Four-stage Rosenbrock-W method ROS34PW2 (Rang & Angermann 2005): third
    /// order for any approximate Jacobian, L-stable, with the same matrix as
    /// ROS2; about twice its cost. Stable at dt = 1-5 ms with and without
    /// locks; 0.26 mm from the reference over every step of Fig 6(b) at
    /// 1 ms. The real-time default of the multibody formulation.
    Ros34pw2,
    /// Two-stage Rosenbrock-W method of order 2 for any matrix and order 3
    /// with the exact Jacobian (γ = (3 + √3)/6), A-stable, with the same
    /// matrix as ROS2 and its cost (half of ROS34PW2's). The springs and
    /// dampers in its matrix are the exact Jacobian of the linear chamber
    /// oscillations, whose phase it keeps to third order: 0.57 mm from the
    /// reference over every step of Fig 6(b) at 1 ms (0.11 mm at 0.5 ms),
    /// stable at 5 ms (4.5 mm).
    Ros23,
    /// Classical explicit Runge-Kutta 4. Needs dt below about 0.2 ms with the
    /// default damping.
    Rk4,
    /// Adaptive Dormand-Prince 5(4) with error control (what ode45 was to the
    /// paper); steps between output samples are chosen from `rtol`/`atol`.
    Dopri5,
}

impl IntegratorKind {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Auto => "auto",
            IntegratorKind::Ros2 => "ros2",
            IntegratorKind::Ros2x => "ros2x",
            IntegratorKind::Ros34pw2 => "ros34pw2",
            IntegratorKind::Ros23 => "ros23",
            IntegratorKind::Rk4 => "rk4",
            IntegratorKind::Dopri5 => "dopri5",
        }
    }
}

impl IntegratorKind {
    /// The integrator `Auto` stands for with `formulation`; others are themselves.
    pub fn resolve(self, formulation: Formulation) -> IntegratorKind {
        match (self, formulation) {
            (IntegratorKind::Auto, Formulation::Multibody) => IntegratorKind::Ros34pw2,
            (IntegratorKind::Auto, Formulation::Paper) => IntegratorKind::Ros2,
            (k, _) => k,
        }
    }
}

/// Where a run starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InitialCondition {
    /// At rest in the static equilibrium under gravity alone (solved); the
    /// inputs of t = 0 then act as a step. The default.
    #[default]
    Gravity,
    /// At rest in the static equilibrium under gravity and the inputs in force
    /// at t = 0 (cable forces, external forces).
    FirstInputs,
    /// Straight, every chamber at its natural length, at rest (not an
    /// equilibrium under gravity).
    Straight,
}

/// Most fixed steps (or `dopri5` outputs) one run may take: 1e9 steps of the
/// 5-guider robot take hours; more is a mistyped dt or duration, and would
/// otherwise run for days or wrap the step counter.
pub const MAX_STEPS: u64 = 1_000_000_000;
