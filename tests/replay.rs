//! The replay timeline over the shipped example session: the same view model as a live
//! session, after any number of trials.

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::file::SessionFile;
use pourlab::session::machine::Session;
use pourlab::session::protocol::{Event, OperatorEvent};
use pourlab::session::replay::Timeline;
use pourlab::session::sim::{Harness, headless_operator};
use pourlab::session::view::Phase;

const EXAMPLE: &str = include_str!("../sessions/example-session.ron");

#[test]
fn timeline_gives_the_view_after_each_trial() {
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let tl = Timeline::new(file.clone()).unwrap();
    assert_eq!(tl.len(), 24);
    let v0 = tl.view(0).unwrap();
    assert!(v0.costs.is_empty() && v0.trial.is_none() && v0.epoch_tests.is_empty());
    assert_eq!(v0.phase, Phase::Replay { trials_done: 0, of: 24 });
    assert!(v0.actions.is_empty(), "a replay takes no operator actions");
    let v7 = tl.view(7).unwrap();
    assert_eq!(v7.costs.len(), 7);
    assert!(v7.epoch_tests.is_empty(), "epoch 1 ends with trial 8");
    let v8 = tl.view(8).unwrap();
    assert!(v8.costs[7].test, "trial 8 is the noise-free test");
    assert_eq!(v8.epoch_tests.len(), 1);
    assert_eq!(v8.epoch_tests[0].cost_g, file.snapshots[0].test_cost_g);
    let trial = v8.trial.clone().unwrap();
    assert_eq!(trial.index, 7);
    let traj = trial.trajectory.unwrap();
    assert_eq!(traj.samples.len(), 300);
    assert!(traj.samples.iter().all(|s| s[3] >= 0.0 && s[3] <= 7.0 * std::f64::consts::PI / 9.0 + 1e-12));
    let pour = trial.pour.unwrap();
    assert_eq!(pour.bottle.len(), 300);
    assert!(pour.bottle.windows(2).all(|w| w[1] <= w[0] + 1e-12), "the bottle only empties");
    // the value field after 8 trials is the learner's then, not the final one
    let f8 = v8.learner.field.clone().unwrap();
    let last = tl.view(1000).unwrap();
    assert_eq!(last.costs.len(), 24);
    assert_ne!(f8.values, last.learner.field.unwrap().values);
    assert_eq!(last.goals.len(), 24);
    assert_eq!(last.learner.weights, file.snapshots.last().unwrap().weights);
}

#[test]
fn timeline_trajectory_is_the_one_that_ran() {
    // the recorded reading of a trial follows from its regenerated trajectory in the model
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let tl = Timeline::new(file.clone()).unwrap();
    for n in [1usize, 8, 24] {
        let t = tl.view(n).unwrap().trial.unwrap();
        let pour = t.pour.unwrap();
        let true_g = pour.in_glass.last().unwrap() * file.config.fill_g;
        let rec = &file.record.trials[n - 1];
        if let Some(g) = rec.accepted_g {
            assert!((g - true_g).abs() <= file.config.sim.noise_g + 0.1, "trial {n}: read {g}, model {true_g}");
        }
    }
}

/// Live and replay are one code path: the view of a live session after n trials equals
/// the timeline's view of its file after n trials (but for the phase, the log and what
/// only a live session knows).
#[test]
fn live_view_equals_replay_view() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    live_equals_replay(cfg.clone());
    // with the joint gate: the trial's joint path (the gate's in the live session, solved
    // again from the regenerated trajectory in the replay) is the same
    cfg.safety.arm = Some(Box::new(pourlab::kinematics::ArmModel::pa10()));
    let (live, replay) = live_equals_replay(cfg);
    let (a, b) = (live.trial.unwrap(), replay.trial.unwrap());
    assert!(a.joints.is_some() && a.joints == b.joints);
    assert!(live.setup.arm.is_some());
}

fn live_equals_replay(
    cfg: SessionConfig,
) -> (pourlab::session::view::SessionView, pourlab::session::view::SessionView) {
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(1_000_000);
    let live = h.session.view();
    let tl = Timeline::new(h.session.to_file(h.now_s)).unwrap();
    let replay = tl.view(usize::MAX).unwrap();
    // the whole view, but for what only a live session has: its phase and state, the
    // operator's prompt and actions, the devices' live state, the in-memory log
    let mut same = replay.clone();
    same.phase = live.phase.clone();
    same.state = live.state;
    same.prompt = live.prompt.clone();
    same.actions = live.actions.clone();
    same.devices = live.devices.clone();
    same.log = live.log.clone();
    same.paused = live.paused;
    same.now_s = live.now_s;
    // compared as printed: the pour's landing positions hold NaN where no liquid flows,
    // and NaN ≠ NaN; the printed floats are exact (shortest round-trip form)
    assert!(format!("{same:?}") == format!("{live:?}"), "the replay's view differs from the live one");
    assert_eq!(live.costs, replay.costs);
    assert_eq!(live.goals, replay.goals);
    assert_eq!(live.epoch_tests, replay.epoch_tests);
    assert_eq!(live.learner, replay.learner);
    assert_eq!(live.progress.trials_done, replay.progress.trials_done);
    assert_eq!(live.best, replay.best);
    assert_eq!(live.initial, replay.initial);
    let (a, b) = (live.trial.clone().unwrap(), replay.trial.clone().unwrap());
    assert_eq!((a.index, &a.readings), (b.index, &b.readings));
    assert!(a.trajectory == b.trajectory, "the same trajectory");
    let (pa, pb) = (a.pour.unwrap(), b.pour.unwrap());
    assert!(pa.in_glass == pb.in_glass && pa.bottle == pb.bottle, "the same pour");
    (live, replay)
}
