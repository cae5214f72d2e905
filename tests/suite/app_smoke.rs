//! Smoke tests of the real `srcbot` binary's app: under Xvfb (a real X11
//! window, drawn with whatever Vulkan/GL driver Mesa offers, lavapipe in CI)
//! and headless, each running a scripted drag for a few seconds of sim time.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_srcbot")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-smoke-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The script with its screenshot path filled in.
fn script(dir: &Path) -> PathBuf {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/smoke_drag.toml"
    ))
    .unwrap();
    let shot = dir.join("app.png");
    let p = dir.join("script.toml");
    std::fs::write(&p, src.replace("SCREENSHOT", shot.to_str().unwrap())).unwrap();
    p
}

/// (t, tip x, y, z) rows of the app's trajectory CSV.
fn read_tip(path: &Path) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap().split(',').take(4).collect::<Vec<_>>(),
        ["t", "tip_x", "tip_y", "tip_z"]
    );
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

/// The drag pulled the top guider toward +y: the tip's y rose by more than
/// 5 mm while dragged (a 5 N cap on a robot whose 1 N tip load deflects it
/// ~ 75 mm, so far more is expected; 5 mm rules out noise) and came back
/// after the release.
fn check_response(rows: &[[f64; 4]]) {
    assert!(rows.len() > 100, "{} samples", rows.len());
    let at = |t: f64| {
        rows.iter()
            .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
            .unwrap()
    };
    let before = at(0.25);
    let during = rows
        .iter()
        .filter(|r| r[0] > 0.3 && r[0] < 1.8)
        .map(|r| r[2])
        .fold(f64::MIN, f64::max);
    let after = at(2.5);
    assert!(
        before[2].abs() < 1e-3,
        "at rest before the drag: y = {}",
        before[2]
    );
    assert!(
        during - before[2] > 5e-3,
        "the drag moved the tip by {} m in y",
        during - before[2]
    );
    assert!(after[2] < during, "released: y {} < {}", after[2], during);
}

#[test]
fn the_app_runs_under_xvfb_with_a_scripted_drag_and_exits_cleanly() {
    let dir = tmpdir("xvfb");
    let traj = dir.join("traj.csv");
    let out = Command::new("xvfb-run")
        .args([
            "-a",
            "-s",
            "-screen 0 1400x900x24",
            bin(),
            "app",
            "--size",
            "1280x800",
            "--script",
        ])
        .arg(script(&dir))
        .arg("--trajectory-out")
        .arg(&traj)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("xvfb-run must be installed (.ci/run installs xvfb)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("drawing with"),
        "names its adapter: {stderr}"
    );
    check_response(&read_tip(&traj));
    // The screenshot is the composed frame: not blank. Reference: a uniform
    // image has zero variance; the UI has text, panels and the robot, so the
    // luminance standard deviation is far above 5/255.
    let img = image::open(dir.join("app.png"))
        .expect("screenshot written")
        .to_rgb8();
    assert_eq!(img.dimensions(), (1280, 800));
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let sd = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    assert!(sd > 5.0, "screenshot looks blank: mean {mean}, sd {sd}");
}

#[test]
fn the_app_runs_headless_with_a_scripted_drag() {
    let dir = tmpdir("headless");
    let traj = dir.join("traj.csv");
    let session = dir.join("session.toml");
    let out = Command::new(bin())
        .args(["app", "--headless", "--script"])
        .arg(script(&dir))
        .arg("--trajectory-out")
        .arg(&traj)
        .arg("--session-out")
        .arg(&session)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    check_response(&read_tip(&traj));
    // The recorded session holds the drag.
    let s = srcbot::app::driver::Session::load(&session).unwrap();
    assert!(s.events.iter().any(|e| matches!(
        e.command,
        srcbot::app::driver::Command::Drag { spring: Some(_) }
    )));
}

/// Scripted actions at `--speed 0` cost no wall time beyond the sim's own
/// work: 300 actions 10 ms of sim time apart (3 s of sim time, about 0.1 s
/// of sim work) end within 3 s in all. Reference: a sim thread that waited
/// out its 20 ms command timeout at each hold before publishing the held
/// state took 20 ms per action, 6 s for these; the bound leaves room for a
/// loaded machine.
#[test]
fn headless_scripted_actions_cost_no_wall_time_between_them() {
    let dir = tmpdir("actions");
    let mut text = String::new();
    for k in 1..=300 {
        text.push_str(&format!(
            "[[action]]\nt = {:?}\nforces = [{:?}, 0.0, 0.0]\n",
            k as f64 * 0.01,
            (k % 5) as f64
        ));
    }
    text.push_str("[[action]]\nt = 3.02\nquit = true\n");
    let path = dir.join("actions.toml");
    std::fs::write(&path, text).unwrap();
    let t = std::time::Instant::now();
    let out = Command::new(bin())
        .args(["app", "--headless", "--speed", "0", "--script"])
        .arg(&path)
        .output()
        .unwrap();
    let wall = t.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    println!("300 scripted actions: {wall:.2} s wall");
    assert!(wall < 3.0, "300 scripted actions took {wall:.2} s");
}

#[test]
fn no_display_is_a_clear_error_not_a_panic() {
    let out = Command::new(bin())
        .args(["app", "--exit-after", "0.1"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("cannot open a window"), "{stderr}");
    assert!(stderr.contains("xvfb-run"), "says what to do: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_bad_scenario_file_is_a_clear_error() {
    let dir = tmpdir("bad");
    let f = dir.join("bad.toml");
    std::fs::write(&f, "[robot]\nguider_mass = -1.0\n").unwrap();
    let out = Command::new(bin())
        .args(["app", "--headless"])
        .arg(&f)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("bad.toml"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let bad_script = dir.join("s.toml");
    std::fs::write(&bad_script, "[[action]]\nt = 1\nfly = true\n").unwrap();
    let out = Command::new(bin())
        .args(["app", "--headless", "--script"])
        .arg(&bad_script)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("s.toml:3:"), "{stderr}");
}

#[test]
fn no_gpu_driver_is_a_clear_error_not_a_panic() {
    // Only Vulkan, with no driver to load: the app must say what to install.
    let out = Command::new("xvfb-run")
        .args(["-a", bin(), "app", "--exit-after", "0.1"])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("WGPU_BACKEND", "vulkan")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("cannot draw"), "{stderr}");
    assert!(stderr.contains("mesa-vulkan-drivers"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn the_app_records_a_rerun_file_that_matches_its_trajectory() {
    let dir = tmpdir("rrd");
    let traj = dir.join("traj.csv");
    let rrd = dir.join("app.rrd");
    let out = Command::new(bin())
        .args(["app", "--headless", "--rrd"])
        .arg(&rrd)
        .arg("--script")
        .arg(script(&dir))
        .arg("--trajectory-out")
        .arg(&traj)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    let rec = srcbot::rr::read::Recording::open(&rrd).expect("a complete recording");
    let tip = rec.scalars("world/robot/tip");
    // One frame per 10 ms of sim time over the ~2.6 s run (the app quits at
    // 2.6 s of sim time, give or take a frame).
    assert!(tip.len() > 200, "{} tip frames", tip.len());
    // The plot samples and the recording come from the same sim states: where
    // their times agree the tip positions agree bit for bit.
    let rows = read_tip(&traj);
    let mut matched = 0;
    for s in &tip {
        if let Some(r) = rows.iter().find(|r| (r[0] - s.t).abs() < 1e-9) {
            assert_eq!(s.values, [r[1], r[2], r[3]], "t = {}", s.t);
            matched += 1;
        }
    }
    assert!(matched > 100, "{matched} common samples");
}
