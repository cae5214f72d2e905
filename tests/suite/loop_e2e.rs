//! The whole loop without a bus: the real `srcbot` binary runs a scripted
//! headless hardware session (`--hardware emulator:v3_5 --plant FILE`:
//! connect, arm, mirror the scripted sliders through the real bridge and the
//! byte-level motor emulator) against an emulated robot, exports the
//! measured run, and `srcbot discrepancy` on the exported files judges it.
//! A headless session against the emulator runs on the sim's clock, so each
//! session here is the same on every run (checked) and the verdicts below
//! are exact expectations, not likely ones.
//!
//! - a 20% softer chamber bending stiffness in the "real robot", with its
//!   camera stream attached (on a clock 0.25 s off the bridge's): named,
//!   fitted at 0.8, the gap closes; the camera's clock offset is found;
//! - a 30 ms actuation delay in the robot's drives: named, fitted at 30 ms;
//! - a robot equal to the nominal model: "the model agrees".
//!
//! The exported forces are checked bit for bit against what the bridge sent.
//!
//! Cost: four sessions (3.3 s of robot time each, well under a second of
//! wall time on the sim's clock) and three workflow runs restricted with
//! `--only` to five candidates (a few seconds each). V3.5 motors: their
//! torque frames and replies share one current step (0.01 A), so the tension
//! channel compares like with like (V1.62 requests in steps of 0.016 A and
//! replies in 0.0161 A).

use std::path::{Path, PathBuf};
use std::process::Command;

use srcbot::sim::Scenario;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_srcbot")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-loop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Step, hold, step on two cables, hold, step on the third: every cable and
/// both bending directions move.
const SCRIPT: &str = "[[action]]\nt = 0.3\nforces = [8.0, 0.0, 0.0]\n\
[[action]]\nt = 1.3\nforces = [2.0, 6.0, 0.0]\n\
[[action]]\nt = 2.3\nforces = [0.0, 0.0, 7.0]\n\
[[action]]\nt = 3.3\nquit = true\n";

const ONLY: &str = "stiffness_scale,actuation_delay,viscous_damping,cable_slack,payload_mass";

/// The camera clock's lead over the plant's (`srcbot::loopback`).
const CAMERA_OFFSET_S: f64 = srcbot::loopback::PLANT_TRACKER_CLOCK_OFFSET_S;

struct Run {
    dir: PathBuf,
    stderr: String,
}

/// Runs a session against `plant` (TOML text), exports to `dir/run`; with
/// `camera`, the plant's camera stream is attached as the position stream.
fn session(dir: &Path, plant: &str, camera: bool) -> Run {
    session_on(dir, "emulator:v3_5", plant, camera)
}

/// [`session`] on the motors of interface `iface`.
fn session_on(dir: &Path, iface: &str, plant: &str, camera: bool) -> Run {
    session_with(dir, iface, plant, camera, SCRIPT)
}

/// [`session_on`] driven by the app script `script` (TOML text).
fn session_with(dir: &Path, iface: &str, plant: &str, camera: bool, script_text: &str) -> Run {
    std::fs::create_dir_all(dir).unwrap();
    let plant_file = dir.join("plant.toml");
    std::fs::write(&plant_file, plant).unwrap();
    let script = dir.join("script.toml");
    std::fs::write(&script, script_text).unwrap();
    let out = dir.join("run");
    let mut cmd = Command::new(bin());
    cmd.args([
        "app",
        "--headless",
        "--speed",
        "0",
        "--hardware",
        iface,
        "--plant",
    ])
    .arg(&plant_file)
    .arg("--script")
    .arg(&script)
    .arg("--export-measured")
    .arg(&out);
    if camera {
        let cam = dir.join("camera.csv");
        cmd.arg("--plant-tracker")
            .arg(&cam)
            .arg("--tracker")
            .arg(&cam);
    }
    let o = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "session failed: {stderr}");
    for f in ["scenario.toml", "measured.csv", "telemetry.csv"] {
        assert!(out.join(f).is_file(), "{f} not written");
    }
    Run { dir: out, stderr }
}

