//! The immutable [`Model`]: compiled from validated parameters, with its
//! accessors, the scratch memory of a step ([`Workspace`]), and the
//! resolution of a step's [`Inputs`] into loads. The state is plain data
//! ([`State`]); [`crate::sim::step`](fn@crate::sim::step) advances it, in the
//! shape of MuJoCo's `mj_step(const mjModel*, mjData*)`. The static
//! equilibrium is in [`super::statics`], the observation of a state in
//! [`super::observe`].

use super::effects::Effects;
pub use super::error::{ParamError, SimError};
use super::integrate::{Buffers, Dopri5};
pub use super::integration_params::IntegrationParameters;
use super::integration_params::SimSettings;
use super::kinematics::DOF_PER_SEGMENT;
use super::multibody::{CableTable, JointConsts, Loads, MbConsts, MbWorkspace};
use super::paper::{PaperConsts, PaperWorkspace};
use super::params::{Formulation, InitialCondition, IntegratorKind, RobotParams};
use super::robot::{self, Layout};
pub use super::state::{
    Energy, ExternalForce, ExternalMoment, Inputs, Observation, Pose, SegmentObs, State,
    first_three,
};
pub use super::validate::{MAX_GUIDERS, validate_robot, validate_settings};

/// Most guiders the paper formulation accepts. It works with dense
/// (3n)×(3n) matrices (mass, stiffness, damping, Jacobian), factorised
/// every step: at 200 guiders 2.9 MB each and about 7·10⁷ flops per
/// factorisation; at 10,000 one would need 7.2 GB, and 500 guiders already
/// take seconds per step.
pub const MAX_PAPER_GUIDERS: usize = 200;
use nalgebra::{Matrix3, Vector3};

/// The compiled, validated, immutable model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    pub(super) params: RobotParams,
    pub(super) integration: IntegrationParameters,
    pub(super) layout: Layout,
    pub(super) dynamics: Dynamics,
    pub(super) effects: Effects,
}

/// The equations of motion of a model: one formulation
/// ([`Formulation`]) with the constants it runs on.
// A model holds one of these, never a collection of them: the multibody
// constants stay inline rather than behind a box the step would go through.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Dynamics {
    /// The multibody chain, O(n) in time and memory.
    Multibody(MbConsts),
    /// The paper's equations (dense, O(n²) memory). Its equations place the
    /// SRC-Bot's three cables themselves; `cables` is the same routing as a
    /// table, for [`Model::cables`] (counting and drawing the cables).
    Paper {
        consts: PaperConsts,
        cables: CableTable,
    },
}

/// Scratch memory of [`step`](fn@crate::sim::step); create with [`Model::workspace`].
#[derive(Clone, Debug)]
pub struct Workspace {
    /// The formulation's own scratch memory.
    pub(super) dynamics: DynamicsWorkspace,
    /// Stage vectors of the fixed-step integrators.
    pub(super) integrator_buffers: Buffers,
    /// The adaptive integrator's state, when that integrator runs.
    pub(super) dopri: Option<Dopri5>,
    /// The loads of the current step (motor forces, external forces, locks).
    pub(super) loads: Loads,
    /// The coordinates at the start of the step (viscoelastic models only,
    /// for their Maxwell arms; empty otherwise).
    pub(super) prev_q: Vec<f64>,
}

/// The scratch memory of one formulation, matching [`Dynamics`]: O(n) for
/// the multibody chain, the dense O(n²) matrices only for the paper's
/// equations.
#[derive(Clone, Debug)]
pub(super) enum DynamicsWorkspace {
    Multibody(MbScratch),
    Paper(PaperWorkspace),
}

/// The multibody formulation's scratch memory: the bodies of the
/// articulated-body algorithm and the per-segment matrices of the
/// Rosenbrock-W matrix.
#[derive(Clone, Debug)]
pub(super) struct MbScratch {
    /// Bodies, joint frames and factors of the articulated-body algorithm.
    pub(super) bodies: MbWorkspace,
    /// Generalised forces τ of one evaluation (N·m or N per coordinate).
    pub(super) joint_forces: Vec<f64>,
    /// Per segment, the 4x4 stiffness K of its springs and engaged lock.
    pub(super) joint_stiffness: Vec<nalgebra::Matrix4<f64>>,
    /// Per segment, the 4x4 stiffness-damping shift γhD + (γh)²K that the
    /// Rosenbrock-W matrix W = M + γhD + (γh)²K adds to the joint inertia.
    pub(super) stiffness_damping_shift: Vec<nalgebra::Matrix4<f64>>,
}

