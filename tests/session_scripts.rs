//! Whole sessions scripted as event sequences against simulated devices (headless): the
//! commands the session emits and the state it ends in.

use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::fault::{FaultKind, LinkCause};
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{
    Action, Answer, Command, Event, Motion, Notice, OperatorEvent, Prompt, PromptKind, RobotCommand, RobotEvent,
    ScaleCommand, ScaleEvent, ShellEvent,
};
use pourlab::session::record::{DecidedBy, Decision, Flag, ReadingSource, TrialStatus};
use pourlab::session::safety::Pose;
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

fn interactive(
    cfg: SessionConfig,
    op: impl FnMut(&Prompt, &Session) -> Option<OperatorEvent> + 'static,
) -> Harness<'static> {
    let mut h = Harness::new(Session::new(cfg).unwrap(), Box::new(op));
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h
}

fn commands(h: &Harness<'_>) -> Vec<Command> {
    h.log.iter().filter_map(|l| if let Logged::Command(_, c) = l { Some(c.clone()) } else { None }).collect()
}

fn last_prompt(h: &Harness<'_>) -> Option<Prompt> {
    h.session.prompt().cloned()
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

fn trial_uploads(cmds: &[Command]) -> usize {
    cmds.iter().filter(|c| matches!(c, Command::Robot(RobotCommand::Upload { motion: Motion::Trial(_), .. }))).count()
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
    assert_eq!(count(&|c| matches!(c, Command::Robot(RobotCommand::Start { motion: Motion::Trial(_), .. }))), 16);
    assert_eq!(count(&|c| matches!(c, Command::Notice(Notice::Save { .. }))), 17, "one before the first motion");
    assert_eq!(count(&|c| matches!(c, Command::Scale(ScaleCommand::Tare { .. }))), 16);
    assert_eq!(count(&|c| matches!(c, Command::Notice(Notice::LearnersUpdated { .. }))), 2);
    assert!(matches!(cmds.last(), Some(Command::Notice(Notice::Finished))));
    // the first trial starts where the arm is; every later one after a move back
    assert_eq!(count(&|c| matches!(c, Command::Robot(RobotCommand::Upload { motion: Motion::Return, .. }))), 15);
    // every command of a trial comes in order: save, tare, upload, start, read
    let order: Vec<&str> = cmds
        .iter()
        .filter_map(|c| match c {
            Command::Notice(Notice::Save { .. }) => Some("save"),
            Command::Scale(ScaleCommand::Tare { .. }) => Some("tare"),
            Command::Robot(RobotCommand::Upload { .. }) => Some("upload"),
            Command::Robot(RobotCommand::Start { .. }) => Some("start"),
            Command::Scale(ScaleCommand::Read { .. }) => Some("read"),
            _ => None,
        })
        .take(6)
        .collect();
    assert_eq!(order, ["save", "tare", "upload", "start", "read", "save"]);
    assert_eq!(h.saves.len(), 17);
    assert_eq!(h.session.snapshots().len(), 2);
    assert!(h.session.ignored().is_empty(), "{:?}", h.session.ignored());
}

/// Every motion command is matched: each `Start` follows the `Accepted` of its upload.
fn assert_motion_only_after_upload(h: &Harness<'_>) {
    let mut last_event: Option<&Event> = None;
    for l in &h.log {
        match l {
            Logged::Event(_, e, true) => last_event = Some(e),
            Logged::Command(_, Command::Robot(RobotCommand::Start { .. })) => {
                assert!(
                    matches!(last_event, Some(Event::Robot(RobotEvent::Accepted { .. }))),
                    "motion without an accepted upload: {last_event:?}"
                );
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
    assert!(h.session.schedule().history().iter().all(|r| r.cost.is_none()));
    assert_eq!(h.session.schedule().weights()[2], vec![0.0; 15]);
}

#[test]
fn operator_retries_a_reading_then_accepts() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.policy = ask_policy();
    let mut seen = std::collections::HashSet::new();
    let mut h = interactive(cfg, move |p, _| match &p.kind {
        PromptKind::DecideReading { trial, .. } => {
            Some(p.answer(if seen.insert(*trial) { Answer::RetryReading } else { Answer::AcceptReading }))
        }
        _ => None,
    });
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    for t in h.session.trials() {
        assert_eq!(t.readings.len(), 2);
        let d: Vec<&Decision> = t.decisions.iter().map(|d| &d.decision).collect();
        assert_eq!(d, [&Decision::Retry, &Decision::Accept]);
        assert!(t.decisions.iter().all(|d| d.by == DecidedBy::Operator && d.prompted_at_s.is_some()));
        assert_eq!(t.accepted_g, t.readings[1].grams, "the second reading is the accepted one");
        assert_eq!(t.status, TrialStatus::Accepted);
    }
}

#[test]
fn manual_entry_is_recorded_and_learned_from() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    cfg.policy = ask_policy();
    cfg.sim.false_zero_one_in = 1; // the scale lies: the operator types what the glass holds
    let mut h = interactive(cfg, |p, _| match &p.kind {
        PromptKind::DecideReading { .. } => Some(p.answer(Answer::EnterReading { grams: 150.0 })),
        _ => None,
    });
    h.run(100_000);
    let t = &h.session.trials()[0];
    assert_eq!(t.accepted_g, Some(150.0));
    assert_eq!(t.cost_g, Some(40.0), "spilled = fill 190 g − 150 g");
    assert_eq!(t.decisions.last().unwrap().decision, Decision::Manual { grams: 150.0 });
    assert_eq!(t.readings.last().unwrap().source, ReadingSource::Manual);
    assert_eq!(h.session.schedule().history()[0].cost, Some(40.0));
    // an invalid manual value is refused and nothing changes
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    h.run(100);
    assert_eq!(h.session.state(), State::Deciding);
    let p = last_prompt(&h).unwrap();
    for bad in [f64::NAN, -3.0, f64::INFINITY] {
        let e = h.feed(Event::Operator(p.answer(Answer::EnterReading { grams: bad }))).unwrap_err();
        assert!(e.is_refusal(), "{e}");
    }
    assert_eq!(h.session.state(), State::Deciding);
    assert_eq!(h.session.prompt(), Some(&p), "the prompt is still in force");
}

/// A typed 500 g with a 190 g fill is flagged like a device reading would be and needs a
/// second confirmation before it is learned from.
#[test]
fn a_typed_500_g_is_flagged_and_needs_confirmation() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    cfg.sim.false_zero_one_in = 1; // every device reading is a (flagged) false zero
    let mut h = interactive(cfg, |_, _| None);
    h.run(100);
    assert_eq!(h.session.state(), State::Deciding);
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::EnterReading { grams: 500.0 }))).unwrap();
    assert_eq!(h.session.state(), State::Confirming);
    let confirm = last_prompt(&h).unwrap();
    assert_ne!(confirm.id, p.id);
    let PromptKind::ConfirmReading { grams, flags, .. } = &confirm.kind else { panic!("{confirm:?}") };
    assert_eq!(*grams, 500.0);
    assert!(flags.contains(&Flag::AboveFill), "{flags:?}");
    assert!(h.session.trials().is_empty(), "nothing learned yet");
    assert!(h.session.schedule().history().is_empty());
    assert!(!h.session.actions().contains(&Action::AcceptReading));
    assert!(h.session.actions().contains(&Action::ConfirmReading));
    // the old prompt no longer answers
    assert!(h.feed(Event::Operator(p.answer(Answer::AcceptReading))).unwrap_err().is_refusal());
    // a second, valid value goes straight in
    h.feed(Event::Operator(confirm.answer(Answer::EnterReading { grams: 160.0 }))).unwrap();
    let t = &h.session.trials()[0];
    assert_eq!(t.accepted_g, Some(160.0));
    let d: Vec<&Decision> = t.decisions.iter().map(|d| &d.decision).collect();
    assert_eq!(d, [&Decision::Entered { grams: 500.0 }, &Decision::Manual { grams: 160.0 }]);
    // and a flagged value the operator confirms is learned from, with both steps recorded
    h.run(100);
    assert_eq!(h.session.state(), State::Deciding);
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::EnterReading { grams: 500.0 }))).unwrap();
    let c = last_prompt(&h).unwrap();
    h.feed(Event::Operator(c.answer(Answer::ConfirmReading))).unwrap();
    let t = &h.session.trials()[1];
    assert_eq!(t.accepted_g, Some(500.0));
    assert_eq!(t.decisions.last().unwrap().decision, Decision::Manual { grams: 500.0 });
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
            assert!(last.runs() && last.tail_mean_rad >= 2.40);
            assert!(t.tilt_attempts[..t.tilt_attempts.len() - 1].iter().all(|a| !a.runs()));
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
    assert!(!cmds.iter().any(Command::is_motion));
    assert_eq!(cmds.iter().filter(|c| matches!(c, Command::Notice(Notice::TrialGivenUp(_)))).count(), 8);
}

