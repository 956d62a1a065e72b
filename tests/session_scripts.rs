//! Whole sessions scripted as event sequences against simulated devices (headless): the
//! commands the session emits and the state it ends in.

use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::machine::{Command, Event, OperatorEvent, Prompt, RobotEvent, ScaleEvent, Session, State};
use pourlab::session::record::{DecidedBy, Decision, Flag, TrialStatus};
use pourlab::session::sim::{Harness, Logged, headless_operator};

fn short_config() -> SessionConfig {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    cfg.sim.false_zero_one_in = 0;
    cfg
}

fn headless(cfg: SessionConfig) -> Harness<'static> {
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h
}

fn commands(h: &Harness<'_>) -> Vec<Command> {
    h.log.iter().filter_map(|l| if let Logged::Command(_, c) = l { Some(c.clone()) } else { None }).collect()
}

#[test]
fn clean_session_runs_every_trial_and_saves_after_each() {
    let mut h = headless(short_config());
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let trials = h.session.trials();
    assert_eq!(trials.len(), 16, "2 epochs × (7 + 1)");
    assert!(trials.iter().all(|t| t.status == TrialStatus::Accepted));
    let cmds = commands(&h);
    let count = |f: &dyn Fn(&Command) -> bool| cmds.iter().filter(|c| f(c)).count();
    assert_eq!(count(&|c| matches!(c, Command::StartMotion { .. })), 16);
    assert_eq!(count(&|c| matches!(c, Command::Save)), 16);
    assert_eq!(count(&|c| matches!(c, Command::TareScale)), 16);
    assert_eq!(count(&|c| matches!(c, Command::LearnersUpdated { .. })), 2);
    assert!(matches!(cmds.last(), Some(Command::Finished)));
    // every command of a trial comes in order: tare, upload, start, read
    let order: Vec<&str> = cmds
        .iter()
        .filter_map(|c| match c {
            Command::TareScale => Some("tare"),
            Command::SendTrajectory { .. } => Some("upload"),
            Command::StartMotion { .. } => Some("start"),
            Command::RequestReading { .. } => Some("read"),
            _ => None,
        })
        .take(4)
        .collect();
    assert_eq!(order, ["tare", "upload", "start", "read"]);
    assert_eq!(h.saves.len(), 16);
    assert_eq!(h.session.snapshots().len(), 2);
}

fn interactive(
    cfg: SessionConfig,
    op: impl FnMut(&Prompt, &Session) -> Option<OperatorEvent> + 'static,
) -> Harness<'static> {
    let mut h = Harness::new(Session::new(cfg).unwrap(), Box::new(op));
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h
}

fn ask_policy() -> Policy {
    Policy {
        auto_accept: false,
        on_flagged: FlaggedPolicy::Ask,
        max_reading_retries: 2,
        auto_prepare: true,
        auto_retry_faults: 0,
    }
}

/// Every motion command comes after an accepted upload, never while faulted or reading.
fn assert_motion_only_after_upload(h: &Harness<'_>) {
    let mut last_event: Option<&Event> = None;
    for l in &h.log {
        match l {
            Logged::Event(_, e, _) => last_event = Some(e),
            Logged::Command(_, Command::StartMotion { .. }) => {
                assert_eq!(last_event, Some(&Event::Robot(RobotEvent::Accepted)), "motion without an accepted upload");
            }
            _ => {}
        }
    }
}

