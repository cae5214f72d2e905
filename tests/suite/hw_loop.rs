//! The hardware side of the loop, without the binary: the position-stream
//! reader on a file that grows and on UDP, bad lines counted; the clock
//! offset of a shifted stream; a bridge of five motors; the bridge's
//! per-cycle telemetry against the emulator's own state; an emulated robot
//! behind the emulated motors.

use std::io::Write;
use std::time::{Duration, Instant};

use srcbot::hw::config::HardwareConfig;
use srcbot::hw::emulator::Emulator;
use srcbot::hw::rig::EmulatorRig;
use srcbot::hw::tracker::{TrackerParser, TrackerReader, TrackerSource, clock_offset};
use srcbot::hw::{BridgeState, Protocol};

/// Every kind of bad line, each counted once, none a crash; the good ones
/// kept with their times as sent.
#[test]
fn a_tracker_file_with_bad_lines_is_read_and_every_bad_line_counted() {
    let text = "# camera\n\
        0.5,1,2,3\n\
        t,g5_x,g5_y,g5_z\n\
        0.00,0.001,0.002,0.280\n\
        0.01,0.001,0.002,0.281\n\
        0.01,0.001,0.002,0.281\n\
        0.005,0.001,0.002,0.281\n\
        0.02,abc,0.002,0.281\n\
        0.03,0.001,0.002\n\
        0.04,0.001,0.002,nan\n\
        t,g5_x,g5_q\n\
        0.05,0.003,0.002,0.282\n\
        0.06,0.004,0.0";
    // Fed in arbitrary pieces, as a growing file delivers them.
    let mut p = TrackerParser::new("test");
    for chunk in text.as_bytes().chunks(7) {
        p.feed(chunk);
    }
    p.finish();
    let b = p.bad_lines();
    assert_eq!(b.no_header, 2, "{b:?}"); // the sample before the header, the bad header
    assert_eq!(b.duplicated, 1, "{b:?}");
    assert_eq!(b.out_of_order, 1, "{b:?}");
    assert_eq!(b.non_numeric, 2, "{b:?}"); // abc, nan
    assert_eq!(b.truncated, 2, "{b:?}"); // three fields; the unfinished last line
    assert_eq!(b.total(), 8);
    let t: Vec<f64> = p.samples().iter().map(|s| s.t).collect();
    assert_eq!(t, vec![0.0, 0.01, 0.05]);
    assert_eq!(p.samples()[2].guiders, vec![(5, [0.003, 0.002, 0.282])]);
}