impl MbScratch {
    fn new(n: usize) -> Self {
        Self {
            bodies: MbWorkspace::new(n),
            joint_forces: vec![0.0; DOF_PER_SEGMENT * n],
            joint_stiffness: vec![nalgebra::Matrix4::zeros(); n],
            stiffness_damping_shift: vec![nalgebra::Matrix4::zeros(); n],
        }
    }
}

impl DynamicsWorkspace {
    /// The multibody scratch memory for n guiders (made anew when this
    /// workspace was made for the paper formulation).
    pub(super) fn multibody(&mut self, n: usize) -> &mut MbScratch {
        if !matches!(self, DynamicsWorkspace::Multibody(_)) {
            *self = DynamicsWorkspace::Multibody(MbScratch::new(n));
        }
        match self {
            DynamicsWorkspace::Multibody(s) => s,
            DynamicsWorkspace::Paper(_) => unreachable!("made just above"),
        }
    }

    /// The paper formulation's matrices for n guiders (made anew when this
    /// workspace was made for the multibody formulation).
    pub(super) fn paper(&mut self, n: usize) -> &mut PaperWorkspace {
        if !matches!(self, DynamicsWorkspace::Paper(_)) {
            *self = DynamicsWorkspace::Paper(PaperWorkspace::new(n));
        }
        match self {
            DynamicsWorkspace::Paper(w) => w,
            DynamicsWorkspace::Multibody(_) => unreachable!("made just above"),
        }
    }
}

#[cfg(test)]
impl Workspace {
    /// The paper formulation's dense matrices, if this workspace holds them
    /// (only a workspace of a paper-formulation model does).
    fn paper_matrices(&self) -> Option<&PaperWorkspace> {
        match &self.dynamics {
            DynamicsWorkspace::Paper(w) => Some(w),
            DynamicsWorkspace::Multibody(_) => None,
        }
    }
}

impl Model {
    /// Compile and validate a model.
    pub fn new(
        params: RobotParams,
        formulation: Formulation,
        settings: &SimSettings,
    ) -> Result<Self, ParamError> {
        Self::with_effects_and_settings(params, formulation, settings, Effects::default())
    }