#[test]
fn false_zero_readings_are_flagged_retried_and_rejected_as_gaps() {
    let mut cfg = short_config();
    cfg.sim.false_zero_one_in = 1; // every reading is a false zero
    cfg.schedule.epochs = 1;
    let mut h = headless(cfg);
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    for t in h.session.trials() {
        assert_eq!(t.status, TrialStatus::Rejected, "trial {}", t.index);
        assert_eq!(t.readings.len(), 3, "first reading + 2 retries");
        assert!(t.readings.iter().all(|r| r.flags == vec![Flag::Zero] && r.grams == Some(0.0)));
        let d: Vec<&Decision> = t.decisions.iter().map(|d| &d.decision).collect();
        assert_eq!(d, [&Decision::Retry, &Decision::Retry, &Decision::Reject]);
        assert!(t.decisions.iter().all(|d| d.by == DecidedBy::Policy));
        assert_eq!(t.accepted_g, None);
    }
    // rejected trials are gaps for the learners
    assert!(h.session.schedule().history().iter().all(|r| r.cost.is_none()));
    assert_eq!(h.session.schedule().weights()[2], vec![0.0; 15]);
}

#[test]
fn operator_retries_a_reading_then_accepts() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.policy = ask_policy();
    let mut seen = std::collections::HashSet::new();
    let mut h = interactive(cfg, move |p, _| match p {
        Prompt::DecideReading { trial, .. } => {
            if seen.insert(*trial) {
                Some(OperatorEvent::RetryReading)
            } else {
                Some(OperatorEvent::AcceptReading)
            }
        }
        _ => None,
    });
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    for t in h.session.trials() {
        assert_eq!(t.readings.len(), 2);
        let d: Vec<&Decision> = t.decisions.iter().map(|d| &d.decision).collect();
        assert_eq!(d, [&Decision::Retry, &Decision::Accept]);
        assert!(t.decisions.iter().all(|d| d.by == DecidedBy::Operator));
        assert_eq!(t.accepted_g, t.readings[1].grams, "the second reading is the accepted one");
        assert_eq!(t.status, TrialStatus::Accepted);
    }
}

#[test]
fn manual_entry_is_recorded_and_learned_from() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |p, _| match p {
        Prompt::DecideReading { .. } => Some(OperatorEvent::EnterReading { grams: 150.0 }),
        _ => None,
    });
    h.run(100_000);
    let t = &h.session.trials()[0];
    assert_eq!(t.accepted_g, Some(150.0));
    assert_eq!(t.cost_g, Some(40.0), "spilled = fill 190 g − 150 g");
    assert_eq!(t.decisions.last().unwrap().decision, Decision::Manual { grams: 150.0 });
    assert_eq!(h.session.schedule().history()[0].cost, Some(40.0));
    // an invalid manual value is refused and nothing changes
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    h.run(100);
    assert_eq!(h.session.state(), State::Deciding);
    assert!(h.feed(Event::Operator(OperatorEvent::EnterReading { grams: f64::NAN })).is_err());
    assert!(h.feed(Event::Operator(OperatorEvent::EnterReading { grams: -3.0 })).is_err());
    assert_eq!(h.session.state(), State::Deciding);
}

#[test]
fn tilt_check_regenerates_and_records_every_attempt() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    // demanding: only some noise draws tilt enough at the end
    cfg.tilt.min_mean_rad = 2.40;
    cfg.tilt.max_attempts = 50;
    let mut h = headless(cfg);
    h.run(100_000);
    let attempts: usize = h.session.trials().iter().map(|t| t.tilt_attempts.len()).sum();
    assert!(attempts > h.session.trials().len(), "some trajectories were regenerated ({attempts} attempts)");
    for t in h.session.trials() {
        let last = t.tilt_attempts.last().unwrap();
        if t.status == TrialStatus::Accepted {
            assert!(last.passed && last.tail_mean_rad >= 2.40);
            assert!(t.tilt_attempts[..t.tilt_attempts.len() - 1].iter().all(|a| !a.passed));
        }
    }
    // impossible: 3 rad is above the robot's 7π/9 limit, nothing may move
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.tilt.min_mean_rad = 3.0;
    cfg.tilt.max_attempts = 4;
    let mut h = headless(cfg);
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    assert!(h.session.trials().iter().all(|t| t.status == TrialStatus::Skipped && t.tilt_attempts.len() == 4));
    let cmds = commands(&h);
    assert!(!cmds.iter().any(|c| matches!(c, Command::SendTrajectory { .. } | Command::StartMotion { .. })));
    assert_eq!(cmds.iter().filter(|c| matches!(c, Command::Prompt(Prompt::TiltGivenUp { .. }))).count(), 8);
}

