//! The wall-clock runner over the simulated devices, driven by scripted front ends on its
//! channels — as the CLI, the GUI and the TUI drive it.

use std::time::{Duration, Instant};

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::fault::FaultKind;
use pourlab::session::file::SessionStatus;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Answer, Event, OperatorEvent, PromptKind, RobotEvent};
use pourlab::session::sim::SimDevices;
use pourlab_hardware::runner::{self, Control, Pace, RunnerOptions};
use pourlab_hardware::storage::MemoryStorage;

fn config(epochs: usize) -> SessionConfig {
    let mut cfg = SessionConfig::default();
    cfg.schedule.epochs = epochs;
    cfg.sim.false_zero_one_in = 4;
    cfg
}

fn start(cfg: SessionConfig, pace: Pace) -> (runner::RunnerHandle, MemoryStorage) {
    let storage = MemoryStorage::default();
    let devices = Box::new(SimDevices::new(&cfg));
    let h = runner::spawn(
        Session::new(cfg).unwrap(),
        devices,
        Box::new(storage.clone()),
        RunnerOptions { pace, start: true },
    )
    .unwrap();
    (h, storage)
}

/// An operator on the runner's channels answers every prompt by its id: the session
/// completes, every trial is saved, and the operator's think time is in the record.
#[test]
fn a_scripted_front_end_completes_a_session() {
    // 200× real time: a 9 s trial takes 45 ms; the front end's few milliseconds of
    // "thinking" become about a second of session time
    let (h, storage) = start(config(1), Pace::RealTime { speed: 200.0 });
    let mut rev = 0;
    let mut answered = std::collections::HashSet::new();
    let t0 = Instant::now();
    while !h.is_done() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the session did not complete");
        let Some(s) = h.wait_newer(rev, Duration::from_millis(100)) else { continue };
        rev = s.revision;
        let Some(p) = s.view.prompt.clone() else { continue };
        if !answered.insert(p.id) {
            continue;
        }
        std::thread::sleep(Duration::from_millis(5)); // think
        let answer = match &p.kind {
            PromptKind::PrepareTrial { .. } => Answer::BottleRefilled,
            PromptKind::DecideReading { grams: Some(_), flags, .. } if flags.is_empty() => Answer::AcceptReading,
            PromptKind::DecideReading { .. } => Answer::RejectReading,
            other => panic!("unexpected prompt {other:?}"),
        };
        h.send(p.answer(answer));
    }
    let s = h.join().unwrap();
    assert_eq!(s.state(), State::Finished);
    assert_eq!(s.trials().len(), 8);
    let files = storage.files.lock().unwrap();
    assert_eq!(files.len(), 9, "one save before the first motion, one per trial");
    assert_eq!(files.last().unwrap().status, SessionStatus::Finished);
    let think: Vec<f64> =
        s.trials().iter().flat_map(|t| &t.decisions).filter_map(|d| d.prompted_at_s.map(|p| d.at_s - p)).collect();
    assert_eq!(think.len(), 8, "one reading decision per trial: {think:?}");
    assert!(think.iter().all(|t| *t > 0.0), "think time is recorded: {think:?}");
}

/// A front end that stops reading never slows the session: snapshots replace each other
/// in the slot.
#[test]
fn a_front_end_that_stops_reading_does_not_stall_the_runner() {
    let mut cfg = config(3);
    cfg.policy = Policy::headless();
    let (h, storage) = start(cfg, Pace::AsFastAsPossible);
    let first = h.wait_newer(0, Duration::from_secs(30)).unwrap();
    // ... and never looks again
    let t0 = Instant::now();
    while !h.is_done() {
        assert!(t0.elapsed() < Duration::from_secs(60), "stalled");
        std::thread::sleep(Duration::from_millis(5));
    }
    let last = h.latest().unwrap();
    assert!(last.revision > first.revision + 10, "{} snapshots were published", last.revision);
    assert!(last.runner.done);
    let s = h.join().unwrap();
    assert_eq!(s.state(), State::Finished);
    assert_eq!(s.trials().len(), 24);
    assert_eq!(storage.files.lock().unwrap().len(), 25);
}

/// Device events pushed through the runner's channel reach the session deterministically:
/// an injected e-stop stops the trial and waits for a person; a shutdown then aborts
/// resumably.
#[test]
fn injected_device_events_and_shutdown() {
    let mut cfg = config(2);
    cfg.policy = Policy::headless();
    cfg.policy.auto_retry_faults = 5;
    let (h, storage) = start(cfg, Pace::RealTime { speed: 50.0 });
    let t0 = Instant::now();
    let mut rev = 0;
    loop {
        assert!(t0.elapsed() < Duration::from_secs(30));
        // under load the first snapshot may take a while: keep waiting
        let Some(s) = h.wait_newer(rev, Duration::from_millis(100)).or_else(|| h.latest()) else { continue };
        rev = s.revision;
        if s.view.state == State::Moving && s.view.progress.trials_done >= 1 {
            break;
        }
    }
    h.control(Control::Inject(Event::Robot(RobotEvent::EStop)));
    let s = loop {
        let s = h.wait_newer(rev, Duration::from_secs(30)).unwrap();
        rev = s.revision;
        if s.view.prompt.is_some() {
            break s;
        }
    };
    assert!(matches!(s.view.prompt.as_ref().unwrap().kind, PromptKind::Fault { kind: FaultKind::EStop, .. }));
    assert!(!s.view.actions.contains(&pourlab::session::protocol::Action::RetryTrial));
    // nothing moves while the e-stop waits for a person, however long
    std::thread::sleep(Duration::from_millis(200));
    let later = h.latest().unwrap();
    assert_eq!(later.view.state, State::Faulted);
    let refused = OperatorEvent::Answer { prompt: s.view.prompt.as_ref().unwrap().id, answer: Answer::RetryTrial };
    h.send(refused);
    let s = h.wait_newer(later.revision, Duration::from_secs(30)).unwrap();
    assert!(s.runner.refused.as_deref().unwrap_or("").contains("not allowed now"), "{:?}", s.runner.refused);
    let session = h.shutdown().unwrap();
    assert_eq!(session.state(), State::Aborted);
    assert_eq!(storage.files.lock().unwrap().last().unwrap().status, SessionStatus::Aborted);
}

/// The runner's save error stands until a save succeeds — the operator's "save now" too:
/// a panel must not go on showing a failure the next save has mended.
#[test]
fn a_successful_save_now_clears_the_save_error() {
    let cfg = config(1);
    let storage = MemoryStorage::default();
    let devices = Box::new(SimDevices::new(&cfg));
    let (tx, rx) = std::sync::mpsc::channel();
    let mut w = runner::Worker::new(
        Session::new(cfg).unwrap(),
        devices,
        Box::new(storage.clone()),
        RunnerOptions { pace: Pace::AsFastAsPossible, start: false },
        rx,
        std::sync::Arc::default(),
    );
    *storage.fail_with.lock().unwrap() = Some("disk full".into());
    tx.send(Control::SaveNow).unwrap();
    w.step();
    let error = w.status().save_error.clone();
    assert!(error.as_deref().is_some_and(|e| e.contains("disk full")), "{error:?}");
    assert_eq!(w.status().saves, 0);
    *storage.fail_with.lock().unwrap() = None;
    tx.send(Control::SaveNow).unwrap();
    w.step();
    assert_eq!((w.status().saves, w.status().save_error.clone()), (1, None));
    assert_eq!(storage.files.lock().unwrap().len(), 1);
}
