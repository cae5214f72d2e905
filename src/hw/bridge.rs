//! The motor bridge: turns the UI's three cable forces into torque-current
//! commands every cycle, reads the motors' replies, and keeps everything safe.
//!
//! The core, [`Bridge`], is a pure state machine over an explicit clock:
//! [`Bridge::cycle`] takes the current time (a [`Duration`] since an arbitrary
//! origin, monotonic), so tests drive it with a fake clock and exact timing.
//! [`BridgeHandle::spawn`] runs it in its own thread against the wall clock,
//! publishing a [`BridgeSnapshot`] to a latest-value slot the UI reads without
//! ever waiting on the bus.
//!
//! States: [`BridgeState::Disconnected`] → [`BridgeState::Connected`] (every
//! motor answers; state is read with 0x9C, no current) → [`BridgeState::Armed`]
//! (0xA1 currents every cycle). Arming is explicit ([`Bridge::arm`]).
//!
//! Safety behaviour, per cycle while armed:
//! * force setpoints clamped to `[pretension_n, force_limit_n]` (a NaN or
//!   negative setpoint becomes the pretension: cables only pull), slew-limited
//!   to `slew_limit_n_per_s`, converted with `I = F·r/(Kt·η)` and clamped to
//!   `[0, current_limit_a]`;
//! * watchdog: setpoints older than `watchdog_ms` → every cable goes to the
//!   pretension; older than `2 × watchdog_ms` → 0x80 to every motor, disarm;
//! * a motor reporting an error bit, a temperature above `max_temperature_c`,
//!   or missing `max_missed_replies` consecutive replies → 0x80 to every
//!   motor, disarm, with a human-readable reason;
//! * V3.5: arming sets the motors' communication-loss timeout (0xB3) to
//!   `comm_timeout_ms`, so they cut output by themselves if the host dies.
//!
//! Emergency stop ([`Bridge::emergency_stop`]) sends 0x80 at once and latches:
//! while latched the bridge repeats 0x80 every cycle until [`Bridge::arm`]
//! succeeds. Any other disarm repeats 0x80 for [`OFF_REPEAT_CYCLES`] cycles.
//! Dropping the bridge (also while unwinding from a panic) sends 0x80 to every
//! motor.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::slot::Latest;

use thiserror::Error;

use super::codec::{
    DecodeError, Feedback, Frame, Protocol, Reply, Request, Status1, decode_reply, encode_request,
};
use super::config::{ConfigError, HardwareConfig};
use super::encoder::Unwrapper;
pub use super::state::{BridgeState, WatchdogStage};
use super::telemetry::{MotorTelemetry, TelemetryLog, TelemetryRow};
use super::transport::Transport;

/// Cycles during which 0x80 is repeated after a disarm (survives a lost frame).
pub const OFF_REPEAT_CYCLES: u32 = 3;
/// Most frames read from the bus per cycle.
pub const MAX_FRAMES_PER_CYCLE: usize = 256;
/// Largest time step the slew limiter accepts after a late cycle (× period).
const MAX_DT_CYCLES: u32 = 5;

/// Latest known state of one motor, as the UI shows it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorSnapshot {
    /// Motor CAN ID.
    pub id: u8,
    /// Answered within the last `max_missed_replies` cycles.
    pub online: bool,
    /// Consecutive cycles without a reply.
    pub missed_replies: u32,
    /// Time since the last reply, if any.
    pub last_reply_age: Option<Duration>,
    /// Last torque / status 2 feedback (temperature, current, speed, position).
    pub feedback: Option<Feedback>,
    /// Last status 1 (voltage, error bits).
    pub status: Option<Status1>,
    /// Force target after clamping (before slew), N.
    pub target_force_n: f64,
    /// Force commanded this cycle (after slew), N; 0 when not armed.
    pub commanded_force_n: f64,
    /// Current commanded this cycle, A; 0 when not armed.
    pub commanded_current_a: f64,
    /// Cable force estimated from the measured current, `I·Kt·η/r`, N.
    pub measured_force_n: Option<f64>,
}

