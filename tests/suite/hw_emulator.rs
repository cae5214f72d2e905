//! The emulator's motor model and command semantics, frame by frame.

use std::time::Duration;

use srcbot::hw::codec::{Frame, Protocol, Reply, Request, decode_reply, encode_request};
use srcbot::hw::emulator::{DriveState, Emulator, MotorModel};

const MS: Duration = Duration::from_millis(1);

fn send(e: &mut Emulator, id: u8, req: Request) {
    let f = encode_request(e.protocol(), id, req).unwrap();
    e.receive(f);
}

fn replies(e: &mut Emulator) -> Vec<Frame> {
    let t = e.now() + e.latency() + Duration::from_millis(100);
    e.advance_to(t);
    std::iter::from_fn(|| e.pop_due_reply()).collect()
}

/// First-order current lag, τ = 0.5 ms: after τ the current is 1 − e⁻¹ of
/// the step. Each sub-step applies the exact exponential, so the only error
/// is the float rounding (tolerance 1e-12 A).
#[test]
fn current_follows_command_with_first_order_lag() {
    let mut e = Emulator::new(Protocol::V3_5, &[1]);
    send(&mut e, 1, Request::Torque { current_a: 1.0 });
    e.advance_to(Duration::from_micros(500));
    let i = e.motor(1).unwrap().current_a();
    let want = 1.0 - (-1.0f64).exp();
    assert!((i - want).abs() < 1e-12, "{i} vs {want}");
}

/// Static equilibrium against the cable spring: T = Kt·η·I/r = 88.825 N at
/// 1 A, angle θ = T/(k·r) = 2.2206 rad. After 5 s (35 time constants of
/// the damped cable mode) the residual is below 1e-6.
#[test]
fn cable_tension_settles_to_kt_eta_i_over_r() {
    let mut e = Emulator::new(Protocol::V3_5, &[1]);
    send(&mut e, 1, Request::Torque { current_a: 1.0 });
    e.advance_to(Duration::from_secs(5));
    let m = e.motor(1).unwrap();
    let want = 2.09 * 0.85 * 1.0 / 0.02;
    assert!(
        (m.cable_tension_n() - want).abs() < 1e-6,
        "{}",
        m.cable_tension_n()
    );
    assert!((m.angle_rad() - want / (2000.0 * 0.02)).abs() < 1e-6);
    assert!(m.speed_rad_s().abs() < 1e-6);
    // A negative current unwinds: the cable goes slack (no push).
    let mut e = Emulator::new(Protocol::V3_5, &[1]);
    send(&mut e, 1, Request::Torque { current_a: -0.5 });
    e.advance_to(Duration::from_secs(1));
    let m = e.motor(1).unwrap();
    assert_eq!(m.cable_tension_n(), 0.0);
    assert!(m.angle_rad() < 0.0);
}

/// Heating with I²: ΔT(t) = I²·R·R_th·(1 − e^(−t/(R_th·C))). At 10 A,
/// R = 0.3 Ω, R_th = 2 K/W, C = 300 J/K, t = 60 s: 60·(1 − e^−0.1) =
/// 5.7097 K. Forward Euler at 50 µs over a 600 s time constant: error
/// ~1e-6 K; tolerance 1e-3 K.
#[test]
fn temperature_rises_with_i_squared() {
    let mut e = Emulator::new(Protocol::V1_62, &[1]);
    send(&mut e, 1, Request::Torque { current_a: 10.0 });
    e.advance_to(Duration::from_secs(60));
    let dt = e.motor(1).unwrap().temperature_c() - 25.0;
    let want = 10.0f64.powi(2) * 0.3 * 2.0 * (1.0 - (-60.0f64 / 600.0).exp());
    // The current reaches 10 A within a few ms; the lag costs < 1e-4 K.
    assert!((dt - want).abs() < 1e-3, "{dt} vs {want}");
}

#[test]
fn off_stop_run_semantics() {
    // V1.62: 0x81 stops until 0x88; torque commands while stopped do not run.
    let mut e = Emulator::new(Protocol::V1_62, &[1]);
    send(&mut e, 1, Request::Torque { current_a: 2.0 });
    assert_eq!(e.motor(1).unwrap().drive_state(), DriveState::Running);
    send(&mut e, 1, Request::MotorStop);
    send(&mut e, 1, Request::Torque { current_a: 2.0 });
    e.advance_to(10 * MS);
    assert_eq!(e.motor(1).unwrap().drive_state(), DriveState::Stopped);
    assert!(e.motor(1).unwrap().current_a().abs() < 1e-6);
    send(&mut e, 1, Request::MotorRun);
    e.advance_to(20 * MS);
    assert!((e.motor(1).unwrap().current_a() - 2.0).abs() < 1e-6);
    send(&mut e, 1, Request::MotorOff);
    assert_eq!(e.motor(1).unwrap().drive_state(), DriveState::Off);
    assert_eq!(e.motor(1).unwrap().command_a(), 0.0);
    let r = replies(&mut e);
    let cmds: Vec<u8> = r.iter().map(|f| f.command()).collect();
    assert_eq!(cmds, [0xA1, 0x81, 0xA1, 0x88, 0x80]);
    // V3.5: no 0x88; the next 0xA1 resumes after a stop.
    let mut e = Emulator::new(Protocol::V3_5, &[1]);
    send(&mut e, 1, Request::MotorStop);
    send(&mut e, 1, Request::Torque { current_a: 1.0 });
    assert_eq!(e.motor(1).unwrap().drive_state(), DriveState::Running);
    e.receive(Frame::parse("141#8800000000000000").unwrap());
    assert_eq!(e.ignored_frames(), 1);
}

