//! Measured runs and discrepancy reports in the app: the residual tracker
//! against the workflow's own gap, seeking, and the UI (egui_kittest) with a
//! real sim thread: opening a measured run shows the ghost and the residual
//! plot, a bad file shows its line, and a report's augmented model shows a
//! smaller residual than its nominal one. Plus a headless snapshot of the
//! measured ghost and its residual lines.
//!
//! The case: the `excite` scenario cut to 3 s at dt = 2 ms, "measured" by
//! `synth` from a robot 20% softer about u_x (`stiffness_scale = [0.8, 1]`),
//! every guider's x, y, z, θ at 100 Hz with 0.3 mm noise.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::{By, NodeT, Queryable};
use srcbot::app::comparator::{Comparator, MeasuredRun};
use srcbot::app::driver::Driver;
use srcbot::app::report_view::ReportView;
use srcbot::app::sim_thread::{SimHandle, SimOptions, Speed};
use srcbot::app::ui::{AppUi, UiOptions};
use srcbot::discrepancy::analysis::{Window, estimate_noise, gaps};
use srcbot::discrepancy::synth::{Observe, SynthOptions, synth};
use srcbot::discrepancy::{Measured, Options, run_workflow};
use srcbot::sim::Scenario;
use srcbot::sim::scenario::builtin;

fn case() -> Scenario {
    let mut sc = builtin("excite").expect("built-in excite");
    sc.sim.duration = 3.0;
    sc.sim.integration.dt = 0.002;
    sc
}

fn measured(sc: &Scenario) -> Measured {
    let mut opts = SynthOptions {
        seed: 7,
        observe: Observe::parse("all").expect("observe all"),
        ..SynthOptions::default()
    };
    opts.effects.stiffness_scale = [0.8, 1.0];
    synth(sc, &opts).expect("synth")
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-app-measured-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The tracker's RMSE over the whole run, m.
fn tracked_rmse(sc: &Scenario, m: &Measured) -> f64 {
    let run = Arc::new(MeasuredRun::new(m.clone(), "m.csv", sc.robot.guiders).expect("run"));
    let (mut tracker, _rx, slot) = Comparator::new(run);
    let mut d = Driver::from_scenario(sc).expect("driver");
    let last = *m.times.last().expect("samples");
    while d.state().t <= last + 0.01 {
        tracker.step(&mut d).expect("step");
    }
    let s = slot.get().expect("status published");
    assert_eq!(s.samples, m.times.len(), "every sample compared once");
    s.rmse().expect("rmse")
}

#[test]
fn the_tracker_gives_the_workflows_gap_of_the_same_model() {
    // Reference: the discrepancy workflow's own numbers, `gaps(predict(..),
    // Window::All).overall_mm` of the nominal model. The tracker steps the
    // app's driver (the scenario's schedule as commands) and interpolates
    // between the same two steps as `predict`, so the two agree to rounding;
    // 1e-6 mm allows for the last bits of the command timing.
    let sc = case();
    let m = measured(&sc);
    let model = sc.model().expect("model");
    let p = srcbot::discrepancy::predict::predict(&model, &sc, &m.times).expect("predict");
    let want = gaps(&m, &p, &estimate_noise(&m), Window::All).overall_mm;
    let got = tracked_rmse(&sc, &m) * 1e3;
    assert!(
        (got - want).abs() < 1e-6,
        "tracker {got} mm, workflow {want} mm"
    );
    // The hidden 20% softer stiffness shows: well above the 0.3 mm noise
    // per axis (0.52 mm in 3-D).
    assert!(want > 2.0, "nominal gap {want} mm");
}

#[test]
fn a_clock_offset_and_frame_move_the_comparison_as_the_workflow_does() {
    // The observation-side effects act in the tracker as in `predict`:
    // same reference and tolerance as above.
    let mut sc = case();
    sc.effects.clock_offset = 0.02;
    sc.effects.measurement_frame = [0.003, -0.002, 0.001, 0.02, -0.01, 0.05];
    let m = measured(&case());
    let model = sc.model().expect("model");
    let p = srcbot::discrepancy::predict::predict(&model, &sc, &m.times).expect("predict");
    let want = gaps(&m, &p, &estimate_noise(&m), Window::All).overall_mm;
    let got = tracked_rmse(&sc, &m) * 1e3;
    assert!(
        (got - want).abs() < 1e-6,
        "tracker {got} mm, workflow {want} mm"
    );
    // The ghost is drawn in the robot's frame: the inverse of the frame maps
    // a measured point back onto the robot point that produced it (exact up
    // to rounding, 1e-12 m).
    let run = MeasuredRun::new(m.clone(), "m.csv", sc.robot.guiders).expect("run");
    let tau = m.times[10];
    let world = run.positions_at(tau, &sc.effects);
    let raw = run.positions_at(tau, &srcbot::sim::Effects::default());
    for ((g, w), (_, r)) in world.iter().zip(&raw) {
        let back = sc.effects.to_measurement_frame(*w);
        for k in 0..3 {
            assert!(
                (back[k] - r[k]).abs() < 1e-12,
                "guider {g}: {back:?} vs {r:?}"
            );
        }
    }
}

#[test]
fn replaying_the_plan_reaches_the_same_state_bit_for_bit() {
    // Seeking re-simulates `Driver::plan` from the start: it must land on the
    // state the run had there (the sim is deterministic; exact comparison).
    let sc = case();
    let mut a = Driver::from_scenario(&sc).expect("driver");
    a.run_to(700).expect("run");
    let at_700 = a.state().clone();
    a.run_to(1200).expect("run");
    let mut b = Driver::from_session(&a.plan()).expect("replay");
    b.run_to(700).expect("replay run");
    assert_eq!(*b.state(), at_700);
    // And forward past where the run was: the schedule still to come plays.
    let mut c = Driver::from_session(&a.plan()).expect("replay");
    c.run_to(1400).expect("replay run");
    a.run_to(1400).expect("run");
    assert_eq!(c.state(), a.state());
}

fn harness(app: AppUi) -> Harness<'static, AppUi> {
    Harness::builder()
        .with_size([1400.0, 900.0])
        .build_ui_state(|ui, app: &mut AppUi| app.show(ui, None), app)
}

