//! Random event sequences, in any order and with right or wrong ids, never panic, never
//! make the session command motion while a fault is active, a reading is pending, a save
//! is unconfirmed, the last save failed or the bridge has not said `READY` since it last
//! reported a fault, an e-stop, a reset or a (re)connection; a reading is requested only
//! after `STARTED` and `DONE` of the same motion — and `actions()` agrees with `handle()`.

use pourlab::kinematics::{ArmModel, JOINTS};
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::fault::{FaultKind, LinkCause};
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{
    Action, Command, Event, OperatorEvent, PromptId, ReadMode, RefusedBy, RequestId, RobotCommand, RobotEvent,
    ScaleEvent, ShellEvent,
};
use pourlab::session::safety::Pose;
use proptest::prelude::*;

/// An event with a hole for an id: `right` takes the id in flight (or of the prompt in
/// force), otherwise a wrong one.
#[derive(Debug, Clone)]
enum Template {
    Op(OperatorEvent),
    Answer(Action, f64),
    Robot(u8, bool),
    Scale(u8, f64, bool),
    Saved(bool, bool),
    Deadline,
    /// What a well-behaved set-up does next (see [`progress`]): mixed in, so that random
    /// sessions get as far as motion and the properties below are tested where they
    /// matter.
    Progress,
}

fn template() -> impl Strategy<Value = Template> {
    prop_oneof![
        prop_oneof![
            Just(OperatorEvent::Start),
            Just(OperatorEvent::Pause),
            Just(OperatorEvent::Resume),
            Just(OperatorEvent::Stop),
            Just(OperatorEvent::Abort),
            Just(OperatorEvent::EStop),
            Just(OperatorEvent::ResetEStop),
        ]
        .prop_map(Template::Op),
        (proptest::sample::select(Action::ALL.to_vec()), prop_oneof![Just(f64::NAN), Just(-1.0), 0.0..400.0f64])
            .prop_map(|(a, g)| Template::Answer(a, g)),
        (0u8..14, any::<bool>()).prop_map(|(k, r)| Template::Robot(k, r)),
        (0u8..7, prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -50.0..400.0f64], any::<bool>())
            .prop_map(|(k, g, r)| Template::Scale(k, g, r)),
        (any::<bool>(), any::<bool>()).prop_map(|(ok, r)| Template::Saved(ok, r)),
        Just(Template::Deadline),
        Just(Template::Progress),
        Just(Template::Progress),
        Just(Template::Progress),
        Just(Template::Progress),
    ]
}

/// What the devices, the shell and the operator of a well-behaved set-up would send the
/// session next: the reply its request in flight waits for (the save, the tare, the
/// reading, the upload's acceptance, the start, the motion's end at the trajectory's end
/// pose), the arm's connection and `READY`, the first answer a prompt allows, a start.
fn progress(s: &Session, upload_accepted: bool, started: bool) -> Event {
    let pose = Pose::new(-0.18, 0.10, 0.0);
    if let Some(id) = s.save_request() {
        return Event::Shell(ShellEvent::Saved { id });
    }
    if let Some(id) = s.scale_request() {
        return Event::Scale(match s.state() {
            State::Taring => ScaleEvent::Tared { id, tare_g: 150.0 },
            _ => ScaleEvent::Reading { id, grams: 60.0, stable: true, mode: ReadMode::Stable },
        });
    }
    if let Some(id) = s.robot_request() {
        let end = match s.state() {
            State::Returning => s.trajectory().map(|t| t.first_pose()),
            _ => s.trajectory().map(|t| t.last_pose()),
        };
        return Event::Robot(if !upload_accepted {
            RobotEvent::Accepted { id }
        } else if !started {
            RobotEvent::Started { id }
        } else {
            RobotEvent::Done { id, pose: end.unwrap_or(pose) }
        });
    }
    if let Some(p) = s.prompt()
        && let Some(a) = s.actions().into_iter().find(|a| a.is_answer())
    {
        return Event::Operator(a.event(Some(p.id), 60.0));
    }
    match s.arm() {
        pourlab::session::machine::ArmState::Disconnected => Event::Robot(RobotEvent::Connected { pose }),
        pourlab::session::machine::ArmState::Ready { .. } if s.state() == State::Idle => {
            Event::Operator(OperatorEvent::Start)
        }
        pourlab::session::machine::ArmState::Ready { .. } => Event::Deadline,
        _ => Event::Robot(RobotEvent::Ready),
    }
}