/// The safety gate refuses a trajectory that leaves the workspace box: it is recorded with
/// its reasons and regenerated like a tilt-check failure; nothing outside reaches a device.
#[test]
fn gate_refusals_are_recorded_and_regenerated() {
    let mut cfg = short_config();
    cfg.schedule.epochs = 1;
    // a box the under-damped z motion overshoots now and then
    cfg.safety.z_m.min = -0.16;
    cfg.tilt.max_attempts = 30;
    let mut h = headless(cfg.clone());
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let refused: Vec<_> =
        h.session.trials().iter().flat_map(|t| &t.tilt_attempts).filter_map(|a| a.refused.as_ref()).collect();
    assert!(refused.iter().any(|r| r.to_string().contains("z out of workspace")), "{refused:?}");
    for c in commands(&h) {
        if let Command::Robot(RobotCommand::Upload { trajectory, .. }) = c {
            assert!(trajectory.samples().iter().all(|s| s[2] >= -0.16 && s[2] <= cfg.safety.z_m.max));
        }
    }
}

#[test]
fn robot_fault_mid_trial_stops_waits_for_the_operator_then_returns_and_retries() {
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
    assert_eq!(cur.faults[0].kind, FaultKind::RobotFault);
    let cmds = commands(&h);
    let stop_at = cmds.iter().rposition(|c| matches!(c, Command::Robot(RobotCommand::Stop { .. }))).unwrap();
    let prompt_at = cmds.iter().rposition(|c| matches!(c, Command::Operator(_))).unwrap();
    assert!(stop_at < prompt_at, "the arm is stopped before the operator is told");
    // the arm stopped half-way along the trajectory, far from its start
    let stopped = h.session.arm().pose().unwrap();
    let start = h.session.trajectory().unwrap().first_pose();
    assert!((stopped.phi_rad - start.phi_rad).abs() > 0.5, "{stopped:?} vs {start:?}");
    // nothing moves until the operator decides
    let before = commands(&h).len();
    h.run(100);
    assert_eq!(commands(&h).len(), before);
    let p = last_prompt(&h).unwrap();
    assert!(matches!(p.kind, PromptKind::Fault { kind: FaultKind::RobotFault, .. }));
    h.feed(Event::Operator(p.answer(Answer::RetryTrial))).unwrap();
    // first the way back, from where the arm stopped, then the trial from the start pose
    let after: Vec<Command> = commands(&h)[before..].to_vec();
    let Some(Command::Robot(RobotCommand::Upload { motion: Motion::Return, trajectory, .. })) =
        after.iter().find(|c| matches!(c, Command::Robot(RobotCommand::Upload { .. })))
    else {
        panic!("no move back: {after:?}")
    };
    assert_eq!(trajectory.first_pose(), stopped);
    assert_eq!(trajectory.last_pose(), start);
    assert!(trial_uploads(&after) == 0, "the trial waits for the move back");
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let t3 = &h.session.trials()[3];
    assert_eq!(t3.status, TrialStatus::Accepted);
    assert_eq!(t3.faults.len(), 1, "the fault stays in the record");
    assert!(t3.decisions.iter().any(|d| d.decision == Decision::RetryTrial && d.by == DecidedBy::Operator));
    assert_motion_only_after_upload(&h);
}

