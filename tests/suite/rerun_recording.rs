//! Headless rerun recordings: save a built-in scenario to `.rrd`, read it
//! back with the SDK's chunk store, and compare with the sim's CSV output.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use srcbot::rr::read::{Recording, Row};
use srcbot::rr::{Recorder, RecorderOptions, RobotPaths};
use srcbot::sim::run::{RunResult, csv_header, run_with, write_csv};
use srcbot::sim::{Model, Scenario};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-rr-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Fig 6(b) cut to 8.5 s: cable 1 from 0 s, cables 2 and 3 from 5 s, the
/// external force on the top guider from 8 s.
fn fig6b_short() -> (Scenario, Model) {
    let mut sc = Scenario::resolve("fig6b").unwrap();
    sc.sim.duration = 8.5;
    let model = sc.model().unwrap();
    (sc, model)
}

/// Runs `sc` observing every step, logging through a [`Recorder`] into
/// `path`, exactly as the CLI does (rate-limited, from observations).
fn record(sc: &Scenario, model: &Model, path: &Path, options: RecorderOptions) -> RunResult {
    let mut rec = Recorder::save(path, options).unwrap();
    let mut err = None;
    let res = run_with(model, sc, 1, |state, obs| {
        let inputs = sc.inputs_at(state.t);
        if let Err(e) = rec.log_observation(model, obs, &inputs, state.step, None) {
            err.get_or_insert(e);
        }
    })
    .unwrap();
    assert!(err.is_none(), "{err:?}");
    rec.close().unwrap();
    res
}

/// The sim's CSV output, parsed back: header and rows.
fn csv_of(model: &Model, res: &RunResult) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut buf = Vec::new();
    write_csv(&mut buf, model.guiders(), &res.observations).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn entity_tree_is_as_documented_and_tip_equals_the_csv() {
    let dir = temp_dir("tree");
    let path = dir.join("fig6b.rrd");
    let (sc, model) = fig6b_short();
    let res = record(&sc, &model, &path, RecorderOptions::default());
    let rec = Recording::open(&path).unwrap();

    // Entity tree: exactly the documented one (the table of docs/rerun.md), plus the
    // world's axes and the force arrows (fig6b pushes the top guider from 8 s).
    let n = model.guiders();
    let robot = RobotPaths::new("world/robot").unwrap();
    let mut expected: BTreeSet<String> = robot.expected(n).into_iter().collect();
    expected.insert("world".into());
    expected.insert(robot.forces());
    assert_eq!(rec.entity_paths(), expected);
    // docs/rerun.md documents every path (by its generic name).
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/rerun.md")).unwrap();
    for e in &expected {
        let generic = e
            .replace(|c: char| c.is_ascii_digit(), "<i>")
            .replace("<i><i>", "<i>");
        assert!(
            readme.contains(&format!("`/{generic}`")),
            "docs/rerun.md lacks `/{generic}`"
        );
    }

    // Timelines: one frame per 10 ms of sim time, 0 .. 8.5 s, steps 0..8500.
    assert_eq!(rec.time_range("sim_time"), Some((0, 8_500_000_000)));
    assert_eq!(rec.time_range("step"), Some((0, 8500)));

    // Tip trajectory: equals the CSV's top-guider position at the logged
    // times, bit for bit (the CSV uses shortest round-trip floats and the
    // recording stores the f64 scalars as computed). Logged times are whole
    // ns, so they match the CSV's t to 1 ns.
    let (header, rows) = csv_of(&model, &res);
    assert_eq!(header, csv_header(n));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (ct, cx, cy, cz) = (col("t"), col("g5_x"), col("g5_y"), col("g5_z"));
    let tip = rec.scalars(&robot.tip());
    assert_eq!(tip.len(), 851, "one frame per 10 ms over 8.5 s");
    for (k, s) in tip.iter().enumerate() {
        let step = s.step.expect("tip rows carry a step") as usize;
        assert_eq!(step, 10 * k, "frame {k}: logged every 10 steps");
        let row = &rows[step]; // observed every step: row index = step
        assert!(
            (row[ct] - s.t).abs() <= 1e-9,
            "frame {k}: logged t {} vs CSV {}",
            s.t,
            row[ct]
        );
        assert_eq!(s.values, [row[cx], row[cy], row[cz]], "tip at t = {}", s.t);
    }
    // Moving: the run bends the robot by centimetres, so the check is not vacuous.
    let x_span = tip.iter().map(|s| s.values[0]).fold(f64::MIN, f64::max)
        - tip.iter().map(|s| s.values[0]).fold(f64::MAX, f64::min);
    assert!(x_span > 0.01, "tip x spans {x_span} m");

    // Other scalars come back as logged: segment bends and energy at the
    // last frame equal the last observation's.
    let last = res.observations.last().unwrap();
    let bending = rec.scalars(&robot.segments("bending"));
    let theta: Vec<f64> = last.segments.iter().map(|s| s.theta).collect();
    assert_eq!(bending.last().unwrap().values, theta);
    let energy = rec.scalars(&robot.energy());
    assert_eq!(energy.last().unwrap().values[3], last.energy.total());
    std::fs::remove_dir_all(&dir).ok();
}

