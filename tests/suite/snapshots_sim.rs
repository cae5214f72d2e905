//! Snapshot tests of real sim scenes: scenario -> sim -> `viz::build_scene`
//! -> offscreen render -> compare with `headless_snapshots/sim_*.png`.
//!
//! Needs a graphics adapter (lavapipe: `apt-get install mesa-vulkan-drivers
//! libvulkan1`); a missing adapter fails. `UPDATE_SNAPSHOTS=1` rewrites the
//! references. The tolerance is `render::Tolerance::default()` (see
//! `render::compare`); a sim change that moves a guider by a few millimetres
//! fails these tests on purpose: look at the `.diff.png`, then accept with
//! `UPDATE_SNAPSHOTS=1` if the change is intended.

use std::path::PathBuf;

use srcbot::render::{AdapterPreference, Offscreen, Scene, Tolerance, assert_snapshot};
use srcbot::sim::scenario::builtin;
use srcbot::viz::{self, SceneOptions};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 240;

fn scene_at(name: &str, time: f64) -> (Scene, srcbot::sim::Observation) {
    let scenario = builtin(name).unwrap_or_else(|| panic!("no built-in scenario {name}"));
    let (model, obs, inputs, _) = viz::simulate_to(&scenario, time).expect("simulate");
    (
        viz::build_scene(&model, &obs, &inputs, &SceneOptions::default()),
        obs,
    )
}

fn check(name: &str, scene: &Scene) {
    let mut o = Offscreen::with_preference(AdapterPreference::Software)
        .unwrap_or_else(|e| panic!("no adapter for headless rendering: {e}"));
    eprintln!("rendering on: {}", o.adapter_description());
    let camera = viz::camera_for(scene, None);
    let img = o.render(scene, &camera, WIDTH, HEIGHT).expect("render");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("headless_snapshots")
        .join(format!("{name}.png"));
    match assert_snapshot(&img, &path, &Tolerance::default()) {
        Ok(c) => eprintln!("{name}: {} differing pixels", c.differing_pixels),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn snapshot_sim_straight_at_rest() {
    let (scene, obs) = scene_at("default", 1.0);
    assert!(
        obs.tip_in_world().z > 0.25,
        "the robot should stand upright"
    );
    check("sim_straight_rest", &scene);
}

#[test]
fn snapshot_sim_inplane_bend_cable1() {
    // Fig 6(b): 7 N on cable 1 only until 5 s.
    let (scene, obs) = scene_at("fig6b", 4.5);
    assert!(
        obs.tip_in_world().x.abs() > 0.01,
        "cable 1 should bend the robot"
    );
    check("sim_inplane_cable1", &scene);
}

#[test]
fn snapshot_sim_spatial_bend() {
    // Cables 1, 2, 3 act in turn (the last from 7 s).
    let (scene, _) = scene_at("spatial_a", 9.5);
    check("sim_spatial_a", &scene);
}

#[test]
fn snapshot_sim_30deg_with_top_force() {
    // 30° posture, 2 N on the top guider from 1 s to 6 s.
    let (scene, _) = scene_at("load_30deg_top", 4.0);
    assert_eq!(scene.arrows.len(), 1, "the force arrow must be drawn");
    check("sim_load_30deg_top", &scene);
}

#[test]
fn snapshot_sim_locked() {
    // Locked at 1 s, cables released at 2 s, 1 N tip load 3-5 s.
    let (scene, obs) = scene_at("lock_demo", 4.0);
    assert!(
        obs.locked.iter().all(|&l| l),
        "all segments locked: {:?}",
        obs.locked
    );
    assert!(scene.locked);
    check("sim_locked", &scene);
}

#[test]
fn snapshot_sim_ghost_overlay() {
    // The loaded posture over a ghost of the unloaded one.
    let (mut scene, _) = scene_at("load_30deg_top", 5.0);
    let (_, before) = scene_at("load_30deg_top", 0.5);
    scene.ghosts.push(viz::ghost(&before, [0.3, 0.5, 0.9, 0.3]));
    check("sim_ghost_overlay", &scene);
}

/// The scene of the static equilibrium of `sc` under cable tensions (N).
fn statics_scene(
    sc: &srcbot::sim::Scenario,
    tensions: &[f64],
) -> (Scene, srcbot::sim::Observation) {
    let model = sc.model().expect("model");
    let inputs = srcbot::sim::Inputs {
        motor_forces: tensions.to_vec(),
        ..Default::default()
    };
    let state = model.equilibrium(&inputs).expect("equilibrium");
    let obs = model
        .observe(&state, &inputs, &mut model.workspace())
        .expect("observe");
    (
        viz::build_scene(&model, &obs, &inputs, &SceneOptions::default()),
        obs,
    )
}

fn two_section() -> srcbot::sim::Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/tdcr_two_section.toml");
    srcbot::sim::Scenario::load(&path).expect("asset")
}

#[test]
fn snapshot_two_sections_in_an_s() {
    // Section 1 bent towards +y by its 90° tendon, section 2 back towards
    // -y by its -30° and 210° tendons: an S in the y-z plane.
    let (scene, obs) = statics_scene(&two_section(), &[4.0, 0.0, 0.0, 0.0, 1.5, 1.5]);
    let mid = obs.world_from_guider[9].rotation.column(2).y;
    let top = obs.world_from_guider[19].rotation.column(2).y;
    assert!(
        mid > 0.2 && top < mid - 0.1,
        "not an S: axis y {mid} at disk 10, {top} at the tip"
    );
    assert_eq!(scene.cables.len(), 6);
    // Section 1's cables end at disk 10: base, its hole, 10 disks.
    assert_eq!(scene.cables[0].points_in_world.len(), 12);
    assert_eq!(scene.cables[3].points_in_world.len(), 22);
    check("sim_two_sections_s", &scene);
}

#[test]
fn snapshot_helical_cable() {
    // One cable on a one-turn helix, pulled at 2 N: bent and twisted.
    let mut sc = two_section();
    sc.robot.cables = vec![srcbot::sim::params::CableParams {
        radius: Some(0.01),
        helix: Some(srcbot::sim::params::Helix {
            start_deg: 0.0,
            pitch_deg_per_m: 900.0,
        }),
        ..Default::default()
    }];
    sc.actuation.clear();
    let (scene, obs) = statics_scene(&sc, &[2.0]);
    assert!(obs.tip_in_world().xy().norm() > 0.03);
    assert_eq!(scene.cables.len(), 1);
    check("sim_helical_cable", &scene);
}

#[test]
fn snapshot_command_writes_png() {
    let dir = std::env::temp_dir().join(format!("srcbot-snapshot-{}", std::process::id()));
    let out = dir.join("frame.png");
    let report = viz::snapshot(
        "fig6b",
        1.0,
        &out,
        Some(viz::parse_size("160x120").unwrap()),
        Some(viz::parse_camera("-120,20,0.6").unwrap()),
    )
    .expect("snapshot");
    let img = image::open(&out).expect("png written").to_rgba8();
    assert_eq!(img.dimensions(), (160, 120));
    assert!(!report.adapter.is_empty());
    let _ = std::fs::remove_dir_all(dir);
    assert!(viz::snapshot("no_such_scenario", 1.0, &out, None, None).is_err());
    assert!(viz::parse_size("12").is_err());
    assert!(viz::parse_camera("1,2").is_err());
}
