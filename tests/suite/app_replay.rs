//! Record and replay: a session recorded from the driver (and from the real
//! sim thread) replays bit for bit.

use std::time::Duration;

use srcbot::app::driver::{Command, Driver, Load, Session, Spring};
use srcbot::app::sim_thread::{SimHandle, SimMessage, SimOptions, Speed};
use srcbot::sim::scenario::builtin;

fn live_run() -> Driver {
    let mut d = Driver::new(&builtin("default").unwrap()).unwrap();
    let script: Vec<(u64, Command)> = vec![
        (
            0,
            Command::Forces {
                forces: vec![5.0, 0.0, 0.0],
            },
        ),
        (
            120,
            Command::Drag {
                spring: Some(Spring {
                    guider: 5,
                    anchor_in_world: [0.05, 0.04, 0.25],
                    stiffness: 40.0,
                    max_force: 5.0,
                }),
            },
        ),
        (
            121,
            Command::Drag {
                spring: Some(Spring {
                    guider: 5,
                    anchor_in_world: [0.051, 0.041, 0.25],
                    stiffness: 40.0,
                    max_force: 5.0,
                }),
            },
        ),
        (300, Command::Drag { spring: None }),
        (
            301,
            Command::Loads {
                loads: vec![Load {
                    guider: 3,
                    force: [0.0, 1.0, 0.0],
                    enabled: true,
                }],
            },
        ),
        (450, Command::Lock { locked: true }),
        (
            500,
            Command::Params {
                robot: Box::new({
                    let mut p = builtin("default").unwrap().robot;
                    p.damping_bending *= 2.0;
                    p
                }),
            },
        ),
        (
            650,
            Command::Forces {
                forces: vec![5.0, 9.0, 3.0],
            },
        ),
    ];
    for (k, c) in script {
        d.run_to(k).unwrap();
        d.apply(c).unwrap();
    }
    d.run_to(900).unwrap();
    d
}

#[test]
fn a_replayed_session_is_bit_identical() {
    let live = live_run();
    let session = live.session();
    // Through the file format too: TOML floats round-trip exactly.
    let text = session.to_toml().unwrap();
    let parsed = Session::from_toml(&text, "session.toml").unwrap();
    assert_eq!(parsed, session);
    let mut replay = Driver::from_session(&parsed).unwrap();
    replay.run_to(parsed.end_step).unwrap();
    // Bit for bit: State's PartialEq compares every f64 exactly.
    assert_eq!(replay.state(), live.state());
    // The replay's own log equals the original.
    assert_eq!(replay.log(), live.log());
}

#[test]
fn a_replay_differs_when_a_command_differs() {
    // The check above can fail: one force changed by 1e-9 N changes the state.
    let live = live_run();
    let mut s = live.session();
    for e in &mut s.events {
        if let Command::Forces { forces } = &mut e.command {
            forces[0] += 1e-9;
            break;
        }
    }
    let mut replay = Driver::from_session(&s).unwrap();
    replay.run_to(s.end_step).unwrap();
    assert_ne!(replay.state(), live.state());
}

#[test]
fn rerun_from_a_point_with_changed_parameters() {
    let live = live_run();
    let session = live.session();
    // Same parameters: identical to the live run.
    let mut same = Driver::rerun_from(&session, 400, None).unwrap();
    same.run_to(session.end_step).unwrap();
    assert_eq!(same.state(), live.state());
    // Stiffer bending from step 400 on: identical up to 400, different after.
    let mut p = builtin("default").unwrap().robot;
    p.bending_stiffness *= 1.5;
    let mut prefix = Driver::from_session(&session).unwrap();
    prefix.run_to(400).unwrap();
    let mut changed = Driver::rerun_from(&session, 400, Some(p)).unwrap();
    assert_eq!(
        changed.state().q,
        prefix.state().q,
        "the prefix is the replay's"
    );
    changed.run_to(session.end_step).unwrap();
    assert_ne!(changed.state().q, live.state().q);
}

