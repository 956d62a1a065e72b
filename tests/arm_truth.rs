//! The arm moves only when the bridge last said it may, and a trial's reading is taken
//! only for a motion that was observed from `STARTED` to a plausible `DONE`. Each test
//! drives a session event by event, as a hostile bridge would, and checks the commands
//! it emits.

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::fault::FaultKind;
use pourlab::session::machine::{ArmState, Session, State};
use pourlab::session::protocol::{
    Command, Event, Motion, Notice, OperatorEvent, PromptKind, RefusedBy, RequestId, RobotCommand, RobotEvent,
    ScaleCommand, ScaleEvent, ShellEvent,
};
use pourlab::session::safety::Pose;

struct Script {
    s: Session,
    now_s: f64,
    sent: Vec<Command>,
    /// Confirm every save at once (off: the test confirms).
    confirm_saves: bool,
}

impl Script {
    fn new() -> Self {
        let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
        cfg.schedule.epochs = 1;
        Self { s: Session::new(cfg).unwrap(), now_s: 0.0, sent: Vec::new(), confirm_saves: true }
    }

    fn start_pose(&self) -> Pose {
        let p = self.s.config().schedule.task.start;
        Pose::new(p[0], p[1], p[2])
    }

    /// Feeds `ev` at `now_s + dt_s`; returns what the session commanded in response
    /// (saves are confirmed at once).
    fn feed(&mut self, dt_s: f64, ev: Event) -> Vec<Command> {
        self.now_s += dt_s;
        let _ = self.s.handle(ev, self.now_s);
        let mut out = Vec::new();
        while let Some(c) = self.s.poll_command() {
            if let Command::Notice(Notice::Save { id }) = &c
                && self.confirm_saves
            {
                let id = *id;
                out.push(c);
                let _ = self.s.handle(Event::Shell(ShellEvent::Saved { id }), self.now_s);
                continue;
            }
            out.push(c);
        }
        // a save confirmed above may have produced more
        while let Some(c) = self.s.poll_command() {
            out.push(c);
        }
        self.sent.extend(out.iter().cloned());
        out
    }

    fn robot(&mut self, dt_s: f64, ev: RobotEvent) -> Vec<Command> {
        self.feed(dt_s, Event::Robot(ev))
    }

    /// Runs deadlines until none is due before `until_s`.
    fn deadlines_until(&mut self, until_s: f64) -> Vec<Command> {
        let mut out = Vec::new();
        while let Some(at) = self.s.poll_deadline().filter(|at| *at <= until_s) {
            let dt = (at - self.now_s).max(0.0);
            out.extend(self.feed(dt, Event::Deadline));
        }
        out
    }

    /// Start, connect, ready, tare: returns the trial's upload id.
    fn run_to_upload(&mut self) -> RequestId {
        self.feed(0.0, Event::Operator(OperatorEvent::Start));
        let pose = self.start_pose();
        self.robot(0.1, RobotEvent::Connected { pose });
        let out = self.robot(0.1, RobotEvent::Ready);
        let tare = tare_id(&out).expect("a tare once the arm is ready at the start pose");
        let out = self.feed(0.5, Event::Scale(ScaleEvent::Tared { id: tare, tare_g: 150.0 }));
        upload_id(&out).expect("the upload after the tare")
    }

    /// Through `ACCEPTED`: returns the start id.
    fn run_to_start(&mut self) -> RequestId {
        let up = self.run_to_upload();
        let out = self.robot(0.05, RobotEvent::Accepted { id: up });
        start_id(&out).expect("START after ACCEPTED")
    }

    fn motions(&self) -> usize {
        self.sent.iter().filter(|c| c.is_motion()).count()
    }

    fn reads(&self) -> usize {
        self.sent.iter().filter(|c| matches!(c, Command::Scale(ScaleCommand::Read { .. }))).count()
    }

    fn fault_kind(&self) -> Option<FaultKind> {
        self.s.fault().map(|f| f.kind)
    }

    fn trial_end(&self) -> Pose {
        self.s.trajectory().unwrap().last_pose()
    }
}

fn tare_id(cmds: &[Command]) -> Option<RequestId> {
    cmds.iter().find_map(|c| if let Command::Scale(ScaleCommand::Tare { id }) = c { Some(*id) } else { None })
}

fn upload_id(cmds: &[Command]) -> Option<RequestId> {
    cmds.iter().find_map(|c| match c {
        Command::Robot(RobotCommand::Upload { id, motion: Motion::Trial(_), .. }) => Some(*id),
        _ => None,
    })
}

