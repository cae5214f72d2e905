//! CAN frame codec for the MyActuator RMD-X8 motors, both protocol generations.
//!
//! * **V1.62** (DRC driver board): request ID `0x140 + id`, reply ID the same.
//!   Torque request iq: -2000..2000 = -32..32 A; reply iq: -2048..2048 = -33..33 A;
//!   position is the 14-bit encoder (0..16383).
//! * **V3.5** (MC-X driver board): request ID `0x140 + id`, reply ID `0x240 + id`.
//!   Currents 0.01 A/LSB; position is the output angle, int16, 1°/LSB.
//!
//! All fields are little-endian. Decoding never panics: every malformed input
//! is a typed [`DecodeError`] or [`FrameParseError`].
//!
//! Values are SI in this API (A, rad/s, rad, V) except temperature (°C, as on
//! the wire). Conversions round to the nearest wire LSB.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Base of the request IDs (both protocols): request ID = `0x140 + motor_id`.
pub const REQUEST_ID_BASE: u16 = 0x140;
/// Base of the V3.5 reply IDs: reply ID = `0x240 + motor_id`.
pub const V3_5_REPLY_ID_BASE: u16 = 0x240;
/// Smallest motor ID on the bus.
pub const MIN_MOTOR_ID: u8 = 1;
/// Largest motor ID on the bus.
pub const MAX_MOTOR_ID: u8 = 32;

/// Command byte: torque (current) closed-loop control.
pub const CMD_TORQUE: u8 = 0xA1;
/// Command byte: read motor status 1 (temperature, voltage, error bits).
pub const CMD_READ_STATUS_1: u8 = 0x9A;
/// Command byte: read motor status 2 (temperature, current, speed, position).
pub const CMD_READ_STATUS_2: u8 = 0x9C;
/// Command byte: motor off (clears the running state).
pub const CMD_MOTOR_OFF: u8 = 0x80;
/// Command byte: motor stop (keeps state).
pub const CMD_MOTOR_STOP: u8 = 0x81;
/// Command byte: motor run, resumes after stop (V1.62 only).
pub const CMD_MOTOR_RUN: u8 = 0x88;
/// Command byte: communication-loss timeout (V3.5 only).
pub const CMD_COMM_TIMEOUT: u8 = 0xB3;

/// V1.62 torque request full scale: ±2000 LSB = ±32 A.
const V1_REQ_FULL_LSB: f64 = 2000.0;
const V1_REQ_FULL_A: f64 = 32.0;
/// V1.62 reply current full scale: ±2048 LSB = ±33 A.
const V1_REPLY_FULL_LSB: f64 = 2048.0;
const V1_REPLY_FULL_A: f64 = 33.0;
/// V1.62 encoder resolution: 14 bits.
pub const V1_62_ENCODER_COUNTS: u16 = 16384;
/// V3.5 current LSB in A.
const V3_AMPS_PER_LSB: f64 = 0.01;

/// A classic CAN 2.0 data frame with an 11-bit ID and 8 data bytes (the RMD
/// protocol always uses 8 bytes; shorter received frames are zero-padded).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Frame {
    /// Standard 11-bit identifier (0..=0x7FF).
    pub id: u16,
    /// Payload, byte 0 is the command byte.
    pub data: [u8; 8],
}

impl Frame {
    /// Builds a frame.
    pub const fn new(id: u16, data: [u8; 8]) -> Self {
        Self { id, data }
    }

    /// The command byte (data byte 0).
    pub const fn command(&self) -> u8 {
        self.data[0]
    }

