//! The binary under bad input: named cases with their expected error text,
//! then cases generated from a seed. Every case must end within its time
//! limit, exit 0 or 1 (2 for clap usage errors), print no panic or
//! backtrace, print no NaN or inf as a result, leave no partial output file
//! and never modify its inputs.

use rand::seq::IndexedRandom;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The binary under test: `SRCBOT_BIN` when set (a build of it copied out
/// of a target folder that others build into too), else cargo's.
fn bin() -> String {
    std::env::var("SRCBOT_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_srcbot").to_owned())
}

/// What one run of the binary did.
#[derive(Debug)]
struct Run {
    /// Exit status; `None` when it was killed at its time limit.
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    fn text(&self) -> String {
        format!("{}{}", self.stdout, self.stderr)
    }
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot_fuzz_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `srcbot args…` in `dir`, killed after `limit`.
fn srcbot(dir: &Path, args: &[&str], limit: Duration) -> Run {
    let start = Instant::now();
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the srcbot binary runs");
    {
        let mut stdout = child.stdout.take().unwrap();
        let mut stderr = child.stderr.take().unwrap();
        let so = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
            s
        });
        let se = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
            s
        });
        let code = loop {
            if let Some(st) = child.try_wait().unwrap() {
                break st.code();
            }
            if start.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        Run {
            code,
            stdout: so.join().unwrap_or_default(),
            stderr: se.join().unwrap_or_default(),
        }
    }
}

/// A word of `text` that is a non-finite number (`NaN`, `inf`, `-inf`).
fn non_finite_word(text: &str) -> Option<String> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '+' || c == '.'))
        .map(|w| w.trim_matches(|c| c == '.' || c == '+' || c == '-'))
        .find(|w| matches!(w.to_ascii_lowercase().as_str(), "nan" | "inf" | "infinity"))
        .map(str::to_owned)
}

/// The invariants every case must keep (see the module doc). `echoes` are
/// words the case itself put into its input (a `nan` the user typed may be
/// quoted back in the error).
fn check_invariants(what: &str, r: &Run, limit: Duration, echoes_non_finite: bool) {
    assert!(
        r.code.is_some(),
        "{what}: still running after {limit:?} (killed)\n{}",
        r.text()
    );
    let code = r.code.unwrap();
    assert!(
        matches!(code, 0..=2),
        "{what}: exit status {code}, expected 0, 1 or 2\n{}",
        r.text()
    );
    let text = r.text();
    for bad in [
        "panicked",
        "RUST_BACKTRACE",
        "stack backtrace",
        "memory allocation",
    ] {
        assert!(!text.contains(bad), "{what}: prints `{bad}`\n{text}");
    }
    // A result (stdout) is never non-finite; a message may quote a `nan`
    // the case itself typed.
    let checked = if echoes_non_finite { &r.stdout } else { &text };
    if let Some(w) = non_finite_word(checked) {
        panic!("{what}: prints the non-finite number `{w}`\n{text}");
    }
}

/// Files under `dir` with their contents, to check that inputs stay the same
/// and no partial output is left.
fn listing(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_file())
        .map(|e| (e.path(), std::fs::read(e.path()).unwrap_or_default()))
        .collect();
    v.sort();
    v
}

/// One case: the command, its time limit, the exit status and text it must
/// give (None: any allowed status).
struct Case<'a> {
    name: &'a str,
    args: Vec<String>,
    limit: Duration,
    code: Option<i32>,
    /// Text that stdout + stderr must contain (each).
    expect: Vec<&'a str>,
    /// Output files the case may create (relative to the scratch folder);
    /// anything else new is a partial output.
    outputs: Vec<&'a str>,
    echoes_non_finite: bool,
}

impl<'a> Case<'a> {
    fn new(name: &'a str, args: &[&str]) -> Self {
        Case {
            name,
            args: args.iter().map(|s| s.to_string()).collect(),
            limit: Duration::from_secs(20),
            code: Some(1),
            expect: Vec::new(),
            outputs: Vec::new(),
            echoes_non_finite: false,
        }
    }
    fn code(mut self, c: i32) -> Self {
        self.code = Some(c);
        self
    }
    fn expect(mut self, t: &'a str) -> Self {
        self.expect.push(t);
        self
    }
    fn output(mut self, f: &'a str) -> Self {
        self.outputs.push(f);
        self
    }
    fn echoes(mut self) -> Self {
        self.echoes_non_finite = true;
        self
    }
    fn limit(mut self, s: u64) -> Self {
        self.limit = Duration::from_secs(s);
        self
    }

    /// Runs the case in `dir` (which holds its input files) and checks it.
    fn run(&self, dir: &Path) -> Run {
        let before = listing(dir);
        let args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        let r = srcbot(dir, &args, self.limit);
        let what = format!("case `{}` (srcbot {})", self.name, self.args.join(" "));
        check_invariants(&what, &r, self.limit, self.echoes_non_finite);
        if let Some(c) = self.code {
            assert_eq!(r.code, Some(c), "{what}: exit status\n{}", r.text());
        }
        for e in &self.expect {
            assert!(
                r.text().contains(e),
                "{what}: expected `{e}` in\n{}",
                r.text()
            );
        }
        let after = listing(dir);
        for (p, content) in &before {
            let now = after.iter().find(|(q, _)| q == p);
            assert!(now.is_some(), "{what}: removed its input {}", p.display());
            let allowed_output = self
                .outputs
                .iter()
                .any(|o| dir.join(o) == *p && r.code == Some(0));
            if !allowed_output {
                assert_eq!(
                    &now.unwrap().1,
                    content,
                    "{what}: changed its input {}",
                    p.display()
                );
            }
        }
        for (p, content) in &after {
            if before.iter().any(|(q, _)| q == p) {
                continue;
            }
            let allowed = r.code == Some(0) && self.outputs.iter().any(|o| dir.join(o) == *p);
            assert!(
                allowed,
                "{what}: left the file {} ({} bytes) behind",
                p.display(),
                content.len()
            );
            assert!(
                !content.is_empty(),
                "{what}: wrote an empty {}",
                p.display()
            );
        }
        r
    }
}

// ---------------------------------------------------------------------------
// Safety: the stop command.

