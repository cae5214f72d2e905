//! The rerun side of the `srcbot` binary: `simulate --rrd`, `rrd info`,
//! `rrd tip`, bad recordings, and `--rerun` without a viewer.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn srcbot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_srcbot"))
        .args(args)
        .output()
        .expect("run srcbot")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-rrcli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn simulate_saves_a_recording_that_rrd_reads_back() {
    let dir = temp_dir("save");
    let rrd = dir.join("run.rrd");
    let csv = dir.join("run.csv");
    let out = srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "0.5",
        "--every",
        "4",
        "--out",
        s(&csv),
        "--rrd",
        s(&rrd),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("real-time factor"));

    let info = srcbot(&["rrd", "info", s(&rrd)]);
    assert!(info.status.success(), "{}", text(&info.stderr));
    let info = text(&info.stdout);
    assert!(
        info.contains("sim_time: 0 .. 0.5 s, steps 0 .. 500"),
        "{info}"
    );
    for e in [
        "/world/robot/guider_5",
        "/world/robot/backbone",
        "/world/robot/cables",
        "/world/robot/chamber_1",
        "/world/robot/tip",
        "/world/robot/segments/bending",
        "/world/robot/real_time_factor",
    ] {
        assert!(
            info.lines().any(|l| l.trim() == e),
            "{e} missing in\n{info}"
        );
    }

    // `rrd tip`: the logged tip equals the CSV's at the logged times. The CSV
    // keeps every 4th step, the recording every 10th: they meet every 20 ms.
    let tip_csv = dir.join("tip.csv");
    let tip = srcbot(&["rrd", "tip", s(&rrd), "--out", s(&tip_csv)]);
    assert!(tip.status.success(), "{}", text(&tip.stderr));
    let parse = |p: &Path| -> Vec<Vec<String>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let sim = parse(&csv);
    let logged = parse(&tip_csv);
    assert_eq!(logged[0], ["t", "step", "x", "y", "z"]);
    assert_eq!(logged.len() - 1, 51, "0 .. 0.5 s every 10 ms");
    let col = |name: &str| sim[0].iter().position(|h| h == name).unwrap();
    let (cx, cy, cz) = (col("g5_x"), col("g5_y"), col("g5_z"));
    let mut matched = 0;
    for row in &logged[1..] {
        let step: usize = row[1].parse().unwrap();
        if !step.is_multiple_of(4) {
            continue;
        }
        let r = &sim[1 + step / 4];
        let t_sim: f64 = r[0].parse().unwrap();
        let t_log: f64 = row[0].parse().unwrap();
        assert!((t_sim - t_log).abs() <= 1e-9, "t {t_sim} vs {t_log}");
        // Both print f64 in shortest round-trip form: equal text, equal bits.
        assert_eq!([&row[2], &row[3], &row[4]], [&r[cx], &r[cy], &r[cz]]);
        matched += 1;
    }
    assert_eq!(matched, 26);
    std::fs::remove_dir_all(&dir).ok();
}

fn assert_clear_error(out: &Output, file: &Path, what: &str) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{what}: {err}");
    assert!(err.starts_with("error: "), "{what}: {err}");
    assert!(err.contains(s(file)), "{what}: names the file: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert_eq!(err.lines().count(), 1, "{what}: one line: {err}");
}