fn discrepancy(run: &Path) -> serde_json::Value {
    discrepancy_only(run, ONLY)
}

/// [`discrepancy`] with the candidates `only`.
fn discrepancy_only(run: &Path, only: &str) -> serde_json::Value {
    let rep = run.join("report");
    let o = Command::new(bin())
        .arg("discrepancy")
        .arg(run.join("scenario.toml"))
        .arg(run.join("measured.csv"))
        .arg("--out")
        .arg(&rep)
        .args(["--quiet", "--only", only])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "discrepancy failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(rep.join("summary.json")).unwrap()).unwrap()
}

/// (t, sent force per motor) of every cycle in telemetry.csv.
fn sent_forces(run: &Path) -> Vec<(f64, [f64; 3])> {
    let text = std::fs::read_to_string(run.join("telemetry.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let cols = [1, 2, 3].map(|k| col(&format!("motor{k}_sent_force_n")));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                cols.map(|c| f[c].parse::<f64>().unwrap()),
            )
        })
        .collect()
}

/// The fitted value and 95% half-width of parameter `name`.
fn param(s: &serde_json::Value, name: &str) -> (f64, f64) {
    let v = s["parameters"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name} not fitted: {}", s["verdict"]));
    let ci = s["ci95"][name].as_f64().unwrap_or(f64::NAN);
    (v, ci)
}

#[test]
fn hidden_softer_chambers_are_named_from_the_cables_and_the_camera() {
    let soft = session(
        &tmpdir("soft"),
        "name = \"soft robot\"\n[effects]\nstiffness_scale = [0.8, 0.8]\n",
        true,
    );

    // The exported forces are what the bridge sent, bit for bit: at every
    // cycle's time the scenario's schedule gives exactly the sent forces
    // (reference: telemetry.csv, written from the same rows; tolerance 0).
    let sc = Scenario::load(&soft.dir.join("scenario.toml")).unwrap();
    let sent = sent_forces(&soft.dir);
    assert!(sent.len() > 1000, "{} cycles", sent.len());
    let moved = sent.iter().filter(|(_, f)| f[0] > 5.0).count();
    assert!(moved > 100, "the scripted 8 N never reached the motors");
    for (t, f) in &sent {
        assert_eq!(sc.inputs_at(*t).motor_forces, *f, "at t = {t} s");
    }
    // And the nominal simulation of the exported scenario runs on exactly
    // those forces: its top-span tension (no hole friction in the nominal
    // robot) is the scheduled force at every step.
    let model = sc.model().unwrap();
    let res = srcbot::sim::run::run(&model, &sc, 1).unwrap();
    for o in res.observations.iter().skip(1) {
        assert_eq!(
            o.cable_tension_top,
            sc.inputs_at(o.t).motor_forces,
            "at t = {}",
            o.t
        );
    }

    // The camera's clock offset, estimated from the motion (reference: the
    // 0.25 s the emulated camera's clock leads by; tolerance 2 ms: the
    // estimate's 1 ms grid, and 1 ms for how the softer robot's guiders lag
    // its cables differently from the nominal model's, which the estimate's
    // correction for that lag cannot know).
    let offset: f64 = soft
        .stderr
        .split("clock offset ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no clock offset in: {}", soft.stderr));
    assert!(
        (offset - CAMERA_OFFSET_S).abs() <= 0.002,
        "clock offset {offset} s vs {CAMERA_OFFSET_S} s"
    );
    let csv = std::fs::read_to_string(soft.dir.join("measured.csv")).unwrap();
    let header = csv.lines().find(|l| l.starts_with("t,")).unwrap();
    assert!(header.contains("g5_x"), "no camera columns: {header}");

    let s = discrepancy(&soft.dir);
    assert_eq!(s["verdict_kind"], "explained", "{}", s["verdict"]);
    assert_eq!(s["effect"], "stiffness_scale", "{}", s["verdict"]);
    assert_eq!(
        s["effects"].as_array().map(Vec::len),
        Some(1),
        "{}",
        s["verdict"]
    );
    // The fitted factors (reference: the hidden 0.8; tolerance: the fit's
    // own 95% interval, at least 0.005 for the loop's drive and sensors,
    // which the nominal model does not have).
    for name in ["stiffness_scale[0]", "stiffness_scale[1]"] {
        let Some(v) = s["parameters"][name].as_f64() else {
            continue;
        };
        let ci = s["ci95"][name].as_f64().unwrap_or(0.0);
        assert!(
            (v - 0.8).abs() <= ci.max(0.005),
            "{name} = {v} ± {ci}: {}",
            s["parameters"]
        );
    }
    assert!(
        s["parameters"].as_object().is_some_and(|p| !p.is_empty()),
        "no parameter fitted: {}",
        s["verdict"]
    );
    let (before, after) = (
        s["gap_before_mm"].as_f64().unwrap(),
        s["gap_after_mm"].as_f64().unwrap(),
    );
    assert!(after < 0.2 * before, "gap {before} -> {after} mm");
}

