//! The hardware panel: connect to the motors (a CAN interface or the
//! emulator), show the bridge's state machine, arm / disarm / emergency
//! stop, each motor's live readings, and mirror the force sliders to the
//! motors. All safety logic lives in [`crate::hw::bridge`]; this is its UI.
//!
//! The interface `emulator:plant=FILE.toml` puts a simulated robot behind the
//! emulated motors ([`crate::loopback::SimPlant`]). Every bridge cycle's
//! telemetry is kept from Connect on (also after Disconnect, until the next
//! Connect); "Export measured run" writes it as `scenario.toml` (the forces
//! commanded) and `measured.csv` (cable lengths and tensions, plus the guider
//! positions of an attached position stream) for `srcbot discrepancy`.
//!
//! The bridge runs on one of two clocks ([`HwClock`]): in its own thread on
//! the wall clock (real motors, or the emulator in the windowed app), or, for
//! a headless scripted session against the emulator, on the sim's clock: the
//! app's loop advances it cycle by cycle to the sim time, so the session and
//! its exported run are the same on every run.

use std::path::{Path, PathBuf};
use std::time::Duration;

use egui::Color32;

use crate::hw::bridge::{BridgeHandle, BridgeSnapshot, BridgeState, WatchdogStage};
use crate::hw::rig::EmulatorRig;
use crate::hw::telemetry::TelemetryLog;
use crate::hw::tracker::{TrackerReader, TrackerSource};
use crate::hw::{Bridge, HardwareConfig, Protocol};
use crate::sim::Scenario;

/// Which clock the bridge runs on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HwClock {
    /// Its own thread, on the wall clock.
    #[default]
    Wall,
    /// The sim's clock, advanced by [`HwPanel::advance_to_sim_time`]: the
    /// emulator only (a CAN bus keeps the wall clock).
    Sim,
}

/// A running bridge.
enum Link {
    /// In its own thread on the wall clock.
    Wall(BridgeHandle),
    /// On the sim's clock: bridge time is `origin` + sim time, where `origin`
    /// is the bridge time at which the session was armed (or first advanced).
    Sim {
        rig: Box<EmulatorRig>,
        origin: Option<Duration>,
    },
}

impl Link {
    fn snapshot(&self) -> BridgeSnapshot {
        match self {
            Link::Wall(h) => h.snapshot(),
            Link::Sim { rig, .. } => rig.snapshot(),
        }
    }
    fn telemetry(&self) -> TelemetryLog {
        match self {
            Link::Wall(h) => h.telemetry(),
            Link::Sim { rig, .. } => rig.telemetry(),
        }
    }
    fn arm(&mut self) {
        match self {
            Link::Wall(h) => h.arm(),
            Link::Sim { rig, .. } => {
                // A refusal shows in the snapshot's disarm reason.
                let now = rig.now;
                let _ = rig.bridge.arm(now);
            }
        }
    }
    fn disarm(&mut self) {
        match self {
            Link::Wall(h) => h.disarm(),
            Link::Sim { rig, .. } => rig.bridge.disarm(),
        }
    }
    fn emergency_stop(&mut self) {
        match self {
            Link::Wall(h) => h.emergency_stop(),
            Link::Sim { rig, .. } => rig.bridge.emergency_stop(),
        }
    }
    /// Sends `forces` (N): once, stamped now, on the wall clock; on the sim's
    /// clock at every cycle from now on, as a UI refreshing its sliders would
    /// (`None` stops that).
    fn set_forces(&mut self, forces: Option<&[f64]>) {
        match self {
            Link::Wall(h) => {
                if let Some(f) = forces {
                    h.set_forces(f);
                }
            }
            Link::Sim { rig, .. } => {
                rig.hold_forces = forces.map(<[f64]>::to_vec);
                if let Some(f) = forces {
                    rig.set_forces(f);
                }
            }
        }
    }
    fn shutdown(self) {
        match self {
            Link::Wall(h) => h.shutdown(),
            // Dropping the bridge sends 0x80 to every motor.
            Link::Sim { rig, .. } => drop(rig),
        }
    }
}

