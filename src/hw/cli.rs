//! Library side of `srcbot hw probe` and `srcbot hw stop`.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::codec::{
    Feedback, MAX_MOTOR_ID, MIN_MOTOR_ID, Protocol, Reply, Request, Status1, decode_reply,
    encode_request,
};
use super::config::{ConfigError, HardwareConfig};
use super::emulator::Emulator;
use super::transport::{EmulatorTransport, Transport, TransportError};

/// Motor IDs of the emulator opened by the `emulator` spec.
pub const EMULATOR_DEFAULT_IDS: [u8; 3] = [1, 2, 3];
/// How long [`probe`] listens for replies.
pub const DEFAULT_PROBE_TIMEOUT: Duration = Duration::from_millis(100);

/// A motor that answered a probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbedMotor {
    /// Motor ID (1..=32).
    pub id: u8,
    /// Protocol judged from its reply ID.
    pub protocol: Protocol,
    /// The reply ID seen.
    pub reply_id: u16,
    /// Its status 2 (temperature, current, speed, position), if it answered 0x9C.
    pub feedback: Option<Feedback>,
    /// Its status 1 (voltage, errors), if it answered 0x9A.
    pub status: Option<Status1>,
}

/// Asks every ID 1..=32 for status 2 and status 1 and lists the motors that
/// answer within [`DEFAULT_PROBE_TIMEOUT`], sorted by ID. Reading only: no
/// motor moves. With `hint`, only motors of that protocol are listed.
pub fn probe(
    transport: &mut dyn Transport,
    hint: Option<Protocol>,
) -> Result<Vec<ProbedMotor>, TransportError> {
    probe_ids(
        transport,
        hint,
        MIN_MOTOR_ID..=MAX_MOTOR_ID,
        DEFAULT_PROBE_TIMEOUT,
    )
}

/// [`probe`] over chosen IDs with a chosen listening time.
pub fn probe_ids(
    transport: &mut dyn Transport,
    hint: Option<Protocol>,
    ids: std::ops::RangeInclusive<u8>,
    timeout: Duration,
) -> Result<Vec<ProbedMotor>, TransportError> {
    for id in ids.clone() {
        for req in [Request::ReadStatus2, Request::ReadStatus1] {
            // The request ID is the same in both protocols.
            if let Ok(f) = encode_request(Protocol::V1_62, id, req) {
                transport.send(&f)?;
            }
        }
    }
    let mut found: Vec<ProbedMotor> = Vec::new();
    let deadline = Instant::now() + timeout;
    // Bounded by the deadline (real transports) and by a frame budget (an
    // emulator on a fake clock answers without wall time passing).
    let budget = 4 * 32 * 2;
    for _ in 0..budget {
        let left = deadline.saturating_duration_since(Instant::now());
        let Some(frame) = transport.recv_timeout(left)? else {
            break;
        };
        let Some((protocol, id)) = Protocol::classify_reply_id(frame.id) else {
            continue;
        };
        if !ids.contains(&id) || hint.is_some_and(|h| h != protocol) {
            continue;
        }
        let Ok((_, reply)) = decode_reply(protocol, &frame) else {
            continue;
        };
        let entry = match found
            .iter_mut()
            .find(|m| m.id == id && m.protocol == protocol)
        {
            Some(e) => e,
            None => {
                found.push(ProbedMotor {
                    id,
                    protocol,
                    reply_id: frame.id,
                    feedback: None,
                    status: None,
                });
                let last = found.len() - 1;
                &mut found[last]
            }
        };
        match reply {
            Reply::Status2(fb) | Reply::Torque(fb) => entry.feedback = Some(fb),
            Reply::Status1(s) => entry.status = Some(s),
            _ => {}
        }
    }
    found.sort_by_key(|m| (m.id, m.reply_id));
    Ok(found)
}