#[test]
fn the_sim_thread_records_a_session_that_replays_exactly() {
    // Commands arrive from another thread at arbitrary (wall-clock) moments;
    // the recording pins each to its step, so the replay is exact anyway.
    let mut sim = SimHandle::spawn(
        &builtin("default").unwrap(),
        SimOptions {
            speed: Speed::AsFastAsPossible,
            ..SimOptions::default()
        },
    )
    .unwrap();
    sim.command(Command::Forces {
        forces: vec![4.0, 0.0, 0.0],
    });
    std::thread::sleep(Duration::from_millis(30));
    sim.command(Command::Drag {
        spring: Some(Spring {
            guider: 4,
            anchor_in_world: [0.0, 0.06, 0.2],
            stiffness: 40.0,
            max_force: 5.0,
        }),
    });
    std::thread::sleep(Duration::from_millis(30));
    sim.command(Command::Drag { spring: None });
    std::thread::sleep(Duration::from_millis(30));
    sim.send(SimMessage::Pause(true));
    let session = sim.take_session(Duration::from_secs(10)).expect("session");
    let published_step = loop {
        let p = sim.latest().unwrap();
        if p.paused && p.step == session.end_step {
            break p;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    sim.shutdown();
    assert!(
        session.end_step > 10,
        "the sim ran: {} steps",
        session.end_step
    );
    // The preset's initial inputs (forces, lock, loads at step 0) and our three commands.
    let drags = session
        .events
        .iter()
        .filter(|e| matches!(e.command, Command::Drag { .. }))
        .count();
    assert_eq!(drags, 2, "{:?}", session.events);
    assert!(session.events.iter().any(|e| e.command
        == Command::Forces {
            forces: vec![4.0, 0.0, 0.0]
        }));
    let mut replay = Driver::from_session(&session).unwrap();
    replay.run_to(session.end_step).unwrap();
    let (o, _) = replay.observe().unwrap();
    // The published observation of the live thread at the same step equals
    // the replay's bit for bit.
    assert_eq!(
        o.world_from_guider,
        published_step.observation.world_from_guider
    );
}

#[test]
fn bad_session_files_say_where() {
    let e = Session::from_toml("version = 1\nend_step = \"x\"\n", "s.toml").unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("s.toml:2:"), "{msg}");
    let e = Session::from_toml("version = 7\nend_step = 1\n[scenario]\n", "s.toml").unwrap_err();
    assert!(e.to_string().contains("version 7"), "{e}");
}

#[test]
fn the_app_driver_reproduces_srcbot_simulate_bit_for_bit() {
    // A preset plays the scenario's schedules through the app's command path;
    // the trajectory must equal the batch run of `srcbot simulate` exactly,
    // also with input-side model effects (delay, lag) that have memory.
    for text in [
        "[sim]\nduration = 3.0\n[[actuation]]\nt = 0.0\nforces = [4.0, 0.0, 0.0]\n[[actuation]]\nt = 1.0\nforces = [1.0, 6.0, 0.0]\n[[external]]\nt_start = 2.0\nt_end = 2.5\nguider = 5\nforce = [0.0, 0.3, 0.0]\n",
        "[effects]\nactuation_delay = 0.02\nactuator_lag = 0.01\n[sim]\nduration = 3.0\n[[actuation]]\nt = 0.0\nforces = [4.0, 0.0, 0.0]\n[[actuation]]\nt = 1.0\nforces = [1.0, 6.0, 0.0]\n",
    ] {
        let sc = srcbot::sim::Scenario::from_toml(text, "test.toml").unwrap();
        let batch = srcbot::sim::run::run(&sc.model().unwrap(), &sc, 1000).unwrap();
        let mut d = Driver::from_scenario(&sc).unwrap();
        d.run_to(batch.final_state.step).unwrap();
        assert_eq!(d.state(), &batch.final_state, "{text}");
    }
}
