//! The hardware config file (TOML): motors, calibration, limits, timing.
//!
//! See `assets/hardware.toml` for a documented example and `docs/hardware.md`
//! for every key. Parsing rejects unknown keys; validation checks ranges and
//! consistency. Every error names the file, the line and what was expected.
//! A config that fails validation cannot build a bridge, so it arms nothing.

use std::collections::HashMap;
use std::fmt;
use std::ops::Range;
use std::path::Path;
use std::time::Duration;

use serde::Deserialize;
use toml::Spanned;

use super::codec::{MAX_MOTOR_ID, MIN_MOTOR_ID, Protocol, V1_62_ENCODER_COUNTS};

/// Default number of cables, hence motors (the SRC-Bot's three).
pub const CABLES: usize = 3;
/// Most motors (cables) one bridge drives.
pub const MAX_MOTORS: usize = 12;
/// Default [`HardwareConfig::encoder_gear_ratio`] (the RMD-X8's 9:1 gearbox).
pub const DEFAULT_ENCODER_GEAR_RATIO: f64 = 9.0;

/// Default [`HardwareConfig::slew_limit_n_per_s`], N/s.
pub const DEFAULT_SLEW_LIMIT_N_PER_S: f64 = 200.0;
/// Default [`HardwareConfig::pretension_n`], N.
pub const DEFAULT_PRETENSION_N: f64 = 2.0;
/// Default [`HardwareConfig::cycle_ms`], ms.
pub const DEFAULT_CYCLE_MS: u32 = 2;
/// Default [`HardwareConfig::watchdog_ms`], ms.
pub const DEFAULT_WATCHDOG_MS: u32 = 50;
/// Default [`HardwareConfig::status_poll_hz`], Hz.
pub const DEFAULT_STATUS_POLL_HZ: f64 = 10.0;
/// Smallest [`HardwareConfig::status_poll_hz`], Hz: each motor's error bits
/// are read at least every 10 s (a lower rate would leave a fault unseen for
/// longer, and its period would not fit a timer).
pub const MIN_STATUS_POLL_HZ: f64 = 0.1;
/// Smallest [`HardwareConfig::slew_limit_n_per_s`], N/s: below it a force
/// change of a few newtons would take minutes.
pub const MIN_SLEW_LIMIT_N_PER_S: f64 = 0.1;
/// Smallest [`HardwareConfig::spool_radius_m`], m: a thinner spool cannot
/// wind a cable, and the force-to-current factor `r/(Kt·η)` would round
/// every command to no current.
pub const MIN_SPOOL_RADIUS_M: f64 = 1e-3;
/// Largest [`HardwareConfig::torque_constant_nm_per_a`], N·m/A: ten times
/// the largest RMD-X actuators' (X15 ≈ 10 N·m/A at the output).
pub const MAX_TORQUE_CONSTANT_NM_PER_A: f64 = 100.0;
/// Default [`HardwareConfig::max_temperature_c`], °C.
pub const DEFAULT_MAX_TEMPERATURE_C: f64 = 70.0;
/// Default [`HardwareConfig::max_missed_replies`].
pub const DEFAULT_MAX_MISSED_REPLIES: u32 = 5;
/// Default [`HardwareConfig::comm_timeout_ms`], ms.
pub const DEFAULT_COMM_TIMEOUT_MS: u32 = 20;