/// With an arm model, an uploaded trajectory carries a joint path whose forward kinematics
/// reproduces every sample and whose joints keep their limits minus the margin; without
/// one, it carries none.
fn joints_checked(arm: Option<&ArmModel>, trajectory: &pourlab::session::safety::SafeTrajectory) -> Result<(), String> {
    let Some(arm) = arm else {
        return if trajectory.joints().is_none() { Ok(()) } else { Err("joints without an arm model".into()) };
    };
    let path = trajectory.joints().ok_or("an upload without its checked joint path")?;
    if path.joints_rad.len() != trajectory.samples().len() {
        return Err(format!("{} rows of joints for {} samples", path.joints_rad.len(), trajectory.samples().len()));
    }
    for (i, (p, q)) in trajectory.samples().iter().zip(&path.joints_rad).enumerate() {
        let ([y, z, phi], off_m, off_rad) = arm.task_pose(&arm.neck(q));
        let miss_m = (y - p[1]).hypot(z - p[2]).max(off_m);
        if miss_m > arm.tolerance_m || (phi - p[3]).abs().max(off_rad) > arm.tolerance_rad {
            return Err(format!("sample {i}: the joints miss the pose by {miss_m} m"));
        }
        let within = (0..JOINTS).all(|j| {
            let d = q[j].to_degrees();
            d >= arm.joints[j].min_deg + arm.margin_deg && d <= arm.joints[j].max_deg - arm.margin_deg
        });
        if !within {
            return Err(format!("sample {i}: joints {q:?} outside the limits minus the margin"));
        }
    }
    Ok(())
}