    /// Parses the `ID#HEXDATA` text form used by `candump -L`/`cansend`,
    /// e.g. `141#A100000064000000`. The ID is 1 to 3 hex digits (≤ 0x7FF), the
    /// data exactly 16 hex digits (8 bytes).
    pub fn parse(text: &str) -> Result<Self, FrameParseError> {
        let text = text.trim();
        let (id_text, data_text) = text
            .split_once('#')
            .ok_or_else(|| FrameParseError::MissingHash(text.to_owned()))?;
        if id_text.is_empty()
            || id_text.len() > 3
            || !id_text.chars().all(|c| c.is_ascii_hexdigit())
        {
            return Err(FrameParseError::BadId(id_text.to_owned()));
        }
        let id = u16::from_str_radix(id_text, 16)
            .map_err(|_| FrameParseError::BadId(id_text.to_owned()))?;
        if id > 0x7FF {
            return Err(FrameParseError::IdOutOfRange(id));
        }
        if !data_text.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(FrameParseError::BadHex(data_text.to_owned()));
        }
        if data_text.len() != 16 {
            return Err(FrameParseError::WrongLength(data_text.len()));
        }
        let mut data = [0u8; 8];
        for (i, byte) in data.iter_mut().enumerate() {
            let pair = &data_text[2 * i..2 * i + 2];
            *byte = u8::from_str_radix(pair, 16)
                .map_err(|_| FrameParseError::BadHex(data_text.to_owned()))?;
        }
        Ok(Self { id, data })
    }
}

impl FromStr for Frame {
    type Err = FrameParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for Frame {
    /// Writes the `ID#HEXDATA` form, e.g. `141#A100000064000000`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:03X}#", self.id)?;
        for b in self.data {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// Why a `ID#HEXDATA` string is not a frame.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameParseError {
    /// No `#` between ID and data.
    #[error("frame `{0}` has no `#` between ID and data (expected e.g. `141#A100000064000000`)")]
    MissingHash(String),
    /// The ID is not 1 to 3 hex digits.
    #[error("frame ID `{0}` is not 1 to 3 hex digits")]
    BadId(String),
    /// The ID does not fit 11 bits.
    #[error("frame ID 0x{0:X} does not fit a standard 11-bit ID (max 0x7FF)")]
    IdOutOfRange(u16),
    /// The data contains a non-hex character.
    #[error("frame data `{0}` is not hexadecimal")]
    BadHex(String),
    /// The data is not 16 hex digits.
    #[error("frame data has {0} hex digits, expected 16 (8 bytes)")]
    WrongLength(usize),
}

/// Protocol generation of the motors' driver board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Protocol {
    /// V1.62 (DRC driver board): reply ID = request ID = `0x140 + id`.
    #[serde(rename = "v1_62")]
    V1_62,
    /// V3.5 (MC-X driver board): reply ID = `0x240 + id`.
    #[serde(rename = "v3_5")]
    V3_5,
}

impl Protocol {
    /// Both protocols.
    pub const ALL: [Protocol; 2] = [Protocol::V1_62, Protocol::V3_5];

    /// Request ID for a motor (same for both protocols).
    pub const fn request_id(self, motor_id: u8) -> u16 {
        REQUEST_ID_BASE + motor_id as u16
    }

    /// Reply ID for a motor.
    pub const fn reply_id(self, motor_id: u8) -> u16 {
        match self {
            Protocol::V1_62 => REQUEST_ID_BASE + motor_id as u16,
            Protocol::V3_5 => V3_5_REPLY_ID_BASE + motor_id as u16,
        }
    }

    /// The motor ID a reply ID belongs to under this protocol, if any.
    pub fn motor_of_reply_id(self, id: u16) -> Option<u8> {
        let base = match self {
            Protocol::V1_62 => REQUEST_ID_BASE,
            Protocol::V3_5 => V3_5_REPLY_ID_BASE,
        };
        let m = id.checked_sub(base)?;
        (MIN_MOTOR_ID as u16..=MAX_MOTOR_ID as u16)
            .contains(&m)
            .then_some(m as u8)
    }

    /// Which protocol (and motor) a reply ID belongs to, judged by ID alone.
    pub fn classify_reply_id(id: u16) -> Option<(Protocol, u8)> {
        Protocol::ALL
            .into_iter()
            .find_map(|p| p.motor_of_reply_id(id).map(|m| (p, m)))
    }

