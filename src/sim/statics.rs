//! The static equilibrium of a model: Newton's method on the generalised
//! force balance at rest, with a dense or a matrix-free linear solve per
//! step ([`StaticSolver`]).

use super::error::SimError;
use super::krylov;
use super::model::{Dynamics, Model, Workspace};
use super::multibody::Loads;
use super::solve::{Equations, NewtonOptions, NewtonOutcome, dense_newton_direction, newton};
use super::state::{Inputs, State};
use super::step::check_state;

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
                if matches!(self.dynamics, Dynamics::Paper { .. })
                    || nq <= DENSE_STATIC_MAX_DOF =>
            {
                StaticSolver::Dense
            }
            StaticSolver::Auto => StaticSolver::Krylov,
            s => s,
        };
        let mut ws = self.workspace();
        let mut state = start.clone();
        state.v.iter_mut().for_each(|x| *x = 0.0);
        self.relax_creep(&mut state);
        let mut loads = ws.loads.clone();
        self.resolve(&state, inputs, &mut loads)?;
        let scale = self.static_scale();
        let options = NewtonOptions {
            scale: &scale,
            tolerance: 1e-13,
            step_tolerance: 1e-15,
            max_iterations: 60,
            fallback_tolerance: 1e-9,
            min_step_fraction: 1e-3,
        };
        let mut eqs = StaticEquations {
            model: self,
            ws: &mut ws,
            loads: &loads,
        };
        let (mut rp, mut rm) = (vec![0.0; nq], vec![0.0; nq]);
        let outcome = newton(
            &mut eqs,
            &mut state.q,
            &options,
            |eqs, q, r, iteration, norm| match solver {
                StaticSolver::Krylov => self.krylov_newton_step(
                    eqs.ws, q, &loads, r, &scale, &mut rp, &mut rm, iteration, norm,
                ),
                StaticSolver::Dense | StaticSolver::Auto => {
                    dense_newton_direction(eqs, q, r, |k| 1e-6 * self.static_unit(k)).ok_or(
                        SimError::EquilibriumSingular {
                            iteration,
                            residual: norm,
                        },
                    )
                }
            },
        )?;
        match outcome {
            NewtonOutcome::Converged(_) => {
                // Held at rest for long: the Maxwell arms are relaxed.
                self.relax_creep(&mut state);
                self.physical_equilibrium(state)
            }
            NewtonOutcome::NotConverged {
                iterations,
                residual,
            } => Err(SimError::Equilibrium {
                iterations,
                residual,
            }),
        }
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
        let unit: Vec<f64> = (0..nq).map(|k| self.static_unit(k)).collect();
        let precond: Vec<f64> = (0..nq)
            .map(|k| {
                let i = k / dof;
                let stiffness = match &self.dynamics {
                    Dynamics::Multibody(c) => c.rates(i, &loads.locks[i]).0[k % dof],
                    Dynamics::Paper { consts: c, .. } => {
                        let kk = [c.ei / c.l0, c.ga / c.l0, c.k][k % dof];
                        let lock = if loads.locks[i].is_some() {
                            c.lock_factor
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
        let n = self.guiders();
        match &self.dynamics {
            Dynamics::Multibody(c) => {
                let mb = &mut ws.dynamics.multibody(n).bodies;
                mb.kinematics(q, &zero);
                mb.internal_static(c, q, loads, r);
                mb.static_loads(c, &loads.external, &loads.moments, r);
            }
            Dynamics::Paper { consts, .. } => {
                ws.dynamics.paper(n).static_residual(consts, q, loads, r);
            }
        }
    }
}

/// The static force balance of a model under fixed loads, as the Newton
/// solver sees it.
struct StaticEquations<'a> {
    model: &'a Model,
    ws: &'a mut Workspace,
    loads: &'a Loads,
}

impl Equations for StaticEquations<'_> {
    fn residual(&mut self, q: &[f64], r: &mut [f64]) {
        self.model.static_residual(self.ws, q, self.loads, r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::integration_params::SimSettings;
    use crate::sim::params::{Formulation, RobotParams};
    use crate::sim::solve::scaled_max_norm;
    use crate::sim::state::ExternalForce;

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
                let norm = scaled_max_norm(&r, &scale);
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
}
