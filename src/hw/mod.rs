//! Hardware mode: the three RMD-X8 cable motors on a CAN bus.
//!
//! Code map:
//! * [`codec`]: CAN frames of both protocol generations (V1.62, V3.5).
//! * [`transport`]: the [`Transport`] trait; SocketCAN and emulator transports.
//! * [`emulator`]: N emulated motors with current lag, cable load, heating
//!   and fault injection, on an explicit clock.
//! * [`plant`]: the [`CablePlant`] trait: a robot behind the emulated motors.
//! * [`config`]: the hardware TOML file, parsed and validated.
//! * [`bridge`]: the safety-critical bridge state machine and its thread.
//! * [`cli`]: `probe`, `stop_all` and `open_transport` for the binary.
//! * [`state`]: the bridge's connection and watchdog states (a leaf).
//! * [`encoder`]: a motor's output angle across encoder wraps.
//! * [`telemetry`]: per-cycle telemetry rows, the log the bridge thread fills.
//! * [`tracker`]: a measured position stream (file or UDP), clock offset.
//! * [`rig`]: a bridge and an emulator on one fake clock, for tests.
//!
//! Invariants: the bridge never commands a negative cable force or a current
//! above the configured limit; any fault, stale UI input, e-stop, drop or
//! panic ends with 0x80 (motor off) sent to every motor. Nothing here draws
//! or touches the simulator.

pub mod bridge;
pub mod cli;
pub mod codec;
pub mod config;
pub mod emulator;
pub mod encoder;
pub mod plant;
pub mod rig;
pub mod state;
pub mod telemetry;
pub mod tracker;
pub mod transport;

pub use bridge::{
    ArmError, Bridge, BridgeError, BridgeHandle, BridgeSnapshot, BridgeState, MotorSnapshot,
    WatchdogStage,
};
pub use cli::{ProbedMotor, open_transport, probe, stop_all};
pub use codec::{Frame, Protocol};
pub use config::{ConfigError, HardwareConfig};
pub use emulator::Emulator;
pub use plant::{CablePlant, PlantError};
pub use transport::{EmulatorTransport, SharedEmulator, Transport, TransportError};
