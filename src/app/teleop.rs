//! Task-space teleop: the inverse-statics problem "which motor forces put the
//! tip at this point at rest?", solved by a bounded Levenberg–Marquardt
//! iteration on F ∈ [0, F_max]³ whose every function evaluation is a static
//! equilibrium of the full model (gravity, loads, friction included). It runs
//! in its own worker thread so the UI never waits on it.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};

use nalgebra::{Matrix3, Vector3};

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
    /// Starting guess (the current motor forces), N.
    pub guess: [f64; 3],
}

/// The answer.
#[derive(Clone, Debug, PartialEq)]
pub struct TeleopSolution {
    /// The target it was solved for, m.
    pub target: [f64; 3],
    /// Motor forces, N.
    pub forces: [f64; 3],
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

fn tip_at(model: &Model, inputs: &Inputs, f: [f64; 3], start: &mut State) -> Option<Vector3<f64>> {
    let mut i = inputs.clone();
    i.motor_forces = f.to_vec();
    let s = model.equilibrium_from(start, &i).ok()?;
    let mut ws = model.workspace();
    let o = model.observe(&s, &i, &mut ws).ok()?;
    *start = s;
    Some(o.tip_in_world())
}

/// Solves one request (blocking; see [`TeleopWorker`] for the threaded use).
pub fn solve(req: &TeleopRequest) -> Option<TeleopSolution> {
    let model = &req.model;
    let target = Vector3::from(req.target);
    let fmax = req.max_force.max(0.0);
    let clamp = |f: Vector3<f64>| f.map(|x| x.clamp(0.0, fmax));
    let mut f = clamp(Vector3::from(req.guess));
    let mut start = model.straight_state();
    let mut evals = 0;
    let mut tip = tip_at(model, &req.inputs, f.into(), &mut start)?;
    evals += 1;
    let mut lambda = 1e-3;
    for _ in 0..25 {
        let r = tip - target;
        if r.norm() < REACH_TOLERANCE * 0.1 {
            break;
        }
        // Jacobian d tip / d F by forward differences (0.05 N steps).
        let h = 0.05;
        let mut jac = Matrix3::zeros();
        for k in 0..3 {
            let mut fk = f;
            fk[k] = if f[k] + h <= fmax { f[k] + h } else { f[k] - h };
            let mut s = start.clone();
            let tk = tip_at(model, &req.inputs, fk.into(), &mut s)?;
            evals += 1;
            jac.set_column(k, &((tk - tip) / (fk[k] - f[k])));
        }
        let jtj = jac.transpose() * jac;
        let g = jac.transpose() * r;
        let mut improved = false;
        for _ in 0..6 {
            let a = jtj + Matrix3::from_diagonal(&jtj.diagonal().map(|d| d.max(1e-12) * lambda));
            let Some(step) = a.lu().solve(&(-g)) else {
                lambda *= 10.0;
                continue;
            };
            let fnew = clamp(f + step);
            let mut s = start.clone();
            let Some(tn) = tip_at(model, &req.inputs, fnew.into(), &mut s) else {
                lambda *= 10.0;
                continue;
            };
            evals += 1;
            if (tn - target).norm() < r.norm() {
                f = fnew;
                tip = tn;
                start = s;
                lambda = (lambda * 0.3).max(1e-6);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let error = (tip - target).norm();
    Some(TeleopSolution {
        target: req.target,
        forces: f.into(),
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
        let p = tip_at(&m, &inputs, [6.0, 1.0, 1.0], &mut s).unwrap();
        let sol = solve(&TeleopRequest {
            target: p.into(),
            model: m,
            inputs,
            max_force: 30.0,
            guess: [0.0; 3],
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
            guess: [0.0; 3],
        })
        .unwrap();
        assert!(!sol.reachable);
        assert!(sol.error > 0.5);
        assert!(sol.forces.iter().all(|f| (0.0..=30.0).contains(f)));
    }
}