    /// Largest current magnitude a torque request can carry, in A.
    pub const fn max_request_current_a(self) -> f64 {
        match self {
            Protocol::V1_62 => V1_REQ_FULL_A,
            Protocol::V3_5 => i16::MAX as f64 * V3_AMPS_PER_LSB,
        }
    }

    /// Current resolution of a torque request, in A per LSB
    /// (V1.62: 0.016 A; V3.5: 0.01 A).
    pub const fn request_amps_per_lsb(self) -> f64 {
        match self {
            Protocol::V1_62 => V1_REQ_FULL_A / V1_REQ_FULL_LSB,
            Protocol::V3_5 => V3_AMPS_PER_LSB,
        }
    }

    /// Current resolution of a reply, in A per LSB
    /// (V1.62: 33/2048 ≈ 0.0161 A; V3.5: 0.01 A).
    pub const fn reply_amps_per_lsb(self) -> f64 {
        match self {
            Protocol::V1_62 => V1_REPLY_FULL_A / V1_REPLY_FULL_LSB,
            Protocol::V3_5 => V3_AMPS_PER_LSB,
        }
    }

    /// Name as written in the config file (`v1_62`, `v3_5`).
    pub const fn config_name(self) -> &'static str {
        match self {
            Protocol::V1_62 => "v1_62",
            Protocol::V3_5 => "v3_5",
        }
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Protocol::V1_62 => "V1.62",
            Protocol::V3_5 => "V3.5",
        })
    }
}

impl FromStr for Protocol {
    type Err = UnknownProtocol;
    /// Accepts `v1_62`, `v1.62`, `V1.62`, `v3_5`, `v3.5`, `V3.5`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().replace('.', "_").as_str() {
            "v1_62" => Ok(Protocol::V1_62),
            "v3_5" => Ok(Protocol::V3_5),
            _ => Err(UnknownProtocol(s.to_owned())),
        }
    }
}

/// A protocol name that is neither `v1_62` nor `v3_5`.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown protocol `{0}`: expected `v1_62` or `v3_5`")]
pub struct UnknownProtocol(pub String);

/// A request from the host to one motor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// 0xA1: torque-current setpoint, in A (q-axis current).
    Torque {
        /// Current in A; positive winds the cable in.
        current_a: f64,
    },
    /// 0x9A: read status 1 (temperature, voltage, error bits).
    ReadStatus1,
    /// 0x9C: read status 2 (temperature, current, speed, position).
    ReadStatus2,
    /// 0x80: motor off.
    MotorOff,
    /// 0x81: motor stop.
    MotorStop,
    /// 0x88: motor run (V1.62 only).
    MotorRun,
    /// 0xB3: communication-loss timeout (V3.5 only); 0 disables it.
    SetCommTimeout {
        /// Timeout in ms.
        timeout_ms: u32,
    },
}

/// Position field of a torque / status 2 reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Position {
    /// V1.62: raw 14-bit encoder count, 0..16383 (one turn of the encoder).
    Encoder {
        /// Encoder count.
        counts: u16,
    },
    /// V3.5: output shaft angle in rad (wire resolution 1°).
    OutputAngle {
        /// Angle in rad.
        rad: f64,
    },
}

impl Position {
    /// The angle in rad: the output angle (V3.5), or the encoder count as a
    /// fraction of one encoder turn times 2π (V1.62, wraps every turn).
    pub fn as_rad(&self) -> f64 {
        match *self {
            Position::Encoder { counts } => {
                f64::from(counts) / f64::from(V1_62_ENCODER_COUNTS) * 2.0 * PI
            }
            Position::OutputAngle { rad } => rad,
        }
    }
}

/// Feedback carried by a torque (0xA1) or status 2 (0x9C) reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// Motor temperature in °C.
    pub temperature_c: i8,
    /// Measured q-axis current in A.
    pub current_a: f64,
    /// Shaft speed in rad/s (wire resolution 1 °/s).
    pub speed_rad_s: f64,
    /// Encoder count (V1.62) or output angle (V3.5).
    pub position: Position,
}

