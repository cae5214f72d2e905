//! Scenario files: every malformed case is an error naming the file, the line
//! and what was expected, never a panic; built-ins and round trips work.

use srcbot::sim::Scenario;
use srcbot::sim::scenario::{builtin, builtin_names};

fn err(src: &str) -> srcbot::sim::ScenarioError {
    Scenario::from_toml(src, "bad.toml").expect_err("must be rejected")
}

#[test]
fn unknown_key_names_line() {
    let e = err("[robot]\nguiders = 5\nguider_mas = 0.04\n");
    assert_eq!(e.file, "bad.toml");
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("guider_mas"), "{e}");
    assert!(e.to_string().starts_with("bad.toml:3"), "{e}");
}

#[test]
fn wrong_type_names_line() {
    let e = err("[robot]\n\nsegment_length = \"long\"\n");
    assert_eq!(e.line, Some(3), "{e}");
    // In words, not the Rust type.
    assert!(e.message.contains("expected a number"), "{e}");
    assert!(!e.message.contains("f64"), "{e}");
}

#[test]
fn negative_mass_names_key_and_expectation() {
    let e = err("[sim]\ndt = 0.001\n[robot]\nguiders = 5\nguider_mass = -0.042\n");
    assert_eq!(e.line, Some(5), "{e}");
    assert!(
        e.message.contains("robot.guider_mass") && e.message.contains("positive"),
        "{e}"
    );
}

/// A value's line comes from the TOML parser's spans, so keys that no line
/// scan finds are placed too: inside an inline table, as a dotted key, or
/// quoted.
#[test]
fn a_bad_value_is_placed_wherever_its_key_is_written() {
    let e = err("name = \"x\"\nrobot = { segment_length = 0.02,\n  guider_mass = -0.042 }\n");
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("robot.guider_mass"), "{e}");
    let e = err("sim.dt = 0.001\nrobot.guiders = 0\n");
    assert_eq!(e.line, Some(2), "{e}");
    let e = err("[robot]\n\"guiders\" = 0\n");
    assert_eq!(e.line, Some(2), "{e}");
    // The column of a `forces` array of the wrong length is its `[`.
    let e = err("[[actuation]]\nt = 0\nforces   =  [1, 2]\n");
    assert_eq!((e.line, e.column), (Some(3), Some(13)), "{e}");
}

#[test]
fn zero_guiders_rejected() {
    let e = err("[robot]\nguiders = 0\n");
    assert_eq!(e.line, Some(2), "{e}");
    assert!(e.message.contains("1 to"), "{e}");
}

#[test]
fn negative_guiders_is_a_type_error() {
    let e = err("[robot]\nguiders = -3\n");
    assert_eq!(e.line, Some(2), "{e}");
}

#[test]
fn external_guider_out_of_range() {
    let src = "[robot]\nguiders = 5\n\n[[external]]\nt_start = 0\nt_end = 1\nguider = 1\nforce = [1, 0, 0]\n\n[[external]]\nt_start = 0\nt_end = 1\nguider = 6\nforce = [1, 0, 0]\n";
    let e = err(src);
    assert_eq!(e.line, Some(13), "{e}");
    assert!(
        e.message.contains("external entry 2") && e.message.contains("1 (bottom) to 5"),
        "{e}"
    );
}

#[test]
fn actuation_out_of_order_and_negative_force() {
    let e =
        err("[[actuation]]\nt = 2\nforces = [1, 1, 1]\n[[actuation]]\nt = 1\nforces = [1, 1, 1]\n");
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.message.contains("increasing"), "{e}");
    let e = err("[[actuation]]\nt = 0\nforces = [1, -1, 1]\n");
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("only pull"), "{e}");
}

