//! `cargo bench --bench scale`: memory and start-up time of long chains.
//!
//! Prints, for the default multibody formulation, the peak resident memory
//! (`VmHWM` of `/proc/self/status`) of runs with many guiders, and the wall
//! time of the start at the static equilibrium under gravity. Each case runs
//! in a child process of this binary, so the peaks of different cases do not
//! mix. Targets (checked by reading the figures, not asserted): a
//! 2000-guider run under 100 MB, the gravity start of 500 guiders under 1 s.
//! `cargo bench --bench scale -- CASE..` runs only the named cases (e.g.
//! `bent_start:500`; `-- --help` lists the kinds). The `step_cables` cases
//! print the cost of one step of multi-section robots with up to 12 cables
//! (it should grow linearly in guiders and in cables). Asserts nothing:
//! time is noisy on a shared machine.

use srcbot::sim::run::run_streaming;
use srcbot::sim::{
    ExternalForce, InitialCondition, Inputs, Model, RobotParams, Scenario, SimSettings,
    StaticSolver,
};
use std::process::Command;
use std::time::Instant;

/// The environment variable naming the case a child process runs.
const CASE_VAR: &str = "SRCBOT_SCALE_CASE";

/// Peak resident set size of this process, bytes (Linux `VmHWM`).
fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The default robot with n guiders, standing on its base (gravity −z) or
/// hanging from it (gravity +z: the chain in tension, whose equilibrium
/// exists for any n; standing, the bottom chamber would close entirely
/// beyond about 700 guiders, n m g > K L0).
fn model(n: usize, hanging: bool) -> Model {
    let p = RobotParams {
        guiders: n,
        gravity: [0.0, 0.0, if hanging { 9.81 } else { -9.81 }],
        ..RobotParams::default()
    };
    Model::new(p, Default::default(), &SimSettings::default()).expect("valid model")
}

/// Cables pulling unequally and a sideways load on the top guider: a
/// spatial bend whose Jacobian couples every segment through gravity.
fn bending_inputs(n: usize) -> Inputs {
    Inputs {
        motor_forces: vec![3.0, 1.0, 0.5],
        external: vec![ExternalForce {
            guider: n,
            force: [0.05, 0.03, 0.0],
        }],
        moments: Vec::new(),
        lock: false,
    }
}

/// A robot of `sections` sections of `per` guiders each (the default chamber
/// parameters, gravity off) with `cables` cables spread around the circle,
/// cable j ending at the top of section (j mod sections) + 1.
fn cable_robot(sections: usize, per: usize, cables: usize) -> Model {
    use srcbot::sim::params::{CableParams, SectionParams};
    let p = RobotParams {
        guiders: sections * per,
        gravity: [0.0; 3],
        sections: (0..sections)
            .map(|_| SectionParams {
                guiders: per,
                ..SectionParams::default()
            })
            .collect(),
        cables: (0..cables)
            .map(|j| CableParams {
                angle_deg: Some(360.0 * j as f64 / cables as f64),
                end: Some(per * (j % sections + 1)),
                ..CableParams::default()
            })
            .collect(),
        ..RobotParams::default()
    };
    Model::new(p, Default::default(), &SimSettings::default()).expect("valid model")
}

/// µs per ROS34PW2 step of `m`, released from a gentle bend with every
/// cable pulling lightly (best of 3 runs of `steps` steps).
fn step_cost(m: &Model, steps: usize) -> Result<f64, srcbot::sim::SimError> {
    let n = m.guiders();
    let mut s = m.straight_state();
    for i in 0..n {
        s.q[4 * i] = 0.02;
        s.q[4 * i + 1] = -0.01;
    }
    let inp = Inputs {
        motor_forces: (0..m.cable_count())
            .map(|j| 0.1 + 0.1 * (j % 3) as f64)
            .collect(),
        ..Inputs::default()
    };
    let mut ws = m.workspace();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        for _ in 0..steps {
            srcbot::sim::step(m, &mut s, &inp, &mut ws)?;
        }
        best = best.min(t.elapsed().as_secs_f64() / steps as f64);
    }
    Ok(best * 1e6)
}