/// Error bits reported by status 1, normalised over both protocols.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MotorErrors {
    /// Stall (V3.5 0x0002).
    pub stall: bool,
    /// Supply under-voltage (V1.62 bit 0, V3.5 0x0004).
    pub low_voltage: bool,
    /// Supply over-voltage (V3.5 0x0008).
    pub over_voltage: bool,
    /// Over-current (V3.5 0x0010).
    pub over_current: bool,
    /// Over-temperature (V1.62 bit 3, V3.5 0x1000).
    pub over_temperature: bool,
    /// Bits set on the wire that have no known meaning, in the protocol's own
    /// layout (V1.62: the byte; V3.5: the word). Treated as a fault.
    pub unknown_bits: u16,
}

const V3_STALL: u16 = 0x0002;
const V3_LOW_VOLTAGE: u16 = 0x0004;
const V3_OVER_VOLTAGE: u16 = 0x0008;
const V3_OVER_CURRENT: u16 = 0x0010;
const V3_OVER_TEMPERATURE: u16 = 0x1000;
const V3_KNOWN: u16 =
    V3_STALL | V3_LOW_VOLTAGE | V3_OVER_VOLTAGE | V3_OVER_CURRENT | V3_OVER_TEMPERATURE;
const V1_LOW_VOLTAGE: u8 = 0x01;
const V1_OVER_TEMPERATURE: u8 = 0x08;

impl MotorErrors {
    /// No error.
    pub const NONE: MotorErrors = MotorErrors {
        stall: false,
        low_voltage: false,
        over_voltage: false,
        over_current: false,
        over_temperature: false,
        unknown_bits: 0,
    };

    /// True if any bit is set.
    pub fn any(&self) -> bool {
        self.stall
            || self.low_voltage
            || self.over_voltage
            || self.over_current
            || self.over_temperature
            || self.unknown_bits != 0
    }

    /// Human-readable list, e.g. `"low voltage, over-temperature"`; `"none"`.
    pub fn describe(&self) -> String {
        let mut parts: Vec<String> = Vec::new();
        for (set, name) in [
            (self.stall, "stall"),
            (self.low_voltage, "low voltage"),
            (self.over_voltage, "over-voltage"),
            (self.over_current, "over-current"),
            (self.over_temperature, "over-temperature"),
        ] {
            if set {
                parts.push(name.to_owned());
            }
        }
        if self.unknown_bits != 0 {
            parts.push(format!("unknown error bits 0x{:04X}", self.unknown_bits));
        }
        if parts.is_empty() {
            "none".to_owned()
        } else {
            parts.join(", ")
        }
    }

    /// From the V1.62 error byte.
    pub fn from_v1_62(byte: u8) -> Self {
        MotorErrors {
            low_voltage: byte & V1_LOW_VOLTAGE != 0,
            over_temperature: byte & V1_OVER_TEMPERATURE != 0,
            unknown_bits: u16::from(byte & !(V1_LOW_VOLTAGE | V1_OVER_TEMPERATURE)),
            ..MotorErrors::NONE
        }
    }

    /// To the V1.62 error byte. Stall, over-voltage and over-current have no
    /// V1.62 bit and are not representable; unknown bits above 8 are dropped.
    pub fn to_v1_62(&self) -> u8 {
        let mut b = (self.unknown_bits & 0xFF) as u8 & !(V1_LOW_VOLTAGE | V1_OVER_TEMPERATURE);
        if self.low_voltage {
            b |= V1_LOW_VOLTAGE;
        }
        if self.over_temperature {
            b |= V1_OVER_TEMPERATURE;
        }
        b
    }

