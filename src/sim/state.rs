//! The plain data that flows through a step: the inputs held over it, the
//! state it advances, and what an observation of the state shows. A leaf of
//! `src/sim`: it imports no other module of it.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A force on one guider's centre, world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExternalForce {
    /// Guider index, 1 = bottom .. n = top.
    pub guider: usize,
    /// Force, N, world frame.
    pub force: [f64; 3],
}

/// The first three entries of per-cable values (zeros past the end): the
/// SRC-Bot's three cables, for code that shows exactly three.
pub fn first_three(v: &[f64]) -> [f64; 3] {
    std::array::from_fn(|k| v.get(k).copied().unwrap_or(0.0))
}

/// A moment on one guider, world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExternalMoment {
    /// Guider index, 1 = bottom .. n = top.
    pub guider: usize,
    /// Moment, N·m, world frame.
    pub moment: [f64; 3],
}

/// Everything commanded from outside during one step (held constant over it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// Motor forces pulling the cables, N, in the robot's cable order (F1..F3
    /// for the SRC-Bot). Cables only pull: negative values act as 0; cables
    /// past the end of the list are slack. More entries than cables is an
    /// input error.
    pub motor_forces: Vec<f64>,
    /// External forces on guiders.
    pub external: Vec<ExternalForce>,
    /// External moments on guiders.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moments: Vec<ExternalMoment>,
    /// Lock command: when true, each segment whose chord has closed to
    /// C0 - lock_gap locks at its current pose; when false all locks release.
    pub lock: bool,
}

/// The mutable state: plain data, cloneable, comparable, serialisable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Simulation time, s.
    pub t: f64,
    /// Number of steps taken.
    pub step: u64,
    /// Generalised coordinates, segment by segment. Multibody: `[u_x, u_y, ψ, C]`
    /// (rad, rad, rad, m); paper: `[θ, φ, L]` (rad, rad, m).
    pub q: Vec<f64>,
    /// Their rates (rad/s, m/s).
    pub v: Vec<f64>,
    /// For each segment, the coordinates it is locked to, if its lock is engaged.
    pub locks: Vec<Option<Vec<f64>>>,
    /// Viscoelastic chambers only (`effects.viscoelastic`; empty otherwise):
    /// per coordinate, the displacement of its Maxwell arm's dashpot from the
    /// rest pose (rad, rad, rad, m), so the arm's spring is stretched by the
    /// coordinate's displacement from rest minus this.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub creep: Vec<f64>,
}

/// A rigid transform: `world_from_guider` maps guider coordinates to world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    /// m
    pub translation: Vector3<f64>,
}

/// One segment's shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentObs {
    /// Bending angle θ, rad.
    pub theta: f64,
    /// Bending-plane direction φ, rad.
    pub phi: f64,
    /// Twist ψ, rad.
    pub psi: f64,
    /// Arc length L, m.
    pub length: f64,
    /// Chord C, m.
    pub chord: f64,
    /// Bending vector (u_x, u_y), rad (paper: θ cos φ, θ sin φ).
    pub bend: [f64; 2],
}

/// Energy, J.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Energy {
    pub kinetic: f64,
    pub elastic: f64,
    pub gravity: f64,
}

impl Energy {
    /// Kinetic + elastic + gravitational, J.
    pub fn total(&self) -> f64 {
        self.kinetic + self.elastic + self.gravity
    }
}

/// What a state shows: poses, shapes, cables, energy.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// s
    pub t: f64,
    /// Guider 1..n poses (index 0 = guider 1).
    pub world_from_guider: Vec<Pose>,
    pub segments: Vec<SegmentObs>,
    /// Tension of each cable in its top span (the span below its end
    /// guider), N, in cable order.
    pub cable_tension_top: Vec<f64>,
    /// Length of each cable from the base plate to its end guider, m.
    pub cable_length: Vec<f64>,
    pub energy: Energy,
    /// Which segments are locked.
    pub locked: Vec<bool>,
}

impl Observation {
    /// Position of the top guider's centre, m, world frame.
    pub fn tip_in_world(&self) -> Vector3<f64> {
        self.world_from_guider
            .last()
            .map(|p| p.translation)
            .unwrap_or_default()
    }
}