/// Panel state.
pub struct HwPanel {
    /// Interface spec: `can0`, `emulator`, `emulator:v3_5`.
    pub spec: String,
    /// The clock the next Connect runs the bridge on.
    pub clock: HwClock,
    config_path: Option<PathBuf>,
    handle: Option<Link>,
    config: Option<HardwareConfig>,
    /// Send the sliders to the motors every frame.
    pub mirror: bool,
    /// Last error, in words.
    pub error: Option<String>,
    /// Cable displacement per motor since connect, m (unwrapped output
    /// angle × spool radius, counted by the bridge every cycle).
    displacement: Vec<f64>,
    /// Latest snapshot.
    pub snapshot: Option<BridgeSnapshot>,
    /// Telemetry of the current (or last) connection.
    telemetry: Option<TelemetryLog>,
    /// The model a measured run is exported against (the app's scenario).
    pub nominal: Option<Scenario>,
    /// Folder "Export measured run" writes to.
    pub export_dir: String,
    /// Position stream source: a file path or `udp://HOST:PORT`.
    pub tracker_source: String,
    tracker: Option<TrackerReader>,
    /// With an emulated robot: the file its camera stream goes to.
    pub plant_tracker: Option<PathBuf>,
    /// Logs the telemetry into the app's rerun recording while one is on.
    pub rerun_tap: Option<crate::rr::hardware::HardwareTap>,
    logged_rows: usize,
}

/// Why a position stream was not attached ([`HwPanel::start_tracker`]).
#[derive(Debug, thiserror::Error)]
pub enum TrackerStartError {
    /// The source is neither a file path nor `udp://HOST:PORT`.
    #[error("{0}")]
    Source(crate::hw::tracker::SourceError),
    /// The reader did not start (the UDP address cannot be bound, or its
    /// thread cannot start).
    #[error("tracker {text}: {err}")]
    Start {
        /// The source as given.
        text: String,
        /// The operating system's error.
        err: std::io::Error,
    },
}

/// Why a measured run was not exported ([`HwPanel::export_measured`]).
#[derive(Debug, thiserror::Error)]
pub enum MeasuredExportError {
    /// No connection was made, so there is no telemetry.
    #[error("no hardware session recorded yet: connect first")]
    NoSession,
    /// There is no nominal model and the built-in default is missing.
    #[error("no default scenario")]
    NoDefaultScenario,
    /// Building or writing the run failed.
    #[error("{0}")]
    Export(crate::loopback::ExportError),
}

// By hand rather than `#[from]`, which would also make the export error the
// source and print its text twice in an error chain.
impl From<crate::loopback::ExportError> for MeasuredExportError {
    fn from(e: crate::loopback::ExportError) -> Self {
        MeasuredExportError::Export(e)
    }
}

impl HwPanel {
    pub fn new(config_path: Option<PathBuf>) -> HwPanel {
        HwPanel {
            spec: "emulator".into(),
            clock: HwClock::Wall,
            config_path,
            handle: None,
            config: None,
            mirror: false,
            error: None,
            displacement: Vec::new(),
            snapshot: None,
            telemetry: None,
            nominal: None,
            export_dir: "measured_run".into(),
            tracker_source: String::new(),
            tracker: None,
            rerun_tap: None,
            logged_rows: 0,
            plant_tracker: None,
        }
    }

    /// The telemetry of the current (or last) connection.
    pub fn telemetry(&self) -> Option<&TelemetryLog> {
        self.telemetry.as_ref()
    }

    /// Starts reading a position stream (a file path or `udp://HOST:PORT`).
    pub fn start_tracker(&mut self, source: &str) -> Result<(), TrackerStartError> {
        let src: TrackerSource = source.trim().parse().map_err(TrackerStartError::Source)?;
        let r = match self.nominal.as_ref() {
            Some(sc) => TrackerReader::start_for_robot(src, sc.robot.guiders),
            None => TrackerReader::start(src),
        }
        .map_err(|err| TrackerStartError::Start {
            text: source.to_owned(),
            err,
        })?;
        self.tracker = Some(r);
        Ok(())
    }

    /// The attached position stream, if any.
    pub fn tracker(&self) -> Option<&TrackerReader> {
        self.tracker.as_ref()
    }