    /// From the V3.5 error word.
    pub fn from_v3_5(word: u16) -> Self {
        MotorErrors {
            stall: word & V3_STALL != 0,
            low_voltage: word & V3_LOW_VOLTAGE != 0,
            over_voltage: word & V3_OVER_VOLTAGE != 0,
            over_current: word & V3_OVER_CURRENT != 0,
            over_temperature: word & V3_OVER_TEMPERATURE != 0,
            unknown_bits: word & !V3_KNOWN,
        }
    }

    /// To the V3.5 error word.
    pub fn to_v3_5(&self) -> u16 {
        let mut w = self.unknown_bits & !V3_KNOWN;
        for (set, bit) in [
            (self.stall, V3_STALL),
            (self.low_voltage, V3_LOW_VOLTAGE),
            (self.over_voltage, V3_OVER_VOLTAGE),
            (self.over_current, V3_OVER_CURRENT),
            (self.over_temperature, V3_OVER_TEMPERATURE),
        ] {
            if set {
                w |= bit;
            }
        }
        w
    }
}

/// Status 1 (0x9A) reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status1 {
    /// Motor temperature in °C.
    pub temperature_c: i8,
    /// Supply voltage in V (wire resolution 0.1 V).
    pub voltage_v: f64,
    /// Brake released (V3.5 only; `None` on V1.62).
    pub brake_released: Option<bool>,
    /// Error bits.
    pub errors: MotorErrors,
}

/// A reply from one motor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reply {
    /// Reply to 0xA1.
    Torque(Feedback),
    /// Reply to 0x9C (same layout as 0xA1).
    Status2(Feedback),
    /// Reply to 0x9A.
    Status1(Status1),
    /// Echo of 0x80.
    MotorOff,
    /// Echo of 0x81.
    MotorStop,
    /// Echo of 0x88 (V1.62).
    MotorRun,
    /// Echo of 0xB3 (V3.5).
    CommTimeout {
        /// Timeout in ms now in force.
        timeout_ms: u32,
    },
}

impl Reply {
    /// The feedback carried by torque and status 2 replies.
    pub fn feedback(&self) -> Option<&Feedback> {
        match self {
            Reply::Torque(f) | Reply::Status2(f) => Some(f),
            _ => None,
        }
    }
}

/// Why a request cannot be encoded.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EncodeError {
    /// Motor ID outside 1..=32.
    #[error("motor ID {0} is outside 1..=32")]
    BadMotorId(u8),
    /// Command not in this protocol (0x88 on V3.5, 0xB3 on V1.62).
    #[error("command 0x{command:02X} does not exist in protocol {protocol}")]
    Unsupported {
        /// Protocol asked for.
        protocol: Protocol,
        /// Command byte.
        command: u8,
    },
    /// Current not finite or beyond what the request can carry.
    #[error("current {current_a} A is not encodable in {protocol} (limit ±{limit_a} A)")]
    CurrentOutOfRange {
        /// Protocol asked for.
        protocol: Protocol,
        /// Requested current, A.
        current_a: f64,
        /// Encodable limit, A.
        limit_a: f64,
    },
}

/// Why a frame does not decode.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// The ID is the other protocol's reply ID for this motor.
    #[error(
        "protocol mismatch: configured {configured}, but motor {motor_id} replied with ID 0x{id:03X}, \
         which is a {seen} reply ID; set `protocol = \"{}\"` in the hardware config",
        seen.config_name()
    )]
    ProtocolMismatch {
        /// Frame ID received.
        id: u16,
        /// Motor ID it denotes under `seen`.
        motor_id: u8,
        /// Protocol configured.
        configured: Protocol,
        /// Protocol the ID belongs to.
        seen: Protocol,
    },
    /// The ID is no reply ID of any protocol.
    #[error("frame ID 0x{id:03X} is not a {protocol} reply ID")]
    NotAReply {
        /// Frame ID received.
        id: u16,
        /// Protocol configured.
        protocol: Protocol,
    },
    /// The ID is not a request ID (`0x141..=0x160`).
    #[error("frame ID 0x{id:03X} is not a motor request ID (0x141..=0x160)")]
    NotARequest {
        /// Frame ID received.
        id: u16,
    },
    /// Unknown command byte.
    #[error("unknown command byte 0x{command:02X} in frame ID 0x{id:03X}")]
    UnknownCommand {
        /// Frame ID.
        id: u16,
        /// Command byte.
        command: u8,
    },
    /// Command not in this protocol.
    #[error("command 0x{command:02X} does not exist in protocol {protocol}")]
    Unsupported {
        /// Protocol configured.
        protocol: Protocol,
        /// Command byte.
        command: u8,
    },
}

