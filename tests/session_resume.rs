//! Kill-and-resume: for every event index of a short session, resume from the last file
//! that was autosaved before that point and run to the end — the final learner digest is
//! the same as the uninterrupted run's, every time.

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::file::SessionFile;
use pourlab::session::machine::{Session, State};
use pourlab::session::sim::Harness;

fn config() -> SessionConfig {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    cfg.seed = 11;
    cfg.sim.false_zero_one_in = 5; // plenty of flagged readings and retries
    cfg.sim.robot_fault_trials = vec![5];
    cfg.sim.scale_timeout_trials = vec![9];
    cfg
}

fn run_to_end(session: Session) -> Harness<'static> {
    let h = Harness::headless_to_end(session).unwrap();
    assert_eq!(h.session.state(), State::Finished);
    h
}

#[test]
fn resume_from_every_cut_point_gives_the_same_learners() {
    let full = run_to_end(Session::new(config()).unwrap());
    let digest = full.session.digest();
    let events = full.events_fed();
    assert!(events > 60, "the session is long enough to cut ({events} events)");
    assert!(full.session.trials().iter().any(|t| t.readings.len() > 1), "retries happened");
    assert!(full.session.trials().iter().any(|t| !t.faults.is_empty()), "a fault happened");
    let mut resumed_from_files = 0;
    for cut in 0..=events {
        let saved = full.saves.iter().rev().find(|(n, _)| *n <= cut).map(|(_, f)| f.clone());
        let session = match saved {
            Some(file) => {
                resumed_from_files += 1;
                // through the text, as a killed process would see it on disk
                let text = file.to_ron().unwrap();
                SessionFile::from_ron(&text).unwrap().restore().unwrap()
            }
            None => Session::new(config()).unwrap(),
        };
        let resumed = run_to_end(session);
        assert_eq!(resumed.session.digest(), digest, "resumed after event {cut} diverged");
        assert_eq!(resumed.session.trials().len(), full.session.trials().len());
    }
    assert!(resumed_from_files > events / 2);
}

#[test]
fn resumed_session_keeps_every_record() {
    let full = run_to_end(Session::new(config()).unwrap());
    let (_, mid) = &full.saves[7];
    let n = mid.record.trials.len();
    assert!(n >= 6, "{n}");
    let resumed = run_to_end(SessionFile::from_ron(&mid.to_ron().unwrap()).unwrap().restore().unwrap());
    assert_eq!(&resumed.session.trials()[..n], &mid.record.trials[..]);
    assert_eq!(resumed.session.interrupted().len(), mid.record.interrupted.len());
}