/// Validated hardware configuration. Build it with [`HardwareConfig::load`] or
/// [`HardwareConfig::from_toml_str`]; a hand-built value is re-validated by
/// the bridge.
#[derive(Clone, Debug, PartialEq)]
pub struct HardwareConfig {
    /// Protocol generation of the motors (`v1_62` | `v3_5`). Required.
    pub protocol: Protocol,
    /// Motor CAN IDs (1..=32), one per cable, cable 1 first (motor
    /// `motor_ids[k - 1]` winds cable k); distinct; as many as `cables`
    /// (1..=12, default 3). Required.
    pub motor_ids: Vec<u8>,
    /// V1.62 only: encoder turns per output turn (the encoder sits on the
    /// rotor, before the gearbox), used to turn encoder counts into cable
    /// displacement. Default 9; in [1, 100].
    pub encoder_gear_ratio: f64,
    /// Spool radius, m. Required; in (0, 0.5].
    pub spool_radius_m: f64,
    /// Torque constant at the output shaft, N·m/A. Required; > 0
    /// (RMD-X8 V2: about 2.09).
    pub torque_constant_nm_per_a: f64,
    /// Drive-train efficiency, in (0, 1]. Required.
    pub efficiency: f64,
    /// Largest current ever commanded, A. Required; in (0, 32].
    pub current_limit_a: f64,
    /// Largest cable force ever commanded, N. Required; > 0, and its current
    /// `F·r/(Kt·η)` must not exceed `current_limit_a`.
    pub force_limit_n: f64,
    /// Largest rate of change of a commanded cable force, N/s. Default 200.
    pub slew_limit_n_per_s: f64,
    /// Smallest cable force while armed, N. Default 2; in [0, force_limit_n).
    pub pretension_n: f64,
    /// Bridge cycle period, ms. Default 2; in 1..=100.
    pub cycle_ms: u32,
    /// UI setpoints older than this are stale, ms. Default 50;
    /// at least 2 cycles. Stale for 1× → pretension; 2× → motors off.
    pub watchdog_ms: u32,
    /// Status-1 (0x9A) poll rate per motor, Hz. Default 10; the three motors
    /// together may not exceed one poll per cycle.
    pub status_poll_hz: f64,
    /// Temperature above which the bridge disarms, °C. Default 70; in (0, 120].
    pub max_temperature_c: f64,
    /// Consecutive cycles without a reply after which a motor is lost.
    /// Default 5; in 1..=1000.
    pub max_missed_replies: u32,
    /// V3.5 communication-loss timeout set at arming (0xB3), ms. Default 20;
    /// at least 2 cycles, at most 60000. Ignored on V1.62.
    pub comm_timeout_ms: u32,
}

impl Default for HardwareConfig {
    /// The documented default of `assets/hardware.toml`: RMD-X8 V2 on V1.62,
    /// IDs 1, 2, 3, 20 mm spools, 50 N force limit, 2 A current limit.
    fn default() -> Self {
        Self {
            protocol: Protocol::V1_62,
            motor_ids: vec![1, 2, 3],
            encoder_gear_ratio: DEFAULT_ENCODER_GEAR_RATIO,
            spool_radius_m: 0.02,
            torque_constant_nm_per_a: 2.09,
            efficiency: 0.85,
            current_limit_a: 2.0,
            force_limit_n: 50.0,
            slew_limit_n_per_s: DEFAULT_SLEW_LIMIT_N_PER_S,
            pretension_n: DEFAULT_PRETENSION_N,
            cycle_ms: DEFAULT_CYCLE_MS,
            watchdog_ms: DEFAULT_WATCHDOG_MS,
            status_poll_hz: DEFAULT_STATUS_POLL_HZ,
            max_temperature_c: DEFAULT_MAX_TEMPERATURE_C,
            max_missed_replies: DEFAULT_MAX_MISSED_REPLIES,
            comm_timeout_ms: DEFAULT_COMM_TIMEOUT_MS,
        }
    }
}

/// What kind of config error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigErrorKind {
    /// The file could not be read.
    Io,
    /// Not TOML, an unknown key, a missing key or a value of the wrong type.
    Syntax,
    /// A value out of range or inconsistent with another.
    Invalid,
}

/// A config error, naming the file, the line (when known) and the key.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// File name (or `<config>` for a hand-built config).
    pub file: String,
    /// 1-based line, when the error has a position.
    pub line: Option<usize>,
    /// The key at fault, when known.
    pub key: Option<String>,
    /// Kind of error.
    pub kind: ConfigErrorKind,
    /// What was wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        write!(f, ": ")?;
        if let Some(key) = &self.key {
            write!(f, "`{key}`: ")?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for ConfigError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    protocol: Spanned<Protocol>,
    motor_ids: Spanned<Vec<Spanned<i64>>>,
    cables: Option<Spanned<i64>>,
    encoder_gear_ratio: Option<Spanned<f64>>,
    spool_radius_m: Spanned<f64>,
    torque_constant_nm_per_a: Spanned<f64>,
    efficiency: Spanned<f64>,
    current_limit_a: Spanned<f64>,
    force_limit_n: Spanned<f64>,
    slew_limit_n_per_s: Option<Spanned<f64>>,
    pretension_n: Option<Spanned<f64>>,
    cycle_ms: Option<Spanned<i64>>,
    watchdog_ms: Option<Spanned<i64>>,
    status_poll_hz: Option<Spanned<f64>>,
    max_temperature_c: Option<Spanned<f64>>,
    max_missed_replies: Option<Spanned<i64>>,
    comm_timeout_ms: Option<Spanned<i64>>,
}

