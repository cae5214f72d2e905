//! Bridge tests on the emulator with a fake clock: exact timing, no sleeps.
//!
//! Config used unless a test says otherwise: r = 0.02 m, Kt = 2.09 N·m/A,
//! η = 0.85 (so 1 N ↔ 0.011258 A), force limit 100 N, current limit 5 A,
//! pretension 2 N, slew 1000 N/s, cycle 2 ms, watchdog 20 ms, 5 missed
//! replies to lose a motor. The emulator's motor model uses the same Kt, η
//! and r, so its steady cable tension should equal the commanded force.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

use srcbot::hw::bridge::{ArmError, BridgeState, WatchdogStage};
use srcbot::hw::codec::{
    CMD_COMM_TIMEOUT, CMD_MOTOR_OFF, CMD_READ_STATUS_1, CMD_TORQUE, Frame, Protocol,
};
use srcbot::hw::config::HardwareConfig;
use srcbot::hw::emulator::{DriveState, Emulator};
use srcbot::hw::rig::EmulatorRig;

const IDS: [u8; 3] = [1, 2, 3];
const MS: Duration = Duration::from_millis(1);
/// Just after an instant: frames sent by the cycle at `t` are excluded.
const NS: Duration = Duration::from_nanos(1);

fn cfg(p: Protocol) -> HardwareConfig {
    HardwareConfig {
        protocol: p,
        motor_ids: IDS.to_vec(),
        force_limit_n: 100.0,
        current_limit_a: 5.0,
        slew_limit_n_per_s: 1000.0,
        pretension_n: 2.0,
        watchdog_ms: 20,
        ..HardwareConfig::default()
    }
}

fn rig_with(c: HardwareConfig) -> EmulatorRig {
    let emu = Emulator::new(c.protocol, &c.motor_ids);
    EmulatorRig::new(c, emu).expect("valid config")
}

fn armed(p: Protocol) -> EmulatorRig {
    let mut r = rig_with(cfg(p));
    r.connect_and_arm().expect("arms");
    r
}

/// Frames with command `cmd` the emulator received at or after `since`.
fn received(r: &EmulatorRig, cmd: u8, since: Duration) -> Vec<(Duration, Frame)> {
    r.emu()
        .received()
        .filter(|(t, f)| *t >= since && f.command() == cmd)
        .copied()
        .collect()
}

fn raw_iq(f: &Frame) -> i16 {
    i16::from_le_bytes([f.data[4], f.data[5]])
}

fn current_for(f: f64) -> f64 {
    f * 0.02 / (2.09 * 0.85)
}

/// Every motor got 0x80 at exactly `t`.
fn assert_off_sent_at(r: &EmulatorRig, t: Duration) {
    let offs: Vec<u16> = received(r, CMD_MOTOR_OFF, t)
        .into_iter()
        .filter(|(at, _)| *at == t)
        .map(|(_, f)| f.id)
        .collect();
    for id in IDS {
        assert!(
            offs.contains(&(0x140 + u16::from(id))),
            "motor {id} got no 0x80 at {t:?}; got {offs:x?}"
        );
    }
}

#[test]
fn connects_then_arms_explicitly() {
    for p in Protocol::ALL {
        let mut r = rig_with(cfg(p));
        assert_eq!(r.snapshot().state, BridgeState::Disconnected);
        r.step();
        // Replies to the first cycle's 0x9C arrive in the second.
        assert_eq!(r.snapshot().state, BridgeState::Disconnected);
        r.step();
        let s = r.snapshot();
        assert_eq!(s.state, BridgeState::Connected, "{p}");
        assert!(s.protocol_confirmed);
        // Connected reads state but never commands current.
        r.set_forces([50.0; 3]);
        r.steps(50);
        assert_eq!(r.snapshot().state, BridgeState::Connected);
        assert!(received(&r, CMD_TORQUE, Duration::ZERO).is_empty());
        let now = r.now;
        r.bridge.arm(now).expect("arm");
        r.step();
        assert_eq!(r.snapshot().state, BridgeState::Armed);
        assert_eq!(received(&r, CMD_TORQUE, Duration::ZERO).len(), 3);
    }
}

