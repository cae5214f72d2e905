//! UI tests of the desktop app with egui_kittest: the real `AppUi` drawn on
//! a test harness (no window), talking to a real sim thread.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::{By, Queryable};
use srcbot::app::sim_thread::{Published, SimHandle, SimOptions};
use srcbot::app::ui::{AppUi, UiOptions};
use srcbot::sim::scenario::builtin;

fn harness(app: AppUi) -> Harness<'static, AppUi> {
    Harness::builder()
        .with_size([1400.0, 900.0])
        .build_ui_state(|ui, app: &mut AppUi| app.show(ui, None), app)
}

/// Waits (running UI frames) until `cond` holds for the newest published
/// state; panics with `what` after 20 s of wall time.
fn wait_for(h: &mut Harness<'static, AppUi>, what: &str, cond: impl Fn(&Published) -> bool) {
    let t0 = Instant::now();
    loop {
        h.step();
        if let Some(p) = h.state().sim.latest()
            && cond(&p)
        {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The slider (not its numeric entry) labelled `label`.
fn slider<'h>(h: &'h Harness<'static, AppUi>, label: &'h str) -> egui_kittest::Node<'h> {
    h.get(By::new().label(label).role(egui::accesskit::Role::Slider))
}

fn running_app(paused: bool) -> AppUi {
    let sim = SimHandle::spawn(
        &builtin("default").unwrap(),
        SimOptions {
            paused,
            ..SimOptions::default()
        },
    )
    .unwrap();
    AppUi::new(sim, UiOptions::default(), "default")
}

#[test]
fn moving_a_slider_changes_the_force_the_sim_receives() {
    let mut h = harness(running_app(true));
    wait_for(&mut h, "the first published state", |_| true);
    slider(&h, "F2 (N)").set_value_accesskit(12.5);
    h.run_steps(2);
    assert_eq!(
        h.state().motors.forces,
        [0.0, 12.5, 0.0],
        "slider value in the UI state"
    );
    // The sim thread has applied it: its commanded controls and the inputs of
    // its next step carry 12.5 N on cable 2 and nothing else.
    wait_for(&mut h, "the sim to receive F2 = 12.5 N", |p| {
        p.controls.forces == [0.0, 12.5, 0.0] && p.inputs.motor_forces == [0.0, 12.5, 0.0]
    });
}

#[test]
fn the_lock_button_toggles_the_models_lock() {
    let mut h = harness(running_app(false));
    wait_for(&mut h, "the first published state", |_| true);
    // Pull all three cables so the chambers close to the lock gap.
    for k in 1..=3 {
        slider(&h, &format!("F{k} (N)")).set_value_accesskit(25.0);
    }
    h.run_steps(2);
    h.get_by_label_contains("click to lock").click();
    h.run_steps(2);
    wait_for(&mut h, "lock commanded", |p| p.controls.lock);
    // The model engages every chamber's lock once compressed (25 N per cable
    // shortens each chamber by ~ 75 N / 5136 N/m = 15 mm > the 4 mm gap).
    wait_for(&mut h, "all locks engaged", |p| {
        p.observation.locked.iter().all(|l| *l)
    });
    assert!(
        h.query_by_label_contains("click to unlock").is_some(),
        "the button shows the rigid state"
    );
    h.get_by_label_contains("click to unlock").click();
    h.run_steps(2);
    wait_for(&mut h, "locks released", |p| {
        !p.controls.lock && p.observation.locked.iter().all(|l| !*l)
    });
    assert!(h.query_by_label_contains("click to lock").is_some());
}

#[test]
fn the_panels_show_the_state_they_are_given() {
    // A detached handle: the test publishes the state itself.
    let (sim, _rx, slot) = SimHandle::detached();
    let app = AppUi::new(sim, UiOptions::default(), "default");
    let mut h = harness(app);
    // Build a real published state: the default robot bent by 8 N on cable 1.
    let mut d = srcbot::app::driver::Driver::new(&builtin("default").unwrap()).unwrap();
    d.apply(srcbot::app::driver::Command::Forces {
        forces: vec![8.0, 0.0, 0.0],
    })
    .unwrap();
    d.run_to(200).unwrap();
    let (observation, inputs) = d.observe().unwrap();
    let model = d.shared_model();
    let tip = observation.tip_in_world();
    let theta1 = observation.segments[0].theta.to_degrees();
    slot.publish(Published {
        observation,
        inputs,
        controls: d.controls().clone(),
        robot: model.params().clone(),
        dt: model.integration().dt,
        model,
        step: 200,
        real_time_factor: 123.25,
        step_cost: 7.5e-6,
        behind: 0.0,
        falling_behind: false,
        paused: true,
        speed: Default::default(),
        pending: 0,
        recorded: 1,
        error: None,
        recording: false,
        recording_note: None,
    });
    h.run_steps(3);
    assert_eq!(
        h.state().motors.forces,
        [8.0, 0.0, 0.0],
        "sliders follow the sim's controls"
    );
    // Top bar: the numbers given, formatted as documented.
    h.get_by_label_contains("RTF 123.25");
    h.get_by_label_contains("step 7.5 µs");
    // Readouts: tip x in mm to 2 decimals, segment 1's bend in degrees.
    h.get_by_label_contains(&format!("x {:8.2} mm", tip.x * 1e3));
    h.get_by_label_contains(&format!("{theta1:.2}"));
    assert!(
        tip.x > 0.01,
        "8 N on cable 1 bends toward +x: tip x = {} m",
        tip.x
    );
    // Paused state: the button offers to run.
    h.get_by_label("Run");
}

fn wait_until(h: &mut Harness<'static, AppUi>, what: &str, cond: impl Fn(&AppUi) -> bool) {
    let t0 = Instant::now();
    loop {
        h.step();
        if cond(h.state()) {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn the_hardware_panel_mirrors_the_sliders_to_the_emulated_motors() {
    use srcbot::hw::BridgeState;
    let mut h = harness(running_app(true));
    h.get_by_label("Hardware").click();
    h.run_steps(2);
    h.get_by_label("Connect").click();
    wait_until(&mut h, "every emulated motor to answer", |a| {
        a.hardware
            .snapshot
            .as_ref()
            .is_some_and(|s| s.state == BridgeState::Connected)
    });
    h.get_by_label("Arm").click();
    wait_until(&mut h, "armed", |a| {
        a.hardware
            .snapshot
            .as_ref()
            .is_some_and(|s| s.state == BridgeState::Armed)
    });
    h.get_by_label("mirror the sliders to the motors").click();
    slider(&h, "F1 (N)").set_value_accesskit(10.0);
    // The bridge slews to 10 N on motor 1; the current is F r / (kt η) of the
    // hardware config (10 N -> 0.1126 A with the defaults, see docs/hardware.md).
    wait_until(&mut h, "motor 1 commanded 10 N", |a| {
        a.hardware
            .snapshot
            .as_ref()
            .is_some_and(|s| (s.motors[0].commanded_force_n - 10.0).abs() < 1e-9)
    });
    let cfg = srcbot::hw::HardwareConfig::default();
    let s = h.state().hardware.snapshot.clone().unwrap();
    let expected_a = 10.0 * cfg.spool_radius_m / (cfg.torque_constant_nm_per_a * cfg.efficiency);
    assert!(
        (s.motors[0].commanded_current_a - expected_a).abs() < 1e-6,
        "{} A vs {expected_a} A",
        s.motors[0].commanded_current_a
    );
    // Escape is the emergency stop: latched, disarmed, mirroring off.
    h.key_press(egui::Key::Escape);
    wait_until(&mut h, "emergency stop latched", |a| {
        a.hardware
            .snapshot
            .as_ref()
            .is_some_and(|s| s.estop_latched && s.state != BridgeState::Armed)
    });
    assert!(!h.state().hardware.mirror);
}

#[test]
fn dragging_a_guider_pulls_it_and_shift_pins_it() {
    use srcbot::app::camera;
    let mut h = harness(running_app(true));
    wait_for(&mut h, "the first published state", |_| true);
    h.run_steps(2);
    let (rect, cam, top) = {
        let a = h.state();
        let p = a.latest.clone().unwrap();
        let t = p.observation.world_from_guider[4].translation;
        (
            a.viewport.rect.unwrap(),
            a.viewport.camera,
            glam::Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        )
    };
    let size = glam::Vec2::new(rect.width(), rect.height());
    let px = camera::project(&cam, top, size).unwrap();
    let p0 = rect.min + egui::vec2(px.x, px.y);
    let p1 = p0 + egui::vec2(80.0, 0.0);
    h.drag_at(p0);
    h.step();
    h.hover_at(p0 + egui::vec2(40.0, 0.0));
    h.step();
    h.hover_at(p1);
    h.step();
    // The sim receives a spring on the top guider (picked under the cursor)
    // whose anchor lies to the camera's right of the guider, on the
    // camera-facing plane through it.
    wait_for(&mut h, "a drag spring on guider 5", |p| {
        p.controls.drag.is_some_and(|s| s.guider == 5)
    });
    let p = h.state().sim.latest().unwrap();
    let s = p.controls.drag.unwrap();
    let anchor = glam::Vec3::new(
        s.anchor_in_world[0] as f32,
        s.anchor_in_world[1] as f32,
        s.anchor_in_world[2] as f32,
    );
    let (right, _) = camera::view_axes(&cam);
    assert!(
        (anchor - top).dot(right) > 0.01,
        "anchor {anchor} vs guider {top}"
    );
    let normal = (cam.eye() - cam.target).normalize();
    assert!((anchor - top).dot(normal).abs() < 1e-4, "on the drag plane");
    // The next step's inputs carry its force: k (anchor - p), at most 5 N.
    let f = p
        .inputs
        .external
        .iter()
        .find(|e| e.guider == 5)
        .expect("drag force in the inputs");
    let mag = (f.force[0].powi(2) + f.force[1].powi(2) + f.force[2].powi(2)).sqrt();
    assert!(mag > 0.1 && mag <= 5.0 + 1e-12, "|F| = {mag} N");
    assert!(
        h.state().scene().unwrap().guiders[4].highlighted,
        "picked guider highlighted"
    );
    // Release with Shift held: the drag becomes a pinned spring.
    h.event_modifiers(
        egui::Event::PointerButton {
            pos: p1,
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: egui::Modifiers::SHIFT,
        },
        egui::Modifiers::SHIFT,
    );
    h.step();
    wait_for(&mut h, "drag released and pinned", |p| {
        p.controls.drag.is_none() && p.controls.pins.len() == 1
    });
}

/// The first view at the default 1400x900 window: the plots' panel gets at
/// least a quarter of the window's height (its top row, the plot toggles,
/// at or above y = 900 · 3/4 = 675 px), each legend is a row above its
/// plot, not over it, and the plots are large enough to read: at least
/// 150 px tall below their legend rows, and at least 150 px wide each,
/// four side by side between the side panels.
#[test]
fn the_first_view_gives_the_plots_a_quarter_of_the_window() {
    let mut h = harness(running_app(false));
    wait_for(&mut h, "a few steps", |p| p.observation.t > 0.05);
    h.run_steps(3);
    let top = h.get_by_label("window").rect().top();
    assert!(
        top <= 675.0,
        "the plots' panel starts at y = {top} (window 900)"
    );
    let mut lefts = Vec::new();
    for title in ["θ (°):", "tip (mm):", "tension (N):", "energy (J):"] {
        let r = h.get_by_label(title).rect();
        assert!(r.top() > top, "{title} above the panel's toggles: {r:?}");
        assert!(
            r.bottom() <= 900.0 - 150.0,
            "{title}'s plot below it is under 150 px: {r:?}"
        );
        lefts.push(r.left());
    }
    for w in lefts.windows(2) {
        assert!(w[1] - w[0] >= 150.0, "plots {lefts:?} narrower than 150 px");
    }
}