    /// [`Model::new`] with the model extensions of an `[effects]` table
    /// (see [`Effects`]); effects that change the dynamics need the multibody
    /// formulation.
    pub fn with_effects_and_settings(
        params: RobotParams,
        formulation: Formulation,
        settings: &SimSettings,
        effects: Effects,
    ) -> Result<Self, ParamError> {
        validate_robot(&params)?;
        validate_settings(settings)?;
        effects.validate(&params)?;
        if formulation == Formulation::Paper {
            paper_takes_no_terms(&effects)?;
        }
        if formulation == Formulation::Paper && effects.changes_dynamics() {
            return Err(ParamError {
                key: "effects".into(),
                value: "dynamic effects".into(),
                expected: "only actuation_delay, actuator_lag, cable_slack and hysteresis with \
                           model.formulation = \"paper\" (the others need \"multibody\")"
                    .into(),
            });
        }
        let p = &params;
        let l0 = p.segment_length;
        let e = &effects;
        let mut extra_mass = Vec::new();
        if e.payload_mass > 0.0 {
            extra_mass = vec![0.0; p.guiders];
            extra_mass[e.payload_guider_index(p.guiders) - 1] = e.payload_mass;
        }
        if p.friction + e.eq37_friction >= 1.0 {
            return Err(ParamError {
                key: "effects.eq37_friction".into(),
                value: format!("{}", e.eq37_friction),
                expected: format!(
                    "robot.friction + effects.eq37_friction below 1 (robot.friction = {})",
                    p.friction
                ),
            });
        }
        if formulation == Formulation::Paper && p.guiders > MAX_PAPER_GUIDERS {
            return Err(ParamError {
                key: "robot.guiders".into(),
                value: p.guiders.to_string(),
                expected: format!(
                    "at most {MAX_PAPER_GUIDERS} guiders with model.formulation = \"paper\" \
                     (its dense matrices grow with the square of the guiders and their \
                     factorisation with the cube), or \"multibody\" for up to {MAX_GUIDERS}"
                ),
            });
        }
        if formulation == Formulation::Paper && (!p.sections.is_empty() || !p.cables.is_empty()) {
            return Err(ParamError {
                key: "model.formulation".into(),
                value: "paper".into(),
                expected: "\"multibody\" for a robot with [[robot.section]] or [[robot.cable]] tables (the paper's equations are those of the SRC-Bot's one section and three cables)".into(),
            });
        }
        let ms = e.mass_scale;
        let (layout, segments) = robot::layout(
            p,
            ms,
            |k| {
                [
                    k[0] * e.stiffness_scale[0],
                    k[1] * e.stiffness_scale[1],
                    k[2],
                    k[3] * e.axial_stiffness_scale,
                ]
            },
            |d| {
                [
                    d[0] + e.viscous_damping,
                    d[1] + e.viscous_damping,
                    d[2],
                    d[3],
                ]
            },
        )?;
        // The effect has one factor per cable of a three-cable robot; on a
        // robot with more cables the others would silently keep 1.
        if p.cable_count() > e.cable_moment_arm.len() && e.cable_moment_arm != [1.0; 3] {
            return Err(ParamError {
                key: "effects.cable_moment_arm".into(),
                value: format!("{} factors", e.cable_moment_arm.len()),
                expected: format!(
                    "one factor per cable, but the robot has {} cables and the effect is \
                     defined for robots of at most 3: leave it out for this robot",
                    p.cable_count()
                ),
            });
        }
        let cables = robot::cable_table(p, &layout, &e.cable_moment_arm, &e.hole_angle)?;
        let rest = if e.moves_rest() {
            (0..p.guiders)
                .map(|i| {
                    let u = e.rest_bend_of(i);
                    [u[0], u[1], 0.0, e.rest_chord(i, layout.l0[i])]
                })
                .collect()
        } else {
            Vec::new()
        };
        let terms = crate::sim::terms::compile(&e.terms, |i, k| {
            let h = cables.hole(i + 1, k);
            (h.x * h.x + h.y * h.y).sqrt()
        });
        let dynamics = match formulation {
            Formulation::Paper => Dynamics::Paper {
                consts: PaperConsts::new(p),
                cables,
            },
            Formulation::Multibody => Dynamics::Multibody(MbConsts {
                n: p.guiders,
                mass: p.guider_mass * ms,
                inertia: Matrix3::from_diagonal(&Vector3::new(
                    p.inertia_bending * ms,
                    p.inertia_bending * ms,
                    p.inertia_rotation * ms,
                )),
                joint: JointConsts {
                    k: [
                        p.bending_stiffness / l0 * e.stiffness_scale[0],
                        p.bending_stiffness / l0 * e.stiffness_scale[1],
                        p.torsional_stiffness / l0,
                        p.linear_stiffness * e.axial_stiffness_scale,
                    ],
                    d: [
                        p.damping_bending + e.viscous_damping,
                        p.damping_bending + e.viscous_damping,
                        p.damping_rotation,
                        p.damping_linear,
                    ],
                    q0: [0.0, 0.0, 0.0, l0],
                },
                hole_radius: p.cable_circle_diameter / 2.0,
                hole_scale: e.cable_moment_arm,
                segment_bend: if e.segment_stiffness.iter().all(|&f| f == 1.0) {
                    Vec::new()
                } else {
                    e.segment_stiffness.clone()
                },
                friction: p.friction + e.eq37_friction,
                gravity: Vector3::from(e.tilted_gravity(p.gravity)),
                lock_factor: p.lock_stiffness_factor,
                extra_mass,
                cubic: e.cubic_stiffness,
                coulomb: e.coulomb_friction,
                rest,
                creep: (!e.viscoelastic.is_off()).then_some(e.viscoelastic),
                segments,
                cables,
                terms,
            }),
        };
        Ok(Self {
            params,
            integration: IntegrationParameters {
                integrator: settings.integration.integrator.resolve(formulation),
                ..settings.integration
            },
            layout,
            dynamics,
            effects,
        })
    }

