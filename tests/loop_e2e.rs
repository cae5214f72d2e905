//! The whole loop without a bus: the real `srcbot` binary runs a scripted
//! headless hardware session (`--hardware emulator:v3_5 --plant FILE`:
//! connect, arm, mirror the scripted sliders through the real bridge on the
//! wall clock) against an emulated robot with a hidden effect, exports the
//! measured run, and `srcbot discrepancy` on the exported files names the
//! effect; the same session against a plant equal to the nominal model
//! names no bending-stiffness effect and shows a gap far below the hidden
//! effect's. The exported forces are checked bit for bit against what the
//! bridge sent.
//!
//! Cost: two 3.4 s sessions (wall clock) and two workflow runs restricted
//! with `--only` to five candidates (a few seconds each), about 20 s in all.
//! V3.5 motors: their torque frames and replies share one current step
//! (0.01 A), so the tension channel compares like with like (V1.62 requests
//! in steps of 0.016 A and replies in 0.0161 A).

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

const SCRIPT: &str = "[[action]]\nt = 0.3\nforces = [8.0, 0.0, 0.0]\n\
[[action]]\nt = 1.3\nforces = [2.0, 6.0, 0.0]\n\
[[action]]\nt = 2.3\nforces = [0.0, 0.0, 7.0]\n\
[[action]]\nt = 3.3\nquit = true\n";

const ONLY: &str = "stiffness_scale,actuation_delay,viscous_damping,cable_slack,payload_mass";

/// Runs a session against `plant` (TOML text), exports to `dir/run`.
fn session(dir: &Path, plant: &str) -> PathBuf {
    let plant_file = dir.join("plant.toml");
    std::fs::write(&plant_file, plant).unwrap();
    let script = dir.join("script.toml");
    std::fs::write(&script, SCRIPT).unwrap();
    let out = dir.join("run");
    let o = Command::new(bin())
        .args([
            "app",
            "--headless",
            "--hardware",
            "emulator:v3_5",
            "--plant",
        ])
        .arg(&plant_file)
        .arg("--script")
        .arg(&script)
        .arg("--export-measured")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "session failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in ["scenario.toml", "measured.csv", "telemetry.csv"] {
        assert!(out.join(f).is_file(), "{f} not written");
    }
    out
}

fn discrepancy(run: &Path) -> serde_json::Value {
    let rep = run.join("report");
    let o = Command::new(bin())
        .arg("discrepancy")
        .arg(run.join("scenario.toml"))
        .arg(run.join("measured.csv"))
        .arg("--out")
        .arg(&rep)
        .args(["--quiet", "--only", ONLY])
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

#[test]
fn hidden_stiffness_is_named_and_a_nominal_plant_is_not_misread() {
    // 20% softer bending in the "real robot".
    let soft = session(
        &tmpdir("soft"),
        "name = \"soft robot\"\n[effects]\nstiffness_scale = [0.8, 0.8]\n",
    );

    // The exported forces are what the bridge sent, bit for bit: at every
    // cycle's time the scenario's schedule gives exactly the sent forces
    // (reference: telemetry.csv, written from the same rows; tolerance 0).
    let sc = Scenario::load(&soft.join("scenario.toml")).unwrap();
    let sent = sent_forces(&soft);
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

    let s = discrepancy(&soft);
    // The verdict: usually "missing effect: stiffness_scale"; on a loaded
    // machine the wall-clock loop's jitter can leave the residual structured
    // enough for "unexplained" with stiffness_scale in the best partial
    // candidate, sometimes beside a small second effect. Either way the best
    // fitted set with stiffness_scale lands on the hidden factors and closes
    // most of the gap.
    let verdict = s["verdict"].as_str().unwrap_or("").to_string();
    assert_ne!(s["verdict_kind"], "agrees", "{verdict}");
    assert!(verdict.contains("stiffness_scale"), "{verdict}");
    let single = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| {
            c["effects"]
                .as_array()
                .is_some_and(|e| e.iter().any(|x| x == "stiffness_scale"))
        })
        .unwrap_or_else(|| panic!("no fitted set has stiffness_scale: {verdict}"));
    let before = single["holdout_before_mm"].as_f64().unwrap();
    let after = single["holdout_after_mm"].as_f64().unwrap();
    assert!(after < 0.5 * before, "gap {before} -> {after} mm");
    // The fitted factors: within 0.05 of the hidden 0.8 (the fits' own 95%
    // intervals are about 1e-3; 0.05 allows for the run-to-run jitter of a
    // wall-clock session while failing on a wrong mechanism).
    for p in single["params"].as_array().unwrap() {
        if !p["name"]
            .as_str()
            .unwrap_or("")
            .starts_with("stiffness_scale")
        {
            continue;
        }
        let v = p["value"].as_f64().unwrap_or(f64::NAN);
        assert!((v - 0.8).abs() < 0.05, "{} = {v}", p["name"]);
    }

    // The same session against the nominal robot.
    let nominal = session(&tmpdir("nominal"), "name = \"nominal robot\"\n");
    let n = discrepancy(&nominal);
    let gap = n["gap_before_mm"].as_f64().unwrap();
    assert!(
        n["effect"] != "stiffness_scale",
        "a nominal plant read as softer: {}",
        n["verdict"]
    );
    // Reference: the hidden effect's gap; a fifth of it bounds what the
    // loop itself (sub-millisecond timing of the drive, the phase of the
    // chambers' axial ringing, the plant's 0.2 mm length noise) leaves.
    assert!(gap < 0.2 * before, "nominal gap {gap} mm vs {before} mm");
}
