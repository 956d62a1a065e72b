//! The bridge protocol, its client and the bridge simulator, through their public APIs:
//! the client core against scripted bridge lines, the second line of defence (with a
//! proptest that re-reads the wire), parser proptests, and the threaded client against
//! the simulator over loopback TCP with injected faults.

use std::time::{Duration, Instant};

use pourlab::pouring::{self, PourGeometry};
use pourlab::session::fault::{FaultKind, LinkCause};
use pourlab::session::protocol::{Motion, RefusedBy, RequestId, RobotCommand, RobotEvent};
use pourlab::session::safety::{AxisLimits, Pose, SafeTrajectory, SafetyLimits, Trajectory, check, min_jerk_move};
use pourlab::task::Range;
use pourlab_hardware::bench::Bench;
use pourlab_hardware::bridge::{
    ArmMode, BridgeMsg, CARTESIAN_VERSION, ClientMsg, ErrorCode, FaultCode, LineBuffer, MAX_LINE_BYTES, encode_upload,
    parse_bridge, parse_client,
};
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::robot::{CLIENT_CHECK, ClientCore, INTERNAL_ID_BASE, LinkState, RobotClient, RobotSettings};
use pourlab_hardware::sim_bridge::{BRIDGE_FAULTS, BridgeSim, BridgeSimServer, serve_bridge_tcp};
use proptest::prelude::*;

const DT_S: f64 = 1.0 / 60.0;
/// Where the simulated arm starts: a wrist position from which a tilt pours into the glass.
const START: Pose = Pose::new(-0.34, 0.0, 0.3);

fn id(n: u64) -> RequestId {
    RequestId(n)
}

// ------------------------------------------------------------------------------------
// Scripted bridge: helpers
// ------------------------------------------------------------------------------------

fn lines_out(c: &mut ClientCore) -> Vec<String> {
    std::iter::from_fn(|| c.poll_transmit()).collect()
}

fn events(c: &mut ClientCore) -> Vec<RobotEvent> {
    std::iter::from_fn(|| c.poll_event()).collect()
}

fn id_of(line: &str) -> RequestId {
    parse_client(line).unwrap_or_else(|e| panic!("{line}: {e}")).id().unwrap_or_else(|| panic!("{line}: no id"))
}

/// A core through its handshake with a bridge in `mode` at `pose`; returns the core
/// with nothing pending.
fn core_in(limits: SafetyLimits, mode: ArmMode, pose: Pose) -> ClientCore {
    let mut c = ClientCore::new(limits, RobotSettings::default()).unwrap();
    c.connected(0.0);
    let hello = lines_out(&mut c);
    assert_eq!(hello.len(), 1);
    let hello_id = id_of(&hello[0]);
    assert!(hello_id.0 >= INTERNAL_ID_BASE);
    assert_eq!(hello[0], format!("HELLO {} {CARTESIAN_VERSION}", hello_id.0));
    c.line_in(&format!("WELCOME {} 1 scripted bridge", hello_id.0), 0.01);
    let next = lines_out(&mut c);
    assert_eq!(next.len(), 2, "{next:?}");
    assert!(next[0].starts_with("LIMITS ") && next[1].starts_with("STATE "), "{next:?}");
    let limits_line = BridgeMsg::Limits { id: id_of(&next[0]), limits: SafetyLimits::default() }.to_string();
    c.line_in(&limits_line, 0.02);
    c.line_in(&BridgeMsg::State { id: id_of(&next[1]), mode, pose }.to_string(), 0.03);
    assert_eq!(c.bridge_limits(), Some(&SafetyLimits::default()));
    assert_eq!(c.bridge_text(), Some("scripted bridge"));
    c
}

/// A core connected to a `READY` bridge at `pose`, its `Connected` and `Ready` taken.
fn ready_core(limits: SafetyLimits, pose: Pose) -> ClientCore {
    let mut c = core_in(limits, ArmMode::Ready, pose);
    assert_eq!(events(&mut c), [RobotEvent::Connected { pose }, RobotEvent::Ready]);
    assert_eq!(c.link(), LinkState::Up);
    assert!(lines_out(&mut c).is_empty());
    c
}

fn gated(from: Pose, to: Pose, limits: &SafetyLimits, min_s: f64) -> SafeTrajectory {
    check(min_jerk_move(from, to, DT_S, limits, 0.5, min_s), limits, from).expect("a min-jerk move passes")
}

fn upload(n: u64, trajectory: SafeTrajectory) -> RobotCommand {
    RobotCommand::Upload { id: id(n), motion: Motion::Trial(0), trajectory }
}

fn bridge(c: &mut ClientCore, msg: BridgeMsg, t: f64) {
    c.line_in(&msg.to_string(), t);
}

/// Limits stricter than the default (the "hardware config" of these tests).
fn strict() -> SafetyLimits {
    SafetyLimits {
        y_m: Range::new(-0.4, -0.1),
        z_m: Range::new(-0.1, 0.1),
        phi_rad: Range::new(0.0, 2.4),
        max_speed: AxisLimits::new(0.5, 0.5, 3.0),
        max_accel: AxisLimits::new(5.0, 5.0, 100.0),
        ..SafetyLimits::default()
    }
}

/// Limits far looser than anything safe (a session config gone wrong).
fn loose() -> SafetyLimits {
    SafetyLimits {
        y_m: Range::new(-2.0, 2.0),
        z_m: Range::new(-2.0, 2.0),
        phi_rad: Range::new(-1.0, 4.0),
        max_speed: AxisLimits::new(100.0, 100.0, 500.0),
        max_accel: AxisLimits::new(1e5, 1e5, 1e6),
        start_tolerance_m: 0.2,
        start_tolerance_rad: 0.5,
        ..SafetyLimits::default()
    }
}

// ------------------------------------------------------------------------------------
// Scripted bridge: lines out and events in
// ------------------------------------------------------------------------------------

#[test]
fn handshake_enables_a_disabled_arm_then_reports_connected_and_ready() {
    let pose = Pose::new(-0.2, 0.01, 0.3);
    let mut c = core_in(SafetyLimits::default(), ArmMode::Disabled, pose);
    assert_eq!(events(&mut c), [RobotEvent::Connected { pose }]);
    let enable = lines_out(&mut c);
    assert_eq!(enable.len(), 1);
    assert!(enable[0].starts_with("ENABLE "), "{enable:?}");
    bridge(&mut c, BridgeMsg::Enabled { id: id_of(&enable[0]) }, 0.05);
    assert_eq!(events(&mut c), [RobotEvent::Ready]);
    assert_eq!(c.last_pose(), Some(pose));
    assert_eq!(c.bridge_mode(), Some(ArmMode::Ready));
    assert!(c.describe().contains("connected"), "{}", c.describe());
}

#[test]
fn a_bridge_in_estop_is_reported_as_connected_then_estop() {
    let mut c = core_in(SafetyLimits::default(), ArmMode::EStop, START);
    assert_eq!(events(&mut c), [RobotEvent::Connected { pose: START }, RobotEvent::EStop]);
    assert!(lines_out(&mut c).is_empty());
}

#[test]
fn a_bridge_that_reports_moving_on_connect_is_dropped() {
    let mut c = core_in(SafetyLimits::default(), ArmMode::Moving, START);
    assert!(events(&mut c).is_empty(), "nothing was announced");
    assert_eq!(c.link(), LinkState::Down);
    assert!(c.poll_close().is_some_and(|why| why.contains("MOVING")));
}

#[test]
fn session_commands_become_the_documented_lines() {
    let mut c = ready_core(SafetyLimits::default(), START);
    let to = Pose::new(-0.3, 0.02, 1.0);
    let safe = gated(START, to, &SafetyLimits::default(), 0.5);
    c.command(&upload(7, safe.clone()), 0.1);
    let up = lines_out(&mut c);
    assert_eq!(up, encode_upload(id(7), 0.0, &safe, false));
    assert_eq!(up[0], format!("TRAJ 7 {} {:?} 0.0", safe.samples().len(), DT_S));
    assert_eq!(up.last().map(String::as_str), Some("END 7"));
    c.command(&RobotCommand::Start { id: id(8), motion: Motion::Trial(0) }, 0.2);
    c.command(&RobotCommand::Stop { id: id(9) }, 0.2);
    c.command(&RobotCommand::EStop { id: id(10) }, 0.2);
    c.command(&RobotCommand::Reset { id: id(11) }, 0.2);
    assert_eq!(lines_out(&mut c), ["START 8", "STOP 9", "ESTOP 10", "RESET 11"]);
}

