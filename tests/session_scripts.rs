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
