//! The immutable [`Model`], the plain-data [`State`], the per-step [`Inputs`],
//! and the one entry point [`step`], in the shape of MuJoCo's
//! `mj_step(const mjModel*, mjData*)`. Scratch memory lives in a [`Workspace`]
//! that is not part of the state.

use super::effects::Effects;
pub use super::error::{ParamError, SimError};
use super::integrate::{self, Buffers, Dopri5, System};
pub use super::integration_params::IntegrationParameters;
use super::kinematics::{self, DOF_PER_SEGMENT};
use super::krylov;
use super::multibody::{CableTable, JointConsts, Loads, MbConsts, MbWorkspace};
use super::paper::{PaperConsts, PaperWorkspace};
use super::params::{Formulation, InitialCondition, IntegratorKind, RobotParams, SimSettings};
use super::robot::{self, Layout};
pub use super::state::{
    Energy, ExternalForce, ExternalMoment, Inputs, Observation, Pose, SegmentObs, State,
    first_three,
};
pub use super::validate::{MAX_GUIDERS, validate_robot, validate_settings};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// The compiled, validated, immutable model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    params: RobotParams,
    formulation: Formulation,
    integration: IntegrationParameters,
    layout: Layout,
    mb: MbConsts,
    paper: PaperConsts,
    effects: Effects,
}

/// Scratch memory of [`step`]; create with [`Model::workspace`].
#[derive(Clone, Debug)]
pub struct Workspace {
    mb: MbWorkspace,
    /// The paper formulation's dense matrices (O(n²)): made on first use by
    /// that formulation only, so a multibody workspace stays O(n).
    paper: Option<PaperWorkspace>,
    /// Stage vectors of the fixed-step integrators.
    integrator_buffers: Buffers,
    /// Generalised forces τ of one evaluation (N·m or N per coordinate).
    joint_forces: Vec<f64>,
    /// The adaptive integrator's state, when that integrator runs.
    dopri: Option<Dopri5>,
    /// The loads of the current step (motor forces, external forces, locks).
    loads: Loads,
    /// Per segment, the 4x4 stiffness K of its springs and engaged lock.
    joint_stiffness: Vec<nalgebra::Matrix4<f64>>,
    /// Per segment, the armature γhD + (γh)²K of the Rosenbrock-W matrix.
    armature: Vec<nalgebra::Matrix4<f64>>,
}

/// How the static equilibrium's Newton steps solve their linear system.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StaticSolver {
    /// [`StaticSolver::Dense`] for the paper formulation (whose own equations
    /// are dense) and for chains of at most [`DENSE_STATIC_MAX_DOF`]
    /// coordinates; [`StaticSolver::Krylov`] for longer multibody chains.
    #[default]
    Auto,
    /// Central-difference Jacobian and dense LU: O(nq²) memory, O(nq³) time.
    Dense,
    /// Matrix-free GMRES preconditioned by the joint stiffness: O(nq) memory,
    /// O(nq) time per Jacobian-vector product.
    Krylov,
}

/// Largest number of coordinates whose equilibrium [`StaticSolver::Auto`]
/// solves densely (a 256 × 256 Jacobian is 0.5 MB; every built-in scenario
/// is far below it).
pub const DENSE_STATIC_MAX_DOF: usize = 256;

/// GMRES basis size (restart length) of [`StaticSolver::Krylov`]: 51 vectors
/// of nq numbers.
const KRYLOV_RESTART: usize = 50;