/// Schedule entries after the run's end act on no step, and two entries
/// less than one step apart act as one: each is refused with the entry,
/// its line and the bound (sim.duration = 2 s, sim.dt = 0.01 s here).
#[test]
fn schedule_entries_beyond_the_end_or_closer_than_a_step_are_refused() {
    let sim = "[sim]\nduration = 2.0\ndt = 0.01\n";
    let act = |a: f64, b: f64| {
        format!(
            "{sim}[[actuation]]\nt = {a:?}\nforces = [1, 0, 0]\n[[actuation]]\nt = {b:?}\nforces = [2, 0, 0]\n"
        )
    };
    // Beyond the end: refused, naming the end.
    let e = err(&act(0.0, 2.5));
    assert_eq!(e.line, Some(8), "{e}");
    assert!(
        e.message.contains("actuation entry 2") && e.message.contains("sim.duration = 2 s"),
        "{e}"
    );
    // At the end itself: accepted (a recorded run's last command).
    Scenario::from_toml(&act(0.0, 2.0), "end.toml").expect("an entry at the end");
    // Closer than dt: refused; exactly dt apart, written in decimal: accepted.
    let e = err(&act(0.3, 0.305));
    assert_eq!(e.line, Some(8), "{e}");
    assert!(
        e.message.contains("less than one step (sim.dt = 0.01 s)"),
        "{e}"
    );
    Scenario::from_toml(&act(0.3, 0.31), "dt.toml").expect("entries one step apart");
    // Lock commands: the same rules.
    let lock = |a: f64, b: f64| {
        format!("{sim}[[lock]]\nt = {a:?}\nlocked = true\n[[lock]]\nt = {b:?}\nlocked = false\n")
    };
    let e = err(&lock(1.0, 3.0));
    assert_eq!(e.line, Some(8), "{e}");
    assert!(
        e.message.contains("lock entry 2") && e.message.contains("after the run's end"),
        "{e}"
    );
    let e = err(&lock(1.0, 1.001));
    assert!(e.message.contains("less than one step"), "{e}");
    let e = err(&lock(1.0, 1.0));
    assert!(e.message.contains("one entry per time"), "{e}");
    Scenario::from_toml(&lock(1.0, 2.0), "lock.toml").expect("a lock schedule within the run");
    // External windows: starting after the end, or shorter than a step.
    let ext = |a: f64, b: f64| {
        format!(
            "{sim}[[external]]\nt_start = {a:?}\nt_end = {b:?}\nguider = 1\nforce = [1, 0, 0]\n"
        )
    };
    let e = err(&ext(2.5, 3.0));
    assert_eq!(e.line, Some(5), "{e}");
    assert!(e.message.contains("after the run's end"), "{e}");
    let e = err(&ext(1.0, 1.005));
    assert_eq!(e.line, Some(6), "{e}");
    assert!(e.message.contains("shorter than one step"), "{e}");
    // A window that runs past the end is a push held to the end: accepted.
    Scenario::from_toml(&ext(1.0, 5.0), "ext.toml").expect("a window past the end");
}

#[test]
fn wrong_force_length_is_an_error() {
    let e = err("[[actuation]]\nt = 0\nforces = [1, 2]\n");
    assert_eq!(e.line, Some(3), "{e}");
}

#[test]
fn bad_formulation_and_integrator() {
    let e = err("[model]\nformulation = \"simulink\"\n");
    assert_eq!(e.line, Some(2), "{e}");
    assert!(e.message.contains("multibody"), "{e}");
    let e = err("[sim]\nintegrator = \"euler\"\n");
    assert_eq!(e.line, Some(2), "{e}");
}

#[test]
fn external_window_must_be_positive() {
    let e = err("[[external]]\nt_start = 2\nt_end = 1\nguider = 1\nforce = [0, 0, 1]\n");
    assert_eq!(e.line, Some(3), "{e}");
}

#[test]
fn syntax_error_has_line_and_column() {
    let e = err("[robot\nguiders = 5\n");
    assert_eq!(e.line, Some(1), "{e}");
    assert!(e.column.is_some());
}

#[test]
fn missing_file_is_a_clear_error() {
    let e = Scenario::resolve("/nonexistent/scenario.toml").unwrap_err();
    assert!(e.message.contains("built-in"), "{e}");
}

/// Every built-in serialises to TOML and parses back to the same scenario.
#[test]
fn builtins_round_trip_through_toml() {
    for name in builtin_names() {
        let s = builtin(name).unwrap();
        let text = s.to_toml().unwrap();
        let back = Scenario::from_toml(&text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(back, s, "{name}");
        s.model().unwrap();
    }
}

/// The fig6b built-in is the paper's case: 7 N on cable 1 from 0 s, 15 N on
/// cables 2 and 3 from 5 s, 5 N along +x on the top guider from 8 s, 15 s.
#[test]
fn fig6b_inputs() {
    let s = builtin("fig6b").unwrap();
    assert_eq!(s.sim.duration, 15.0);
    assert_eq!(s.inputs_at(1.0).motor_forces, [7.0, 0.0, 0.0]);
    assert_eq!(s.inputs_at(5.0).motor_forces, [7.0, 15.0, 15.0]);
    assert!(s.inputs_at(7.99).external.is_empty());
    let e = &s.inputs_at(8.0).external[0];
    assert_eq!((e.guider, e.force), (5, [5.0, 0.0, 0.0]));
}
