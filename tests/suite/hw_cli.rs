//! CLI helpers: probe, stop_all, open_transport.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use srcbot::hw::cli::{open_transport, probe, probe_ids, stop_all};
use srcbot::hw::codec::Protocol;
use srcbot::hw::emulator::{DriveState, Emulator};
use srcbot::hw::transport::{EmulatorTransport, Transport, TransportError, lock_emulator};

#[test]
fn probe_lists_answering_motors_and_their_protocol() {
    for p in Protocol::ALL {
        let emu = Arc::new(Mutex::new(Emulator::new(p, &[2, 7, 30])));
        lock_emulator(&emu)
            .faults_mut(7)
            .unwrap()
            .error_bits
            .low_voltage = true;
        let mut t = EmulatorTransport::manual(emu.clone());
        let found = probe(&mut t, None).unwrap();
        let ids: Vec<u8> = found.iter().map(|m| m.id).collect();
        assert_eq!(ids, [2, 7, 30], "{p}");
        for m in &found {
            assert_eq!(m.protocol, p);
            assert_eq!(m.reply_id, p.reply_id(m.id));
            assert_eq!(m.feedback.unwrap().temperature_c, 25);
            let s = m.status.unwrap();
            assert_eq!(s.errors.low_voltage, m.id == 7);
        }
        // Probing reads only: nothing runs.
        assert!(
            lock_emulator(&emu)
                .motors()
                .iter()
                .all(|m| m.drive_state() == DriveState::Off)
        );
        // A hint for the other protocol lists nothing.
        let other = if p == Protocol::V1_62 {
            Protocol::V3_5
        } else {
            Protocol::V1_62
        };
        assert!(probe(&mut t, Some(other)).unwrap().is_empty());
        assert_eq!(probe(&mut t, Some(p)).unwrap().len(), 3);
    }
}

#[test]
fn probe_skips_silent_motors() {
    let emu = Arc::new(Mutex::new(Emulator::new(Protocol::V3_5, &[1, 2, 3])));
    lock_emulator(&emu).faults_mut(2).unwrap().silent = true;
    let mut t = EmulatorTransport::manual(emu);
    let found = probe_ids(&mut t, None, 1..=3, Duration::from_millis(20)).unwrap();
    assert_eq!(found.iter().map(|m| m.id).collect::<Vec<_>>(), [1, 3]);
}

#[test]
fn stop_all_sends_off_to_each_id() {
    let emu = Arc::new(Mutex::new(Emulator::new(Protocol::V1_62, &[1, 2, 3])));
    let mut t = EmulatorTransport::manual(emu.clone());
    for id in 1..=3u8 {
        let f = srcbot::hw::codec::encode_request(
            Protocol::V1_62,
            id,
            srcbot::hw::codec::Request::Torque { current_a: 1.0 },
        )
        .unwrap();
        t.send(&f).unwrap();
    }
    stop_all(&mut t, &[1, 2, 3]).unwrap();
    let e = lock_emulator(&emu);
    assert!(
        e.motors()
            .iter()
            .all(|m| m.drive_state() == DriveState::Off)
    );
    let offs: Vec<String> = e
        .received()
        .filter(|(_, f)| f.command() == 0x80)
        .map(|(_, f)| f.to_string())
        .collect();
    assert_eq!(
        offs,
        [
            "141#8000000000000000",
            "142#8000000000000000",
            "143#8000000000000000"
        ]
    );
}

#[test]
fn open_transport_specs() {
    // The emulator spec runs on the wall clock; probe waits for real replies.
    let mut t = open_transport("emulator").unwrap();
    let found = probe(t.as_mut(), None).unwrap();
    assert_eq!(found.iter().map(|m| m.id).collect::<Vec<_>>(), [1, 2, 3]);
    assert!(found.iter().all(|m| m.protocol == Protocol::V1_62));
    let mut t = open_transport("emulator:v3_5").unwrap();
    let found = probe(t.as_mut(), None).unwrap();
    assert!(found.iter().all(|m| m.protocol == Protocol::V3_5));
    assert_eq!(found.len(), 3);
    assert!(matches!(
        open_transport("emulator:v9"),
        Err(TransportError::BadSpec(_))
    ));
    assert!(matches!(
        open_transport("can 0; rm"),
        Err(TransportError::BadSpec(_))
    ));
    assert!(matches!(
        open_transport(""),
        Err(TransportError::BadSpec(_))
    ));
    // This machine has no CAN interfaces: opening one is a typed error.
    match open_transport("srcbotcan9") {
        Err(TransportError::Open { iface, .. }) => assert_eq!(iface, "srcbotcan9"),
        Err(TransportError::Unsupported(_)) => {}
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("interface srcbotcan9 should not exist"),
    }
}

