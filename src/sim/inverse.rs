//! Inverse statics: "which motor forces put the tip at this point at
//! rest?", solved by the bounded Levenberg-Marquardt iteration of
//! [`super::solve`] on F ∈ [0, F_max]^k, whose every function evaluation
//! is a static equilibrium of the full model (gravity, loads, friction
//! included).

use super::error::SimError;
use super::model::Model;
use super::solve::{self, Damping, LeastSquares, LmError, LmOptions, LmStop, Prior};
use super::state::{Inputs, State};
use nalgebra::Vector3;

/// The motor forces that hold the tip nearest a target, and where it is.
#[derive(Clone, Debug, PartialEq)]
pub struct TipSolution {
    /// The target it was solved for, m.
    pub target: [f64; 3],
    /// Motor forces, N, in cable order.
    pub forces: Vec<f64>,
    /// Tip at rest under those forces, m, world.
    pub tip_in_world: [f64; 3],
    /// |tip − target|, m.
    pub error: f64,
    /// Whether the target is reached within [`REACH_TOLERANCE`].
    pub reachable: bool,
    /// Equilibria solved.
    pub evaluations: usize,
}

/// Why the inverse statics have no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InverseError {
    /// A static equilibrium the iteration cannot do without (at the start
    /// forces, or at a difference step of the Jacobian) failed.
    #[error("inverse statics: no static equilibrium under the motor forces {forces:?} N: {source}")]
    Equilibrium { forces: Vec<f64>, source: SimError },
    /// The solver stopped for a reason of its own.
    #[error("inverse statics: {0}")]
    Solver(LmError),
}

/// A target counts as reached within this distance, m (1 mm: the paper's
/// stereo camera resolution is of this order).
pub const REACH_TOLERANCE: f64 = 1e-3;

/// Weight of the pull towards the pretension, m²/N², when the robot has
/// more cables than the three directions a tip target fixes: the solve
/// minimises |tip − target|² + [`MIN_NORM_WEIGHT`] |F − [`PRETENSION`]|²,
/// which among the (many) force sets that reach the target picks the one
/// closest to the pretension in the least-squares sense (the minimum-norm
/// solution about it). Small enough to move a reachable tip by well under
/// [`REACH_TOLERANCE`] (1e-10 m²/N² at 10 N from the pretension: 0.1 mm).
pub const MIN_NORM_WEIGHT: f64 = 1e-10;

/// Tension every cable keeps when more cables than bending directions
/// share the work, N: slack cables leave their holes on a real robot.
pub const PRETENSION: f64 = 0.2;

/// The tip at rest under motor forces `f` (N) and the other `inputs`, m,
/// world; the equilibrium's Newton iteration starts from `start`, which
/// becomes that equilibrium.
pub fn tip_at(
    model: &Model,
    inputs: &Inputs,
    f: &[f64],
    start: &mut State,
) -> Result<Vector3<f64>, SimError> {
    let mut i = inputs.clone();
    i.motor_forces = f.to_vec();
    let s = model.equilibrium_from(start, &i)?;
    let mut ws = model.workspace();
    let o = model.observe(&s, &i, &mut ws)?;
    *start = s;
    Ok(o.tip_in_world())
}

/// The settings of the solve: forward differences of 0.05 N (downwards
/// within 0.05 N of F_max), λ from 1e-3 (times 0.3 after an accepted step,
/// down to 1e-6; times 10 after a rejected one), at most 6 trials and 25
/// iterations. It stops once the tip is within a tenth of
/// [`REACH_TOLERANCE`] (without the pull towards the pretension), when no
/// trial lowers the cost, or when a step lowers it by less than 1e-14 m².
fn tip_options(prior: Option<Prior>) -> LmOptions {
    let residual = if prior.is_none() {
        REACH_TOLERANCE * 0.1
    } else {
        0.0
    };
    LmOptions {
        max_iterations: 25,
        difference_step: 0.05,
        exact_difference_step: true,
        final_jacobian: false,
        damping: Damping {
            initial: 1e-3,
            accept: (0.3, 1.0),
            floor: 1e-6,
            reject: 10.0,
            singular: 10.0,
            max: f64::INFINITY,
            max_trials: 6,
            min_diagonal: 1e-12,
        },
        prior,
        secant: None,
        stop: LmStop {
            residual,
            trial_step: 0.0,
            accepted_step: 0.0,
            relative_gain: 0.0,
            absolute_gain: 1e-14,
        },
    }
}

/// The tip as a function of the motor forces, each equilibrium started from
/// the last accepted one.
struct TipProblem<'a> {
    model: &'a Model,
    inputs: &'a Inputs,
    target: [f64; 3],
    /// The equilibrium at the current iterate.
    start: State,
    /// The equilibrium at the point last evaluated.
    pending: Option<State>,
    /// The last failed equilibrium: its forces and error.
    failed: Option<(Vec<f64>, SimError)>,
}

