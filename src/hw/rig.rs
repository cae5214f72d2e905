//! A bridge wired to an emulator on one fake clock: the harness of the
//! hardware tests, usable by any test that needs "motors" without a bus, and
//! the app's hardware link when a headless scripted session drives the
//! emulator (the session then runs on the sim's clock, so it is the same on
//! every run whatever the machine's load).

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::bridge::{ArmError, Bridge, BridgeError, BridgeSnapshot};
use super::config::HardwareConfig;
use super::emulator::Emulator;
use super::telemetry::TelemetryLog;
use super::transport::{EmulatorTransport, SharedEmulator, lock_emulator};

/// Bridge + emulator sharing a fake clock that starts at 0.
pub struct EmulatorRig {
    /// The emulator (shared with the bridge's transport).
    pub emu: SharedEmulator,
    /// The bridge under test.
    pub bridge: Bridge<EmulatorTransport>,
    /// Current time of both.
    pub now: Duration,
    /// When set, every [`EmulatorRig::step`] first sends these forces, N,
    /// like a UI that refreshes its sliders every frame.
    pub hold_forces: Option<Vec<f64>>,
    /// Every cycle's telemetry, as [`super::BridgeHandle::telemetry`] keeps
    /// it for a bridge on the wall clock.
    telemetry: TelemetryLog,
}

impl EmulatorRig {
    /// Wires `cfg` to `emulator`.
    pub fn new(cfg: HardwareConfig, emulator: Emulator) -> Result<Self, BridgeError> {
        let emu = Arc::new(Mutex::new(emulator));
        let bridge = Bridge::new(cfg, EmulatorTransport::manual(Arc::clone(&emu)))?;
        Ok(Self {
            emu,
            bridge,
            now: Duration::ZERO,
            hold_forces: None,
            telemetry: TelemetryLog::new(),
        })
    }

    /// The telemetry of every cycle so far.
    pub fn telemetry(&self) -> TelemetryLog {
        self.telemetry.clone()
    }

    /// Locks the emulator (fault injection, inspection).
    pub fn emu(&self) -> MutexGuard<'_, Emulator> {
        lock_emulator(&self.emu)
    }

    /// One cycle: advance the clock by the cycle period, the emulator to
    /// it, then run the bridge cycle.
    pub fn step(&mut self) {
        self.now += self.bridge.config().cycle_period();
        let now = self.now;
        if let Some(f) = &self.hold_forces {
            self.bridge.set_forces(f, now);
        }
        self.emu().advance_to(now);
        self.bridge.cycle(now);
        self.telemetry.push(self.bridge.telemetry());
    }

    /// Runs every cycle due at or before `t` (none if `t` is not a full
    /// period past the clock).
    pub fn advance_to(&mut self, t: Duration) {
        let period = self.bridge.config().cycle_period();
        while self.now + period <= t {
            self.step();
        }
    }

    /// `n` cycles.
    pub fn steps(&mut self, n: usize) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Cycles for (at least) `d`.
    pub fn run_for(&mut self, d: Duration) {
        let end = self.now + d;
        while self.now < end {
            self.step();
        }
    }

    /// Cycles until `pred` holds on the snapshot, at most `limit` long;
    /// returns the time it first held.
    pub fn run_until(
        &mut self,
        limit: Duration,
        mut pred: impl FnMut(&BridgeSnapshot) -> bool,
    ) -> Option<Duration> {
        let end = self.now + limit;
        while self.now < end {
            self.step();
            if pred(&self.bridge.snapshot()) {
                return Some(self.now);
            }
        }
        None
    }

    /// Runs until connected (at most 100 ms), then arms.
    pub fn connect_and_arm(&mut self) -> Result<(), ArmError> {
        self.run_until(Duration::from_millis(100), |s| {
            s.state == super::BridgeState::Connected && s.motors.iter().all(|m| m.status.is_some())
        });
        let now = self.now;
        self.bridge.arm(now)
    }

    /// Sets forces stamped now.
    pub fn set_forces(&mut self, forces_n: impl AsRef<[f64]>) {
        let now = self.now;
        self.bridge.set_forces(forces_n, now);
    }

    /// The bridge snapshot.
    pub fn snapshot(&self) -> BridgeSnapshot {
        self.bridge.snapshot()
    }
}
