//! Per-cycle telemetry of the bridge: what was commanded and what each motor
//! reported, with units in the names (`_n` newton, `_a` ampere, `_m` metre,
//! `_rad` radian, `_rad_s` rad/s, `_c` °C).
//!
//! Every bridge cycle gives one [`TelemetryRow`]: the bridge state, and per
//! motor the force and current commanded in that cycle (after clamps and the
//! slew limit), the current the frame carried (rounded to the protocol's
//! resolution: exactly what went on the bus) and its force, and, when the motor's reply
//! arrived in that cycle, a [`MotorSample`]: measured current, shaft position
//! (as reported) and speed, temperature, the cable displacement (the
//! unwrapped output angle times the spool radius, positive when the spool
//! winds in, from the first reply on) and the cable tension from the current,
//! `Kt·η·I/r`. A sample is stamped with the time its request was sent (the
//! motor answers within the bus latency, a fraction of a cycle), not the time
//! the bridge read it (up to a cycle later).
//!
//! The bridge thread appends every row to a [`TelemetryLog`] that readers
//! (the app's recorder, the exporter) read without stopping the bridge.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

pub use super::state::state_code;
use super::state::{BridgeState, WatchdogStage};

/// Rows a [`TelemetryLog`] keeps: 30 min at the default 2 ms cycle (about
/// 0.35 KB per row with three motors, 300 MB in all). Later rows are dropped
/// and counted.
pub const MAX_TELEMETRY_ROWS: usize = 900_000;

/// What one motor reported in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorSample {
    /// When the request this answers was sent (bridge clock).
    pub sampled_at: Duration,
    /// Measured q-axis current, A.
    pub measured_current_a: f64,
    /// Shaft position as reported, rad (V1.62: the rotor encoder within one
    /// turn; V3.5: the output angle).
    pub shaft_position_rad: f64,
    /// Output shaft speed, rad/s.
    pub shaft_speed_rad_s: f64,
    /// Motor temperature, °C.
    pub temperature_c: f64,
    /// Cable taken in since the first reply, m: unwrapped output angle × spool radius.
    pub cable_displacement_m: f64,
    /// Cable tension from the current, `Kt·η·I/r`, N.
    pub cable_tension_n: f64,
}

/// One motor in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorTelemetry {
    /// CAN ID.
    pub id: u8,
    /// Force commanded this cycle (after clamps and slew), N; 0 when not armed.
    pub commanded_force_n: f64,
    /// Current commanded this cycle, A; 0 when not armed.
    pub commanded_current_a: f64,
    /// The current the torque frame actually carried, A: the commanded
    /// current rounded to the protocol's resolution (V1.62 0.016 A, V3.5
    /// 0.01 A); 0 when not armed.
    pub sent_current_a: f64,
    /// The cable force of the sent current, `Kt·η·I/r`, N: what the motor was
    /// really asked for (the commanded force, quantised).
    pub sent_force_n: f64,
    /// The motor's reply read this cycle, if one came.
    pub sample: Option<MotorSample>,
}

/// One bridge cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct TelemetryRow {
    /// Cycle time (bridge clock).
    pub t: Duration,
    /// Bridge state after the cycle.
    pub state: BridgeState,
    /// Watchdog stage after the cycle.
    pub watchdog: WatchdogStage,
    /// Motors in config order (motor k winds cable k + 1).
    pub motors: Vec<MotorTelemetry>,
}

/// Most rows a reader copies under one hold of the log's lock (about
/// 0.35 KB a row with three motors: 1.4 MB, a fraction of a millisecond, well
/// inside the bridge's 2 ms cycle).
pub const COPY_CHUNK_ROWS: usize = 4096;

#[derive(Debug, Default)]
struct Store {
    rows: Vec<TelemetryRow>,
    dropped: u64,
}

/// Rows shared between the bridge thread (writer) and readers; cloning
/// shares. The lock is held for a push or a copy of the rows asked for.
#[derive(Clone, Debug, Default)]
pub struct TelemetryLog {
    inner: Arc<Mutex<Store>>,
}

impl TelemetryLog {
    /// An empty log.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, Store> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Appends a row (dropped and counted beyond [`MAX_TELEMETRY_ROWS`]).
    pub fn push(&self, row: TelemetryRow) {
        let mut s = self.lock();
        if s.rows.len() < MAX_TELEMETRY_ROWS {
            s.rows.push(row);
        } else {
            s.dropped += 1;
        }
    }

    /// Rows kept.
    pub fn len(&self) -> usize {
        self.lock().rows.len()
    }