/// Most Jacobian-vector products in one Newton step of [`StaticSolver::Krylov`].
const KRYLOV_MAX_PRODUCTS: usize = 600;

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
        effects.validate(params.guiders, params.damping_bending)?;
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
        let cables = robot::cable_table(p, &layout, &e.cable_moment_arm)?;
        let mb = MbConsts {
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
            segments,
            cables,
        };
        let paper = PaperConsts::new(p);
        Ok(Self {
            params,
            formulation,
            integration: IntegrationParameters {
                integrator: settings.integrator.resolve(formulation),
                ..IntegrationParameters::from(settings)
            },
            layout,
            mb,
            paper,
            effects,
        })
    }

    /// A copy of this model with other effects (validated).
    pub fn with_effects(&self, effects: Effects) -> Result<Self, ParamError> {
        let s = self.integration.settings();
        Self::with_effects_and_settings(self.params.clone(), self.formulation, &s, effects)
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
    /// benchmarks and tests that drive [`MbWorkspace`] directly).
    pub fn multibody_consts(&self) -> &MbConsts {
        &self.mb
    }
    pub fn params(&self) -> &RobotParams {
        &self.params
    }
    pub fn formulation(&self) -> Formulation {
        self.formulation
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
        self.mb.cables.count
    }
    /// Where the cables run: holes per guider, end guiders.
    pub fn cables(&self) -> &CableTable {
        &self.mb.cables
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
        match self.formulation {
            Formulation::Multibody => DOF_PER_SEGMENT,
            Formulation::Paper => 3,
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
            integrator: integrator.resolve(self.formulation),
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

    /// Fresh scratch memory for [`step`].
    pub fn workspace(&self) -> Workspace {
        let n = self.guiders();
        let nq = self.nq();
        Workspace {
            mb: MbWorkspace::new(n),
            paper: match self.formulation {
                Formulation::Paper => Some(PaperWorkspace::new(n)),
                Formulation::Multibody => None,
            },
            integrator_buffers: Buffers::new(nq),
            joint_forces: vec![0.0; nq],
            dopri: None,
            joint_stiffness: vec![nalgebra::Matrix4::zeros(); n],
            armature: vec![nalgebra::Matrix4::zeros(); n],
            loads: Loads {
                motor: vec![0.0; self.cable_count()],
                external: vec![Vector3::zeros(); n],
                moments: Vec::new(),
                locks: vec![None; n],
            },
        }
    }

    /// Straight, natural length, at rest, t = 0.
    pub fn straight_state(&self) -> State {
        let n = self.guiders();
        let mut q = vec![0.0; self.nq()];
        let dof = self.dof_per_segment();
        for i in 0..n {
            q[dof * i + dof - 1] = self.l0(i);
        }
        State {
            t: 0.0,
            step: 0,
            v: vec![0.0; q.len()],
            q,
            locks: vec![None; n],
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
    fn resolve(&self, state: &State, inputs: &Inputs, loads: &mut Loads) -> Result<(), SimError> {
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
        match self.formulation {
            Formulation::Multibody => q[DOF_PER_SEGMENT * i + 3],
            Formulation::Paper => {
                let th = q[3 * i];
                q[3 * i + 2] / super::math::arc_over_chord(th)
            }
        }
    }

    /// Engage or release locks at a step boundary (no coordinate moves).
    fn update_locks(&self, state: &mut State, lock: bool) {
        let dof = self.dof_per_segment();
        for i in 0..self.guiders() {
            if !lock {
                state.locks[i] = None;
            } else if state.locks[i].is_none()
                && self.layout.lockable[i]
                && self.chord(&state.q, i) <= self.l0(i) - self.params.lock_gap
            {
                state.locks[i] = Some(state.q[dof * i..dof * i + dof].to_vec());
            }
        }
    }

    /// Static equilibrium at rest under gravity and the given inputs (cable
    /// forces, external forces; locks are ignored): Newton's method on the
    /// generalised force balance, from the straight pose.
    pub fn equilibrium(&self, inputs: &Inputs) -> Result<State, SimError> {
        let start = self.straight_state();
        self.equilibrium_from(&start, inputs)
    }

    /// Static equilibrium starting the Newton iteration from `start`
    /// (its locks are kept and act as springs), with the linear solver
    /// [`StaticSolver::Auto`] picks.
    pub fn equilibrium_from(&self, start: &State, inputs: &Inputs) -> Result<State, SimError> {
        self.equilibrium_with(start, inputs, StaticSolver::Auto)
    }

    /// [`Model::equilibrium_from`] with a chosen linear solver for the Newton
    /// steps. Both solvers stop on the same test: the largest residual force,
    /// each coordinate's divided by its scale (EI/L0 in N·m for the angles,
    /// K·L0 in N for the chords), below 1e-13, or a Newton step below 1e-15
    /// (rad or m); after 60 iterations a residual below 1e-9 is accepted.
    pub fn equilibrium_with(
        &self,
        start: &State,
        inputs: &Inputs,
        solver: StaticSolver,
    ) -> Result<State, SimError> {
        let nq = self.nq();
        let solver = match solver {
            StaticSolver::Auto
                if self.formulation == Formulation::Paper || nq <= DENSE_STATIC_MAX_DOF =>
            {
                StaticSolver::Dense
            }
            StaticSolver::Auto => StaticSolver::Krylov,
            s => s,
        };
        let mut ws = self.workspace();
        let mut state = start.clone();
        state.v.iter_mut().for_each(|x| *x = 0.0);
        let mut loads = ws.loads.clone();
        self.resolve(&state, inputs, &mut loads)?;
        let mut r = vec![0.0; nq];
        let mut rp = vec![0.0; nq];
        let mut rm = vec![0.0; nq];
        let scale = self.static_scale();
        let max_iter = 60;
        let mut last = f64::INFINITY;
        for iteration in 1..=max_iter {
            self.static_residual(&mut ws, &state.q, &loads, &mut r);
            let norm = weighted_norm(&r, &scale);
            last = norm;
            if norm < 1e-13 {
                return self.physical_equilibrium(state);
            }
            let dx = match solver {
                StaticSolver::Krylov => self.krylov_newton_step(
                    &mut ws, &state.q, &loads, &r, &scale, &mut rp, &mut rm, iteration, norm,
                )?,
                StaticSolver::Dense | StaticSolver::Auto => self
                    .dense_newton_step(&mut ws, &state.q, &loads, &r, &mut rp, &mut rm)
                    .ok_or(SimError::EquilibriumSingular {
                        iteration,
                        residual: norm,
                    })?,
            };
            // Backtracking line search on the residual norm.
            let mut alpha = 1.0;
            let base = state.q.clone();
            loop {
                for k in 0..nq {
                    state.q[k] = base[k] - alpha * dx[k];
                }
                self.static_residual(&mut ws, &state.q, &loads, &mut rp);
                if weighted_norm(&rp, &scale) < norm || alpha < 1e-3 {
                    break;
                }
                alpha *= 0.5;
            }
            let dx_max = dx.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if dx_max * alpha < 1e-15 {
                return self.physical_equilibrium(state);
            }
        }
        if last < 1e-9 {
            return self.physical_equilibrium(state);
        }
        Err(SimError::Equilibrium {
            iterations: max_iter,
            residual: last,
        })
    }

    /// A converged equilibrium, if it lies in the range a step accepts
    /// (chords 0.05-5 L0, bends below 180°).
    fn physical_equilibrium(&self, state: State) -> Result<State, SimError> {
        match check_state(self, &state) {
            Ok(()) => Ok(state),
            Err(SimError::Diverged {
                guider,
                quantity,
                value,
                limit,
                ..
            }) => Err(SimError::EquilibriumUnphysical {
                guider,
                quantity,
                value,
                limit,
            }),
            Err(e) => Err(e),
        }
    }

    /// Finite-difference step of coordinate k (rad, or m for chords and
    /// lengths): 1e-6 of its unit.
    fn static_unit(&self, k: usize) -> f64 {
        if k % self.dof_per_segment() == self.dof_per_segment() - 1 {
            self.l0(k / self.dof_per_segment())
        } else {
            1.0
        }
    }

    /// Newton step J⁻¹ r with the Jacobian J by central differences (one
    /// column per coordinate, 2·nq residuals) and a dense LU: O(nq²) memory,
    /// O(nq³) time. `None` when J is singular.
    fn dense_newton_step(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        loads: &Loads,
        r: &[f64],
        rp: &mut [f64],
        rm: &mut [f64],
    ) -> Option<Vec<f64>> {
        let nq = q.len();
        let mut jac = DMatrix::zeros(nq, nq);
        let mut qp = q.to_vec();
        for k in 0..nq {
            let h = 1e-6 * self.static_unit(k);
            let orig = qp[k];
            qp[k] = orig + h;
            self.static_residual(ws, &qp, loads, rp);
            qp[k] = orig - h;
            self.static_residual(ws, &qp, loads, rm);
            qp[k] = orig;
            for i in 0..nq {
                jac[(i, k)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let rhs = DVector::from_column_slice(r);
        jac.lu().solve(&rhs).map(|dx| dx.as_slice().to_vec())
    }

    /// Newton step J⁻¹ r without forming J: GMRES on the scaled system
    /// `(S⁻¹ J P) z = S⁻¹ r`, dx = P z, where S holds the residual scales
    /// ([`Model::static_scale`]) and the right preconditioner P = −(joint
    /// stiffness)⁻¹ S is the inverse of the chambers' (and engaged locks')
    /// diagonal spring stiffness, the part of J that does not couple
    /// segments. Each product with J is a central difference of the static
    /// residual along the direction (2 residuals, O(n) time and memory).
    /// The linear tolerance tightens with the residual (Eisenstat-Walker
    /// style: ‖S⁻¹r‖₂ clamped to [1e-10, 1e-3]), so the Newton iteration
    /// stays superlinear.
    #[allow(clippy::too_many_arguments)]
    fn krylov_newton_step(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        loads: &Loads,
        r: &[f64],
        scale: &[f64],
        rp: &mut [f64],
        rm: &mut [f64],
        iteration: usize,
        residual: f64,
    ) -> Result<Vec<f64>, SimError> {
        let nq = q.len();
        let dof = self.dof_per_segment();
        let p = &self.params;
        let unit: Vec<f64> = (0..nq).map(|k| self.static_unit(k)).collect();
        let precond: Vec<f64> = (0..nq)
            .map(|k| {
                let i = k / dof;
                let stiffness = match self.formulation {
                    Formulation::Multibody => self.mb.rates(i, &loads.locks[i]).0[k % dof],
                    Formulation::Paper => {
                        let kk = [
                            p.bending_stiffness / p.segment_length,
                            p.torsional_stiffness / p.segment_length,
                            p.linear_stiffness,
                        ][k % dof];
                        let lock = if loads.locks[i].is_some() {
                            p.lock_stiffness_factor
                        } else {
                            0.0
                        };
                        kk * (1.0 + lock)
                    }
                };
                -scale[k] / stiffness
            })
            .collect();
        let b: Vec<f64> = r.iter().zip(scale).map(|(r, s)| r / s).collect();
        let bnorm = b.iter().map(|x| x * x).sum::<f64>().sqrt();
        let rtol = bnorm.clamp(1e-10, 1e-3);
        let mut qs = q.to_vec();
        let mut w = vec![0.0; nq];
        let apply = |z: &[f64], y: &mut [f64]| {
            let mut wmax = 0.0f64;
            for k in 0..nq {
                w[k] = precond[k] * z[k];
                wmax = wmax.max((w[k] / unit[k]).abs());
            }
            if wmax == 0.0 || !wmax.is_finite() {
                let fill = if wmax == 0.0 { 0.0 } else { f64::NAN };
                y.iter_mut().for_each(|v| *v = fill);
                return;
            }
            let eps = 1e-6 / wmax;
            for k in 0..nq {
                qs[k] = q[k] + eps * w[k];
            }
            self.static_residual(ws, &qs, loads, rp);
            for k in 0..nq {
                qs[k] = q[k] - eps * w[k];
            }
            self.static_residual(ws, &qs, loads, rm);
            for k in 0..nq {
                y[k] = (rp[k] - rm[k]) / (2.0 * eps) / scale[k];
            }
        };
        let mut z = vec![0.0; nq];
        let restart = nq.min(KRYLOV_RESTART);
        let out = krylov::gmres(apply, &b, &mut z, restart, KRYLOV_MAX_PRODUCTS, rtol);
        // No progress (or a NaN residual): no usable Newton direction.
        if out.relative_residual.is_nan() || out.relative_residual >= 0.999 {
            return Err(SimError::EquilibriumKrylov {
                iteration,
                residual,
                products: out.iterations,
                relative: out.relative_residual,
            });
        }
        Ok(z.iter().zip(&precond).map(|(z, p)| p * z).collect())
    }

    /// Per-coordinate force scale for the residual norm (N·m or N per unit).
    fn static_scale(&self) -> Vec<f64> {
        let dof = self.dof_per_segment();
        (0..self.nq())
            .map(|k| {
                let i = k / dof;
                if k % dof == dof - 1 {
                    self.layout.axial[i] * self.l0(i)
                } else {
                    self.layout.bending[i] / self.l0(i)
                }
            })
            .collect()
    }

    /// Generalised force balance at rest: internal + cable + gravity + external.
    fn static_residual(&self, ws: &mut Workspace, q: &[f64], loads: &Loads, r: &mut [f64]) {
        r.iter_mut().for_each(|x| *x = 0.0);
        let zero = vec![0.0; q.len()];
        match self.formulation {
            Formulation::Multibody => {
                ws.mb.kinematics(q, &zero);
                ws.mb.internal_static(&self.mb, q, loads, r);
                ws.mb
                    .static_loads(&self.mb, &loads.external, &loads.moments, r);
            }
            Formulation::Paper => {
                let n = self.guiders();
                ws.paper
                    .get_or_insert_with(|| PaperWorkspace::new(n))
                    .static_residual(&self.paper, q, loads, r);
            }
        }
    }

    /// Everything worth reporting about a state.
    pub fn observe(
        &self,
        state: &State,
        inputs: &Inputs,
        ws: &mut Workspace,
    ) -> Result<Observation, SimError> {
        let mut loads = ws.loads.clone();
        self.resolve(state, inputs, &mut loads)?;
        let n = self.guiders();
        let mut o = Observation {
            t: state.t,
            world_from_guider: Vec::with_capacity(n),
            segments: Vec::with_capacity(n),
            cable_tension_top: vec![0.0; self.cable_count()],
            cable_length: vec![0.0; self.cable_count()],
            energy: Energy::default(),
            locked: state.locks.iter().map(|l| l.is_some()).collect(),
        };
        match self.formulation {
            Formulation::Multibody => {
                // Poses, velocities, tensions and span lengths; the generalised
                // force itself is not needed (no articulated-body pass).
                let mut force = vec![0.0; self.nq()];
                let mut tau = vec![0.0; self.nq()];
                ws.mb
                    .generalised_force(&self.mb, &state.q, &state.v, &loads, &mut tau, &mut force);
                let mut grav = 0.0;
                let nc = self.cable_count();
                let mut cl = vec![0.0; nc];
                for i in 0..n {
                    let (r, p) = ws.mb.pose(i);
                    grav -= self.mb.mass_of(i) * self.mb.gravity.dot(&p);
                    o.world_from_guider.push(Pose {
                        rotation: r,
                        translation: p,
                    });
                    let q = &state.q[4 * i..4 * i + 4];
                    let (th, ph) = kinematics::bend_angle_plane(q[0], q[1]);
                    o.segments.push(SegmentObs {
                        theta: th,
                        phi: ph,
                        psi: q[2],
                        length: kinematics::arc_length(q[3], th),
                        chord: q[3],
                        bend: [q[0], q[1]],
                    });
                    let (t, l) = ws.mb.spans(i);
                    for j in 0..nc {
                        cl[j] += l[j];
                        if i + 1 == self.mb.cables.ends[j] {
                            o.cable_tension_top[j] = t[j];
                        }
                    }
                }
                o.cable_length = cl;
                o.energy = Energy {
                    kinetic: ws.mb.kinetic_energy(&self.mb),
                    elastic: self.elastic_energy(state),
                    gravity: grav,
                };
            }
            Formulation::Paper => {
                ws.paper
                    .get_or_insert_with(|| PaperWorkspace::new(n))
                    .observe(&self.paper, state, &loads, &mut o);
                o.energy.elastic = self.elastic_energy(state);
            }
        }
        Ok(o)
    }

    /// Elastic energy of the chambers (and engaged locks), J.
    pub fn elastic_energy(&self, state: &State) -> f64 {
        let dof = self.dof_per_segment();
        let mut e = 0.0;
        for i in 0..self.guiders() {
            let q = &state.q[dof * i..dof * i + dof];
            match self.formulation {
                Formulation::Multibody => {
                    let j = self.mb.joint_of(i);
                    let jk = self.mb.joint_k(i);
                    let on_arc = self.mb.segments.get(i).is_some_and(|s| s.axial_on_arc);
                    for k in 0..4 {
                        let (x, x0) = if on_arc && k == 3 {
                            (
                                super::multibody::arc_and_gradient(q[0], q[1], q[3]).0,
                                j.q0[3],
                            )
                        } else {
                            (q[k], j.q0[k])
                        };
                        e += 0.5 * jk[k] * (x - x0).powi(2);
                        if let Some(l) = &state.locks[i] {
                            let xl = if on_arc && k == 3 {
                                super::multibody::arc_and_gradient(l[0], l[1], l[3]).0
                            } else {
                                l[k]
                            };
                            e += 0.5 * self.mb.lock_factor * jk[k] * (x - xl).powi(2);
                        }
                    }
                }
                Formulation::Paper => {
                    e += self
                        .paper
                        .elastic_energy_segment(q, state.locks[i].as_deref());
                }
            }
        }
        e
    }
}

/// Largest |r_k / scale_k|; infinite when any entry is not finite (a NaN
/// residual must not read as converged).
fn weighted_norm(r: &[f64], scale: &[f64]) -> f64 {
    r.iter().zip(scale).fold(0.0, |m, (x, s)| {
        let v = (x / s).abs();
        if v.is_finite() {
            m.max(v)
        } else {
            f64::INFINITY
        }
    })
}

/// The multibody system as the integrators see it.
struct MbSystem<'a> {
    c: &'a MbConsts,
    loads: &'a Loads,
    ws: &'a mut MbWorkspace,
    joint_forces: &'a mut Vec<f64>,
    /// Per-segment stiffness in the W matrix: springs and locks.
    joint_stiffness: &'a mut Vec<nalgebra::Matrix4<f64>>,
    /// Per-segment armature γhD + (γh)²K of the W matrix.
    armature: &'a mut Vec<nalgebra::Matrix4<f64>>,
}

impl System for MbSystem<'_> {
    fn dim(&self) -> usize {
        self.joint_forces.len()
    }
    fn accel(&mut self, q: &[f64], v: &[f64], a: &mut [f64]) {
        self.ws
            .accel(self.c, q, v, self.loads, self.joint_forces, a);
    }
    fn factor_w(&mut self, gh: f64) {
        for (i, a) in self.armature.iter_mut().enumerate() {
            let (k, d) = self.c.rates(i, &self.loads.locks[i]);
            // Springs and locks only: the cable's geometric stiffness was tried
            // here and left out (no accuracy gain on Fig 6(b), 60% more cost).
            let mut kb = nalgebra::Matrix4::zeros();
            for j in 0..4 {
                kb[(j, j)] += k[j];
            }
            self.joint_stiffness[i] = kb;
            *a = kb * (gh * gh);
            for j in 0..4 {
                a[(j, j)] += gh * d[j];
            }
        }
        self.ws.factor_w(self.c, self.armature);
    }
    fn solve_w(&mut self, rhs: &mut [f64]) {
        self.ws.solve_w(rhs);
    }
    /// The generalised force by inverse dynamics (no articulated-body pass),
    /// then one solve with the factored W.
    fn stage0(
        &mut self,
        q: &[f64],
        v: &[f64],
        gh: f64,
        s: f64,
        ux: &mut [f64],
        uv: &mut [f64],
        _tmp: &mut [f64],
    ) {
        self.ws
            .generalised_force(self.c, q, v, self.loads, self.joint_forces, uv);
        self.factor_w(gh);
        for i in 0..self.c.n {
            let kb = &self.joint_stiffness[i];
            for j in 0..4 {
                let idx = 4 * i + j;
                let mut kv = 0.0;
                for l in 0..4 {
                    kv += kb[(j, l)] * v[4 * i + l];
                }
                uv[idx] = s * (uv[idx] - gh * kv);
            }
        }
        self.ws.solve_w(uv);
        for k in 0..q.len() {
            ux[k] = s * v[k] + gh * uv[k];
        }
    }
    fn apply_kd(&self, gh: f64, rx: &[f64], rv: &[f64], out: &mut [f64]) {
        for i in 0..self.c.n {
            let (_, d) = self.c.rates(i, &self.loads.locks[i]);
            let kb = &self.joint_stiffness[i];
            for j in 0..4 {
                let idx = 4 * i + j;
                let mut acc = d[j] * rv[idx];
                for l in 0..4 {
                    acc += kb[(j, l)] * (rx[4 * i + l] + gh * rv[4 * i + l]);
                }
                out[idx] = acc;
            }
        }
    }
}

/// Advance the state by one step of the model's dt under `inputs` (held over
/// the step). Locks engage or release at the step's start. Errors when the
/// inputs do not fit or the state becomes non-finite or explodes.
pub fn step(
    model: &Model,
    state: &mut State,
    inputs: &Inputs,
    ws: &mut Workspace,
) -> Result<(), SimError> {
    model.update_locks(state, inputs.lock);
    let mut loads = std::mem::take(&mut ws.loads);
    let res = model.resolve(state, inputs, &mut loads);
    if let Err(e) = res {
        ws.loads = loads;
        return Err(e);
    }
    let h = model.integration.dt;
    let (q, v) = (&mut state.q, &mut state.v);
    let result = match model.formulation {
        Formulation::Multibody => {
            let mut sys = MbSystem {
                c: &model.mb,
                loads: &loads,
                ws: &mut ws.mb,
                joint_forces: &mut ws.joint_forces,
                joint_stiffness: &mut ws.joint_stiffness,
                armature: &mut ws.armature,
            };
            advance(
                model,
                &mut sys,
                q,
                v,
                state.t,
                h,
                &mut ws.integrator_buffers,
                &mut ws.dopri,
            )
        }
        Formulation::Paper => {
            let n = model.guiders();
            let mut sys = ws
                .paper
                .get_or_insert_with(|| PaperWorkspace::new(n))
                .system(&model.paper, &loads);
            advance(
                model,
                &mut sys,
                q,
                v,
                state.t,
                h,
                &mut ws.integrator_buffers,
                &mut ws.dopri,
            )
        }
    };
    ws.loads = loads;
    result?;
    state.step += 1;
    state.t += h;
    check_state(model, state)
}

fn gamma(model: &Model) -> f64 {
    match model.formulation {
        Formulation::Multibody => integrate::ROS2_GAMMA,
        Formulation::Paper => integrate::ROS2_GAMMA_ROBUST,
    }
}

#[allow(clippy::too_many_arguments)]
fn advance<S: System>(
    model: &Model,
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    t: f64,
    h: f64,
    buf: &mut Buffers,
    dopri: &mut Option<Dopri5>,
) -> Result<(), SimError> {
    match model.integration.integrator.resolve(model.formulation) {
        IntegratorKind::Ros2 => integrate::ros2_step(sys, q, v, h, gamma(model), buf),
        IntegratorKind::Ros2x => integrate::ros2x_step(sys, q, v, h, gamma(model), buf),
        IntegratorKind::Ros34pw2 | IntegratorKind::Auto => {
            static TABLEAU: std::sync::OnceLock<integrate::RosTableau> = std::sync::OnceLock::new();
            let tab = TABLEAU.get_or_init(integrate::ros34pw2_tableau);
            integrate::ros34pw2_step(sys, q, v, h, tab, buf)
        }
        IntegratorKind::Ros23 => {
            static TABLEAU: std::sync::OnceLock<integrate::RosTableau> = std::sync::OnceLock::new();
            let tab = TABLEAU.get_or_init(integrate::ros23_tableau);
            integrate::rosw_step(sys, q, v, h, tab, buf)
        }
        IntegratorKind::Rk4 => integrate::rk4_step(sys, q, v, h, buf),
        IntegratorKind::Dopri5 => {
            let d = dopri.get_or_insert_with(|| {
                Dopri5::new(model.integration.rtol, model.integration.atol, 1e-5)
            });
            d.advance(sys, q, v, t, h, buf)?;
        }
    }
    Ok(())
}

const Q_NAMES_MB: [&str; 4] = ["bending u_x", "bending u_y", "twist ψ", "chord C"];
const Q_NAMES_PAPER: [&str; 3] = ["bending θ", "rotation φ", "length L"];

fn check_state(model: &Model, state: &State) -> Result<(), SimError> {
    let dof = model.dof_per_segment();
    let names: &[&'static str] = match model.formulation {
        Formulation::Multibody => &Q_NAMES_MB,
        Formulation::Paper => &Q_NAMES_PAPER,
    };
    for i in 0..model.guiders() {
        for k in 0..dof {
            let idx = dof * i + k;
            if !state.q[idx].is_finite() {
                return Err(SimError::NonFinite {
                    t: state.t,
                    guider: i + 1,
                    quantity: names[k],
                });
            }
            if !state.v[idx].is_finite() {
                return Err(SimError::NonFinite {
                    t: state.t,
                    guider: i + 1,
                    quantity: "rate",
                });
            }
            if state.v[idx].abs() > 1e4 {
                return Err(SimError::Diverged {
                    t: state.t,
                    guider: i + 1,
                    quantity: names[k],
                    value: state.v[idx],
                    limit: "rate above 1e4 per second",
                });
            }
        }
        let l0 = model.l0(i);
        let len = state.q[dof * i + dof - 1];
        if len < 0.05 * l0 || len > 5.0 * l0 {
            return Err(SimError::Diverged {
                t: state.t,
                guider: i + 1,
                quantity: names[dof - 1],
                value: len,
                limit: "length outside 0.05-5 times segment_length",
            });
        }
        let bend = match model.formulation {
            Formulation::Multibody => {
                (state.q[dof * i].powi(2) + state.q[dof * i + 1].powi(2)).sqrt()
            }
            Formulation::Paper => state.q[dof * i].abs(),
        };
        if bend > std::f64::consts::PI {
            return Err(SimError::Diverged {
                t: state.t,
                guider: i + 1,
                quantity: names[0],
                value: bend,
                limit: "segment bent beyond 180°",
            });
        }
    }
    Ok(())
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

    /// A spatial bend: all three cables pulling unequally and a sideways
    /// load on the top guider, under gravity.
    fn bending_inputs(n: usize) -> Inputs {
        Inputs {
            motor_forces: vec![3.0, 1.0, 0.5],
            external: vec![ExternalForce {
                guider: n,
                force: [0.05, 0.03, 0.0],
            }],
            moments: vec![],
            lock: false,
        }
    }

    /// Reference: the dense Newton solve (central-difference Jacobian, LU).
    /// The matrix-free Newton-GMRES solve reaches the same equilibrium: both
    /// meet the solvers' own stopping test (largest scaled residual below
    /// 1e-13, see `equilibrium_with`), and the coordinates agree within 1e-10
    /// (rad, and m relative to L0), at n = 5 and at n = 30 (nq = 120, so
    /// GMRES restarts). The bend is checked to be real (some |u| > 0.01 rad).
    #[test]
    fn krylov_equilibrium_matches_the_dense_solve() {
        for n in [5usize, 30] {
            let m = model(n);
            let inp = bending_inputs(n);
            let start = m.straight_state();
            let dense = m
                .equilibrium_with(&start, &inp, StaticSolver::Dense)
                .unwrap();
            let krylov = m
                .equilibrium_with(&start, &inp, StaticSolver::Krylov)
                .unwrap();
            let scale = m.static_scale();
            let mut ws = m.workspace();
            let mut loads = ws.loads.clone();
            m.resolve(&start, &inp, &mut loads).unwrap();
            let mut r = vec![0.0; m.nq()];
            for (name, s) in [("dense", &dense), ("krylov", &krylov)] {
                m.static_residual(&mut ws, &s.q, &loads, &mut r);
                let norm = weighted_norm(&r, &scale);
                assert!(norm < 1e-13, "n = {n}, {name}: residual {norm:e}");
            }
            let bend = dense
                .q
                .iter()
                .enumerate()
                .filter(|(k, _)| k % 4 < 2)
                .fold(0.0f64, |a, (_, x)| a.max(x.abs()));
            assert!(bend > 0.01, "n = {n}: largest bend {bend} rad");
            let worst = (0..m.nq())
                .map(|k| (dense.q[k] - krylov.q[k]).abs() / m.static_unit(k))
                .fold(0.0f64, f64::max);
            println!("n = {n}: largest difference dense vs krylov {worst:.2e}");
            for k in 0..m.nq() {
                let d = (dense.q[k] - krylov.q[k]).abs() / m.static_unit(k);
                assert!(
                    d < 1e-10,
                    "n = {n}, coordinate {k}: dense {} vs krylov {} (difference {d:e})",
                    dense.q[k],
                    krylov.q[k]
                );
            }
        }
    }

    /// 1000 guiders standing under gravity would need the bottom chamber
    /// compressed by 1000 · m g / K = 0.080 m, more than L0 = 0.057 m
    /// (reference: that hand estimate): the equilibrium is an error naming
    /// guider 1's chord, not a state with a negative chord.
    #[test]
    fn unphysical_equilibrium_is_an_error() {
        let e = model(1000).equilibrium(&Inputs::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(e, SimError::EquilibriumUnphysical { guider: 1, .. })
                && msg.contains("no physical solution")
                && msg.contains("chord C of guider 1"),
            "{msg}"
        );
    }

    /// A NaN anywhere in the residual is an infinite norm, never a
    /// converged 0 (reference: the definition; exact).
    #[test]
    fn nan_residual_is_not_converged() {
        assert_eq!(weighted_norm(&[0.0, f64::NAN], &[1.0, 1.0]), f64::INFINITY);
        assert_eq!(weighted_norm(&[0.5, -2.0], &[1.0, 4.0]), 0.5);
    }

    /// A multibody workspace holds no paper-formulation matrices; a paper
    /// one does (reference: the formulation; exact).
    #[test]
    fn paper_storage_only_for_the_paper_formulation() {
        assert!(model(50).workspace().paper.is_none());
        let p = Model::new(
            RobotParams {
                guiders: 50,
                ..RobotParams::default()
            },
            Formulation::Paper,
            &SimSettings::default(),
        )
        .unwrap();
        assert!(p.workspace().paper.is_some());
    }
}
