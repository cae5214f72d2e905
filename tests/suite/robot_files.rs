//! Robot files: sections, per-cable routing and ends, rod backbones, tip
//! moments, checked against an independent Cosserat-rod solution of the
//! Rao et al. 2021 benchmark robot and against closed forms.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use srcbot::sim::params::{CableParams, Helix};
use srcbot::sim::{ExternalForce, ExternalMoment, Inputs, Model, Scenario};

const ASSET: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/tdcr_two_section.toml");
const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/tdcr_benchmark_reference.json"
);

/// The robot's length (two 0.2 m sections), m.
const LENGTH: f64 = 0.4;

fn benchmark() -> Scenario {
    Scenario::load(std::path::Path::new(ASSET)).expect("the shipped robot file loads")
}

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(REFERENCE).expect("reference file");
    serde_json::from_str(&text).expect("reference JSON")
}

fn vec3(v: &serde_json::Value) -> Vector3<f64> {
    let a: Vec<f64> = serde_json::from_value(v.clone()).expect("3-vector");
    Vector3::new(a[0], a[1], a[2])
}

/// Tip position (m) and rotation of the equilibrium under cable tensions
/// (N), a tip force (N) and a tip moment (N·m), world frame.
fn tip(
    model: &Model,
    tensions: &[f64],
    f: Vector3<f64>,
    m: Vector3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let n = model.guiders();
    let inputs = Inputs {
        motor_forces: tensions.to_vec(),
        external: vec![ExternalForce {
            guider: n,
            force: f.into(),
        }],
        moments: vec![ExternalMoment {
            guider: n,
            moment: m.into(),
        }],
        lock: false,
    };
    let s = model.equilibrium(&inputs).expect("equilibrium");
    let mut ws = model.workspace();
    let o = model.observe(&s, &inputs, &mut ws).expect("observe");
    let top = o.world_from_guider.last().expect("guiders");
    (top.translation, top.rotation)
}

/// Twist of a rotation about its own z axis (swing-twist decomposition), rad.
fn twist(r: &Matrix3<f64>) -> f64 {
    let q = UnitQuaternion::from_matrix(r);
    2.0 * q.k.atan2(q.w)
}

/// Reference: `tests/data/tdcr_benchmark_reference.json`, written by
/// `tools/tdcr_cosserat_reference.py`: the subsegment Cosserat-rod model of
/// the Rao et al. 2021 benchmark (their tdcr-modeling code's VCref_solver:
/// Kirchhoff-Cosserat rod between disks, straight tendons between holes,
/// point loads at the disks), solved independently by multiple shooting.
/// The benchmark's criterion, and the tolerance: the tip within 1% of the
/// robot's length (4 mm). Our chain has one constant-curvature segment per
/// disk interval, the same tendon mechanics, and no shear; it lands within
/// about 0.15 mm on these cases (printed).
#[test]
fn two_section_benchmark_matches_the_cosserat_reference() {
    let model = benchmark().model().expect("model");
    assert_eq!((model.guiders(), model.cable_count()), (20, 6));
    let r = reference();
    let mut worst = 0.0f64;
    let mut checked = 0;
    for case in r["cases"].as_array().expect("cases") {
        let name = case["name"].as_str().unwrap_or("?");
        if name.starts_with("helix") {
            continue;
        }
        let t: Vec<f64> = serde_json::from_value(case["tensions_n"].clone()).expect("tensions");
        let (p, _) = tip(
            &model,
            &t,
            vec3(&case["tip_force_n"]),
            vec3(&case["tip_moment_nm"]),
        );
        let want = vec3(&case["tip_m"]);
        let err = (p - want).norm();
        println!(
            "{name}: ours {:.3} {:.3} {:.3} mm, Cosserat {:.3} {:.3} {:.3} mm, {:.3} mm apart",
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            want.x * 1e3,
            want.y * 1e3,
            want.z * 1e3,
            err * 1e3
        );
        // The case must bend the robot for the comparison to mean anything.
        assert!(want.xy().norm() > 0.05, "{name}: reference barely bent");
        assert!(
            err < 0.01 * LENGTH,
            "{name}: tip {:.3} mm from the reference",
            err * 1e3
        );
        worst = worst.max(err);
        checked += 1;
    }
    assert_eq!(checked, 6);
    println!("largest tip distance {:.3} mm", worst * 1e3);
}