/// A file written while the reader follows it: lines arrive in pieces, a
/// line cut in the middle waits for its end.
#[test]
fn a_growing_file_is_followed() {
    let dir = std::env::temp_dir().join(format!("srcbot-hwloop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tracker.csv");
    let _ = std::fs::remove_file(&path);
    let reader = TrackerReader::start(TrackerSource::File(path.clone())).unwrap();
    let mut f = std::fs::File::create(&path).unwrap();
    f.write_all(b"t,g1_x,g1_y,g1_z\n0,1,2,").unwrap();
    f.flush().unwrap();
    std::thread::sleep(Duration::from_millis(60));
    assert_eq!(reader.samples().len(), 0, "a half line is not a sample");
    f.write_all(b"3\n0.1,4,5,6\n").unwrap();
    f.flush().unwrap();
    let start = Instant::now();
    while reader.samples().len() < 2 && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let p = reader.finish();
    assert_eq!(p.samples().len(), 2);
    assert_eq!(p.samples()[0].guiders[0].1, [1.0, 2.0, 3.0]);
    assert_eq!(p.bad_lines().total(), 0);
}

/// Waits up to 5 s for the reader's sample times to be `want`; returns
/// the times last seen.
fn times_become(reader: &TrackerReader, want: &[f64]) -> Vec<f64> {
    let start = Instant::now();
    loop {
        let t: Vec<f64> = reader.samples().iter().map(|s| s.t).collect();
        if t == want || start.elapsed() > Duration::from_secs(5) {
            return t;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A tracker file truncated and rewritten in place (the same inode, the
/// same header, as long as before or longer) is read again from its
/// start, and so is another file renamed over it: the samples are the new
/// file's, none of the old one's and none read from the old offset
/// (reference: the times written).
#[test]
fn a_rewritten_file_is_read_again_from_its_start() {
    use std::os::unix::fs::MetadataExt;
    let dir = std::env::temp_dir().join(format!("srcbot-hwloop-rw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tracker.csv");
    let _ = std::fs::remove_file(&path);
    let reader = TrackerReader::start(TrackerSource::File(path.clone())).unwrap();
    std::fs::write(&path, "t,g1_x,g1_y,g1_z\n0,1,2,3\n0.1,4,5,6\n").unwrap();
    assert_eq!(times_become(&reader, &[0.0, 0.1]), [0.0, 0.1]);
    let inode = std::fs::metadata(&path).unwrap().ino();
    // In place, longer than before: the old offset lands inside the new
    // third line.
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(&path)
        .unwrap();
    f.write_all(b"t,g1_x,g1_y,g1_z\n5,7,8,9\n5.1,1,1,1\n5.2,2,2,2\n")
        .unwrap();
    drop(f);
    assert_eq!(
        std::fs::metadata(&path).unwrap().ino(),
        inode,
        "rewritten in place"
    );
    assert_eq!(times_become(&reader, &[5.0, 5.1, 5.2]), [5.0, 5.1, 5.2]);
    // In place, exactly as long, with other times.
    std::fs::write(&path, "t,g1_x,g1_y,g1_z\n6,7,8,9\n6.1,1,1,1\n6.2,2,2,2\n").unwrap();
    assert_eq!(times_become(&reader, &[6.0, 6.1, 6.2]), [6.0, 6.1, 6.2]);
    // Appending still appends.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .unwrap();
    f.write_all(b"6.3,3,3,3\n").unwrap();
    drop(f);
    assert_eq!(
        times_become(&reader, &[6.0, 6.1, 6.2, 6.3]),
        [6.0, 6.1, 6.2, 6.3]
    );
    // Another file renamed over the path.
    let other = dir.join("tracker.csv.new");
    std::fs::write(&other, "t,g2_x,g2_y,g2_z\n9,1,1,1\n").unwrap();
    std::fs::rename(&other, &path).unwrap();
    assert_eq!(times_become(&reader, &[9.0]), [9.0]);
    let p = reader.finish();
    assert_eq!(p.samples()[0].guiders, vec![(2, [1.0, 1.0, 1.0])]);
    assert_eq!(p.bad_lines().total(), 0, "{:?}", p.bad_lines());
    let _ = std::fs::remove_dir_all(&dir);
}

/// UDP datagrams, each a whole line (the last without a newline).
#[test]
fn udp_lines_are_read() {
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let reader = TrackerReader::start(TrackerSource::Udp(addr)).unwrap();
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    for d in ["t,g2_x,g2_y,g2_z", "0.0,1,1,1", "0.1,x,1,1", "0.2,2,2,2"] {
        tx.send_to(d.as_bytes(), addr).unwrap();
    }
    let start = Instant::now();
    while reader.samples().len() < 2 && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let p = reader.finish();
    assert_eq!(p.samples().len(), 2);
    assert_eq!(p.bad_lines().non_numeric, 1);
}

/// The same step response on two clocks 0.137 s apart, sampled at 8 ms and
/// 2 ms: the offset is found to the grid step (reference: the shift
/// applied; tolerance 2 ms, the grid step plus the resampling).
#[test]
fn the_clock_offset_of_a_shifted_stream_is_found() {
    let motion = |t: f64| {
        if t < 0.3 {
            0.0
        } else {
            1.0 - (-(t - 0.3) / 0.05).exp()
        }
    };
    let shift = 0.137;
    let tracker: Vec<(f64, f64)> = (0..150)
        .map(|i| {
            let t = i as f64 * 0.008;
            (t + shift, 0.01 * motion(t))
        })
        .collect();
    let bridge: Vec<(f64, f64)> = (0..600)
        .map(|i| {
            let t = i as f64 * 0.002;
            (t, 0.003 * motion(t))
        })
        .collect();
    let o = clock_offset(&tracker, &bridge).expect("both move");
    assert!((o - shift).abs() < 0.002, "offset {o} vs {shift}");
    assert_eq!(clock_offset(&[(0.0, 1.0), (1.0, 1.0)], &bridge), None);
}

/// Five motors on five cables: the config takes `cables = 5`, the bridge
/// drives all five, each with its own force.
#[test]
fn a_bridge_drives_any_number_of_motors() {
    let text = "protocol = \"v3_5\"\ncables = 5\nmotor_ids = [1, 2, 3, 4, 5]\n\
        spool_radius_m = 0.02\ntorque_constant_nm_per_a = 2.09\nefficiency = 0.85\n\
        current_limit_a = 2.0\nforce_limit_n = 50.0\n";
    let cfg = HardwareConfig::from_toml_str(text, "hw.toml").unwrap();
    assert_eq!(cfg.motors(), 5);
    let e = HardwareConfig::from_toml_str(&text.replace("cables = 5", "cables = 4"), "hw.toml")
        .unwrap_err();
    assert!(e.to_string().contains("exactly 4"), "{e}");
    let e = HardwareConfig::from_toml_str(&text.replace("cables = 5", "cables = 13"), "hw.toml")
        .unwrap_err();
    assert!(e.to_string().contains("1..=12"), "{e}");

    let emu = Emulator::new(cfg.protocol, &cfg.motor_ids);
    let mut rig = EmulatorRig::new(cfg, emu).unwrap();
    rig.connect_and_arm().expect("arms");
    rig.hold_forces = Some(vec![3.0, 4.0, 5.0, 6.0, 7.0]);
    rig.run_for(Duration::from_millis(200));
    let s = rig.snapshot();
    assert_eq!(s.state, BridgeState::Armed);
    let got: Vec<f64> = s.motors.iter().map(|m| m.commanded_force_n).collect();
    assert_eq!(got, vec![3.0, 4.0, 5.0, 6.0, 7.0]);
}

/// The telemetry of a cycle: the sent current is the commanded one rounded
/// to the frame's 0.01 A (V3.5); the displacement is the emulator's own
/// shaft angle times the spool radius (reference: the emulator's state at
/// the request time; tolerance 1e-4 m, the V3.5 angle resolution of 0.01°
/// at 20 mm is 3.5 µm, plus the motion within the 0.2 ms bus latency).
#[test]
fn telemetry_reports_what_was_sent_and_what_the_motor_did() {
    let cfg = HardwareConfig {
        protocol: Protocol::V3_5,
        ..HardwareConfig::default()
    };
    let r = cfg.spool_radius_m;
    let emu = Emulator::new(cfg.protocol, &cfg.motor_ids);
    let mut rig = EmulatorRig::new(cfg.clone(), emu).unwrap();
    rig.connect_and_arm().expect("arms");
    rig.hold_forces = Some(vec![10.0, 3.0, 0.0]);
    rig.run_for(Duration::from_millis(400));
    let before = rig.emu().motors()[0].angle_rad();
    rig.step();
    let row = rig.bridge.telemetry();
    let m = &row.motors[0];
    assert_eq!(m.commanded_force_n, 10.0);
    let lsb = Protocol::V3_5.request_amps_per_lsb();
    assert_eq!(
        m.sent_current_a,
        (m.commanded_current_a / lsb).round() * lsb
    );
    assert_eq!(m.sent_force_n, cfg.force_for_current(m.sent_current_a));
    let s = m.sample.expect("the motor answered");
    assert!(
        (s.cable_displacement_m - before * r).abs() < 1e-4,
        "{s:?} vs {before}"
    );
    assert_eq!(row.motors[2].commanded_force_n, cfg.pretension_n);
}

/// The emulated robot behind the emulated motors: with 8 N on cable 1 (and
/// the 2 N pretension on cables 2 and 3) the robot bends toward cable 1, so
/// motor 1's spool winds in far more than the other two, which wind in
/// alike (the robot is symmetric about the plane of cable 1; tolerance 1 mm,
/// five times the plant's 0.2 mm length noise).
#[test]
fn motors_wind_the_cables_of_a_simulated_robot() {
    let sc = srcbot::sim::scenario::builtin("default").unwrap();
    let plant = srcbot::loopback::SimPlant::new(sc, "default").unwrap();
    let cfg = HardwareConfig {
        protocol: Protocol::V3_5,
        ..HardwareConfig::default()
    };
    let mut emu = Emulator::new(cfg.protocol, &cfg.motor_ids);
    emu.attach_plant(Box::new(plant));
    let mut rig = EmulatorRig::new(cfg.clone(), emu).unwrap();
    rig.connect_and_arm().expect("arms");
    rig.hold_forces = Some(vec![8.0, 0.0, 0.0]);
    rig.run_for(Duration::from_millis(1500));
    let e = rig.emu();
    assert!(e.plant_error().is_none());
    let wound: Vec<f64> = e
        .motors()
        .iter()
        .map(|m| m.angle_rad() * cfg.spool_radius_m)
        .collect();
    assert!(
        wound[0] > wound[1] + 5e-3,
        "cable 1 wound in most: {wound:?}"
    );
    assert!((wound[1] - wound[2]).abs() < 1e-3, "symmetric: {wound:?}");
    // The pull the robot feels is the motor's torque over the spool radius.
    let pull = e.motors()[0].plant_pull_n();
    assert!(
        (pull - 8.0).abs() < 0.9,
        "pull {pull} N for 8 N (one 0.01 A step is 0.89 N)"
    );
}