/// A config with one invalid field (efficiency above 1) still stops: every
/// ID 1..=32 gets 0x80, so motors at any ID, including ones the broken file
/// never names, end up off.
#[test]
fn stop_with_a_broken_config_stops_every_id() {
    let dir = std::env::temp_dir().join(format!("srcbot_hw_stop_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("cfg.toml");
    let text = std::fs::read_to_string("assets/hardware.toml")
        .unwrap()
        .replace("efficiency = 0.85", "efficiency = 1.5");
    assert!(
        text.contains("efficiency = 1.5"),
        "the example config changed"
    );
    std::fs::write(&cfg, text).unwrap();
    let plan = srcbot::hw::cli::stop_plan(Some(&cfg));
    let err = plan.config_error.clone().expect("the config is invalid");
    assert!(err.to_string().contains("`efficiency`"), "{err}");
    assert_eq!(plan.ids, (1..=32).collect::<Vec<u8>>());
    assert_eq!(plan.describe(), "every ID 1..=32");

    let emu = Arc::new(Mutex::new(Emulator::new(Protocol::V1_62, &[4, 17, 32])));
    let mut t = EmulatorTransport::manual(emu.clone());
    for id in [4u8, 17, 32] {
        let f = srcbot::hw::codec::encode_request(
            Protocol::V1_62,
            id,
            srcbot::hw::codec::Request::Torque { current_a: 1.0 },
        )
        .unwrap();
        t.send(&f).unwrap();
    }
    assert!(
        lock_emulator(&emu)
            .motors()
            .iter()
            .all(|m| m.drive_state() != DriveState::Off),
        "the motors run before the stop"
    );
    stop_all(&mut t, &plan.ids).unwrap();
    let e = lock_emulator(&emu);
    assert!(
        e.motors()
            .iter()
            .all(|m| m.drive_state() == DriveState::Off)
    );
    let offs = e.received().filter(|(_, f)| f.command() == 0x80).count();
    assert_eq!(offs, 32, "one motor-off frame per ID 1..=32");

    // A missing file is the same: every ID.
    let plan = srcbot::hw::cli::stop_plan(Some(&dir.join("missing.toml")));
    assert!(plan.config_error.is_some());
    assert_eq!(plan.ids.len(), 32);
    // A valid config names its own three motors; the stop still goes to
    // every ID.
    let plan = srcbot::hw::cli::stop_plan(Some(std::path::Path::new("assets/hardware.toml")));
    assert_eq!(plan.config_error, None);
    assert_eq!(plan.config_ids.as_deref(), Some(&[1u8, 2, 3][..]));
    assert_eq!(plan.ids, (1..=32).collect::<Vec<u8>>());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A transport that records the motor IDs of the frames sent, and on the
/// first send writes the hardware config the stop is given: when the stop
/// read its config before sending, it finds no file; when it sends first,
/// the file is there by the time it reads.
struct WritesConfigOnFirstSend {
    config: std::path::PathBuf,
    text: String,
    sent: Vec<(u16, u8)>,
}

impl Transport for WritesConfigOnFirstSend {
    fn send(&mut self, frame: &srcbot::hw::codec::Frame) -> Result<(), TransportError> {
        if self.sent.is_empty() {
            std::fs::write(&self.config, &self.text).unwrap();
        }
        self.sent.push((frame.id, frame.command()));
        Ok(())
    }
    fn recv_timeout(
        &mut self,
        _timeout: Duration,
    ) -> Result<Option<srcbot::hw::codec::Frame>, TransportError> {
        Ok(None)
    }
}

#[test]
fn emergency_stop_sends_to_every_id_before_it_reads_the_config() {
    let dir = std::env::temp_dir().join(format!("srcbot_hw_stop_first_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("hardware.toml");
    let mut t = WritesConfigOnFirstSend {
        config: config.clone(),
        text: std::fs::read_to_string("assets/hardware.toml").unwrap(),
        sent: Vec::new(),
    };
    let done = srcbot::hw::cli::emergency_stop(&mut t, Some(&config));
    done.sent.unwrap();
    // One 0x80 per ID 1..=32, request IDs 0x141..=0x160, in ID order.
    let expected: Vec<(u16, u8)> = (1..=32u16).map(|id| (0x140 + id, 0x80)).collect();
    assert_eq!(t.sent, expected);
    assert_eq!(
        done.plan.config_error, None,
        "the config was read after the frames went out"
    );
    assert_eq!(done.plan.config_ids.as_deref(), Some(&[1u8, 2, 3][..]));
    let _ = std::fs::remove_dir_all(&dir);
}
