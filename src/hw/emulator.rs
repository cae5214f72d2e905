//! In-process emulator of N RMD-X8 motors, byte for byte, in either protocol.
//!
//! Each motor is modelled as:
//! * q-axis current following the command with a first-order lag
//!   (time constant [`MotorModel::current_time_constant_s`]), saturating at
//!   the driver's hardware limit;
//! * the output shaft (inertia `J`) driving a spool of radius `r` that winds a
//!   cable; the cable behaves like a spring-damper that only pulls:
//!   `T = max(0, k·r·θ + c·r·ω)` when `r·θ > 0`, else 0;
//!   `J·dω/dt = Kt·η·I − r·T − b·ω`, integrated semi-implicitly in sub-steps of
//!   at most [`SUBSTEP`];
//! * temperature rising with I²: `C·dT/dt = I²·R − (T − T_ambient)/R_th`.
//!
//! With a [`CablePlant`] attached ([`Emulator::attach_plant`]) the spring is
//! replaced by a simulated robot: motor `i` (in ID-list order) winds the
//! plant's cable `i`, its current follows the drive's target at once (no
//! current-loop lag: the plant models its drives, [`CablePlant::drive`]),
//! its pull `max(0, Kt·η·I)/r` drives the robot, and its
//! output angle and speed are the robot's taken-in cable length and rate over
//! the spool radius. A plant that fails leaves every motor silent (no more
//! replies, as if the rig lost power), so the bridge disarms; the reason is
//! kept in [`Emulator::plant_error`].
//!
//! Commands: 0xA1 sets the current and runs the motor; 0x80 turns it off;
//! 0x81 stops it (V1.62: until 0x88; V3.5: until the next 0xA1); 0xB3 (V3.5)
//! arms a communication-loss timeout: when no frame reaches the motor for that
//! long, it cuts output until the next 0xA1. 0x9A/0x9C only read.
//!
//! Time is explicit: [`Emulator::advance_to`] moves the clock, so tests are
//! exact. Replies are due [`Emulator::latency`] (plus any injected delay) after
//! the request.

use std::collections::VecDeque;
use std::time::Duration;

use super::codec::{
    Feedback, Frame, MotorErrors, Position, Protocol, Reply, Request, Status1,
    V1_62_ENCODER_COUNTS, decode_request, encode_reply,
};
use super::plant::{CablePlant, PlantError};

/// Longest physics sub-step.
pub const SUBSTEP: Duration = Duration::from_micros(50);
/// Most frames kept in the received-frame log (oldest dropped first).
pub const LOG_CAPACITY: usize = 200_000;

/// Physical parameters of one emulated motor and its cable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorModel {
    /// Torque constant at the output, N·m/A (default 2.09, RMD-X8 V2).
    pub torque_constant_nm_per_a: f64,
    /// Gearbox/spool efficiency, 0..1 (default 0.85).
    pub efficiency: f64,
    /// Gear ratio motor:output (default 9); sets the V1.62 encoder count.
    pub gear_ratio: f64,
    /// Current loop time constant, s (default 0.5 ms).
    pub current_time_constant_s: f64,
    /// Driver's hardware current limit, A (default 33).
    pub max_current_a: f64,
    /// Output-side inertia incl. spool, kg·m² (default 2e-3).
    pub inertia_kg_m2: f64,
    /// Viscous friction at the output, N·m·s/rad (default 0.05).
    pub viscous_friction_nm_s_per_rad: f64,
    /// Spool radius, m (default 0.02).
    pub spool_radius_m: f64,
    /// Cable stiffness, N/m (default 2000).
    pub cable_stiffness_n_per_m: f64,
    /// Cable damping, N·s/m (default 20).
    pub cable_damping_n_s_per_m: f64,
    /// Winding resistance, Ω (default 0.3).
    pub winding_resistance_ohm: f64,
    /// Thermal resistance winding → ambient, K/W (default 2).
    pub thermal_resistance_k_per_w: f64,
    /// Thermal capacitance, J/K (default 300).
    pub thermal_capacitance_j_per_k: f64,
    /// Ambient and initial temperature, °C (default 25).
    pub ambient_c: f64,
    /// Motor's own over-temperature trip, °C (default 85): sets the error bit
    /// and cuts output.
    pub over_temperature_c: f64,
    /// Supply voltage reported by status 1, V (default 48).
    pub supply_voltage_v: f64,
}