#[test]
fn heartbeats_go_out_at_the_interval() {
    let mut c = ready_core(SafetyLimits::default(), START);
    let s = RobotSettings::default();
    // The bridge keeps talking, so only heartbeats are due.
    let mut t = 0.03;
    let mut hb = Vec::new();
    while t < 1.0 {
        bridge(&mut c, BridgeMsg::Heartbeat { seq: 0 }, t);
        let due = c.poll_timeout().expect("a deadline while up");
        assert!(due <= t + s.heartbeat_interval_s + 1e-9, "{due} at {t}");
        c.handle_timeout(t);
        hb.extend(lines_out(&mut c));
        t += 0.01;
    }
    assert!(events(&mut c).is_empty());
    let expected: Vec<String> = (0..hb.len()).map(|k| format!("HB {k}")).collect();
    assert_eq!(hb, expected);
    // About one every 0.1 s over ~1 s.
    assert!((8..=11).contains(&hb.len()), "{hb:?}");
}

#[test]
fn replies_map_to_events_with_the_ids_of_the_commands() {
    let mut c = ready_core(SafetyLimits::default(), START);
    let p = Pose::new(-0.3, 0.02, 1.0);
    let script = [
        ("ACCEPTED 7", RobotEvent::Accepted { id: id(7) }),
        (
            "REJECTED 7 LIMIT y too fast",
            RobotEvent::Rejected { id: id(7), reason: "bridge: LIMIT y too fast".into(), by: RefusedBy::Bridge },
        ),
        ("STARTED 8", RobotEvent::Started { id: id(8) }),
        ("PROGRESS 8 0.5 -0.3 0.02 1.0", RobotEvent::Progress { id: id(8), t_s: 0.5, pose: p }),
        ("DONE 8 -0.3 0.02 1.0", RobotEvent::Done { id: id(8), pose: p }),
        ("STOPPED 9 -0.3 0.02 1.0", RobotEvent::Stopped { id: id(9), pose: p }),
        // a FAULT naming a START that is not in flight is the arm's fault all the same
        (
            "FAULT 8 SERVO_ALARM J5",
            RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: "SERVO_ALARM J5".into() },
        ),
        (
            "FAULT - WATCHDOG client silent",
            RobotEvent::Fault { id: None, kind: FaultKind::Watchdog, message: "WATCHDOG client silent".into() },
        ),
        ("READY", RobotEvent::Ready),
        ("ESTOP -", RobotEvent::EStop),
    ];
    for (k, (line, expected)) in script.into_iter().enumerate() {
        c.line_in(line, 0.1 + k as f64 * 0.01);
        assert_eq!(events(&mut c), [expected], "{line}");
    }
    assert_eq!(c.last_pose(), Some(p));
    // the STOPPED and the REJECTED above asked the bridge's mode
    assert!(lines_out(&mut c).iter().all(|l| l.starts_with("STATE ")));
    // a READY while the bridge is in e-stop is not believed (only RESET, then STATE, leaves
    // it): no START
    c.line_in("READY", 0.29);
    assert_eq!(events(&mut c), [RobotEvent::Ready]);
    c.command(&RobotCommand::Start { id: id(19), motion: Motion::Trial(0) }, 0.29);
    assert!(lines_out(&mut c).is_empty());
    assert!(
        matches!(&events(&mut c)[..], [RobotEvent::Fault { id: Some(RequestId(19)), message, .. }] if message.contains("ESTOP"))
    );
    // An ERR is mapped to the command it refuses (on a fresh, ready link).
    let mut c = ready_core(SafetyLimits::default(), START);
    c.command(&RobotCommand::Start { id: id(20), motion: Motion::Trial(0) }, 0.3);
    let safe = gated(START, START, &SafetyLimits::default(), 0.1);
    c.command(&upload(21, safe), 0.3);
    lines_out(&mut c);
    c.line_in("ERR 20 ESTOP e-stop active", 0.3);
    c.line_in("ERR 21 BUSY a motion is running", 0.3);
    c.line_in("ERR 999 STATE what", 0.3);
    c.line_in("ERR - SYNTAX unknown message `FOO`", 0.3);
    let ev = events(&mut c);
    assert_eq!(
        ev[0],
        RobotEvent::Fault {
            id: Some(id(20)),
            kind: FaultKind::RobotFault,
            message: "bridge refused START: bridge: ESTOP e-stop active".into()
        }
    );
    assert_eq!(
        ev[1],
        RobotEvent::Rejected { id: id(21), reason: "bridge: BUSY a motion is running".into(), by: RefusedBy::Bridge }
    );
    assert!(
        matches!(&ev[2], RobotEvent::Fault { id: Some(RequestId(999)), message, .. } if message.contains("did not send"))
    );
    assert!(matches!(&ev[3], RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, .. }));
    // after an ERR the mode is unknown: the client asks STATE (only once) and passes READY
    // on if the bridge is ready
    let refresh = lines_out(&mut c);
    assert_eq!(refresh.len(), 1, "{refresh:?}");
    assert!(refresh[0].starts_with("STATE "));
    let start = RobotCommand::Start { id: id(22), motion: Motion::Trial(0) };
    c.command(&start, 0.31);
    assert!(lines_out(&mut c).is_empty(), "no START while the mode is unknown");
    assert!(
        matches!(&events(&mut c)[..], [RobotEvent::Fault { id: Some(RequestId(22)), message, .. }] if message.contains("motion needs READY"))
    );
    bridge(&mut c, BridgeMsg::State { id: id_of(&refresh[0]), mode: ArmMode::EStop, pose: p }, 0.32);
    assert_eq!(events(&mut c), [RobotEvent::EStop]);
    // RESET: RELEASED, then the client asks STATE and reports Connected and Ready again.
    c.command(&RobotCommand::Reset { id: id(30) }, 0.4);
    assert_eq!(lines_out(&mut c), ["RESET 30"]);
    c.line_in("RELEASED 30", 0.4);
    assert_eq!(events(&mut c), [RobotEvent::EStopReleased]);
    let state = lines_out(&mut c);
    assert_eq!(state.len(), 1);
    assert!(state[0].starts_with("STATE "));
    bridge(&mut c, BridgeMsg::State { id: id_of(&state[0]), mode: ArmMode::Disabled, pose: p }, 0.41);
    assert_eq!(events(&mut c), [RobotEvent::Connected { pose: p }]);
    let enable = lines_out(&mut c);
    bridge(&mut c, BridgeMsg::Enabled { id: id_of(&enable[0]) }, 0.42);
    assert_eq!(events(&mut c), [RobotEvent::Ready]);
}

#[test]
fn replies_split_across_reads_are_joined_and_crlf_is_accepted() {
    let mut c = ready_core(SafetyLimits::default(), START);
    for chunk in ["ACC", "EPTED 7\r", "\nSTARTED 8\nDONE 8 -0.3", "4 0.0 0.3\r\n"] {
        c.receive(chunk.as_bytes(), 0.1);
    }
    assert_eq!(
        events(&mut c),
        [
            RobotEvent::Accepted { id: id(7) },
            RobotEvent::Started { id: id(8) },
            RobotEvent::Done { id: id(8), pose: Pose::new(-0.34, 0.0, 0.3) }
        ]
    );
}

#[test]
fn duplicated_and_wrong_id_replies_pass_through_with_their_ids() {
    let mut c = ready_core(SafetyLimits::default(), START);
    c.line_in("ACCEPTED 7", 0.1);
    c.line_in("ACCEPTED 7", 0.1);
    c.line_in("STARTED 9", 0.1);
    c.line_in("DONE 9 -0.34 0.0 0.3", 0.1);
    assert_eq!(
        events(&mut c),
        [
            RobotEvent::Accepted { id: id(7) },
            RobotEvent::Accepted { id: id(7) },
            RobotEvent::Started { id: id(9) },
            RobotEvent::Done { id: id(9), pose: START }
        ]
    );
    // A duplicate of a handshake reply is counted and dropped (its pose still counts).
    let before = c.stats().stray_replies;
    let moved = Pose::new(-0.33, 0.0, 0.3);
    bridge(&mut c, BridgeMsg::State { id: id(INTERNAL_ID_BASE + 2), mode: ArmMode::Ready, pose: moved }, 0.2);
    c.line_in(&format!("WELCOME {INTERNAL_ID_BASE} 1 again"), 0.2);
    assert!(events(&mut c).is_empty());
    assert_eq!(c.stats().stray_replies, before + 2);
    assert_eq!(c.last_pose(), Some(moved));
    assert_eq!(c.link(), LinkState::Up);
}