/// Slider forces → frames → emulator → replies → motor state, numerically.
#[test]
fn end_to_end_forces_currents_and_feedback() {
    let forces = [20.0, 40.0, 60.0];
    for p in Protocol::ALL {
        let mut r = armed(p);
        // 3 s: the ramp (60 ms) plus ~30 time constants of the cable mode
        // (ζ·ωn ≈ 7 s⁻¹), so the residual transient is below 1e-9 N.
        for _ in 0..1500 {
            r.set_forces(forces);
            r.step();
        }
        let s = r.snapshot();
        assert_eq!(s.state, BridgeState::Armed);
        let req_lsb = p.request_amps_per_lsb();
        let rep_lsb = p.reply_amps_per_lsb();
        let n_per_a = 2.09 * 0.85 / 0.02;
        let last = r.now;
        let frames = received(&r, CMD_TORQUE, last);
        assert_eq!(frames.len(), 3);
        for (i, m) in s.motors.iter().enumerate() {
            let want_i = current_for(forces[i]);
            // I = F·r/(Kt·η): 20 N → 0.22516 A, 40 N → 0.45032 A, 60 N → 0.67548 A.
            assert!((m.commanded_force_n - forces[i]).abs() < 1e-9);
            assert!((m.commanded_current_a - want_i).abs() < 1e-12);
            // On the wire: the nearest LSB, exactly.
            let f = frames
                .iter()
                .find(|(_, f)| f.id == 0x141 + i as u16)
                .unwrap()
                .1;
            assert_eq!(f64::from(raw_iq(&f)), (want_i / req_lsb).round());
            // The emulator's cable tension: exact up to the request's
            // quantisation, half an LSB = ±0.71 N (V1.62) / ±0.44 N (V3.5).
            let tension = r.emu().motor(IDS[i]).unwrap().cable_tension_n();
            let tol = req_lsb / 2.0 * n_per_a + 1e-6;
            assert!(
                (tension - forces[i]).abs() <= tol,
                "{p} cable {i}: tension {tension} N, want {} ± {tol}",
                forces[i]
            );
            // The bridge's force from the measured current: request and
            // reply quantisation add, ±1.43 N (V1.62) / ±0.89 N (V3.5).
            let measured = m.measured_force_n.unwrap();
            let tol = (req_lsb + rep_lsb) / 2.0 * n_per_a + 1e-6;
            assert!(
                (measured - forces[i]).abs() <= tol,
                "{p} cable {i}: measured {measured} N, want {} ± {tol}",
                forces[i]
            );
            let fb = m.feedback.unwrap();
            assert!(fb.speed_rad_s.abs() < 0.5f64.to_radians());
            if p == Protocol::V3_5 {
                // Spool angle θ = F/(k·r) = F/40 rad; wire resolution 1°.
                let theta = tension / (2000.0 * 0.02);
                assert!((fb.position.as_rad() - theta).abs() <= 0.5f64.to_radians() + 1e-9);
            }
            assert_eq!(m.missed_replies, 0);
            assert!(m.online);
        }
    }
}

/// Slew 500 N/s at 2 ms per cycle = exactly 1 N per cycle, up and down.
#[test]
fn slew_limit_is_exact_per_cycle() {
    let mut r = rig_with(HardwareConfig {
        slew_limit_n_per_s: 500.0,
        ..cfg(Protocol::V1_62)
    });
    r.connect_and_arm().unwrap();
    let targets = [30.0, 10.0, 50.0];
    for k in 1..=60 {
        r.set_forces(targets);
        r.step();
        let s = r.snapshot();
        for (i, target) in targets.iter().enumerate() {
            let want = (k as f64).min(*target);
            let got = s.motors[i].commanded_force_n;
            assert!(
                (got - want).abs() < 1e-9,
                "cycle {k} cable {i}: {got} vs {want}"
            );
        }
    }
    for k in 1..=10 {
        r.set_forces([2.0; 3]);
        r.step();
        let got = r.snapshot().motors[2].commanded_force_n;
        assert!((got - (50.0 - k as f64)).abs() < 1e-9);
    }
}