/// A single cable on a helix of one turn over the robot (angle 0 at the
/// base, +900°/m, 18° per disk interval), ending at the top, on the
/// benchmark's backbone. Reference: the same independent Cosserat-rod
/// solution (`helix_one_turn_*` cases): the rod bends and twists (the
/// cable's pull on each disk has a tangential part). Tolerances: the tip
/// within 1% of the length (the benchmark's criterion), the tip frame within
/// 2° of the reference's, and its twist about its own axis within 10% of
/// the reference's (which must be above 2°, so the test sees a twist).
#[test]
fn helical_cable_bends_and_twists_like_the_cosserat_reference() {
    let mut sc = benchmark();
    sc.robot.cables = vec![CableParams {
        radius: Some(0.01),
        helix: Some(Helix {
            start_deg: 0.0,
            pitch_deg_per_m: 900.0,
        }),
        end: Some(20),
        ..CableParams::default()
    }];
    sc.actuation.clear();
    let model = sc.model().expect("model");
    let r = reference();
    let mut checked = 0;
    for case in r["cases"].as_array().expect("cases") {
        let name = case["name"].as_str().unwrap_or("?");
        if !name.starts_with("helix") {
            continue;
        }
        let t: Vec<f64> = serde_json::from_value(case["tensions_n"].clone()).expect("tensions");
        let (p, rot) = tip(&model, &t, Vector3::zeros(), Vector3::zeros());
        let want = vec3(&case["tip_m"]);
        let rows: Vec<Vec<f64>> =
            serde_json::from_value(case["tip_rotation"].clone()).expect("rotation");
        let rref = Matrix3::from_fn(|a, b| rows[a][b]);
        let err = (p - want).norm();
        let frame = (rot.transpose() * rref).trace().clamp(-1.0, 3.0);
        let frame_deg = ((frame - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
        let (tw, tw_ref) = (twist(&rot), twist(&rref));
        println!(
            "{name}: ours {:.3} {:.3} {:.3} mm, Cosserat {:.3} {:.3} {:.3} mm ({:.3} mm apart); tip frames {frame_deg:.3}° apart; twist {:.3}° vs {:.3}°",
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            want.x * 1e3,
            want.y * 1e3,
            want.z * 1e3,
            err * 1e3,
            tw.to_degrees(),
            tw_ref.to_degrees()
        );
        assert!(want.xy().norm() > 0.01, "{name}: reference barely bent");
        assert!(
            tw_ref.abs() > 2f64.to_radians(),
            "{name}: reference not twisted"
        );
        assert!(err < 0.01 * LENGTH, "{name}: tip {:.3} mm off", err * 1e3);
        assert!(frame_deg < 2.0, "{name}: tip frame {frame_deg:.3}° off");
        assert!(
            (tw - tw_ref).abs() < 0.1 * tw_ref.abs(),
            "{name}: twist {tw} vs {tw_ref} rad"
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}

/// A pure moment M about x on the tip of the straight rod robot bends every
/// disk interval by the same angle M L0 / EI about x (the moment is the same
/// in every segment and stays along x as the robot bends): the tip lies on
/// the circular arc of curvature κ = M / EI, at (0, -(1 - cos κℓ)/κ,
/// sin(κℓ)/κ). The chain is exact here (constant curvature, arc length kept
/// by the rod's axial spring): tolerance 1e-9 m, rounding of the Newton
/// solve.
#[test]
fn tip_moment_bends_a_rod_into_the_closed_form_arc() {
    let model = benchmark().model().expect("model");
    let ei = 54e9 * std::f64::consts::PI * 0.0007f64.powi(4) / 4.0;
    let m = 0.003;
    let (p, _) = tip(&model, &[], Vector3::zeros(), Vector3::new(m, 0.0, 0.0));
    let k = m / ei;
    let want = Vector3::new(0.0, -(1.0 - (k * LENGTH).cos()) / k, (k * LENGTH).sin() / k);
    println!("tip {p:?}, arc {want:?}");
    assert!(want.y.abs() > 0.01);
    assert!(
        (p - want).norm() < 1e-9,
        "{} m off the arc",
        (p - want).norm()
    );
}

/// A cable ending at disk 10 loads only section 1: above disk 10 nothing
/// acts, so section 2 stays straight (every bend there below 1e-12 rad:
/// exact in the model, rounding only) while section 1 bends.
#[test]
fn a_cable_ending_midway_bends_only_its_section() {
    let model = benchmark().model().expect("model");
    let inputs = Inputs {
        motor_forces: vec![2.0],
        ..Inputs::default()
    };
    let s = model.equilibrium(&inputs).expect("equilibrium");
    for i in 0..20 {
        let th = s.q[4 * i].hypot(s.q[4 * i + 1]);
        if i < 10 {
            assert!(th > 1e-3, "segment {} bends only {th} rad", i + 1);
        } else {
            assert!(th < 1e-12, "segment {} of section 2 bends {th} rad", i + 1);
        }
    }
}

/// The SRC-Bot written out as a robot file (one section, three cables at
/// 0°, 120°, 240° on the default circle) is the default robot: the same
/// equilibrium under three cable forces and a tip load, to 1e-12 m (the
/// only difference is 120° converted from degrees instead of 2π/3).
#[test]
fn the_srcbot_as_a_robot_file_is_the_default_robot() {
    let text = "[robot]\ngravity = [0.0, 0.0, -9.81]\n\n[[robot.section]]\nguiders = 5\n\n\
                [[robot.cable]]\nangle_deg = 0.0\n\n[[robot.cable]]\nangle_deg = 120.0\n\n\
                [[robot.cable]]\nangle_deg = 240.0\n";
    let sc = Scenario::from_toml(text, "srcbot.toml").expect("parses");
    let a = sc.model().expect("model");
    let b = Model::default_robot();
    let f = Vector3::new(0.2, -0.1, 0.0);
    let (pa, _) = tip(&a, &[3.0, 1.0, 0.5], f, Vector3::zeros());
    let (pb, _) = tip(&b, &[3.0, 1.0, 0.5], f, Vector3::zeros());
    assert!(pb.xy().norm() > 0.005);
    assert!((pa - pb).norm() < 1e-12, "{pa:?} vs {pb:?}");
}

/// Line of the first line of `text` containing `needle` (1-based).
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .expect("needle")
        + 1
}

/// Each mistake in a robot file is reported with the file, the line of the
/// key at fault and what was expected (reference: the file text).
#[test]
fn robot_file_errors_name_file_line_and_expectation() {
    let base = std::fs::read_to_string(ASSET).expect("asset");
    let cases: [(&str, &str, &str, &str); 4] = [
        // A cable ending beyond the robot.
        ("end = 20", "end = 25", "end = 25", "a guider from 1 to 20"),
        // A hole outside its guider (guider_radius 12 mm).
        (
            "radius = 0.01\nangle_deg = -30.0\nend = 10",
            "radius = 0.02\nangle_deg = -30.0\nend = 10",
            "radius = 0.02",
            "within guider",
        ),
        // A routing that turns by 180° from one disk to the next.
        (
            "radius = 0.01\nangle_deg = 210.0\nend = 10",
            "radius = 0.01\nangles_deg = [210, 210, 30, 30, 30, 30, 30, 30, 30, 30, 30]\nend = 10",
            "angles_deg =",
            "turns by less than 90°",
        ),
        // A per-guider list running past the cable's end: the cable would
        // end below guiders it passes.
        (
            "radius = 0.01\nangle_deg = 90.0\nend = 10",
            "radii = [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]\nangle_deg = 90.0\nend = 10",
            "radii =",
            "ends at guider 10",
        ),
    ];
    for (from, to, key, expected) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let e = Scenario::from_toml(&text, "robot.toml").expect_err(to);
        let msg = e.to_string();
        let line = line_of(&text, key);
        println!("{msg}");
        assert!(
            msg.starts_with(&format!("robot.toml:{line}")),
            "{msg} (line {line})"
        );
        assert!(msg.contains(expected), "{msg}");
    }
}

/// `text` with the `nth` (0-based) occurrence of `from` replaced by `to`.
fn replace_nth(text: &str, from: &str, to: &str, nth: usize) -> String {
    let (at, _) = text.match_indices(from).nth(nth).expect("occurrence");
    format!("{}{to}{}", &text[..at], &text[at + from.len()..])
}

/// A section's overrides are range-checked as the robot-level keys are: a
/// value that passes the sign check but cannot make a finite model is
/// refused with the section's key path, the file's line of the key and the
/// accepted range (reference: the file text and the ranges of
/// `robot.segment_length`, `robot.guider_mass`, ... in `validate_robot`).
#[test]
fn section_overrides_are_range_checked_with_their_key_path() {
    let base = std::fs::read_to_string(ASSET).expect("asset");
    let backbone = "backbone = { youngs_modulus = 54e9, shear_modulus = 20.769230769230769e9, radius = 0.0007 }";
    let cases: [(&str, &str, usize, &str, &str); 6] = [
        (
            "segment_length = 0.02",
            "segment_length = 1e300",
            1,
            "`robot.section[1].segment_length` = 1e300",
            "from 1e-6 to 10 m",
        ),
        (
            "guiders = 10\n",
            "guiders = 10\nguider_mass = 5e-324\n",
            0,
            "`robot.section[0].guider_mass` = 5e-324",
            "from 1e-9 to 1e6 kg",
        ),
        (
            "guiders = 10\n",
            "guiders = 10\ndamping_linear = 1e300\n",
            1,
            "`robot.section[1].damping_linear` = 1e300",
            "from 0 to 1e12 N·s/m",
        ),
        (
            "guider_radius = 0.012",
            "guider_radius = 1e-300",
            0,
            "`robot.section[0].guider_radius` = 1e-300",
            "from 1e-6 to 10 m",
        ),
        (
            backbone,
            "backbone = { youngs_modulus = 54e9, shear_modulus = 20.769230769230769e9, radius = 1e3 }",
            1,
            "`robot.section[1].backbone.radius` = 1000",
            "from 1e-6 to 10 m",
        ),
        (
            backbone,
            "backbone = { youngs_modulus = 1e300, shear_modulus = 20.769230769230769e9, radius = 0.0007 }",
            0,
            "`robot.section[0].backbone` = a rod with E I =",
            "the range of `bending_stiffness`",
        ),
    ];
    for (from, to, nth, key, expected) in cases {
        let text = replace_nth(&base, from, to, nth);
        let e = Scenario::from_toml(&text, "robot.toml").expect_err(to);
        let msg = e.to_string();
        // The line of the changed key: the `nth` occurrence of its text.
        let needle = to
            .lines()
            .last()
            .expect("a line")
            .split('=')
            .next()
            .unwrap();
        let line = text[..text.find(to).expect("the changed text")]
            .matches('\n')
            .count()
            + to.lines().count();
        assert!(
            text.lines().nth(line - 1).unwrap().starts_with(needle),
            "line {line} holds `{needle}`"
        );
        println!("{msg}");
        assert!(
            msg.starts_with(&format!("robot.toml:{line}")),
            "{msg} (line {line})"
        );
        assert!(msg.contains(key), "{msg}");
        assert!(msg.contains(expected), "{msg}");
    }
}