#[test]
fn truncated_or_corrupt_recordings_give_a_clear_error() {
    let dir = temp_dir("bad");
    let good = dir.join("good.rrd");
    let out = srcbot(&["simulate", "fig6b", "--duration", "0.3", "--rrd", s(&good)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let bytes = std::fs::read(&good).unwrap();
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());

    let mut cases: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    for frac in [0.1, 0.5, 0.9] {
        cases.push((
            "truncated",
            bytes[..(bytes.len() as f64 * frac) as usize].to_vec(),
            "truncated",
        ));
    }
    cases.push((
        "cut by one byte",
        bytes[..bytes.len() - 1].to_vec(),
        "truncated",
    ));
    let mut mid = bytes.clone();
    let m = mid.len() / 2;
    mid[m..m + 64].fill(0xff);
    cases.push(("overwritten in the middle", mid, "corrupt"));
    let mut head = bytes.clone();
    head[10..40].fill(0);
    cases.push(("overwritten header", head, "corrupt"));
    cases.push((
        "not an rrd",
        b"t,x\n0,1\n".repeat(100),
        "not a rerun recording",
    ));
    cases.push(("empty", Vec::new(), "not a rerun recording"));

    for (k, (what, data, expect)) in cases.iter().enumerate() {
        let f = dir.join(format!("bad{k}.rrd"));
        std::fs::write(&f, data).unwrap();
        let info = srcbot(&["rrd", "info", s(&f)]);
        assert_clear_error(&info, &f, what);
        assert!(
            text(&info.stderr).contains(expect),
            "{what}: {}",
            text(&info.stderr)
        );
        let tip = srcbot(&["rrd", "tip", s(&f), "--out", s(&dir.join("tip.csv"))]);
        assert_clear_error(&tip, &f, what);
    }
    let missing = dir.join("missing.rrd");
    let out = srcbot(&["rrd", "info", s(&missing)]);
    assert_clear_error(&out, &missing, "missing");
    // The good file still reads.
    assert!(srcbot(&["rrd", "info", s(&good)]).status.success());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn without_a_viewer_simulate_says_so_once_and_runs_on() {
    // A port nothing listens on: bind one, note it, free it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "0.2",
        "--rerun-url",
        &url,
    ]);
    let err = text(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert_eq!(
        err.matches("no rerun viewer is listening").count(),
        1,
        "{err}"
    );
    assert!(err.contains(&url), "{err}");
    assert!(
        text(&out.stdout).contains("0.200 s simulated"),
        "{}",
        text(&out.stdout)
    );

    // A malformed URL is refused up front.
    let out = srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "0.1",
        "--rerun-url",
        "nope",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("viewer URL \"nope\""),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_viewer_that_never_answers_does_not_stall_the_run() {
    // Accepts connections and never speaks gRPC: the SDK's sink would block
    // the logging thread once its queue fills.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("rerun+http://{}/proxy", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        let mut held = Vec::new();
        for c in listener.incoming() {
            held.push(c);
        }
    });
    let dir = temp_dir("stall");
    let rrd = dir.join("run.rrd");
    let mut child = Command::new(env!("CARGO_BIN_EXE_srcbot"))
        .args(["simulate", "fig6b", "--duration", "3", "--rerun-url", &url])
        .args(["--rrd", s(&rrd)])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // 3 s of sim take well under a second here, closing gives up on the
    // viewer after 5 s; 60 s means it hangs.
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > std::time::Duration::from_secs(60) {
            child.kill().ok();
            panic!("simulate --rerun-url stalled on a silent viewer");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.matches("srcbot: rerun viewer at").count() <= 1, "{err}");
    // The file recording is complete regardless.
    let info = srcbot(&["rrd", "info", s(&rrd)]);
    assert!(
        text(&info.stdout).contains("steps 0 .. 3000"),
        "{}",
        text(&info.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_logging_flags_are_refused() {
    let dir = temp_dir("flags");
    let out = srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "0.1",
        "--rrd",
        s(&dir.join("x.rrd")),
        "--log-every=-1",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("logging period -1 s"),
        "{}",
        text(&out.stderr)
    );
    let out = srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "0.1",
        "--rrd",
        s(&dir.join("no/such/dir/x.rrd")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("cannot create recording"),
        "{}",
        text(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Bytes appended after a complete recording are named as such, not as a
/// truncation; a message header that claims more bytes than the file holds
/// is refused before anything is decoded; a device is not read without end.
#[test]
fn trailing_data_and_oversized_claims_are_named() {
    let dir = temp_dir("trailing");
    let good = dir.join("good.rrd");
    let out = srcbot(&[
        "simulate",
        "default",
        "--duration",
        "0.05",
        "--rrd",
        s(&good),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let bytes = std::fs::read(&good).unwrap();
    let mut appended = bytes.clone();
    appended.extend_from_slice(b"garbage after the footer\n");
    let f = dir.join("appended.rrd");
    std::fs::write(&f, &appended).unwrap();
    let info = srcbot(&["rrd", "info", s(&f)]);
    assert_clear_error(&info, &f, "appended");
    let err = text(&info.stderr);
    assert!(err.contains("25 bytes of trailing data"), "{err}");
    assert!(!err.contains("truncated"), "{err}");
    // The first message header (after the 12-byte stream header) claims
    // 2^62 bytes.
    let mut huge = bytes.clone();
    huge[20..28].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let f = dir.join("huge.rrd");
    std::fs::write(&f, &huge).unwrap();
    let info = srcbot(&["rrd", "info", s(&f)]);
    assert_clear_error(&info, &f, "huge claim");
    assert!(
        text(&info.stderr).contains("claims 4611686018427387904 bytes"),
        "{}",
        text(&info.stderr)
    );
    let zero = std::path::Path::new("/dev/zero");
    let start = std::time::Instant::now();
    let info = srcbot(&["rrd", "info", "/dev/zero"]);
    assert_clear_error(&info, zero, "/dev/zero");
    assert!(start.elapsed().as_secs() < 5, "read /dev/zero at once");
    std::fs::remove_dir_all(&dir).ok();
}