/// Everything the UI shows about the hardware, published every cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct BridgeSnapshot {
    /// Bridge time of this snapshot.
    pub time: Duration,
    /// Connection / arming state.
    pub state: BridgeState,
    /// Configured protocol.
    pub protocol: Protocol,
    /// A reply with this protocol's ID has been seen.
    pub protocol_confirmed: bool,
    /// Emergency stop latched (cleared by a successful arm).
    pub estop_latched: bool,
    /// Watchdog stage.
    pub watchdog: WatchdogStage,
    /// Age of the last UI setpoint, if any.
    pub setpoint_age: Option<Duration>,
    /// Why the bridge last disarmed (or refused to arm), human-readable.
    pub disarm_reason: Option<String>,
    /// A fatal error (protocol mismatch): nothing will be sent until the
    /// config is fixed and the bridge rebuilt.
    pub fatal_error: Option<String>,
    /// Per-cable motors, in config order (motor k winds cable k + 1).
    pub motors: Vec<MotorSnapshot>,
    /// Cycles run.
    pub cycles: u64,
    /// Frames received that are no reply of a configured motor.
    pub unexpected_frames: u64,
    /// Transport errors seen.
    pub bus_errors: u64,
    /// The last transport error.
    pub last_bus_error: Option<String>,
}

/// Errors building the bridge.
#[derive(Debug, Error)]
pub enum BridgeError {
    /// The config did not validate.
    #[error("invalid hardware config: {0}")]
    Config(ConfigError),
}

// By hand rather than `#[from]`: the config error is in the message, and as a
// source too it would print twice in an error chain.
impl From<ConfigError> for BridgeError {
    fn from(e: ConfigError) -> Self {
        BridgeError::Config(e)
    }
}

/// Why arming was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArmError {
    /// The motors speak the other protocol.
    #[error("{0}")]
    ProtocolMismatch(String),
    /// Some motors do not answer.
    #[error("cannot arm: motor(s) {missing:?} not answering")]
    NotConnected {
        /// IDs not answering.
        missing: Vec<u8>,
    },
    /// A motor's status 1 has not been read yet.
    #[error("cannot arm: status of motor {id} not read yet")]
    StatusUnknown {
        /// Motor ID.
        id: u8,
    },
    /// A motor reports error bits.
    #[error("cannot arm: motor {id} reports {errors}")]
    MotorFault {
        /// Motor ID.
        id: u8,
        /// Errors, human-readable.
        errors: String,
    },
    /// A motor is too hot.
    #[error("cannot arm: motor {id} at {temperature_c} °C, above the {limit_c} °C limit")]
    OverTemperature {
        /// Motor ID.
        id: u8,
        /// Temperature, °C.
        temperature_c: i8,
        /// Limit, °C.
        limit_c: f64,
    },
}

#[derive(Clone, Copy, Debug)]
struct MotorTrack {
    id: u8,
    awaiting: bool,
    replied: bool,
    ever_replied: bool,
    missed: u32,
    last_reply_at: Option<Duration>,
    feedback: Option<Feedback>,
    status: Option<Status1>,
    target_force_n: f64,
    commanded_force_n: f64,
    commanded_current_a: f64,
    /// When the request now awaiting its reply was sent.
    sent_at: Duration,
    /// When the request behind the latest feedback was sent.
    feedback_sampled_at: Option<Duration>,
    /// Feedback arrived in this cycle.
    fresh: bool,
    unwrap: Unwrapper,
}

impl MotorTrack {
    fn new(id: u8) -> Self {
        Self {
            id,
            awaiting: false,
            replied: false,
            ever_replied: false,
            missed: 0,
            last_reply_at: None,
            feedback: None,
            status: None,
            target_force_n: 0.0,
            commanded_force_n: 0.0,
            commanded_current_a: 0.0,
            sent_at: Duration::ZERO,
            feedback_sampled_at: None,
            fresh: false,
            unwrap: Unwrapper::default(),
        }
    }

