//! The bridge's real-time thread against a wall-clock emulator. Waits poll
//! the snapshot under generous deadlines (5 s); no assertion depends on how
//! long anything took.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use srcbot::hw::bridge::{Bridge, BridgeHandle, BridgeSnapshot, BridgeState};
use srcbot::hw::codec::Protocol;
use srcbot::hw::config::HardwareConfig;
use srcbot::hw::emulator::{DriveState, Emulator};
use srcbot::hw::transport::{EmulatorTransport, lock_emulator};

fn wait_for(h: &BridgeHandle, what: &str, mut pred: impl FnMut(&BridgeSnapshot) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let s = h.snapshot();
        if pred(&s) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {s:?}"
        );
        h.set_forces([10.0; 3]);
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn thread_runner_arms_commands_and_turns_off_on_shutdown() {
    let cfg = HardwareConfig {
        protocol: Protocol::V3_5,
        // Generous: a loaded CI machine may stall the test thread.
        watchdog_ms: 1000,
        max_missed_replies: 500,
        comm_timeout_ms: 2000,
        ..HardwareConfig::default()
    };
    let emu = Arc::new(Mutex::new(Emulator::new(Protocol::V3_5, &[1, 2, 3])));
    let bridge = Bridge::new(cfg, EmulatorTransport::realtime(emu.clone())).unwrap();
    let h = BridgeHandle::spawn(bridge).unwrap();
    wait_for(&h, "connected", |s| {
        s.state == BridgeState::Connected && s.motors.iter().all(|m| m.status.is_some())
    });
    h.arm();
    wait_for(&h, "armed at 10 N", |s| {
        s.state == BridgeState::Armed && s.motors.iter().all(|m| m.commanded_force_n == 10.0)
    });
    h.emergency_stop();
    wait_for(&h, "e-stop", |s| {
        s.estop_latched && s.state != BridgeState::Armed
    });
    h.arm();
    wait_for(&h, "re-armed", |s| s.state == BridgeState::Armed);
    h.shutdown();
    let e = lock_emulator(&emu);
    let frames: Vec<_> = e.received().map(|(_, f)| *f).collect();
    let tail = &frames[frames.len() - 3..];
    assert!(tail.iter().all(|f| f.command() == 0x80), "{tail:?}");
    assert!(
        e.motors()
            .iter()
            .all(|m| m.drive_state() == DriveState::Off)
    );
}