fn start_id(cmds: &[Command]) -> Option<RequestId> {
    cmds.iter().find_map(|c| if let Command::Robot(RobotCommand::Start { id, .. }) = c { Some(*id) } else { None })
}

fn stop_id(cmds: &[Command]) -> Option<RequestId> {
    cmds.iter().find_map(|c| if let Command::Robot(RobotCommand::Stop { id }) = c { Some(*id) } else { None })
}

#[test]
fn connected_is_not_ready_until_the_bridge_says_ready() {
    let mut t = Script::new();
    t.feed(0.0, Event::Operator(OperatorEvent::Start));
    let pose = t.start_pose();
    let out = t.robot(0.1, RobotEvent::Connected { pose });
    assert!(out.is_empty(), "nothing before READY: {out:?}");
    assert_eq!(t.s.arm(), ArmState::NotReady { pose: Some(pose) });
    assert_eq!(t.s.state(), State::WaitingForRobot);
    let out = t.robot(0.1, RobotEvent::Ready);
    assert!(tare_id(&out).is_some(), "{out:?}");
}

/// A servo alarm mid-motion that never clears: the headless policy retries, but the retry
/// waits for `READY`; after `arm_ready_s` a person decides. Nothing moves meanwhile.
#[test]
fn a_fault_that_never_clears_moves_nothing_and_then_asks_a_person() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let moved = t.motions();
    let out = t.robot(
        1.0,
        RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "SERVO_ALARM axis 2".into() },
    );
    let faulted_at = t.now_s;
    let stop = stop_id(&out).expect("the session stops the motion");
    assert!(matches!(t.s.arm(), ArmState::Faulted { kind: FaultKind::RobotFault, .. }), "{:?}", t.s.arm());
    let at = t.start_pose();
    let out = t.robot(0.05, RobotEvent::Stopped { id: stop, pose: at });
    assert!(!out.iter().any(Command::is_motion), "no motion to a faulted arm: {out:?}");
    assert_eq!(t.s.state(), State::WaitingForRobot);
    let out = t.deadlines_until(t.now_s + 1000.0);
    assert!(!out.iter().any(Command::is_motion));
    assert_eq!(t.motions(), moved, "not one TRAJ or START while the bridge holds its fault");
    assert_eq!(t.fault_kind(), Some(FaultKind::ArmNotReady));
    assert!(
        (t.now_s - faulted_at - t.s.config().timeouts.arm_ready_s).abs() < 1e-9,
        "waits arm_ready_s from the retry"
    );
    assert!(matches!(t.s.prompt().unwrap().kind, PromptKind::Fault { kind: FaultKind::ArmNotReady, .. }));
    let msg = &t.s.fault().unwrap().message;
    assert!(msg.contains("holds a fault") && msg.contains("robot fault"), "{msg}");
}

/// The same fault, cleared: the retry goes ahead on `READY`, not before.
#[test]
fn a_fault_that_clears_is_retried_on_ready() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let out =
        t.robot(1.0, RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "SERVO_ALARM".into() });
    let stop = stop_id(&out).unwrap();
    let at = t.start_pose();
    let out = t.robot(0.05, RobotEvent::Stopped { id: stop, pose: at });
    assert!(!out.iter().any(Command::is_motion));
    let out = t.robot(0.2, RobotEvent::Ready);
    assert!(tare_id(&out).is_some(), "the retried trial goes on once the bridge is ready: {out:?}");
    assert!(t.s.arm().may_move());
}

/// `FAULT -` between trials (after trial 1 is read, before its save is confirmed): the
/// operator's retry does not move the arm either; the next upload goes out only on `READY`.
#[test]
fn an_unsolicited_fault_between_trials_holds_the_next_upload_until_ready() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let end = t.trial_end();
    t.robot(5.0, RobotEvent::Done { id: start, pose: end });
    let out = t.deadlines_until(t.now_s + 2.0);
    let read = out
        .iter()
        .find_map(|c| if let Command::Scale(ScaleCommand::Read { id, .. }) = c { Some(*id) } else { None })
        .expect("a reading after the observed motion");
    t.confirm_saves = false;
    let out = t.feed(
        0.1,
        Event::Scale(ScaleEvent::Reading {
            id: read,
            grams: 120.0,
            stable: true,
            mode: pourlab::session::protocol::ReadMode::Stable,
        }),
    );
    let save = out
        .iter()
        .find_map(|c| if let Command::Notice(Notice::Save { id }) = c { Some(*id) } else { None })
        .expect("trial 1 is saved");
    assert_eq!(t.s.trials().len(), 1);
    let moved = t.motions();
    t.robot(0.05, RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: "FAULT - LIMIT_SWITCH".into() });
    t.feed(0.05, Event::Shell(ShellEvent::Saved { id: save }));
    t.confirm_saves = true;
    let p = t.s.prompt().cloned().expect("a fault between trials asks a person");
    let out = t.feed(0.5, Event::Operator(p.answer(pourlab::session::protocol::Answer::RetryTrial)));
    assert!(!out.iter().any(Command::is_motion), "no motion to a faulted arm after the retry: {out:?}");
    assert_eq!(t.motions(), moved);
    assert_eq!(t.s.state(), State::WaitingForRobot);
    let out = t.robot(0.5, RobotEvent::Ready);
    assert!(out.iter().any(Command::is_motion), "the move back goes out on READY: {out:?}");
}

