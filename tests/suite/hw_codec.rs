//! Codec tests: every golden frame of `hardware.md`, both directions, both
//! protocols, plus the typed errors.

use srcbot::hw::codec::{
    DecodeError, EncodeError, Feedback, Frame, FrameParseError, MotorErrors, Position, Protocol,
    Reply, Request, Status1, decode_reply, decode_request, encode_reply, encode_request,
};

fn f(s: &str) -> Frame {
    Frame::parse(s).expect("golden frame parses")
}

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} ± {tol}"
    );
}

// ---- V3.5 golden vectors from the V3.5 document's worked examples ----

#[test]
fn v3_5_torque_request_plus_1a() {
    let golden = f("141#A100000064000000");
    let enc = encode_request(Protocol::V3_5, 1, Request::Torque { current_a: 1.0 }).unwrap();
    assert_eq!(enc, golden);
    assert_eq!(enc.to_string(), "141#A100000064000000");
    let (id, req) = decode_request(Protocol::V3_5, &golden).unwrap();
    assert_eq!(id, 1);
    assert_eq!(req, Request::Torque { current_a: 1.0 });
}

#[test]
fn v3_5_torque_request_minus_1a() {
    let golden = f("141#A10000009CFF0000");
    let enc = encode_request(Protocol::V3_5, 1, Request::Torque { current_a: -1.0 }).unwrap();
    assert_eq!(enc, golden);
    let (_, req) = decode_request(Protocol::V3_5, &golden).unwrap();
    assert_eq!(req, Request::Torque { current_a: -1.0 });
}

fn golden_feedback(sign: f64) -> Feedback {
    Feedback {
        temperature_c: 50,
        current_a: sign * 1.0,
        speed_rad_s: sign * 500f64.to_radians(),
        position: Position::OutputAngle {
            rad: sign * 45f64.to_radians(),
        },
    }
}

#[test]
fn v3_5_torque_reply_plus() {
    let golden = f("241#A1326400F4012D00");
    let (id, reply) = decode_reply(Protocol::V3_5, &golden).unwrap();
    assert_eq!(id, 1);
    let Reply::Torque(fb) = reply else {
        panic!("expected a torque reply, got {reply:?}")
    };
    assert_eq!(fb.temperature_c, 50);
    assert_close(fb.current_a, 1.00, 1e-12, "current A");
    assert_close(fb.speed_rad_s.to_degrees(), 500.0, 1e-9, "speed dps");
    assert_close(fb.position.as_rad().to_degrees(), 45.0, 1e-9, "angle deg");
    let enc = encode_reply(Protocol::V3_5, 1, &Reply::Torque(golden_feedback(1.0))).unwrap();
    assert_eq!(enc, golden);
}

#[test]
fn v3_5_torque_reply_minus() {
    let golden = f("241#A1329CFF0CFED3FF");
    let (_, reply) = decode_reply(Protocol::V3_5, &golden).unwrap();
    let fb = *reply.feedback().expect("feedback");
    assert_eq!(fb.temperature_c, 50);
    assert_close(fb.current_a, -1.00, 1e-12, "current A");
    assert_close(fb.speed_rad_s.to_degrees(), -500.0, 1e-9, "speed dps");
    assert_close(fb.position.as_rad().to_degrees(), -45.0, 1e-9, "angle deg");
    let enc = encode_reply(Protocol::V3_5, 1, &Reply::Torque(golden_feedback(-1.0))).unwrap();
    assert_eq!(enc, golden);
}

#[test]
fn v3_5_status1_low_voltage() {
    let golden = f("241#9A320001E5010400");
    let (id, reply) = decode_reply(Protocol::V3_5, &golden).unwrap();
    assert_eq!(id, 1);
    let Reply::Status1(s) = reply else {
        panic!("expected status 1, got {reply:?}")
    };
    assert_eq!(s.temperature_c, 50);
    assert_eq!(s.brake_released, Some(true));
    assert_close(s.voltage_v, 48.5, 1e-9, "voltage V");
    assert_eq!(s.errors.to_v3_5(), 0x0004);
    assert!(s.errors.low_voltage && s.errors.any());
    assert_eq!(s.errors.describe(), "low voltage");
    let enc = encode_reply(Protocol::V3_5, 1, &Reply::Status1(s)).unwrap();
    assert_eq!(enc, golden);
}

#[test]
fn v3_5_status2_uses_torque_layout() {
    let golden = f("241#9C326400F4012D00");
    let (_, reply) = decode_reply(Protocol::V3_5, &golden).unwrap();
    assert!(matches!(reply, Reply::Status2(_)));
    let enc = encode_reply(Protocol::V3_5, 1, &Reply::Status2(golden_feedback(1.0))).unwrap();
    assert_eq!(enc, golden);
    assert_eq!(
        encode_request(Protocol::V3_5, 1, Request::ReadStatus2).unwrap(),
        f("141#9C00000000000000")
    );
}