#[test]
fn comm_loss_timeout_cuts_output_until_next_torque_command() {
    let mut e = Emulator::new(Protocol::V3_5, &[2]);
    send(&mut e, 2, Request::SetCommTimeout { timeout_ms: 10 });
    send(&mut e, 2, Request::Torque { current_a: 1.0 });
    e.advance_to(10 * MS);
    assert_eq!(e.motor(2).unwrap().drive_state(), DriveState::Running);
    e.advance_to(10 * MS + Duration::from_micros(50));
    assert_eq!(e.motor(2).unwrap().drive_state(), DriveState::CommLost);
    e.advance_to(20 * MS);
    assert!(e.motor(2).unwrap().current_a().abs() < 1e-6);
    send(&mut e, 2, Request::Torque { current_a: 1.0 });
    assert_eq!(e.motor(2).unwrap().drive_state(), DriveState::Running);
    // 0 turns it off.
    send(&mut e, 2, Request::SetCommTimeout { timeout_ms: 0 });
    e.advance_to(Duration::from_secs(1));
    assert_eq!(e.motor(2).unwrap().drive_state(), DriveState::Running);
    // V1.62 motors do not know 0xB3 and do not answer it.
    let mut e = Emulator::new(Protocol::V1_62, &[1]);
    e.receive(Frame::parse("141#B30000000A000000").unwrap());
    assert!(replies(&mut e).is_empty());
    assert_eq!(e.motor(1).unwrap().comm_timeout_ms(), 0);
}

#[test]
fn motor_trips_on_its_own_over_temperature() {
    let mut e = Emulator::new(Protocol::V3_5, &[1]);
    send(&mut e, 1, Request::Torque { current_a: 1.0 });
    e.advance_to(10 * MS);
    e.motor_mut(1).unwrap().set_temperature_c(90.0);
    e.advance_to(20 * MS);
    assert!(e.motor(1).unwrap().current_a().abs() < 1e-6);
    replies(&mut e);
    send(&mut e, 1, Request::ReadStatus1);
    let r = replies(&mut e);
    let (_, Reply::Status1(s)) = decode_reply(Protocol::V3_5, &r[0]).unwrap() else {
        panic!("status 1 expected")
    };
    assert!(s.errors.over_temperature);
    assert_eq!(s.temperature_c, 90);
    assert!((s.voltage_v - 48.0).abs() < 1e-9);
}

#[test]
fn fault_injection_shapes_replies() {
    let mut e = Emulator::new(Protocol::V1_62, &[1, 2]);
    // Dropped replies.
    e.faults_mut(1).unwrap().drop_next_replies = 2;
    for _ in 0..3 {
        send(&mut e, 1, Request::ReadStatus2);
    }
    assert_eq!(replies(&mut e).len(), 1);
    e.faults_mut(1).unwrap().drop_every_nth = Some(3);
    for _ in 0..9 {
        send(&mut e, 1, Request::ReadStatus2);
    }
    assert_eq!(replies(&mut e).len(), 6);
    e.faults_mut(1).unwrap().drop_every_nth = None;
    // Late replies come in order of their due time.
    e.faults_mut(1).unwrap().extra_latency = 5 * MS;
    send(&mut e, 1, Request::ReadStatus2);
    send(&mut e, 2, Request::ReadStatus2);
    let t0 = e.now();
    e.advance_to(t0 + MS);
    assert_eq!(e.pop_due_reply().map(|f| f.id), Some(0x142));
    assert_eq!(e.pop_due_reply(), None);
    assert_eq!(e.next_reply_due(), Some(t0 + 5 * MS + e.latency()));
    e.advance_to(t0 + 6 * MS);
    assert_eq!(e.pop_due_reply().map(|f| f.id), Some(0x141));
    e.faults_mut(1).unwrap().extra_latency = Duration::ZERO;
    // Wrong reply ID.
    e.faults_mut(2).unwrap().reply_id_override = Some(0x7FF);
    send(&mut e, 2, Request::ReadStatus2);
    assert_eq!(replies(&mut e)[0].id, 0x7FF);
    // Silent motor still obeys.
    e.faults_mut(2).unwrap().silent = true;
    send(&mut e, 2, Request::Torque { current_a: 1.0 });
    assert!(replies(&mut e).is_empty());
    assert_eq!(e.motor(2).unwrap().drive_state(), DriveState::Running);
    // Error bits show in status 1.
    e.faults_mut(1).unwrap().error_bits.low_voltage = true;
    send(&mut e, 1, Request::ReadStatus1);
    let r = replies(&mut e);
    assert_eq!(r[0].data[7], 0x01);
}

#[test]
fn v1_62_reports_the_rotor_encoder() {
    // Output angle θ → rotor angle 9θ → 14-bit count of the rotor's turn.
    let model = MotorModel::default();
    let mut e = Emulator::with_model(Protocol::V1_62, &[1], model);
    send(&mut e, 1, Request::Torque { current_a: 0.1 });
    e.advance_to(Duration::from_secs(3));
    let theta = e.motor(1).unwrap().angle_rad();
    replies(&mut e);
    send(&mut e, 1, Request::ReadStatus2);
    let r = replies(&mut e);
    let fb = *decode_reply(Protocol::V1_62, &r[0])
        .unwrap()
        .1
        .feedback()
        .unwrap();
    let turns = theta * 9.0 / std::f64::consts::TAU;
    let want = (turns.fract() * 16384.0).floor() as u16;
    assert_eq!(
        fb.position,
        srcbot::hw::codec::Position::Encoder { counts: want }
    );
}