fn wait_until(h: &mut Harness<'static, AppUi>, what: &str, cond: impl Fn(&AppUi) -> bool) {
    let t0 = Instant::now();
    loop {
        h.step();
        if cond(h.state()) {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn app_on(sc: &Scenario) -> AppUi {
    let sim = SimHandle::spawn(
        sc,
        SimOptions {
            speed: Speed::AsFastAsPossible,
            ..SimOptions::default()
        },
    )
    .expect("sim");
    AppUi::new(sim, UiOptions::default(), &sc.name)
}

/// Every measured sample of the current generation compared.
fn all_compared(a: &AppUi, n: usize) -> bool {
    a.measured.status.as_ref().is_some_and(|s| s.samples == n)
}

/// The residual RMSE the panel shows, mm.
fn shown_rmse(h: &Harness<'static, AppUi>) -> f64 {
    // Shown twice, in the Measured run panel and above the plots: the same text.
    let texts: Vec<String> = h
        .get_all_by_label_contains("residual RMSE so far")
        .map(|node| {
            let n = node.accesskit_node();
            n.label().or_else(|| n.value()).unwrap_or_default()
        })
        .collect();
    assert_eq!(texts.len(), 2, "{texts:?}");
    assert_eq!(texts[0], texts[1]);
    let text = texts[0].clone();
    let num = text
        .trim_start_matches("residual RMSE so far")
        .trim()
        .trim_end_matches("mm")
        .trim();
    num.parse()
        .unwrap_or_else(|_| panic!("cannot read the RMSE in {text:?}"))
}

#[test]
fn opening_a_measured_run_shows_the_ghost_and_the_residual_plot() {
    let sc = case();
    let m = measured(&sc);
    let dir = temp_dir("open");
    let good = dir.join("run.csv");
    std::fs::write(&good, m.to_csv()).expect("write csv");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t,g5_x,g5_y,g5_z\n0,0,0,0.3\n0.01,abc,0,0.3\n").expect("write bad");

    let mut h = harness(app_on(&sc));
    wait_until(&mut h, "the first published state", |a| a.latest.is_some());
    h.get_by_label("Measured run").click();
    h.run_steps(2);

    // A bad file: its line and what was expected, in the panel; no panic,
    // no run loaded.
    h.state_mut().measured.path = bad.display().to_string();
    h.get_by_label("Open measured run").click();
    h.run_steps(2);
    let err = h.state().measured.error.clone().unwrap_or_default();
    assert!(
        err.contains("bad.csv:3:") && err.contains("expected a number (m)"),
        "{err}"
    );
    // Shown in the panel and on the status line.
    assert_eq!(h.get_all_by_label_contains("bad.csv:3:").count(), 2);
    assert!(h.state().measured.run.is_none());

    h.state_mut().measured.path = good.display().to_string();
    h.get_by_label("Open measured run").click();
    wait_until(&mut h, "every sample compared", |a| {
        all_compared(a, m.times.len())
    });
    h.run_steps(2);
    // The sim runs on past the measured run's end: pause and jump back
    // into it with the time slider.
    h.get_by_label("Pause").click();
    h.run_steps(2);
    h.get(
        By::new()
            .label("jump to (s)")
            .role(egui::accesskit::Role::Slider),
    )
    .set_value_accesskit(1.5);
    h.run_steps(1);
    wait_until(&mut h, "the jump to 1.5 s", |a| {
        a.latest
            .as_ref()
            .is_some_and(|p| p.paused && (p.observation.t - 1.5).abs() < 0.003)
    });
    let scene = h.state().scene().expect("scene");
    let n = sc.robot.guiders;
    assert_eq!(scene.ghosts.len(), 1, "the measured ghost");
    assert_eq!(scene.ghosts[0].guiders.len(), n, "every guider measured");
    let red: Vec<_> = scene
        .trajectories
        .iter()
        .filter(|t| t.color == srcbot::app::measured::LINE_COLOR)
        .collect();
    assert_eq!(
        red.len(),
        n,
        "a line from each measured guider to the sim's"
    );
    // The lines join the measured and the simulated centre: one end on a
    // simulated guider (exact: the same numbers).
    for (l, g) in red.iter().zip(&scene.guiders) {
        assert_eq!(l.points_in_world[1], g.world_from_guider.position);
    }
    // The residual plot and its RMSE so far (the samples up to 1.5 s).
    h.get_by_label("residual (mm):");
    let shown = shown_rmse(&h);
    assert!(shown > 0.5, "RMSE shown {shown} mm");
    let series = &h.state().measured.series;
    assert_eq!(series.len(), n);
    assert!(
        series.iter().all(|s| !s.is_empty()),
        "a residual series per guider"
    );

    // The toggle hides the ghost and its lines.
    h.get_by_label_contains("show the measured ghost").click();
    h.run_steps(2);
    let scene = h.state().scene().expect("scene");
    assert!(scene.ghosts.is_empty());
    assert!(
        scene
            .trajectories
            .iter()
            .all(|t| t.color != srcbot::app::measured::LINE_COLOR)
    );
    let _ = std::fs::remove_dir_all(dir);
}

fn write_report(dir: &Path) -> (Measured, srcbot::discrepancy::Outcome) {
    let sc = case();
    let m = measured(&sc);
    let opts = Options {
        candidates: vec!["stiffness_scale"],
        max_effects: 1,
        ..Options::default()
    };
    let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
    srcbot::discrepancy::report::write_report(dir, &sc, &m, &out, &[]).expect("report");
    (m, out)
}

#[test]
fn a_report_switches_nominal_and_augmented_and_the_residual_drops() {
    let dir = temp_dir("report");
    let (m, out) = write_report(&dir);
    assert_eq!(
        out.chosen,
        vec!["stiffness_scale".to_string()],
        "the workflow names the hidden effect"
    );
    // A recording in a folder that does not exist fails at its creation,
    // the message starting with its path.
    let missing = dir.join("no_such_folder").join("runs.rrd");
    let e = srcbot::discrepancy::report::write_rrd(&missing, &case(), &m, &out).unwrap_err();
    assert!(
        matches!(
            &e,
            srcbot::discrepancy::report::RrdError::Record {
                err: srcbot::rr::RrError::Create { .. },
                ..
            }
        ),
        "{e:?}"
    );
    let p = missing.display();
    assert!(
        e.to_string()
            .starts_with(&format!("{p}: cannot create recording {p}: ")),
        "{e}"
    );
    let mut h = harness(app_on(&builtin("default").expect("default")));
    wait_until(&mut h, "the first published state", |a| a.latest.is_some());
    h.get_by_label("Measured run").click();
    h.run_steps(2);
    h.state_mut().measured.report_dir = dir.display().to_string();
    h.get_by_label("Open report").click();
    let n = m.times.len();
    wait_until(&mut h, "the nominal run compared", |a| {
        all_compared(a, n) && a.latest.as_ref().is_some_and(|p| p.model.guiders() == 5)
    });
    h.run_steps(2);
    h.get_by_label("effects: stiffness_scale");
    let nominal = shown_rmse(&h);
    // Reference: the workflow's whole-run gap of each model (the tracker
    // equals it to rounding, see the first test); the label has 2 decimals.
    let noise = &out.noise;
    let want_nominal = gaps(&m, &out.nominal, noise, Window::All).overall_mm;
    let want_aug = gaps(&m, &out.augmented, noise, Window::All).overall_mm;
    assert!(
        (nominal - want_nominal).abs() <= 0.006,
        "nominal shown {nominal} mm, workflow {want_nominal} mm"
    );

    h.get_by_label("augmented").click();
    let gen0 = h.state().measured.status.as_ref().map(|s| s.generation);
    wait_until(&mut h, "the augmented run compared", |a| {
        a.measured
            .status
            .as_ref()
            .is_some_and(|s| Some(s.generation) > gen0 && s.samples == n)
    });
    h.run_steps(2);
    let aug = shown_rmse(&h);
    assert!(
        (aug - want_aug).abs() <= 0.006,
        "augmented shown {aug} mm, workflow {want_aug} mm"
    );
    eprintln!("residual RMSE shown: nominal {nominal} mm, augmented {aug} mm");
    assert!(
        aug < 0.5 * nominal,
        "the gap shrinks: nominal {nominal} mm, augmented {aug} mm"
    );
    // And back.
    h.get_by_label("nominal").click();
    let gen1 = h.state().measured.status.as_ref().map(|s| s.generation);
    wait_until(&mut h, "the nominal run again", |a| {
        a.measured
            .status
            .as_ref()
            .is_some_and(|s| Some(s.generation) > gen1 && s.samples == n)
    });
    h.run_steps(2);
    assert!((shown_rmse(&h) - nominal).abs() < 1e-9);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_broken_report_folder_says_which_file() {
    let dir = temp_dir("broken");
    let e = ReportView::load(&dir).unwrap_err().to_string();
    assert!(e.contains("scenario.toml") && e.contains("missing"), "{e}");
    let (_, _) = write_report(&dir);
    std::fs::write(dir.join("summary.json"), "{\n  \"verdict_kind\": 3\n}\n").expect("write");
    let e = ReportView::load(&dir).unwrap_err().to_string();
    assert!(e.contains("summary.json:2:"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn snapshot_measured_ghost_with_residual_lines() {
    use srcbot::render::{AdapterPreference, Offscreen, Tolerance, assert_snapshot};
    let sc = case();
    let m = measured(&sc);
    // At 2.8 s the softer robot lags the nominal one by about 44 mm at the top.
    let t = 2.8;
    let (model, obs, inputs, _) = srcbot::viz::simulate_to(&sc, t).expect("simulate");
    let mut scene =
        srcbot::viz::build_scene(&model, &obs, &inputs, &srcbot::viz::SceneOptions::default());
    let run = MeasuredRun::new(m, "m.csv", sc.robot.guiders).expect("run");
    let points = run.positions_at(t, &sc.effects);
    assert_eq!(
        points.len(),
        sc.robot.guiders,
        "every guider measured at {t} s"
    );
    let (ghost, lines) = srcbot::viz::measured_ghost(
        &points,
        &obs,
        srcbot::app::measured::GHOST_COLOR,
        srcbot::app::measured::LINE_COLOR,
    );
    scene.ghosts.push(ghost);
    scene.trajectories.extend(lines);
    let mut o = Offscreen::with_preference(AdapterPreference::Software)
        .unwrap_or_else(|e| panic!("no adapter for headless rendering: {e}"));
    let camera = srcbot::viz::camera_for(&scene, None);
    let img = o.render(&scene, &camera, 320, 240).expect("render");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("headless_snapshots")
        .join("sim_measured_ghost.png");
    if let Err(e) = assert_snapshot(&img, &path, &Tolerance::default()) {
        panic!("{e}");
    }
}

#[test]
fn the_command_line_opens_a_report_and_refuses_a_bad_measured_file() {
    use std::process::Command;
    let bin = env!("CARGO_BIN_EXE_srcbot");
    let dir = temp_dir("cli");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t,g5_x\n0,0.01\n0.01,0.0x\n").expect("write");
    let out = Command::new(bin)
        .args([
            "app",
            "excite",
            "--headless",
            "--exit-after",
            "0.1",
            "--measured",
        ])
        .arg(&bad)
        .output()
        .expect("run srcbot");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a bad file must fail: {err}");
    assert!(
        err.contains("bad.csv:3:") && err.contains("expected a number"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let rep = dir.join("rep");
    write_report(&rep);
    let out = Command::new(bin)
        .args([
            "app",
            "--headless",
            "--speed",
            "0",
            "--exit-after",
            "1",
            "--report",
        ])
        .arg(&rep)
        .arg("--trajectory-out")
        .arg(dir.join("traj.csv"))
        .output()
        .expect("run srcbot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The report's scenario ran (excite moves the tip within its first
    // second; the default scenario would stand still).
    let traj = std::fs::read_to_string(dir.join("traj.csv")).expect("trajectory");
    let xs: Vec<f64> = traj
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(1)?.parse().ok())
        .collect();
    let max = xs.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(max > 0.01, "tip x reached {max} m");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_jump_from_a_cached_state_lands_where_a_jump_from_the_start_does() {
    use srcbot::app::timeline::Checkpoints;
    // Exact comparisons: a cached copy steps on bit for bit (the sim is
    // deterministic and the copy holds the whole driver and tracker).
    let sc = case();
    let m = measured(&sc);
    let run = Arc::new(MeasuredRun::new(m, "m.csv", sc.robot.guiders).expect("run"));
    let (mut tracker, _rx, _slot) = Comparator::new(run);
    let mut d = Driver::from_scenario(&sc).expect("driver");
    let mut cache = Checkpoints::new(100, 300);
    while d.state().step < 1400 {
        tracker.step(&mut d).expect("step");
        cache.offer(&d, Some(&tracker));
    }
    assert_eq!(cache.len(), 14, "a copy every 100 steps");
    let (want_state, want_status) = (d.state().clone(), tracker.status().clone());
    // Jump to 1400 again: the latest copy at or before 1400 - 300.
    let (saved_d, saved_t) = cache.before(1400).expect("a copy").clone();
    assert_eq!(saved_d.state().step, 1100);
    let mut d2 = saved_d;
    let mut t2 = tracker.clone();
    t2.resume(saved_t.as_ref().expect("tracker copy"));
    while d2.state().step < 1400 {
        t2.step(&mut d2).expect("step");
    }
    assert_eq!(*d2.state(), want_state);
    let mut got = t2.status().clone();
    assert_eq!(
        got.generation,
        want_status.generation + 1,
        "a new generation"
    );
    got.generation = want_status.generation;
    assert_eq!(got, want_status, "the same comparisons so far");
    assert!(
        cache.before(299).is_none(),
        "nothing 300 steps before step 299"
    );
    cache.clear();
    assert!(cache.is_empty());
}

#[test]
fn the_sim_thread_jumps_back_and_forth_onto_the_same_states() {
    use srcbot::app::sim_thread::SimMessage;
    // A 14 s run at dt = 2 ms: a jump back to 13 s can start from the cached
    // state at 3 s. Reference: a fresh driver run to the same step, compared
    // exactly.
    let sc = case();
    let sim = SimHandle::spawn(
        &sc,
        SimOptions {
            paused: true,
            speed: Speed::AsFastAsPossible,
            ..SimOptions::default()
        },
    )
    .expect("sim");
    let wait_step = |step: u64| {
        let t0 = Instant::now();
        loop {
            if let Some(p) = sim.latest()
                && p.step == step
            {
                return p;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "no state at step {step}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    for (t, step) in [(14.0, 7000), (13.0, 6500), (2.0, 1000), (13.0, 6500)] {
        sim.send(SimMessage::Seek(t));
        let p = wait_step(step);
        let mut d = Driver::from_scenario(&sc).expect("driver");
        d.run_to(step).expect("run");
        let (o, _) = d.observe().expect("observe");
        assert_eq!(p.observation, o, "jump to {t} s");
        assert!(p.paused, "a jump keeps the sim paused");
    }
}

#[test]
fn cable_channels_are_compared_as_the_workflow_compares_them() {
    // Reference: the workflow's per-cable gaps over the whole run (lengths
    // up to their mean offset, tensions at the motor). The tracker uses the
    // same interpolation and the same applied motor forces, so they agree to
    // rounding (1e-9 mm, 1e-9 N).
    let sc = case();
    let opts = SynthOptions {
        seed: 11,
        observe: Observe::parse("cables").expect("observe cables"),
        effects: srcbot::sim::Effects {
            actuation_delay: 0.03,
            ..Default::default()
        },
        ..SynthOptions::default()
    };
    let m = synth(&sc, &opts).expect("synth");
    let model = sc.model().expect("model");
    let p = srcbot::discrepancy::predict::predict(&model, &sc, &m.times).expect("predict");
    let want = gaps(&m, &p, &estimate_noise(&m), Window::All);
    let run = Arc::new(MeasuredRun::new(m.clone(), "c.csv", sc.robot.guiders).expect("run"));
    assert!(
        run.guiders().is_empty(),
        "no guider positions in a cables file"
    );
    let (mut tracker, _rx, _slot) = Comparator::new(run);
    let mut d = Driver::from_scenario(&sc).expect("driver");
    while d.state().t <= m.times.last().copied().unwrap_or(0.0) + 0.01 {
        tracker.step(&mut d).expect("step");
    }
    let got = &tracker.status().cables;
    assert_eq!(got.len(), 3);
    for (g, w) in got.iter().zip(&want.cables) {
        assert_eq!(g.cable, w.cable);
        let (gl, wl) = (
            g.len_rmse().expect("len") * 1e3,
            w.len_rmse_mm.expect("len"),
        );
        let (gt, wt) = (
            g.tension_rmse().expect("tension"),
            w.tension_rmse_n.expect("tension"),
        );
        assert!(
            (gl - wl).abs() < 1e-9,
            "cable {}: length {gl} vs {wl} mm",
            g.cable
        );
        assert!(
            (gt - wt).abs() < 1e-9,
            "cable {}: tension {gt} vs {wt} N",
            g.cable
        );
    }
    // The hidden 30 ms delay shows in the tensions: above the 0.05 N noise.
    let worst = got
        .iter()
        .filter_map(|c| c.tension_rmse())
        .fold(0.0, f64::max);
    assert!(worst > 0.1, "tension RMSE {worst} N");
}

#[test]
fn a_sample_on_a_step_end_is_compared_in_the_app_as_in_the_report() {
    // Reference: the workflow's gaps of the nominal model (`predict`). Both
    // the app's comparator and `predict` put a sample that lies on a step's
    // end onto the next step (the rule of `sim::runner::Sampler`), so the
    // app's running RMSE equals the report's gap to rounding (1e-9 mm,
    // 1e-9 N), also where the commanded forces jump: every sample here lies
    // on a step's end, and the excite scenario's force steps (0.3 s, 0.8 s,
    // ...) are sample times.
    let sc = case();
    let opts = SynthOptions {
        seed: 5,
        observe: Observe::parse("all+cables").expect("observe all and cables"),
        ..SynthOptions::default()
    };
    let mut m = synth(&sc, &opts).expect("synth");
    let dt = sc.sim.integration.dt;
    for (k, t) in m.times.iter_mut().enumerate() {
        *t = (5 * k) as f64 * dt;
    }
    assert!(
        m.times.iter().any(|&t| (t - 0.3).abs() < 1e-12),
        "a force step falls on a sample"
    );
    let model = sc.model().expect("model");
    let p = srcbot::discrepancy::predict::predict(&model, &sc, &m.times).expect("predict");
    let want = gaps(&m, &p, &estimate_noise(&m), Window::All);
    let run = Arc::new(MeasuredRun::new(m.clone(), "s.csv", sc.robot.guiders).expect("run"));
    let (mut comparator, _rx, slot) = Comparator::new(run);
    let mut d = Driver::from_scenario(&sc).expect("driver");
    while d.state().t <= m.times.last().copied().unwrap_or(0.0) + 0.01 {
        comparator.step(&mut d).expect("step");
    }
    let s = slot.get().expect("status published");
    assert_eq!(s.samples, m.times.len(), "every sample compared once");
    let got = s.rmse().expect("rmse") * 1e3;
    assert!(
        (got - want.overall_mm).abs() < 1e-9,
        "positions: app {got} mm, report {} mm",
        want.overall_mm
    );
    assert_eq!(s.cables.len(), 3, "the three cables compared");
    for (g, w) in s.cables.iter().zip(&want.cables) {
        let (gt, wt) = (
            g.tension_rmse().expect("tension"),
            w.tension_rmse_n.expect("tension"),
        );
        assert!(
            (gt - wt).abs() < 1e-9,
            "cable {}: tension app {gt} N, report {wt} N",
            g.cable
        );
        let (gl, wl) = (
            g.len_rmse().expect("len") * 1e3,
            w.len_rmse_mm.expect("len"),
        );
        assert!(
            (gl - wl).abs() < 1e-9,
            "cable {}: length {gl} vs {wl} mm",
            g.cable
        );
    }
}
