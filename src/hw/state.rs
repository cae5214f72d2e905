//! The bridge's states as plain values, a leaf of `hw`: the bridge sets
//! them, telemetry rows carry them, the UI and recordings show them.

/// Connection / arming state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BridgeState {
    /// Not every motor answers (yet), or the protocol does not match.
    Disconnected,
    /// Every motor answers; their state is read, no current is commanded.
    Connected,
    /// Currents are sent every cycle.
    Armed,
}

/// Watchdog stage of the UI setpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchdogStage {
    /// Setpoints are fresh (or the bridge is not armed).
    Fresh,
    /// Setpoints are stale: cables held at the pretension.
    Pretension,
    /// Setpoints stale for twice the period: motors turned off.
    Tripped,
}

/// The state as a small integer for plots: 0 disconnected, 1 connected, 2 armed.
pub fn state_code(s: BridgeState) -> u8 {
    match s {
        BridgeState::Disconnected => 0,
        BridgeState::Connected => 1,
        BridgeState::Armed => 2,
    }
}
