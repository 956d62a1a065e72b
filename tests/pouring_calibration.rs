//! The three calibration requirements of the default simulated pouring task (SPEC.md,
//! "Pouring model"), pinned with numbers. If a change to the model or the defaults
//! breaks one of them, the learning experiments stop meaning what the papers say.

use pourlab::task::{Evaluator, PourTask, TrialShape};

const ZERO: [f64; 15] = [0.0; 15];

fn evaluate(task: &PourTask, goal: [f64; 3], phi_weights: &[f64]) -> (f64, f64, f64, f64) {
    let mut ev = Evaluator::new(task).unwrap();
    let cost = ev
        .evaluate(&TrialShape { goal, weights: [&ZERO, &ZERO, phi_weights], noise: [None; 3], accel_noise: [None; 3] })
        .unwrap();
    let p = ev.pour();
    (cost, p.total_spill(), p.total_target(), p.remaining)
}

/// From the initial goal with zero weights at least 70 % of the fill is spilled.
#[test]
fn initial_goal_with_zero_weights_spills_at_least_70_percent() {
    let task = PourTask::simulation();
    let (cost, spill, _, _) = evaluate(&task, task.initial_goal, &ZERO);
    assert!(spill >= 0.7, "spill {spill}");
    assert!(cost > 1.0, "cost {cost}");
}

/// No goal in the workspace (1 cm grid) pours well with zero weights: the best costs
/// at least 0.5, so shape learning is needed (eq. 13).
#[test]
fn best_goal_with_zero_weights_still_costs_at_least_half() {
    let task = PourTask::simulation();
    let mut ev = Evaluator::new(&task).unwrap();
    let ws = task.workspace;
    let mut best = f64::INFINITY;
    for iy in 0..=30 {
        for iz in 0..=30 {
            let gy = ws.y_m.min + ws.y_m.width() * iy as f64 / 30.0;
            let gz = ws.z_m.min + ws.z_m.width() * iz as f64 / 30.0;
            let shape = TrialShape {
                goal: [gy, gz, task.initial_goal[2]],
                weights: [&ZERO; 3],
                noise: [None; 3],
                accel_noise: [None; 3],
            };
            best = best.min(ev.evaluate(&shape).unwrap());
        }
    }
    assert!(best >= 0.5, "best zero-weight cost {best}");
}

/// The task is solvable: this goal and these tilt weights (found by a cross-entropy
/// search, `cargo run --release --example calibrate`) cost at most 0.05.
#[test]
fn a_pinned_goal_and_shape_reach_cost_below_0_05() {
    let task = PourTask::simulation();
    let weights = [-37.3, -26.0, -52.3, -47.4, 15.4, -8.5, -29.3, -0.1, 24.3, 14.6, 48.0, 2.7, 8.5, 6.3, -31.7];
    let (cost, spill, target, remaining) = evaluate(&task, [-0.25, -0.114, task.initial_goal[2]], &weights);
    assert!(cost <= 0.05, "cost {cost} (spill {spill}, target {target}, remaining {remaining})");
    assert!(target > 0.95);
}

/// The glass stays a realistic drinking glass and the bottle a 190 ml bottle.
#[test]
fn geometry_stays_realistic() {
    let g = PourTask::simulation().geometry;
    assert!((0.025..=0.045).contains(&g.glass_radius_m));
    assert!(g.glass_capacity() > 1.0, "the whole fill fits in the glass");
    assert!((g.fill_volume_m3 - 190e-6).abs() < 1e-12);
    assert!(g.neck_radius_m < g.bottle_radius_m);
}