/// Force clamps: negative, NaN and −∞ become the pretension; above the
/// limit (and +∞) become the limit. No frame ever carries a negative current
/// or one above the current limit.
#[test]
fn forces_are_clamped_and_never_negative() {
    for p in Protocol::ALL {
        let mut r = armed(p);
        for sp in [
            [-10.0, f64::NAN, 1000.0],
            [f64::NEG_INFINITY, 5.0, f64::INFINITY],
        ] {
            for _ in 0..200 {
                r.set_forces(sp);
                r.step();
            }
            let s = r.snapshot();
            for i in 0..3 {
                let want = if sp[i].is_nan() {
                    2.0
                } else {
                    sp[i].clamp(2.0, 100.0)
                };
                assert_eq!(s.motors[i].commanded_force_n, want, "{p} {sp:?} cable {i}");
                assert!((s.motors[i].commanded_current_a - current_for(want)).abs() < 1e-12);
            }
        }
        let max_raw = (5.0 / p.request_amps_per_lsb()).round();
        for (_, f) in received(&r, CMD_TORQUE, Duration::ZERO) {
            let raw = f64::from(raw_iq(&f));
            assert!(
                (0.0..=max_raw).contains(&raw),
                "raw iq {raw} out of [0, {max_raw}]"
            );
        }
    }
}

/// Watchdog 20 ms: setpoint at t0. Fresh while age ≤ 20 ms, pretension while
/// age ≤ 40 ms, then 0x80 to every motor in the cycle where age = 42 ms.
#[test]
fn watchdog_drops_to_pretension_then_turns_motors_off() {
    let mut r = armed(Protocol::V1_62);
    r.set_forces([50.0; 3]);
    let t0 = r.now;
    for _ in 0..10 {
        r.step();
    }
    assert_eq!(r.now - t0, 20 * MS);
    let s = r.snapshot();
    assert_eq!(s.watchdog, WatchdogStage::Fresh);
    assert_eq!(s.motors[0].target_force_n, 50.0);
    r.step(); // age 22 ms
    let s = r.snapshot();
    assert_eq!(s.watchdog, WatchdogStage::Pretension);
    assert_eq!(s.state, BridgeState::Armed);
    assert!(s.motors.iter().all(|m| m.target_force_n == 2.0));
    r.steps(9); // age 40 ms
    assert_eq!(r.snapshot().state, BridgeState::Armed);
    r.step(); // age 42 ms
    let s = r.snapshot();
    assert_eq!(s.watchdog, WatchdogStage::Tripped);
    assert_eq!(s.state, BridgeState::Connected);
    assert!(
        s.disarm_reason.as_deref().unwrap().contains("watchdog"),
        "{s:?}"
    );
    assert!(s.motors.iter().all(|m| m.commanded_current_a == 0.0));
    assert_off_sent_at(&r, r.now);
    let tripped = r.now;
    // Nothing commands current afterwards, even if the UI comes back.
    for _ in 0..50 {
        r.set_forces([50.0; 3]);
        r.step();
    }
    assert!(received(&r, CMD_TORQUE, tripped).is_empty());
    assert_eq!(r.snapshot().state, BridgeState::Connected);
    r.emu().advance_to(tripped + 200 * MS);
    for m in r.emu().motors() {
        assert_eq!(m.drive_state(), DriveState::Off);
        assert!(m.current_a().abs() < 1e-9);
    }
}

#[test]
fn watchdog_recovers_if_setpoints_resume_during_pretension() {
    let mut r = armed(Protocol::V3_5);
    r.set_forces([30.0; 3]);
    r.steps(15); // 30 ms stale
    assert_eq!(r.snapshot().watchdog, WatchdogStage::Pretension);
    r.set_forces([30.0; 3]);
    r.step();
    let s = r.snapshot();
    assert_eq!(s.watchdog, WatchdogStage::Fresh);
    assert_eq!(s.state, BridgeState::Armed);
    assert!(s.motors.iter().all(|m| m.target_force_n == 30.0));
}