/// `DONE` for the start in flight before `STARTED` (a bridge that guesses ids): a fault;
/// no reading; the later `ERR` to the `START` changes nothing.
#[test]
fn done_before_started_is_a_fault_and_no_trial() {
    let mut t = Script::new();
    let start = t.run_to_start();
    let end = t.trial_end();
    let out = t.robot(0.01, RobotEvent::Done { id: start, pose: end });
    assert!(stop_id(&out).is_some(), "the motion is stopped: {out:?}");
    assert_eq!(t.fault_kind(), Some(FaultKind::BadReport));
    assert!(t.s.fault().unwrap().message.contains("before STARTED"));
    t.robot(0.01, RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "NO_TRAJECTORY".into() });
    t.deadlines_until(t.now_s + 100.0);
    assert_eq!(t.reads(), 0, "no reading of a motion that was not observed");
    assert!(t.s.trials().is_empty());
    assert!(t.s.current().unwrap().faults.iter().any(|f| f.kind == FaultKind::BadReport));
}

#[test]
fn done_at_an_absurd_or_wrong_pose_is_a_fault_naming_the_distance() {
    for (pose, words) in [
        (Pose::new(1e308, -1e308, 1e308), "outside the workspace"),
        (Pose::new(f64::NAN, 0.0, 0.0), "not a number"),
        (Pose::new(-0.30, 0.0, 1.0), "from the trajectory's last sample"),
    ] {
        let mut t = Script::new();
        let start = t.run_to_start();
        t.robot(0.0, RobotEvent::Started { id: start });
        let wrong = if words.contains("last sample") {
            let e = t.trial_end();
            Pose::new(e.y_m + 0.05, e.z_m, e.phi_rad)
        } else {
            pose
        };
        t.robot(5.0, RobotEvent::Done { id: start, pose: wrong });
        assert_eq!(t.fault_kind(), Some(FaultKind::BadReport), "{words}");
        let msg = &t.s.fault().unwrap().message;
        assert!(msg.contains(words), "{msg}");
        if words.contains("last sample") {
            assert!(msg.contains("0.0500 m"), "the distance is named: {msg}");
        }
        t.deadlines_until(t.now_s + 100.0);
        assert_eq!(t.reads(), 0, "{words}: no reading");
    }
}

/// An `ERR` to the `START` in flight (the client makes it a fault with the start's id) is a
/// fault of that request, never an ignored event.
#[test]
fn err_for_the_start_in_flight_is_its_fault() {
    let mut t = Script::new();
    let start = t.run_to_start();
    let ignored = t.s.ignored().len();
    t.robot(
        0.01,
        RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "bridge: NO_TRAJECTORY".into() },
    );
    assert_eq!(t.s.ignored().len(), ignored, "the ERR is not an ignored reply");
    assert!(t.s.current().unwrap().faults.iter().any(|f| f.message.contains("NO_TRAJECTORY")));
    assert!(matches!(t.s.arm(), ArmState::Faulted { .. }), "{:?}", t.s.arm());
    // a DONE for that start arriving late is a stale reply, never a motion
    let end = t.trial_end();
    t.robot(5.0, RobotEvent::Done { id: start, pose: end });
    t.deadlines_until(t.now_s + 5.0);
    assert_eq!(t.reads(), 0);
    assert!(t.s.ignored().len() > ignored, "the late DONE is recorded as ignored");
}

/// A clean motion: STARTED, PROGRESS inside the workspace, DONE at the end → a reading.
#[test]
fn an_observed_motion_is_read() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let end = t.trial_end();
    t.robot(5.0, RobotEvent::Done { id: start, pose: end });
    assert!(t.s.fault().is_none());
    t.deadlines_until(t.now_s + 2.0);
    assert_eq!(t.reads(), 1);
}