#[test]
fn malformed_overlong_and_non_finite_lines_break_the_link_with_a_typed_fault() {
    let overlong = format!("HB {}", "1".repeat(MAX_LINE_BYTES + 10));
    let cases: Vec<Vec<u8>> = vec![
        b"FAULT - MELTDOWN core\n".to_vec(),
        b"PROGRESS 8 0.5 NaN 0.0 1.0\n".to_vec(),
        b"DONE 8 -0.3 inf 1.0\n".to_vec(),
        b"DONE 8 -0.3 1e999 1.0\n".to_vec(),
        b"GREETINGS\n".to_vec(),
        b"DONE 8 -0.3 0.0\n".to_vec(),
        b"STARTED x\n".to_vec(),
        b"ACCEPTED  7\n".to_vec(),
        b"\n".to_vec(),
        b"ACCEPTED 7\xff\n".to_vec(),
        format!("{overlong}\n").into_bytes(),
        // Overlong without a terminator yet: refused as soon as it passes the cap.
        overlong.into_bytes(),
    ];
    for bytes in cases {
        let mut c = ready_core(SafetyLimits::default(), START);
        c.command(&RobotCommand::Start { id: id(8), motion: Motion::Trial(0) }, 0.1);
        lines_out(&mut c);
        c.receive(&bytes, 0.2);
        let shown = String::from_utf8_lossy(&bytes).chars().take(40).collect::<String>();
        let ev = events(&mut c);
        assert_eq!(ev.len(), 2, "{shown}: {ev:?}");
        match &ev[0] {
            RobotEvent::Fault { id: Some(RequestId(8)), kind: FaultKind::RobotFault, message } => {
                assert!(message.starts_with("bridge sent a malformed line"), "{shown}: {message}")
            }
            other => panic!("{shown}: {other:?}"),
        }
        // the loss carries its typed cause
        let RobotEvent::Disconnected { cause } = &ev[1] else { panic!("{shown}: {ev:?}") };
        let expected = match bytes.as_slice() {
            b if b.starts_with(b"FAULT") => "unknown fault code",
            b if b.contains(&0xff) => "not text",
            b if b.len() > MAX_LINE_BYTES => "overlong line",
            _ => "malformed line",
        };
        assert_eq!(cause.word(), expected, "{shown}: {cause}");
        assert_eq!(c.link(), LinkState::Down);
        assert!(c.poll_close().is_some());
        assert_eq!(c.stats().malformed, 1);
        // Nothing more is read from a dropped link.
        c.line_in("READY", 0.3);
        assert!(events(&mut c).is_empty());
    }
}

#[test]
fn a_silent_bridge_trips_the_watchdog_then_the_link_is_lost() {
    let mut c = ready_core(SafetyLimits::default(), START);
    let s = RobotSettings::default();
    c.command(&RobotCommand::Start { id: id(8), motion: Motion::Trial(0) }, 0.1);
    bridge(&mut c, BridgeMsg::Started { id: id(8) }, 0.1);
    assert_eq!(events(&mut c), [RobotEvent::Started { id: id(8) }]);
    let mut t = 0.1;
    while c.link() != LinkState::Down && t < 5.0 {
        t = c.poll_timeout().expect("deadline").max(t);
        c.handle_timeout(t);
    }
    assert!((t - (0.1 + s.watchdog_s)).abs() < 1e-9, "tripped at {t}");
    let ev = events(&mut c);
    match &ev[..] {
        [
            RobotEvent::Fault { id: Some(RequestId(8)), kind: FaultKind::Watchdog, message },
            RobotEvent::Disconnected { cause: LinkCause::Silence { silent_s } },
        ] => {
            assert!((silent_s - 0.5).abs() < 1e-9, "{silent_s}");
            assert!(message.contains("bridge silent for 0.50 s"), "{message}")
        }
        other => panic!("{other:?}"),
    }
    assert!(c.poll_close().is_some());
    assert_eq!(c.poll_timeout(), None);
}

#[test]
fn an_unanswered_handshake_drops_the_link_without_events() {
    let mut c = ClientCore::new(SafetyLimits::default(), RobotSettings::default()).unwrap();
    c.connected(0.0);
    lines_out(&mut c);
    // The bridge heartbeats but never answers HELLO.
    let mut t = 0.0;
    while c.link() != LinkState::Down && t < 10.0 {
        t += 0.05;
        bridge(&mut c, BridgeMsg::Heartbeat { seq: 1 }, t);
        c.handle_timeout(t);
    }
    assert!((t - RobotSettings::default().reply_timeout_s).abs() < 0.06, "{t}");
    assert!(events(&mut c).is_empty());
    assert!(c.poll_close().is_some_and(|why| why.contains("HELLO")));
    // The version is checked too.
    c.connected(20.0);
    let hello = lines_out(&mut c);
    c.line_in(&format!("WELCOME {} 2", id_of(&hello[0]).0), 20.1);
    assert_eq!(c.link(), LinkState::Down);
    assert!(c.poll_close().is_some_and(|why| why.contains("version 2")));
}

/// A link that keeps dropping: when the connect deadline falls just after the latest
/// reconnect, while its handshake is still within its time, the outage report names what
/// broke the links (not a handshake that has had no chance yet) — in virtual time, the
/// race a reconnect storm runs on a busy machine.
#[test]
fn an_outage_right_after_a_reconnect_names_what_broke_the_links() {
    let settings = RobotSettings::default();
    let deadline = settings.connect_deadline_s;
    let mut c = ClientCore::new(SafetyLimits::default(), settings.clone()).unwrap();
    c.handle_timeout(0.0); // the outage's clock starts
    let mut t = 0.0;
    while t + 0.2 < deadline {
        c.connected(t);
        lines_out(&mut c);
        c.connection_lost(LinkCause::Closed);
        t += 0.2;
    }
    // the last reconnect, 0.01 s before the deadline: its HELLO is still within its time
    c.connected(deadline - 0.01);
    lines_out(&mut c);
    c.handle_timeout(deadline);
    let ev = events(&mut c);
    let Some(RobotEvent::Fault { kind: FaultKind::RobotDisconnected, message, .. }) = ev.last() else {
        panic!("the outage is reported: {ev:?}")
    };
    assert!(message.contains("connection lost") && message.contains("connected again"), "{message}");
    // a first connection whose HELLO is still pending is the handshake's to name
    let mut fresh = ClientCore::new(
        SafetyLimits::default(),
        RobotSettings { connect_timeout_s: 1.0, connect_deadline_s: 1.5, reply_timeout_s: 2.0, ..settings },
    )
    .unwrap();
    fresh.handle_timeout(0.0);
    fresh.connected(1.0);
    lines_out(&mut fresh);
    fresh.handle_timeout(1.5);
    let ev = events(&mut fresh);
    let Some(RobotEvent::Fault { message, .. }) = ev.last() else { panic!("reported: {ev:?}") };
    assert!(message.contains("has not answered HELLO"), "{message}");
}

#[test]
fn commands_while_down_are_refused_and_an_estop_is_latched_for_the_next_link() {
    let mut c = ClientCore::new(SafetyLimits::default(), RobotSettings::default()).unwrap();
    let safe = gated(START, Pose::new(-0.3, 0.0, 0.5), &SafetyLimits::default(), 0.5);
    c.command(&upload(1, safe), 0.0);
    c.command(&RobotCommand::Start { id: id(2), motion: Motion::Trial(0) }, 0.0);
    c.command(&RobotCommand::EStop { id: id(3) }, 0.0);
    let ev = events(&mut c);
    assert!(
        matches!(&ev[0], RobotEvent::Rejected { id: RequestId(1), reason, by: RefusedBy::Client } if reason.contains("not connected"))
    );
    assert!(matches!(&ev[1], RobotEvent::Fault { id: Some(RequestId(2)), kind: FaultKind::RobotDisconnected, .. }));
    assert!(matches!(&ev[2], RobotEvent::Fault { id: Some(RequestId(3)), kind: FaultKind::RobotDisconnected, .. }));
    assert!(lines_out(&mut c).is_empty());
    c.connected(1.0);
    let first = lines_out(&mut c);
    assert!(first[0].starts_with("ESTOP "), "{first:?}");
    assert!(first[1].starts_with("HELLO "), "{first:?}");
}

// ------------------------------------------------------------------------------------
// The second line of defence
// ------------------------------------------------------------------------------------