#[test]
fn emergency_stop_is_immediate_and_latched_until_rearmed() {
    let mut r = armed(Protocol::V1_62);
    for _ in 0..100 {
        r.set_forces([40.0; 3]);
        r.step();
    }
    let t = r.now;
    r.bridge.emergency_stop();
    // Sent at once, not at the next cycle.
    assert_off_sent_at(&r, t);
    let s = r.snapshot();
    assert!(s.estop_latched);
    assert_eq!(s.state, BridgeState::Connected);
    assert_eq!(s.disarm_reason.as_deref(), Some("emergency stop"));
    for _ in 0..100 {
        r.set_forces([40.0; 3]);
        r.step();
        // 0x80 repeated every cycle while latched.
        assert_off_sent_at(&r, r.now);
    }
    assert!(received(&r, CMD_TORQUE, t + NS).is_empty());
    assert!(r.snapshot().estop_latched);
    for m in r.emu().motors() {
        assert_eq!(m.drive_state(), DriveState::Off);
    }
    // Explicit re-arm clears the latch; forces ramp from 0 again.
    let now = r.now;
    r.bridge.arm(now).unwrap();
    r.set_forces([40.0; 3]);
    r.step();
    let s = r.snapshot();
    assert!(!s.estop_latched);
    assert_eq!(s.state, BridgeState::Armed);
    assert!((s.motors[0].commanded_force_n - 2.0).abs() < 1e-9); // 1000 N/s × 2 ms
    assert_eq!(received(&r, CMD_TORQUE, r.now).len(), 3);
}

#[test]
fn user_disarm_sends_off() {
    let mut r = armed(Protocol::V3_5);
    r.steps(10);
    let t = r.now;
    r.bridge.disarm();
    assert_off_sent_at(&r, t);
    r.step();
    assert_eq!(r.snapshot().state, BridgeState::Connected);
    assert!(received(&r, CMD_TORQUE, t + NS).is_empty());
}

#[test]
fn arming_requires_every_motor() {
    let c = cfg(Protocol::V1_62);
    let mut r = EmulatorRig::new(c, Emulator::new(Protocol::V1_62, &[1, 2])).unwrap();
    r.steps(20);
    assert_eq!(r.snapshot().state, BridgeState::Disconnected);
    let now = r.now;
    assert_eq!(
        r.bridge.arm(now),
        Err(ArmError::NotConnected { missing: vec![3] })
    );
    assert!(r.snapshot().disarm_reason.unwrap().contains("[3]"));
    r.steps(20);
    assert!(received(&r, CMD_TORQUE, Duration::ZERO).is_empty());
}

#[test]
fn arming_refused_with_a_fault_bit_or_hot_motor() {
    let mut r = rig_with(cfg(Protocol::V3_5));
    r.emu().faults_mut(2).unwrap().error_bits.low_voltage = true;
    let e = r.connect_and_arm().unwrap_err();
    assert_eq!(
        e,
        ArmError::MotorFault {
            id: 2,
            errors: "low voltage".into()
        }
    );
    let mut r = rig_with(cfg(Protocol::V1_62));
    r.emu().motor_mut(3).unwrap().set_temperature_c(71.0);
    assert!(matches!(
        r.connect_and_arm(),
        Err(ArmError::OverTemperature {
            id: 3,
            temperature_c: 71,
            ..
        })
    ));
}

/// A reply lost now and then is tolerated; `max_missed_replies` in a row is not.
#[test]
fn dropped_replies_below_and_at_the_limit() {
    let mut r = armed(Protocol::V1_62);
    r.emu().faults_mut(2).unwrap().drop_next_replies = 4;
    for _ in 0..50 {
        r.set_forces([10.0; 3]);
        r.step();
    }
    assert_eq!(r.snapshot().state, BridgeState::Armed);

    r.emu().faults_mut(2).unwrap().drop_every_nth = Some(2);
    for _ in 0..500 {
        r.set_forces([10.0; 3]);
        r.step();
    }
    assert_eq!(r.snapshot().state, BridgeState::Armed);
    r.emu().faults_mut(2).unwrap().drop_every_nth = None;
    r.steps(10);

    r.emu().faults_mut(2).unwrap().drop_next_replies = 1000;
    let start = r.now;
    let tripped = r
        .run_until(100 * MS, |s| s.state != BridgeState::Armed)
        .expect("disarms");
    // Last reply arrives in the first cycle after `start` (answer to the
    // request sent at `start`); then 5 cycles without: disarm at +12 ms.
    assert_eq!(tripped - start, 12 * MS);
    let s = r.snapshot();
    assert_eq!(s.state, BridgeState::Disconnected);
    assert_eq!(
        s.disarm_reason.as_deref(),
        Some("motor 2 stopped answering (5 cycles without a reply)")
    );
    assert_off_sent_at(&r, tripped);
}