#[test]
fn a_hidden_drive_delay_is_named() {
    let run = session(
        &tmpdir("delay"),
        "name = \"slow drives\"\n[effects]\nactuation_delay = 0.03\n",
        false,
    );
    let s = discrepancy(&run.dir);
    assert_eq!(s["verdict_kind"], "explained", "{}", s["verdict"]);
    assert_eq!(s["effect"], "actuation_delay", "{}", s["verdict"]);
    assert_eq!(
        s["effects"].as_array().map(Vec::len),
        Some(1),
        "{}",
        s["verdict"]
    );
    // Reference: the hidden 30 ms; tolerance 2 ms: one bridge cycle, the
    // resolution at which the motors see a new command.
    let (v, ci) = param(&s, "actuation_delay");
    assert!((v - 0.03).abs() <= 0.002, "delay {v} ± {ci} s");
}

#[test]
fn a_nominal_robot_agrees_and_a_session_is_the_same_on_every_run() {
    let dir = tmpdir("nominal");
    let a = session(&dir.join("a"), "name = \"nominal robot\"\n", false);
    let b = session(&dir.join("b"), "name = \"nominal robot\"\n", false);
    for f in ["scenario.toml", "measured.csv", "telemetry.csv"] {
        let (x, y) = (
            std::fs::read(a.dir.join(f)).unwrap(),
            std::fs::read(b.dir.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs between two runs of one session");
    }
    let s = discrepancy(&a.dir);
    assert_eq!(s["verdict_kind"], "agrees", "{}", s["verdict"]);
}

/// V1.62 motors (the emulator's default): their torque frames resolve
/// 0.016 A and their replies 33/2048 A, so the tension they report is the
/// sent force re-quantised, up to 0.7 N off it; their encoders resolve
/// 0.85 µm of cable. The export declares both steps, and a robot equal to
/// the nominal model still agrees.
#[test]
fn a_nominal_robot_on_v1_62_motors_agrees() {
    let run = session_on(
        &tmpdir("v162"),
        "emulator",
        "name = \"nominal robot\"\n",
        false,
    );
    let csv = std::fs::read_to_string(run.dir.join("measured.csv")).unwrap();
    let declared = csv
        .lines()
        .find_map(|l| l.strip_prefix("# resolution:"))
        .unwrap_or_else(|| panic!("no resolution line: {}", &csv[..200]));
    // Reference: Kt·η/r × 33/2048 A = 2.09 × 0.85 / 0.02 × 33/2048 N with
    // the default hardware config; tolerance: float rounding.
    let want = 2.09 * 0.85 / 0.02 * 33.0 / 2048.0;
    let tension: f64 = declared
        .split_whitespace()
        .find_map(|p| p.strip_prefix("cable1_tension="))
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!((tension - want).abs() < 1e-9, "{tension} vs {want}");
    let s = discrepancy(&run.dir);
    assert_eq!(s["verdict_kind"], "agrees", "{}", s["verdict"]);
}

/// With a recording on, every bridge cycle's telemetry goes to rerun under
/// `/world/hardware/motor_<k>/...`: the recording holds one sample per
/// cycle of `telemetry.csv`, with the same sent forces (reference: the
/// telemetry rows, written from the same cycles; tolerance 0) and the same
/// measured tensions.
#[test]
fn a_hardware_session_is_recorded_cycle_by_cycle() {
    use re_sdk::external::arrow::array::{Array, Float64Array};
    let dir = tmpdir("rrd");
    let plant = dir.join("plant.toml");
    std::fs::write(&plant, "name = \"nominal robot\"\n").unwrap();
    let script = dir.join("script.toml");
    std::fs::write(&script, SCRIPT).unwrap();
    let rrd = dir.join("session.rrd");
    let out = dir.join("run");
    let o = Command::new(bin())
        .args([
            "app",
            "--headless",
            "--speed",
            "0",
            "--hardware",
            "emulator:v3_5",
            "--plant",
        ])
        .arg(&plant)
        .arg("--script")
        .arg(&script)
        .arg("--export-measured")
        .arg(&out)
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = srcbot::rr::read::Recording::open(&rrd).unwrap();
    let series = |entity: &str| -> Vec<f64> {
        rec.rows()
            .into_iter()
            .filter(|r| r.entity == entity && r.component.ends_with(":scalars"))
            .flat_map(|r| {
                r.value
                    .as_any()
                    .downcast_ref::<Float64Array>()
                    .map(|a| a.values().to_vec())
                    .unwrap_or_default()
            })
            .collect()
    };
    let text = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() > 1000, "{} cycles", rows.len());
    for k in 1..=3 {
        for (name, column) in [
            ("sent_force_n", format!("motor{k}_sent_force_n")),
            ("cable_tension_n", format!("motor{k}_cable_tension_n")),
        ] {
            let c = head.iter().position(|h| *h == column).unwrap();
            let want: Vec<f64> = rows
                .iter()
                .filter(|r| !r[c].is_empty())
                .map(|r| r[c].parse().unwrap())
                .collect();
            let got = series(&format!("world/hardware/motor_{k}/{name}"));
            assert_eq!(got.len(), want.len(), "motor {k} {name}: samples");
            assert_eq!(got, want, "motor {k} {name}");
        }
    }
}

/// Steps on every cable and holds, for 10.5 s of robot time.
const LONG_SCRIPT: &str = "[[action]]\nt = 0.3\nforces = [8.0, 0.0, 0.0]\n\
[[action]]\nt = 1.3\nforces = [2.0, 6.0, 0.0]\n\
[[action]]\nt = 2.3\nforces = [0.0, 0.0, 7.0]\n\
[[action]]\nt = 3.5\nforces = [5.0, 5.0, 0.0]\n\
[[action]]\nt = 5.0\nforces = [3.0, 0.0, 3.0]\n\
[[action]]\nt = 6.5\nforces = [6.0, 2.0, 2.0]\n\
[[action]]\nt = 10.5\nquit = true\n";

#[test]
fn a_push_the_scenario_does_not_know_is_told_apart_from_a_heavier_robot() {
    // The "real robot" is 30% heavier than the model, and from 8 s to 9.5 s
    // something pushes its top guider (the plant's [[external]], which the
    // exported scenario does not know). No library set explains the whole
    // run; the workflow must say when the model stops holding (reference:
    // the push's 8 s; tolerance 0.1 s, the onset accuracy the workflow
    // promises), on which channels (only cables are measured), and that
    // mass_scale explains the run before it (reference: the plant's 1.3;
    // tolerance 10%).
    // The push is released at 9.5 s: a force that comes and goes at times
    // the scenario does not know is in neither the library nor the
    // discovery dictionary (whose forces switch on once and stay).
    let plant = "name = \"heavy robot, pushed\"\n[effects]\nmass_scale = 1.3\n\
[[external]]\nt_start = 8.0\nt_end = 9.5\nguider = 5\nforce = [1.0, 0.5, 0.0]\n";
    let run = session_with(&tmpdir("push"), "emulator:v3_5", plant, false, LONG_SCRIPT);
    let s = discrepancy_only(
        &run.dir,
        "mass_scale,stiffness_scale,actuation_delay,viscous_damping,payload_mass",
    );
    assert_eq!(s["verdict_kind"], "unexplained", "{}", s["verdict"]);
    assert!(
        s["parameters"].as_object().is_some_and(|p| p.is_empty()),
        "nothing written as found"
    );
    let w = &s["explains_until"];
    assert_eq!(w["effects"], serde_json::json!(["mass_scale"]), "{w}");
    let mass = w["params"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["name"] == "mass_scale"))
        .and_then(|p| p["value"].as_f64())
        .unwrap_or(f64::NAN);
    assert!((mass - 1.3).abs() <= 0.13, "mass_scale {mass}");
    let from = w["unexplained_from"]["t"].as_f64().unwrap_or(f64::NAN);
    assert!((from - 8.0).abs() <= 0.1, "unexplained from {from} s: {w}");
    let ch = w["unexplained_from"]["channel"].as_str().unwrap_or("");
    assert!(ch.starts_with("cable"), "channel {ch}");
    // The block table: every block before the push explained, every block
    // after it not.
    let blocks = s["blocks"].as_array().expect("blocks");
    assert!(blocks.len() >= 4, "{blocks:?}");
    for b in blocks {
        let (t0, t1) = (b["t0"].as_f64().unwrap(), b["t1"].as_f64().unwrap());
        if t1 <= from + 1e-9 {
            assert_eq!(b["explained"], true, "block {t0}-{t1}: {b}");
        } else if t0 >= from - 1e-9 {
            assert_eq!(b["explained"], false, "block {t0}-{t1}: {b}");
        }
    }
    let report = std::fs::read_to_string(run.dir.join("report/report.md")).unwrap();
    assert!(
        report.contains("mass_scale") && report.contains(" explains "),
        "{report}"
    );
}

