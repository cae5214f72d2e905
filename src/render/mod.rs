//! The renderer: a plain [`Scene`] description, a wgpu [`Renderer`] that draws
//! it into any texture view, headless rendering to images ([`offscreen`]) and
//! snapshot comparison ([`compare`]).
//!
//! Invariant: nothing here knows the simulator. `crate::viz` builds scenes
//! from sim states; the renderer only sees world-space geometry.

pub mod compare;
pub mod demo;
mod mesh;
pub mod offscreen;
pub mod renderer;
pub mod scene;

pub use compare::{CompareError, Comparison, Tolerance, assert_snapshot, compare_images};
pub use offscreen::{AdapterPreference, Offscreen, RenderError, render_to_image};
pub use renderer::Renderer;
pub use scene::{
    BasePlate, CableVis, ChamberVis, Color, Floor, ForceArrow, Ghost, GuiderVis, OrbitCamera,
    Polyline, Scene, Style, TargetMarker, Transform, cable_color, guider_color,
};
