//! The readouts panel: the tip's position, the virtual single segment, the
//! cables (tension, length, eq 8), the generalised forces (eq 34) and the
//! segments. It shows the newest published state and holds nothing itself,
//! so it is a function, not a struct.

use crate::app::sim_thread::Published;
use crate::sim::kinematics::{cable_lengths_eq8, jacobian_eq34};

/// Draws the readouts of `p`.
pub fn ui(ui: &mut egui::Ui, p: &Published) {
    let o = &p.observation;
    ui.heading("Tip");
    let tip = o.tip_in_world();
    ui.monospace(format!(
        "x {:8.2} mm\ny {:8.2} mm\nz {:8.2} mm",
        tip.x * 1e3,
        tip.y * 1e3,
        tip.z * 1e3
    ));
    // Virtual single segment base → tip (eqs 1-8, 34).
    let (theta_v, phi_v, length_v) = virtual_segment(o);
    ui.monospace(format!(
        "θv {:7.2}°  φv {:7.2}°\nLv {:7.2} mm",
        theta_v.to_degrees(),
        phi_v.to_degrees(),
        length_v * 1e3
    ));
    ui.separator();
    ui.heading("Cables");
    let dc = p.robot.cable_circle_diameter;
    let eq8 = cable_lengths_eq8(theta_v, phi_v, length_v, dc);
    egui::Grid::new("cables").striped(true).show(ui, |ui| {
        ui.label("");
        ui.label("tension N");
        ui.label("length mm");
        ui.label("eq 8 mm");
        ui.end_row();
        for (k, l8) in eq8.iter().enumerate() {
            ui.label(format!("{}", k + 1));
            let at = |v: &[f64]| v.get(k).copied().unwrap_or(0.0);
            ui.monospace(format!("{:.2}", at(&o.cable_tension_top)));
            ui.monospace(format!("{:.2}", at(&o.cable_length) * 1e3));
            ui.monospace(format!("{:.2}", l8 * 1e3));
            ui.end_row();
        }
    });
    let j = jacobian_eq34(theta_v, phi_v, dc);
    let f = nalgebra::Vector3::from(
        crate::sim::model::first_three(&p.inputs.motor_forces).map(|x| x.max(0.0)),
    );
    let g = -(j * f);
    ui.label("Generalised forces (eq 34)");
    ui.monospace(format!(
        "τθ {:8.4} N·m\nτφ {:8.4} N·m\nfL {:8.3} N",
        g[0], g[1], g[2]
    ));
    ui.separator();
    ui.heading("Segments");
    egui::Grid::new("segments").striped(true).show(ui, |ui| {
        ui.label("");
        ui.label("θ °");
        ui.label("φ °");
        ui.label("L mm");
        ui.end_row();
        for (i, s) in o.segments.iter().enumerate() {
            ui.label(format!("{}", i + 1));
            ui.monospace(format!("{:.2}", s.theta.to_degrees()));
            ui.monospace(format!("{:.1}", s.phi.to_degrees()));
            ui.monospace(format!("{:.2}", s.length * 1e3));
            ui.end_row();
        }
    });
    ui.label(format!("energy {:.5} J", o.energy.total()));
}

/// The virtual single segment from the base to the tip (θv, φv, Lv): bending
/// angle and plane of the tip frame's z axis, and the total arc length.
pub fn virtual_segment(o: &crate::sim::Observation) -> (f64, f64, f64) {
    let Some(top) = o.world_from_guider.last() else {
        return (0.0, 0.0, 0.0);
    };
    let z = top.rotation.column(2);
    let theta = z[2].clamp(-1.0, 1.0).acos();
    let phi = if theta < 1e-12 { 0.0 } else { z[1].atan2(z[0]) };
    let length = o.segments.iter().map(|s| s.length).sum();
    (theta, phi, length)
}
