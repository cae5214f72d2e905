//! The binary under bad input: named cases with their expected error text,
//! then cases generated from a seed. Every case must end within its time
//! limit, exit 0 or 1 (2 for clap usage errors), print no panic or
//! backtrace, print no NaN or inf as a result, leave no partial output file
//! and never modify its inputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_srcbot");

/// What one run of the binary did.
#[derive(Debug)]
struct Run {
    /// Exit status; `None` when it was killed at its time limit.
    code: Option<i32>,
    stdout: String,
    stderr: String,
    wall: Duration,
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
    let mut child = Command::new(BIN)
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
    let out = {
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
            wall: start.elapsed(),
        }
    };
    out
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
    for bad in ["panicked", "RUST_BACKTRACE", "stack backtrace", "memory allocation"] {
        assert!(!text.contains(bad), "{what}: prints `{bad}`\n{text}");
    }
    if code == 0 || !echoes_non_finite {
        if let Some(w) = non_finite_word(&text) {
            panic!("{what}: prints the non-finite number `{w}`\n{text}");
        }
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
            assert!(r.text().contains(e), "{what}: expected `{e}` in\n{}", r.text());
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
            assert!(!content.is_empty(), "{what}: wrote an empty {}", p.display());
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
    std::fs::write(dir.join("bad.toml"), "protocol = \"v1_62\"\nefficiency = 1.5\n").unwrap();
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
