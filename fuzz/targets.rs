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

/// A target: arbitrary bytes in, whether the parser accepted them out.
pub type Target = fn(&[u8]) -> bool;

/// Every target, by name.
pub const TARGETS: [(&str, Target); 4] = [
    ("scenario_toml", scenario_toml),
    ("measured_csv", measured_csv),
    ("session_toml", session_toml),
    ("rrd", rrd),
];