/// Spans of keys (and of `motor_ids[i]` as `motor_ids.i`) in the source.
type Spans = HashMap<String, Range<usize>>;

/// Three decimals for ordinary magnitudes, a short scientific form for
/// extreme ones (never hundreds of digits).
fn fixed3(v: f64) -> String {
    crate::text::fmt(v, crate::text::Num::Fixed3)
}

fn line_of(text: &str, offset: usize) -> usize {
    crate::files::line_col(text, offset).0
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    spans: &'a Spans,
}

impl Ctx<'_> {
    fn err(&self, key: &str, message: String) -> ConfigError {
        let line = self.spans.get(key).map(|s| line_of(self.text, s.start));
        let key = key.split('.').next().unwrap_or(key).to_owned();
        ConfigError {
            file: self.file.to_owned(),
            line,
            key: Some(key),
            kind: ConfigErrorKind::Invalid,
            message,
        }
    }
}

fn int_field(
    ctx: &Ctx<'_>,
    key: &str,
    v: Option<Spanned<i64>>,
    default: u32,
    spans: &mut Spans,
) -> Result<u32, ConfigError> {
    match v {
        None => Ok(default),
        Some(s) => {
            spans.insert(key.to_owned(), s.span());
            let x = *s.get_ref();
            u32::try_from(x).map_err(|_| {
                let c = Ctx { spans, ..*ctx };
                c.err(key, format!("expected a non-negative integer, got {x}"))
            })
        }
    }
}

fn float_field(key: &str, v: Option<Spanned<f64>>, default: f64, spans: &mut Spans) -> f64 {
    match v {
        None => default,
        Some(s) => {
            spans.insert(key.to_owned(), s.span());
            s.into_inner()
        }
    }
}

/// The smallest changes a motor's replies resolve, in cable terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorResolution {
    /// Cable displacement per step of the reported angle, m: the spool
    /// radius times one encoder count at the output (V1.62: 2π / (16384 ×
    /// `encoder_gear_ratio`)) or one degree of output angle (V3.5).
    pub cable_len_m: f64,
    /// Cable tension per step of the reported current, N: `Kt·η/r` times
    /// the reply's current step (V1.62: 33/2048 A; V3.5: 0.01 A).
    pub tension_n: f64,
}

impl HardwareConfig {
    /// How finely the motors' replies resolve cable length and tension.
    pub fn sensor_resolution(&self) -> SensorResolution {
        let angle_rad = match self.protocol {
            Protocol::V1_62 => {
                2.0 * std::f64::consts::PI
                    / (f64::from(V1_62_ENCODER_COUNTS) * self.encoder_gear_ratio)
            }
            Protocol::V3_5 => 1f64.to_radians(),
        };
        SensorResolution {
            cable_len_m: angle_rad * self.spool_radius_m,
            tension_n: self.protocol.reply_amps_per_lsb()
                * self.torque_constant_nm_per_a
                * self.efficiency
                / self.spool_radius_m,
        }
    }

