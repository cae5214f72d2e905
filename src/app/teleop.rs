//! Task-space teleop: a worker thread that answers the newest tip target
//! with the motor forces of the inverse statics
//! ([`crate::sim::inverse::forces_for_tip`]), so the UI never waits on the
//! solve.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};

use super::sim_thread::Latest;
use crate::sim::inverse;
use crate::sim::{Inputs, Model};

/// The answer: the forces, the tip they hold and whether it reaches the
/// target.
pub use crate::sim::inverse::TipSolution as TeleopSolution;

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

/// Solves one request (blocking; see [`TeleopWorker`] for the threaded use);
/// `None` when an equilibrium the solve needs fails.
pub fn solve(req: &TeleopRequest) -> Option<TeleopSolution> {
    inverse::forces_for_tip(
        &req.model,
        req.target,
        &req.inputs,
        req.max_force,
        &req.guess,
    )
    .ok()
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