    fn online(&self, max_missed: u32) -> bool {
        self.ever_replied && self.missed < max_missed
    }

    fn temperature_c(&self) -> Option<i8> {
        let a = self.feedback.map(|f| f.temperature_c);
        let b = self.status.map(|s| s.temperature_c);
        a.max(b)
    }
}

/// The bridge state machine. See the module docs.
pub struct Bridge<T: Transport> {
    cfg: HardwareConfig,
    transport: T,
    state: BridgeState,
    motors: Vec<MotorTrack>,
    setpoint_n: Vec<f64>,
    setpoint_at: Option<Duration>,
    now: Duration,
    last_cycle: Option<Duration>,
    estop_latched: bool,
    off_repeats: u32,
    disarm_reason: Option<String>,
    fatal: Option<DecodeError>,
    protocol_confirmed: bool,
    watchdog: WatchdogStage,
    next_poll_at: Duration,
    poll_index: usize,
    cycles: u64,
    unexpected_frames: u64,
    bus_errors: u64,
    last_bus_error: Option<String>,
}

impl<T: Transport> Bridge<T> {
    /// A bridge in [`BridgeState::Disconnected`]. Re-validates `cfg`; an
    /// invalid config builds nothing (so arms nothing).
    pub fn new(cfg: HardwareConfig, transport: T) -> Result<Self, BridgeError> {
        cfg.validate()?;
        let motors: Vec<MotorTrack> = cfg.motor_ids.iter().copied().map(MotorTrack::new).collect();
        let n = motors.len();
        Ok(Self {
            cfg,
            transport,
            state: BridgeState::Disconnected,
            motors,
            setpoint_n: vec![0.0; n],
            setpoint_at: None,
            now: Duration::ZERO,
            last_cycle: None,
            estop_latched: false,
            off_repeats: 0,
            disarm_reason: None,
            fatal: None,
            protocol_confirmed: false,
            watchdog: WatchdogStage::Fresh,
            next_poll_at: Duration::ZERO,
            poll_index: 0,
            cycles: 0,
            unexpected_frames: 0,
            bus_errors: 0,
            last_bus_error: None,
        })
    }

    /// The config in force.
    pub fn config(&self) -> &HardwareConfig {
        &self.cfg
    }

    /// Current state.
    pub fn state(&self) -> BridgeState {
        self.state
    }

    /// The transport (e.g. to inspect an emulator).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The UI's cable forces, N, cable order as in `motor_ids`, stamped `now`.
    /// Any value is accepted; clamping happens in [`Bridge::cycle`]. Missing
    /// entries (fewer forces than motors) mean the pretension; extra ones are
    /// ignored.
    pub fn set_forces(&mut self, forces_n: impl AsRef<[f64]>, now: Duration) {
        let f = forces_n.as_ref();
        for (k, sp) in self.setpoint_n.iter_mut().enumerate() {
            *sp = f.get(k).copied().unwrap_or(0.0);
        }
        self.setpoint_at = Some(now);
    }

    /// Number of motors (= cables).
    pub fn motors(&self) -> usize {
        self.motors.len()
    }

    /// Arms: from the next cycle on, currents are sent. Requires every motor
    /// to answer, with its status read, no error bit and a temperature within
    /// the limit. Clears an emergency-stop latch. On V3.5 sends 0xB3 first.
    /// Setpoints count as fresh from `now`; forces ramp from 0 at the slew
    /// limit.
    pub fn arm(&mut self, now: Duration) -> Result<(), ArmError> {
        let result = self.check_armable();
        if let Err(e) = &result {
            self.disarm_reason = Some(e.to_string());
            return result;
        }
        if self.cfg.protocol == Protocol::V3_5 {
            let timeout_ms = self.cfg.comm_timeout_ms;
            for i in 0..self.motors.len() {
                self.send_request(i, Request::SetCommTimeout { timeout_ms });
            }
        }
        self.estop_latched = false;
        self.off_repeats = 0;
        self.disarm_reason = None;
        self.state = BridgeState::Armed;
        self.watchdog = WatchdogStage::Fresh;
        self.setpoint_at = Some(now);
        for m in &mut self.motors {
            m.commanded_force_n = 0.0;
            m.commanded_current_a = 0.0;
        }
        Ok(())
    }