#[test]
fn v3_5_comm_timeout_both_directions() {
    let req = f("143#B300000014000000");
    assert_eq!(
        encode_request(
            Protocol::V3_5,
            3,
            Request::SetCommTimeout { timeout_ms: 20 }
        )
        .unwrap(),
        req
    );
    assert_eq!(
        decode_request(Protocol::V3_5, &req).unwrap(),
        (3, Request::SetCommTimeout { timeout_ms: 20 })
    );
    let reply = f("243#B300000014000000");
    assert_eq!(
        decode_reply(Protocol::V3_5, &reply).unwrap(),
        (3, Reply::CommTimeout { timeout_ms: 20 })
    );
    assert_eq!(
        encode_reply(Protocol::V3_5, 3, &Reply::CommTimeout { timeout_ms: 20 }).unwrap(),
        reply
    );
}

#[test]
fn v3_5_error_word_all_bits() {
    for (bits, name) in [
        (0x0002u16, "stall"),
        (0x0004, "low voltage"),
        (0x0008, "over-voltage"),
        (0x0010, "over-current"),
        (0x1000, "over-temperature"),
    ] {
        let e = MotorErrors::from_v3_5(bits);
        assert_eq!(e.describe(), name);
        assert_eq!(e.to_v3_5(), bits);
    }
    let unknown = MotorErrors::from_v3_5(0x0100);
    assert!(unknown.any(), "unknown bits count as a fault");
    assert_eq!(unknown.to_v3_5(), 0x0100);
}

// ---- V1.62: vectors built from the protocol table (no worked examples) ----

#[test]
fn v1_62_torque_request_scaling() {
    // 16 A = 1000 LSB (±2000 = ±32 A) = 0x03E8.
    let golden = f("141#A1000000E8030000");
    assert_eq!(
        encode_request(Protocol::V1_62, 1, Request::Torque { current_a: 16.0 }).unwrap(),
        golden
    );
    assert_eq!(
        decode_request(Protocol::V1_62, &golden).unwrap(),
        (1, Request::Torque { current_a: 16.0 })
    );
    // -32 A = -2000 = 0xF830: the full scale is encodable.
    let full = f("142#A100000030F80000");
    assert_eq!(
        encode_request(Protocol::V1_62, 2, Request::Torque { current_a: -32.0 }).unwrap(),
        full
    );
    // 1 A = 62.5 LSB rounds to 63 (0.016 A/LSB).
    let one = encode_request(Protocol::V1_62, 1, Request::Torque { current_a: 1.0 }).unwrap();
    assert_eq!(i16::from_le_bytes([one.data[4], one.data[5]]), 63);
}

#[test]
fn v1_62_torque_reply_scaling() {
    // 50 °C; iq 1024 = 16.5 A (±2048 = ±33 A); 500 dps; encoder 8192.
    let golden = f("141#A1320004F4010020");
    let (id, reply) = decode_reply(Protocol::V1_62, &golden).unwrap();
    assert_eq!(id, 1);
    let fb = *reply.feedback().unwrap();
    assert_eq!(fb.temperature_c, 50);
    assert_close(fb.current_a, 16.5, 1e-12, "current A");
    assert_close(fb.speed_rad_s.to_degrees(), 500.0, 1e-9, "speed dps");
    assert_eq!(fb.position, Position::Encoder { counts: 8192 });
    assert_close(
        fb.position.as_rad(),
        std::f64::consts::PI,
        1e-12,
        "half a turn",
    );
    assert_eq!(encode_reply(Protocol::V1_62, 1, &reply).unwrap(), golden);
    // The reply ID equals the request ID on V1.62.
    assert_eq!(Protocol::V1_62.reply_id(1), Protocol::V1_62.request_id(1));
}

#[test]
fn v1_62_status1_error_bits() {
    // D1 50 °C, D3-4 485 = 48.5 V, D7 bit0 low voltage.
    let low = f("141#9A3200E501000001");
    let (_, reply) = decode_reply(Protocol::V1_62, &low).unwrap();
    let Reply::Status1(s) = reply else {
        panic!("expected status 1")
    };
    assert_eq!(s.temperature_c, 50);
    assert_close(s.voltage_v, 48.5, 1e-9, "voltage V");
    assert_eq!(s.brake_released, None);
    assert!(s.errors.low_voltage && !s.errors.over_temperature);
    assert_eq!(encode_reply(Protocol::V1_62, 1, &reply).unwrap(), low);
    // bit3 over-temperature.
    let hot = f("141#9A3200E501000008");
    let (_, reply) = decode_reply(Protocol::V1_62, &hot).unwrap();
    let Reply::Status1(s) = reply else {
        panic!("expected status 1")
    };
    assert!(s.errors.over_temperature && !s.errors.low_voltage);
    assert_eq!(s.errors.describe(), "over-temperature");
    assert_eq!(encode_reply(Protocol::V1_62, 1, &reply).unwrap(), hot);
}