    /// A copy of this model with other effects (validated).
    pub fn with_effects(&self, effects: Effects) -> Result<Self, ParamError> {
        let s = self.integration.settings();
        Self::with_effects_and_settings(self.params.clone(), self.formulation(), &s, effects)
    }

    /// The model extensions in force (all off for a plain model).
    pub fn effects(&self) -> &Effects {
        &self.effects
    }

    /// Default robot, multibody formulation, default settings.
    pub fn default_robot() -> Self {
        Self::new(
            RobotParams::default(),
            Formulation::Multibody,
            &SimSettings::default(),
        )
        .expect("defaults are valid")
    }

    /// The constants the multibody formulation's ABA runs on (for
    /// benchmarks and tests that drive [`MbWorkspace`] directly); `None` for
    /// the paper formulation.
    pub fn multibody_consts(&self) -> Option<&MbConsts> {
        match &self.dynamics {
            Dynamics::Multibody(c) => Some(c),
            Dynamics::Paper { .. } => None,
        }
    }
    pub fn params(&self) -> &RobotParams {
        &self.params
    }
    /// The equations of motion the model integrates.
    pub fn formulation(&self) -> Formulation {
        match self.dynamics {
            Dynamics::Multibody(_) => Formulation::Multibody,
            Dynamics::Paper { .. } => Formulation::Paper,
        }
    }
    /// The integration parameters (the integrator resolved for the
    /// formulation).
    pub fn integration(&self) -> IntegrationParameters {
        self.integration
    }
    /// Number of guiders n.
    pub fn guiders(&self) -> usize {
        self.params.guiders
    }
    /// Number of cables (and motors).
    pub fn cable_count(&self) -> usize {
        self.cables().count
    }
    /// Where the cables run: holes per guider, end guiders.
    pub fn cables(&self) -> &CableTable {
        match &self.dynamics {
            Dynamics::Multibody(c) => &c.cables,
            Dynamics::Paper { cables, .. } => cables,
        }
    }
    /// Per-segment lengths, stiffnesses, sections and locks.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Natural length L0 of segment i (0-based), m.
    pub fn l0(&self, i: usize) -> f64 {
        self.layout.l0[i]
    }
    /// Coordinates per segment: 4 (multibody) or 3 (paper).
    pub fn dof_per_segment(&self) -> usize {
        match self.dynamics {
            Dynamics::Multibody(_) => DOF_PER_SEGMENT,
            Dynamics::Paper { .. } => 3,
        }
    }
    /// Total number of generalised coordinates.
    pub fn nq(&self) -> usize {
        self.dof_per_segment() * self.guiders()
    }

    /// A copy of this model with another step and integrator.
    pub fn with_integration(
        &self,
        dt: f64,
        integrator: IntegratorKind,
    ) -> Result<Self, ParamError> {
        let s = IntegrationParameters {
            dt,
            integrator,
            ..self.integration
        }
        .settings();
        validate_settings(&s)?;
        let mut m = self.clone();
        m.integration = IntegrationParameters {
            dt,
            integrator: integrator.resolve(self.formulation()),
            ..m.integration
        };
        Ok(m)
    }

    /// A copy with other adaptive tolerances.
    pub fn with_tolerances(&self, rtol: f64, atol: f64) -> Self {
        let mut m = self.clone();
        m.integration.rtol = rtol;
        m.integration.atol = atol;
        m
    }

    /// Fresh scratch memory for [`step`](fn@crate::sim::step).
    pub fn workspace(&self) -> Workspace {
        let n = self.guiders();
        let nq = self.nq();
        Workspace {
            dynamics: match self.dynamics {
                Dynamics::Multibody(_) => DynamicsWorkspace::Multibody(MbScratch::new(n)),
                Dynamics::Paper { .. } => DynamicsWorkspace::Paper(PaperWorkspace::new(n)),
            },
            integrator_buffers: Buffers::new(nq),
            dopri: None,
            loads: Loads {
                motor: vec![0.0; self.cable_count()],
                external: vec![Vector3::zeros(); n],
                moments: Vec::new(),
                locks: vec![None; n],
                creep: Vec::new(),
            },
            prev_q: Vec::new(),
        }
    }