    fn check_armable(&self) -> Result<(), ArmError> {
        if let Some(e) = &self.fatal {
            return Err(ArmError::ProtocolMismatch(e.to_string()));
        }
        let missing: Vec<u8> = self
            .motors
            .iter()
            .filter(|m| !m.online(self.cfg.max_missed_replies))
            .map(|m| m.id)
            .collect();
        if !missing.is_empty() {
            return Err(ArmError::NotConnected { missing });
        }
        for m in &self.motors {
            let Some(status) = m.status else {
                return Err(ArmError::StatusUnknown { id: m.id });
            };
            if status.errors.any() {
                return Err(ArmError::MotorFault {
                    id: m.id,
                    errors: status.errors.describe(),
                });
            }
            if let Some(t) = m.temperature_c()
                && f64::from(t) > self.cfg.max_temperature_c
            {
                return Err(ArmError::OverTemperature {
                    id: m.id,
                    temperature_c: t,
                    limit_c: self.cfg.max_temperature_c,
                });
            }
        }
        Ok(())
    }

    /// Disarms on the user's request: 0x80 to every motor.
    pub fn disarm(&mut self) {
        self.disarm_with("disarmed by the user".to_owned());
    }

    /// Emergency stop: 0x80 to every motor now, latched until [`Bridge::arm`].
    pub fn emergency_stop(&mut self) {
        self.estop_latched = true;
        self.send_off_all();
        self.enter_disarmed("emergency stop".to_owned());
    }

    /// Sends 0x80 to every motor, ignoring errors (best effort).
    fn send_off_all(&mut self) {
        for i in 0..self.motors.len() {
            self.send_request(i, Request::MotorOff);
        }
    }

    fn enter_disarmed(&mut self, reason: String) {
        if self.state == BridgeState::Armed {
            self.state = BridgeState::Connected;
        }
        for m in &mut self.motors {
            m.commanded_force_n = 0.0;
            m.commanded_current_a = 0.0;
        }
        self.off_repeats = OFF_REPEAT_CYCLES;
        self.disarm_reason = Some(reason);
    }

    fn disarm_with(&mut self, reason: String) {
        self.send_off_all();
        self.enter_disarmed(reason);
    }

    fn send_request(&mut self, i: usize, req: Request) -> bool {
        let id = self.motors[i].id;
        let frame = match encode_request(self.cfg.protocol, id, req) {
            Ok(f) => f,
            Err(e) => {
                // Unreachable with a validated config; recorded, never a panic.
                self.record_bus_error(e.to_string());
                return false;
            }
        };
        match self.transport.send(&frame) {
            Ok(()) => true,
            Err(e) => {
                self.record_bus_error(e.to_string());
                false
            }
        }
    }

    fn record_bus_error(&mut self, e: String) {
        self.bus_errors += 1;
        self.last_bus_error = Some(e);
    }

    fn handle_frame(&mut self, frame: Frame) {
        match decode_reply(self.cfg.protocol, &frame) {
            Ok((id, reply)) => {
                let Some(m) = self.motors.iter_mut().find(|m| m.id == id) else {
                    self.unexpected_frames += 1;
                    return;
                };
                self.protocol_confirmed = true;
                if let Reply::Torque(fb) | Reply::Status2(fb) = &reply {
                    m.fresh = true;
                    m.feedback_sampled_at = Some(m.sent_at);
                    let turn = match self.cfg.protocol {
                        Protocol::V1_62 => Some(self.cfg.encoder_gear_ratio),
                        Protocol::V3_5 => None,
                    };
                    m.unwrap.update(fb.position.as_rad(), turn);
                }
                m.replied = true;
                m.ever_replied = true;
                m.missed = 0;
                m.last_reply_at = Some(self.now);
                match reply {
                    Reply::Torque(fb) | Reply::Status2(fb) => m.feedback = Some(fb),
                    Reply::Status1(s) => m.status = Some(s),
                    Reply::MotorOff
                    | Reply::MotorStop
                    | Reply::MotorRun
                    | Reply::CommTimeout { .. } => {}
                }
            }
            // Only the first mismatch acts: answering every mismatched reply
            // with 0x80 would flood the bus (each 0x80 is answered again).
            Err(e @ DecodeError::ProtocolMismatch { .. })
                if !self.protocol_confirmed && self.fatal.is_none() =>
            {
                let reason = e.to_string();
                self.fatal = Some(e);
                self.send_off_all();
                self.enter_disarmed(reason);
                self.state = BridgeState::Disconnected;
            }
            Err(_) => self.unexpected_frames += 1,
        }
    }

