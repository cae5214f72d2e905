//! The measured-run CSV format, the sampled simulation, `identify-stiffness`,
//! and the three subcommands end to end.

use srcbot::discrepancy::measured::{Measured, Quantity};
use srcbot::discrepancy::predict::predict;
use srcbot::discrepancy::stiffness::{Kind, identify, parse};
use srcbot::sim::run::{run, write_csv};
use srcbot::sim::scenario::builtin;
use std::process::Command;

#[test]
fn reads_a_measured_file_with_gaps_and_uneven_times() {
    let src = "# camera run\nt,g5_x,g5_y,g5_z,g2_theta\n0,0.001,0,0.28,0.01\n0.013,,0.002,0.281,\n0.021,0.003,0.001,0.27,0.02\n";
    let m = Measured::from_csv(src, "m.csv").unwrap();
    assert_eq!(m.times, vec![0.0, 0.013, 0.021]);
    assert_eq!(m.guiders(), vec![2, 5]);
    let x = m
        .channels
        .iter()
        .find(|c| c.guider == 5 && c.quantity == Quantity::X)
        .unwrap();
    assert_eq!(x.values, vec![Some(0.001), None, Some(0.003)]);
    let back = Measured::from_csv(&m.to_csv(), "rt").unwrap();
    assert_eq!(back, m);
}

#[test]
fn bad_measured_files_say_where_and_what() {
    let cases: &[(&str, usize, Option<usize>, &str)] = &[
        ("t,g5_x,g5_q\n0,1,2\n", 1, Some(8), "unknown column `g5_q`"),
        ("g5_x\n1\n2\n", 1, None, "no `t` column"),
        ("t,g5_x\n0,0.1\n0.01,abc\n", 3, Some(6), "expected a number"),
        ("t,g5_x\n0,0.1\n0,0.2\n", 3, Some(1), "strictly increasing"),
        ("t,g5_x\n0,0.1\n0.1\n", 3, None, "expected 2"),
        ("t,g5_x,g5_x\n0,1,1\n", 1, Some(8), "appears twice"),
        ("t,g0_x\n0,1\n", 1, Some(3), "unknown column"),
    ];
    for (src, line, col, msg) in cases {
        let e = Measured::from_csv(src, "bad.csv").unwrap_err();
        assert_eq!(e.line, Some(*line), "{src:?}: {e}");
        assert_eq!(e.column, *col, "{src:?}: {e}");
        assert!(e.to_string().contains(msg), "{src:?}: {e}");
        assert!(e.to_string().starts_with("bad.csv:"), "{e}");
    }
    let m = Measured::from_csv("t,g7_x\n0,1\n1,2\n", "g.csv").unwrap();
    let e = m.check_guiders(5, "g.csv").unwrap_err();
    assert!(e.to_string().contains("g1..g5"), "{e}");
    assert!(Measured::from_csv("", "e.csv").is_err());
    assert!(Measured::from_csv("t,g5_x\n0,\n1,\n", "e.csv").is_err());
}

/// A `# resolution:` line declares each sensor's step; it survives a round
/// trip through `to_csv`, and a bad one says where and what.
#[test]
fn declared_resolutions_are_read_and_checked() {
    let src = "# encoder and current steps\n# resolution: cable1_len=3.5e-4 cable1_tension=0.889\n\
               t,cable1_len,cable1_tension,g5_x\n0,0.28,0,0.1\n0.002,0.28035,0.889,0.1\n";
    let m = Measured::from_csv(src, "r.csv").unwrap();
    let step = |name: &str| {
        m.channels
            .iter()
            .find(|c| c.name() == name)
            .and_then(|c| c.resolution)
    };
    assert_eq!(step("cable1_len"), Some(3.5e-4));
    assert_eq!(step("cable1_tension"), Some(0.889));
    assert_eq!(step("g5_x"), None);
    let back = Measured::from_csv(&m.to_csv(), "back.csv").unwrap();
    assert_eq!(back, m);
    let cases: &[(&str, usize, &str)] = &[
        (
            "# resolution: cable2_len=1e-4\nt,cable1_len\n0,1\n1,2\n",
            1,
            "no such measured column",
        ),
        (
            "# resolution: cable1_len=-1\nt,cable1_len\n0,1\n1,2\n",
            1,
            "a finite number > 0",
        ),
        (
            "t,cable1_len\n# resolution: cable1_len\n0,1\n1,2\n",
            2,
            "`NAME=STEP` pairs",
        ),
        (
            "# resolution: cable1_len=1e-4 cable1_len=2e-4\nt,cable1_len\n0,1\n1,2\n",
            1,
            "given twice",
        ),
    ];
    for (src, line, msg) in cases {
        let e = Measured::from_csv(src, "bad.csv").unwrap_err();
        assert_eq!(e.line, Some(*line), "{src:?}: {e}");
        assert!(e.to_string().contains(msg), "{src:?}: {e}");
    }
}