impl Default for MotorModel {
    fn default() -> Self {
        Self {
            torque_constant_nm_per_a: 2.09,
            efficiency: 0.85,
            gear_ratio: 9.0,
            current_time_constant_s: 0.5e-3,
            max_current_a: 33.0,
            inertia_kg_m2: 2e-3,
            viscous_friction_nm_s_per_rad: 0.05,
            spool_radius_m: 0.02,
            cable_stiffness_n_per_m: 2000.0,
            cable_damping_n_s_per_m: 20.0,
            winding_resistance_ohm: 0.3,
            thermal_resistance_k_per_w: 2.0,
            thermal_capacitance_j_per_k: 300.0,
            ambient_c: 25.0,
            over_temperature_c: 85.0,
            supply_voltage_v: 48.0,
        }
    }
}

/// Injected faults of one motor. All default to "no fault".
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Drop this many upcoming replies (decrements per dropped reply).
    pub drop_next_replies: u32,
    /// Drop every n-th reply (n ≥ 1; 1 drops all).
    pub drop_every_nth: Option<u32>,
    /// Extra reply delay on top of the bus latency.
    pub extra_latency: Duration,
    /// Send replies with this ID instead of the protocol's reply ID.
    pub reply_id_override: Option<u16>,
    /// Error bits reported by status 1 (ORed with the motor's own).
    pub error_bits: MotorErrors,
    /// The motor stops answering entirely (it still obeys what it receives).
    pub silent: bool,
}

/// What the motor's driver is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveState {
    /// Output off (power-up, or after 0x80).
    Off,
    /// Following the current command.
    Running,
    /// Output stopped by 0x81.
    Stopped,
    /// Output cut by the V3.5 communication-loss timeout.
    CommLost,
}

/// One emulated motor.
#[derive(Clone, Debug)]
pub struct EmulatedMotor {
    id: u8,
    /// Physical parameters.
    pub model: MotorModel,
    /// Injected faults.
    pub faults: Faults,
    drive: DriveState,
    command_a: f64,
    /// With a plant: the current the loop aims at, A, after the plant's
    /// model of the drive ([`CablePlant::drive`]); the command otherwise.
    drive_target_a: Option<f64>,
    current_a: f64,
    speed_rad_s: f64,
    angle_rad: f64,
    temperature_c: f64,
    comm_timeout_ms: u32,
    last_frame_at: Duration,
    replies_attempted: u64,
    on_plant: bool,
}

impl EmulatedMotor {
    fn new(id: u8, model: MotorModel) -> Self {
        Self {
            id,
            model,
            faults: Faults::default(),
            drive: DriveState::Off,
            command_a: 0.0,
            drive_target_a: None,
            current_a: 0.0,
            speed_rad_s: 0.0,
            angle_rad: 0.0,
            temperature_c: model.ambient_c,
            comm_timeout_ms: 0,
            last_frame_at: Duration::ZERO,
            replies_attempted: 0,
            on_plant: false,
        }
    }