#[test]
fn robot_fault_mid_trial_stops_and_waits_for_the_operator_then_retries() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.sim.robot_fault_trials = vec![3];
    cfg.policy.auto_retry_faults = 0;
    let mut h = interactive(cfg, |_, _| None);
    h.run(100_000);
    assert_eq!(h.session.state(), State::Faulted);
    assert_eq!(h.session.trials().len(), 3, "trials 0–2 are done, 3 is faulted");
    let cur = h.session.current().unwrap();
    assert_eq!(cur.index, 3);
    assert_eq!(cur.faults.len(), 1);
    assert_eq!(cur.faults[0].kind, "robot fault");
    let cmds = commands(&h);
    let fault_at = cmds.iter().rposition(|c| matches!(c, Command::Prompt(Prompt::Fault { .. }))).unwrap();
    assert!(matches!(cmds[fault_at - 1], Command::StopMotion), "the arm is stopped before the operator is told");
    // nothing moves until the operator decides
    let before = commands(&h).len();
    h.run(100);
    assert_eq!(commands(&h).len(), before);
    assert!(h.feed(Event::Robot(RobotEvent::Accepted)).is_err(), "a stray upload ack cannot start motion");
    h.feed(Event::Operator(OperatorEvent::RetryTrial)).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let t3 = &h.session.trials()[3];
    assert_eq!(t3.status, TrialStatus::Accepted);
    assert_eq!(t3.faults.len(), 1, "the fault stays in the record");
    assert!(t3.decisions.iter().any(|d| d.decision == Decision::RetryTrial && d.by == DecidedBy::Operator));
    assert_motion_only_after_upload(&h);
}

#[test]
fn e_stop_and_disconnect_are_faults_too() {
    for ev in [RobotEvent::EStop, RobotEvent::Disconnected] {
        let mut cfg = short_config();
        cfg.policy.auto_retry_faults = 0;
        let mut h = interactive(cfg, |_, _| None);
        // run until the robot is moving
        while h.session.state() != State::Moving {
            assert!(h.run(1) > 0);
        }
        h.feed(Event::Robot(ev.clone())).unwrap();
        assert_eq!(h.session.state(), State::Faulted);
        let cmds = commands(&h);
        assert!(cmds.iter().any(|c| matches!(c, Command::StopMotion)));
        assert!(h.session.current().unwrap().faults.len() == 1);
        // skip the trial instead of retrying: it is a gap, the session goes on
        h.feed(Event::Operator(OperatorEvent::SkipTrial)).unwrap();
        assert_eq!(h.session.trials()[0].status, TrialStatus::Skipped);
        assert_ne!(h.session.state(), State::Faulted);
    }
}

#[test]
fn scale_timeout_is_recorded_and_the_reading_retried() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.sim.scale_timeout_trials = vec![2];
    let mut h = headless(cfg);
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let t = &h.session.trials()[2];
    assert_eq!(t.readings.len(), 2);
    assert_eq!(t.readings[0].grams, None);
    assert!(t.readings[0].error.as_deref().unwrap().contains("deadline"));
    assert_eq!(t.status, TrialStatus::Accepted);
    assert_eq!(t.decisions[0].decision, Decision::Retry);
}

