//! Task-space teleop: the inverse-statics problem "which motor forces put the
//! tip at this point at rest?", solved by a bounded Levenberg–Marquardt
//! iteration on F ∈ [0, F_max]³ whose every function evaluation is a static
//! equilibrium of the full model (gravity, loads, friction included). It runs
//! in its own worker thread so the UI never waits on it.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};

use nalgebra::{DMatrix, DVector, Vector3};

use super::sim_thread::Latest;
use crate::sim::{Inputs, Model, State};

/// A request: reach `target` with this model and these other inputs.
#[derive(Clone, Debug)]
pub struct TeleopRequest {
    /// Tip target, m, world.
    pub target: [f64; 3],
    /// The model in use.
    pub model: Model,
    /// External loads and lock, as they act now (motor forces are the unknowns).
    pub inputs: Inputs,
    /// Largest motor force, N.
    pub max_force: f64,
    /// Starting guess (the current motor forces, in cable order), N.
    pub guess: Vec<f64>,
}

/// The answer.
#[derive(Clone, Debug, PartialEq)]
pub struct TeleopSolution {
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

/// A target counts as reached within this distance, m (1 mm: the paper's
/// stereo camera resolution is of this order).
pub const REACH_TOLERANCE: f64 = 1e-3;

fn tip_at(model: &Model, inputs: &Inputs, f: &[f64], start: &mut State) -> Option<Vector3<f64>> {
    let mut i = inputs.clone();
    i.motor_forces = f.to_vec();
    let s = model.equilibrium_from(start, &i).ok()?;
    let mut ws = model.workspace();
    let o = model.observe(&s, &i, &mut ws).ok()?;
    *start = s;
    Some(o.tip_in_world())
}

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

/// Solves one request (blocking; see [`TeleopWorker`] for the threaded use).
/// With three cables (the SRC-Bot) the forces are the bounded
/// least-squares answer on F ∈ [0, F_max]³; with any other count the same
/// iteration on F ∈ [0, F_max]^k, with the minimum-norm pull towards the
/// pretension ([`MIN_NORM_WEIGHT`]) when k > 3.
pub fn solve(req: &TeleopRequest) -> Option<TeleopSolution> {
    let model = &req.model;
    let nc = model.cable_count();
    let target = Vector3::from(req.target);
    let fmax = req.max_force.max(0.0);
    let clamp = |f: DVector<f64>| f.map(|x| x.clamp(0.0, fmax));
    let guess: Vec<f64> = (0..nc)
        .map(|k| req.guess.get(k).copied().unwrap_or(0.0))
        .collect();
    let mut f = clamp(DVector::from_vec(guess));
    let mu = if nc > 3 { MIN_NORM_WEIGHT } else { 0.0 };
    let pre = DVector::from_element(nc, PRETENSION.min(fmax));
    let mut start = model.straight_state();
    let mut evals = 0;
    let mut tip = tip_at(model, &req.inputs, f.as_slice(), &mut start)?;
    evals += 1;
    let mut lambda = 1e-3;
    let cost = |tip: &Vector3<f64>, f: &DVector<f64>| {
        (tip - target).norm_squared() + mu * (f - &pre).norm_squared()
    };
    for _ in 0..25 {
        let r = tip - target;
        if r.norm() < REACH_TOLERANCE * 0.1 && mu == 0.0 {
            break;
        }
        // Jacobian d tip / d F by forward differences (0.05 N steps).
        let h = 0.05;
        let mut jac = DMatrix::zeros(3, nc);
        for k in 0..nc {
            let mut fk = f.clone();
            fk[k] = if f[k] + h <= fmax { f[k] + h } else { f[k] - h };
            let mut s = start.clone();
            let tk = tip_at(model, &req.inputs, fk.as_slice(), &mut s)?;
            evals += 1;
            jac.set_column(k, &((tk - tip) / (fk[k] - f[k])));
        }
        let jtj = jac.transpose() * &jac + DMatrix::identity(nc, nc) * mu;
        let g = jac.transpose() * r + (&f - &pre) * mu;
        let mut improved = false;
        let before = cost(&tip, &f);
        for _ in 0..6 {
            let a = &jtj + DMatrix::from_diagonal(&jtj.diagonal().map(|d| d.max(1e-12) * lambda));
            let Some(step) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let fnew = clamp(&f + step);
            let mut s = start.clone();
            let Some(tn) = tip_at(model, &req.inputs, fnew.as_slice(), &mut s) else {
                lambda *= 10.0;
                continue;
            };
            evals += 1;
            if cost(&tn, &fnew) < before {
                f = fnew;
                tip = tn;
                start = s;
                lambda = (lambda * 0.3).max(1e-6);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved || before - cost(&tip, &f) < 1e-14 {
            break;
        }
    }
    let error = (tip - target).norm();
    Some(TeleopSolution {
        target: req.target,
        forces: f.as_slice().to_vec(),
        tip_in_world: tip.into(),
        error,
        reachable: error <= REACH_TOLERANCE,
        evaluations: evals,
    })
}

/// A worker thread that solves the newest request (older ones still queued
/// are skipped) and publishes the answer.
pub struct TeleopWorker {
    tx: Option<Sender<TeleopRequest>>,
    latest: Arc<Latest<TeleopSolution>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TeleopWorker {
    pub fn spawn() -> std::io::Result<TeleopWorker> {
        let (tx, rx): (Sender<TeleopRequest>, Receiver<TeleopRequest>) = mpsc::channel();
        let latest = Arc::new(Latest::default());
        let l2 = latest.clone();
        let thread = std::thread::Builder::new()
            .name("srcbot-teleop".into())
            .spawn(move || {
                while let Ok(mut req) = rx.recv() {
                    while let Ok(newer) = rx.try_recv() {
                        req = newer;
                    }
                    if let Some(sol) = solve(&req) {
                        l2.publish(sol);
                    }
                }
            })?;
        Ok(TeleopWorker {
            tx: Some(tx),
            latest,
            thread: Some(thread),
        })
    }
    /// Queue a request.
    pub fn request(&self, req: TeleopRequest) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(req);
        }
    }
    /// The newest solution.
    pub fn latest(&self) -> Option<Arc<TeleopSolution>> {
        self.latest.get()
    }
}

impl Drop for TeleopWorker {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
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
        let sol = solve(&TeleopRequest {
            target: p.into(),
            model: m,
            inputs,
            max_force: 30.0,
            guess: vec![0.0; 3],
        })
        .unwrap();
        assert!(sol.reachable, "{sol:?}");
        assert!(sol.error < REACH_TOLERANCE);
    }

    #[test]
    fn an_unreachable_target_is_reported() {
        // 1 m above the base is far beyond the 0.285 m robot.
        let m = model();
        let sol = solve(&TeleopRequest {
            target: [0.0, 0.0, 1.0],
            model: m,
            inputs: Inputs::default(),
            max_force: 30.0,
            guess: vec![0.0; 3],
        })
        .unwrap();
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
        let sol = solve(&TeleopRequest {
            target: p.into(),
            model: m,
            inputs,
            max_force: 10.0,
            guess: vec![0.0; 6],
        })
        .unwrap();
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