    /// Motor ID (1..=32).
    pub fn id(&self) -> u8 {
        self.id
    }
    /// Driver state.
    pub fn drive_state(&self) -> DriveState {
        self.drive
    }
    /// Last commanded current, A.
    pub fn command_a(&self) -> f64 {
        self.command_a
    }
    /// Actual q-axis current, A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }
    /// Output speed, rad/s.
    pub fn speed_rad_s(&self) -> f64 {
        self.speed_rad_s
    }
    /// Output angle, rad (0 at power-up, positive winds the cable in).
    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }
    /// Winding temperature, °C.
    pub fn temperature_c(&self) -> f64 {
        self.temperature_c
    }
    /// Overrides the winding temperature, °C (fault injection).
    pub fn set_temperature_c(&mut self, t: f64) {
        self.temperature_c = t;
    }
    /// The V3.5 communication-loss timeout now set, ms (0 = off).
    pub fn comm_timeout_ms(&self) -> u32 {
        self.comm_timeout_ms
    }
    /// Cable tension, N: the spring's, or with a plant the motor's pull.
    pub fn cable_tension_n(&self) -> f64 {
        if self.on_plant {
            return self.plant_pull_n();
        }
        let m = &self.model;
        let stretch = m.spool_radius_m * self.angle_rad;
        if stretch <= 0.0 {
            0.0
        } else {
            (m.cable_stiffness_n_per_m * stretch
                + m.cable_damping_n_s_per_m * m.spool_radius_m * self.speed_rad_s)
                .max(0.0)
        }
    }

    fn errors(&self) -> MotorErrors {
        let mut e = self.faults.error_bits;
        if self.temperature_c > self.model.over_temperature_c {
            e.over_temperature = true;
        }
        e
    }

    fn output_enabled(&self) -> bool {
        self.drive == DriveState::Running && !self.errors().over_temperature
    }

    /// The pull the command asks for, N (0 while the output is off).
    fn commanded_pull_n(&self) -> f64 {
        if !self.output_enabled() {
            return 0.0;
        }
        let m = &self.model;
        m.torque_constant_nm_per_a * m.efficiency * self.command_a / m.spool_radius_m
    }

    /// The pull on the cable when a plant holds its other end, N: the output
    /// torque over the spool radius, never negative (a cable only pulls).
    pub fn plant_pull_n(&self) -> f64 {
        let m = &self.model;
        (m.torque_constant_nm_per_a * m.efficiency * self.current_a / m.spool_radius_m).max(0.0)
    }

    /// Current loop and heating over `dt`, s.
    fn step_electrical(&mut self, dt: f64) {
        let m = self.model;
        let target = if self.output_enabled() {
            self.drive_target_a
                .unwrap_or(self.command_a)
                .clamp(-m.max_current_a, m.max_current_a)
        } else {
            0.0
        };
        // On a plant the drive is ideal (see `super::plant`): the current
        // follows at once, and a plant models its drives' dynamics itself.
        let alpha = if m.current_time_constant_s > 0.0 && !self.on_plant {
            1.0 - (-dt / m.current_time_constant_s).exp()
        } else {
            1.0
        };
        self.current_a += (target - self.current_a) * alpha;
        let heat_w = self.current_a * self.current_a * m.winding_resistance_ohm;
        let loss_w = (self.temperature_c - m.ambient_c) / m.thermal_resistance_k_per_w;
        self.temperature_c += dt * (heat_w - loss_w) / m.thermal_capacitance_j_per_k;
    }

    /// Shaft and spring cable over `dt`, s (no plant).
    fn step_spring(&mut self, dt: f64) {
        let m = self.model;
        let torque = m.torque_constant_nm_per_a * m.efficiency * self.current_a;
        let tension = self.cable_tension_n();
        let accel = (torque
            - m.spool_radius_m * tension
            - m.viscous_friction_nm_s_per_rad * self.speed_rad_s)
            / m.inertia_kg_m2;
        self.speed_rad_s += accel * dt;
        self.angle_rad += self.speed_rad_s * dt;
    }

    fn check_comm_timeout(&mut self, now: Duration) {
        if self.comm_timeout_ms > 0
            && self.drive == DriveState::Running
            && now.saturating_sub(self.last_frame_at)
                > Duration::from_millis(u64::from(self.comm_timeout_ms))
        {
            self.drive = DriveState::CommLost;
            self.command_a = 0.0;
        }
    }

    fn temperature_i8(&self) -> i8 {
        self.temperature_c.round().clamp(-128.0, 127.0) as i8
    }

    fn feedback_for(&self, protocol: Protocol) -> Feedback {
        let position = match protocol {
            Protocol::V1_62 => {
                // Rotor angle (output × gear ratio) as a 14-bit single-turn count.
                let turns = self.angle_rad * self.model.gear_ratio / std::f64::consts::TAU;
                let counts = (turns.rem_euclid(1.0) * f64::from(V1_62_ENCODER_COUNTS)).floor();
                Position::Encoder {
                    counts: (counts as u32 % u32::from(V1_62_ENCODER_COUNTS)) as u16,
                }
            }
            Protocol::V3_5 => Position::OutputAngle {
                rad: self.angle_rad,
            },
        };
        Feedback {
            temperature_c: self.temperature_i8(),
            current_a: self.current_a,
            speed_rad_s: self.speed_rad_s,
            position,
        }
    }

    /// Applies a request; returns the reply to send, if any.
    fn apply(&mut self, protocol: Protocol, req: Request, now: Duration) -> Option<Reply> {
        self.last_frame_at = now;
        match req {
            Request::Torque { current_a } => {
                self.command_a = current_a;
                match (self.drive, protocol) {
                    (DriveState::Stopped, Protocol::V1_62) => {}
                    _ => self.drive = DriveState::Running,
                }
                Some(Reply::Torque(self.feedback_for(protocol)))
            }
            Request::ReadStatus2 => Some(Reply::Status2(self.feedback_for(protocol))),
            Request::ReadStatus1 => Some(Reply::Status1(Status1 {
                temperature_c: self.temperature_i8(),
                voltage_v: self.model.supply_voltage_v,
                brake_released: match protocol {
                    Protocol::V1_62 => None,
                    Protocol::V3_5 => Some(self.drive == DriveState::Running),
                },
                errors: self.errors(),
            })),
            Request::MotorOff => {
                self.drive = DriveState::Off;
                self.command_a = 0.0;
                Some(Reply::MotorOff)
            }
            Request::MotorStop => {
                self.drive = DriveState::Stopped;
                Some(Reply::MotorStop)
            }
            Request::MotorRun => {
                if self.drive == DriveState::Stopped {
                    self.drive = DriveState::Running;
                }
                Some(Reply::MotorRun)
            }
            Request::SetCommTimeout { timeout_ms } => {
                self.comm_timeout_ms = timeout_ms;
                Some(Reply::CommTimeout { timeout_ms })
            }
        }
    }

    /// Whether the next reply gets through the injected faults.
    fn reply_passes(&mut self) -> bool {
        self.replies_attempted += 1;
        if self.faults.silent {
            return false;
        }
        if self.faults.drop_next_replies > 0 {
            self.faults.drop_next_replies -= 1;
            return false;
        }
        if let Some(n) = self.faults.drop_every_nth
            && n > 0
            && self.replies_attempted.is_multiple_of(u64::from(n))
        {
            return false;
        }
        true
    }
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    due: Duration,
    seq: u64,
    frame: Frame,
}