#[test]
fn pause_holds_before_the_next_trial_and_resume_continues() {
    let mut h = interactive(short_config(), |p, _| match p {
        Prompt::DecideReading { .. } => Some(OperatorEvent::AcceptReading),
        _ => None,
    });
    while h.session.state() != State::Moving {
        assert!(h.run(1) > 0);
    }
    h.feed(Event::Operator(OperatorEvent::Pause)).unwrap();
    h.run(100_000);
    assert_eq!(h.session.trials().len(), 1, "the running trial finished");
    assert_eq!(h.session.state(), State::Idle);
    assert!(matches!(
        commands(&h).iter().rev().find(|c| matches!(c, Command::Prompt(_))),
        Some(Command::Prompt(Prompt::Paused))
    ));
    let motions = commands(&h).iter().filter(|c| matches!(c, Command::StartMotion { .. })).count();
    h.run(100);
    assert_eq!(commands(&h).iter().filter(|c| matches!(c, Command::StartMotion { .. })).count(), motions);
    h.feed(Event::Operator(OperatorEvent::Resume)).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    assert_eq!(h.session.trials().len(), 16);
}

#[test]
fn abort_stops_motion_saves_and_keeps_the_interrupted_trial() {
    let mut h = headless(short_config());
    while h.session.trials().len() < 2 || h.session.state() != State::Moving {
        assert!(h.run(1) > 0);
    }
    h.feed(Event::Operator(OperatorEvent::Abort)).unwrap();
    assert_eq!(h.session.state(), State::Finished);
    let cmds = commands(&h);
    let n = cmds.len();
    assert!(matches!(cmds[n - 3..], [Command::StopMotion, Command::Save, Command::Finished]), "{:?}", &cmds[n - 3..]);
    assert_eq!(h.session.trials().len(), 2);
    assert_eq!(h.session.interrupted().len(), 1);
    assert_eq!(h.session.interrupted()[0].index, 2);
    assert!(h.feed(Event::Operator(OperatorEvent::Start)).is_err(), "a finished session ignores events");
}

#[test]
fn out_of_place_events_change_nothing() {
    let mut h = interactive(short_config(), |_, _| None);
    while h.session.state() != State::Taring {
        assert!(h.run(1) > 0);
    }
    for e in [
        Event::Robot(RobotEvent::Accepted),
        Event::Robot(RobotEvent::Done),
        Event::Scale(ScaleEvent::Reading { grams: 100.0, stable: true }),
        Event::Operator(OperatorEvent::AcceptReading),
        Event::Operator(OperatorEvent::RetryTrial),
        Event::Operator(OperatorEvent::BottleRefilled),
        Event::Deadline,
    ] {
        let before = commands(&h).len();
        assert!(h.feed(e.clone()).is_err(), "{e:?} accepted while taring");
        assert_eq!(h.session.state(), State::Taring, "{e:?} changed the state");
        assert_eq!(commands(&h).len(), before, "{e:?} produced commands");
    }
}

#[test]
fn scale_error_asks_the_operator_and_a_missing_reading_cannot_be_accepted() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    while h.session.state() != State::Reading {
        assert!(h.run(1) > 0);
    }
    // the device's answer is replaced by an error
    h.devices = pourlab::session::sim::SimDevices::new(h.session.config());
    h.feed(Event::Scale(ScaleEvent::Error { message: "EL".into() })).unwrap();
    assert_eq!(h.session.state(), State::Deciding);
    let prompt = commands(&h).into_iter().rev().find_map(|c| if let Command::Prompt(p) = c { Some(p) } else { None });
    assert!(matches!(prompt, Some(Prompt::DecideReading { grams: None, .. })), "{prompt:?}");
    assert!(h.feed(Event::Operator(OperatorEvent::AcceptReading)).is_err(), "nothing to accept");
    let cur = h.session.current().unwrap();
    assert_eq!(cur.readings.len(), 1);
    assert!(cur.readings[0].error.as_deref().unwrap().contains("EL"));
    h.feed(Event::Operator(OperatorEvent::RetryReading)).unwrap();
    assert_eq!(h.session.state(), State::Reading);
    assert!(matches!(commands(&h).last(), Some(Command::RequestReading { .. })));
}