    /// One bridge cycle at time `now` (monotonic; call every `cycle_ms`):
    /// read replies, check safety, compute and send commands, poll status.
    pub fn cycle(&mut self, now: Duration) {
        let period = self.cfg.cycle_period();
        let dt = match self.last_cycle {
            Some(t) => now.saturating_sub(t).min(period * MAX_DT_CYCLES),
            None => period,
        };
        self.now = now;
        self.last_cycle = Some(now);
        self.cycles += 1;
        for m in &mut self.motors {
            m.fresh = false;
        }

        // 1. Replies to what was sent before.
        for _ in 0..MAX_FRAMES_PER_CYCLE {
            match self.transport.try_recv() {
                Ok(Some(f)) => self.handle_frame(f),
                Ok(None) => break,
                Err(e) => {
                    self.record_bus_error(e.to_string());
                    break;
                }
            }
        }
        if self.fatal.is_some() {
            self.state = BridgeState::Disconnected;
            return;
        }

        // 2. Missed replies.
        for m in &mut self.motors {
            if m.awaiting && !m.replied {
                m.missed = m.missed.saturating_add(1);
            }
        }

        // 3. Safety and connectivity.
        let max_missed = self.cfg.max_missed_replies;
        let all_online = self.motors.iter().all(|m| m.online(max_missed));
        if self.state == BridgeState::Armed
            && let Some(reason) = self.fault_reason()
        {
            self.disarm_with(reason);
        }
        if self.state != BridgeState::Armed {
            self.state = if all_online {
                BridgeState::Connected
            } else {
                BridgeState::Disconnected
            };
        }

        // 4. Watchdog.
        let targets = self.watchdog_targets(now);

        // 5. Commands.
        if self.state == BridgeState::Armed {
            let step = self.cfg.slew_limit_n_per_s * dt.as_secs_f64();
            for (i, target) in targets.iter().enumerate() {
                let m = &mut self.motors[i];
                m.target_force_n = *target;
                let delta = (target - m.commanded_force_n).clamp(-step, step);
                m.commanded_force_n =
                    (m.commanded_force_n + delta).clamp(0.0, self.cfg.force_limit_n);
                m.commanded_current_a = self
                    .cfg
                    .current_for_force(m.commanded_force_n)
                    .clamp(0.0, self.cfg.current_limit_a);
            }
            for i in 0..self.motors.len() {
                let current_a = self.motors[i].commanded_current_a;
                self.send_main(i, Request::Torque { current_a });
            }
        } else {
            let off = self.estop_latched || self.off_repeats > 0;
            self.off_repeats = self.off_repeats.saturating_sub(1);
            for i in 0..self.motors.len() {
                let req = if off {
                    Request::MotorOff
                } else {
                    Request::ReadStatus2
                };
                self.send_main(i, req);
            }
        }

        // 6. Status 1: round-robin at status_poll_hz per motor; a motor whose
        //    status is unknown is asked every cycle.
        let n = self.motors.len();
        // A validated config keeps this at most 1/MIN_STATUS_POLL_HZ (10 s).
        let interval = Duration::try_from_secs_f64(1.0 / (self.cfg.status_poll_hz * n as f64))
            .unwrap_or(Duration::from_secs(10))
            .min(Duration::from_secs(10));
        let mut polled = vec![false; n];
        if now >= self.next_poll_at {
            let i = self.poll_index;
            self.send_request(i, Request::ReadStatus1);
            polled[i] = true;
            self.poll_index = (i + 1) % n;
            self.next_poll_at += interval;
            if self.next_poll_at <= now {
                self.next_poll_at = now + interval;
            }
        }
        for (i, was_polled) in polled.into_iter().enumerate() {
            if !was_polled && self.motors[i].status.is_none() {
                self.send_request(i, Request::ReadStatus1);
            }
        }
    }