    /// Reads, parses and validates a config file: a regular file of at most
    /// [`crate::files::MAX_INPUT_BYTES`] (a FIFO or a device is refused
    /// without being opened, so loading never waits).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = crate::files::read_regular_input(path).map_err(|e| ConfigError {
            file: file.clone(),
            line: None,
            key: None,
            kind: ConfigErrorKind::Io,
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &file)
    }

    /// Parses and validates config text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError {
            file: file.to_owned(),
            line: e.span().map(|s| line_of(text, s.start)),
            key: None,
            kind: ConfigErrorKind::Syntax,
            message: crate::text::plain_words(e.message().trim()),
        })?;
        let mut spans = Spans::new();
        let empty = Spans::new();
        let ctx0 = Ctx {
            file,
            text,
            spans: &empty,
        };
        for (k, s) in [
            ("protocol", raw.protocol.span()),
            ("motor_ids", raw.motor_ids.span()),
            ("spool_radius_m", raw.spool_radius_m.span()),
            (
                "torque_constant_nm_per_a",
                raw.torque_constant_nm_per_a.span(),
            ),
            ("efficiency", raw.efficiency.span()),
            ("current_limit_a", raw.current_limit_a.span()),
            ("force_limit_n", raw.force_limit_n.span()),
        ] {
            spans.insert(k.to_owned(), s);
        }
        let ids = raw.motor_ids.into_inner();
        for (i, id) in ids.iter().enumerate() {
            spans.insert(format!("motor_ids.{i}"), id.span());
        }
        let cables = match &raw.cables {
            None => CABLES,
            Some(c) => {
                spans.insert("cables".to_owned(), c.span());
                let v = *c.get_ref();
                match usize::try_from(v) {
                    Ok(n) if (1..=MAX_MOTORS).contains(&n) => n,
                    _ => {
                        let c = Ctx {
                            spans: &spans,
                            ..ctx0
                        };
                        return Err(c.err(
                            "cables",
                            format!("expected 1..={MAX_MOTORS} cables, got {v}"),
                        ));
                    }
                }
            }
        };
        if ids.len() != cables {
            let c = Ctx {
                spans: &spans,
                ..ctx0
            };
            return Err(c.err(
                "motor_ids",
                format!(
                    "expected exactly {cables} motor IDs (one per cable{}), got {}",
                    if raw.cables.is_some() {
                        ", as `cables` says"
                    } else {
                        "; set `cables` for another count"
                    },
                    ids.len()
                ),
            ));
        }
        let mut motor_ids = vec![0u8; cables];
        for (i, id) in ids.iter().enumerate() {
            let v = *id.get_ref();
            motor_ids[i] = match u8::try_from(v) {
                Ok(x) => x,
                Err(_) => {
                    let c = Ctx {
                        spans: &spans,
                        ..ctx0
                    };
                    return Err(c.err(
                        &format!("motor_ids.{i}"),
                        format!("motor ID {v} is outside {MIN_MOTOR_ID}..={MAX_MOTOR_ID}"),
                    ));
                }
            };
        }
        let cfg = HardwareConfig {
            protocol: raw.protocol.into_inner(),
            motor_ids,
            encoder_gear_ratio: float_field(
                "encoder_gear_ratio",
                raw.encoder_gear_ratio,
                DEFAULT_ENCODER_GEAR_RATIO,
                &mut spans,
            ),
            spool_radius_m: raw.spool_radius_m.into_inner(),
            torque_constant_nm_per_a: raw.torque_constant_nm_per_a.into_inner(),
            efficiency: raw.efficiency.into_inner(),
            current_limit_a: raw.current_limit_a.into_inner(),
            force_limit_n: raw.force_limit_n.into_inner(),
            slew_limit_n_per_s: float_field(
                "slew_limit_n_per_s",
                raw.slew_limit_n_per_s,
                DEFAULT_SLEW_LIMIT_N_PER_S,
                &mut spans,
            ),
            pretension_n: float_field(
                "pretension_n",
                raw.pretension_n,
                DEFAULT_PRETENSION_N,
                &mut spans,
            ),
            cycle_ms: int_field(
                &ctx0,
                "cycle_ms",
                raw.cycle_ms,
                DEFAULT_CYCLE_MS,
                &mut spans,
            )?,
            watchdog_ms: int_field(
                &ctx0,
                "watchdog_ms",
                raw.watchdog_ms,
                DEFAULT_WATCHDOG_MS,
                &mut spans,
            )?,
            status_poll_hz: float_field(
                "status_poll_hz",
                raw.status_poll_hz,
                DEFAULT_STATUS_POLL_HZ,
                &mut spans,
            ),
            max_temperature_c: float_field(
                "max_temperature_c",
                raw.max_temperature_c,
                DEFAULT_MAX_TEMPERATURE_C,
                &mut spans,
            ),
            max_missed_replies: int_field(
                &ctx0,
                "max_missed_replies",
                raw.max_missed_replies,
                DEFAULT_MAX_MISSED_REPLIES,
                &mut spans,
            )?,
            comm_timeout_ms: int_field(
                &ctx0,
                "comm_timeout_ms",
                raw.comm_timeout_ms,
                DEFAULT_COMM_TIMEOUT_MS,
                &mut spans,
            )?,
        };
        cfg.validate_in(&Ctx {
            file,
            text,
            spans: &spans,
        })?;
        Ok(cfg)
    }

    /// Validates a config built in code (errors carry no line).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let spans = Spans::new();
        self.validate_in(&Ctx {
            file: "<config>",
            text: "",
            spans: &spans,
        })
    }

    fn validate_in(&self, ctx: &Ctx<'_>) -> Result<(), ConfigError> {
        if !(1..=MAX_MOTORS).contains(&self.motor_ids.len()) {
            return Err(ctx.err(
                "motor_ids",
                format!(
                    "expected 1..={MAX_MOTORS} motor IDs (one per cable), got {}",
                    self.motor_ids.len()
                ),
            ));
        }
        if !(self.encoder_gear_ratio.is_finite()
            && (1.0..=100.0).contains(&self.encoder_gear_ratio))
        {
            return Err(ctx.err(
                "encoder_gear_ratio",
                format!(
                    "expected encoder turns per output turn in [1, 100], got {}",
                    crate::text::num(self.encoder_gear_ratio)
                ),
            ));
        }
        for (i, &id) in self.motor_ids.iter().enumerate() {
            let key = format!("motor_ids.{i}");
            if !(MIN_MOTOR_ID..=MAX_MOTOR_ID).contains(&id) {
                return Err(ctx.err(
                    &key,
                    format!("motor ID {id} is outside {MIN_MOTOR_ID}..={MAX_MOTOR_ID}"),
                ));
            }
            if self.motor_ids[..i].contains(&id) {
                return Err(ctx.err(
                    &key,
                    format!("motor ID {id} appears twice; each cable needs its own motor"),
                ));
            }
        }
        let positive = |key: &str, v: f64, unit: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ctx.err(
                    key,
                    format!(
                        "expected a positive number ({unit}), got {}",
                        crate::text::num(v)
                    ),
                ))
            }
        };
        positive("spool_radius_m", self.spool_radius_m, "m")?;
        if self.spool_radius_m > 0.5 {
            return Err(ctx.err(
                "spool_radius_m",
                format!(
                    "expected at most 0.5 m (is it in mm?), got {}",
                    crate::text::num(self.spool_radius_m)
                ),
            ));
        }
        if self.spool_radius_m < MIN_SPOOL_RADIUS_M {
            return Err(ctx.err(
                "spool_radius_m",
                format!(
                    "expected at least {MIN_SPOOL_RADIUS_M} m (a 1 mm spool), got {}",
                    crate::text::num(self.spool_radius_m)
                ),
            ));
        }
        positive(
            "torque_constant_nm_per_a",
            self.torque_constant_nm_per_a,
            "N·m/A",
        )?;
        if self.torque_constant_nm_per_a > MAX_TORQUE_CONSTANT_NM_PER_A {
            return Err(ctx.err(
                "torque_constant_nm_per_a",
                format!(
                    "expected at most {MAX_TORQUE_CONSTANT_NM_PER_A} N·m/A (RMD-X8 V2: about 2.09), got {}",
                    crate::text::num(self.torque_constant_nm_per_a)
                ),
            ));
        }
        if !(self.efficiency.is_finite() && self.efficiency > 0.0 && self.efficiency <= 1.0) {
            return Err(ctx.err(
                "efficiency",
                format!(
                    "expected a value in (0, 1], got {}",
                    crate::text::num(self.efficiency)
                ),
            ));
        }
        positive("current_limit_a", self.current_limit_a, "A")?;
        let max_a = self.protocol.max_request_current_a().min(32.0);
        if self.current_limit_a > max_a {
            return Err(ctx.err(
                "current_limit_a",
                format!(
                    "expected at most {max_a} A (the motor's peak current), got {}",
                    crate::text::num(self.current_limit_a)
                ),
            ));
        }
        positive("force_limit_n", self.force_limit_n, "N")?;
        let needed = self.current_for_force(self.force_limit_n);
        if needed > self.current_limit_a + 1e-12 {
            return Err(ctx.err(
                "force_limit_n",
                format!(
                    "{} N needs {} A (F·r/(Kt·η)), above current_limit_a = {} A; \
                     lower force_limit_n to at most {} N or raise current_limit_a",
                    crate::text::num(self.force_limit_n),
                    fixed3(needed),
                    crate::text::num(self.current_limit_a),
                    fixed3(self.force_for_current(self.current_limit_a))
                ),
            ));
        }
        positive("slew_limit_n_per_s", self.slew_limit_n_per_s, "N/s")?;
        if self.slew_limit_n_per_s < MIN_SLEW_LIMIT_N_PER_S {
            return Err(ctx.err(
                "slew_limit_n_per_s",
                format!(
                    "expected at least {MIN_SLEW_LIMIT_N_PER_S} N/s, got {}",
                    crate::text::num(self.slew_limit_n_per_s)
                ),
            ));
        }
        if !(self.pretension_n.is_finite()
            && self.pretension_n >= 0.0
            && self.pretension_n < self.force_limit_n)
        {
            return Err(ctx.err(
                "pretension_n",
                format!(
                    "expected a value in [0, force_limit_n = {}) N, got {}",
                    crate::text::num(self.force_limit_n),
                    crate::text::num(self.pretension_n)
                ),
            ));
        }
        if !(1..=100).contains(&self.cycle_ms) {
            return Err(ctx.err(
                "cycle_ms",
                format!("expected 1..=100 ms, got {}", self.cycle_ms),
            ));
        }
        let two_cycles = 2 * self.cycle_ms;
        if self.watchdog_ms < two_cycles || self.watchdog_ms > 10_000 {
            return Err(ctx.err(
                "watchdog_ms",
                format!(
                    "expected {two_cycles}..=10000 ms (at least two cycles), got {}",
                    self.watchdog_ms
                ),
            ));
        }
        positive("status_poll_hz", self.status_poll_hz, "Hz")?;
        if self.status_poll_hz < MIN_STATUS_POLL_HZ {
            return Err(ctx.err(
                "status_poll_hz",
                format!(
                    "expected at least {MIN_STATUS_POLL_HZ} Hz (error bits read every 10 s), got {}",
                    crate::text::num(self.status_poll_hz)
                ),
            ));
        }
        let motors = self.motor_ids.len();
        let max_hz = 1000.0 / f64::from(self.cycle_ms) / motors as f64;
        if self.status_poll_hz > max_hz {
            return Err(ctx.err(
                "status_poll_hz",
                format!(
                    "expected at most {max_hz:.1} Hz (one status poll per cycle for {motors} motors), got {}",
                    crate::text::num(self.status_poll_hz)
                ),
            ));
        }
        if !(self.max_temperature_c.is_finite()
            && self.max_temperature_c > 0.0
            && self.max_temperature_c <= 120.0)
        {
            return Err(ctx.err(
                "max_temperature_c",
                format!(
                    "expected a value in (0, 120] °C, got {}",
                    crate::text::num(self.max_temperature_c)
                ),
            ));
        }
        if !(1..=1000).contains(&self.max_missed_replies) {
            return Err(ctx.err(
                "max_missed_replies",
                format!("expected 1..=1000, got {}", self.max_missed_replies),
            ));
        }
        if self.comm_timeout_ms < two_cycles || self.comm_timeout_ms > 60_000 {
            return Err(ctx.err(
                "comm_timeout_ms",
                format!(
                    "expected {two_cycles}..=60000 ms (at least two cycles), got {}",
                    self.comm_timeout_ms
                ),
            ));
        }
        Ok(())
    }

    /// Current for a cable force: `I = F·r/(Kt·η)`, A (no clamping).
    pub fn current_for_force(&self, force_n: f64) -> f64 {
        force_n * self.spool_radius_m / (self.torque_constant_nm_per_a * self.efficiency)
    }

    /// Cable force for a current: `F = I·Kt·η/r`, N (no clamping).
    pub fn force_for_current(&self, current_a: f64) -> f64 {
        current_a * self.torque_constant_nm_per_a * self.efficiency / self.spool_radius_m
    }

    /// Cycle period.
    pub fn cycle_period(&self) -> Duration {
        Duration::from_millis(u64::from(self.cycle_ms))
    }

    /// Number of motors (= cables).
    pub fn motors(&self) -> usize {
        self.motor_ids.len()
    }

    /// Watchdog period.
    pub fn watchdog_period(&self) -> Duration {
        Duration::from_millis(u64::from(self.watchdog_ms))
    }
}