/// E-stops and disconnects are never retried by the headless policy, whatever
/// `auto_retry_faults` says; a servo fault is.
#[test]
fn e_stop_and_disconnect_are_never_retried_without_the_operator() {
    for ev in [RobotEvent::EStop, RobotEvent::Disconnected { cause: LinkCause::Closed }] {
        let mut cfg = short_config();
        cfg.policy.auto_retry_faults = 5;
        let mut h = headless(cfg);
        assert!(h.run_until(|s| s.state() == State::Moving));
        let moved = trial_uploads(&commands(&h));
        h.feed(Event::Robot(ev.clone())).unwrap();
        assert_eq!(h.session.state(), State::Faulted, "{ev:?}");
        h.run(100_000);
        assert_eq!(h.session.state(), State::Faulted, "{ev:?}: still waiting for a person");
        assert_eq!(trial_uploads(&commands(&h)), moved, "{ev:?}: nothing moved again");
        assert!(h.session.current().unwrap().decisions.iter().all(|d| d.by != DecidedBy::Policy));
        let p = last_prompt(&h).unwrap();
        let kind = if ev == RobotEvent::EStop { FaultKind::EStop } else { FaultKind::RobotDisconnected };
        assert!(matches!(p.kind, PromptKind::Fault { kind: k, .. } if k == kind), "{p:?}");
        if kind == FaultKind::RobotDisconnected {
            // the loss's cause is typed in the record and in words on the prompt
            let f = h.session.current().unwrap().faults.last().unwrap();
            assert_eq!(f.cause, Some(LinkCause::Closed));
            let PromptKind::Fault { message, .. } = &p.kind else { unreachable!() };
            assert!(message.contains("closed by the device"), "{message}");
        }
        // skipping the trial makes it a gap; the session waits for the arm, then (after
        // `arm_ready_s`) asks a person again
        h.feed(Event::Operator(p.answer(Answer::SkipTrial))).unwrap();
        assert_eq!(h.session.trials()[0].status, TrialStatus::Skipped);
        assert!(h.run_until(|s| s.state() == State::WaitingForRobot), "{ev:?}");
        let waiting_since = h.session.now_s();
        h.run(100_000);
        assert_eq!(h.session.state(), State::Faulted, "{ev:?}");
        assert!(matches!(last_prompt(&h).unwrap().kind, PromptKind::Fault { kind: FaultKind::ArmNotReady, .. }));
        let waited = h.session.now_s() - waiting_since;
        assert!((waited - h.session.config().timeouts.arm_ready_s).abs() < 1e-9, "{ev:?}: waited {waited} s");
        assert_eq!(trial_uploads(&commands(&h)), moved, "{ev:?}: nothing moved again");
    }
    // a servo fault of the same session is retried by the policy
    let mut cfg = short_config();
    cfg.policy.auto_retry_faults = 1;
    cfg.sim.robot_fault_trials = vec![0];
    let mut h = headless(cfg);
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    let t0 = &h.session.trials()[0];
    assert_eq!(t0.faults[0].kind, FaultKind::RobotFault);
    assert!(t0.decisions.iter().any(|d| d.decision == Decision::RetryTrial && d.by == DecidedBy::Policy));
}

