//! Offscreen snapshot tests of the renderer with hand-built scenes.
//!
//! These need a graphics adapter; on a machine without a GPU install lavapipe
//! (`apt-get install mesa-vulkan-drivers libvulkan1`). A missing adapter is a
//! test failure, never a skip. `UPDATE_SNAPSHOTS=1` rewrites the references in
//! `headless_snapshots/`.

use std::path::PathBuf;

use srcbot::render::demo::{
    self, ArcRobot, bent_robot, bent_robot_with_force, ghost_overlay, locked_robot, straight_robot,
};
use srcbot::render::{
    AdapterPreference, Offscreen, OrbitCamera, Scene, Tolerance, assert_snapshot, compare_images,
};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

fn offscreen() -> Offscreen {
    let o = Offscreen::with_preference(AdapterPreference::Software)
        .unwrap_or_else(|e| panic!("no adapter for headless rendering: {e}"));
    eprintln!(
        "rendering on: {} ({}x MSAA)",
        o.adapter_description(),
        o.sample_count()
    );
    o
}

fn render(scene: &Scene) -> image::RgbaImage {
    offscreen()
        .render(scene, &OrbitCamera::default(), WIDTH, HEIGHT)
        .expect("render")
}

fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("headless_snapshots")
        .join(format!("{name}.png"))
}

fn check(name: &str, scene: &Scene) {
    let img = render(scene);
    match assert_snapshot(&img, &reference(name), &Tolerance::default()) {
        Ok(c) => eprintln!(
            "{name}: {} differing pixels, max channel difference {}",
            c.differing_pixels, c.max_channel_difference
        ),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn render_adapter_is_available() {
    let o = offscreen();
    assert!(!o.adapter_description().is_empty());
}

#[test]
fn render_straight_robot_matches_reference() {
    check("demo_straight", &straight_robot());
}

#[test]
fn render_bent_robot_matches_reference() {
    check("demo_bent_30deg", &bent_robot(30f32.to_radians(), 0.0));
}

#[test]
fn render_force_arrow_matches_reference() {
    check("demo_force_arrow", &bent_robot_with_force());
}

#[test]
fn render_locked_robot_matches_reference() {
    check("demo_locked", &locked_robot());
}

#[test]
fn render_ghost_overlay_matches_reference() {
    check("demo_ghost", &ghost_overlay());
}

#[test]
fn render_is_deterministic() {
    let mut o = offscreen();
    let scene = bent_robot(30f32.to_radians(), 1.0);
    let cam = OrbitCamera::default();
    let a = o.render(&scene, &cam, WIDTH, HEIGHT).unwrap();
    let b = o.render(&scene, &cam, WIDTH, HEIGHT).unwrap();
    let c = compare_images(&a, &b, &Tolerance::default());
    assert_eq!(c.differing_pixels, 0, "{c:?}");
}

/// The tolerance must not hide real changes: a few degrees more bend fails.
#[test]
fn render_comparison_catches_pose_change() {
    let mut o = offscreen();
    let cam = OrbitCamera::default();
    let a = o
        .render(&bent_robot(30f32.to_radians(), 0.0), &cam, WIDTH, HEIGHT)
        .unwrap();
    let b = o
        .render(&bent_robot(34f32.to_radians(), 0.0), &cam, WIDTH, HEIGHT)
        .unwrap();
    let c = compare_images(&b, &a, &Tolerance::default());
    eprintln!(
        "4 degrees more bend: {:.3} % differ",
        c.differing_fraction() * 100.0
    );
    assert!(
        !c.matches,
        "a 4 degree pose change passed the tolerance: {c:?}"
    );
}

/// The tolerance must not hide real changes: a missing cable fails.
#[test]
fn render_comparison_catches_missing_cable() {
    let mut o = offscreen();
    let cam = OrbitCamera::default();
    let full = straight_robot();
    let mut missing = full.clone();
    missing.cables.retain(|c| c.index != 1);
    let a = o.render(&full, &cam, WIDTH, HEIGHT).unwrap();
    let b = o.render(&missing, &cam, WIDTH, HEIGHT).unwrap();
    let c = compare_images(&b, &a, &Tolerance::default());
    eprintln!(
        "missing cable: {:.3} % differ",
        c.differing_fraction() * 100.0
    );
    assert!(!c.matches, "a missing cable passed the tolerance: {c:?}");
}

/// A slack cable is drawn differently from a taut one.
#[test]
fn render_comparison_catches_tension_change() {
    let mut o = offscreen();
    let cam = OrbitCamera::default();
    let slack = ArcRobot {
        tensions: [0.0; 3],
        ..ArcRobot::default()
    };
    let mut taut = slack;
    taut.tensions = [5.0; 3];
    let a = o.render(&slack.scene(), &cam, WIDTH, HEIGHT).unwrap();
    let b = o.render(&taut.scene(), &cam, WIDTH, HEIGHT).unwrap();
    let c = compare_images(&b, &a, &Tolerance::default());
    eprintln!(
        "tension change: {:.3} % differ",
        c.differing_fraction() * 100.0
    );
    assert!(!c.matches, "{c:?}");
}

/// Locking changes the look of the robot.
#[test]
fn render_comparison_catches_lock_change() {
    let mut o = offscreen();
    let cam = OrbitCamera::default();
    let mut locked = bent_robot(30f32.to_radians(), 0.0);
    let a = o.render(&locked, &cam, WIDTH, HEIGHT).unwrap();
    locked.locked = true;
    let b = o.render(&locked, &cam, WIDTH, HEIGHT).unwrap();
    let c = compare_images(&b, &a, &Tolerance::default());
    eprintln!(
        "lock change: {:.3} % differ",
        c.differing_fraction() * 100.0
    );
    assert!(!c.matches, "{c:?}");
}

#[test]
fn render_sizes_and_row_padding() {
    // 333 px * 4 B = 1332 B per row is not a multiple of 256: exercises the padding.
    let mut o = offscreen();
    let scene = demo::straight_robot();
    for (w, h) in [(333, 111), (64, 48), (1, 1)] {
        let img = o.render(&scene, &OrbitCamera::default(), w, h).unwrap();
        assert_eq!(img.dimensions(), (w, h));
    }
    assert!(o.render(&scene, &OrbitCamera::default(), 0, 10).is_err());
}