fn check_motor_id(motor_id: u8) -> Result<(), EncodeError> {
    if (MIN_MOTOR_ID..=MAX_MOTOR_ID).contains(&motor_id) {
        Ok(())
    } else {
        Err(EncodeError::BadMotorId(motor_id))
    }
}

fn cmd_frame(id: u16, cmd: u8) -> Frame {
    let mut data = [0u8; 8];
    data[0] = cmd;
    Frame { id, data }
}

fn i16_at(d: &[u8; 8], i: usize) -> i16 {
    i16::from_le_bytes([d[i], d[i + 1]])
}

fn u16_at(d: &[u8; 8], i: usize) -> u16 {
    u16::from_le_bytes([d[i], d[i + 1]])
}

fn put_i16(d: &mut [u8; 8], i: usize, v: i16) {
    d[i..i + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_u16(d: &mut [u8; 8], i: usize, v: u16) {
    d[i..i + 2].copy_from_slice(&v.to_le_bytes());
}

/// Rounds and saturates to i16.
fn sat_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// The raw iq value a torque request for `current_a` carries.
pub fn torque_request_raw(protocol: Protocol, current_a: f64) -> Result<i16, EncodeError> {
    let limit_a = protocol.max_request_current_a();
    if !current_a.is_finite() || current_a.abs() > limit_a + 1e-9 {
        return Err(EncodeError::CurrentOutOfRange {
            protocol,
            current_a,
            limit_a,
        });
    }
    let raw = (current_a / protocol.request_amps_per_lsb()).round();
    let max = match protocol {
        Protocol::V1_62 => V1_REQ_FULL_LSB,
        Protocol::V3_5 => f64::from(i16::MAX),
    };
    Ok(raw.clamp(-max, max) as i16)
}

/// Encodes a request to `motor_id` (1..=32).
pub fn encode_request(
    protocol: Protocol,
    motor_id: u8,
    req: Request,
) -> Result<Frame, EncodeError> {
    check_motor_id(motor_id)?;
    let id = protocol.request_id(motor_id);
    let frame = match req {
        Request::Torque { current_a } => {
            let raw = torque_request_raw(protocol, current_a)?;
            let mut f = cmd_frame(id, CMD_TORQUE);
            put_i16(&mut f.data, 4, raw);
            f
        }
        Request::ReadStatus1 => cmd_frame(id, CMD_READ_STATUS_1),
        Request::ReadStatus2 => cmd_frame(id, CMD_READ_STATUS_2),
        Request::MotorOff => cmd_frame(id, CMD_MOTOR_OFF),
        Request::MotorStop => cmd_frame(id, CMD_MOTOR_STOP),
        Request::MotorRun => {
            if protocol != Protocol::V1_62 {
                return Err(EncodeError::Unsupported {
                    protocol,
                    command: CMD_MOTOR_RUN,
                });
            }
            cmd_frame(id, CMD_MOTOR_RUN)
        }
        Request::SetCommTimeout { timeout_ms } => {
            if protocol != Protocol::V3_5 {
                return Err(EncodeError::Unsupported {
                    protocol,
                    command: CMD_COMM_TIMEOUT,
                });
            }
            let mut f = cmd_frame(id, CMD_COMM_TIMEOUT);
            f.data[4..8].copy_from_slice(&timeout_ms.to_le_bytes());
            f
        }
    };
    Ok(frame)
}

/// Decodes a request (what a motor receives). Used by the emulator.
pub fn decode_request(protocol: Protocol, frame: &Frame) -> Result<(u8, Request), DecodeError> {
    let motor_id = frame
        .id
        .checked_sub(REQUEST_ID_BASE)
        .filter(|m| (u16::from(MIN_MOTOR_ID)..=u16::from(MAX_MOTOR_ID)).contains(m))
        .ok_or(DecodeError::NotARequest { id: frame.id })? as u8;
    let d = &frame.data;
    let req = match d[0] {
        CMD_TORQUE => Request::Torque {
            current_a: f64::from(i16_at(d, 4)) * protocol.request_amps_per_lsb(),
        },
        CMD_READ_STATUS_1 => Request::ReadStatus1,
        CMD_READ_STATUS_2 => Request::ReadStatus2,
        CMD_MOTOR_OFF => Request::MotorOff,
        CMD_MOTOR_STOP => Request::MotorStop,
        CMD_MOTOR_RUN if protocol == Protocol::V1_62 => Request::MotorRun,
        CMD_COMM_TIMEOUT if protocol == Protocol::V3_5 => Request::SetCommTimeout {
            timeout_ms: u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
        },
        c @ (CMD_MOTOR_RUN | CMD_COMM_TIMEOUT) => {
            return Err(DecodeError::Unsupported {
                protocol,
                command: c,
            });
        }
        c => {
            return Err(DecodeError::UnknownCommand {
                id: frame.id,
                command: c,
            });
        }
    };
    Ok((motor_id, req))
}

fn encode_feedback(protocol: Protocol, cmd: u8, id: u16, fb: &Feedback) -> Frame {
    let mut f = cmd_frame(id, cmd);
    f.data[1] = fb.temperature_c as u8;
    let iq = match protocol {
        Protocol::V1_62 => sat_i16(fb.current_a / protocol.reply_amps_per_lsb())
            .clamp(-(V1_REPLY_FULL_LSB as i16), V1_REPLY_FULL_LSB as i16),
        Protocol::V3_5 => sat_i16(fb.current_a / V3_AMPS_PER_LSB),
    };
    put_i16(&mut f.data, 2, iq);
    put_i16(&mut f.data, 4, sat_i16(fb.speed_rad_s.to_degrees()));
    match fb.position {
        Position::Encoder { counts } => put_u16(&mut f.data, 6, counts % V1_62_ENCODER_COUNTS),
        Position::OutputAngle { rad } => {
            // Wraps like a 16-bit counter beyond ±32767°.
            let deg = if rad.is_finite() {
                rad.to_degrees().round()
            } else {
                0.0
            };
            let wrapped = (deg as i64).rem_euclid(65536) as u16;
            put_u16(&mut f.data, 6, wrapped);
        }
    }
    f
}

fn decode_feedback(protocol: Protocol, d: &[u8; 8]) -> Feedback {
    let position = match protocol {
        Protocol::V1_62 => Position::Encoder {
            counts: u16_at(d, 6) % V1_62_ENCODER_COUNTS,
        },
        Protocol::V3_5 => Position::OutputAngle {
            rad: f64::from(i16_at(d, 6)).to_radians(),
        },
    };
    Feedback {
        temperature_c: d[1] as i8,
        current_a: f64::from(i16_at(d, 2)) * protocol.reply_amps_per_lsb(),
        speed_rad_s: f64::from(i16_at(d, 4)).to_radians(),
        position,
    }
}

/// Encodes a motor's reply (what the emulator sends). Out-of-range measured
/// values saturate, as a real sensor would.
pub fn encode_reply(protocol: Protocol, motor_id: u8, reply: &Reply) -> Result<Frame, EncodeError> {
    check_motor_id(motor_id)?;
    let id = protocol.reply_id(motor_id);
    let frame = match reply {
        Reply::Torque(fb) => encode_feedback(protocol, CMD_TORQUE, id, fb),
        Reply::Status2(fb) => encode_feedback(protocol, CMD_READ_STATUS_2, id, fb),
        Reply::Status1(s) => {
            let mut f = cmd_frame(id, CMD_READ_STATUS_1);
            f.data[1] = s.temperature_c as u8;
            let volts = (s.voltage_v * 10.0).round().clamp(0.0, f64::from(u16::MAX)) as u16;
            match protocol {
                Protocol::V1_62 => {
                    put_u16(&mut f.data, 3, volts);
                    f.data[7] = s.errors.to_v1_62();
                }
                Protocol::V3_5 => {
                    f.data[3] = u8::from(s.brake_released.unwrap_or(false));
                    put_u16(&mut f.data, 4, volts);
                    put_u16(&mut f.data, 6, s.errors.to_v3_5());
                }
            }
            f
        }
        Reply::MotorOff => cmd_frame(id, CMD_MOTOR_OFF),
        Reply::MotorStop => cmd_frame(id, CMD_MOTOR_STOP),
        Reply::MotorRun => {
            if protocol != Protocol::V1_62 {
                return Err(EncodeError::Unsupported {
                    protocol,
                    command: CMD_MOTOR_RUN,
                });
            }
            cmd_frame(id, CMD_MOTOR_RUN)
        }
        Reply::CommTimeout { timeout_ms } => {
            if protocol != Protocol::V3_5 {
                return Err(EncodeError::Unsupported {
                    protocol,
                    command: CMD_COMM_TIMEOUT,
                });
            }
            let mut f = cmd_frame(id, CMD_COMM_TIMEOUT);
            f.data[4..8].copy_from_slice(&timeout_ms.to_le_bytes());
            f
        }
    };
    Ok(frame)
}

/// Decodes a motor's reply under the configured protocol. A reply ID that
/// belongs to the other protocol is a [`DecodeError::ProtocolMismatch`].
pub fn decode_reply(protocol: Protocol, frame: &Frame) -> Result<(u8, Reply), DecodeError> {
    let Some(motor_id) = protocol.motor_of_reply_id(frame.id) else {
        return Err(match Protocol::classify_reply_id(frame.id) {
            Some((seen, motor_id)) if seen != protocol => DecodeError::ProtocolMismatch {
                id: frame.id,
                motor_id,
                configured: protocol,
                seen,
            },
            _ => DecodeError::NotAReply {
                id: frame.id,
                protocol,
            },
        });
    };
    let d = &frame.data;
    let reply = match d[0] {
        CMD_TORQUE => Reply::Torque(decode_feedback(protocol, d)),
        CMD_READ_STATUS_2 => Reply::Status2(decode_feedback(protocol, d)),
        CMD_READ_STATUS_1 => Reply::Status1(match protocol {
            Protocol::V1_62 => Status1 {
                temperature_c: d[1] as i8,
                voltage_v: f64::from(u16_at(d, 3)) * 0.1,
                brake_released: None,
                errors: MotorErrors::from_v1_62(d[7]),
            },
            Protocol::V3_5 => Status1 {
                temperature_c: d[1] as i8,
                voltage_v: f64::from(u16_at(d, 4)) * 0.1,
                brake_released: Some(d[3] != 0),
                errors: MotorErrors::from_v3_5(u16_at(d, 6)),
            },
        }),
        CMD_MOTOR_OFF => Reply::MotorOff,
        CMD_MOTOR_STOP => Reply::MotorStop,
        CMD_MOTOR_RUN if protocol == Protocol::V1_62 => Reply::MotorRun,
        CMD_COMM_TIMEOUT if protocol == Protocol::V3_5 => Reply::CommTimeout {
            timeout_ms: u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
        },
        c @ (CMD_MOTOR_RUN | CMD_COMM_TIMEOUT) => {
            return Err(DecodeError::Unsupported {
                protocol,
                command: c,
            });
        }
        c => {
            return Err(DecodeError::UnknownCommand {
                id: frame.id,
                command: c,
            });
        }
    };
    Ok((motor_id, reply))
}