    /// Straight, each chamber at its rest chord (`segment_length`, or
    /// `effects.natural_length`), at rest, t = 0; a viscoelastic model's
    /// Maxwell arms relaxed there.
    pub fn straight_state(&self) -> State {
        let n = self.guiders();
        let mut q = vec![0.0; self.nq()];
        let dof = self.dof_per_segment();
        for i in 0..n {
            q[dof * i + dof - 1] = self.rest_chord(i);
        }
        let mut s = State {
            t: 0.0,
            step: 0,
            v: vec![0.0; q.len()],
            q,
            locks: vec![None; n],
            creep: Vec::new(),
        };
        self.relax_creep(&mut s);
        s
    }

    /// Rest chord of segment i (0-based), m: its natural length L0, or
    /// `effects.natural_length`'s value.
    pub fn rest_chord(&self, i: usize) -> f64 {
        self.effects.rest_chord(i, self.l0(i))
    }

    /// Set a viscoelastic model's Maxwell arms relaxed at the state's pose
    /// (their dashpots at the displacement from rest, so they carry no
    /// force): what a pose held for long leaves. Empty creep state for a
    /// model without `effects.viscoelastic`.
    pub fn relax_creep(&self, state: &mut State) {
        state.creep.clear();
        if let Dynamics::Multibody(c) = &self.dynamics
            && c.creep.is_some()
        {
            state.creep.extend(c.displacement(&state.q));
        }
    }

    /// The initial state of a run: see [`InitialCondition`].
    pub fn initial_state(
        &self,
        initial: InitialCondition,
        first_inputs: &Inputs,
    ) -> Result<State, SimError> {
        match initial {
            InitialCondition::Straight => Ok(self.straight_state()),
            InitialCondition::Gravity => self.equilibrium(&Inputs::default()),
            InitialCondition::FirstInputs => self.equilibrium(first_inputs),
        }
    }

    /// Resolve inputs into loads (checks guider indices).
    pub(super) fn resolve(
        &self,
        state: &State,
        inputs: &Inputs,
        loads: &mut Loads,
    ) -> Result<(), SimError> {
        let n = self.guiders();
        let nc = self.cable_count();
        if inputs.motor_forces.len() > nc {
            return Err(SimError::Input(format!(
                "{} motor forces {:?} but the robot has {nc} cables",
                inputs.motor_forces.len(),
                inputs.motor_forces
            )));
        }
        loads.motor.clear();
        loads.motor.extend((0..nc).map(|j| {
            let f = inputs.motor_forces.get(j).copied().unwrap_or(0.0);
            if f.is_finite() { f.max(0.0) } else { 0.0 }
        }));
        if inputs.motor_forces.iter().any(|f| !f.is_finite()) {
            return Err(SimError::Input(format!(
                "non-finite motor force {:?}",
                inputs.motor_forces
            )));
        }
        loads.moments.clear();
        for m in &inputs.moments {
            if m.guider < 1 || m.guider > n {
                return Err(SimError::Input(format!(
                    "external moment on guider {} but the robot has guiders 1..{n}",
                    m.guider
                )));
            }
            if m.moment.iter().any(|x| !x.is_finite()) {
                return Err(SimError::Input(format!(
                    "non-finite external moment {:?}",
                    m.moment
                )));
            }
            if loads.moments.is_empty() {
                loads.moments.resize(n, Vector3::zeros());
            }
            loads.moments[m.guider - 1] += Vector3::from(m.moment);
        }
        loads
            .external
            .iter_mut()
            .for_each(|f| *f = Vector3::zeros());
        for e in &inputs.external {
            if e.guider < 1 || e.guider > n {
                return Err(SimError::Input(format!(
                    "external force on guider {} but the robot has guiders 1..{n}",
                    e.guider
                )));
            }
            if e.force.iter().any(|f| !f.is_finite()) {
                return Err(SimError::Input(format!(
                    "non-finite external force {:?}",
                    e.force
                )));
            }
            loads.external[e.guider - 1] += Vector3::from(e.force);
        }
        // `force` terms: from the step that starts at (or, within the
        // sample rule's 1e-9 s, just before) their switch-on time.
        for t in &self.effects.terms {
            if let (crate::sim::terms::TermKind::Force, Some(g), Some(f)) =
                (t.kind, t.guider, t.force)
                && state.t >= t.from - 1e-9
                && (1..=n).contains(&g)
            {
                loads.external[g - 1] += Vector3::from(f);
            }
        }
        loads.creep.clear();
        if let Dynamics::Multibody(c) = &self.dynamics
            && let Some(ve) = c.creep
        {
            if state.creep.len() != state.q.len() {
                return Err(SimError::Input(format!(
                    "the state carries {} Maxwell-arm values but the viscoelastic model needs {} (one per coordinate; states from Model::straight_state or Model::equilibrium have them)",
                    state.creep.len(),
                    state.q.len()
                )));
            }
            // The Maxwell arm's pull (1 - r) k z, held over the step.
            let arm = ve.arm();
            for i in 0..n {
                let k = c.joint_k(i);
                for (j, kj) in k.iter().enumerate() {
                    loads
                        .creep
                        .push(arm * kj * state.creep[DOF_PER_SEGMENT * i + j]);
                }
            }
        }
        let dof = self.dof_per_segment();
        for (i, l) in loads.locks.iter_mut().enumerate() {
            *l = state.locks.get(i).cloned().flatten().map(|v| {
                let mut a = [0.0; 4];
                a[..dof].copy_from_slice(&v[..dof]);
                a
            });
        }
        Ok(())
    }