#[test]
fn e_stop_holds_until_released_and_reset() {
    let mut cfg = short_config();
    cfg.policy.auto_retry_faults = 5;
    let mut h = headless(cfg);
    assert!(h.run_until(|s| s.state() == State::Moving));
    h.feed(Event::Operator(OperatorEvent::EStop)).unwrap();
    assert!(matches!(commands(&h).last(), Some(Command::Operator(_))));
    assert!(commands(&h).iter().any(|c| matches!(c, Command::Robot(RobotCommand::EStop { .. }))));
    h.run(100);
    assert!(!h.session.actions().contains(&Action::RetryTrial), "no retry while the e-stop is active");
    assert!(h.session.actions().contains(&Action::ResetEStop));
    h.feed(Event::Operator(OperatorEvent::ResetEStop)).unwrap();
    h.run(20);
    assert!(h.session.arm().may_move(), "{:?}", h.session.arm());
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::RetryTrial))).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
}

#[test]
fn operator_stop_stops_the_trial_and_keeps_the_session() {
    let mut cfg = short_config();
    cfg.policy.auto_retry_faults = 5;
    let mut h = headless(cfg);
    assert!(h.run_until(|s| s.state() == State::Moving));
    assert!(h.session.actions().contains(&Action::Stop));
    h.feed(Event::Operator(OperatorEvent::Stop)).unwrap();
    assert_eq!(h.session.state(), State::Faulted);
    h.run(100);
    assert_eq!(h.session.state(), State::Faulted, "an operator's stop is not retried by the policy");
    assert!(!h.session.is_aborted());
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::RetryTrial))).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    assert_eq!(h.session.trials()[0].faults[0].kind, FaultKind::OperatorStop);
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

