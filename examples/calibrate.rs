//! Calibration explorer for the simulated pouring task.
//!
//! `cargo run --release --example calibrate [key=value …]` prints the three calibration
//! figures of SPEC.md for the default task, or for a variant:
//!
//! 1. spill from the initial goal with zero weights (must be ≥ 70 %),
//! 2. the best zero-weight goal on a 1 cm grid and its cost (must be ≥ 0.5),
//! 3. a goal + tilt weights found by a cross-entropy search (must reach ≤ 0.05).
//!
//! Keys: y0 z0 gy gz gphi neck glass radius rim dir bottle. This is how the defaults in
//! `pourlab::pouring` / `pourlab::task` were chosen (README, "Pouring model geometry").

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::rng;
use pourlab::task::{Evaluator, PourTask, TrialShape};

const ZERO: [f64; 15] = [0.0; 15];

fn main() {
    let mut task = PourTask::simulation();
    for kv in std::env::args().skip(1) {
        let Some((k, v)) = kv.split_once('=') else {
            eprintln!("expected key=value, got `{kv}`");
            std::process::exit(2);
        };
        let Ok(v) = v.parse::<f64>() else {
            eprintln!("`{v}` is not a number");
            std::process::exit(2);
        };
        let g = &mut task.geometry;
        match k {
            "y0" => task.start[0] = v,
            "z0" => task.start[1] = v,
            "gy" => task.initial_goal[0] = v,
            "gz" => task.initial_goal[1] = v,
            "gphi" => task.initial_goal[2] = v,
            "neck" => g.neck_radius_m = v,
            "glass" => g.glass_center_y_m = v,
            "radius" => g.glass_radius_m = v,
            "rim" => g.glass_rim_z_m = v,
            "dir" => g.pour_direction = v,
            "bottle" => g.bottle_radius_m = v,
            _ => {
                eprintln!("unknown key `{k}`");
                std::process::exit(2);
            }
        }
    }
    let mut ev = match Evaluator::new(&task) {
        Ok(ev) => ev,
        Err(e) => {
            eprintln!("invalid task: {e}");
            std::process::exit(2);
        }
    };
    let eval = |ev: &mut Evaluator, goal: [f64; 3], phi_w: &[f64]| {
        ev.evaluate(&TrialShape { goal, weights: [&ZERO, &ZERO, phi_w], noise: [None; 3], accel_noise: [None; 3] })
            .expect("valid trial")
    };
    let c = eval(&mut ev, task.initial_goal, &ZERO);
    let p = ev.pour();
    println!(
        "1. initial goal {:?}, zero weights: cost {c:.3}, spill {:.3}, target {:.3}, remaining {:.3}",
        task.initial_goal,
        p.total_spill(),
        p.total_target(),
        p.remaining
    );
    let ws = task.workspace;
    let mut best = (f64::INFINITY, [0.0; 3]);
    for iy in 0..=30 {
        for iz in 0..=30 {
            let goal = [
                ws.y_m.min + ws.y_m.width() * iy as f64 / 30.0,
                ws.z_m.min + ws.z_m.width() * iz as f64 / 30.0,
                task.initial_goal[2],
            ];
            let c = eval(&mut ev, goal, &ZERO);
            if c < best.0 {
                best = (c, goal);
            }
        }
    }
    println!("2. best zero-weight goal y {:.2} z {:.2}: cost {:.3}", best.1[0], best.1[1], best.0);
    let (cost, x) = cem(&task, 150);
    let w: Vec<f64> = x[..15].iter().map(|w| (w * 10.0).round() / 10.0).collect();
    let goal = [(x[15] * 1000.0).round() / 1000.0, (x[16] * 1000.0).round() / 1000.0, task.initial_goal[2]];
    let rounded = eval(&mut ev, task.workspace.clamp(goal), &w);
    println!("3. CEM: cost {cost:.4}; rounded goal {goal:?} weights {w:?} cost {rounded:.4}");
}

/// Cross-entropy search over the 15 tilt weights and the (y, z) goal.
fn cem(task: &PourTask, iters: usize) -> (f64, Vec<f64>) {
    let mut ev = Evaluator::new(task).expect("valid task");
    let mut rng = rng::seeded(7);
    let dim = 17;
    let mut mean = vec![0.0; dim];
    mean[15] = task.initial_goal[0];
    mean[16] = task.initial_goal[1];
    let mut sd = vec![30.0; dim];
    sd[15] = 0.08;
    sd[16] = 0.08;
    let mut best = (f64::INFINITY, mean.clone());
    for _ in 0..iters {
        let mut pop: Vec<(f64, Vec<f64>)> = (0..60)
            .map(|_| {
                let x: Vec<f64> = (0..dim).map(|i| mean[i] + rng::normal(&mut rng, sd[i])).collect();
                let goal = task.workspace.clamp([x[15], x[16], task.initial_goal[2]]);
                let shape =
                    TrialShape { goal, weights: [&ZERO, &ZERO, &x[..15]], noise: [None; 3], accel_noise: [None; 3] };
                (ev.evaluate(&shape).expect("valid trial"), x)
            })
            .collect();
        pop.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pop[0].0 < best.0 {
            best = pop[0].clone();
        }
        let elite = &pop[..10];
        for i in 0..dim {
            let m: f64 = elite.iter().map(|e| e.1[i]).sum::<f64>() / 10.0;
            let v: f64 = elite.iter().map(|e| (e.1[i] - m).powi(2)).sum::<f64>() / 10.0;
            mean[i] = m;
            sd[i] = v.sqrt().max(if i < 15 { 0.5 } else { 0.002 });
        }
    }
    best
}
