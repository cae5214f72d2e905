//! The hardware panel: connect to the motors (a CAN interface or the
//! emulator), show the bridge's state machine, arm / disarm / emergency
//! stop, each motor's live readings, and mirror the force sliders to the
//! motors. All safety logic lives in [`crate::hw::bridge`]; this is its UI.

use std::path::PathBuf;

use egui::Color32;

use crate::hw::bridge::{BridgeHandle, BridgeSnapshot, BridgeState, WatchdogStage};
use crate::hw::codec::Position;
use crate::hw::{Bridge, HardwareConfig, Protocol, open_transport};

/// Panel state.
pub struct HwPanel {
    /// Interface spec: `can0`, `emulator`, `emulator:v3_5`.
    pub spec: String,
    config_path: Option<PathBuf>,
    handle: Option<BridgeHandle>,
    config: Option<HardwareConfig>,
    /// Send the sliders to the motors every frame.
    pub mirror: bool,
    /// Last error, in words.
    pub error: Option<String>,
    /// Cable displacement per motor since connect, m (angle × spool radius, unwrapped).
    displacement: [f64; 3],
    last_angle: [Option<f64>; 3],
    /// Latest snapshot.
    pub snapshot: Option<BridgeSnapshot>,
}

impl HwPanel {
    pub fn new(config_path: Option<PathBuf>) -> HwPanel {
        HwPanel {
            spec: "emulator".into(),
            config_path,
            handle: None,
            config: None,
            mirror: false,
            error: None,
            displacement: [0.0; 3],
            last_angle: [None; 3],
            snapshot: None,
        }
    }

    /// True while a bridge runs.
    pub fn connected(&self) -> bool {
        self.handle.is_some()
    }

    /// Opens the transport and starts the bridge (connected, not armed).
    pub fn connect(&mut self) {
        self.disconnect();
        let cfg = match &self.config_path {
            Some(p) => match HardwareConfig::load(p) {
                Ok(c) => c,
                Err(e) => {
                    self.error = Some(e.to_string());
                    return;
                }
            },
            None => {
                let mut c = HardwareConfig::default();
                if self.spec.trim().ends_with("v3_5") {
                    c.protocol = Protocol::V3_5;
                }
                c
            }
        };
        let result = open_transport(&self.spec)
            .map_err(|e| e.to_string())
            .and_then(|t| Bridge::new(cfg.clone(), t).map_err(|e| e.to_string()))
            .and_then(|b| BridgeHandle::spawn(b).map_err(|e| e.to_string()));
        match result {
            Ok(h) => {
                self.handle = Some(h);
                self.config = Some(cfg);
                self.error = None;
                self.displacement = [0.0; 3];
                self.last_angle = [None; 3];
            }
            Err(e) => self.error = Some(format!("cannot connect to {}: {e}", self.spec)),
        }
    }

    /// Stops the bridge (it turns the motors off on the way out).
    pub fn disconnect(&mut self) {
        if let Some(h) = self.handle.take() {
            h.shutdown();
        }
        self.mirror = false;
        self.snapshot = None;
    }

    /// Emergency stop: 0x80 to every motor, latched until re-armed.
    pub fn emergency_stop(&mut self) {
        self.mirror = false;
        if let Some(h) = &self.handle {
            h.emergency_stop();
        }
    }

    /// Per frame: feed the watchdog with the sliders when mirroring, read the
    /// latest snapshot, integrate cable displacement.
    pub fn update(&mut self, forces: [f64; 3]) {
        let Some(h) = &self.handle else {
            return;
        };
        if self.mirror {
            h.set_forces(forces);
        }
        let s = h.snapshot();
        let spool = self.config.as_ref().map_or(0.0, |c| c.spool_radius_m);
        for (k, m) in s.motors.iter().enumerate() {
            if let Some(fb) = &m.feedback {
                let a = fb.position.as_rad();
                let wrap = match fb.position {
                    Position::Encoder { .. } => Some(std::f64::consts::TAU),
                    Position::OutputAngle { .. } => None,
                };
                if let Some(prev) = self.last_angle[k] {
                    let mut d = a - prev;
                    if let Some(w) = wrap {
                        d = (d + w / 2.0).rem_euclid(w) - w / 2.0;
                    }
                    self.displacement[k] += d * spool;
                }
                self.last_angle[k] = Some(a);
            }
        }
        if s.state != BridgeState::Armed {
            self.mirror = false;
        }
        self.snapshot = Some(s);
    }