impl LeastSquares for TipProblem<'_> {
    fn outputs(&mut self, f: &[f64]) -> Option<Vec<f64>> {
        let mut s = self.start.clone();
        match tip_at(self.model, self.inputs, f, &mut s) {
            Ok(tip) => {
                self.pending = Some(s);
                Some(vec![tip.x, tip.y, tip.z])
            }
            Err(e) => {
                self.failed = Some((f.to_vec(), e));
                None
            }
        }
    }
    fn target(&self) -> Option<&[f64]> {
        Some(self.target.as_slice())
    }
    fn accepted(&mut self) {
        if let Some(s) = self.pending.take() {
            self.start = s;
        }
    }
}

/// The motor forces (N, in cable order, each in [0, `max_force`]) that put
/// the tip nearest `target` (m, world) at rest under the other `inputs`,
/// from the starting `guess` (missing entries 0 N). With three cables (the
/// SRC-Bot) the forces are the bounded least-squares answer; with more, the
/// same iteration with the minimum-norm pull towards the pretension
/// ([`MIN_NORM_WEIGHT`]).
pub fn forces_for_tip(
    model: &Model,
    target: [f64; 3],
    inputs: &Inputs,
    max_force: f64,
    guess: &[f64],
) -> Result<TipSolution, InverseError> {
    let nc = model.cable_count();
    let fmax = max_force.max(0.0);
    let x0: Vec<f64> = (0..nc)
        .map(|k| guess.get(k).copied().unwrap_or(0.0))
        .collect();
    let prior = (nc > 3).then(|| Prior {
        weight: MIN_NORM_WEIGHT,
        reference: vec![PRETENSION.min(fmax); nc],
    });
    let mut problem = TipProblem {
        model,
        inputs,
        target,
        start: model.straight_state(),
        pending: None,
        failed: None,
    };
    let out = solve::levenberg_marquardt(
        &mut problem,
        &x0,
        &vec![(0.0, fmax); nc],
        &vec![1.0; nc],
        &tip_options(prior),
    )
    .map_err(|e| match (e, problem.failed.take()) {
        (LmError::Start | LmError::Jacobian { .. }, Some((forces, source))) => {
            InverseError::Equilibrium { forces, source }
        }
        (e, _) => InverseError::Solver(e),
    })?;
    let tip = Vector3::new(out.outputs[0], out.outputs[1], out.outputs[2]);
    let error = (tip - Vector3::from(target)).norm();
    Ok(TipSolution {
        target,
        forces: out.x,
        tip_in_world: tip.into(),
        error,
        reachable: error <= REACH_TOLERANCE,
        evaluations: out.evaluations - out.failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        crate::sim::scenario::builtin("default")
            .unwrap()
            .model()
            .unwrap()
    }

    #[test]
    fn reaches_the_tip_of_a_known_force_set() {
        // Reference: forward statics. Forces (6, 1, 1) N give some tip p;
        // asking for p must return forces whose equilibrium tip is within
        // REACH_TOLERANCE of p (the forces themselves need not be unique to
        // better than that).
        let m = model();
        let inputs = Inputs::default();
        let mut s = m.straight_state();
        let p = tip_at(&m, &inputs, &[6.0, 1.0, 1.0], &mut s).unwrap();
        let sol = forces_for_tip(&m, p.into(), &inputs, 30.0, &[0.0; 3]).unwrap();
        assert!(sol.reachable, "{sol:?}");
        assert!(sol.error < REACH_TOLERANCE);
    }

    #[test]
    fn an_unreachable_target_is_reported() {
        // 1 m above the base is far beyond the 0.285 m robot.
        let m = model();
        let sol = forces_for_tip(&m, [0.0, 0.0, 1.0], &Inputs::default(), 30.0, &[0.0; 3]).unwrap();
        assert!(!sol.reachable);
        assert!(sol.error > 0.5);
        assert!(sol.forces.iter().all(|f| (0.0..=30.0).contains(f)));
    }

    /// Six cables (the two-section benchmark robot): more cables than the
    /// three directions of a tip target. Reference: forward statics of
    /// (2, 0, 0, 0, 1, 0) N; the answer must reach that tip within
    /// REACH_TOLERANCE with every cable at or above the pretension (the
    /// minimum-norm pull keeps them there) and at most the largest force.
    #[test]
    fn six_cables_reach_a_target_with_minimum_norm_forces() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/tdcr_two_section.toml");
        let m = crate::sim::Scenario::load(std::path::Path::new(path))
            .unwrap()
            .model()
            .unwrap();
        assert_eq!(m.cable_count(), 6);
        let inputs = Inputs::default();
        let mut s = m.straight_state();
        let p = tip_at(&m, &inputs, &[2.0, 0.0, 0.0, 0.0, 1.0, 0.0], &mut s).unwrap();
        let sol = forces_for_tip(&m, p.into(), &inputs, 10.0, &[0.0; 6]).unwrap();
        assert_eq!(sol.forces.len(), 6);
        assert!(sol.reachable, "{sol:?}");
        assert!(
            sol.forces
                .iter()
                .all(|f| (PRETENSION - 1e-9..=10.0).contains(f)),
            "{sol:?}"
        );
    }
}