    fn send_main(&mut self, i: usize, req: Request) {
        let sent = self.send_request(i, req);
        let now = self.now;
        let m = &mut self.motors[i];
        m.sent_at = now;
        m.awaiting = sent;
        m.replied = false;
    }

    fn fault_reason(&self) -> Option<String> {
        let max_missed = self.cfg.max_missed_replies;
        for m in &self.motors {
            if m.missed >= max_missed {
                return Some(format!(
                    "motor {} stopped answering ({} cycles without a reply)",
                    m.id, m.missed
                ));
            }
            if let Some(s) = m.status
                && s.errors.any()
            {
                return Some(format!("motor {} reports {}", m.id, s.errors.describe()));
            }
            if let Some(t) = m.temperature_c()
                && f64::from(t) > self.cfg.max_temperature_c
            {
                return Some(format!(
                    "motor {} over temperature: {} °C > limit {} °C",
                    m.id, t, self.cfg.max_temperature_c
                ));
            }
        }
        None
    }

    fn watchdog_targets(&mut self, now: Duration) -> Vec<f64> {
        let pre = self.cfg.pretension_n;
        let n = self.motors.len();
        if self.state != BridgeState::Armed {
            self.watchdog = WatchdogStage::Fresh;
            return vec![0.0; n];
        }
        let wd = self.cfg.watchdog_period();
        let age = self.setpoint_at.map(|t| now.saturating_sub(t));
        match age {
            Some(a) if a <= wd => {
                self.watchdog = WatchdogStage::Fresh;
                self.setpoint_n
                    .iter()
                    .map(|&f| {
                        if f.is_nan() {
                            pre
                        } else {
                            f.clamp(pre, self.cfg.force_limit_n)
                        }
                    })
                    .collect()
            }
            Some(a) if a <= 2 * wd => {
                self.watchdog = WatchdogStage::Pretension;
                vec![pre; n]
            }
            _ => {
                let ms = age.map_or(0, |a| a.as_millis());
                self.disarm_with(format!(
                    "watchdog: no setpoint from the UI for {ms} ms (limit {} ms)",
                    self.cfg.watchdog_ms
                ));
                self.watchdog = WatchdogStage::Tripped;
                vec![0.0; n]
            }
        }
    }

    /// This cycle's telemetry (see [`super::telemetry`]).
    pub fn telemetry(&self) -> TelemetryRow {
        let r = self.cfg.spool_radius_m;
        let p = self.cfg.protocol;
        let armed = self.state == BridgeState::Armed;
        let motors = self
            .motors
            .iter()
            .map(|m| {
                let sent_current_a =
                    match super::codec::torque_request_raw(p, m.commanded_current_a) {
                        Ok(raw) if armed => f64::from(raw) * p.request_amps_per_lsb(),
                        _ => 0.0,
                    };
                MotorTelemetry {
                    id: m.id,
                    commanded_force_n: m.commanded_force_n,
                    commanded_current_a: m.commanded_current_a,
                    sent_current_a,
                    sent_force_n: self.cfg.force_for_current(sent_current_a),
                    sample: match (m.fresh, m.feedback, m.feedback_sampled_at) {
                        (true, Some(fb), Some(at)) => Some(super::telemetry::MotorSample {
                            sampled_at: at,
                            measured_current_a: fb.current_a,
                            shaft_position_rad: fb.position.as_rad(),
                            shaft_speed_rad_s: fb.speed_rad_s,
                            temperature_c: f64::from(fb.temperature_c),
                            cable_displacement_m: m.unwrap.output_angle_rad().unwrap_or(0.0) * r,
                            cable_tension_n: self.cfg.force_for_current(fb.current_a),
                        }),
                        _ => None,
                    },
                }
            })
            .collect();
        TelemetryRow {
            t: self.now,
            state: self.state,
            watchdog: self.watchdog,
            motors,
        }
    }