#[test]
fn off_stop_run_echo_both_protocols() {
    for (req, reply, byte) in [
        (Request::MotorOff, Reply::MotorOff, 0x80u8),
        (Request::MotorStop, Reply::MotorStop, 0x81),
    ] {
        for p in Protocol::ALL {
            let fr = encode_request(p, 5, req).unwrap();
            assert_eq!(fr.id, 0x145);
            assert_eq!(fr.data, [byte, 0, 0, 0, 0, 0, 0, 0]);
            let rep = encode_reply(p, 5, &reply).unwrap();
            assert_eq!(rep.id, p.reply_id(5));
            assert_eq!(decode_reply(p, &rep).unwrap(), (5, reply));
        }
    }
    let run = encode_request(Protocol::V1_62, 1, Request::MotorRun).unwrap();
    assert_eq!(run, f("141#8800000000000000"));
    assert_eq!(
        decode_reply(Protocol::V1_62, &run).unwrap(),
        (1, Reply::MotorRun)
    );
}

// ---- errors ----

#[test]
fn protocol_specific_commands_are_refused() {
    assert!(matches!(
        encode_request(Protocol::V3_5, 1, Request::MotorRun),
        Err(EncodeError::Unsupported { command: 0x88, .. })
    ));
    assert!(matches!(
        encode_request(
            Protocol::V1_62,
            1,
            Request::SetCommTimeout { timeout_ms: 10 }
        ),
        Err(EncodeError::Unsupported { command: 0xB3, .. })
    ));
    assert!(matches!(
        decode_request(Protocol::V3_5, &f("141#8800000000000000")),
        Err(DecodeError::Unsupported { command: 0x88, .. })
    ));
    assert!(matches!(
        decode_reply(Protocol::V1_62, &f("141#B300000014000000")),
        Err(DecodeError::Unsupported { command: 0xB3, .. })
    ));
}

#[test]
fn out_of_range_currents_and_ids_are_typed_errors() {
    for bad in [32.5, -40.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            encode_request(Protocol::V1_62, 1, Request::Torque { current_a: bad }),
            Err(EncodeError::CurrentOutOfRange { .. })
        ));
    }
    assert!(matches!(
        encode_request(Protocol::V3_5, 1, Request::Torque { current_a: 400.0 }),
        Err(EncodeError::CurrentOutOfRange { .. })
    ));
    for id in [0u8, 33, 255] {
        assert_eq!(
            encode_request(Protocol::V1_62, id, Request::MotorOff),
            Err(EncodeError::BadMotorId(id))
        );
    }
}

#[test]
fn reply_id_of_the_other_protocol_is_a_mismatch() {
    let e = decode_reply(Protocol::V1_62, &f("241#A1326400F4012D00")).unwrap_err();
    assert_eq!(
        e,
        DecodeError::ProtocolMismatch {
            id: 0x241,
            motor_id: 1,
            configured: Protocol::V1_62,
            seen: Protocol::V3_5
        }
    );
    let msg = e.to_string();
    assert!(msg.contains("v3_5") && msg.contains("0x241"), "{msg}");
    let e = decode_reply(Protocol::V3_5, &f("141#A1326400F4012D00")).unwrap_err();
    assert!(matches!(
        e,
        DecodeError::ProtocolMismatch {
            seen: Protocol::V1_62,
            ..
        }
    ));
    assert!(matches!(
        decode_reply(Protocol::V3_5, &f("300#A1326400F4012D00")),
        Err(DecodeError::NotAReply { id: 0x300, .. })
    ));
    assert!(matches!(
        decode_reply(Protocol::V3_5, &f("241#5500000000000000")),
        Err(DecodeError::UnknownCommand { command: 0x55, .. })
    ));
    assert!(matches!(
        decode_request(Protocol::V3_5, &f("241#A100000000000000")),
        Err(DecodeError::NotARequest { id: 0x241 })
    ));
}