#[test]
fn late_replies_tolerated_until_they_count_as_lost() {
    let mut r = armed(Protocol::V3_5);
    // 3 ms late (> one cycle): feedback lags but keeps coming.
    r.emu().faults_mut(1).unwrap().extra_latency = 3 * MS;
    for _ in 0..500 {
        r.set_forces([20.0; 3]);
        r.step();
    }
    let s = r.snapshot();
    assert_eq!(s.state, BridgeState::Armed);
    let m = s.motors[0];
    assert!(m.missed_replies <= 1);
    assert!((m.measured_force_n.unwrap() - 20.0).abs() <= 0.89 + 1e-6);
    // 20 ms late: 5 cycles pass without a reply → lost.
    r.emu().faults_mut(1).unwrap().extra_latency = 20 * MS;
    r.hold_forces = Some([20.0; 3].to_vec());
    let start = r.now;
    let t = r
        .run_until(100 * MS, |s| s.state != BridgeState::Armed)
        .expect("disarms");
    // Replies already queued arrive for ~3 ms more, then 5 empty cycles.
    assert!(t - start <= 16 * MS, "took {:?}", t - start);
    assert!(
        r.snapshot()
            .disarm_reason
            .unwrap()
            .starts_with("motor 1 stopped answering")
    );
}

#[test]
fn wrong_reply_ids_are_counted_and_lose_the_motor() {
    let mut r = armed(Protocol::V1_62);
    r.emu().faults_mut(2).unwrap().reply_id_override = Some(0x1FF);
    let t = r
        .run_until(100 * MS, |s| s.state != BridgeState::Armed)
        .expect("disarms");
    let s = r.snapshot();
    assert!(s.unexpected_frames >= 5, "{}", s.unexpected_frames);
    assert!(
        s.disarm_reason
            .unwrap()
            .starts_with("motor 2 stopped answering")
    );
    assert_off_sent_at(&r, t);
    // After the protocol is confirmed, an ID of the other protocol is a stray
    // frame, not a protocol switch.
    let mut r = armed(Protocol::V1_62);
    r.emu().faults_mut(3).unwrap().reply_id_override = Some(0x243);
    r.run_until(100 * MS, |s| s.state != BridgeState::Armed)
        .expect("disarms");
    let s = r.snapshot();
    assert!(s.fatal_error.is_none());
    assert!(
        s.disarm_reason
            .unwrap()
            .starts_with("motor 3 stopped answering")
    );
}

/// Each error bit read by the 0x9A poll disarms within one poll round
/// (1/10 Hz = 100 ms) plus two cycles, with the bit named.
#[test]
fn error_bits_disarm_with_a_reason() {
    type SetBit = fn(&mut srcbot::hw::codec::MotorErrors);
    let cases: [(Protocol, &str, SetBit); 6] = [
        (Protocol::V1_62, "low voltage", |e| e.low_voltage = true),
        (Protocol::V1_62, "over-temperature", |e| {
            e.over_temperature = true
        }),
        (Protocol::V3_5, "stall", |e| e.stall = true),
        (Protocol::V3_5, "over-voltage", |e| e.over_voltage = true),
        (Protocol::V3_5, "over-current", |e| e.over_current = true),
        (Protocol::V3_5, "low voltage", |e| e.low_voltage = true),
    ];
    for (p, name, set) in cases {
        let mut r = armed(p);
        r.hold_forces = Some([10.0; 3].to_vec());
        r.steps(7);
        set(&mut r.emu().faults_mut(3).unwrap().error_bits);
        let start = r.now;
        let t = r
            .run_until(200 * MS, |s| s.state != BridgeState::Armed)
            .unwrap_or_else(|| panic!("{p} {name}: no disarm"));
        assert!(t - start <= 104 * MS, "{p} {name}: took {:?}", t - start);
        let s = r.snapshot();
        assert_eq!(s.disarm_reason.unwrap(), format!("motor 3 reports {name}"));
        assert_off_sent_at(&r, t);
    }
}