    /// The panel.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        sim_cable_lengths: Option<[f64; 3]>,
        status: &mut String,
    ) {
        ui.horizontal(|ui| {
            ui.label("interface");
            ui.add_enabled(
                !self.connected(),
                egui::TextEdit::singleline(&mut self.spec).desired_width(110.0),
            );
            if self.connected() {
                if ui.button("Disconnect").clicked() {
                    self.disconnect();
                }
            } else if ui.button("Connect").clicked() {
                self.connect();
            }
        });
        if let Some(e) = &self.error {
            ui.colored_label(Color32::RED, e);
        }
        let Some(s) = self.snapshot.clone() else {
            ui.label("disconnected");
            return;
        };
        let (state, color) = match s.state {
            BridgeState::Disconnected => ("disconnected: not every motor answers", Color32::GRAY),
            BridgeState::Connected => ("connected: reading state, no current", Color32::LIGHT_BLUE),
            BridgeState::Armed => ("ARMED: currents are sent", Color32::from_rgb(240, 90, 60)),
        };
        ui.colored_label(color, state);
        ui.label(format!("protocol {:?}", s.protocol));
        if s.estop_latched {
            ui.colored_label(Color32::RED, "emergency stop latched: re-arm to continue");
        }
        match s.watchdog {
            WatchdogStage::Fresh => {}
            WatchdogStage::Pretension => {
                ui.colored_label(Color32::YELLOW, "setpoints stale: holding the pretension");
            }
            WatchdogStage::Tripped => {
                ui.colored_label(Color32::RED, "setpoints stale: motors turned off");
            }
        }
        if let Some(r) = &s.disarm_reason {
            ui.colored_label(Color32::from_rgb(240, 150, 60), format!("disarmed: {r}"));
        }
        if let Some(r) = &s.fatal_error {
            ui.colored_label(Color32::RED, r);
        }
        ui.horizontal(|ui| {
            if ui
                .add_enabled(s.state == BridgeState::Connected, egui::Button::new("Arm"))
                .clicked()
                && let Some(h) = &self.handle
            {
                h.arm();
                *status = "arming the motors".into();
            }
            if ui
                .add_enabled(s.state == BridgeState::Armed, egui::Button::new("Disarm"))
                .clicked()
                && let Some(h) = &self.handle
            {
                h.disarm();
                self.mirror = false;
            }
            let stop = egui::Button::new(egui::RichText::new("E-STOP (Esc)").color(Color32::WHITE))
                .fill(Color32::from_rgb(180, 30, 30));
            if ui.add(stop).clicked() {
                self.emergency_stop();
                *status = "emergency stop".into();
            }
        });
        ui.add_enabled(
            s.state == BridgeState::Armed,
            egui::Checkbox::new(&mut self.mirror, "mirror the sliders to the motors"),
        );
        egui::Grid::new("motors").striped(true).show(ui, |ui| {
            for h in [
                "id",
                "I A",
                "F N",
                "ω rad/s",
                "pos rad",
                "T °C",
                "Δcable mm",
                "sim L mm",
            ] {
                ui.label(h);
            }
            ui.end_row();
            for (k, m) in s.motors.iter().enumerate() {
                ui.label(if m.online {
                    format!("{}", m.id)
                } else {
                    format!("{} (lost)", m.id)
                });
                match &m.feedback {
                    Some(f) => {
                        ui.monospace(format!("{:.3}", f.current_a));
                        ui.monospace(m.measured_force_n.map_or("-".into(), |x| format!("{x:.2}")));
                        ui.monospace(format!("{:.2}", f.speed_rad_s));
                        ui.monospace(format!("{:.3}", f.position.as_rad()));
                        ui.monospace(format!("{}", f.temperature_c));
                    }
                    None => {
                        for _ in 0..5 {
                            ui.label("-");
                        }
                    }
                }
                ui.monospace(format!("{:.2}", self.displacement[k] * 1e3));
                ui.monospace(
                    sim_cable_lengths.map_or("-".into(), |l| format!("{:.2}", l[k] * 1e3)),
                );
                ui.end_row();
            }
        });
        ui.small(format!(
            "commanded: {:.2} / {:.2} / {:.2} N",
            s.motors[0].commanded_force_n,
            s.motors[1].commanded_force_n,
            s.motors[2].commanded_force_n
        ));
    }
}

impl Drop for HwPanel {
    fn drop(&mut self) {
        self.disconnect();
    }
}