#[test]
fn frame_text_parse_errors() {
    assert!(matches!(
        Frame::parse("141A100000064000000"),
        Err(FrameParseError::MissingHash(_))
    ));
    assert!(matches!(
        Frame::parse("14G#A100000064000000"),
        Err(FrameParseError::BadId(_))
    ));
    assert!(matches!(
        Frame::parse("1410#A100000064000000"),
        Err(FrameParseError::BadId(_))
    ));
    assert!(matches!(
        Frame::parse("800#A100000064000000"),
        Err(FrameParseError::IdOutOfRange(0x800))
    ));
    assert!(matches!(
        Frame::parse("141#A1000000640000"),
        Err(FrameParseError::WrongLength(14))
    ));
    assert!(matches!(
        Frame::parse("141#A10000006400000Z"),
        Err(FrameParseError::BadHex(_))
    ));
    assert!(matches!(
        Frame::parse("141#A1000000640000é0"),
        Err(FrameParseError::BadHex(_))
    ));
    // Lower case and surrounding blanks are fine; display is canonical.
    assert_eq!(
        Frame::parse(" 141#a100000064000000\n").unwrap().to_string(),
        "141#A100000064000000"
    );
}

/// Every ID and command byte with several payloads decodes to Ok or a typed
/// error, never a panic.
#[test]
fn decoding_arbitrary_frames_never_panics() {
    let payloads = [[0u8; 7], [0xFF; 7], [0x80, 0, 0x7F, 0xFF, 0x00, 0x80, 0x01]];
    let mut ok = 0usize;
    for id in 0..=0x7FFu16 {
        for cmd in 0..=255u8 {
            for p in &payloads {
                let mut data = [0u8; 8];
                data[0] = cmd;
                data[1..].copy_from_slice(p);
                let fr = Frame::new(id, data);
                for proto in Protocol::ALL {
                    ok += usize::from(decode_reply(proto, &fr).is_ok());
                    ok += usize::from(decode_request(proto, &fr).is_ok());
                }
            }
        }
    }
    // Per protocol: 32 IDs × (5 common + 1 protocol-specific command) × 3
    // payloads × 2 (as reply and as request); two protocols.
    assert_eq!(ok, 2 * 32 * 6 * 3 * 2);
}

#[test]
fn feedback_round_trips_within_one_lsb() {
    for p in Protocol::ALL {
        for &i in &[-20.0, -1.234, 0.0, 0.5, 7.77, 30.0] {
            let fb = Feedback {
                temperature_c: -5,
                current_a: i,
                speed_rad_s: 3.3,
                position: match p {
                    Protocol::V1_62 => Position::Encoder { counts: 16383 },
                    Protocol::V3_5 => Position::OutputAngle { rad: -2.0 },
                },
            };
            let fr = encode_reply(p, 32, &Reply::Torque(fb)).unwrap();
            assert_eq!(fr.id, p.reply_id(32));
            let (_, back) = decode_reply(p, &fr).unwrap();
            let back = back.feedback().copied().unwrap();
            assert_eq!(back.temperature_c, -5);
            assert_close(back.current_a, i, p.reply_amps_per_lsb() / 2.0, "current");
            assert_close(back.speed_rad_s, 3.3, 0.5f64.to_radians(), "speed");
            match (fb.position, back.position) {
                (Position::Encoder { counts: a }, Position::Encoder { counts: b }) => {
                    assert_eq!(a, b)
                }
                (Position::OutputAngle { rad: a }, Position::OutputAngle { rad: b }) => {
                    assert_close(b, a, 0.5f64.to_radians(), "angle")
                }
                other => panic!("position kind changed: {other:?}"),
            }
        }
    }
    // Status 1 on both protocols.
    let s = Status1 {
        temperature_c: 31,
        voltage_v: 24.3,
        brake_released: None,
        errors: MotorErrors::NONE,
    };
    let fr = encode_reply(Protocol::V1_62, 2, &Reply::Status1(s)).unwrap();
    assert_eq!(
        decode_reply(Protocol::V1_62, &fr).unwrap(),
        (
            2,
            Reply::Status1(Status1 {
                voltage_v: 24.3,
                ..s
            })
        )
    );
}

#[test]
fn protocol_names() {
    assert_eq!("v1_62".parse::<Protocol>().unwrap(), Protocol::V1_62);
    assert_eq!("V3.5".parse::<Protocol>().unwrap(), Protocol::V3_5);
    assert!("v2".parse::<Protocol>().is_err());
    assert_eq!(Protocol::V1_62.to_string(), "V1.62");
    assert_eq!(
        Protocol::classify_reply_id(0x260),
        Some((Protocol::V3_5, 32))
    );
    assert_eq!(Protocol::classify_reply_id(0x140), None);
    assert_eq!(Protocol::classify_reply_id(0x261), None);
}
