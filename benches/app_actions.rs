//! `cargo bench --bench app_actions`: the wall time of 1000 scripted
//! actions in a headless app session (`srcbot app --headless --script S
//! --speed 0`). Not run in CI. Prints figures; asserts nothing.
//!
//! The script sets the cable forces every 10 ms of sim time (1000 actions
//! over 10 s, then quits), on the default scenario. The sim's own work for
//! those 10 s is a fraction of a second (`srcbot simulate default
//! --duration 10`, printed beside); the goal is under 2 s for the whole
//! session, so that an action costs no wall time beyond the sim's work.

use std::process::Command;
use std::time::Instant;

const ACTIONS: usize = 1000;

fn main() {
    let bin = env!("CARGO_BIN_EXE_srcbot");
    let dir = std::env::temp_dir().join(format!("srcbot-bench-actions-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut script = String::new();
    for k in 1..=ACTIONS {
        script.push_str(&format!(
            "[[action]]\nt = {:?}\nforces = [{:?}, 0.0, 0.0]\n\n",
            k as f64 * 0.01,
            (k % 7) as f64
        ));
    }
    script.push_str(&format!(
        "[[action]]\nt = {:?}\nquit = true\n",
        (ACTIONS + 1) as f64 * 0.01
    ));
    let path = dir.join("actions.toml");
    std::fs::write(&path, script).expect("script");
    let xdg = dir.join("xdg");
    std::fs::create_dir_all(&xdg).expect("xdg dir");

    let t = Instant::now();
    let sim = Command::new(bin)
        .args(["simulate", "default", "--duration", "10", "--out"])
        .arg(dir.join("sim.csv"))
        .output()
        .expect("srcbot simulate");
    let sim_s = t.elapsed().as_secs_f64();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );

    let t = Instant::now();
    let out = Command::new(bin)
        .args(["app", "--headless", "--speed", "0", "--script"])
        .arg(&path)
        .env("XDG_RUNTIME_DIR", &xdg)
        .output()
        .expect("srcbot app");
    let wall = t.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!(
        "{ACTIONS} headless scripted actions over 10 s of sim time: {wall:.2} s wall ({:.2} ms per action; target < 2 s); the same 10 s simulated alone: {sim_s:.2} s",
        wall * 1e3 / ACTIONS as f64
    );
    let _ = std::fs::remove_dir_all(&dir);
}