#[test]
fn hw_stop_with_a_broken_config_still_stops() {
    let dir = scratch("hw_stop");
    let text = std::fs::read_to_string("assets/hardware.toml")
        .unwrap()
        .replace("efficiency = 0.85", "efficiency = 1.5");
    std::fs::write(dir.join("cfg.toml"), text).unwrap();
    let r = Case::new(
        "hw stop, efficiency = 1.5",
        &["hw", "stop", "--emulator", "--config", "cfg.toml"],
    )
    .code(0)
    .expect("cfg.toml:22: `efficiency`")
    .expect("emulator: sent motor off (0x80) to every ID 1..=32")
    .run(&dir);
    assert!(r.stderr.contains("warning"), "{}", r.stderr);
    Case::new(
        "hw stop, missing config",
        &["hw", "stop", "--emulator", "--config", "nothing.toml"],
    )
    .code(0)
    .expect("nothing.toml")
    .expect("every ID 1..=32")
    .run(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every `srcbot hw stop` line of docs/hardware.md runs as written: the
/// emulator one stops; a CAN one either stops or fails only because this
/// machine has no such interface (never a usage error).
#[test]
fn hw_stop_commands_of_the_docs_run() {
    let doc = std::fs::read_to_string("docs/hardware.md").unwrap();
    let root = std::env::current_dir().unwrap();
    let lines: Vec<&str> = doc
        .lines()
        .filter(|l| l.trim_start().starts_with("srcbot hw stop"))
        .collect();
    assert!(lines.len() >= 2, "docs/hardware.md shows the stop command");
    assert!(
        lines
            .iter()
            .any(|l| l.split('#').next().unwrap().trim() == "srcbot hw stop"),
        "the docs give the bare stop command"
    );
    for l in lines {
        let cmd = l.split('#').next().unwrap().trim();
        let args: Vec<&str> = cmd.split_whitespace().skip(1).collect();
        let r = srcbot(&root, &args, Duration::from_secs(20));
        check_invariants(cmd, &r, Duration::from_secs(20), false);
        if cmd.contains("--emulator") {
            assert_eq!(r.code, Some(0), "{cmd}\n{}", r.text());
            assert!(r.stdout.contains("sent motor off (0x80)"), "{}", r.text());
        } else {
            assert_ne!(r.code, Some(2), "{cmd}: a usage error\n{}", r.text());
            assert!(
                r.code == Some(0) || r.stderr.contains("opening can"),
                "{cmd}: fails for another reason than a missing interface\n{}",
                r.text()
            );
        }
    }
}

#[test]
fn app_checks_its_hardware_config_at_start_up() {
    let dir = scratch("app_hw");
    std::fs::write(
        dir.join("bad.toml"),
        "protocol = \"v1_62\"\nefficiency = 1.5\n",
    )
    .unwrap();
    Case::new(
        "app --hardware-config bad.toml",
        &[
            "app",
            "--headless",
            "--exit-after",
            "0.05",
            "--hardware-config",
            "bad.toml",
        ],
    )
    .expect("bad.toml")
    .run(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------
// Named cases of the issue, each with the error text it must give.

#[test]
fn impossible_step_counts_are_refused_up_front() {
    let dir = scratch("steps");
    std::fs::write(dir.join("dt.toml"), "[sim]\ndt = 1e-12\n").unwrap();
    for (name, args, expect) in [
        (
            "--dt 1e-12",
            vec!["simulate", "fig6b", "--dt", "1e-12"],
            "dt and duration give 1.5e13 steps",
        ),
        (
            "--dt 1e-300",
            vec!["simulate", "fig6b", "--dt", "1e-300"],
            "dt and duration give 1.5e301 steps",
        ),
        (
            "--dt 1e-9",
            vec!["simulate", "fig6b", "--dt", "1e-9"],
            "dt and duration give 1.5e10 steps",
        ),
        (
            "--duration 1e9",
            vec!["simulate", "fig6b", "--duration", "1e9"],
            "dt and duration give 1e12 steps",
        ),
        (
            "--duration 1e20",
            vec!["simulate", "fig6b", "--duration", "1e20"],
            "dt and duration give 1e23 steps",
        ),
        (
            "snapshot --time 1e9",
            vec!["snapshot", "fig6b", "--time", "1e9", "--out", "x.png"],
            "give 1e12 steps",
        ),
        (
            "dt = 1e-12 in a file",
            vec!["check", "dt.toml"],
            "dt.toml:2: `sim.dt`",
        ),
        (
            "dt = 1e-12 simulated",
            vec!["simulate", "dt.toml", "--out", "o.csv"],
            "dt.toml:2",
        ),
    ] {
        Case::new(name, &args).expect(expect).limit(10).run(&dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn app_numbers_that_would_panic_or_hang() {
    let dir = scratch("app");
    Case::new(
        "--speed nan",
        &["app", "--headless", "--speed", "nan", "--exit-after", "0.1"],
    )
    .expect("--speed NaN: expected")
    .echoes()
    .run(&dir);
    Case::new(
        "--exit-after nan",
        &["app", "--headless", "--exit-after", "nan"],
    )
    .expect("--exit-after NaN: expected a sim time")
    .echoes()
    .run(&dir);
    Case::new(
        "--paused --exit-after 1",
        &["app", "--headless", "--paused", "--exit-after", "1"],
    )
    .code(0)
    .expect("nothing can resume the sim")
    .limit(10)
    .run(&dir);
    std::fs::write(
        dir.join("nan.toml"),
        "[[action]]\nt = 0.2\ndrag = { guider = 5, anchor = [nan, 0.0, 0.2] }\n",
    )
    .unwrap();
    Case::new(
        "drag with a NaN anchor",
        &[
            "app",
            "--headless",
            "--script",
            "nan.toml",
            "--exit-after",
            "1",
        ],
    )
    .expect("nan.toml:3: action 1 (t = 0.2): drag anchor NaN")
    .echoes()
    .run(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Actions at sim times happen at their sim time at any speed: with
/// `--speed 0` the forces of t = 0.5 s land on step 500 of the session, and
/// `--exit-after 0.7` ends at step 700.
#[test]
fn scripted_actions_happen_at_their_sim_time_as_fast_as_possible() {
    let dir = scratch("speed0");
    std::fs::write(
        dir.join("s.toml"),
        "[[action]]\nt = 0.5\nforces = [5.0, 0.0, 0.0]\n",
    )
    .unwrap();
    Case::new(
        "--speed 0 with a script",
        &[
            "app",
            "--headless",
            "--speed",
            "0",
            "--script",
            "s.toml",
            "--exit-after",
            "0.7",
            "--session-out",
            "sess.toml",
        ],
    )
    .code(0)
    .output("sess.toml")
    .run(&dir);
    let sess = srcbot::app::driver::Session::load(&dir.join("sess.toml")).unwrap();
    assert_eq!(sess.end_step, 700, "--exit-after 0.7 s at dt = 1 ms");
    let forces: Vec<u64> = sess
        .events
        .iter()
        .filter(|e| matches!(&e.command, srcbot::app::driver::Command::Forces { forces } if forces[0] == 5.0))
        .map(|e| e.step)
        .collect();
    assert_eq!(forces, [500], "the action of t = 0.5 s at step 500");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn inputs_are_checked_and_never_overwritten() {
    let dir = scratch("inputs");
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    w("f4.toml", "[[actuation]]\nt = 0\nforces = [1, 2, 3, 4]\n");
    w("g.toml", "[robot]\ngravity = [0, 0, -9.81, \"junk\"]\n");
    w("s3.toml", "[effects]\nstiffness_scale = [0.5, 1, 7]\n");
    w(
        "twice.toml",
        "[[actuation]]\nt = 1\nforces = [1, 0, 0]\n[[actuation]]\nt = 1\nforces = [2, 0, 0]\n",
    );
    w("bom.toml", "\u{feff}[robot]\nguiders = 4\n");
    w("cr.toml", "[robot]\rguiders = 0\r");
    w(
        "script4.toml",
        "[[action]]\nt = 0.1\nforces = [1, 2, 3, 4]\n",
    );
    w(
        "scriptneg.toml",
        "[[action]]\nt = 0.1\nforces = [-1, 0, 0]\n",
    );
    w(
        "script99.toml",
        "[[action]]\nt = 0.1\ndrag = { guider = 99, anchor = [0, 0, 0.2] }\n",
    );
    w(
        "script0.toml",
        "[[action]]\nt = 0.1\ndrag = { guider = 0, anchor = [0, 0, 0.2] }\n",
    );
    w("X.toml", "[sim]\nduration = 0.01\n");
    Case::new("forces = [1,2,3,4]", &["check", "f4.toml"])
        .expect("f4.toml:3:10: `forces` has 4 elements: expected 3")
        .run(&dir);
    Case::new("gravity junk", &["check", "g.toml"])
        .expect("g.toml:2:11: `gravity` has 4 elements: expected 3")
        .run(&dir);
    Case::new("stiffness_scale 3", &["check", "s3.toml"])
        .expect("s3.toml:2:19: 3 numbers: expected exactly 2")
        .run(&dir);
    Case::new("two actuation entries at t = 1", &["check", "twice.toml"])
        .expect("twice.toml:5: actuation entry 2: t = 1 is the previous entry's time too")
        .run(&dir);
    Case::new("BOM", &["check", "bom.toml"])
        .code(0)
        .expect("4 guiders")
        .run(&dir);
    let r = Case::new("CR-only", &["check", "cr.toml"])
        .expect("cr.toml:2: `robot.guiders` = 0")
        .run(&dir);
    assert!(!r.stderr.contains('\r'), "a raw CR in {:?}", r.stderr);
    for (f, e) in [
        (
            "script4.toml",
            "script4.toml:3:10: `forces` has 4 elements: expected 3",
        ),
        (
            "scriptneg.toml",
            "scriptneg.toml:3: action 1 (t = 0.1): force -1 N",
        ),
        (
            "script99.toml",
            "script99.toml:2: action at t = 0.1: drag guider 99: expected a guider from 1 (bottom) to 5 (top)",
        ),
        (
            "script0.toml",
            "script0.toml:3: action 1 (t = 0.1): drag guider 0",
        ),
    ] {
        Case::new(
            f,
            &["app", "--headless", "--script", f, "--exit-after", "0.2"],
        )
        .expect(e)
        .run(&dir);
    }
    Case::new(
        "simulate X.toml --out X.toml",
        &["simulate", "X.toml", "--out", "X.toml"],
    )
    .expect("X.toml: this is the input X.toml; refusing to write over it")
    .run(&dir);
    Case::new("simulate --out", &["simulate", "X.toml", "--out", "o.csv"])
        .code(0)
        .output("o.csv")
        .run(&dir);
    Case::new(
        "simulate --out a missing folder",
        &["simulate", "X.toml", "--out", "no/such/o.csv"],
    )
    .expect("cannot write no/such/o.csv")
    .run(&dir);
    Case::new("check --print", &["check", "X.toml", "--print"])
        .code(0)
        .run(&dir);
    let printed = srcbot(
        &dir,
        &["check", "X.toml", "--print"],
        Duration::from_secs(10),
    )
    .stdout;
    srcbot::sim::Scenario::from_toml(&printed, "printed.toml").expect("check --print output loads");
    assert!(
        printed.contains("# X.toml: ok") && printed.contains("#   effects: none"),
        "{printed}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sessions_are_validated_like_scenario_files() {
    let dir = scratch("sessions");
    let s = srcbot::app::driver::Session::from_scenario(&srcbot::sim::scenario::fig6b()).unwrap();
    let good = s.to_toml().unwrap();
    std::fs::write(dir.join("good.toml"), &good).unwrap();
    let cases = [
        (
            "guiders = 0",
            "guiders = 5",
            "guiders = 0",
            "`robot.guiders` = 0",
        ),
        (
            "guider_mass = -1",
            "guider_mass = 0.042",
            "guider_mass = -1.0",
            "`robot.guider_mass` = -1",
        ),
        ("dt = 0", "dt = 0.001", "dt = 0.0", "`sim.dt` = 0"),
        (
            "dt = 1e-12",
            "dt = 0.001",
            "dt = 1e-12",
            "dt and duration give 1.5e13 steps",
        ),
        (
            "negative force",
            "forces = [7.0, 0.0, 0.0]",
            "forces = [-7.0, 0.0, 0.0]",
            "motor force -7 N",
        ),
        (
            "guider 99",
            "guider = 5",
            "guider = 99",
            "guider 99 does not exist",
        ),
        (
            "unknown key in an event",
            "kind = \"lock\"",
            "kind = \"lock\"\nbogus = 1",
            "unknown key `bogus`",
        ),
        (
            "unknown key in the scenario",
            "[scenario.robot]",
            "[scenario.robot]\nbogus = 1",
            "unknown field `bogus`",
        ),
    ];
    for (k, (name, from, to, expect)) in cases.iter().enumerate() {
        assert!(good.contains(from), "{name}: the session has `{from}`");
        let f = format!("s{k}.toml");
        std::fs::write(dir.join(&f), good.replacen(from, to, 1)).unwrap();
        let located = format!("s{k}.toml:");
        Case::new(
            name,
            &["app", "--headless", "--replay", &f, "--exit-after", "0.05"],
        )
        .expect(&located)
        .expect(expect)
        .run(&dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn snapshot_and_stiffness_results_never_lie() {
    let dir = scratch("results");
    Case::new(
        "--camera 0,0,1e-30",
        &[
            "snapshot",
            "fig6b",
            "--camera",
            "0,0,1e-30",
            "--out",
            "a.png",
        ],
    )
    .expect("camera distance 1e-30 m: the camera would be inside the robot")
    .run(&dir);
    Case::new(
        "--camera 0,0,1e30",
        &[
            "snapshot", "fig6b", "--camera", "0,0,1e30", "--out", "a.png",
        ],
    )
    .expect("camera distance 1e30 m: the robot")
    .run(&dir);
    Case::new("--out x.jpg", &["snapshot", "fig6b", "--out", "x.jpg"])
        .expect("expected a file name ending in .png")
        .run(&dir);
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    w(
        "big.csv",
        "kind,load,displacement\nbending,1e200,0.1\nbending,2e200,0.2\nbending,3.1e200,0.3\n",
    );
    w(
        "zero.csv",
        "kind,load,displacement\nbending,0,0.1\nbending,0,0.2\n",
    );
    w(
        "neg.csv",
        "kind,load,displacement\nbending,-0.17,0.1\nbending,-0.36,0.2\nbending,-0.52,0.3\n",
    );
    w(
        "same.csv",
        "kind,load,displacement\nbending,0.17,0.1\nbending,0.17,0.1\nbending,0.17,0.1\n",
    );
    w(
        "ok.csv",
        "kind,load,displacement\nbending,0.17,0.1\nbending,0.36,0.2\nbending,0.52,0.3\n",
    );
    w(
        "bom.csv",
        "\u{feff}kind,load,displacement\nbending,0.17,0.1\nbending,0.36,0.2\n",
    );
    let r = Case::new("loads of 1e200", &["identify-stiffness", "big.csv"])
        .code(0)
        .expect("EI = 5.8")
        .run(&dir);
    assert!(
        r.stdout.contains("EI = 5.822143e199"),
        "EI = 5.8e200 N·m/rad · 0.057 m: {}",
        r.stdout
    );
    Case::new("all-zero loads", &["identify-stiffness", "zero.csv"])
        .expect("every bending load is 0")
        .run(&dir);
    Case::new("negative EI", &["identify-stiffness", "neg.csv"])
        .code(0)
        .expect("warning: bending EI = -")
        .run(&dir);
    Case::new(
        "three identical points",
        &["identify-stiffness", "same.csv"],
    )
    .code(0)
    .expect("no 95% interval: all 3 points are at one displacement")
    .run(&dir);
    Case::new(
        "--segment-length 1e308",
        &["identify-stiffness", "ok.csv", "--segment-length", "1e308"],
    )
    .expect("--segment-length 1e308: expected a positive length in m, at most 10 m")
    .run(&dir);
    Case::new(
        "stiffness CSV with a BOM",
        &["identify-stiffness", "bom.csv"],
    )
    .code(0)
    .expect("EI =")
    .run(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn error_messages_are_short_and_say_it_once() {
    let dir = scratch("messages");
    let text = std::fs::read_to_string("assets/hardware.toml")
        .unwrap()
        .replace("efficiency = 0.85", "efficiency = 1e-300");
    std::fs::write(dir.join("tiny.toml"), text).unwrap();
    let r = Case::new(
        "efficiency = 1e-300",
        &["hw", "stop", "--emulator", "--config", "tiny.toml"],
    )
    .code(0)
    .expect("tiny.toml:31: `force_limit_n`")
    .run(&dir);
    assert!(r.text().lines().all(|l| l.len() < 300), "{}", r.text());
    let r = Case::new("no CAN interface", &["hw", "probe", "--can", "srcbotcan9"]).run(&dir);
    let n = r.stderr.matches("No such device").count();
    assert!(n <= 1, "said {n} times: {}", r.stderr);
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------
// Generated cases: the file formats and numbers above, mutated from a seed.

/// A seeded generator (ChaCha8, portable), so that the cases are the same on
/// every run and a failure names its seed.
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }
    fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        v.choose(&mut self.0).expect("a non-empty list")
    }
}

const NUMBERS: &[&str] = &[
    "0", "-0", "1", "-1", "0.5", "1e-300", "1e300", "1e308", "-1e308", "nan", "inf", "-inf",
    "1e-12", "1e9", "1e20", "99", "0.001", "15", "-5", "3.5e-7", "1e18",
];

/// A scenario text with one mutation: a bad number, an extra array element,
/// a stray key or a cut.
fn mutated_scenario(rng: &mut Rng) -> String {
    let base = "[robot]\nguiders = 5\nguider_mass = 0.042\nbending_stiffness = 0.1006\n\
                [sim]\ndt = 0.001\nduration = 0.02\n\
                [[actuation]]\nt = 0.0\nforces = [7.0, 0.0, 0.0]\n\
                [[external]]\nt_start = 0.005\nt_end = 0.01\nguider = 5\nforce = [1.0, 0.0, 0.0]\n";
    let keys = [
        "guiders",
        "guider_mass",
        "bending_stiffness",
        "dt",
        "duration",
        "t",
        "t_start",
        "t_end",
        "guider",
    ];
    let mut s = base.to_string();
    match rng.next() % 5 {
        0 | 1 => {
            let k = rng.pick(&keys);
            let v = rng.pick(NUMBERS);
            let line = s
                .lines()
                .find(|l| l.starts_with(&format!("{k} =")))
                .unwrap()
                .to_string();
            s = s.replacen(&line, &format!("{k} = {v}"), 1);
        }
        2 => {
            s = s.replacen(
                "[7.0, 0.0, 0.0]",
                &format!("[7.0, 0.0, 0.0, {}]", rng.pick(NUMBERS)),
                1,
            )
        }
        3 => {
            s = s.replacen(
                "[1.0, 0.0, 0.0]",
                &format!("[{}, 0.0, 0.0]", rng.pick(NUMBERS)),
                1,
            )
        }
        _ => {
            let cut = (rng.next() as usize) % s.len();
            s.truncate(cut);
        }
    }
    s
}

#[test]
fn generated_cases_keep_the_invariants() {
    let seed = 16u64;
    let mut rng = Rng::new(seed);
    let dir = scratch("generated");
    let start = Instant::now();
    let mut cases = 0;
    for k in 0..160 {
        let what = rng.next() % 6;
        let f = format!("in{k}.toml");
        let (args, outputs): (Vec<String>, Vec<&str>) = match what {
            0 | 1 => {
                std::fs::write(dir.join(&f), mutated_scenario(&mut rng)).unwrap();
                let cmd = if what == 0 { "check" } else { "simulate" };
                let mut a = vec![cmd.to_string(), f.clone()];
                if cmd == "simulate" {
                    a.extend(["--out".into(), "out.csv".into()]);
                }
                (a, vec!["out.csv"])
            }
            2 => {
                let flag = *rng.pick(&["--dt", "--duration", "--every"]);
                let v = rng.pick(NUMBERS).to_string();
                (
                    vec![
                        "simulate".into(),
                        "default".into(),
                        "--duration".into(),
                        "0.02".into(),
                        flag.into(),
                        v,
                        "--out".into(),
                        "o.csv".into(),
                    ],
                    vec!["o.csv"],
                )
            }
            3 => {
                let t = *rng.pick(NUMBERS);
                let (f0, g, a0) = (
                    *rng.pick(NUMBERS),
                    *rng.pick(&["0", "1", "5", "99"]),
                    *rng.pick(NUMBERS),
                );
                let actions = [
                    format!("forces = [{f0}, 0, 0]"),
                    format!("drag = {{ guider = {g}, anchor = [0, 0, 0.2] }}"),
                    format!("drag = {{ guider = 5, anchor = [{a0}, 0, 0.2] }}"),
                    "quit = true".to_string(),
                ];
                let body = format!("[[action]]\nt = {t}\n{}\n", rng.pick(&actions));
                std::fs::write(dir.join(&f), body).unwrap();
                (
                    vec![
                        "app".into(),
                        "--headless".into(),
                        "--speed".into(),
                        "0".into(),
                        "--script".into(),
                        f.clone(),
                        "--exit-after".into(),
                        "0.03".into(),
                    ],
                    vec![],
                )
            }
            4 => {
                let mut rows = Vec::new();
                for _ in 0..(rng.next() % 4) {
                    let kind = *rng.pick(&["bending", "torsion", "linear", "x"]);
                    let (l, d) = (*rng.pick(NUMBERS), *rng.pick(NUMBERS));
                    rows.push(format!("{kind},{l},{d}"));
                }
                let csv = format!("kind,load,displacement\n{}\n", rows.join("\n"));
                let c = format!("in{k}.csv");
                std::fs::write(dir.join(&c), csv).unwrap();
                (vec!["identify-stiffness".into(), c], vec![])
            }
            _ => {
                let text = std::fs::read_to_string("assets/hardware.toml").unwrap();
                let keys = [
                    "efficiency",
                    "spool_radius_m",
                    "current_limit_a",
                    "force_limit_n",
                    "cycle_ms",
                ];
                let key = rng.pick(&keys);
                let line = text
                    .lines()
                    .find(|l| l.starts_with(&format!("{key} =")))
                    .unwrap()
                    .to_string();
                let text = text.replacen(&line, &format!("{key} = {}", rng.pick(NUMBERS)), 1);
                std::fs::write(dir.join(&f), text).unwrap();
                (
                    vec![
                        "hw".into(),
                        "stop".into(),
                        "--emulator".into(),
                        "--config".into(),
                        f.clone(),
                    ],
                    vec![],
                )
            }
        };
        let args_ref: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut case = Case::new("generated", &args_ref).limit(20);
        case.code = None;
        case.echoes_non_finite = true;
        case.outputs = outputs;
        let r = case.run(&dir);
        if what == 5 {
            assert_eq!(
                r.code,
                Some(0),
                "seed {seed} case {k}: hw stop always stops\n{}",
                r.text()
            );
        }
        // Outputs of one case are not inputs of the next.
        let _ = std::fs::remove_file(dir.join("out.csv"));
        let _ = std::fs::remove_file(dir.join("o.csv"));
        cases += 1;
    }
    assert_eq!(cases, 160);
    // Each case has its own time limit; the total is printed, not asserted
    // (time is noisy on a shared machine).
    println!("{cases} generated cases in {:?}", start.elapsed());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A measured run with one mutation: a bad number, a cut row, a stray or
/// odd column, a time out of order.
fn mutated_measured(rng: &mut Rng) -> String {
    let mut rows = vec!["t,g5_x,g5_y,g5_z,cable1_tension".to_string()];
    for k in 0..30 {
        let t = k as f64 * 0.01;
        rows.push(format!(
            "{t},0.001,0.0,0.285,{}",
            if t > 0.0 { 7.0 } else { 0.0 }
        ));
    }
    let r = 1 + (rng.next() % 30) as usize;
    match rng.next() % 6 {
        0 | 1 => {
            let v = rng.pick(NUMBERS);
            let mut cells: Vec<String> = rows[r].split(',').map(String::from).collect();
            let c = (rng.next() % cells.len() as u64) as usize;
            cells[c] = v.to_string();
            rows[r] = cells.join(",");
        }
        2 => {
            let cut = (rng.next() as usize) % rows[r].len();
            rows[r].truncate(cut);
        }
        3 => {
            let names = ["g+5_y", "g0_y", "g99_y", "cable4_len", "g5_q", "t", ""];
            let name = *rng.pick(&names);
            rows[0] = rows[0].replacen("g5_y", name, 1)
        }
        4 => rows.swap(r, 1 + (rng.next() % 30) as usize),
        _ => rows.insert(r, rows[r].clone()),
    }
    rows.join("\n") + "\n"
}

/// Generated measured runs through `discrepancy`, and generated numbers
/// through `synth`: every case ends in time, with status 0, 1 or 2, no
/// panic, no non-finite result, no partial output and its inputs unchanged.
#[test]
fn generated_measured_runs_keep_the_invariants() {
    let seed = 12u64;
    let mut rng = Rng::new(seed);
    let dir = scratch("generated-measured");
    std::fs::write(
        dir.join("run.toml"),
        "[sim]\ndt = 0.002\nintegrator = \"ros2\"\nduration = 0.3\n\
         [[actuation]]\nt = 0.0\nforces = [7.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let start = Instant::now();
    for k in 0..60 {
        let (args, outputs): (Vec<String>, Vec<&str>) = if k % 3 == 2 {
            let flag = *rng.pick(&["--noise", "--rate", "--dropout", "--noise-theta", "--seed"]);
            let v = rng.pick(NUMBERS).to_string();
            (
                vec![
                    "synth".into(),
                    "run.toml".into(),
                    flag.into(),
                    v,
                    "--out".into(),
                    "s.csv".into(),
                ],
                vec!["s.csv"],
            )
        } else {
            std::fs::write(dir.join("m.csv"), mutated_measured(&mut rng)).unwrap();
            (
                vec![
                    "discrepancy".into(),
                    "run.toml".into(),
                    "m.csv".into(),
                    "--quiet".into(),
                    "--out".into(),
                    "rep".into(),
                ],
                vec![],
            )
        };
        let args_ref: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut case = Case::new("generated measured", &args_ref).limit(60);
        case.code = None;
        case.echoes_non_finite = true;
        case.outputs = outputs;
        let r = case.run(&dir);
        // A report folder is complete or holds no half-written file.
        if let Ok(entries) = std::fs::read_dir(dir.join("rep")) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                assert!(
                    !name.contains("partial") && !name.starts_with('.'),
                    "seed {seed} case {k}: {name} left in the report\n{}",
                    r.text()
                );
            }
        }
        let _ = std::fs::remove_dir_all(dir.join("rep"));
        let _ = std::fs::remove_file(dir.join("s.csv"));
    }
    println!("60 generated measured-run cases in {:?}", start.elapsed());
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------
// The stop sends before it reads; closed pipes.

/// `hw stop --config` with a FIFO that no one writes and with `/dev/zero`:
/// the frames go out at once, the config is refused as not a regular file
/// (never waited on, never read without end), and the stop exits 0.
#[test]
fn hw_stop_never_waits_on_its_config() {
    let dir = scratch("hw_stop_fifo");
    let made = Command::new("mkfifo").arg(dir.join("cfg.fifo")).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo works here");
    for cfg in ["cfg.fifo", "/dev/zero"] {
        let start = Instant::now();
        let r = Case::new(cfg, &["hw", "stop", "--emulator", "--config", cfg])
            .limit(10)
            .code(0)
            .expect("emulator: sent motor off (0x80) to every ID 1..=32")
            .expect("not a regular file")
            .run(&dir);
        assert!(r.stderr.contains("warning"), "{}", r.stderr);
        // Opening the emulator and sending 32 frames takes milliseconds; 5 s
        // leaves room for a loaded machine.
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "{cfg}: {:?}",
            start.elapsed()
        );
    }
    // A config that loads names the rig's motors after the stop.
    let root = std::env::current_dir().unwrap();
    let r = srcbot(
        &root,
        &[
            "hw",
            "stop",
            "--emulator",
            "--config",
            "assets/hardware.toml",
        ],
        Duration::from_secs(10),
    );
    check_invariants(
        "hw stop with the example config",
        &r,
        Duration::from_secs(10),
        false,
    );
    assert_eq!(r.code, Some(0), "{}", r.text());
    assert!(
        r.stdout
            .contains("sent motor off (0x80) to every ID 1..=32")
            && r.stdout
                .contains("assets/hardware.toml: its motors [1, 2, 3] are among them"),
        "{}",
        r.text()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `srcbot args…` in `dir` with stdout a pipe whose reader has exited
/// before the command starts (`{ sleep 0.3; srcbot …; } | true` in bash, so
/// that no process of the test holds the pipe): every write to stdout fails
/// with a broken pipe. Returns srcbot's exit status (None: killed at
/// `limit`) and its stderr.
fn srcbot_into_closed_pipe(dir: &Path, args: &[&str], limit: Duration) -> (Option<i32>, String) {
    srcbot_in_bash(
        dir,
        "{ sleep 0.3; exec \"$0\" \"$@\"; } | true; exit ${PIPESTATUS[0]}",
        args,
        limit,
    )
}

/// Runs bash `script` with srcbot as `$0` and `args` as `$@`; its exit
/// status and stderr.
fn srcbot_in_bash(
    dir: &Path,
    script: &str,
    args: &[&str],
    limit: Duration,
) -> (Option<i32>, String) {
    let bin = bin();
    let mut cmd = vec!["-c", script, bin.as_str()];
    cmd.extend_from_slice(args);
    let start = Instant::now();
    let mut child = Command::new("bash")
        .args(&cmd)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bash runs");
    let mut stderr = child.stderr.take().unwrap();
    let se = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let code = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st.code();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    (code, se.join().unwrap_or_default())
}

/// `srcbot args… | head -1` through bash: the exit status of srcbot (not of
/// head) and srcbot's stderr.
fn srcbot_into_head(dir: &Path, args: &[&str], limit: Duration) -> (Option<i32>, String) {
    srcbot_in_bash(
        dir,
        "\"$0\" \"$@\" | head -1 > /dev/null; exit ${PIPESTATUS[0]}",
        args,
        limit,
    )
}

/// Every command that prints, with its output piped into a reader that has
/// gone (`head -1` that has read its line, or a pipe closed before the
/// first write): no panic, exit 0 or 1 (1 with `cannot write <stdout>` when
/// a line was lost), and `hw stop` exits 0 because its frames were sent.
#[test]
fn every_printing_command_survives_a_closed_stdout() {
    let dir = scratch("pipes");
    std::fs::write(
        dir.join("s.csv"),
        "kind,load,displacement\nbending,0.0176,0.01\nbending,0.0353,0.02\n",
    )
    .unwrap();
    let setup = srcbot(
        &dir,
        &["simulate", "fig6b", "--duration", "0.05", "--rrd", "r.rrd"],
        Duration::from_secs(60),
    );
    assert_eq!(setup.code, Some(0), "{}", setup.text());
    let cases: Vec<Vec<&str>> = vec![
        vec!["--help"],
        vec!["--version"],
        vec!["scenarios"],
        vec!["check", "fig6b"],
        vec!["check", "fig6b", "--print"],
        vec!["simulate", "fig6b", "--duration", "0.05"],
        vec![
            "simulate",
            "fig6b",
            "--duration",
            "0.05",
            "--out",
            "/dev/stdout",
        ],
        vec!["statics", "fig6b"],
        vec!["statics", "fig6b", "--out", "pose.csv"],
        vec!["hw", "probe", "--emulator"],
        vec!["hw", "stop", "--emulator"],
        vec!["hw", "stop", "--emulator", "--config", "missing.toml"],
        vec!["rrd", "info", "r.rrd"],
        vec!["rrd", "tip", "r.rrd", "--out", "tip.csv"],
        vec!["synth", "fig6b", "--out", "m.csv"],
        vec!["identify-stiffness", "s.csv"],
        vec!["snapshot", "fig6b", "--size", "64x48", "--out", "a.png"],
    ];
    let limit = Duration::from_secs(60);
    for args in &cases {
        let what = format!("srcbot {}", args.join(" "));
        for (how, (code, stderr)) in [
            (
                "into a closed pipe",
                srcbot_into_closed_pipe(&dir, args, limit),
            ),
            ("| head -1", srcbot_into_head(&dir, args, limit)),
        ] {
            assert!(
                code.is_some(),
                "{what} {how}: still running after {limit:?}"
            );
            assert!(
                !stderr.contains("panicked") && !stderr.contains("Broken pipe\n\nStack"),
                "{what} {how}: panics\n{stderr}"
            );
            let code = code.unwrap();
            if args.starts_with(&["hw", "stop"]) {
                assert_eq!(code, 0, "{what} {how}: the frames were sent\n{stderr}");
            } else {
                assert!(
                    matches!(code, 0 | 1),
                    "{what} {how}: exit status {code}\n{stderr}"
                );
            }
            // Each of the others prints to stdout, so with no reader at all
            // it says which write failed (clap's help ignores the error; a
            // snapshot may fail earlier on a machine without a renderer).
            let prints_its_loss = !(args[0].starts_with("--")
                || args[0] == "snapshot"
                || args.starts_with(&["hw", "stop"]));
            if how == "into a closed pipe" && prints_its_loss {
                assert_eq!(
                    code, 1,
                    "{what} {how}: the lost output is an error\n{stderr}"
                );
                assert!(
                    stderr.starts_with("error: cannot write") && stderr.contains("Broken pipe"),
                    "{what} {how}: an error in words\n{stderr}"
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------
// Limits up front, outputs that never replace inputs, values checked where
// they are read.

/// Robots the renderer or the paper formulation cannot handle are refused
/// before any simulation, with the limit in the message.
#[test]
fn robots_too_large_for_a_formulation_or_the_renderer_are_refused_up_front() {
    let dir = scratch("large");
    std::fs::write(dir.join("g4000.toml"), "[robot]\nguiders = 4000\n").unwrap();
    std::fs::write(
        dir.join("paper500.toml"),
        "[robot]\nguiders = 500\n[model]\nformulation = \"paper\"\n",
    )
    .unwrap();
    std::fs::write(dir.join("g10000.toml"), "[robot]\nguiders = 10000\n").unwrap();
    for (name, args, expect) in [
        (
            "snapshot of 4000 guiders",
            vec!["snapshot", "g4000.toml", "--out", "x.png"],
            "a robot of 4000 guiders: the renderer draws at most 1000 guiders",
        ),
        (
            "paper formulation, 500 guiders",
            vec!["check", "paper500.toml"],
            "at most 200 guiders with model.formulation = \"paper\"",
        ),
        (
            "--formulation paper, 10000 guiders",
            vec!["simulate", "g10000.toml", "--formulation", "paper"],
            "`robot.guiders` = 10000",
        ),
    ] {
        let start = Instant::now();
        Case::new(name, &args).expect(expect).limit(20).run(&dir);
        // Refused, not attempted: well under the seconds a step would take.
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{name}: {:?}",
            start.elapsed()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every app output against every input: refused before the run, nothing
/// written, inputs unchanged (the Case checks the folder).
#[test]
fn app_outputs_never_replace_an_input_or_each_other() {
    let dir = scratch("app_outputs");
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    w("s.toml", "[[action]]\nt = 0.01\nquit = true\n");
    w(
        "shot.toml",
        "[[action]]\nt = 0.01\nscreenshot = \"shot.toml\"\n",
    );
    w("sc.toml", "[sim]\nduration = 1.0\n");
    let session =
        srcbot::app::driver::Session::from_scenario(&srcbot::sim::scenario::fig6b()).unwrap();
    w("r.toml", &session.to_toml().unwrap());
    std::fs::create_dir_all(dir.join("exp")).unwrap();
    std::fs::copy(
        "assets/tdcr_two_section.toml",
        dir.join("exp/scenario.toml"),
    )
    .unwrap();
    std::fs::copy("assets/tdcr_two_section.toml", dir.join("exp/robot.toml")).unwrap();
    let app = |extra: &[&str]| -> Vec<String> {
        ["app", "--headless", "--exit-after", "0.02"]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    for (name, args, expect) in [
        (
            "--trajectory-out over --script",
            app(&["--script", "s.toml", "--trajectory-out", "s.toml"]),
            "--trajectory-out s.toml: this is the input of --script",
        ),
        (
            "--session-out over --replay",
            app(&["--replay", "r.toml", "--session-out", "./r.toml"]),
            "this is the input of --replay",
        ),
        (
            "--session-out over the scenario",
            app(&["sc.toml", "--session-out", "sc.toml"]),
            "this is the input of the scenario",
        ),
        (
            "a screenshot over the script",
            app(&["--script", "shot.toml"]),
            "the script's screenshot shot.toml: this is the input of --script",
        ),
        (
            "two outputs on one path",
            app(&["--trajectory-out", "a.csv", "--session-out", "a.csv"]),
            "--trajectory-out and --session-out both write a.csv",
        ),
        (
            "--export-measured over the plant file",
            app(&[
                "--hardware",
                "emulator",
                "--plant",
                "exp/scenario.toml",
                "--export-measured",
                "exp",
            ]),
            "--export-measured exp/scenario.toml: this is the input of --plant",
        ),
        (
            "--export-measured into the plant's folder",
            app(&[
                "--hardware",
                "emulator",
                "--plant",
                "exp/robot.toml",
                "--export-measured",
                "exp",
            ]),
            "--export-measured exp: the folder holds the input exp/robot.toml (--plant)",
        ),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        Case::new(name, &args).expect(expect).run(&dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Options out of range are refused with the flag and the range, never
/// clamped or replaced by a default.
#[test]
fn options_out_of_range_are_refused_not_clamped() {
    let dir = scratch("options");
    let app = |extra: &[&str]| -> Vec<String> {
        ["app", "--headless", "--exit-after", "0.02"]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    for (name, args, expect, echoes) in [
        (
            "--speed 0.001",
            app(&["--speed", "0.001"]),
            "--speed 0.001: expected sim s per wall s, 0.1 to 10",
            false,
        ),
        (
            "--speed 20",
            app(&["--speed", "20"]),
            "--speed 20: expected",
            false,
        ),
        (
            "--max-force nan",
            app(&["--max-force", "nan"]),
            "--max-force NaN: expected",
            true,
        ),
        (
            "--max-force -5",
            app(&["--max-force=-5"]),
            "--max-force -5: expected",
            false,
        ),
        (
            "--max-force 0",
            app(&["--max-force", "0"]),
            "--max-force 0: expected",
            false,
        ),
        (
            "--tracker without --hardware",
            app(&["--tracker", "t.csv"]),
            "--tracker t.csv: needs --hardware",
            false,
        ),
        (
            "--threads 0",
            [
                "discrepancy",
                "fig6b",
                "m.csv",
                "--threads",
                "0",
                "--out",
                "rep",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            "--threads 0: expected 1 to 1024",
            false,
        ),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut c = Case::new(name, &args).expect(expect);
        if echoes {
            c = c.echoes();
        }
        c.run(&dir);
    }
    assert!(
        !dir.join("rep").exists(),
        "a refused report leaves no folder"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Session events, schedules and physical parameters are checked where they
/// are read, with the file, the key and the value in short form.
#[test]
fn values_are_range_checked_where_they_are_read() {
    let dir = scratch("ranges");
    let s = srcbot::app::driver::Session::from_scenario(&srcbot::sim::scenario::fig6b()).unwrap();
    let good = s.to_toml().unwrap();
    let first_forces = "forces = [7.0, 0.0, 0.0]";
    assert!(
        good.contains(first_forces),
        "fig6b's session starts with {first_forces}"
    );
    let end = format!("end_step = {}", s.end_step);
    assert!(good.contains(&end));
    for (k, (name, from, to, expect)) in [
        (
            "4 forces for 3 cables",
            first_forces,
            "forces = [7.0, 0.0, 0.0, 1.0]",
            "4 forces for a robot of 3 cables",
        ),
        (
            "a step at the largest integer",
            "\nstep = 0\n",
            "\nstep = 9223372036854775807\n",
            "is after the session's end_step",
        ),
        (
            "a NaN time",
            "\nt = 0.0\n",
            "\nt = nan\n",
            "t = NaN: expected a sim time ≥ 0 in s",
        ),
        (
            "end_step beyond the limit",
            end.as_str(),
            "end_step = 9000000000000000000",
            "expected at most 1000000000 steps",
        ),
    ]
    .iter()
    .enumerate()
    {
        assert!(good.contains(from), "{name}: the session has `{from}`");
        let f = format!("s{k}.toml");
        std::fs::write(dir.join(&f), good.replacen(from, to, 1)).unwrap();
        Case::new(
            name,
            &["app", "--headless", "--replay", &f, "--exit-after", "0.05"],
        )
        .expect(&format!("s{k}.toml"))
        .expect(expect)
        .echoes()
        .run(&dir);
    }
    let w = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();

    w("lock0.toml", "[robot]\nlock_stiffness_factor = 0\n");
    w("mass.toml", "[robot]\nguider_mass = 5e-324\n");
    w("dc.toml", "[robot]\ncable_circle_diameter = 1e9\n");
    w("l0.toml", "[robot]\nsegment_length = 1e300\n");
    w("visc.toml", "[effects]\nviscous_damping = 1e300\n");
    w(
        "arm6.toml",
        &format!(
            "{}\n[effects]\ncable_moment_arm = [1.2, 1.0, 1.0]\n",
            std::fs::read_to_string("assets/tdcr_two_section.toml").unwrap()
        ),
    );
    w(
        "cap.csv",
        "t,g5_x,g5_y,g5_z\n# Resolution: g5_x=abc\n0,0,0,0.3\n0.1,0,0,0.3\n",
    );
    for (name, args, expect) in [
        (
            "lock_stiffness_factor = 0",
            vec!["check", "lock0.toml"],
            "`robot.lock_stiffness_factor` = 0: expected a factor > 1",
        ),
        (
            "guider_mass = 5e-324",
            vec!["check", "mass.toml"],
            "`robot.guider_mass` = 5e-324",
        ),
        (
            "cable_circle_diameter = 1e9",
            vec!["check", "dc.toml"],
            "`robot.cable_circle_diameter` = 1e9",
        ),
        (
            "segment_length = 1e300",
            vec!["check", "l0.toml"],
            "`robot.segment_length` = 1e300",
        ),
        (
            "viscous_damping = 1e300",
            vec!["check", "visc.toml"],
            "viscous_damping",
        ),
        (
            "cable_moment_arm on 6 cables",
            vec!["check", "arm6.toml"],
            "the robot has 6 cables",
        ),
        (
            "# Resolution: read in any case",
            vec!["discrepancy", "fig6b", "cap.csv", "--out", "rep"],
            "resolution of `g5_x` = `abc`",
        ),
    ] {
        Case::new(name, &args).expect(expect).run(&dir);
    }
    // `check` names each section's segment length.
    let r = srcbot(
        &std::env::current_dir().unwrap(),
        &["check", "assets/tdcr_two_section.toml"],
        Duration::from_secs(20),
    );
    assert_eq!(r.code, Some(0), "{}", r.text());
    assert!(
        r.stdout
            .contains("2 sections: 10 × L0 = 0.02 m, 10 × L0 = 0.02 m"),
        "{}",
        r.stdout
    );
    assert!(!r.stdout.contains("0.057"), "{}", r.stdout);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hardware session's export against tracker files a user may have: a
/// clock in ms (refused with the hint), a header of guiders the robot does
/// not have (skipped with a warning, the export goes on without them), and
/// a byte-order mark (read as if it were not there).
#[test]
fn tracker_files_are_checked_before_an_export() {
    let dir = scratch("tracker_export");
    let rows = |scale: f64| -> String {
        (0..=50)
            .map(|k| {
                let t = k as f64 * 0.01 * scale;
                // A robot at rest: no motion, so no clock offset is fitted.
                format!("{t},0.001,0.002,0.26\n")
            })
            .collect()
    };
    std::fs::write(
        dir.join("ms.csv"),
        format!("t,g5_x,g5_y,g5_z\n{}", rows(1000.0)),
    )
    .unwrap();
    std::fs::write(
        dir.join("g9.csv"),
        format!("t,g9_x,g9_y,g9_z\n{}", rows(1.0)),
    )
    .unwrap();
    std::fs::write(
        dir.join("bom.csv"),
        format!("\u{feff}t,g5_x,g5_y,g5_z\n{}", rows(1.0)),
    )
    .unwrap();
    let session = |tracker: &str, out: &str| -> Vec<String> {
        [
            "app",
            "--headless",
            "--speed",
            "0",
            "--hardware",
            "emulator",
            "--exit-after",
            "0.4",
            "--tracker",
            tracker,
            "--export-measured",
            out,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let args = session("ms.csv", "ms");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Case::new("tracker times in ms", &args)
        .expect("are they in ms?")
        .limit(60)
        .run(&dir);
    assert!(!dir.join("ms").exists(), "a refused export writes nothing");
    for (name, tracker, out, stderr_has, header) in [
        (
            "a tracker of guider 9",
            "g9.csv",
            "g9",
            "header names guider 9, the robot has guiders 1 to 5",
            None,
        ),
        (
            "a tracker file with a BOM",
            "bom.csv",
            "bom",
            "",
            Some("g5_x"),
        ),
    ] {
        let args = session(tracker, out);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let r = srcbot(&dir, &args, Duration::from_secs(60));
        check_invariants(name, &r, Duration::from_secs(60), false);
        assert_eq!(r.code, Some(0), "{name}\n{}", r.text());
        assert!(r.stderr.contains(stderr_has), "{name}\n{}", r.stderr);
        let csv = std::fs::read_to_string(dir.join(out).join("measured.csv")).unwrap();
        let head = csv
            .lines()
            .find(|l| l.starts_with("t,"))
            .unwrap_or_default();
        match header {
            Some(col) => assert!(head.contains(col), "{name}: {head}"),
            None => assert!(!head.contains("g9"), "{name}: {head}"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Half-written outputs: a run that fails after its recording started
/// leaves an older recording of that name as it was and no temporary file;
/// a report that would replace one of its own inputs is refused before any
/// work, and its folder is left exactly as it was.
#[test]
fn failed_runs_leave_older_outputs_as_they_were() {
    let dir = scratch("half_written");
    let setup = srcbot(
        &dir,
        &["simulate", "default", "--duration", "0.1", "--rrd", "r.rrd"],
        Duration::from_secs(60),
    );
    assert_eq!(setup.code, Some(0), "{}", setup.text());
    Case::new(
        "simulate --rrd with a CSV that cannot be written",
        &[
            "simulate",
            "default",
            "--duration",
            "0.3",
            "--rrd",
            "r.rrd",
            "--out",
            "/dev/full",
        ],
    )
    .expect("cannot write /dev/full")
    .limit(60)
    .run(&dir);
    // A report folder whose augmented.toml is the scenario of the next run.
    let rep = dir.join("rep");
    std::fs::create_dir_all(&rep).unwrap();
    let aug = srcbot::sim::scenario::builtin("default")
        .unwrap()
        .to_toml()
        .unwrap();
    std::fs::write(rep.join("augmented.toml"), &aug).unwrap();
    std::fs::write(rep.join("report.md"), "the old report\n").unwrap();
    std::fs::write(rep.join("summary.json"), "{\"verdict\": \"old\"}\n").unwrap();
    std::fs::write(
        dir.join("m.csv"),
        "t,g5_x,g5_y,g5_z\n0,0,0,0.28\n0.5,0,0,0.28\n1,0,0,0.28\n1.5,0,0,0.28\n",
    )
    .unwrap();
    let before = listing(&rep);
    Case::new(
        "discrepancy --out over its own scenario",
        &[
            "discrepancy",
            "rep/augmented.toml",
            "m.csv",
            "--out",
            "rep",
            "--quiet",
        ],
    )
    .expect("rep/augmented.toml: this is the input")
    .limit(20)
    .run(&dir);
    assert_eq!(listing(&rep), before, "the report folder is left as it was");
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------
// The fuzz targets of `cargo bench --bench fuzz_parsers`, in CI.

#[path = "../../fuzz/targets.rs"]
#[allow(dead_code)]
mod targets;

/// Every fuzz target (scenario, measured CSV, session, recording, script,
/// tracker CSV, hardware config) accepts each of its corpus seeds and keeps
/// its checks on 300 seeded mutations of them (bit flips, cut and repeated
/// pieces, tokens that bad files use): a panic in a target is a failure.
#[test]
fn fuzz_targets_hold_on_their_seeds_and_mutations() {
    const TOKENS: [&str; 12] = [
        "nan",
        "inf",
        "-1",
        "0",
        "1e300",
        "1e-300",
        "18446744073709551615",
        "\u{feff}",
        "\"",
        "[",
        "=",
        "\n",
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    for (name, target) in targets::TARGETS {
        let dir = Path::new("fuzz/corpus").join(name);
        let seeds: Vec<Vec<u8>> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| std::fs::read(e.unwrap().path()).unwrap())
            .collect();
        assert!(!seeds.is_empty(), "{name}: no seeds in {}", dir.display());
        for (k, s) in seeds.iter().enumerate() {
            assert!(target(s), "{name}: seed {k} is not accepted");
        }
        for _ in 0..300 {
            let mut d = seeds[(rng.next_u32() as usize) % seeds.len()].clone();
            for _ in 0..1 + rng.next_u32() % 3 {
                let len = d.len().max(1);
                let i = (rng.next_u32() as usize) % len;
                match rng.next_u32() % 4 {
                    0 if !d.is_empty() => d[i] ^= 1 << (rng.next_u32() % 8),
                    1 => {
                        let t = TOKENS.choose(&mut rng).unwrap().as_bytes();
                        let at = i.min(d.len());
                        d.splice(at..at, t.iter().copied());
                    }
                    2 if !d.is_empty() => {
                        let k = 1 + (rng.next_u32() as usize) % (d.len() - i).min(64);
                        d.drain(i..i + k);
                    }
                    _ if !d.is_empty() => {
                        let k = 1 + (rng.next_u32() as usize) % (d.len() - i).min(128);
                        let piece = d[i..i + k].to_vec();
                        d.splice(i..i, piece);
                    }
                    _ => {}
                }
            }
            let _ = target(&d);
        }
    }
}