/// A `srcbot simulate` CSV reads as a perfect measurement, and the sampled
/// simulation reproduces it at the step times. Reference: the run's own
/// observations; tolerance 1e-12 m (interpolation at a step time is exact up
/// to rounding of the interpolation weight).
#[test]
fn simulate_csv_is_a_perfect_measurement() {
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 1.0;
    let model = sc.model().unwrap();
    let res = run(&model, &sc, 10).unwrap();
    let mut buf = Vec::new();
    write_csv(&mut buf, 5, &res.observations).unwrap();
    let m = Measured::from_csv(std::str::from_utf8(&buf).unwrap(), "sim.csv").unwrap();
    // Per guider x, y, z, θ; per cable its length and tension (fig6b has no
    // hole friction, so the top span's tension is the motor's pull).
    assert_eq!(m.channels.len(), 5 * 4 + 3 * 2);
    let p = predict(&model, &sc, &m.times).unwrap();
    for c in &m.channels {
        for (k, v) in c.values.iter().enumerate() {
            let d = (v.unwrap() - p.value(k, c)).abs();
            assert!(d < 1e-12, "{} at {}: {d}", c.name(), m.times[k]);
        }
    }
}

/// Eq 38 on exact data: EI = τ L0/Δθ, GA = τ L0/Δφ, K = f/ΔL recovered to
/// 1e-9 relative with R² = 1; an offset shows as the free line's intercept.
#[test]
fn identify_stiffness_recovers_eq38() {
    let l0 = 0.057;
    let mut src = String::from("kind,load,displacement\n");
    for k in 1..=10 {
        let a = 0.01 * k as f64;
        src += &format!("bending,{},{a}\n", 0.1006 / l0 * a);
        src += &format!("torsion,{},{a}\n", 0.2106 / l0 * a);
        let dl = 0.0002 * k as f64;
        src += &format!("linear,{},{dl}\n", 5136.0 * dl + 0.5);
    }
    let rows = parse(&src, "s.csv").unwrap();
    let ids = identify(&rows, l0);
    let get = |k| ids.iter().find(|i| i.kind == k).unwrap();
    assert!((get(Kind::Bending).stiffness / 0.1006 - 1.0).abs() < 1e-9);
    assert!((get(Kind::Torsion).stiffness / 0.2106 - 1.0).abs() < 1e-9);
    assert!((get(Kind::Bending).r2 - 1.0).abs() < 1e-12);
    assert!((get(Kind::Linear).intercept - 0.5).abs() < 1e-6);
    let e = parse("kind,load,displacement\nbend,1,2\n", "s.csv").unwrap_err();
    assert_eq!((e.line, e.column), (Some(2), Some(1)), "{e}");
    let e = parse("kind,load,displacement\nlinear,1,x\n", "s.csv").unwrap_err();
    assert_eq!((e.line, e.column), (Some(2), Some(10)), "{e}");
    assert!(parse("a,b\n", "s.csv").is_err());
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_srcbot"))
}