#[test]
fn over_temperature_reading_disarms() {
    let mut r = armed(Protocol::V3_5);
    r.steps(10);
    r.emu().motor_mut(1).unwrap().set_temperature_c(75.0);
    let start = r.now;
    let t = r
        .run_until(100 * MS, |s| s.state != BridgeState::Armed)
        .expect("disarms");
    // Read in the torque reply of the next cycle, acted on the one after.
    assert_eq!(t - start, 4 * MS);
    assert_eq!(
        r.snapshot().disarm_reason.unwrap(),
        "motor 1 over temperature: 75 °C > limit 70 °C"
    );
}

#[test]
fn silent_motor_disarms_and_every_motor_is_turned_off() {
    for p in Protocol::ALL {
        let mut r = armed(p);
        for _ in 0..200 {
            r.set_forces([30.0; 3]);
            r.step();
        }
        r.emu().faults_mut(3).unwrap().silent = true;
        let start = r.now;
        let t = r
            .run_until(100 * MS, |s| s.state != BridgeState::Armed)
            .expect("disarms");
        assert_eq!(t - start, 12 * MS);
        assert_eq!(r.snapshot().state, BridgeState::Disconnected);
        assert_off_sent_at(&r, t);
        r.steps(100);
        assert!(received(&r, CMD_TORQUE, t).is_empty());
        for m in r.emu().motors() {
            assert_eq!(m.drive_state(), DriveState::Off, "{p} motor {}", m.id());
            assert!(m.current_a().abs() < 1e-6);
        }
        let now = r.now;
        assert_eq!(
            r.bridge.arm(now),
            Err(ArmError::NotConnected { missing: vec![3] })
        );
    }
}

#[test]
fn protocol_mismatch_is_detected_from_the_first_reply() {
    for (configured, actual) in [
        (Protocol::V1_62, Protocol::V3_5),
        (Protocol::V3_5, Protocol::V1_62),
    ] {
        let mut r = EmulatorRig::new(cfg(configured), Emulator::new(actual, &IDS)).unwrap();
        r.steps(2);
        let s = r.snapshot();
        assert_eq!(s.state, BridgeState::Disconnected);
        let err = s.fatal_error.expect("fatal error");
        assert!(err.contains("protocol mismatch"), "{err}");
        assert!(err.contains(&format!("configured {configured}")), "{err}");
        assert!(err.contains(actual.config_name()), "{err}");
        let now = r.now;
        assert!(matches!(
            r.bridge.arm(now),
            Err(ArmError::ProtocolMismatch(_))
        ));
        r.steps(100);
        assert!(received(&r, CMD_TORQUE, Duration::ZERO).is_empty());
        assert_eq!(r.snapshot().state, BridgeState::Disconnected);
        // One 0x80 per motor when detected, then silence: the bridge must not
        // answer every mismatched echo with more frames.
        assert_eq!(received(&r, CMD_MOTOR_OFF, Duration::ZERO).len(), 3);
        let after = r.now;
        r.steps(10);
        assert!(r.emu().received().all(|(t, _)| *t <= after));
    }
}

#[test]
fn drop_sends_off_to_every_motor() {
    let mut r = armed(Protocol::V1_62);
    for _ in 0..100 {
        r.set_forces([30.0; 3]);
        r.step();
    }
    let EmulatorRig {
        emu, bridge, now, ..
    } = r;
    drop(bridge);
    let e = emu.lock().unwrap();
    let last: Vec<Frame> = e.received().map(|(_, f)| *f).collect();
    let tail = &last[last.len() - 3..];
    for (f, id) in tail.iter().zip(IDS) {
        assert_eq!(f.id, 0x140 + u16::from(id));
        assert_eq!(f.command(), CMD_MOTOR_OFF);
    }
    for m in e.motors() {
        assert_eq!(m.drive_state(), DriveState::Off);
    }
    assert!(e.now() == now);
}