    /// Whether no row is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Rows dropped because the log was full.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// Copies of the rows from index `from` on, taken [`COPY_CHUNK_ROWS`]
    /// at a time: the lock is released between chunks, so the bridge's push
    /// waits at most for the copy of one chunk, however long the log. Rows
    /// are only ever appended, so the chunks join into one contiguous run.
    pub fn rows_from(&self, from: usize) -> Vec<TelemetryRow> {
        let mut out = Vec::new();
        let mut i = from;
        loop {
            let s = self.lock();
            let Some(rest) = s.rows.get(i..) else { break };
            let take = rest.len().min(COPY_CHUNK_ROWS);
            out.extend_from_slice(&rest[..take]);
            drop(s);
            if take < COPY_CHUNK_ROWS {
                break;
            }
            i += take;
        }
        out
    }

    /// A copy of the newest row.
    pub fn last(&self) -> Option<TelemetryRow> {
        self.lock().rows.last().cloned()
    }

    /// Copies of every row.
    pub fn rows(&self) -> Vec<TelemetryRow> {
        self.rows_from(0)
    }
}

/// The telemetry as CSV: `t_s`, `state` (0 disconnected, 1 connected,
/// 2 armed), then per motor k (1-based, config order) `motor<k>_commanded_force_n`,
/// `_commanded_current_a`, `_sent_force_n`, `_sent_current_a`, `_measured_current_a`, `_shaft_position_rad`,
/// `_shaft_speed_rad_s`, `_temperature_c`, `_cable_displacement_m`,
/// `_cable_tension_n`, `_sampled_at_s`; empty cells where a motor did not
/// answer in that cycle. Times in s from `origin` (shortest round-trip floats).
pub fn telemetry_csv(rows: &[TelemetryRow], origin: Duration) -> String {
    let n = rows.first().map_or(0, |r| r.motors.len());
    let mut names = vec!["t_s".to_owned(), "state".to_owned()];
    for k in 1..=n {
        for c in [
            "commanded_force_n",
            "commanded_current_a",
            "sent_force_n",
            "sent_current_a",
            "measured_current_a",
            "shaft_position_rad",
            "shaft_speed_rad_s",
            "temperature_c",
            "cable_displacement_m",
            "cable_tension_n",
            "sampled_at_s",
        ] {
            names.push(format!("motor{k}_{c}"));
        }
    }
    let mut out = crate::csvio::Text::new("");
    out.names(&names);
    let secs = |d: Duration| d.saturating_sub(origin).as_secs_f64();
    let mut cells = Vec::new();
    for r in rows {
        cells.clear();
        // The state code as a number prints as the integer it is.
        cells.extend([Some(secs(r.t)), Some(f64::from(state_code(r.state)))]);
        for m in r.motors.iter().take(n) {
            cells.extend(
                [
                    m.commanded_force_n,
                    m.commanded_current_a,
                    m.sent_force_n,
                    m.sent_current_a,
                ]
                .map(Some),
            );
            match &m.sample {
                Some(s) => cells.extend(
                    [
                        s.measured_current_a,
                        s.shaft_position_rad,
                        s.shaft_speed_rad_s,
                        s.temperature_c,
                        s.cable_displacement_m,
                        s.cable_tension_n,
                        secs(s.sampled_at),
                    ]
                    .map(Some),
                ),
                None => cells.extend([None; 7]),
            }
        }
        out.values(cells.iter().copied());
    }
    out.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: usize) -> TelemetryRow {
        TelemetryRow {
            t: Duration::from_micros(k as u64),
            state: BridgeState::Connected,
            watchdog: WatchdogStage::Fresh,
            motors: Vec::new(),
        }
    }

    /// Reference: the rows pushed, in order. A copy taken in chunks while
    /// the writer keeps pushing is a contiguous prefix of them, at least as
    /// long as the log was when the copy began.
    #[test]
    fn a_chunked_copy_is_a_contiguous_prefix_while_the_bridge_pushes() {
        let log = TelemetryLog::new();
        let n0 = 3 * COPY_CHUNK_ROWS + 5;
        for k in 0..n0 {
            log.push(row(k));
        }
        let all = log.rows();
        assert_eq!(all.len(), n0);
        assert!(all.iter().enumerate().all(|(k, r)| r.t == row(k).t));
        let writer = {
            let log = log.clone();
            std::thread::spawn(move || {
                for k in n0..n0 + 4 * COPY_CHUNK_ROWS {
                    log.push(row(k));
                }
            })
        };
        let copy = log.rows_from(1);
        writer.join().expect("writer");
        assert!(copy.len() >= n0 - 1);
        assert!(
            copy.iter().enumerate().all(|(k, r)| r.t == row(k + 1).t),
            "contiguous from row 1"
        );
        assert_eq!(
            log.last().map(|r| r.t),
            Some(row(n0 + 4 * COPY_CHUNK_ROWS - 1).t)
        );
    }
}