#[test]
fn an_upload_that_breaks_the_hardware_limits_is_refused_and_nothing_is_sent() {
    let mut c = ready_core(strict(), START);
    // Passes the loose session limits: 0.3 m of y in 0.1 s (far over 0.5 m/s).
    let samples: Vec<[f64; 4]> = (0..7).map(|i| [i as f64 * DT_S, START.y_m + 0.05 * i as f64, 0.0, 0.3]).collect();
    let safe = check(Trajectory { dt_s: DT_S, samples }, &loose(), START).expect("the loose gate passes it");
    c.command(&upload(5, safe), 0.1);
    assert!(lines_out(&mut c).is_empty(), "no byte of the upload");
    match &events(&mut c)[..] {
        [RobotEvent::Rejected { id: RequestId(5), reason, by: RefusedBy::Client }] => {
            assert!(reason.starts_with("client check (hardware limits): "), "{reason}");
            assert!(reason.contains("y too fast (limit 0.5 m/s)"), "{reason}");
            assert!(reason.contains("y out of workspace [-0.4, -0.1]"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(c.stats().client_refusals, 1);
}

#[test]
fn an_upload_not_starting_at_the_last_reported_pose_is_refused() {
    let mut c = ready_core(strict(), START);
    // The arm reports it moved.
    bridge(&mut c, BridgeMsg::Stopped { id: id(2), pose: Pose::new(-0.3, 0.0, 0.3) }, 0.1);
    events(&mut c);
    let asked = lines_out(&mut c);
    assert!(asked.len() == 1 && asked[0].starts_with("STATE "), "a STOPPED asks the mode: {asked:?}");
    let safe = gated(START, Pose::new(-0.3, 0.05, 1.0), &strict(), 0.5);
    c.command(&upload(6, safe), 0.2);
    assert!(lines_out(&mut c).is_empty());
    match &events(&mut c)[..] {
        [RobotEvent::Rejected { id: RequestId(6), reason, by: RefusedBy::Client }] => {
            assert!(reason.starts_with(CLIENT_CHECK), "{reason}");
            assert!(reason.contains("y of the first sample is -0.04 m from the current pose"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_passing_upload_goes_out_whole() {
    let mut c = ready_core(strict(), START);
    let safe = gated(START, Pose::new(-0.3, 0.05, 1.0), &strict(), 0.5);
    c.command(&upload(6, safe.clone()), 0.2);
    assert!(events(&mut c).is_empty());
    let wire = lines_out(&mut c);
    assert_eq!(wire.len(), safe.samples().len() + 2);
    let (_, samples) = reread_upload(&wire).expect("an upload");
    assert_eq!(samples, safe.samples());
}

/// Reads an upload back from the wire: `(n announced, samples)`.
fn reread_upload(wire: &[String]) -> Option<(u64, Vec<[f64; 4]>)> {
    let mut n = None;
    let mut samples = Vec::new();
    for line in wire {
        match parse_client(line).unwrap_or_else(|e| panic!("the client sent a bad line `{line}`: {e}")) {
            ClientMsg::Traj { n: count, .. } => n = Some(count),
            ClientMsg::Pt { k, t_s, y_m, z_m, phi_rad, .. } => {
                assert_eq!(k as usize, samples.len());
                samples.push([t_s, y_m, z_m, phi_rad]);
            }
            _ => {}
        }
    }
    n.map(|n| (n, samples))
}

/// An oracle written from the rules (not from the gate's code): true when `samples` keep
/// the box, the tilt range, the speed and acceleration limits (finite differences as the
/// gate defines them) and start at `pose`.
fn keeps(samples: &[[f64; 4]], l: &SafetyLimits, pose: Pose) -> bool {
    if samples.len() < 2 || samples.len() > l.max_samples {
        return false;
    }
    let ranges = [l.y_m, l.z_m, l.phi_rad];
    let vmax = [l.max_speed.y, l.max_speed.z, l.max_speed.phi];
    let amax = [l.max_accel.y, l.max_accel.z, l.max_accel.phi];
    let tol = [l.start_tolerance_m, l.start_tolerance_m, l.start_tolerance_rad];
    let start = [pose.y_m, pose.z_m, pose.phi_rad];
    for (i, s) in samples.iter().enumerate() {
        if s.iter().any(|v| !v.is_finite()) || s[0] > l.max_duration_s {
            return false;
        }
        for a in 0..3 {
            if s[a + 1] < ranges[a].min || s[a + 1] > ranges[a].max {
                return false;
            }
        }
        if i >= 1 {
            let p = samples[i - 1];
            if s[0] <= p[0] {
                return false;
            }
            for a in 0..3 {
                if ((s[a + 1] - p[a + 1]) / (s[0] - p[0])).abs() > vmax[a] {
                    return false;
                }
            }
        }
        if i >= 2 {
            let (p, q) = (samples[i - 2], samples[i - 1]);
            for a in 0..3 {
                let v0 = (q[a + 1] - p[a + 1]) / (q[0] - p[0]);
                let v1 = (s[a + 1] - q[a + 1]) / (s[0] - q[0]);
                if ((v1 - v0) / ((s[0] - p[0]) / 2.0)).abs() > amax[a] {
                    return false;
                }
            }
        }
    }
    (0..3).all(|a| (samples[0][a + 1] - start[a]).abs() <= tol[a])
}

/// A random walk in acceleration from near `START`: mostly gentle, sometimes violent.
fn walk() -> impl Strategy<Value = (Pose, Vec<[f64; 4]>)> {
    let accel = prop_oneof![
        12 => (-3.0..3.0f64, -3.0..3.0f64, -30.0..30.0f64),
        1 => (-30.0..30.0f64, -30.0..30.0f64, -400.0..400.0f64),
    ];
    let offset = prop_oneof![
        3 => (-0.004..0.004f64, -0.004..0.004f64, -0.015..0.015f64),
        1 => (-0.02..0.02f64, -0.02..0.02f64, -0.1..0.1f64),
    ];
    (offset, (-0.38..-0.12f64, -0.08..0.08f64, 0.1..2.3f64), prop::collection::vec(accel, 1..40)).prop_map(
        |((oy, oz, ophi), (y, z, phi), accels)| {
            let mut s = vec![[0.0, y, z, phi]];
            let mut v = [0.0; 3];
            for (i, (ay, az, aphi)) in accels.into_iter().enumerate() {
                let p = s[i];
                for (k, a) in [ay, az, aphi].into_iter().enumerate() {
                    v[k] += a * DT_S;
                }
                s.push([(i + 1) as f64 * DT_S, p[1] + v[0] * DT_S, p[2] + v[1] * DT_S, p[3] + v[2] * DT_S]);
            }
            (Pose::new(y + oy, z + oz, phi + ophi), s)
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// Whatever the session's (loose) gate passes, no line on the wire describes a
    /// trajectory that breaks the client's strict limits; and what keeps them goes out.
    #[test]
    fn the_wire_never_carries_a_trajectory_that_breaks_the_strict_limits((pose, samples) in walk()) {
        let Ok(safe) = check(Trajectory { dt_s: DT_S, samples: samples.clone() }, &loose(), pose) else {
            return Ok(());
        };
        let mut c = ready_core(strict(), pose);
        c.command(&upload(3, safe), 1.0);
        let wire = lines_out(&mut c);
        let ev = events(&mut c);
        match reread_upload(&wire) {
            Some((n, sent)) => {
                prop_assert_eq!(n as usize, sent.len());
                prop_assert!(keeps(&sent, &strict(), pose), "sent a trajectory that breaks the strict limits");
                prop_assert_eq!(&sent, &samples);
                prop_assert!(ev.is_empty());
            }
            None => {
                prop_assert!(wire.is_empty(), "{:?}", wire);
                prop_assert!(!keeps(&samples, &strict(), pose), "refused a trajectory that keeps the limits");
                let refused = matches!(&ev[..], [RobotEvent::Rejected { id: RequestId(3), reason, by: RefusedBy::Client }]
                    if reason.starts_with(CLIENT_CHECK));
                prop_assert!(refused, "{:?}", ev);
            }
        }
    }
}

// ------------------------------------------------------------------------------------
// Parsers
// ------------------------------------------------------------------------------------

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![any::<f64>().prop_filter("finite", |x| x.is_finite()), -1.0..1.0f64, Just(0.0), Just(-0.0)]
}

fn pose() -> impl Strategy<Value = Pose> {
    (finite(), finite(), finite()).prop_map(|(y, z, phi)| Pose::new(y, z, phi))
}

fn rid() -> impl Strategy<Value = RequestId> {
    any::<u64>().prop_map(RequestId)
}

fn text() -> impl Strategy<Value = String> {
    "[ -~]{0,80}"
}

fn client_msg() -> impl Strategy<Value = ClientMsg> {
    prop_oneof![
        (rid(), any::<u32>()).prop_map(|(id, version)| ClientMsg::Hello { id, version }),
        rid().prop_map(|id| ClientMsg::Limits { id }),
        rid().prop_map(|id| ClientMsg::State { id }),
        rid().prop_map(|id| ClientMsg::Enable { id }),
        rid().prop_map(|id| ClientMsg::Disable { id }),
        (rid(), any::<u64>(), finite(), finite()).prop_map(|(id, n, dt_s, x_m)| ClientMsg::Traj { id, n, dt_s, x_m }),
        (rid(), any::<u64>(), finite(), pose()).prop_map(|(id, k, t_s, p)| ClientMsg::Pt {
            id,
            k,
            t_s,
            y_m: p.y_m,
            z_m: p.z_m,
            phi_rad: p.phi_rad
        }),
        rid().prop_map(|id| ClientMsg::End { id }),
        rid().prop_map(|id| ClientMsg::Start { id }),
        rid().prop_map(|id| ClientMsg::Stop { id }),
        rid().prop_map(|id| ClientMsg::EStop { id }),
        rid().prop_map(|id| ClientMsg::Reset { id }),
        any::<u64>().prop_map(|seq| ClientMsg::Heartbeat { seq }),
    ]
}

fn limits() -> impl Strategy<Value = SafetyLimits> {
    (prop::array::uniform16(finite()), any::<usize>()).prop_map(|(v, max_samples)| SafetyLimits {
        y_m: Range::new(v[0], v[1]),
        z_m: Range::new(v[2], v[3]),
        phi_rad: Range::new(v[4], v[5]),
        max_speed: AxisLimits::new(v[6], v[7], v[8]),
        max_accel: AxisLimits::new(v[9], v[10], v[11]),
        start_tolerance_m: v[12],
        start_tolerance_rad: v[13],
        max_duration_s: v[14],
        max_samples,
        arm: None,
    })
}

fn opt_id() -> impl Strategy<Value = Option<RequestId>> {
    prop::option::of(rid())
}

fn error_code() -> impl Strategy<Value = ErrorCode> {
    prop::sample::select(ErrorCode::ALL.to_vec())
}

fn bridge_msg() -> impl Strategy<Value = BridgeMsg> {
    prop_oneof![
        (rid(), any::<u32>(), text()).prop_map(|(id, version, text)| BridgeMsg::Welcome { id, version, text }),
        (rid(), limits()).prop_map(|(id, limits)| BridgeMsg::Limits { id, limits }),
        (rid(), prop::sample::select(ArmMode::ALL.to_vec()), pose()).prop_map(|(id, mode, pose)| BridgeMsg::State {
            id,
            mode,
            pose
        }),
        rid().prop_map(|id| BridgeMsg::Enabled { id }),
        rid().prop_map(|id| BridgeMsg::Disabled { id }),
        rid().prop_map(|id| BridgeMsg::Accepted { id }),
        (rid(), error_code(), text()).prop_map(|(id, code, text)| BridgeMsg::Rejected { id, code, text }),
        rid().prop_map(|id| BridgeMsg::Started { id }),
        (rid(), finite(), pose()).prop_map(|(id, t_s, pose)| BridgeMsg::Progress { id, t_s, pose }),
        (rid(), pose()).prop_map(|(id, pose)| BridgeMsg::Done { id, pose }),
        (rid(), pose()).prop_map(|(id, pose)| BridgeMsg::Stopped { id, pose }),
        opt_id().prop_map(|id| BridgeMsg::EStop { id }),
        rid().prop_map(|id| BridgeMsg::Released { id }),
        Just(BridgeMsg::Ready),
        (opt_id(), prop::sample::select(FaultCode::ALL.to_vec()), text())
            .prop_map(|(id, code, text)| BridgeMsg::Fault { id, code, text }),
        (opt_id(), error_code(), text()).prop_map(|(id, code, text)| BridgeMsg::Err { id, code, text }),
        any::<u64>().prop_map(|seq| BridgeMsg::Heartbeat { seq }),
    ]
}

/// Lines that look almost like protocol lines, to reach past the keyword.
fn near_line() -> impl Strategy<Value = String> {
    let word = prop_oneof![
        Just("HELLO"),
        Just("TRAJ"),
        Just("PT"),
        Just("END"),
        Just("START"),
        Just("STATE"),
        Just("LIMITS"),
        Just("WELCOME"),
        Just("PROGRESS"),
        Just("DONE"),
        Just("STOPPED"),
        Just("FAULT"),
        Just("ERR"),
        Just("REJECTED"),
        Just("ESTOP"),
        Just("HB"),
        Just("READY"),
        Just("RELEASED"),
    ];
    let field = prop_oneof![
        Just("-".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just(String::new()),
        "[0-9]{1,25}",
        "-?[0-9]{1,4}\\.[0-9]{0,6}(e-?[0-9]{1,4})?",
        "[A-Z_]{1,14}",
        "[ -~]{0,6}",
    ];
    (word, prop::collection::vec(field, 0..20)).prop_map(|(w, f)| {
        let mut s = w.to_string();
        for x in f {
            s.push(' ');
            s.push_str(&x);
        }
        s
    })
}

proptest! {
    #[test]
    fn every_client_message_round_trips(m in client_msg()) {
        let line = m.to_string();
        prop_assert!(line.len() <= MAX_LINE_BYTES);
        prop_assert_eq!(parse_client(&line), Ok(m.clone()));
        prop_assert_eq!(parse_client(&format!("{line}\r\n")), Ok(m));
    }

    #[test]
    fn every_bridge_message_round_trips(m in bridge_msg()) {
        let line = m.to_string();
        prop_assert!(line.len() <= MAX_LINE_BYTES, "{} bytes", line.len());
        prop_assert_eq!(parse_bridge(&line), Ok(m));
    }

    /// `with_id` (the simulator's wrong-id fault) changes the id a message carries, on the
    /// wire too, and nothing else; a message without an id stays as it is.
    #[test]
    fn with_id_replaces_only_the_id(m in bridge_msg(), new in any::<u32>()) {
        let new = RequestId(u64::from(new));
        let moved = m.clone().with_id(new);
        prop_assert_eq!(moved.id(), m.id().map(|_| new));
        prop_assert_eq!(parse_bridge(&moved.to_string()).map(|p| p.id()), Ok(moved.id()));
        prop_assert_eq!(moved.keyword(), m.keyword());
        match m.id() {
            Some(old) => prop_assert_eq!(moved.with_id(old), m),
            None => prop_assert_eq!(moved, m),
        }
    }

    #[test]
    fn parsers_never_panic_on_any_string(s in any::<String>()) {
        let _ = parse_client(&s);
        let _ = parse_bridge(&s);
    }

    #[test]
    fn parsers_never_panic_on_near_lines(s in near_line()) {
        // A line that parses re-encodes to a line that parses to the same message.
        if let Ok(m) = parse_client(&s) {
            prop_assert_eq!(parse_client(&m.to_string()), Ok(m));
        }
        if let Ok(m) = parse_bridge(&s) {
            prop_assert_eq!(parse_bridge(&m.to_string()), Ok(m));
        }
    }

    #[test]
    fn line_buffer_never_panics_and_keeps_its_cap(chunks in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..300), 0..20)) {
        let mut b = LineBuffer::new(64);
        for c in &chunks {
            b.push(c);
            while let Some(r) = b.next_line() {
                if let Ok(line) = r {
                    prop_assert!(line.len() <= 64);
                    prop_assert!(!line.contains('\n'));
                    let _ = parse_bridge(&line);
                }
            }
            prop_assert!(b.buffered() <= 65);
        }
    }

    #[test]
    fn line_buffer_returns_what_was_sent_however_it_is_cut(
        msgs in prop::collection::vec(bridge_msg(), 1..8),
        cuts in prop::collection::vec(1usize..50, 1..20),
        crlf in any::<bool>(),
    ) {
        let end = if crlf { "\r\n" } else { "\n" };
        let stream: String = msgs.iter().map(|m| format!("{m}{end}")).collect();
        let bytes = stream.as_bytes();
        let mut b = LineBuffer::default();
        let mut got = Vec::new();
        let (mut at, mut k) = (0, 0);
        while at < bytes.len() {
            let n = cuts[k % cuts.len()].min(bytes.len() - at);
            b.push(&bytes[at..at + n]);
            at += n;
            k += 1;
            while let Some(r) = b.next_line() {
                let line = r.map_err(|e| TestCaseError::fail(e.to_string()))?;
                got.push(parse_bridge(&line).map_err(|e| TestCaseError::fail(e.to_string()))?);
            }
        }
        prop_assert_eq!(got, msgs);
    }
}

// ------------------------------------------------------------------------------------
// Against the simulator over loopback TCP
// ------------------------------------------------------------------------------------

/// Generous: the waits below end as soon as the event comes.
const WAIT: Duration = Duration::from_secs(15);

fn settings() -> RobotSettings {
    RobotSettings {
        heartbeat_interval_s: 0.05,
        watchdog_s: 1.0,
        reply_timeout_s: 5.0,
        connect_timeout_s: 5.0,
        reconnect_interval_s: 0.2,
        connect_deadline_s: 60.0,
        x_m: 0.0,
    }
}

/// A simulator with `faults` (and link timings that leave 10× slack), ×10 time.
fn server(faults: &str, bench: &Bench) -> BridgeSimServer {
    let spec = format!("watchdog-s:1,heartbeat-s:0.05,silence-s:3{}{faults}", if faults.is_empty() { "" } else { "," });
    let spec = FaultSpec::parse(&spec, BRIDGE_FAULTS).expect("spec");
    let sim =
        BridgeSim::new(bench.clone(), PourGeometry::default(), 250.0, START, SafetyLimits::default(), spec, 7, 10.0);
    serve_bridge_tcp(sim, "127.0.0.1:0").expect("serve")
}

fn client(s: &BridgeSimServer) -> RobotClient {
    RobotClient::spawn(s.addr().to_string(), SafetyLimits::default(), settings())
}

/// Events until one matches `done`; panics with what came if none does in time.
fn until(c: &RobotClient, what: &str, done: impl Fn(&RobotEvent) -> bool) -> Vec<RobotEvent> {
    let deadline = Instant::now() + WAIT;
    let mut seen = Vec::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if let Some(ev) = c.recv_event_timeout(left) {
            let hit = done(&ev);
            seen.push(ev);
            if hit {
                return seen;
            }
        }
    }
    panic!("no {what} within {WAIT:?}; events: {seen:?}; client: {}", c.describe());
}

/// Waits for `Connected` and `Ready`; returns the pose.
fn connect(c: &RobotClient) -> Pose {
    let ev = until(c, "Ready", |e| *e == RobotEvent::Ready);
    let pose = ev.iter().rev().find_map(|e| match e {
        RobotEvent::Connected { pose } => Some(*pose),
        _ => None,
    });
    pose.unwrap_or_else(|| panic!("no Connected before Ready: {ev:?}"))
}

/// A tilt from `from` to φ = 2.2 lasting at least 4 s of trajectory time (0.4 s at ×10).
fn pour_move(from: Pose) -> SafeTrajectory {
    gated(from, Pose::new(from.y_m, from.z_m, 2.2), &SafetyLimits::default(), 4.0)
}

fn start(n: u64) -> RobotCommand {
    RobotCommand::Start { id: id(n), motion: Motion::Trial(0) }
}

fn accepted(c: &RobotClient, n: u64) {
    let ev = until(c, "Accepted", |e| matches!(e, RobotEvent::Accepted { .. } | RobotEvent::Rejected { .. }));
    assert_eq!(ev.last(), Some(&RobotEvent::Accepted { id: id(n) }), "{ev:?}");
}

#[test]
fn sim_upload_start_done_and_the_bench_gets_the_poured_grams() {
    let bench = Bench::new(150.0);
    let s = server("", &bench);
    let c = client(&s);
    let pose = connect(&c);
    assert_eq!(pose, START);
    let traj = pour_move(pose);
    c.send(&upload(1, traj.clone()));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "Done", |e| matches!(e, RobotEvent::Done { .. }));
    assert_eq!(ev.first(), Some(&RobotEvent::Started { id: id(2) }), "{ev:?}");
    assert_eq!(ev.last(), Some(&RobotEvent::Done { id: id(2), pose: traj.last_pose() }));
    assert!(ev.iter().any(|e| matches!(e, RobotEvent::Progress { id: RequestId(2), .. })), "{ev:?}");
    for e in &ev {
        if let RobotEvent::Progress { pose, t_s, .. } = e {
            assert!(*t_s >= 0.0 && *t_s <= traj.duration_s(), "{t_s}");
            assert!(pose.phi_rad >= START.phi_rad - 1e-12 && pose.phi_rad <= 2.2 + 1e-12, "{pose:?}");
        }
    }
    let col = |i: usize| -> Vec<f64> { traj.samples().iter().map(|x| x[i]).collect() };
    let trace = pouring::simulate(&PourGeometry::default(), &col(1), &col(2), &col(3), traj.dt_s()).unwrap();
    let expected_g = trace.total_target() * 250.0;
    assert!(expected_g > 1.0, "the tilt pours into the glass: {expected_g} g");
    let got = bench.state().liquid_g;
    assert!((got - expected_g).abs() <= 1e-9 * expected_g, "{got} g vs {expected_g} g");
    assert!(c.describe().contains("connected"), "{}", c.describe());
    // The arm is where the trajectory ended; a move back starts from there.
    let back = gated(traj.last_pose(), START, &SafetyLimits::default(), 1.0);
    c.send(&upload(3, back));
    accepted(&c, 3);
}

#[test]
fn sim_bridge_refusals_reach_the_session_as_rejected() {
    let bench = Bench::default();
    let s = server("", &bench);
    let c = client(&s);
    connect(&c);
    // The client's limits are the defaults here, so this passes its check, but the bridge
    // has no accepted trajectory to start.
    c.send(&start(4));
    let ev = until(&c, "Fault", |e| matches!(e, RobotEvent::Fault { .. }));
    match ev.last() {
        Some(RobotEvent::Fault { id: Some(RequestId(4)), kind: FaultKind::RobotFault, message }) => {
            assert!(message.contains("NO_TRAJECTORY"), "{message}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn sim_estop_mid_trajectory_holds_until_reset() {
    let bench = Bench::default();
    let s = server("estop@1", &bench);
    let c = client(&s);
    let pose = connect(&c);
    let traj = pour_move(pose);
    c.send(&upload(1, traj.clone()));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "EStop", |e| *e == RobotEvent::EStop);
    assert!(!ev.iter().any(|e| matches!(e, RobotEvent::Done { .. })), "{ev:?}");
    let held = ev.iter().rev().find_map(|e| match e {
        RobotEvent::Progress { pose, .. } => Some(*pose),
        _ => None,
    });
    let held = held.unwrap_or_else(|| panic!("a last PROGRESS with the holding pose: {ev:?}"));
    assert!(held.phi_rad > START.phi_rad && held.phi_rad < 2.2, "halfway: {held:?}");
    // Motion is refused until RESET: by the client already (its mirror says ESTOP), so
    // nothing reaches the bridge.
    let from_held = gated(held, START, &SafetyLimits::default(), 1.0);
    c.send(&upload(3, from_held.clone()));
    let ev = until(&c, "the refusal", |e| matches!(e, RobotEvent::Fault { id: Some(RequestId(3)), .. }));
    assert!(
        matches!(ev.last(), Some(RobotEvent::Fault { message, .. }) if message.contains("client: TRAJ was not sent") && message.contains("ESTOP"))
    );
    c.send(&RobotCommand::Reset { id: id(4) });
    let ev = until(&c, "Ready", |e| *e == RobotEvent::Ready);
    assert_eq!(ev, [RobotEvent::EStopReleased, RobotEvent::Connected { pose: held }, RobotEvent::Ready]);
    c.send(&upload(5, from_held));
    accepted(&c, 5);
    assert_eq!(s.status().fired.get("estop"), Some(&1));
}

#[test]
fn sim_watchdog_fault_then_disconnected_then_reconnects() {
    let bench = Bench::default();
    let s = server("watchdog@1", &bench);
    let c = client(&s);
    let pose = connect(&c);
    c.send(&upload(1, pour_move(pose)));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "Disconnected", |e| matches!(e, RobotEvent::Disconnected { .. }));
    let n = ev.len();
    assert!(n >= 2, "{ev:?}");
    match &ev[n - 2] {
        RobotEvent::Fault { id: Some(RequestId(2)), kind: FaultKind::Watchdog, message } => {
            assert!(message.contains("bridge silent"), "{message}")
        }
        other => panic!("{other:?} in {ev:?}"),
    }
    // Reconnects: the arm is where it stopped, not at the end.
    let again = connect(&c);
    assert!(again.phi_rad > START.phi_rad && again.phi_rad < 2.2, "{again:?}");
    assert_eq!(s.status().stats.connections, 2);
}

#[test]
fn sim_disconnect_inside_an_upload_then_the_next_upload_works() {
    let bench = Bench::default();
    let s = server("disconnect-upload@1", &bench);
    let c = client(&s);
    let pose = connect(&c);
    c.send(&upload(1, pour_move(pose)));
    let ev = until(&c, "Disconnected", |e| matches!(e, RobotEvent::Disconnected { .. }));
    assert!(!ev.iter().any(|e| matches!(e, RobotEvent::Accepted { .. })), "{ev:?}");
    let again = connect(&c);
    assert_eq!(again, pose, "the arm did not move");
    c.send(&upload(2, pour_move(again)));
    accepted(&c, 2);
    c.send(&start(3));
    until(&c, "Done", |e| matches!(e, RobotEvent::Done { id: RequestId(3), .. }));
}

#[test]
fn sim_servo_alarm_reports_a_robot_fault_with_the_start_id_then_ready() {
    let bench = Bench::default();
    let s = server("servo-alarm@1", &bench);
    let c = client(&s);
    let pose = connect(&c);
    c.send(&upload(1, pour_move(pose)));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "Fault", |e| matches!(e, RobotEvent::Fault { .. }));
    match ev.last() {
        Some(RobotEvent::Fault { id: Some(RequestId(2)), kind: FaultKind::RobotFault, message }) => {
            assert!(message.starts_with("SERVO_ALARM"), "{message}")
        }
        other => panic!("{other:?}"),
    }
    let held = ev.iter().rev().find_map(|e| match e {
        RobotEvent::Progress { pose, .. } => Some(*pose),
        _ => None,
    });
    let held = held.unwrap_or_else(|| panic!("a PROGRESS with the holding pose: {ev:?}"));
    until(&c, "Ready", |e| *e == RobotEvent::Ready);
    // The move back from where it holds passes both checks.
    c.send(&upload(3, gated(held, START, &SafetyLimits::default(), 1.0)));
    accepted(&c, 3);
}

#[test]
fn sim_duplicated_and_wrong_id_replies_pass_through_with_their_ids() {
    let bench = Bench::default();
    // Replies to session commands, in order: 1 ACCEPTED, 2 STARTED, 3 DONE.
    let s = server("duplicate@1,wrong-id@2", &bench);
    let c = client(&s);
    let pose = connect(&c);
    let traj = pour_move(pose);
    c.send(&upload(1, traj.clone()));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "Done", |e| matches!(e, RobotEvent::Done { .. }));
    assert_eq!(ev.first(), Some(&RobotEvent::Accepted { id: id(1) }), "the duplicate: {ev:?}");
    assert!(ev.contains(&RobotEvent::Started { id: id(3) }), "the wrong id as sent: {ev:?}");
    assert!(!ev.contains(&RobotEvent::Started { id: id(2) }), "{ev:?}");
    assert_eq!(ev.last(), Some(&RobotEvent::Done { id: id(2), pose: traj.last_pose() }));
}

#[test]
fn sim_nan_in_progress_breaks_the_link_and_the_client_reconnects() {
    let bench = Bench::default();
    let s = server("nan@1", &bench);
    let c = client(&s);
    let pose = connect(&c);
    c.send(&upload(1, pour_move(pose)));
    accepted(&c, 1);
    c.send(&start(2));
    let ev = until(&c, "Disconnected", |e| matches!(e, RobotEvent::Disconnected { .. }));
    let n = ev.len();
    match &ev[n - 2] {
        RobotEvent::Fault { id: Some(RequestId(2)), kind: FaultKind::RobotFault, message } => {
            assert!(message.contains("malformed") && message.contains("NaN"), "{message}")
        }
        other => panic!("{other:?} in {ev:?}"),
    }
    connect(&c);
}

#[test]
fn sim_delayed_replies_arrive_late_but_in_order() {
    let bench = Bench::default();
    let s = server("delay,delay-s:0.3", &bench);
    let c = client(&s);
    let pose = connect(&c);
    let t0 = Instant::now();
    c.send(&upload(1, pour_move(pose)));
    accepted(&c, 1);
    assert!(t0.elapsed() >= Duration::from_millis(300), "{:?}", t0.elapsed());
    c.send(&start(2));
    let ev = until(&c, "Done", |e| matches!(e, RobotEvent::Done { .. }));
    assert_eq!(ev.first(), Some(&RobotEvent::Started { id: id(2) }), "{ev:?}");
}

#[test]
fn sim_a_client_that_goes_away_mid_trajectory_stops_the_arm() {
    let bench = Bench::new(150.0);
    let s = server("", &bench);
    // A long move: 40 s of trajectory time, 4 s of wall time.
    let traj = gated(START, Pose::new(START.y_m, START.z_m, 2.2), &SafetyLimits::default(), 40.0);
    {
        let c = client(&s);
        connect(&c);
        c.send(&upload(1, traj.clone()));
        accepted(&c, 1);
        c.send(&start(2));
        until(&c, "Started", |e| matches!(e, RobotEvent::Started { .. }));
    }
    let deadline = Instant::now() + WAIT;
    while s.status().client_connected && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = s.status();
    assert!(!st.client_connected);
    assert_eq!(st.mode, ArmMode::Disabled);
    assert!(st.pose.phi_rad < 2.2, "stopped before the end: {:?}", st.pose);
    assert_eq!(st.stats.done, 0);
    let poured = bench.state().liquid_g;
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(bench.state().liquid_g, poured, "nothing more is poured");
    s.stop();
}

#[test]
fn the_client_retries_until_the_bridge_is_there() {
    // Take a free port, then let it go: nothing listens there.
    let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("port").port();
    let c = RobotClient::spawn(format!("127.0.0.1:{port}"), SafetyLimits::default(), settings());
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(c.try_event(), None, "no events while nothing answers");
    assert!(c.describe().contains("not connected"), "{}", c.describe());
    c.send(&RobotCommand::Stop { id: id(1) });
    let ev = until(&c, "Fault", |e| matches!(e, RobotEvent::Fault { .. }));
    assert!(matches!(ev.last(), Some(RobotEvent::Fault { kind: FaultKind::RobotDisconnected, .. })), "{ev:?}");
    let bench = Bench::default();
    let spec = FaultSpec::parse("watchdog-s:1,heartbeat-s:0.05", BRIDGE_FAULTS).expect("spec");
    let sim = BridgeSim::new(bench, PourGeometry::default(), 250.0, START, SafetyLimits::default(), spec, 7, 10.0);
    let Ok(s) = serve_bridge_tcp(sim, &format!("127.0.0.1:{port}")) else {
        // another process took the freed port meanwhile: this run cannot test the
        // reconnect, and says so on stderr (`--nocapture` shows it)
        eprintln!("port {port} was taken by another process: the reconnect was not tested");
        return;
    };
    assert_eq!(connect(&c), START);
    drop(c);
    s.stop();
}

#[test]
fn dropping_the_client_is_prompt_even_while_it_connects() {
    // A connection that may hang until its timeout (a non-routable address), and one that works.
    let slow = RobotClient::spawn("10.255.255.1:9".into(), SafetyLimits::default(), settings());
    std::thread::sleep(Duration::from_millis(50));
    let t0 = Instant::now();
    drop(slow);
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    let bench = Bench::default();
    let s = server("", &bench);
    let c = client(&s);
    connect(&c);
    let t0 = Instant::now();
    drop(c);
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
}

/// The bridge's `LIMITS`, where tighter than the hardware config, are what uploads are
/// re-checked against: a trajectory the bridge would refuse never goes on the wire, and
/// the refusal names the layer.
#[test]
fn the_bridges_tighter_limits_are_enforced_by_the_client_and_named() {
    let hw = SafetyLimits::default();
    let mut c = ClientCore::new(hw.clone(), RobotSettings::default()).unwrap();
    c.connected(0.0);
    let hello = lines_out(&mut c);
    bridge(&mut c, BridgeMsg::Welcome { id: id_of(&hello[0]), version: 1, text: "tight".into() }, 0.01);
    let asks = lines_out(&mut c);
    let tight = SafetyLimits { max_speed: pourlab::session::safety::AxisLimits::new(0.05, 1.0, 6.0), ..hw.clone() };
    let limits_id = asks.iter().find(|l| l.starts_with("LIMITS")).map(|l| id_of(l)).unwrap();
    bridge(&mut c, BridgeMsg::Limits { id: limits_id, limits: tight }, 0.02);
    let state_id = asks.iter().find(|l| l.starts_with("STATE")).map(|l| id_of(l)).unwrap();
    bridge(&mut c, BridgeMsg::State { id: state_id, mode: ArmMode::Ready, pose: START }, 0.03);
    events(&mut c);
    let (effective, set_by_bridge) = c.effective_limits();
    assert_eq!(effective.max_speed.y, 0.05);
    assert_eq!(set_by_bridge, ["max_speed.y", "max_speed.phi"]);
    assert!(c.describe().contains("max_speed.y"), "{}", c.describe());
    // a move of 10 cm in y over 0.5 s: fine for the hardware config, too fast for the bridge
    let to = Pose::new(START.y_m - 0.1, START.z_m, START.phi_rad);
    let safe = gated(START, to, &hw, 0.5);
    c.command(&upload(40, safe), 0.1);
    assert!(lines_out(&mut c).is_empty(), "nothing on the wire");
    match &events(&mut c)[..] {
        [RobotEvent::Rejected { id, reason, by: RefusedBy::Client }] => {
            assert_eq!(*id, RequestId(40));
            assert!(reason.contains("the bridge's LIMITS set max_speed.y"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
}

/// A bridge that declares another time scale than the session's pace is refused at
/// connect with both numbers; one that declares none runs in real time.
#[test]
fn a_bridge_at_another_time_scale_is_refused_naming_both() {
    use pourlab_hardware::robot::declared_time_scale;
    assert_eq!(declared_time_scale("pourlab simulated PA-10 bridge time-scale=10"), 10.0);
    assert_eq!(declared_time_scale("PA-10 bridge v2"), 1.0);
    for (declared, expected, refused) in [
        ("sim time-scale=10", 1.0, true),
        ("sim time-scale=10", 10.0, false),
        ("lab bridge", 10.0, true),
        ("lab bridge", 1.0, false),
    ] {
        let mut c = ClientCore::new(SafetyLimits::default(), RobotSettings::default()).unwrap();
        c.expect_time_scale(expected);
        c.connected(0.0);
        let hello = lines_out(&mut c);
        bridge(&mut c, BridgeMsg::Welcome { id: id_of(&hello[0]), version: 1, text: declared.into() }, 0.01);
        let ev = events(&mut c);
        if refused {
            assert!(c.poll_close().is_some(), "{declared} at {expected}×: the link is dropped");
            match &ev[..] {
                [RobotEvent::Fault { id: None, kind: FaultKind::RobotDisconnected, message }] => {
                    assert!(message.contains(&format!("this session at {expected}×")), "{message}");
                    assert!(message.contains("--speed"), "{message}");
                }
                other => panic!("{declared} at {expected}×: {other:?}"),
            }
        } else {
            assert!(ev.is_empty() && c.poll_close().is_none(), "{declared} at {expected}×: {ev:?}");
            assert!(lines_out(&mut c).iter().any(|l| l.starts_with("LIMITS")));
        }
    }
}

/// A bridge whose `LIMITS` are tighter than the session's gate is refused at connect, naming
/// each field with every layer's number; one whose limits are at least the session's is
/// taken, and the hardware panel's table says which layer sets each number.
#[test]
fn a_bridge_tighter_than_the_session_is_refused_at_connect_naming_each_layer() {
    use pourlab_hardware::config::{LimitLayer, limit_table};
    let session = SafetyLimits::default();
    let mut tight = SafetyLimits::default();
    tight.max_speed.y = 0.5;
    tight.max_samples = 5000;
    for (bridge_limits, refused) in [(tight.clone(), true), (loose(), false), (SafetyLimits::default(), false)] {
        let mut c = ClientCore::new(SafetyLimits::default(), RobotSettings::default()).unwrap();
        c.expect_session_limits(session.clone());
        c.connected(0.0);
        let hello = lines_out(&mut c);
        bridge(&mut c, BridgeMsg::Welcome { id: id_of(&hello[0]), version: 1, text: "lab".into() }, 0.01);
        let next = lines_out(&mut c);
        bridge(&mut c, BridgeMsg::Limits { id: id_of(&next[0]), limits: bridge_limits.clone() }, 0.02);
        if refused {
            assert!(c.poll_close().is_some(), "the link is dropped");
            assert_eq!(c.link(), LinkState::Down);
            match &events(&mut c)[..] {
                [RobotEvent::Fault { id: None, kind: FaultKind::RobotDisconnected, message }] => {
                    assert!(
                        message.contains("max_speed.y: session 1 m/s, hardware config 1 m/s, bridge 0.5 m/s"),
                        "{message}"
                    );
                    assert!(
                        message.contains("max_samples: session 10000, hardware config 10000, bridge 5000"),
                        "{message}"
                    );
                }
                other => panic!("{other:?}"),
            }
            // nothing reaches the bridge after the refusal, least of all motion
            bridge(&mut c, BridgeMsg::State { id: id_of(&next[1]), mode: ArmMode::Ready, pose: START }, 0.03);
            assert!(lines_out(&mut c).is_empty() && events(&mut c).is_empty());
        } else {
            bridge(&mut c, BridgeMsg::State { id: id_of(&next[1]), mode: ArmMode::Ready, pose: START }, 0.03);
            assert_eq!(events(&mut c), [RobotEvent::Connected { pose: START }, RobotEvent::Ready]);
            let rows = limit_table(&session, c.limits(), c.bridge_limits());
            assert!(rows.iter().all(|r| r.set_by == LimitLayer::Session && r.bridge.is_some()));
        }
    }
}

/// The mirrored mode moves only with the motion in flight: a duplicated `DONE` after a
/// `FAULT`, or a late `STARTED` after `DONE`, changes nothing; a `REJECTED` or an `ERR -`
/// makes the client ask the bridge's mode; a `STOPPED` in `FAULT` keeps `FAULT` until the
/// bridge's `STATE` says otherwise.
#[test]
fn stale_replies_never_open_the_client_gate() {
    let motion = Motion::Trial(0);
    let mut c = ready_core(SafetyLimits::default(), START);
    c.command(&RobotCommand::Start { id: id(5), motion }, 0.1);
    lines_out(&mut c);
    c.line_in("STARTED 5", 0.11);
    c.line_in("DONE 5 -0.34 0.0 0.3", 0.12);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Ready));
    c.line_in("FAULT - LIMIT_SWITCH J3", 0.13);
    c.line_in("DONE 5 -0.34 0.0 0.3", 0.14);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Fault), "a duplicated DONE does not clear a fault");
    c.line_in("STARTED 5", 0.15);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Fault), "nor does a late STARTED");
    events(&mut c);
    c.command(&RobotCommand::Start { id: id(6), motion }, 0.16);
    assert!(lines_out(&mut c).is_empty(), "no START to a faulted bridge");
    events(&mut c);
    // a STOP in FAULT: STOPPED keeps FAULT and asks the mode
    c.command(&RobotCommand::Stop { id: id(7) }, 0.17);
    assert_eq!(lines_out(&mut c), ["STOP 7"]);
    c.line_in("STOPPED 7 -0.34 0.0 0.3", 0.18);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Fault));
    let asked = lines_out(&mut c);
    assert!(asked.len() == 1 && asked[0].starts_with("STATE "), "{asked:?}");
    bridge(&mut c, BridgeMsg::State { id: id_of(&asked[0]), mode: ArmMode::Ready, pose: START }, 0.19);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Ready));
    assert!(events(&mut c).contains(&RobotEvent::Ready), "the bridge's READY is passed on");
    // REJECTED (the bridge was disabled from its console): the mode is asked again
    let safe = gated(START, START, &SafetyLimits::default(), 0.1);
    c.command(&upload(8, safe.clone()), 0.2);
    lines_out(&mut c);
    c.line_in("REJECTED 8 STATE disabled from the console", 0.21);
    assert_eq!(c.bridge_mode(), None);
    let asked = lines_out(&mut c);
    assert!(asked.len() == 1 && asked[0].starts_with("STATE "), "{asked:?}");
    events(&mut c);
    c.command(&upload(9, safe), 0.22);
    assert!(lines_out(&mut c).is_empty(), "no TRAJ while the mode is unknown");
    assert!(
        matches!(&events(&mut c)[..], [RobotEvent::Fault { id: Some(RequestId(9)), .. }]),
        "a not-ready refusal is a fault (the session waits for READY)"
    );
    bridge(&mut c, BridgeMsg::State { id: id_of(&asked[0]), mode: ArmMode::Disabled, pose: START }, 0.23);
    assert_eq!(c.bridge_mode(), Some(ArmMode::Disabled));
    // ERR - (the bridge could not read a line): the mode is asked too
    c.line_in("ERR - SYNTAX unknown message", 0.24);
    let asked = lines_out(&mut c);
    assert!(asked.len() == 1 && asked[0].starts_with("STATE "), "{asked:?}");
}