/// A reply that arrives after its request timed out belongs to nobody: it is recorded and
/// does not answer the retry.
#[test]
fn a_late_reply_after_a_timeout_is_ignored_by_id() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    cfg.sim.scale_timeout_trials = vec![0];
    let mut h = interactive(cfg, |_, _| None);
    assert!(h.run_until(|s| s.state() == State::Reading));
    let first = h.session.scale_request().unwrap();
    assert!(h.run_until(|s| s.state() == State::Deciding), "the deadline passed");
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::RetryReading))).unwrap();
    let second = h.session.scale_request().unwrap();
    assert_ne!(first, second);
    // the first request's reply turns up now, before the second's
    let late = Event::Scale(ScaleEvent::Reading {
        id: first,
        grams: 0.0,
        stable: true,
        mode: pourlab::session::protocol::ReadMode::Stable,
    });
    let e = h.feed(late.clone()).unwrap_err();
    assert!(e.is_refusal() && e.to_string().contains("not the request in flight"), "{e}");
    assert_eq!(h.session.state(), State::Reading, "still waiting for the second reading");
    assert_eq!(h.session.ignored().last().unwrap().event, late);
    assert!(h.run_until(|s| s.state() == State::Deciding));
    let r = h.session.current().unwrap().readings.last().unwrap().clone();
    assert!(r.grams.unwrap() > 50.0, "the answer is the second request's reading, not the late zero: {r:?}");
    // a late `Done` of a stopped motion cannot complete anything either
    let mut cfg = short_config();
    cfg.policy.auto_retry_faults = 1;
    cfg.sim.robot_fault_trials = vec![0];
    let mut h = headless(cfg);
    let mut done_ids = Vec::new();
    assert!(h.run_until(|s| s.current().is_some_and(|c| !c.faults.is_empty()) && s.state() == State::Moving));
    for l in &h.log {
        if let Logged::Command(_, Command::Robot(RobotCommand::Start { id, motion: Motion::Trial(0) })) = l {
            done_ids.push(*id);
        }
    }
    assert_eq!(done_ids.len(), 2, "the faulted start and the retry");
    let stale = Event::Robot(RobotEvent::Done { id: done_ids[0], pose: Pose::new(-0.2, 0.0, 2.0) });
    assert!(h.feed(stale).unwrap_err().is_refusal());
    assert_eq!(h.session.state(), State::Moving, "the retry is still running");
}

/// An answer names its prompt: a stale "accept" cannot land on a newer reading.
#[test]
fn a_stale_operator_answer_is_ignored() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    assert!(h.run_until(|s| s.state() == State::Deciding));
    let first = last_prompt(&h).unwrap();
    h.feed(Event::Operator(first.answer(Answer::RetryReading))).unwrap();
    assert!(h.run_until(|s| s.state() == State::Deciding));
    let second = last_prompt(&h).unwrap();
    assert_ne!(first.id, second.id);
    let stale = Event::Operator(first.answer(Answer::AcceptReading));
    let e = h.feed(stale.clone()).unwrap_err();
    assert!(e.is_refusal() && e.to_string().contains("in force"), "{e}");
    assert_eq!(h.session.state(), State::Deciding);
    assert!(h.session.trials().is_empty(), "nothing was accepted");
    assert_eq!(h.session.ignored().last().unwrap().event, stale);
    h.feed(Event::Operator(second.answer(Answer::AcceptReading))).unwrap();
    assert_eq!(h.session.trials().len(), 1);
}

/// After the motion is done the session waits the settle delay before it reads.
#[test]
fn the_settle_delay_is_waited_before_the_reading() {
    let mut cfg = short_config();
    cfg.scale.settle_s = 2.5;
    let mut h = headless(cfg);
    h.run(100_000);
    let mut done_at = None;
    let mut gaps = Vec::new();
    for l in &h.log {
        match l {
            Logged::Event(t, Event::Robot(RobotEvent::Done { .. }), true) => done_at = Some(*t),
            Logged::Command(t, Command::Scale(ScaleCommand::Read { .. })) => {
                if let Some(d) = done_at.take() {
                    gaps.push(t - d);
                }
            }
            _ => {}
        }
    }
    assert!(gaps.len() >= 16, "{gaps:?}"); // returns end with Done too, but no reading follows them
    for g in &gaps {
        assert!((g - 2.5).abs() < 1e-9, "read {g} s after the motion ended");
    }
}

