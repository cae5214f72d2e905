//! Render benchmark (no criterion): median time of one 1280x720 offscreen
//! frame over 20 frames, and the time to tessellate a scene.
//!
//! `CARGO_TARGET_DIR=... cargo bench --bench render`

use std::time::{Duration, Instant};

use srcbot::render::demo::{bent_robot_with_force, ghost_overlay};
use srcbot::render::{Offscreen, OrbitCamera};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn report(name: &str, samples: Vec<Duration>) {
    let min = *samples.iter().min().expect("samples");
    let max = *samples.iter().max().expect("samples");
    let n = samples.len();
    println!(
        "{name:<48} median {:>9.3} ms  (min {:.3}, max {:.3}, n = {n})",
        median(samples).as_secs_f64() * 1e3,
        min.as_secs_f64() * 1e3,
        max.as_secs_f64() * 1e3,
    );
}

fn main() {
    let t = Instant::now();
    let mut offscreen = match Offscreen::new() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("render bench: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "adapter: {} ({}x MSAA), setup {:.1} ms",
        offscreen.adapter_description(),
        offscreen.sample_count(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let camera = OrbitCamera::default();
    for (name, scene) in [
        ("bent robot + force arrow", bent_robot_with_force()),
        ("bent robot + ghost", ghost_overlay()),
    ] {
        // Warm-up: pipeline creation, buffer growth.
        offscreen
            .render(&scene, &camera, 1280, 720)
            .expect("render");
        let samples = (0..20)
            .map(|_| {
                let t = Instant::now();
                let img = offscreen
                    .render(&scene, &camera, 1280, 720)
                    .expect("render");
                std::hint::black_box(img);
                t.elapsed()
            })
            .collect();
        report(&format!("render 1280x720 + readback: {name}"), samples);
    }

    // Scene building from a sim state (observation + inputs), the per-frame
    // cost the app pays before rendering.
    let scenario = srcbot::sim::scenario::builtin("load_30deg_top").expect("built-in scenario");
    let (model, obs, inputs, observations) =
        srcbot::viz::simulate_to(&scenario, 4.0).expect("simulate");
    let options = srcbot::viz::SceneOptions::default();
    let samples = (0..200)
        .map(|_| {
            let t = Instant::now();
            let scene = srcbot::viz::build_scene(&model, &obs, &inputs, &options);
            std::hint::black_box(scene);
            t.elapsed()
        })
        .collect();
    report("build_scene (load_30deg_top at 4 s)", samples);
    let scene = srcbot::viz::snapshot_scene(&model, &obs, &inputs, &observations);
    let camera = srcbot::viz::camera_for(&scene, None);
    offscreen
        .render(&scene, &camera, 1280, 720)
        .expect("render");
    let samples = (0..20)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(
                offscreen
                    .render(&scene, &camera, 1280, 720)
                    .expect("render"),
            );
            t.elapsed()
        })
        .collect();
    report("render 1280x720 + readback: sim scene + trail", samples);
}