/// One case, in this process: prints one line.
fn run_case(case: &str) {
    let (kind, n) = case.split_once(':').expect("case is kind:n");
    let n: usize = if kind == "step_cables" {
        0
    } else {
        n.parse().expect("guider count")
    };
    match kind {
        // A run of 0.1 s (100 steps of 1 ms, ROS34PW2) from the given start,
        // observed every step and the observations dropped.
        "run_standing" | "run_hanging" | "run_straight" => {
            let mut sc = Scenario::empty("scale");
            sc.robot.guiders = n;
            if kind == "run_hanging" {
                sc.robot.gravity = [0.0, 0.0, 9.81];
            }
            sc.sim.duration = 0.1;
            sc.sim.initial = if kind == "run_straight" {
                InitialCondition::Straight
            } else {
                InitialCondition::Gravity
            };
            let m = sc.model().expect("valid model");
            let t = Instant::now();
            let mut samples = 0u64;
            let r = run_streaming(&m, &sc, 1, |_, _| samples += 1);
            let wall = t.elapsed().as_secs_f64();
            let peak = peak_rss().map_or(f64::NAN, |b| b as f64 / 1e6);
            match r {
                Ok(s) => println!(
                    "  {kind:<13} n = {n:>5}: peak RSS {peak:>7.1} MB, {} steps, {samples} observations, {wall:.2} s wall",
                    s.steps
                ),
                Err(e) => println!(
                    "  {kind:<13} n = {n:>5}: failed ({e}); peak RSS {peak:.1} MB, {wall:.2} s wall"
                ),
            }
        }
        // A static equilibrium from the straight pose: under gravity alone
        // (standing or hanging), or hanging and bent by `bending_inputs`.
        "standing_start" | "hanging_start" | "bent_start" | "bent_start_dense" => {
            let m = model(n, kind != "standing_start");
            let inputs = if kind.starts_with("bent") {
                bending_inputs(n)
            } else {
                Inputs::default()
            };
            let solver = if kind == "bent_start_dense" {
                StaticSolver::Dense
            } else {
                StaticSolver::Auto
            };
            let t = Instant::now();
            let r = m.equilibrium_with(&m.straight_state(), &inputs, solver);
            let wall = t.elapsed().as_secs_f64();
            let peak = peak_rss().map_or(f64::NAN, |b| b as f64 / 1e6);
            match r {
                Ok(s) => {
                    let o = m.observe(&s, &inputs, &mut m.workspace()).expect("observe");
                    let tip = o.tip_in_world();
                    println!(
                        "  {kind:<16} n = {n:>5}: {wall:>8.3} s wall, peak RSS {peak:>7.1} MB, tip ({:.6}, {:.6}, {:.6}) m",
                        tip.x, tip.y, tip.z
                    )
                }
                Err(e) => println!("  {kind:<16} n = {n:>5}: {wall:>8.3} s wall to the error: {e}"),
            }
        }
        // Step cost with sections and cables: `step_cables:S` runs S (a
        // label) = `1x5x3` style sections x guiders per section x cables.
        "step_cables" => {
            let dims: Vec<usize> = case["step_cables:".len()..]
                .split('x')
                .map(|v| v.parse().expect("SxGxC"))
                .collect();
            let (sections, per, cables) = (dims[0], dims[1], dims[2]);
            let m = cable_robot(sections, per, cables);
            let steps = 100_000 / (sections * per);
            match step_cost(&m, steps) {
                Ok(us) => println!(
                    "  step_cables      {sections} x {per:>2} guiders, {cables:>2} cables: {us:>8.2} µs per step, {:.3} µs per guider, {:.4} µs per guider and cable",
                    us / (sections * per) as f64,
                    us / (sections * per * cables) as f64
                ),
                Err(e) => println!("  step_cables {sections}x{per}x{cables}: failed ({e})"),
            }
        }
        _ => panic!("unknown case {case}"),
    }
}

/// The kinds of case of [`run_case`] that take a guider count.
const COUNT_KINDS: &[&str] = &[
    "run_standing",
    "run_hanging",
    "run_straight",
    "standing_start",
    "hanging_start",
    "bent_start",
    "bent_start_dense",
];

/// The command line, and the `--bench` that cargo passes to a
/// `harness = false` bench (ignored).
#[derive(clap::Parser)]
#[command(name = "scale", about = "Memory and start-up time of long chains")]
struct Args {
    /// Cases to run (default: the list in `main`): KIND:GUIDERS with KIND
    /// one of run_standing, run_hanging, run_straight, standing_start,
    /// hanging_start, bent_start, bent_start_dense; or
    /// step_cables:SECTIONSxGUIDERSxCABLES.
    #[arg(value_name = "CASE", value_parser = case_name)]
    cases: Vec<String>,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// A case as [`run_case`] reads it, checked before a child process runs it.
fn case_name(s: &str) -> Result<String, String> {
    let count = |v: &str| v.parse::<usize>().is_ok_and(|n| n >= 1);
    let ok = match s.split_once(':') {
        Some(("step_cables", dims)) => {
            let d: Vec<&str> = dims.split('x').collect();
            d.len() == 3 && d.iter().all(|v| count(v))
        }
        Some((kind, n)) => COUNT_KINDS.contains(&kind) && count(n),
        None => false,
    };
    if ok {
        Ok(s.to_owned())
    } else {
        Err(format!(
            "expected KIND:GUIDERS (KIND one of {}) or step_cables:SECTIONSxGUIDERSxCABLES, counts ≥ 1",
            COUNT_KINDS.join(", ")
        ))
    }
}

fn main() {
    if let Ok(case) = std::env::var(CASE_VAR) {
        run_case(&case);
        return;
    }
    // `cargo bench --bench scale -- CASE..` runs only the named cases.
    let Args { cases: named, .. } = clap::Parser::parse();
    let cases: Vec<String> = if named.is_empty() {
        [
            "run_straight:2000",
            "run_hanging:2000",
            "run_straight:1000",
            "run_standing:500",
            "standing_start:200",
            "standing_start:500",
            "standing_start:1000",
            "hanging_start:1000",
            "hanging_start:2000",
            "bent_start_dense:200",
            "bent_start:200",
            "bent_start:500",
            "bent_start:1000",
            "step_cables:1x5x3",
            "step_cables:1x20x3",
            "step_cables:2x10x3",
            "step_cables:2x10x6",
            "step_cables:1x50x3",
            "step_cables:1x50x12",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    } else {
        named
    };
    let exe = std::env::current_exe().expect("own path");
    println!("Long chains, multibody formulation (each case in its own process):");
    for case in cases {
        let out = Command::new(&exe)
            .env(CASE_VAR, &case)
            .output()
            .expect("run a case");
        print!("{}", String::from_utf8_lossy(&out.stdout));
        if !out.status.success() {
            println!(
                "  {case}: the child failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
    }
}