/// Every row but rerun's own (`__properties`: wall-clock start time), sorted
/// by entity, component and time, so that chunking (which depends on the
/// batcher's timing) does not matter.
fn data_of(rows: Vec<Row>) -> Vec<Row> {
    let mut v: Vec<Row> = rows
        .into_iter()
        .filter(|r| !r.entity.starts_with("__"))
        .collect();
    v.sort_by(|a, b| {
        (&a.entity, &a.component, a.sim_time_ns, a.step).cmp(&(
            &b.entity,
            &b.component,
            b.sim_time_ns,
            b.step,
        ))
    });
    v
}

fn same_data(a: &Recording, b: &Recording) -> Result<(), String> {
    let (a, b) = (data_of(a.rows()), data_of(b.rows()));
    if a.len() != b.len() {
        return Err(format!("{} rows vs {}", a.len(), b.len()));
    }
    for (x, y) in a.iter().zip(&b) {
        let key = |r: &Row| (r.entity.clone(), r.component.clone(), r.sim_time_ns, r.step);
        if key(x) != key(y) || x.value.to_data() != y.value.to_data() {
            return Err(format!(
                "/{} {} at t = {:?} ns, step {:?} differs",
                x.entity, x.component, x.sim_time_ns, x.step
            ));
        }
    }
    Ok(())
}

#[test]
fn a_scenario_recorded_twice_holds_the_same_data() {
    let dir = temp_dir("twice");
    let mut sc = Scenario::resolve("load_30deg_top").unwrap();
    sc.sim.duration = 1.0;
    let model = sc.model().unwrap();
    let paths: Vec<PathBuf> = (0..2).map(|k| dir.join(format!("run{k}.rrd"))).collect();
    for p in &paths {
        record(&sc, &model, p, RecorderOptions::default());
    }
    let a = Recording::open(&paths[0]).unwrap();
    let b = Recording::open(&paths[1]).unwrap();
    assert!(a.rows().len() > 1000, "{} rows", a.rows().len());
    same_data(&a, &b).unwrap();

    // The comparison can fail: another scenario's recording differs.
    let mut other = sc.clone();
    other.actuation[0].forces[0] += 1.0;
    let p = dir.join("other.rrd");
    record(
        &other,
        &other.model().unwrap(),
        &p,
        RecorderOptions::default(),
    );
    let c = Recording::open(&p).unwrap();
    assert!(same_data(&a, &c).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn runs_and_measurements_log_side_by_side_under_their_roots() {
    let dir = temp_dir("roots");
    let path = dir.join("compare.rrd");
    let mut sc = Scenario::resolve("fig6b").unwrap();
    sc.sim.duration = 0.2;
    let model = sc.model().unwrap();
    let mut rec = Recorder::save(
        &path,
        RecorderOptions {
            root: "world/nominal".into(),
            log_every: 0.05,
            ..RecorderOptions::default()
        },
    )
    .unwrap();
    let mut tips = Vec::new();
    run_with(&model, &sc, 1, |state, obs| {
        let logged = rec
            .log_observation(&model, obs, &sc.inputs_at(state.t), state.step, Some(12.5))
            .unwrap();
        if logged {
            tips.push((obs.t, obs.tip_in_world()));
        }
    })
    .unwrap();
    // A "measured" tip 1 mm above the simulated one.
    for (t, tip) in &tips {
        rec.log_measured(*t, 5, tip + nalgebra::Vector3::new(0.0, 0.0, 1e-3))
            .unwrap();
    }
    rec.log_measured_scalars(0.1, "motor_forces", &[7.0, 0.0, 0.0])
        .unwrap();
    assert!(rec.log_measured_scalars(0.1, "bad name", &[1.0]).is_err());
    rec.close().unwrap();

    let r = Recording::open(&path).unwrap();
    let entities = r.entity_paths();
    assert!(entities.contains("world/nominal/guider_5"));
    assert!(entities.contains("world/nominal/real_time_factor"));
    assert!(!entities.iter().any(|e| e.starts_with("world/robot")));
    assert!(entities.contains("world/measured/guider_5"));
    assert!(entities.contains("world/measured/motor_forces"));
    // 0, 0.05, .., 0.2 s: 5 frames.
    assert_eq!(tips.len(), 5);
    let measured = r.scalars("world/measured/guider_5/position");
    assert_eq!(measured.len(), 5);
    for (m, (t, tip)) in measured.iter().zip(&tips) {
        assert!((m.t - t).abs() <= 1e-9);
        assert_eq!(m.step, None, "measured data is on sim_time only");
        assert_eq!(m.values, [tip.x, tip.y, tip.z + 1e-3]);
    }
    let rtf = r.scalars("world/nominal/real_time_factor");
    assert!(rtf.iter().all(|s| s.values == [12.5]));
    std::fs::remove_dir_all(&dir).ok();
}