fn build(t: &Template, s: &Session, upload_accepted: bool, started: bool) -> Event {
    let wrong = RequestId(987_654);
    let pick = |right: bool, id: Option<RequestId>| if right { id.unwrap_or(wrong) } else { wrong };
    let pose = Pose::new(-0.18, 0.10, 0.0);
    match t {
        Template::Op(op) => Event::Operator(op.clone()),
        Template::Answer(a, g) => Event::Operator(a.event(s.prompt().map(|p| p.id).or(Some(PromptId(3))), *g)),
        Template::Robot(k, right) => {
            let id = pick(*right, s.robot_request());
            Event::Robot(match k {
                0 => RobotEvent::Connected { pose },
                1 => RobotEvent::Ready,
                2 => RobotEvent::Accepted { id },
                3 => RobotEvent::Rejected {
                    id,
                    reason: "limits".into(),
                    by: if id.0 % 2 == 0 { RefusedBy::Bridge } else { RefusedBy::Client },
                },
                4 => RobotEvent::Started { id },
                5 => RobotEvent::Done { id, pose },
                6 => RobotEvent::Stopped { id, pose },
                7 => RobotEvent::Fault { id: Some(id), kind: FaultKind::RobotFault, message: "servo".into() },
                8 => RobotEvent::Fault { id: None, kind: FaultKind::Watchdog, message: "heartbeat".into() },
                9 => RobotEvent::EStop,
                10 => RobotEvent::EStopReleased,
                11 => {
                    RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: "FAULT - SERVO_ALARM".into() }
                }
                12 => RobotEvent::Done { id, pose: s.trajectory().map(|t| t.last_pose()).unwrap_or(pose) },
                _ => RobotEvent::Disconnected { cause: LinkCause::Silence { silent_s: 2.0 } },
            })
        }
        Template::Scale(k, g, right) => {
            let id = pick(*right, s.scale_request());
            Event::Scale(match k {
                0 => ScaleEvent::Tared { id, tare_g: 150.0 },
                1 => ScaleEvent::Reading { id, grams: *g, stable: *g > 10.0, mode: ReadMode::Stable },
                2 => ScaleEvent::OutOfRange { id, overload: *g > 0.0 },
                3 => ScaleEvent::Error { id, message: "ES".into() },
                4 => ScaleEvent::Timeout { id },
                5 => ScaleEvent::Connected { device: "sim".into() },
                _ => ScaleEvent::Disconnected { cause: LinkCause::Io { error: "reset".into() } },
            })
        }
        Template::Saved(ok, right) => {
            let id = pick(*right, s.save_request());
            Event::Shell(if *ok {
                ShellEvent::Saved { id }
            } else {
                ShellEvent::SaveFailed { id, message: "full".into() }
            })
        }
        Template::Deadline => Event::Deadline,
        Template::Progress => progress(s, upload_accepted, started),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]
    #[test]
    fn random_events_never_move_while_faulted_reading_or_unsaved(
        events in proptest::collection::vec((template(), 0.0..20.0f64), 1..250),
        headless in any::<bool>(),
        joint_gate in any::<bool>(),
    ) {
        let mut cfg = SessionConfig::default();
        cfg.schedule.epochs = 2;
        if joint_gate {
            cfg.safety.arm = Some(Box::new(ArmModel::pa10()));
        }
        if headless {
            cfg.policy = Policy::headless();
        }
        let mut s = Session::new(cfg).unwrap();
        let mut now = 0.0;
        // an independent mirror of the bridge: ready only after READY, and no longer after
        // anything that takes it back
        let mut bridge_ready = false;
        let mut connected = false;
        let mut estop = false;
        let mut started: Vec<RequestId> = Vec::new();
        let mut accepted: Vec<RequestId> = Vec::new();
        for (t, dt) in events {
            now += dt;
            let in_flight = s.robot_request();
            let e = build(
                &t,
                &s,
                in_flight.is_some_and(|id| accepted.contains(&id)),
                in_flight.is_some_and(|id| started.contains(&id)),
            );
            if let Event::Robot(RobotEvent::Accepted { id }) = &e
                && Some(*id) == in_flight
            {
                accepted.push(*id);
            }
            match &e {
                // a (re)connection reports the bridge's mode afresh: an e-stop the operator
                // pressed meanwhile is the client's to send first on the new link (its latch,
                // `hardware/tests/bridge_client.rs`), and the bridge then reports it
                Event::Robot(RobotEvent::Connected { .. }) => {
                    connected = true;
                    bridge_ready = false;
                    estop = false;
                }
                Event::Robot(RobotEvent::Ready) => bridge_ready = connected && !estop,
                Event::Robot(RobotEvent::Fault { id, .. }) if id.is_none() || *id == in_flight => bridge_ready = false,
                Event::Robot(RobotEvent::EStopReleased) => {
                    bridge_ready = false;
                    estop = false;
                }
                Event::Operator(OperatorEvent::EStop) | Event::Robot(RobotEvent::EStop) => {
                    bridge_ready = false;
                    estop = true;
                }
                Event::Robot(RobotEvent::Disconnected { .. }) => {
                    bridge_ready = false;
                    connected = false;
                    estop = false;
                }
                Event::Robot(RobotEvent::Started { id }) if Some(*id) == in_flight => started.push(*id),
                _ => {}
            }
            // what handle will do with an operator event is what actions() says now
            let expect = match &e {
                Event::Operator(op) => Some(s.allows(op.action())),
                _ => None,
            };
            let valid_payload = match &e {
                Event::Operator(OperatorEvent::Answer { answer: pourlab::session::protocol::Answer::EnterReading { grams }, .. }) => grams.is_finite() && *grams >= 0.0,
                _ => true,
            };
            let listed = matches!(&e, Event::Operator(op) if s.actions().contains(&op.action()));
            let before = s.state();
            let r = s.handle(e.clone(), now);
            if let Some(allowed) = expect {
                prop_assert_eq!(listed, allowed);
                if allowed && valid_payload {
                    prop_assert!(r.is_ok(), "{:?} is listed in actions() but was refused: {:?}", e, r);
                }
                if !allowed {
                    prop_assert!(r.as_ref().is_err_and(|e| e.is_refusal()), "{:?} is not in actions() but was taken", e);
                }
            }
            // a DONE that ended the motion (the session moved on from it) is its own
            if let Event::Robot(RobotEvent::Done { id, .. }) = &e
                && before == State::Moving
                && matches!(s.state(), State::Settling | State::Reading)
            {
                prop_assert!(started.contains(id), "DONE {id} taken without STARTED");
            }
            let mut motion = false;
            while let Some(c) = s.poll_command() {
                if c.is_motion() {
                    motion = true;
                    prop_assert!(bridge_ready, "{c:?} although the bridge has not said READY, after {e:?}");
                }
                if let (Command::Scale(pourlab::session::protocol::ScaleCommand::Read { .. }), Event::Robot(RobotEvent::Done { id, .. })) = (&c, &e) {
                    prop_assert!(started.contains(id), "a reading after DONE {id} without STARTED");
                }
                if let Command::Robot(RobotCommand::Upload { trajectory, .. }) = &c {
                    let l = &s.config().safety;
                    prop_assert!(trajectory.samples().iter().all(|p| l.y_m.contains(p[1]) && l.z_m.contains(p[2]) && l.phi_rad.contains(p[3])));
                    // with the joint gate, the upload carries joints that reproduce its
                    // samples and keep the limits minus the margin
                    let checked = joints_checked(l.arm.as_deref(), trajectory);
                    prop_assert!(checked.is_ok(), "{:?}", checked);
                }
            }
            if motion {
                prop_assert!(s.fault().is_none(), "motion with an active fault after {e:?}");
                prop_assert!(s.scale_request().is_none(), "motion while a reading is pending after {e:?}");
                prop_assert!(!s.save_failed(), "motion after a failed save ({e:?})");
                prop_assert!(s.save_request().is_none(), "motion before the save was confirmed ({e:?})");
                prop_assert!(!matches!(s.state(), State::Faulted | State::Reading | State::Deciding | State::Finished | State::Aborted));
            }
            prop_assert!(s.schedule().weights().iter().flatten().all(|w| w.is_finite()));
        }
    }
}

