//! `experiment hoap3` in the core: the two-phase trial on the HOAP-3 and PA-10 planes.

use pourlab::dmp::Order;
use pourlab::experiments::hoap3::{PlaneConfig, PlaneTask, UniformDemo, contour, pour_movement, run_plane};

fn demo() -> UniformDemo {
    // the shipped demonstration's shape (see examples/make_demo_pour.rs), uniformly sampled
    let n = 241;
    let dt_s = 4.0 / (n - 1) as f64;
    let mj = |u: f64| {
        let u = u.clamp(0.0, 1.0);
        u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    };
    let t: Vec<f64> = (0..n).map(|i| i as f64 * dt_s).collect();
    UniformDemo {
        dt_s,
        columns: vec![
            ("y".into(), t.iter().map(|t| -0.14 + 0.012 * mj(t / 2.0)).collect()),
            ("z".into(), t.iter().map(|t| 0.05 - 0.008 * mj(t / 2.0)).collect()),
            ("phi".into(), t.iter().map(|t| 2.3 * mj((t - 0.2) / 2.8)).collect()),
        ],
    }
}

#[test]
fn the_trial_approaches_the_goal_and_pours_without_stopping() {
    let pour = pour_movement(&demo(), Order::Third).unwrap();
    let cfg = PlaneConfig::hoap3();
    let mut task = PlaneTask::new(&cfg, &pour).unwrap();
    let r = task.reward([0.14, -0.17]).unwrap();
    assert!((0.0..=1.0).contains(&r));
    let trial = task.last_trial();
    assert_eq!(trial.join, cfg.join_steps);
    // the hand is still moving towards the goal when the pour takes over
    let speed: f64 = trial.tracks[..3].iter().map(|t| t.velocity[trial.join].powi(2)).sum::<f64>().sqrt();
    assert!(speed > 0.01, "join at rest ({speed} m/s)");
    // third order: no acceleration jump; the tilt starts upright
    assert_eq!(trial.largest_acceleration_jump(), 0.0);
    assert_eq!(trial.tracks[3].position[0], 0.0);
    // z follows the plane of eq. 13 at the approach goal
    let z_goal = trial.joins[2].approach_goal;
    assert!((z_goal - pourlab::experiments::hoap3::hoap3_plane_z(0.14, -0.17)).abs() < 1e-15);
}

#[test]
fn a_run_is_deterministic_and_the_contour_has_a_good_region() {
    let pour = pour_movement(&demo(), Order::Third).unwrap();
    for cfg in [PlaneConfig::hoap3(), PlaneConfig::pa10()] {
        let a = run_plane(&cfg, &pour, 5, 2).unwrap();
        let b = run_plane(&cfg, &pour, 5, 2).unwrap();
        assert_eq!(a.rewards, b.rewards);
        assert_eq!(a.rewards.len(), 10);
        assert!(a.rewards.iter().all(|r| r.len() == 8));
        assert_eq!(a.vfa.path(), b.vfa.path());
        let c = contour(&cfg, &pour, 15, 15).unwrap();
        assert_eq!(c.rewards.len(), 225);
        let (best, _) = c.best();
        assert!(best > 0.5, "{:?}: best sampled reward {best}", cfg.plane);
        assert!(c.rewards.iter().any(|r| *r < 0.05), "{:?}: the plane has a bad region too", cfg.plane);
    }
}

#[test]
fn second_order_pours_report_their_acceleration_jump() {
    let pour = pour_movement(&demo(), Order::Second).unwrap();
    let cfg = PlaneConfig { order: Order::Second, ..PlaneConfig::pa10() };
    let run = run_plane(&cfg, &pour, 1, 0).unwrap();
    let j = run.acceleration_jump;
    // the wrist and the tilt are reported apart, each in its own unit
    assert!(j.wrist_m_s2.is_finite() && j.tilt_rad_s2.is_finite(), "{j:?}");
    assert!(j.wrist_m_s2 > 0.0 || j.tilt_rad_s2 > 0.0, "{j:?}");
}