/// synth → discrepancy → files, through the command line: a short run with a
/// hidden delay and two candidates, so that it stays quick.
#[test]
fn cli_synth_then_discrepancy_writes_the_report() {
    let dir = std::env::temp_dir().join(format!("srcbot-disc-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut sc = builtin("excite").unwrap();
    sc.sim.integration.dt = 0.002;
    let scen = dir.join("excite.toml");
    std::fs::write(&scen, sc.to_toml().unwrap()).unwrap();
    let csv = dir.join("m.csv");
    let out = bin()
        .args([
            "synth",
            scen.to_str().unwrap(),
            "--effect",
            "actuation_delay=0.005",
            "--seed",
            "4",
            "--out",
        ])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.starts_with("t,g5_x,g5_y,g5_z\n"),
        "the effect stays hidden: {}",
        &text[..40]
    );
    let rep = dir.join("report");
    let out = bin()
        .args([
            "discrepancy",
            scen.to_str().unwrap(),
            csv.to_str().unwrap(),
            "--quiet",
            "--only",
            "actuation_delay,cable_slack",
            "--out",
        ])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "report.md",
        "summary.json",
        "augmented.toml",
        "tracks.png",
        "residuals.png",
        "exposure.png",
        "tracks.svg",
        "residuals.svg",
        "exposure.svg",
        "runs.rrd",
    ] {
        assert!(rep.join(f).exists(), "{f}");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["effect"], "actuation_delay");
    assert_eq!(s["verdict_kind"], "explained");
    assert!(s["gap_after_mm"].as_f64().unwrap() < 0.5 * s["gap_before_mm"].as_f64().unwrap());
    let d = s["parameters"]["actuation_delay"].as_f64().unwrap();
    assert!((d - 0.005).abs() < 0.0005, "{d}");
    // The recording holds the nominal and augmented robots and the measured
    // top guider side by side, over the whole run.
    let rec = srcbot::rr::read::Recording::open(rep.join("runs.rrd")).expect("runs.rrd");
    let paths = rec.entity_paths();
    for p in [
        "world/nominal/tip",
        "world/augmented/tip",
        "world/measured/guider_5",
    ] {
        assert!(
            paths.iter().any(|e| e.trim_start_matches('/') == p),
            "{p} in {paths:?}"
        );
    }
    let nominal = rec.scalars("world/nominal/tip");
    let augmented = rec.scalars("world/augmented/tip");
    assert_eq!(nominal.len(), augmented.len());
    assert!(nominal.len() > 100, "{} frames", nominal.len());
    // With a 5 ms delay the two runs differ somewhere (by ~ mm): not a copy.
    let max_gap = nominal
        .iter()
        .zip(&augmented)
        .map(|(a, b)| {
            (0..3)
                .map(|k| (a.values[k] - b.values[k]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(
        max_gap > 1e-4,
        "nominal and augmented differ by {max_gap} m"
    );
    // The augmented file is a valid scenario carrying the effect.
    let aug = srcbot::sim::Scenario::load(&rep.join("augmented.toml")).unwrap();
    assert!((aug.effects.actuation_delay - d).abs() < 1e-12);
    // Bad input: a clear error, no panic.
    std::fs::write(dir.join("bad.csv"), "t,g9_x\n0,1\n1,2\n").unwrap();
    let out = bin()
        .args([
            "discrepancy",
            scen.to_str().unwrap(),
            dir.join("bad.csv").to_str().unwrap(),
            "--out",
        ])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("g9_x") && err.contains("expected"), "{err}");
    let out = bin()
        .args(["synth", "excite", "--effect", "bogus=1", "--out"])
        .arg(dir.join("x.csv"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown effect"));
    let stiff = dir.join("s.csv");
    std::fs::write(
        &stiff,
        "kind,load,displacement\nbending,0.0176,0.01\nbending,0.0353,0.02\n",
    )
    .unwrap();
    let out = bin()
        .arg("identify-stiffness")
        .arg(&stiff)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("EI ="));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Bad measured data and synth options end in an error that names the
/// problem, never in NaN, inf, a fake 0 or an overwritten input.
#[test]
fn bad_inputs_to_the_workflow_are_errors_not_lies() {
    let dir = std::env::temp_dir().join(format!("srcbot-disc-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |args: &[&str]| {
        let out = bin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        let text = format!("{}{err}", String::from_utf8_lossy(&out.stdout));
        assert!(!text.contains("panicked"), "{args:?}: {text}");
        (out.status.code(), text)
    };
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let rep = dir.join("rep").display().to_string();
    // A value of 1e300 m: an error with its line and column.
    let huge = write("huge.csv", "t,g5_x\n0,0.01\n0.1,1e300\n0.2,0.01\n");
    let (code, text) = run(&["discrepancy", "fig6b", &huge, "--out", &rep]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("huge.csv:3:5") && text.contains("magnitude"),
        "{text}"
    );
    // Three rows: too few to fit and judge.
    let few = write("few.csv", "t,g5_x\n0,0.01\n0.1,0.01\n0.2,0.01\n");
    let (code, text) = run(&["discrepancy", "fig6b", &few, "--out", &rep]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("3 samples") && text.contains("at least 10"),
        "{text}"
    );
    // Times in ms: outside the scenario's 15 s, both spans named.
    let mut ms = String::from("t,g5_x\n");
    for k in 0..20 {
        ms.push_str(&format!("{},0.01\n", k * 100));
    }
    let ms = write("ms.csv", &ms);
    let (code, text) = run(&["discrepancy", "fig6b", &ms, "--out", &rep]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("0 s to 1900 s") && text.contains("0 to 15 s"),
        "{text}"
    );
    // `g+5_x` is not guider 5.
    let plus = write("plus.csv", "t,g+5_x\n0,0.01\n0.1,0.01\n");
    let (code, text) = run(&["discrepancy", "fig6b", &plus, "--out", &rep]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("unknown column `g+5_x`"), "{text}");
    // A byte-order mark is accepted (the first column is `t`).
    let m =
        srcbot::discrepancy::Measured::from_csv("\u{feff}t,g5_x\n0,0.01\n0.1,0.02\n", "bom.csv")
            .expect("a BOM is accepted");
    assert_eq!(m.times, vec![0.0, 0.1]);
    // Synth: a rate that gives one sample, a noise of 1e300, an effect twice.
    let out_csv = dir.join("s.csv").display().to_string();
    let (code, text) = run(&["synth", "fig6b", "--rate", "1e-9", "--out", &out_csv]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("sample(s)") && text.contains("at least 10"),
        "{text}"
    );
    let (code, text) = run(&["synth", "fig6b", "--noise", "1e300", "--out", &out_csv]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("noise") && text.contains("[0, 1]"), "{text}");
    let (code, text) = run(&[
        "synth",
        "fig6b",
        "--effect",
        "payload_mass=0.01",
        "--effect",
        "payload_mass=0.02",
        "--out",
        &out_csv,
    ]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("given twice"), "{text}");
    assert!(
        !std::path::Path::new(&out_csv).exists(),
        "no output left behind"
    );
    // Synth refuses to write over its scenario file.
    let mut sc = builtin("fig6b").unwrap();
    sc.sim.duration = 0.5;
    // A valid file: its schedule within the shorter run.
    sc.actuation.retain(|a| a.t <= sc.sim.duration);
    sc.external.retain(|e| e.t_start <= sc.sim.duration);
    let scen = write("sc.toml", &sc.to_toml().unwrap());
    let before = std::fs::read_to_string(&scen).unwrap();
    let (code, text) = run(&["synth", &scen, "--out", &scen]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("refusing to write over"), "{text}");
    assert_eq!(std::fs::read_to_string(&scen).unwrap(), before);
    // --out naming an existing file says so.
    let (code, text) = run(&["discrepancy", "fig6b", &few, "--out", &huge]);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("a file of that name exists"), "{text}");
    // θ-only data: the gap is in degrees, not a fake 0.00 mm.
    let theta = dir.join("theta.csv").display().to_string();
    let (code, text) = run(&["synth", &scen, "--observe", "all", "--out", &theta]);
    assert_eq!(code, Some(0), "{text}");
    let src = std::fs::read_to_string(&theta).unwrap();
    let mut m = srcbot::discrepancy::Measured::from_csv(&src, "theta.csv").unwrap();
    m.channels
        .retain(|c| c.quantity == srcbot::discrepancy::Quantity::Theta);
    let out = srcbot::discrepancy::run_workflow(
        &sc,
        &m,
        &srcbot::discrepancy::Options::default(),
        &|_, _, _| {},
    )
    .expect("θ-only data is valid");
    assert_eq!(out.nominal_holdout.overall_unit, "°");
    assert!(out.nominal_holdout.overall_mm > 0.0 && out.nominal_holdout.overall_mm.is_finite());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Cable channels are read for any cable up to twelve and checked against
/// the robot's own count: a six-cable column is accepted by the parser and
/// refused for the three-cable SRC-Bot, naming the column and the range.
#[test]
fn cable_channels_follow_the_robots_cable_count() {
    let src = "t,cable1_len,cable6_tension\n0,0.3,1\n0.01,0.3,1.5\n0.02,0.3,2\n";
    let m = Measured::from_csv(src, "six.csv").expect("cables 1..12 parse");
    assert!(m.check_cables(6, "six.csv").is_ok());
    let e = m.check_cables(3, "six.csv").unwrap_err().to_string();
    assert!(
        e.contains("cable6_tension") && e.contains("cables 1..3"),
        "{e}"
    );
    let e = Measured::from_csv("t,cable13_len\n0,1\n1,2\n", "x.csv")
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.csv:1:3") && e.contains("k = 1..12"), "{e}");
}
