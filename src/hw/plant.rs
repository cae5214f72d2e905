//! A robot behind the emulated motors: the [`CablePlant`] trait.
//!
//! Without a plant each emulated motor winds a spring-damper cable (see
//! [`super::emulator`]). With one, the motors' spools wind the cables of a
//! simulated robot: every physics sub-step the emulator hands the plant each
//! motor's pull, `T = max(0, Kt·η·I)/r` (N, the output torque over the spool
//! radius: the drive is taken as ideal, its current follows its target at
//! once, and its lag, inertia and friction belong to the plant if anywhere,
//! see [`CablePlant::drive`]), the plant advances to the emulator's clock, and the
//! motor's output angle becomes the length of cable the robot has taken in
//! over the spool radius, `θ = Δℓ/r`. The plant's own physics (its time step,
//! its hidden effects) is its business; this module knows nothing of it.

use std::time::Duration;

/// Why a plant could not go on (its simulation failed).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the emulated robot stopped: {0}")]
pub struct PlantError(pub String);

/// Why a plant was not built from its file (a [`super::cli::PlantLoader`]).
#[derive(Debug, thiserror::Error)]
pub enum PlantLoadError {
    /// The plant's scenario does not load or its model does not start.
    #[error("{0}")]
    Plant(PlantError),
    /// The command has no way to build a plant.
    #[error("plant `{}`: this command cannot build an emulated robot", path.display())]
    Unsupported {
        /// The plant file named in the spec.
        path: std::path::PathBuf,
    },
    /// The file the plant's camera stream goes to cannot be created or
    /// written.
    #[error("{}: {err}", path.display())]
    TrackerOut {
        /// The stream's file.
        path: std::path::PathBuf,
        /// The operating system's error.
        err: std::io::Error,
    },
}

/// A robot whose cables the emulated motors wind; see the module docs.
pub trait CablePlant: Send {
    /// Number of cables (each wound by the motor of the same index).
    fn cables(&self) -> usize;

    /// Advances the plant to `t` (emulator time since power-up) under the
    /// cable pulls `tensions_n` (N, one per cable, ≥ 0) that act from now on.
    /// A `t` not later than the plant's time only updates the pulls.
    fn advance_to(&mut self, t: Duration, tensions_n: &[f64]) -> Result<(), PlantError>;

    /// The drives as the plant has them: `pulls_n` holds, per cable, the
    /// pull the motor's current command asks for at `t` (N, the command's
    /// torque over the spool radius; 0 while the output is off), and the
    /// plant may replace each by the pull the drive's current loop aims at
    /// instead (a latency, a lag, a dead band of the drive), so that the
    /// motor current, and the tension the bridge reads from it, show that
    /// behaviour. Called every physics sub-step before [`Self::advance_to`].
    /// The default leaves the commands as they are.
    fn drive(&mut self, _t: Duration, _pulls_n: &mut [f64]) {}

    /// Cable `k`'s length taken in since the plant started, m (positive when
    /// the robot's cable shortens, i.e. the spool winds in), and its rate, m/s.
    fn wound_in(&self, k: usize) -> (f64, f64);
}

impl std::fmt::Debug for dyn CablePlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CablePlant({} cables)", self.cables())
    }
}
