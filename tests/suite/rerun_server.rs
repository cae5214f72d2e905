//! Live streams against a real rerun server: the pinned rerun CLI
//! (`pip install rerun-sdk==0.36.3`, which `.ci/run` installs) run as
//! `rerun --port P --save F.rrd` (a server that records what it receives) and
//! as `rerun --serve-grpc --port P`. srcbot must deliver every row of the
//! run (the saved stream holds as many rows as the same run's own `.rrd`,
//! counted by `rerun rrd stats`) and close its stream gracefully: the
//! server logs no error when srcbot exits. A missing `rerun` fails these
//! tests (it does not skip them).

use std::io::Read;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srcbot-rrsrv-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rerun() -> Command {
    let ok = Command::new("rerun")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "the rerun CLI is not on PATH: install it with `pip install rerun-sdk==0.36.3` (.ci/run does)"
    );
    Command::new("rerun")
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts a rerun server with `args`, its output going to `log`; waits
/// until it accepts connections on `port`.
fn server(args: &[&str], port: u16, log: &Path) -> Child {
    let out = std::fs::File::create(log).unwrap();
    let child = rerun()
        .args(args)
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "rerun server on port {port} did not start"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    child
}

/// Stops the server with SIGINT (as Ctrl-C would, so `--save` finishes its
/// file), kills it if it does not exit within 15 s; returns its log.
fn stop(mut child: Child, log: &Path) -> String {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(15) {
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut s = String::new();
    std::fs::File::open(log)
        .unwrap()
        .read_to_string(&mut s)
        .unwrap();
    s
}

/// `num_rows` of `rerun rrd stats FILE`.
fn rows(file: &Path) -> u64 {
    let o = rerun().args(["rrd", "stats"]).arg(file).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("num_rows ="))
        .unwrap_or_else(|| panic!("no num_rows in rrd stats of {}: {text}", file.display()));
    line.split('=')
        .nth(1)
        .unwrap()
        .chars()
        .filter(char::is_ascii_digit)
        .collect::<String>()
        .parse()
        .unwrap()
}

fn assert_no_error(log: &str) {
    for bad in ["ERROR", "Error while receiving", "h2 protocol error"] {
        assert!(!log.contains(bad), "the server logged `{bad}`:\n{log}");
    }
}

fn srcbot(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_srcbot"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "srcbot {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn simulate_streams_every_row_and_closes_gracefully() {
    let d = temp_dir("save");
    let port = free_port();
    let saved = d.join("saved.rrd");
    let direct = d.join("direct.rrd");
    let log = d.join("server.log");
    let child = server(
        &[
            "--port",
            &port.to_string(),
            "--save",
            saved.to_str().unwrap(),
        ],
        port,
        &log,
    );
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    srcbot(&[
        "simulate",
        "fig6b",
        "--duration",
        "2",
        "--rerun-url",
        &url,
        "--rrd",
        direct.to_str().unwrap(),
    ]);
    std::thread::sleep(Duration::from_millis(500));
    let text = stop(child, &log);
    assert_no_error(&text);
    let (a, b) = (rows(&direct), rows(&saved));
    assert!(a > 100, "{a} rows in the run's own recording");
    assert_eq!(b, a, "rows streamed to the server vs the run's own .rrd");
}

#[test]
fn the_app_closes_its_stream_gracefully() {
    let d = temp_dir("serve");
    let port = free_port();
    let log = d.join("server.log");
    let child = server(&["--serve-grpc", "--port", &port.to_string()], port, &log);
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    srcbot(&[
        "app",
        "--headless",
        "--speed",
        "0",
        "--exit-after",
        "0.5",
        "--rerun-url",
        &url,
    ]);
    srcbot(&["simulate", "fig6b", "--duration", "1", "--rerun-url", &url]);
    std::thread::sleep(Duration::from_millis(500));
    let text = stop(child, &log);
    assert_no_error(&text);
}
