//! srcbot: simulator and teleop app for the switchable rigid-continuum robot.
//!
//! ```
//! use srcbot::sim::{Inputs, Model, step};
//!
//! let model = Model::default_robot();
//! let mut ws = model.workspace();
//! // At rest in the static equilibrium under gravity.
//! let mut state = model.equilibrium(&Inputs::default()).unwrap();
//! // Pull cable 1 (at 0°) with 7 N for 0.1 s.
//! let pull = Inputs { motor_forces: vec![7.0, 0.0, 0.0], ..Inputs::default() };
//! for _ in 0..100 {
//!     step(&model, &mut state, &pull, &mut ws).unwrap();
//! }
//! let tip = model.observe(&state, &pull, &mut ws).unwrap().tip_in_world();
//! assert!(tip.x > 0.01, "cable 1 bends the robot toward +x");
//! ```
#[cfg(feature = "app")]
pub mod app;
pub mod csvio;
pub mod discrepancy;
pub mod files;
pub mod hw;
pub mod loopback;
#[cfg(feature = "render")]
pub mod render;
#[cfg(feature = "rerun")]
pub mod rr;
pub mod sim;
pub mod slot;
pub mod text;
#[cfg(feature = "render")]
pub mod viz;

/// `println!` that returns a [`text::StdoutError`] instead of panicking
/// when stdout is closed: `srcbot::outln!("{x}")?`.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::text::print_line(format_args!($($arg)*))
    };
}
