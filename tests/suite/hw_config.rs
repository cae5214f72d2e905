//! Hardware config: the shipped default parses, and every validation error
//! names the file, the line and what was expected.

use srcbot::hw::codec::Protocol;
use srcbot::hw::config::{ConfigErrorKind, HardwareConfig};
use srcbot::hw::emulator::Emulator;
use srcbot::hw::transport::EmulatorTransport;
use srcbot::hw::{Bridge, BridgeError};

const SHIPPED: &str = include_str!("../../assets/hardware.toml");

const MINIMAL: &str = "\
protocol = \"v3_5\"
motor_ids = [4, 5, 6]
spool_radius_m = 0.015
torque_constant_nm_per_a = 2.6
efficiency = 0.9
current_limit_a = 3.0
force_limit_n = 80.0
";

#[test]
fn shipped_file_is_the_documented_default() {
    let cfg = HardwareConfig::from_toml_str(SHIPPED, "assets/hardware.toml").unwrap();
    assert_eq!(cfg, HardwareConfig::default());
    assert_eq!(cfg.cycle_ms, 2);
    assert!(HardwareConfig::default().validate().is_ok());
}

#[test]
fn load_reads_a_file_and_names_a_missing_one() {
    let dir = std::env::temp_dir().join(format!("srcbot-hw-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("hw.toml");
    std::fs::write(&path, MINIMAL).unwrap();
    let cfg = HardwareConfig::load(&path).unwrap();
    assert_eq!(cfg.protocol, Protocol::V3_5);
    let missing = dir.join("nope.toml");
    let e = HardwareConfig::load(&missing).unwrap_err();
    assert_eq!(e.kind, ConfigErrorKind::Io);
    assert!(e.to_string().contains("nope.toml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn optional_keys_take_their_defaults() {
    let cfg = HardwareConfig::from_toml_str(MINIMAL, "min.toml").unwrap();
    assert_eq!(cfg.motor_ids, [4, 5, 6]);
    assert_eq!(cfg.slew_limit_n_per_s, 200.0);
    assert_eq!(cfg.pretension_n, 2.0);
    assert_eq!(cfg.cycle_ms, 2);
    assert_eq!(cfg.watchdog_ms, 50);
    assert_eq!(cfg.status_poll_hz, 10.0);
    assert_eq!(cfg.max_temperature_c, 70.0);
    assert_eq!(cfg.max_missed_replies, 5);
    assert_eq!(cfg.comm_timeout_ms, 20);
    // Integers are accepted for floats.
    let cfg = HardwareConfig::from_toml_str(&MINIMAL.replace("80.0", "80"), "min.toml").unwrap();
    assert_eq!(cfg.force_limit_n, 80.0);
}

/// Replaces the line starting with `key =` (or appends) and parses.
fn with(key: &str, value: &str) -> String {
    let mut out = String::new();
    let mut found = false;
    for line in MINIMAL.lines() {
        if line.starts_with(&format!("{key} =")) {
            out.push_str(&format!("{key} = {value}\n"));
            found = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    if !found {
        out.push_str(&format!("{key} = {value}\n"));
    }
    out
}

fn line_of_key(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(&format!("{key} =")))
        .expect("key present")
        + 1
}

/// Each invalid value: the error has the file, the key's line, the key and
/// a message with the expectation.
#[test]
fn every_validation_error_names_file_line_and_expectation() {
    let cases: &[(&str, &str, &str)] = &[
        ("spool_radius_m", "0.0", "positive"),
        ("spool_radius_m", "-0.02", "positive"),
        ("spool_radius_m", "20.0", "at most 0.5 m"),
        ("torque_constant_nm_per_a", "0", "positive"),
        ("efficiency", "1.5", "(0, 1]"),
        ("efficiency", "0.0", "(0, 1]"),
        ("current_limit_a", "-1", "positive"),
        ("current_limit_a", "40", "at most 32"),
        ("force_limit_n", "0", "positive"),
        ("force_limit_n", "500", "above current_limit_a"),
        ("slew_limit_n_per_s", "0", "positive"),
        ("pretension_n", "-1", "[0, force_limit_n"),
        ("pretension_n", "80", "[0, force_limit_n"),
        ("cycle_ms", "0", "1..=100"),
        ("cycle_ms", "-2", "non-negative integer"),
        ("watchdog_ms", "3", "at least two cycles"),
        ("status_poll_hz", "0", "positive"),
        ("status_poll_hz", "400", "one status poll per cycle"),
        ("max_temperature_c", "150", "(0, 120]"),
        ("max_missed_replies", "0", "1..=1000"),
        ("comm_timeout_ms", "1", "at least two cycles"),
    ];
    for &(key, value, expect) in cases {
        let text = with(key, value);
        let e = HardwareConfig::from_toml_str(&text, "robot.toml")
            .expect_err(&format!("{key} = {value} must be rejected"));
        assert_eq!(e.kind, ConfigErrorKind::Invalid, "{key} = {value}: {e}");
        assert_eq!(e.file, "robot.toml");
        assert_eq!(e.key.as_deref(), Some(key), "{e}");
        assert_eq!(
            e.line,
            Some(line_of_key(&text, key)),
            "{key} = {value}: {e}"
        );
        let shown = e.to_string();
        assert!(
            shown.starts_with(&format!("robot.toml:{}: `{key}`", line_of_key(&text, key))),
            "{shown}"
        );
        assert!(
            shown.contains(expect),
            "{key} = {value}: `{shown}` lacks `{expect}`"
        );
    }
}

#[test]
fn motor_id_errors_point_at_the_element() {
    let text = "\
protocol = \"v1_62\"
motor_ids = [
  1,
  2,
  2,
]
spool_radius_m = 0.02
torque_constant_nm_per_a = 2.09
efficiency = 0.85
current_limit_a = 2.0
force_limit_n = 50.0
";
    let e = HardwareConfig::from_toml_str(text, "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.message.contains("appears twice"), "{e}");
    let e =
        HardwareConfig::from_toml_str(&text.replace("  2,\n]", "  33,\n]"), "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.message.contains("outside 1..=32"), "{e}");
    let e =
        HardwareConfig::from_toml_str(&text.replace("  2,\n]", "  -3,\n]"), "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(5), "{e}");
    let e = HardwareConfig::from_toml_str(&with("motor_ids", "[1, 2]"), "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(2));
    assert!(e.message.contains("exactly 3"), "{e}");
}

#[test]
fn syntax_errors_have_lines_too() {
    // Unknown key (deny_unknown_fields).
    let text = format!("{MINIMAL}spool_radius_mm = 20\n");
    let e = HardwareConfig::from_toml_str(&text, "hw.toml").unwrap_err();
    assert_eq!(e.kind, ConfigErrorKind::Syntax);
    assert_eq!(e.line, Some(8), "{e}");
    assert!(e.message.contains("unknown field `spool_radius_mm`"), "{e}");
    // Unknown protocol name.
    let e = HardwareConfig::from_toml_str(&with("protocol", "\"v2\""), "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(1), "{e}");
    assert!(
        e.message.contains("v1_62") && e.message.contains("v3_5"),
        "{e}"
    );
    // Wrong type.
    let text = with("efficiency", "\"high\"");
    let e = HardwareConfig::from_toml_str(&text, "hw.toml").unwrap_err();
    assert_eq!(e.line, Some(line_of_key(&text, "efficiency")), "{e}");
    // Not TOML at all.
    let e = HardwareConfig::from_toml_str("protocol = = 3\n", "hw.toml").unwrap_err();
    assert_eq!(e.kind, ConfigErrorKind::Syntax);
    assert_eq!(e.line, Some(1));
    // A missing required key is named.
    let text = MINIMAL.replace("force_limit_n = 80.0\n", "");
    let e = HardwareConfig::from_toml_str(&text, "hw.toml").unwrap_err();
    assert!(e.message.contains("force_limit_n"), "{e}");
}

/// A config that does not validate builds no bridge, so nothing can arm.
#[test]
fn invalid_config_builds_no_bridge() {
    let cfg = HardwareConfig {
        efficiency: 0.0,
        ..HardwareConfig::default()
    };
    let emu = std::sync::Arc::new(std::sync::Mutex::new(Emulator::new(
        Protocol::V1_62,
        &[1, 2, 3],
    )));
    let r = Bridge::new(cfg, EmulatorTransport::manual(emu.clone()));
    let Err(BridgeError::Config(e)) = r else {
        panic!("expected a config error")
    };
    assert_eq!(e.key.as_deref(), Some("efficiency"));
    assert_eq!(e.file, "<config>");
    assert_eq!(emu.lock().unwrap().received().count(), 0);
}

/// Rates and factors that would make a bridge that panics (a poll period
/// too long for a timer) or a rig where nothing moves (a force-to-current
/// factor that rounds every command to 0 A) are refused with the key, the
/// documented bound and the value in short form.
#[test]
fn rates_and_motor_constants_have_documented_bounds() {
    let cases = [
        (
            "status_poll_hz = 1e-20\n",
            "status_poll_hz",
            "expected at least 0.1 Hz",
            "1e-20",
        ),
        (
            "slew_limit_n_per_s = 1e-9\n",
            "slew_limit_n_per_s",
            "expected at least 0.1 N/s",
            "1e-9",
        ),
    ];
    for (extra, key, expected, value) in cases {
        let text = format!("{MINIMAL}{extra}");
        let e = HardwareConfig::from_toml_str(&text, "hw.toml").unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.key.as_deref(), Some(key), "{msg}");
        assert_eq!(e.line, Some(8), "{msg}");
        assert!(msg.contains(expected) && msg.ends_with(value), "{msg}");
    }
    for (from, to, key, expected) in [
        (
            "spool_radius_m = 0.015",
            "spool_radius_m = 1e-300",
            "spool_radius_m",
            "got 1e-300",
        ),
        (
            "torque_constant_nm_per_a = 2.6",
            "torque_constant_nm_per_a = 1e300",
            "torque_constant_nm_per_a",
            "expected at most 100 N·m/A (RMD-X8 V2: about 2.09), got 1e300",
        ),
    ] {
        let e = HardwareConfig::from_toml_str(&MINIMAL.replace(from, to), "hw.toml").unwrap_err();
        assert_eq!(e.key.as_deref(), Some(key), "{e}");
        assert!(e.to_string().contains(expected), "{e}");
    }
    // The bounds themselves are accepted.
    let edge = MINIMAL.replace("spool_radius_m = 0.015", "spool_radius_m = 0.001")
        + "status_poll_hz = 0.1\nslew_limit_n_per_s = 0.1\n";
    let edge = edge.replace("force_limit_n = 80.0", "force_limit_n = 5.0");
    let cfg = HardwareConfig::from_toml_str(&edge, "hw.toml").unwrap();
    assert_eq!(cfg.status_poll_hz, 0.1);
    // A FIFO as the config is refused at once.
    let dir = std::env::temp_dir().join(format!("srcbot-hw-config-fifo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("hw.toml");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let e = HardwareConfig::load(&fifo).unwrap_err();
    assert_eq!(e.kind, ConfigErrorKind::Io);
    assert!(e.to_string().contains("not a regular file"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