/// The generator's `Progress` alone takes a session through all its trials (with and
/// without the joint gate): the random sessions above get as far as motion, so their
/// properties are tested where they matter (a generator that never reached motion once
/// made them pass without testing anything).
#[test]
fn progress_alone_runs_a_whole_session() {
    for joint_gate in [false, true] {
        let mut cfg = SessionConfig::default();
        cfg.schedule.epochs = 1;
        if joint_gate {
            cfg.safety.arm = Some(Box::new(ArmModel::pa10()));
        }
        let mut s = Session::new(cfg).unwrap();
        let (mut accepted, mut started, mut uploads, mut now) = (Vec::new(), Vec::new(), 0, 0.0);
        for _ in 0..5000 {
            now += 1.0;
            let in_flight = s.robot_request();
            let e = progress(
                &s,
                in_flight.is_some_and(|id| accepted.contains(&id)),
                in_flight.is_some_and(|id| started.contains(&id)),
            );
            match &e {
                Event::Robot(RobotEvent::Accepted { id }) => accepted.push(*id),
                Event::Robot(RobotEvent::Started { id }) => started.push(*id),
                _ => {}
            }
            let _ = s.handle(e, now);
            while let Some(c) = s.poll_command() {
                if let Command::Robot(RobotCommand::Upload { trajectory, .. }) = &c {
                    uploads += 1;
                    assert_eq!(joints_checked(s.config().safety.arm.as_deref(), trajectory), Ok(()));
                }
            }
            if s.state() == State::Finished {
                break;
            }
        }
        assert_eq!(s.state(), State::Finished, "joint gate {joint_gate}");
        assert!(uploads >= 8, "{uploads} uploads");
    }
}

/// Every action `actions()` lists is accepted, from every state a scripted session goes
/// through (and every other operator event is refused).
#[test]
fn listed_actions_are_accepted_along_a_whole_session() {
    use pourlab::session::sim::{Harness, headless_operator};
    let mut cfg = SessionConfig::default();
    cfg.schedule.epochs = 1;
    cfg.policy.auto_prepare = false;
    cfg.sim.robot_fault_trials = vec![2];
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    let mut checked = 0;
    for _ in 0..400 {
        for a in Action::ALL {
            let mut probe = h.session.clone();
            let ev = a.event(probe.prompt().map(|p| p.id), 120.0);
            let r = probe.handle(Event::Operator(ev), h.now_s);
            assert_eq!(r.is_ok(), h.session.allows(a), "{a:?} in {:?}: {r:?}", h.session.state());
            checked += 1;
        }
        if h.session.state() == State::Idle && !h.session.is_paused() {
            h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
        }
        if h.session.state() == State::Faulted {
            let p = h.session.prompt().unwrap().clone();
            h.feed(Event::Operator(p.answer(pourlab::session::protocol::Answer::RetryTrial))).unwrap();
        }
        if h.run(1) == 0 {
            break;
        }
    }
    assert!(checked > 1000);
    assert_eq!(h.session.state(), State::Finished);
}