/// A reset clears a held fault: the bridge's `RELEASED` leaves the arm not ready; its
/// `READY` makes it ready, but a reset never restarts motion: nothing moves until the
/// operator resumes.
#[test]
fn a_held_fault_can_be_reset_by_the_operator_and_only_resume_moves() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let out = t.robot(1.0, RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "x".into() });
    let stop = stop_id(&out).unwrap();
    let at = t.start_pose();
    t.robot(0.05, RobotEvent::Stopped { id: stop, pose: at });
    assert!(t.s.allows(pourlab::session::protocol::Action::ResetEStop));
    let out = t.feed(0.1, Event::Operator(OperatorEvent::ResetEStop));
    assert!(out.iter().any(|c| matches!(c, Command::Robot(RobotCommand::Reset { .. }))));
    t.robot(0.1, RobotEvent::EStopReleased);
    assert!(matches!(t.s.arm(), ArmState::NotReady { .. }));
    t.robot(0.1, RobotEvent::Connected { pose: at });
    let out = t.robot(0.1, RobotEvent::Ready);
    assert!(t.s.arm().may_move());
    assert!(out.iter().all(|c| !c.is_motion() && tare_id(std::slice::from_ref(c)).is_none()), "{out:?}");
    assert!(t.s.allows(pourlab::session::protocol::Action::Resume));
    let out = t.feed(0.5, Event::Operator(OperatorEvent::Resume));
    assert!(tare_id(&out).is_some(), "the operator's resume goes on: {out:?}");
}

/// A reset the bridge refuses (`ERR … STATE`: the fault had cleared already) ends the
/// reset: the session is not stuck waiting for a `RELEASED` that never comes.
#[test]
fn a_refused_reset_ends_the_reset_request() {
    let mut t = Script::new();
    let start = t.run_to_start();
    t.robot(0.0, RobotEvent::Started { id: start });
    let out = t.robot(1.0, RobotEvent::Fault { id: Some(start), kind: FaultKind::RobotFault, message: "x".into() });
    let stop = stop_id(&out).unwrap();
    let at = t.start_pose();
    t.robot(0.05, RobotEvent::Stopped { id: stop, pose: at });
    let out = t.feed(0.1, Event::Operator(OperatorEvent::ResetEStop));
    let reset = out
        .iter()
        .find_map(|c| if let Command::Robot(RobotCommand::Reset { id }) = c { Some(*id) } else { None })
        .unwrap();
    t.robot(
        0.05,
        RobotEvent::Fault {
            id: Some(reset),
            kind: FaultKind::RobotFault,
            message: "bridge refused RESET: STATE".into(),
        },
    );
    assert_eq!(t.s.robot_request(), None, "the reset is over");
    // the bridge is ready after all (the client's STATE says so); the operator asked for a
    // reset, so nothing moves until they resume
    let out = t.robot(0.1, RobotEvent::Ready);
    assert!(out.iter().all(|c| !c.is_motion() && tare_id(std::slice::from_ref(c)).is_none()), "{out:?}");
    let out = t.feed(0.1, Event::Operator(OperatorEvent::Resume));
    assert!(tare_id(&out).is_some(), "{out:?}");
}

/// The bridge's refusal of an upload is retried by the headless policy (the arm may have
/// been busy); the client's own refusal is not (the same trajectory would be refused
/// again): it is a `client refused` fault that waits for a person.
#[test]
fn a_client_refusal_waits_for_a_person_a_bridge_refusal_is_retried() {
    for (by, kind, retried) in
        [(RefusedBy::Bridge, FaultKind::UploadRefused, true), (RefusedBy::Client, FaultKind::ClientRefused, false)]
    {
        let mut t = Script::new();
        let up = t.run_to_upload();
        let out = t.robot(0.05, RobotEvent::Rejected { id: up, reason: "too fast".into(), by });
        let recorded = t.s.current().and_then(|c| c.faults.last()).map(|f| f.kind);
        assert_eq!(recorded, Some(kind), "{by:?}");
        let mut later = out;
        later.extend(t.deadlines_until(t.now_s + 5.0));
        later.extend(t.robot(0.1, RobotEvent::Ready));
        later.extend(t.deadlines_until(t.now_s + 5.0));
        let again =
            later.iter().any(|c| matches!(c, Command::Scale(ScaleCommand::Tare { .. }))) || upload_id(&later).is_some();
        assert_eq!(again, retried, "{by:?}: {later:?}");
        if !retried {
            assert_eq!(t.s.state(), State::Faulted);
            assert!(matches!(
                t.s.prompt().map(|p| &p.kind),
                Some(PromptKind::Fault { kind: FaultKind::ClientRefused, .. })
            ));
        }
    }
}
