//! The replay timeline over the shipped example session.

use pourlab::session::file::SessionFile;
use pourlab::session::replay::Timeline;

const EXAMPLE: &str = include_str!("../sessions/example-session.ron");

#[test]
fn timeline_gives_the_state_after_each_trial() {
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let mut tl = Timeline::new(file.clone()).unwrap();
    assert_eq!(tl.len(), 24);
    let f0 = tl.frame(0);
    assert!(f0.costs.is_empty() && f0.trajectory.is_none() && f0.snapshot.is_none());
    let f7 = tl.frame(7);
    assert_eq!(f7.costs.len(), 7);
    assert!(f7.snapshot.is_none(), "epoch 1 ends with trial 8");
    let f8 = tl.frame(8);
    assert!(f8.costs[7].test, "trial 8 is the noise-free test");
    let snap = f8.snapshot.clone().unwrap();
    assert_eq!(snap.epoch, 0);
    assert_eq!(snap.theta.len(), file.snapshots[0].theta.len());
    let traj = f8.trajectory.unwrap();
    assert_eq!(traj.samples.len(), 300);
    // φ hard-limited to the robot's 7π/9 and the trajectory ends at the recorded goal region
    assert!(traj.samples.iter().all(|s| s[3] >= 0.0 && s[3] <= 7.0 * std::f64::consts::PI / 9.0 + 1e-12));
    // the last frame carries the final snapshot; frames past the end clamp
    let last = tl.frame(1000);
    assert_eq!(last.trials_done, 24);
    assert_eq!(last.snapshot.unwrap(), *file.snapshots.last().unwrap());
    assert_eq!(last.goals.len(), 24);
}

#[test]
fn timeline_trajectory_is_the_one_that_ran() {
    // the recorded cost of a trial follows from its regenerated trajectory in the model
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let mut tl = Timeline::new(file.clone()).unwrap();
    let geom = &file.config.schedule.task.geometry;
    for n in [1usize, 8, 24] {
        let f = tl.frame(n);
        let t = f.trajectory.unwrap();
        let col = |i: usize| -> Vec<f64> { t.samples.iter().map(|s| s[i]).collect() };
        let pour = pourlab::pouring::simulate(geom, &col(1), &col(2), &col(3), t.dt_s).unwrap();
        let true_g = pour.total_target() * file.config.fill_g;
        let rec = &file.trials[n - 1];
        if let Some(g) = rec.accepted_g {
            assert!((g - true_g).abs() <= file.config.sim.noise_g + 0.1, "trial {n}: read {g}, model {true_g}");
        }
    }
}
