//! srcbot: simulator and teleop app for the switchable rigid-continuum robot.
pub mod hw;
pub mod render;
pub mod sim;
pub mod viz;
