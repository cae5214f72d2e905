//! Hardware telemetry in a recording: every bridge cycle under
//! `/world/hardware/motor_<k>/<quantity>` (k = 1.. in config order), on the
//! `hw_time` timeline (s of bridge clock), with the quantity's unit in its
//! name: `commanded_force_n`, `commanded_current_a`, `sent_force_n`,
//! `measured_current_a`, `shaft_position_rad`, `shaft_speed_rad_s`,
//! `temperature_c`, `cable_displacement_m`, `cable_tension_n`; the bridge
//! state (0 disconnected, 1 connected, 2 armed) under
//! `/world/hardware/state`.
//!
//! A [`HardwareTap`] holds weak handles to a recorder's streams: it logs
//! while the recording is on and does nothing once the recorder closed (it
//! never keeps a recording open).

use re_sdk::RecordingStream;
use re_sdk_types::archetypes::Scalars;

use super::RrError;
use crate::hw::telemetry::{TelemetryRow, state_code};

/// Timeline of the hardware rows.
pub const HW_TIME: &str = "hw_time";
/// Root of the hardware entities.
pub const HW_ROOT: &str = "world/hardware";

/// Logs telemetry rows into a recording that another thread owns.
#[derive(Clone)]
pub struct HardwareTap {
    streams: Vec<RecordingStream>,
}

impl std::fmt::Debug for HardwareTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "HardwareTap({} streams)", self.streams.len())
    }
}

impl HardwareTap {
    /// A tap on `streams` (kept as weak handles).
    pub fn new(streams: &[RecordingStream]) -> Self {
        Self {
            streams: streams.iter().map(RecordingStream::clone_weak).collect(),
        }
    }

    /// Whether the recording is still open.
    pub fn is_active(&self) -> bool {
        self.streams.iter().any(RecordingStream::is_enabled)
    }

    /// Logs `rows` (times in s of the bridge clock).
    pub fn log_rows(&self, rows: &[TelemetryRow]) -> Result<(), RrError> {
        for rec in &self.streams {
            if !rec.is_enabled() {
                continue;
            }
            for r in rows {
                rec.reset_time();
                rec.set_duration_secs(HW_TIME, r.t.as_secs_f64());
                rec.log(
                    format!("{HW_ROOT}/state"),
                    &Scalars::new([f64::from(state_code(r.state))]),
                )?;
                for (k, m) in r.motors.iter().enumerate() {
                    let p = format!("{HW_ROOT}/motor_{}", k + 1);
                    let put =
                        |name: &str, v: f64| rec.log(format!("{p}/{name}"), &Scalars::new([v]));
                    put("commanded_force_n", m.commanded_force_n)?;
                    put("commanded_current_a", m.commanded_current_a)?;
                    put("sent_force_n", m.sent_force_n)?;
                    if let Some(s) = &m.sample {
                        put("measured_current_a", s.measured_current_a)?;
                        put("shaft_position_rad", s.shaft_position_rad)?;
                        put("shaft_speed_rad_s", s.shaft_speed_rad_s)?;
                        put("temperature_c", s.temperature_c)?;
                        put("cable_displacement_m", s.cable_displacement_m)?;
                        put("cable_tension_n", s.cable_tension_n)?;
                    }
                }
            }
        }
        Ok(())
    }
}