/// A failed save stops before the next motion; nothing moves until a save succeeds or
/// the operator decides.
#[test]
fn a_failed_save_stops_before_the_next_motion() {
    let mut cfg = short_config();
    cfg.policy.auto_retry_faults = 5;
    let fail = std::rc::Rc::new(std::cell::Cell::new(false));
    let f = fail.clone();
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.save_hook = Some(Box::new(move |_| if f.get() { Err("disk full".into()) } else { Ok(()) }));
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    assert!(h.run_until(|s| s.trials().len() == 2 && s.state() == State::Moving));
    fail.set(true);
    let moved = commands(&h).iter().filter(|c| c.is_motion()).count();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Faulted);
    assert!(h.session.save_failed());
    assert_eq!(h.session.trials().len(), 3, "the trial that was running finished");
    assert_eq!(commands(&h).iter().filter(|c| c.is_motion()).count(), moved, "no motion after the failed save");
    let p = last_prompt(&h).unwrap();
    assert!(
        matches!(&p.kind, PromptKind::Fault { kind: FaultKind::SaveFailed, message, .. } if message == "disk full")
    );
    assert_eq!(
        h.session.actions(),
        [Action::Pause, Action::Abort, Action::EStop, Action::RetrySave, Action::ContinueUnsaved]
    );
    // retrying while the disk is still full fails again; once it is fixed the session goes on
    h.feed(Event::Operator(p.answer(Answer::RetrySave))).unwrap();
    h.run(1000);
    assert_eq!(h.session.state(), State::Faulted);
    fail.set(false);
    let p = last_prompt(&h).unwrap();
    h.feed(Event::Operator(p.answer(Answer::RetrySave))).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    assert_eq!(h.session.session_decisions().len(), 2, "both retries are recorded");
    // a stale or unasked save confirmation is ignored
    let stray = Event::Shell(ShellEvent::Saved { id: pourlab::session::protocol::RequestId(999_999) });
    assert!(h.feed(stray).unwrap_err().is_refusal());
}

#[test]
fn pause_holds_before_the_next_trial_and_resume_continues() {
    let mut h = headless(short_config());
    assert!(h.run_until(|s| s.state() == State::Moving));
    h.feed(Event::Operator(OperatorEvent::Pause)).unwrap();
    h.run(100_000);
    assert_eq!(h.session.trials().len(), 1, "the running trial finished");
    assert_eq!(h.session.state(), State::Idle);
    assert!(matches!(commands(&h).last(), Some(Command::Notice(Notice::Paused))));
    let motions = commands(&h).iter().filter(|c| c.is_motion()).count();
    h.run(100);
    assert_eq!(commands(&h).iter().filter(|c| c.is_motion()).count(), motions);
    assert!(h.session.actions().contains(&Action::Resume) && !h.session.actions().contains(&Action::Start));
    h.feed(Event::Operator(OperatorEvent::Resume)).unwrap();
    h.run(100_000);
    assert_eq!(h.session.state(), State::Finished);
    assert_eq!(h.session.trials().len(), 16);
}

#[test]
fn abort_stops_motion_saves_and_keeps_the_interrupted_trial() {
    let mut h = headless(short_config());
    assert!(h.run_until(|s| s.trials().len() == 2 && s.state() == State::Moving));
    h.feed(Event::Operator(OperatorEvent::Abort)).unwrap();
    h.run(100);
    assert_eq!(h.session.state(), State::Aborted);
    let cmds = commands(&h);
    let tail: Vec<&Command> = cmds.iter().rev().take(3).collect();
    assert!(matches!(tail[0], Command::Notice(Notice::Aborted)), "{tail:?}");
    assert!(matches!(tail[1], Command::Notice(Notice::Save { .. })), "{tail:?}");
    assert!(matches!(tail[2], Command::Robot(RobotCommand::Stop { .. })), "{tail:?}");
    assert_eq!(h.session.trials().len(), 2);
    assert_eq!(h.session.interrupted().len(), 1);
    assert_eq!(h.session.interrupted()[0].index, 2);
    assert!(h.feed(Event::Operator(OperatorEvent::Start)).is_err(), "an aborted session takes no more trials");
    let file = &h.saves.last().unwrap().1;
    assert!(file.status.is_resumable());
}

