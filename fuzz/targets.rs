//! The fuzz targets' bodies, shared by the libFuzzer binaries in
//! `fuzz_targets/` and by the fixed-time mutation runner
//! `benches/fuzz_parsers.rs`. Each takes arbitrary bytes, feeds them to one
//! parser through its public API and uses what it returns; a panic, a hang
//! or an unbounded allocation is a finding. Errors are the expected outcome
//! for most inputs; each target returns whether the parser accepted the
//! input (a measure of how deep the inputs reach).

use std::path::Path;

/// Bytes as text the way a file read would give it (invalid UTF-8 is an
/// error before any parser sees it, so it is replaced here to reach them).
fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(data)
}

/// `srcbot::sim::Scenario::from_toml`, then validation (`Scenario::model`)
/// and the input schedule at its start and end.
pub fn scenario_toml(data: &[u8]) -> bool {
    let src = text(data);
    let Ok(sc) = srcbot::sim::Scenario::from_toml(&src, "fuzz.toml") else {
        return false;
    };
    if sc.model().is_ok() {
        let _ = sc.inputs_at(0.0);
        let _ = sc.inputs_at(sc.sim.duration);
    }
    true
}

/// `srcbot::discrepancy::Measured::from_csv`, then its accessors and the
/// CSV it writes back, which must parse again.
pub fn measured_csv(data: &[u8]) -> bool {
    let src = text(data);
    let Ok(m) = srcbot::discrepancy::Measured::from_csv(&src, "fuzz.csv") else {
        return false;
    };
    let _ = m.guiders();
    let _ = m.check_guiders(5, "fuzz.csv");
    let back = m.to_csv();
    if let Err(e) = srcbot::discrepancy::Measured::from_csv(&back, "written.csv") {
        panic!("a parsed measured CSV, written back, does not parse: {e}\n{back}");
    }
    true
}

/// `srcbot::app::driver::Session::from_toml`, then the TOML it writes back,
/// which must parse again.
pub fn session_toml(data: &[u8]) -> bool {
    let src = text(data);
    let Ok(s) = srcbot::app::driver::Session::from_toml(&src, "fuzz.toml") else {
        return false;
    };
    let back = match s.to_toml() {
        Ok(t) => t,
        Err(e) => panic!("a parsed session cannot be written back: {e}"),
    };
    if let Err(e) = srcbot::app::driver::Session::from_toml(&back, "written.toml") {
        panic!("a parsed session, written back, does not parse: {e}\n{back}");
    }
    true
}

/// `srcbot::rr::read::Recording::from_bytes`, then every query on it.
pub fn rrd(data: &[u8]) -> bool {
    let Ok(r) = srcbot::rr::read::Recording::from_bytes(data, Path::new("fuzz.rrd")) else {
        return false;
    };
    let _ = r.num_recordings();
    let entities = r.entity_paths();
    let _ = r.rows();
    let _ = r.time_range("sim_time");
    let _ = r.time_range("step");
    for e in entities.iter().take(8) {
        let _ = r.scalars(e);
    }
    true
}

/// `srcbot::app::script::Script::from_toml`, then its checks against a
/// five-guider, three-cable robot and its screenshot paths.
pub fn script_toml(data: &[u8]) -> bool {
    let src = text(data);
    let Ok(s) = srcbot::app::script::Script::from_toml(&src, "fuzz.toml") else {
        return false;
    };
    let _ = s.check_guiders(5);
    let _ = s.check_cables(3);
    let _ = s.screenshots();
    true
}

/// `srcbot::hw::tracker::TrackerParser` fed the bytes in two pieces (a
/// line may be split between reads), for a robot of five guiders; every
/// sample it keeps must be within the reader's documented ranges.
pub fn tracker_csv(data: &[u8]) -> bool {
    let mut p = srcbot::hw::tracker::TrackerParser::for_robot("fuzz.csv", 5);
    let mid = data.len() / 2;
    p.feed(&data[..mid]);
    p.feed(&data[mid..]);
    p.finish();
    for s in p.samples() {
        assert!(
            s.t.abs() <= srcbot::hw::tracker::MAX_TIME_S,
            "a kept sample at t = {}",
            s.t
        );
        for (g, xyz) in &s.guiders {
            assert!((1..=5).contains(g), "a kept sample of guider {g}");
            assert!(
                xyz.iter()
                    .all(|v| v.abs() <= srcbot::hw::tracker::MAX_POSITION_M),
                "a kept position {xyz:?}"
            );
        }
    }
    !p.samples().is_empty()
}

/// `srcbot::hw::config::HardwareConfig::from_toml_str`; an accepted config
/// must validate again and give finite conversions.
pub fn hardware_config(data: &[u8]) -> bool {
    let src = text(data);
    let Ok(c) = srcbot::hw::config::HardwareConfig::from_toml_str(&src, "fuzz.toml") else {
        return false;
    };
    if let Err(e) = c.validate() {
        panic!("a loaded config does not validate again: {e}");
    }
    let r = c.sensor_resolution();
    assert!(
        r.cable_len_m.is_finite() && r.tension_n.is_finite(),
        "{r:?}"
    );
    assert!(c.current_for_force(c.force_limit_n).is_finite());
    true
}

/// A target: arbitrary bytes in, whether the parser accepted them out.
pub type Target = fn(&[u8]) -> bool;

/// Every target, by name.
pub const TARGETS: [(&str, Target); 7] = [
    ("scenario_toml", scenario_toml),
    ("measured_csv", measured_csv),
    ("session_toml", session_toml),
    ("rrd", rrd),
    ("script_toml", script_toml),
    ("tracker_csv", tracker_csv),
    ("hardware_config", hardware_config),
];
