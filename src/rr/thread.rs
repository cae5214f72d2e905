//! A [`Recorder`] on its own thread, so that the thread that steps the sim
//! only pays for a rate check and a copy of each logged observation.

use std::sync::mpsc;
use std::thread::JoinHandle;

use super::{RateLimiter, Recorder, RrError};
use crate::sim::{Inputs, Model, Observation};

/// Frames the logger thread may lag behind before [`LoggerThread::offer`]
/// waits for it (about 1 KB each for 5 guiders). Waiting, not dropping:
/// a recording must hold every frame it was offered.
pub const QUEUE_FRAMES: usize = 4096;

struct Frame {
    obs: Observation,
    inputs: Inputs,
    step: u64,
    rtf: Option<f64>,
}

/// Logs on a background thread; see the module docs.
pub struct LoggerThread {
    tx: Option<mpsc::SyncSender<Frame>>,
    handle: Option<JoinHandle<Result<Recorder, RrError>>>,
    limiter: RateLimiter,
    active: bool,
    tap: super::hardware::HardwareTap,
}

impl std::fmt::Debug for LoggerThread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoggerThread")
            .field("active", &self.active)
            .finish_non_exhaustive()
    }
}

impl Drop for LoggerThread {
    /// Dropped without [`LoggerThread::finish`] (an error on the way): the
    /// thread ends and its recorder is dropped before this returns, so an
    /// unfinished recording is removed before the process may exit.
    fn drop(&mut self) {
        drop(self.tx.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl LoggerThread {
    /// Moves `recorder` to a new thread that logs frames of `model`.
    pub fn spawn(recorder: Recorder, model: Model) -> Result<Self, RrError> {
        let limiter = RateLimiter::new(recorder.options().log_every)?;
        let active = recorder.is_active();
        let tap = recorder.hardware_tap();
        let (tx, rx) = mpsc::sync_channel::<Frame>(QUEUE_FRAMES);
        let handle = std::thread::Builder::new()
            .name("srcbot-rerun-logger".into())
            .spawn(move || {
                let mut recorder = recorder;
                for f in rx {
                    recorder.log_frame(&model, &f.obs, &f.inputs, f.step, f.rtf)?;
                }
                Ok(recorder)
            })
            .map_err(|e| RrError::Thread(e.to_string()))?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            limiter,
            active,
            tap,
        })
    }

    /// A tap that logs hardware telemetry into the same recording.
    pub fn hardware_tap(&self) -> super::hardware::HardwareTap {
        self.tap.clone()
    }

    /// Whether an observation at `t` (s) would be logged.
    pub fn is_due(&self, t: f64) -> bool {
        self.active && self.limiter.is_due(t)
    }

    /// Hands `obs` (after step `step`, with the `inputs` that act from then
    /// on) to the logger if the rate limiter lets it through; returns whether
    /// it did. Fails if the logger thread stopped on an error (which
    /// [`LoggerThread::finish`] returns).
    pub fn offer(
        &mut self,
        obs: &Observation,
        inputs: &Inputs,
        step: u64,
        rtf: Option<f64>,
    ) -> Result<bool, RrError> {
        if !self.is_due(obs.t) {
            return Ok(false);
        }
        self.limiter.mark(obs.t);
        let frame = Frame {
            obs: obs.clone(),
            inputs: inputs.clone(),
            step,
            rtf,
        };
        match &self.tx {
            Some(tx) if tx.send(frame).is_ok() => Ok(true),
            _ => Err(RrError::Thread("the logger thread stopped".into())),
        }
    }

    /// Waits for every offered frame to be logged, then closes the
    /// recorder; returns the logger's first error, if any.
    pub fn finish(mut self) -> Result<(), RrError> {
        drop(self.tx.take());
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(Ok(recorder))) => recorder.close(),
            Some(Ok(Err(e))) => Err(e),
            Some(Err(_)) => Err(RrError::Thread("the logger thread panicked".into())),
            None => Ok(()),
        }
    }
}