/// Abort, then resume from the file: the same learners as an uninterrupted run fed the
/// same readings (the simulated scale's readings depend only on trial and reading number).
#[test]
fn abort_then_resume_reaches_the_same_digest() {
    let mut cfg = short_config();
    cfg.sim.false_zero_one_in = 4;
    let mut full = headless(cfg.clone());
    full.run(1_000_000);
    assert_eq!(full.session.state(), State::Finished);
    let mut h = headless(cfg);
    assert!(h.run_until(|s| s.trials().len() == 5 && s.state() == State::Moving));
    h.feed(Event::Operator(OperatorEvent::Abort)).unwrap();
    h.run(100);
    assert_eq!(h.session.state(), State::Aborted);
    let text = h.saves.last().unwrap().1.to_ron().unwrap();
    let file = pourlab::session::file::SessionFile::from_ron(&text).unwrap();
    assert_eq!(file.status, pourlab::session::file::SessionStatus::Aborted);
    let mut resumed = Harness::new(file.restore().unwrap(), headless_operator());
    resumed.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    resumed.run(1_000_000);
    assert_eq!(resumed.session.state(), State::Finished);
    assert_eq!(resumed.session.digest(), full.session.digest());
    assert_eq!(resumed.session.interrupted().len(), 1, "the aborted trial stays in the record");
}

#[test]
fn out_of_place_events_change_nothing() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    assert!(h.run_until(|s| s.state() == State::Taring));
    let tare = h.session.scale_request().unwrap();
    let p = pourlab::session::protocol::PromptId(1);
    for e in [
        Event::Robot(RobotEvent::Accepted { id: tare }),
        Event::Robot(RobotEvent::Done { id: tare, pose: Pose::new(-0.2, 0.0, 0.0) }),
        Event::Scale(ScaleEvent::Reading {
            id: tare,
            grams: 100.0,
            stable: true,
            mode: pourlab::session::protocol::ReadMode::Stable,
        }),
        Event::Operator(OperatorEvent::Answer { prompt: p, answer: Answer::AcceptReading }),
        Event::Operator(OperatorEvent::Answer { prompt: p, answer: Answer::RetryTrial }),
        Event::Operator(OperatorEvent::Resume),
        Event::Operator(OperatorEvent::Stop),
        Event::Deadline,
    ] {
        let before = commands(&h).len();
        let e2 = h.feed(e.clone()).unwrap_err();
        assert!(e2.is_refusal(), "{e:?}: {e2}");
        assert_eq!(h.session.state(), State::Taring, "{e:?} changed the state");
        assert_eq!(commands(&h).len(), before, "{e:?} produced commands");
    }
}

#[test]
fn scale_error_asks_the_operator_and_a_missing_reading_cannot_be_accepted() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    assert!(h.run_until(|s| s.state() == State::Reading));
    let id = h.session.scale_request().unwrap();
    // the device's answer is replaced by an error
    h.devices.discard(|e| matches!(e, Event::Scale(_)));
    h.feed(Event::Scale(ScaleEvent::Error { id, message: "EL".into() })).unwrap();
    assert_eq!(h.session.state(), State::Deciding);
    let prompt = last_prompt(&h).unwrap();
    assert!(matches!(prompt.kind, PromptKind::DecideReading { grams: None, .. }), "{prompt:?}");
    assert!(!h.session.actions().contains(&Action::AcceptReading));
    assert!(h.feed(Event::Operator(prompt.answer(Answer::AcceptReading))).is_err(), "nothing to accept");
    let cur = h.session.current().unwrap();
    assert_eq!(cur.readings.len(), 1);
    assert!(cur.readings[0].error.as_deref().unwrap().contains("EL"));
    h.feed(Event::Operator(prompt.answer(Answer::RetryReading))).unwrap();
    assert_eq!(h.session.state(), State::Reading);
    assert!(matches!(commands(&h).last(), Some(Command::Scale(ScaleCommand::Read { .. }))));
}

#[test]
fn overload_is_a_reading_flag() {
    let mut cfg = short_config();
    cfg.policy = ask_policy();
    let mut h = interactive(cfg, |_, _| None);
    assert!(h.run_until(|s| s.state() == State::Reading));
    let id = h.session.scale_request().unwrap();
    h.devices.discard(|e| matches!(e, Event::Scale(_)));
    h.feed(Event::Scale(ScaleEvent::OutOfRange { id, overload: true })).unwrap();
    let r = h.session.current().unwrap().readings.last().unwrap().clone();
    assert_eq!(r.flags, vec![Flag::Overload]);
    assert_eq!(r.grams, None);
    assert_eq!(h.session.state(), State::Deciding);
}