/// Sends 0x80 (motor off) to every ID in `ids`. Protocol-independent (same
/// request ID and byte in both). Tries every ID even if one send fails and
/// returns the first error.
pub fn stop_all(transport: &mut dyn Transport, ids: &[u8]) -> Result<(), TransportError> {
    let mut first_err = None;
    for &id in ids {
        let Ok(frame) = encode_request(Protocol::V1_62, id, Request::MotorOff) else {
            continue;
        };
        if let Err(e) = transport.send(&frame)
            && first_err.is_none()
        {
            first_err = Some(e);
        }
    }
    first_err.map_or(Ok(()), Err)
}

/// The interface `srcbot hw stop` uses when given neither `--can` nor
/// `--emulator`: a stop must not fail for want of a flag.
pub const DEFAULT_STOP_INTERFACE: &str = "can0";

/// Every motor ID a bus can hold, 1..=32: `srcbot hw stop` sends 0x80 to
/// each of them, whatever a config says, so a motor at an ID the config does
/// not name (or a config that cannot be read) never keeps it running.
pub fn every_motor_id() -> Vec<u8> {
    (MIN_MOTOR_ID..=MAX_MOTOR_ID).collect()
}

/// What the config of `srcbot hw stop` says about the motors just stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct StopPlan {
    /// Motor IDs the stop sent 0x80 to: always every ID 1..=32.
    pub ids: Vec<u8>,
    /// The config's own motor IDs, when a config was given and loaded.
    pub config_ids: Option<Vec<u8>>,
    /// Why the config could not be used, when one was given and did not
    /// load (that changes nothing about the stop).
    pub config_error: Option<ConfigError>,
}

impl StopPlan {
    /// The IDs in words: `motors [1, 2, 3]` or `every ID 1..=32`.
    pub fn describe(&self) -> String {
        if self.ids == every_motor_id() {
            format!("every ID {MIN_MOTOR_ID}..={MAX_MOTOR_ID}")
        } else {
            format!("motors {:?}", self.ids)
        }
    }
}

/// The report of a stop for an optional hardware config file: the stop
/// itself always went to every ID 1..=32; the config, when it loads and
/// validates, names which of them are this rig's motors. The config is read
/// as a regular file of bounded size only ([`HardwareConfig::load`]): a FIFO
/// or a device is refused at once, never waited on.
pub fn stop_plan(config: Option<&Path>) -> StopPlan {
    let (config_ids, config_error) = match config.map(HardwareConfig::load) {
        None => (None, None),
        Some(Ok(cfg)) => (Some(cfg.motor_ids.to_vec()), None),
        Some(Err(e)) => (None, Some(e)),
    };
    StopPlan {
        ids: every_motor_id(),
        config_ids,
        config_error,
    }
}

/// What [`emergency_stop`] did.
#[derive(Debug)]
pub struct StopOutcome {
    /// The first send that failed (every ID was still tried).
    pub sent: Result<(), TransportError>,
    /// What the config says about the motors stopped.
    pub plan: StopPlan,
}

/// The emergency stop: sends 0x80 (motor off) to every ID 1..=32 first, and
/// only then reads the optional config, to report which of them are the
/// rig's motors. Nothing it reads can delay the frames.
pub fn emergency_stop(transport: &mut dyn Transport, config: Option<&Path>) -> StopOutcome {
    let sent = stop_all(transport, &every_motor_id());
    StopOutcome {
        sent,
        plan: stop_plan(config),
    }
}

/// What an interface spec names.
#[derive(Clone, Debug, PartialEq)]
pub enum InterfaceSpec {
    /// The in-process emulator: `emulator[:v1_62|:v3_5][:plant=FILE]`.
    Emulator {
        /// The motors' protocol (default V1.62).
        protocol: Protocol,
        /// A robot file (scenario TOML) whose cables the motors wind.
        plant: Option<std::path::PathBuf>,
    },
    /// A SocketCAN interface such as `can0`.
    Can(String),
}