/// N emulated motors on one bus.
#[derive(Debug)]
pub struct Emulator {
    protocol: Protocol,
    motors: Vec<EmulatedMotor>,
    now: Duration,
    latency: Duration,
    outbox: VecDeque<Pending>,
    seq: u64,
    log: VecDeque<(Duration, Frame)>,
    ignored_frames: u64,
    plant: Option<Box<dyn CablePlant>>,
    plant_error: Option<PlantError>,
    pulls: Vec<f64>,
}

impl Emulator {
    /// Motors with the given IDs and the default [`MotorModel`].
    pub fn new(protocol: Protocol, ids: &[u8]) -> Self {
        Self::with_model(protocol, ids, MotorModel::default())
    }

    /// Motors with the given IDs, all with `model`.
    pub fn with_model(protocol: Protocol, ids: &[u8], model: MotorModel) -> Self {
        Self {
            protocol,
            motors: ids
                .iter()
                .map(|&id| EmulatedMotor::new(id, model))
                .collect(),
            now: Duration::ZERO,
            latency: Duration::from_micros(200),
            outbox: VecDeque::new(),
            seq: 0,
            log: VecDeque::new(),
            ignored_frames: 0,
            plant: None,
            plant_error: None,
            pulls: Vec::new(),
        }
    }

    /// Puts a simulated robot behind the motors (see the module docs): motor
    /// `i` winds cable `i`. Motors beyond the plant's cables keep their
    /// spring; cables beyond the motors are never pulled.
    pub fn attach_plant(&mut self, plant: Box<dyn CablePlant>) {
        let n = plant.cables();
        for (i, m) in self.motors.iter_mut().enumerate() {
            m.on_plant = i < n;
        }
        self.pulls = vec![0.0; n];
        self.plant = Some(plant);
        self.plant_error = None;
    }

    /// Whether a plant is attached.
    pub fn has_plant(&self) -> bool {
        self.plant.is_some()
    }

    /// Why the plant stopped, if it did.
    pub fn plant_error(&self) -> Option<&PlantError> {
        self.plant_error.as_ref()
    }

    /// The protocol the motors speak.
    pub fn protocol(&self) -> Protocol {
        self.protocol
    }
    /// Emulator time since power-up.
    pub fn now(&self) -> Duration {
        self.now
    }
    /// Bus + motor reply latency (default 200 µs).
    pub fn latency(&self) -> Duration {
        self.latency
    }
    /// Sets the reply latency.
    pub fn set_latency(&mut self, latency: Duration) {
        self.latency = latency;
    }
    /// All motors.
    pub fn motors(&self) -> &[EmulatedMotor] {
        &self.motors
    }
    /// One motor by ID.
    pub fn motor(&self, id: u8) -> Option<&EmulatedMotor> {
        self.motors.iter().find(|m| m.id == id)
    }
    /// One motor by ID, mutable (faults, model, temperature).
    pub fn motor_mut(&mut self, id: u8) -> Option<&mut EmulatedMotor> {
        self.motors.iter_mut().find(|m| m.id == id)
    }
    /// Faults of one motor, mutable.
    pub fn faults_mut(&mut self, id: u8) -> Option<&mut Faults> {
        self.motor_mut(id).map(|m| &mut m.faults)
    }
    /// Frames the emulator received, with the time they arrived.
    pub fn received(&self) -> impl Iterator<Item = &(Duration, Frame)> {
        self.log.iter()
    }
    /// Clears the received-frame log.
    pub fn clear_log(&mut self) {
        self.log.clear();
    }
    /// Frames received that no motor understood or was addressed by.
    pub fn ignored_frames(&self) -> u64 {
        self.ignored_frames
    }