/// A whole headless session on the simulated devices, with bridge reports injected at
/// random times (unsolicited faults, `READY`s, e-stops and resets, disconnects and
/// reconnects): every `TRAJ` and `START` is emitted while an independent mirror of the
/// bridge's reports says it last said `READY`.
mod injected {
    use super::*;
    use pourlab::session::protocol::OperatorEvent;
    use pourlab::session::sim::{Harness, Logged, headless_operator};

    fn report(k: u8) -> Vec<RobotEvent> {
        let pose = Pose::new(-0.18, 0.10, 0.0);
        match k {
            0 => {
                vec![RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: "FAULT - SERVO_ALARM".into() }]
            }
            1 => vec![RobotEvent::Ready],
            2 => vec![RobotEvent::EStop],
            3 => vec![RobotEvent::EStopReleased, RobotEvent::Connected { pose }, RobotEvent::Ready],
            4 => vec![RobotEvent::Disconnected { cause: LinkCause::Closed }],
            _ => vec![RobotEvent::Connected { pose }, RobotEvent::Ready],
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
        #[test]
        fn random_bridge_reports_never_move_an_unready_arm(
            injections in proptest::collection::vec((0.0..120.0f64, 0u8..6), 1..20),
            joint_gate in any::<bool>(),
        ) {
            let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
            cfg.schedule.epochs = 1;
            if joint_gate {
                cfg.safety.arm = Some(Box::new(ArmModel::pa10()));
            }
            cfg.sim.robot_fault_trials = vec![1, 3];
            let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
            for (at, k) in &injections {
                for (i, ev) in report(*k).into_iter().enumerate() {
                    h.devices.inject(*at + 0.01 * i as f64, Event::Robot(ev));
                }
            }
            h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
            h.run(20_000);
            let (mut ready, mut connected, mut estop) = (false, false, false);
            let mut in_flight: Option<RequestId> = None;
            let mut moves = 0;
            let mut uploads_with_joints = 0;
            for l in &h.log {
                match l {
                    Logged::Command(_, c) => {
                        if c.is_motion() {
                            moves += 1;
                            let what = match c {
                                Command::Robot(RobotCommand::Upload { id, motion, .. }) => format!("TRAJ {id} ({motion:?})"),
                                other => format!("{other:?}"),
                            };
                            prop_assert!(ready, "{what} while the bridge's last word was not READY");
                        }
                        if let Command::Robot(RobotCommand::Upload { trajectory, .. }) = c {
                            let checked = joints_checked(h.session.config().safety.arm.as_deref(), trajectory);
                            prop_assert!(checked.is_ok(), "{:?}", checked);
                            uploads_with_joints += usize::from(trajectory.joints().is_some());
                        }
                        if let Command::Robot(rc) = c {
                            in_flight = Some(match rc {
                                RobotCommand::Upload { id, .. }
                                | RobotCommand::Start { id, .. }
                                | RobotCommand::Stop { id }
                                | RobotCommand::Reset { id } => *id,
                                RobotCommand::EStop { .. } => continue,
                            });
                        }
                    }
                    Logged::Event(_, Event::Robot(ev), _) => match ev {
                        // a (re)connection reports the bridge's mode afresh (an e-stop it holds
                        // follows as `EStop`)
                        RobotEvent::Connected { .. } => { connected = true; ready = false; estop = false; }
                        RobotEvent::Ready => ready = connected && !estop,
                        RobotEvent::Fault { id, .. } if id.is_none() || *id == in_flight => ready = false,
                        RobotEvent::EStop => { ready = false; estop = true; }
                        RobotEvent::EStopReleased => { ready = false; estop = false; }
                        RobotEvent::Disconnected { .. } => { ready = false; connected = false; estop = false; }
                        _ => {}
                    },
                    Logged::Event(_, Event::Operator(OperatorEvent::EStop), _) => { ready = false; estop = true; }
                    _ => {}
                }
            }
            // not vacuous: a session left alone for its first trial moves
            if injections.iter().all(|(at, _)| *at > 20.0) {
                prop_assert!(moves > 0, "the session never moved: the test would prove nothing");
                prop_assert!(!joint_gate || uploads_with_joints > 0, "no upload carried a joint path");
            }
        }
    }
}