/// Parses an interface spec: `emulator`, `emulator:v1_62`, `emulator:v3_5`,
/// each optionally followed by `:plant=FILE.toml` (or `emulator:plant=FILE`),
/// or a CAN interface name.
pub fn parse_spec(spec: &str) -> Result<InterfaceSpec, TransportError> {
    let spec = spec.trim();
    let bad = || TransportError::BadSpec(spec.to_owned());
    if let Some(rest) = spec.strip_prefix("emulator") {
        let mut protocol = Protocol::V1_62;
        let mut plant = None;
        let mut rest = match rest {
            "" => "",
            r => r.strip_prefix(':').ok_or_else(bad)?,
        };
        while !rest.is_empty() {
            if let Some(file) = rest.strip_prefix("plant=") {
                if file.is_empty() {
                    return Err(bad());
                }
                plant = Some(std::path::PathBuf::from(file));
                break;
            }
            let (head, tail) = rest.split_once(':').unwrap_or((rest, ""));
            protocol = head.parse::<Protocol>().map_err(|_| bad())?;
            rest = tail;
        }
        return Ok(InterfaceSpec::Emulator { protocol, plant });
    }
    let valid_iface = !spec.is_empty()
        && spec.len() < 16
        && spec
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
    if !valid_iface {
        return Err(bad());
    }
    Ok(InterfaceSpec::Can(spec.to_owned()))
}

/// Builds a plant from its file (the caller knows how: the simulator lives
/// outside this module).
pub type PlantLoader<'a> =
    &'a dyn Fn(&Path) -> Result<Box<dyn super::plant::CablePlant>, super::plant::PlantLoadError>;

/// Opens a transport from a spec: `emulator` (V1.62 motors 1, 2, 3 on the
/// wall clock), `emulator:v1_62`, `emulator:v3_5`, or a CAN interface name
/// such as `can0` (SocketCAN, Linux only). A spec with `plant=` needs
/// [`open_transport_with`].
pub fn open_transport(spec: &str) -> Result<Box<dyn Transport>, TransportError> {
    open_transport_with(spec, &EMULATOR_DEFAULT_IDS, &|p| {
        Err(super::plant::PlantLoadError::Unsupported {
            path: p.to_path_buf(),
        })
    })
}

/// [`open_transport`] with the emulator's motor IDs and a way to build the
/// plant of a `plant=FILE` spec.
pub fn open_transport_with(
    spec: &str,
    emulator_ids: &[u8],
    load_plant: PlantLoader<'_>,
) -> Result<Box<dyn Transport>, TransportError> {
    match open_emulator(spec, emulator_ids, load_plant)? {
        Some(emu) => Ok(Box::new(EmulatorTransport::realtime(Arc::new(Mutex::new(
            emu,
        ))))),
        None => open_socketcan(spec),
    }
}

/// The emulator of an `emulator...` spec (motors `emulator_ids`, with the
/// plant of a `plant=FILE` spec attached), at time 0 on its own clock; `None`
/// for a CAN interface. The caller chooses the clock: wrap it in
/// [`EmulatorTransport::realtime`] for the wall clock, or drive it with
/// [`super::rig::EmulatorRig`] on a fake one.
pub fn open_emulator(
    spec: &str,
    emulator_ids: &[u8],
    load_plant: PlantLoader<'_>,
) -> Result<Option<Emulator>, TransportError> {
    match parse_spec(spec)? {
        InterfaceSpec::Emulator { protocol, plant } => {
            let mut emu = Emulator::new(protocol, emulator_ids);
            if let Some(p) = plant {
                let plant = load_plant(&p).map_err(TransportError::Plant)?;
                emu.attach_plant(plant);
            }
            Ok(Some(emu))
        }
        InterfaceSpec::Can(_) => Ok(None),
    }
}

#[cfg(target_os = "linux")]
fn open_socketcan(iface: &str) -> Result<Box<dyn Transport>, TransportError> {
    Ok(Box::new(super::transport::SocketCanTransport::open(iface)?))
}

#[cfg(not(target_os = "linux"))]
fn open_socketcan(iface: &str) -> Result<Box<dyn Transport>, TransportError> {
    Err(TransportError::Unsupported(format!(
        "SocketCAN interface `{iface}` needs Linux; use `emulator`"
    )))
}