/// The plant's robot file routes cable 1's holes 10° off their place in
/// guiders 3 to 5 (`[[robot.cable]]` with `angles_deg`); the exported
/// scenario has the nominal routing. With the library's `hole_angle` (and
/// the opt-in `natural_length`) left out, as for a user whose library lacks
/// it, no library set explains the session and the discovery must name a
/// term of cable 1's tension (reference: the plant file's cable; the
/// chamber and coordinate the term lands on are not asserted, since a
/// top-guider camera and the cable encoders see the rotation of chambers 3
/// to 5 as one).
#[test]
fn rotated_holes_in_the_plants_robot_file_are_discovered_with_their_cable() {
    let plant = "name = \"rotated holes\"\n[robot]\n\
[[robot.cable]]\nradius = 0.02\nangles_deg = [0.0, 0.0, 0.0, 10.0, 10.0, 10.0]\n\
[[robot.cable]]\nradius = 0.02\nangle_deg = 120.0\n\
[[robot.cable]]\nradius = 0.02\nangle_deg = 240.0\n";
    let run = session_with(&tmpdir("holes"), "emulator:v3_5", plant, true, LONG_SCRIPT);
    let only: Vec<&str> = srcbot::discrepancy::library::candidate_names()
        .into_iter()
        .filter(|n| *n != "hole_angle")
        .collect();
    let s = discrepancy_only(&run.dir, &only.join(","));
    assert_eq!(s["verdict_kind"], "discovered", "{}", s["verdict"]);
    let terms = s["terms"].as_array().expect("terms");
    assert!(!terms.is_empty(), "{s}");
    assert_eq!(terms[0]["kind"], "tension", "{}", terms[0]);
    assert_eq!(terms[0]["cable"], 1, "{}", terms[0]);
    // The augmented file holds the term and simulates.
    let aug = run.dir.join("report/augmented.toml");
    let text = std::fs::read_to_string(&aug).unwrap();
    assert!(
        text.contains("[[effects.term]]") && text.contains("kind = \"tension\""),
        "{text}"
    );
    let o = Command::new(bin())
        .arg("simulate")
        .arg(&aug)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