    /// The state as the UI shows it.
    pub fn snapshot(&self) -> BridgeSnapshot {
        let max_missed = self.cfg.max_missed_replies;
        let motors = self
            .motors
            .iter()
            .map(|m| MotorSnapshot {
                id: m.id,
                online: m.online(max_missed),
                missed_replies: m.missed,
                last_reply_age: m.last_reply_at.map(|t| self.now.saturating_sub(t)),
                feedback: m.feedback,
                status: m.status,
                target_force_n: m.target_force_n,
                commanded_force_n: m.commanded_force_n,
                commanded_current_a: m.commanded_current_a,
                measured_force_n: m.feedback.map(|f| self.cfg.force_for_current(f.current_a)),
            })
            .collect();
        BridgeSnapshot {
            time: self.now,
            state: self.state,
            protocol: self.cfg.protocol,
            protocol_confirmed: self.protocol_confirmed,
            estop_latched: self.estop_latched,
            watchdog: self.watchdog,
            setpoint_age: self.setpoint_at.map(|t| self.now.saturating_sub(t)),
            disarm_reason: self.disarm_reason.clone(),
            fatal_error: self.fatal.as_ref().map(|e| e.to_string()),
            motors,
            cycles: self.cycles,
            unexpected_frames: self.unexpected_frames,
            bus_errors: self.bus_errors,
            last_bus_error: self.last_bus_error.clone(),
        }
    }
}

impl<T: Transport> Drop for Bridge<T> {
    /// Sends 0x80 to every motor (also while unwinding from a panic).
    fn drop(&mut self) {
        self.send_off_all();
    }
}

enum Command {
    SetForces(Vec<f64>, Instant),
    Arm,
    Disarm,
    EmergencyStop,
    Shutdown,
}

/// A bridge running in its own thread on the wall clock.
///
/// Dropping the handle (or [`BridgeHandle::shutdown`]) stops the thread, which
/// drops the bridge and so sends 0x80 to every motor. Call `shutdown` before
/// `std::process::exit`, which runs no destructors.
pub struct BridgeHandle {
    tx: Sender<Command>,
    slot: Arc<Latest<BridgeSnapshot>>,
    telemetry: TelemetryLog,
    thread: Option<JoinHandle<()>>,
}