    /// Chord of segment i in the state (m).
    pub fn chord(&self, q: &[f64], i: usize) -> f64 {
        match self.dynamics {
            Dynamics::Multibody(_) => q[DOF_PER_SEGMENT * i + 3],
            Dynamics::Paper { .. } => {
                let th = q[3 * i];
                q[3 * i + 2] / super::math::arc_over_chord(th)
            }
        }
    }

    /// Engage or release locks at a step boundary (no coordinate moves).
    pub(super) fn update_locks(&self, state: &mut State, lock: bool) {
        let dof = self.dof_per_segment();
        for i in 0..self.guiders() {
            if !lock {
                state.locks[i] = None;
            } else if state.locks[i].is_none()
                && self.layout.lockable[i]
                && self.chord(&state.q, i) <= self.rest_chord(i) - self.params.lock_gap
            {
                state.locks[i] = Some(state.q[dof * i..dof * i + dof].to_vec());
            }
        }
    }
}

/// The paper formulation's coordinates (three per chamber, no twist) have no
/// place for a `[[effects.term]]`: the error names the first term.
pub(crate) fn paper_takes_no_terms(effects: &Effects) -> Result<(), ParamError> {
    match effects.terms.first() {
        None => Ok(()),
        Some(t) => Err(ParamError {
            key: "effects.term[0].kind".into(),
            value: t.kind.as_str().into(),
            expected: "model.formulation = \"multibody\": generalised-force terms act on the multibody \
                       formulation's four coordinates per chamber (the paper formulation has three, \
                       and no twist)"
                .into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(n: usize) -> Model {
        let p = RobotParams {
            guiders: n,
            ..RobotParams::default()
        };
        Model::new(p, Formulation::Multibody, &SimSettings::default()).unwrap()
    }

    /// A multibody workspace holds no paper-formulation matrices; a paper
    /// one does (reference: the formulation; exact).
    #[test]
    fn paper_storage_only_for_the_paper_formulation() {
        assert!(model(50).workspace().paper_matrices().is_none());
        let p = Model::new(
            RobotParams {
                guiders: 50,
                ..RobotParams::default()
            },
            Formulation::Paper,
            &SimSettings::default(),
        )
        .unwrap();
        assert!(p.workspace().paper_matrices().is_some());
    }
}