    /// Advances the clock to `t` (no-op if `t` is not later), integrating
    /// every motor and applying communication-loss timeouts.
    pub fn advance_to(&mut self, t: Duration) {
        while self.now < t {
            let dt = (t - self.now).min(SUBSTEP);
            self.now += dt;
            let now = self.now;
            let h = dt.as_secs_f64();
            for m in &mut self.motors {
                m.check_comm_timeout(now);
            }
            self.drive_plant(now);
            for m in &mut self.motors {
                m.step_electrical(h);
                if !m.on_plant {
                    m.step_spring(h);
                }
            }
            self.step_plant(now);
        }
    }

    /// Lets the plant shape the drives' targets ([`CablePlant::drive`]).
    fn drive_plant(&mut self, now: Duration) {
        let Some(plant) = self.plant.as_mut() else {
            return;
        };
        if self.plant_error.is_some() {
            return;
        }
        let mut asked: Vec<f64> = self
            .motors
            .iter()
            .take(self.pulls.len())
            .map(EmulatedMotor::commanded_pull_n)
            .collect();
        plant.drive(now, &mut asked);
        for (m, pull) in self.motors.iter_mut().zip(asked) {
            if m.on_plant {
                let k = m.model.torque_constant_nm_per_a * m.model.efficiency;
                m.drive_target_a = (k > 0.0).then(|| pull * m.model.spool_radius_m / k);
            }
        }
    }

    /// Hands the motors' pulls to the plant, advances it to `now` and reads
    /// the cables back into the motors' shafts.
    fn step_plant(&mut self, now: Duration) {
        let Some(plant) = self.plant.as_mut() else {
            return;
        };
        if self.plant_error.is_some() {
            return;
        }
        for (k, pull) in self.pulls.iter_mut().enumerate() {
            *pull = self.motors.get(k).map_or(0.0, EmulatedMotor::plant_pull_n);
        }
        if let Err(e) = plant.advance_to(now, &self.pulls) {
            self.plant_error = Some(e);
            for m in &mut self.motors {
                m.faults.silent = true;
            }
            return;
        }
        for (k, m) in self.motors.iter_mut().enumerate() {
            if m.on_plant {
                let (len, rate) = plant.wound_in(k);
                let r = m.model.spool_radius_m;
                m.angle_rad = len / r;
                m.speed_rad_s = rate / r;
            }
        }
    }

    /// A frame arrives from the host at the current time.
    pub fn receive(&mut self, frame: Frame) {
        if self.log.len() >= LOG_CAPACITY {
            self.log.pop_front();
        }
        self.log.push_back((self.now, frame));
        let protocol = self.protocol;
        let Ok((id, req)) = decode_request(protocol, &frame) else {
            self.ignored_frames += 1;
            return;
        };
        let now = self.now;
        let latency = self.latency;
        let Some(motor) = self.motors.iter_mut().find(|m| m.id == id) else {
            self.ignored_frames += 1;
            return;
        };
        let Some(reply) = motor.apply(protocol, req, now) else {
            return;
        };
        if !motor.reply_passes() {
            return;
        }
        let Ok(mut out) = encode_reply(protocol, id, &reply) else {
            return;
        };
        if let Some(rid) = motor.faults.reply_id_override {
            out.id = rid;
        }
        let due = now + latency + motor.faults.extra_latency;
        self.seq += 1;
        let p = Pending {
            due,
            seq: self.seq,
            frame: out,
        };
        let pos = self
            .outbox
            .iter()
            .position(|q| (q.due, q.seq) > (p.due, p.seq))
            .unwrap_or(self.outbox.len());
        self.outbox.insert(pos, p);
    }

    /// The earliest reply due at or before now, if any.
    pub fn pop_due_reply(&mut self) -> Option<Frame> {
        if self.outbox.front().is_some_and(|p| p.due <= self.now) {
            self.outbox.pop_front().map(|p| p.frame)
        } else {
            None
        }
    }

    /// When the next queued reply is due.
    pub fn next_reply_due(&self) -> Option<Duration> {
        self.outbox.front().map(|p| p.due)
    }
}