#[test]
fn panic_while_armed_sends_off_during_unwinding() {
    let r = armed(Protocol::V3_5);
    let emu = r.emu.clone();
    let result = catch_unwind(AssertUnwindSafe(move || {
        let mut r = r;
        r.set_forces([30.0; 3]);
        r.steps(10);
        panic!("simulated bug in the bridge thread");
    }));
    assert!(result.is_err());
    let e = emu.lock().unwrap_or_else(|p| p.into_inner());
    for m in e.motors() {
        assert_eq!(m.drive_state(), DriveState::Off);
    }
    let offs = e
        .received()
        .filter(|(_, f)| f.command() == CMD_MOTOR_OFF)
        .count();
    assert_eq!(offs, 3);
}

/// V3.5: arming sets 0xB3 to `comm_timeout_ms`; if the host then dies the
/// motors cut output by themselves. V1.62 has no such timeout: a dead host
/// leaves the last current on (why the host-side watchdog and Drop matter).
#[test]
fn comm_loss_timeout_on_v3_5_only() {
    let mut r = armed(Protocol::V3_5);
    let b3 = received(&r, CMD_COMM_TIMEOUT, Duration::ZERO);
    assert_eq!(b3.len(), 3);
    for (_, f) in &b3 {
        assert_eq!(
            u32::from_le_bytes([f.data[4], f.data[5], f.data[6], f.data[7]]),
            20
        );
    }
    for _ in 0..100 {
        r.set_forces([30.0; 3]);
        r.step();
    }
    assert!(r.emu().motors().iter().all(|m| m.comm_timeout_ms() == 20));
    // The host stops cycling (crash without unwinding).
    let t = r.now;
    r.emu().advance_to(t + 20 * MS);
    assert!(
        r.emu()
            .motors()
            .iter()
            .all(|m| m.drive_state() == DriveState::Running)
    );
    r.emu().advance_to(t + 21 * MS);
    for m in r.emu().motors() {
        assert_eq!(m.drive_state(), DriveState::CommLost);
    }
    r.emu().advance_to(t + 30 * MS);
    assert!(r.emu().motors().iter().all(|m| m.current_a().abs() < 1e-6));
    std::mem::forget(r); // no Drop: the host "died"

    let mut r = armed(Protocol::V1_62);
    assert!(received(&r, CMD_COMM_TIMEOUT, Duration::ZERO).is_empty());
    for _ in 0..100 {
        r.set_forces([30.0; 3]);
        r.step();
    }
    let t = r.now;
    r.emu().advance_to(t + Duration::from_secs(1));
    for m in r.emu().motors() {
        assert_eq!(m.drive_state(), DriveState::Running);
        assert!((m.current_a() - current_for(30.0)).abs() < 0.016);
    }
}

/// 0x9A round-robin at 10 Hz per motor: one poll every 1/30 s; in a second,
/// 30 polls, 10 per motor (±1 for the window edges).
#[test]
fn status_poll_rate_and_bus_load() {
    let mut r = armed(Protocol::V1_62);
    let t0 = r.now;
    for _ in 0..500 {
        r.set_forces([10.0; 3]);
        r.step();
    }
    let polls = received(&r, CMD_READ_STATUS_1, t0 + MS);
    assert!((29..=31).contains(&polls.len()), "{}", polls.len());
    for id in IDS {
        let n = polls
            .iter()
            .filter(|(_, f)| f.id == 0x140 + u16::from(id))
            .count();
        assert!((9..=11).contains(&n), "motor {id}: {n} polls");
    }
    let torque = received(&r, CMD_TORQUE, t0 + MS).len();
    assert_eq!(torque, 1500); // 3 motors × 500 cycles
}

#[test]
fn snapshot_reports_feedback_age_and_counts() {
    let mut r = armed(Protocol::V1_62);
    r.steps(10);
    let s = r.snapshot();
    assert_eq!(s.time, r.now);
    for m in s.motors {
        // Replies arrive 0.2 ms after the request and are read at the next
        // cycle: the newest one is read at `now`.
        assert_eq!(m.last_reply_age, Some(Duration::ZERO));
        assert!(m.status.is_some());
    }
    assert_eq!(s.unexpected_frames, 0);
    assert_eq!(s.bus_errors, 0);
    assert!(s.cycles >= 12);
}