    /// Writes the measured run of the current (or last) connection to `dir`
    /// (`scenario.toml`, `measured.csv`, `telemetry.csv`); returns a summary.
    pub fn export_measured(&mut self, dir: &Path) -> Result<String, MeasuredExportError> {
        // After the session, the whole stream: a followed file is read to
        // its end (its writer, an emulated camera, has stopped with the
        // robot).
        if !self.connected()
            && let Some(t) = self.tracker.as_mut()
        {
            t.stop();
        }
        let log = self
            .telemetry
            .as_ref()
            .ok_or(MeasuredExportError::NoSession)?;
        let rows = log.rows();
        let nominal = match &self.nominal {
            Some(s) => s.clone(),
            None => crate::sim::scenario::builtin("default")
                .ok_or(MeasuredExportError::NoDefaultScenario)?,
        };
        let positions = self
            .tracker
            .as_ref()
            .map(|t| t.samples())
            .unwrap_or_default();
        let estimate = if positions.is_empty() {
            None
        } else {
            crate::loopback::tracker_offset(&nominal, &rows, &positions)
        };
        let offset = estimate.unwrap_or(0.0);
        let run = crate::loopback::measured_run(
            &nominal,
            &rows,
            &positions,
            offset,
            self.config.as_ref().map(|c| c.sensor_resolution()),
        )?;
        run.write(dir)?;
        Ok(format!(
            "wrote {}: {} cycles, {} actuation entries, {} tracker samples{}{}",
            dir.display(),
            rows.len(),
            run.scenario.actuation.len(),
            positions.len(),
            match (positions.is_empty(), estimate) {
                (true, _) => String::new(),
                (false, Some(o)) => format!(" (clock offset {o:.3} s)"),
                (false, None) => " (clock offset not found: the stream or the cables never \
                     moved, or the nominal model does not run; 0 s used)"
                    .to_string(),
            },
            match log.dropped() {
                0 => String::new(),
                n => format!("; {n} cycles past the log's capacity were not kept"),
            }
        ))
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
                if let Ok(crate::hw::cli::InterfaceSpec::Emulator {
                    protocol: Protocol::V3_5,
                    ..
                }) = crate::hw::cli::parse_spec(&self.spec)
                {
                    c.protocol = Protocol::V3_5;
                }
                c
            }
        };
        let tracker_out = self.plant_tracker.clone();
        let loader = move |p: &Path| match &tracker_out {
            Some(t) => crate::loopback::load_plant_with_tracker(p, t),
            None => crate::loopback::load_plant(p),
        };
        let result = match self.clock {
            HwClock::Sim => crate::hw::cli::open_emulator(&self.spec, &cfg.motor_ids, &loader)
                .map_err(|e| e.to_string())
                .and_then(|emu| {
                    emu.ok_or_else(|| "a CAN bus runs on the wall clock, not the sim's".to_string())
                })
                .and_then(|emu| EmulatorRig::new(cfg.clone(), emu).map_err(|e| e.to_string()))
                .map(|rig| Link::Sim {
                    rig: Box::new(rig),
                    origin: None,
                }),
            HwClock::Wall => {
                crate::hw::cli::open_transport_with(&self.spec, &cfg.motor_ids, &loader)
                    .map_err(|e| e.to_string())
                    .and_then(|t| Bridge::new(cfg.clone(), t).map_err(|e| e.to_string()))
                    .and_then(|b| BridgeHandle::spawn(b).map_err(|e| e.to_string()))
                    .map(Link::Wall)
            }
        };
        match result {
            Ok(h) => {
                self.telemetry = Some(h.telemetry());
                self.logged_rows = 0;
                self.handle = Some(h);
                self.displacement = vec![0.0; cfg.motors()];
                self.config = Some(cfg);
                self.error = None;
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

    /// Requests arming (a refusal shows in the snapshot's disarm reason).
    pub fn arm(&mut self) {
        if let Some(h) = &mut self.handle {
            h.arm();
        }
    }

    /// On the sim's clock ([`HwClock::Sim`]): runs the bridge's cycles up to
    /// sim time `t_s` (s). Sim time 0 is the bridge time at which this is
    /// first called (after connecting and arming, which run on the bridge's
    /// own cycles, see [`HwPanel::run_cycles`]). On the wall clock it does
    /// nothing.
    pub fn advance_to_sim_time(&mut self, t_s: f64) {
        if let Some(Link::Sim { rig, origin }) = &mut self.handle {
            let o = *origin.get_or_insert(rig.now);
            let t = Duration::try_from_secs_f64(t_s.max(0.0)).unwrap_or(Duration::MAX);
            rig.advance_to(o.saturating_add(t));
        }
    }

    /// On the sim's clock, before the sim's time starts: runs `n` bridge
    /// cycles (connecting, arming). On the wall clock it does nothing (the
    /// bridge's thread cycles by itself).
    pub fn run_cycles(&mut self, n: usize) {
        if let Some(Link::Sim { rig, origin: None }) = &mut self.handle {
            rig.steps(n);
        }
    }

    /// On the sim's clock: the bridge's time since Connect.
    pub fn bridge_time(&self) -> Option<Duration> {
        match &self.handle {
            Some(Link::Sim { rig, .. }) => Some(rig.now),
            _ => None,
        }
    }

    /// The clock of the running bridge (`None` when disconnected).
    pub fn running_clock(&self) -> Option<HwClock> {
        self.handle.as_ref().map(|l| match l {
            Link::Wall(_) => HwClock::Wall,
            Link::Sim { .. } => HwClock::Sim,
        })
    }

    /// Emergency stop: 0x80 to every motor, latched until re-armed.
    pub fn emergency_stop(&mut self) {
        self.mirror = false;
        if let Some(h) = &mut self.handle {
            h.emergency_stop();
        }
    }

    /// Per frame: feed the watchdog with the sliders when mirroring (slider k
    /// drives the motor of cable k; motors of cables without a slider hold
    /// the pretension), read the latest snapshot and cable displacement.
    pub fn update(&mut self, forces: &[f64]) {
        let Some(h) = &mut self.handle else {
            return;
        };
        let n = self.displacement.len();
        if self.mirror {
            h.set_forces(Some(&forces[..n.min(forces.len())]));
        } else {
            h.set_forces(None);
        }
        let s = h.snapshot();
        if let (Some(tap), Some(log)) = (&self.rerun_tap, &self.telemetry)
            && tap.is_active()
        {
            let rows = log.rows_from(self.logged_rows);
            self.logged_rows += rows.len();
            if let Err(e) = tap.log_rows(&rows) {
                self.error = Some(format!("rerun: {e}"));
                self.rerun_tap = None;
            }
        }
        if let Some(log) = &self.telemetry
            && let Some(row) = log.last()
        {
            for (k, m) in row.motors.iter().enumerate() {
                if let (Some(d), Some(smp)) = (self.displacement.get_mut(k), &m.sample) {
                    *d = smp.cable_displacement_m;
                }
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
        sim_cable_lengths: Option<Vec<f64>>,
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
                && let Some(h) = &mut self.handle
            {
                h.arm();
                *status = "arming the motors".into();
            }
            if ui
                .add_enabled(s.state == BridgeState::Armed, egui::Button::new("Disarm"))
                .clicked()
                && let Some(h) = &mut self.handle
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
                ui.monospace(
                    self.displacement
                        .get(k)
                        .map_or("-".into(), |d| format!("{:.2}", d * 1e3)),
                );
                ui.monospace(
                    sim_cable_lengths
                        .as_ref()
                        .and_then(|l| l.get(k).copied())
                        .map_or("-".into(), |l| format!("{:.2}", l * 1e3)),
                );
                ui.end_row();
            }
        });
        let commanded: Vec<String> = s
            .motors
            .iter()
            .map(|m| format!("{:.2}", m.commanded_force_n))
            .collect();
        ui.small(format!("commanded: {} N", commanded.join(" / ")));
        self.recording_ui(ui, status);
    }

    /// Position stream and measured-run export.
    fn recording_ui(&mut self, ui: &mut egui::Ui, status: &mut String) {
        ui.horizontal(|ui| {
            ui.label("tracker");
            ui.add(egui::TextEdit::singleline(&mut self.tracker_source).desired_width(130.0))
                .on_hover_text("a CSV file that grows, or udp://HOST:PORT");
            if self.tracker.is_none() && ui.button("Attach").clicked() {
                let src = self.tracker_source.clone();
                *status = match self.start_tracker(&src) {
                    Ok(()) => format!("reading positions from {src}"),
                    Err(e) => e.to_string(),
                };
            }
        });
        if let Some(t) = &self.tracker {
            let bad = t.bad_lines().total();
            ui.small(format!(
                "tracker: {} samples, {bad} bad lines skipped",
                t.samples().len()
            ));
        }
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut self.export_dir).desired_width(130.0));
            if ui
                .add_enabled(
                    self.telemetry.is_some(),
                    egui::Button::new("Export measured run"),
                )
                .clicked()
            {
                let dir = PathBuf::from(self.export_dir.trim());
                *status = match self.export_measured(&dir) {
                    Ok(m) => m,
                    Err(e) => format!("export failed: {e}"),
                };
            }
        });
    }
}

impl Drop for HwPanel {
    fn drop(&mut self) {
        self.disconnect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UDP source without a port is refused before anything starts; an
    /// export before any connection says to connect first.
    #[test]
    fn tracker_and_export_errors_say_why() {
        let mut panel = HwPanel::new(None);
        let e = panel.start_tracker(" udp://localhost ").unwrap_err();
        assert!(
            matches!(
                &e,
                TrackerStartError::Source(crate::hw::tracker::SourceError::BadUdp { .. })
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "`udp://localhost`: expected udp://HOST:PORT (invalid socket address syntax)"
        );
        assert!(panel.tracker().is_none());
        let e = panel
            .export_measured(Path::new("never_written"))
            .unwrap_err();
        assert!(matches!(e, MeasuredExportError::NoSession), "{e:?}");
        assert_eq!(
            e.to_string(),
            "no hardware session recorded yet: connect first"
        );
    }
}