impl BridgeHandle {
    /// Starts the bridge's thread (name `srcbot-hw-bridge`). Every cycle's
    /// telemetry goes to [`BridgeHandle::telemetry`].
    pub fn spawn<T: Transport + 'static>(bridge: Bridge<T>) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::channel();
        let slot = Arc::new(Latest::new(bridge.snapshot()));
        let thread_slot = Arc::clone(&slot);
        let telemetry = TelemetryLog::new();
        let thread_log = telemetry.clone();
        let thread = std::thread::Builder::new()
            .name("srcbot-hw-bridge".to_owned())
            .spawn(move || run(bridge, rx, thread_slot, thread_log))?;
        Ok(Self {
            tx,
            slot,
            telemetry,
            thread: Some(thread),
        })
    }

    /// The telemetry of every cycle since the thread started.
    pub fn telemetry(&self) -> TelemetryLog {
        self.telemetry.clone()
    }

    /// Sets the cable forces, N, one per motor in config order (stamped
    /// now; feeds the watchdog).
    pub fn set_forces(&self, forces_n: impl AsRef<[f64]>) {
        let _ = self.tx.send(Command::SetForces(
            forces_n.as_ref().to_vec(),
            Instant::now(),
        ));
    }
    /// Requests arming; a refusal shows in `snapshot().disarm_reason`.
    pub fn arm(&self) {
        let _ = self.tx.send(Command::Arm);
    }
    /// Requests disarming.
    pub fn disarm(&self) {
        let _ = self.tx.send(Command::Disarm);
    }
    /// Emergency stop (handled at the start of the next cycle, ≤ one period).
    pub fn emergency_stop(&self) {
        let _ = self.tx.send(Command::EmergencyStop);
    }
    /// The latest snapshot; never waits on the bus.
    pub fn snapshot(&self) -> BridgeSnapshot {
        let latest = self
            .slot
            .get()
            .expect("the slot is made holding a snapshot");
        (*latest).clone()
    }
    /// The slot the snapshots are published to (for another reader thread).
    pub fn snapshot_slot(&self) -> Arc<Latest<BridgeSnapshot>> {
        Arc::clone(&self.slot)
    }
    /// Stops the thread and waits for it: the motors get 0x80.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        let _ = self.tx.send(Command::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BridgeHandle {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run<T: Transport>(
    mut bridge: Bridge<T>,
    rx: Receiver<Command>,
    slot: Arc<Latest<BridgeSnapshot>>,
    log: TelemetryLog,
) {
    let start = Instant::now();
    let period = bridge.config().cycle_period();
    let mut next = start;
    loop {
        let now = start.elapsed();
        loop {
            match rx.try_recv() {
                Ok(Command::SetForces(f, at)) => {
                    bridge.set_forces(f, at.saturating_duration_since(start));
                }
                Ok(Command::Arm) => {
                    let _ = bridge.arm(now);
                }
                Ok(Command::Disarm) => bridge.disarm(),
                Ok(Command::EmergencyStop) => bridge.emergency_stop(),
                Ok(Command::Shutdown) | Err(TryRecvError::Disconnected) => return,
                Err(TryRecvError::Empty) => break,
            }
        }
        bridge.cycle(now);
        slot.publish(bridge.snapshot());
        log.push(bridge.telemetry());
        next += period;
        let after = Instant::now();
        if next > after {
            std::thread::sleep(next - after);
        } else {
            next = after;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hw::emulator::Emulator;
    use crate::hw::transport::{EmulatorTransport, lock_emulator};
    use std::sync::Mutex;

    fn _assert_send<T: Send>() {}
    #[test]
    fn snapshot_and_handle_are_send() {
        _assert_send::<BridgeSnapshot>();
        _assert_send::<BridgeHandle>();
        _assert_send::<Arc<Latest<BridgeSnapshot>>>();
    }

    /// The current clamp is a second line behind the config's consistency
    /// check, so it cannot be reached with a validated config: lower the
    /// limit behind the bridge's back and check the current still obeys it.
    #[test]
    fn current_is_clamped_even_if_force_limit_allows_more() {
        let cfg = HardwareConfig {
            force_limit_n: 100.0,
            current_limit_a: 5.0,
            slew_limit_n_per_s: 1e6,
            ..HardwareConfig::default()
        };
        let emu = Arc::new(Mutex::new(Emulator::new(Protocol::V1_62, &cfg.motor_ids)));
        let mut b = Bridge::new(cfg, EmulatorTransport::manual(emu.clone())).expect("valid");
        let mut t = Duration::ZERO;
        for _ in 0..3 {
            t += Duration::from_millis(2);
            lock_emulator(&emu).advance_to(t);
            b.cycle(t);
        }
        b.arm(t).expect("arm");
        b.cfg.current_limit_a = 0.5;
        b.set_forces([100.0; 3], t);
        for _ in 0..5 {
            t += Duration::from_millis(2);
            lock_emulator(&emu).advance_to(t);
            b.cycle(t);
        }
        let s = b.snapshot();
        for m in s.motors {
            assert_eq!(m.commanded_force_n, 100.0);
            assert_eq!(m.commanded_current_a, 0.5);
        }
    }
}
