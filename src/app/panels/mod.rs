//! The app's panels, one struct per panel. Each holds only its own UI state,
//! draws itself, and returns what the user asked for as [`Intent`]s; the
//! controller ([`super::ui::AppUi`]) carries them out: it sends the sim its
//! messages, writes and reads files, starts rerun recorders. A panel never
//! talks to the sim thread, the file system or a recorder itself.
//!
//! - [`top_bar`]: run / pause / step / reset, speed, timing, status line.
//! - [`motors`]: the force sliders, the preset, the lock button.
//! - [`loads`]: the external-force editor.
//! - [`drags`]: the pinned drag springs.
//! - [`teleop`]: the task-space teleop target and its solution.
//! - [`params`]: the robot parameter draft, the robot file.
//! - [`session`]: record / replay of sessions.
//! - [`rerun`]: logging the run to rerun.
//! - [`readouts`]: tip, cables, segments (no state of its own).
//! - [`viewport`]: the 3D view: camera, picking, guider and target drags.
//!
//! The plots ([`super::plots`]), the measured run ([`super::measured`]), the
//! discrepancy report ([`super::report_view`]) and the hardware panel
//! ([`super::hw_panel`]) have their own modules.

pub mod drags;
pub mod loads;
pub mod motors;
pub mod params;
pub mod readouts;
pub mod rerun;
pub mod session;
pub mod teleop;
pub mod top_bar;
pub mod viewport;

use std::path::PathBuf;
use std::sync::Arc;

use super::driver::{Load, Session, Spring};
use super::measured::MeasuredAction;
use super::report_view::ModelChoice;
use super::sim_thread::{Published, Speed};
use crate::sim::{RobotParams, Scenario};

/// What a panel may read besides its own state.
#[derive(Clone, Debug, Default)]
pub struct PanelContext {
    /// The newest published sim state (None before the sim's first frame).
    pub latest: Option<Arc<Published>>,
    /// Whether the sim is paused.
    pub paused: bool,
    /// Upper end of the force sliders, N.
    pub max_force: f64,
}

/// What the user asked for, for the controller to carry out.
#[derive(Clone, Debug, PartialEq)]
pub enum Intent {
    /// Pause (true) or run (false) the sim.
    SetPaused(bool),
    /// Advance one step while paused.
    SingleStep,
    /// Restart the sim's scenario from its initial state.
    Reset,
    /// Run sim time at this speed.
    SetSpeed(Speed),
    /// Command these motor forces, N. `stop_teleop`: the user moved a
    /// slider, which takes the forces back from teleop.
    SetForces { forces: Vec<f64>, stop_teleop: bool },
    /// Lock (true) or unlock (false) the chambers.
    SetLock(bool),
    /// Run this scenario from its start (a preset); the panels' loads, pins,
    /// teleop and parameter draft follow it.
    LoadScenario(Box<Scenario>),
    /// Apply these external loads.
    SetLoads(Vec<Load>),
    /// Pull a guider with this drag spring.
    DragGuider(Spring),
    /// Keep this drag spring as a pin.
    PinDrag(Spring),
    /// Let go of the dragged guider.
    ReleaseDrag,
    /// Remove every pinned spring.
    ClearPins,
    /// Teleop was switched on: start its solver.
    StartTeleop,
    /// Solve for the teleop target (the controller skips a target it has
    /// solved for already).
    SolveTeleop,
    /// Move the teleop target here (m, world) and solve for it.
    MoveTeleopTarget([f64; 3]),
    /// Apply these robot parameters to the running sim.
    ApplyParams(Box<RobotParams>),
    /// Restart on this scenario, with no loads or pins and the sliders'
    /// forces.
    ResetWith(Box<Scenario>),
    /// Write this scenario (the robot parameters) to a robot file.
    SaveRobotFile {
        path: PathBuf,
        scenario: Box<Scenario>,
    },
    /// Write the recorded session to this file.
    SaveSession(PathBuf),
    /// Read a session file for replay.
    LoadSession(PathBuf),
    /// Replay `session` from `step`; `with_params`: with the parameter
    /// panel's draft instead of the session's robot.
    Replay {
        session: Box<Session>,
        step: u64,
        with_params: bool,
    },
    /// Start logging the run to rerun.
    StartRecording(crate::rr::Target),
    /// Stop logging to rerun.
    StopRecording,
    /// What the measured-run panel asked for.
    Measured(MeasuredAction),
    /// Run the discrepancy report's nominal or augmented model.
    SwitchModel(ModelChoice),
}
