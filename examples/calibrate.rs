//! Scratch calibration explorer (prints costs of goals with zero weights).
use pourlab::task::*;
fn main() {
    let mut task = PourTask::simulation();
    for kv in std::env::args().skip(1) {
        let (k, v) = kv.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        match k {
            "y0" => task.start[0] = v, "z0" => task.start[1] = v,
            "gy" => task.initial_goal[0] = v, "gz" => task.initial_goal[1] = v, "gphi" => task.initial_goal[2] = v,
            "neck" => task.geometry.neck_radius_m = v, "glass" => task.geometry.glass_center_y_m = v,
            "radius" => task.geometry.glass_radius_m = v, "rim" => task.geometry.glass_rim_z_m = v,
            "dir" => task.geometry.pour_direction = v, "bottle" => task.geometry.bottle_radius_m = v,
            _ => panic!("{k}"),
        }
    }
    let mut ev = Evaluator::new(&task).unwrap();
    let zeros = vec![0.0; 15];
    let w = [&zeros[..], &zeros[..], &zeros[..]];
    let c = ev.evaluate(&TrialShape { goal: task.initial_goal, weights: w, noise: [None; 3] }).unwrap();
    let p = ev.pour();
    println!("initial goal {:?}: cost {c:.3} spill {:.3} target {:.3} remain {:.3}", task.initial_goal, p.total_spill(), p.total_target(), p.remaining);
    let phi = &ev.tracks()[2].position;
    let first = phi.iter().position(|&f| f > std::f64::consts::FRAC_PI_2);
    println!("phi crosses pi/2 at {:?}, max {:.2}", first, phi.iter().cloned().fold(0./0., f64::max));
    let mut best = (f64::MAX, 0.0, 0.0);
    let mut rows = vec![];
    for iy in 0..=30 { for iz in 0..=30 {
        let gy = -0.4 + 0.01 * iy as f64; let gz = -0.15 + 0.01 * iz as f64;
        let c = ev.evaluate(&TrialShape { goal: [gy, gz, task.initial_goal[2]], weights: w, noise: [None; 3] }).unwrap();
        if c < best.0 { best = (c, gy, gz); }
        rows.push((gy, gz, c, ev.pour().total_target()));
    }}
    println!("best zero-weight goal: y {:.2} z {:.2} cost {:.3}", best.1, best.2, best.0);
    let c = ev.evaluate(&TrialShape { goal: [best.1, best.2, task.initial_goal[2]], weights: w, noise: [None; 3] }).unwrap();
    let p = ev.pour();
    println!("  -> spill {:.3} target {:.3} remain {:.3} cost {c:.3}", p.total_spill(), p.total_target(), p.remaining);
    // best target fraction
    let bt = rows.iter().cloned().fold((0.,0.,0.,0.), |a, r| if r.3 > a.3 { r } else { a });
    let b = cem(&task, 150); println!("CEM best cost {:.4} goal {:.3} {:.3} w {:?}", b.0, b.1[15], b.1[16], b.1[..15].iter().map(|w| (w * 10.0).round() / 10.0).collect::<Vec<_>>());
    println!("max target {:.3} at y {:.2} z {:.2} (cost {:.3})", bt.3, bt.0, bt.1, bt.2);
}

#[allow(dead_code)]
pub fn cem(task: &PourTask, iters: usize) -> (f64, Vec<f64>) {
    use pourlab::rng;
    let mut ev = Evaluator::new(task).unwrap();
    let mut rng = rng::seeded(7);
    let dim = 17;
    let mut mean = vec![0.0; dim];
    mean[15] = task.initial_goal[0]; mean[16] = task.initial_goal[1];
    let mut sd = vec![30.0; dim]; sd[15] = 0.08; sd[16] = 0.08;
    let zeros = vec![0.0; 15];
    let mut best = (f64::MAX, mean.clone());
    for _ in 0..iters {
        let mut pop: Vec<(f64, Vec<f64>)> = (0..60).map(|_| {
            let x: Vec<f64> = (0..dim).map(|i| mean[i] + rng::normal(&mut rng, sd[i])).collect();
            let g = task.workspace.clamp([x[15], x[16], task.initial_goal[2]]);
            let c = ev.evaluate(&TrialShape { goal: g, weights: [&zeros, &zeros, &x[..15]], noise: [None; 3] }).unwrap();
            (c, x)
        }).collect();
        pop.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pop[0].0 < best.0 { best = pop[0].clone(); }
        let elite = &pop[..10];
        for i in 0..dim {
            let m: f64 = elite.iter().map(|e| e.1[i]).sum::<f64>() / 10.0;
            let v: f64 = elite.iter().map(|e| (e.1[i] - m).powi(2)).sum::<f64>() / 10.0;
            mean[i] = m; sd[i] = v.sqrt().max(if i < 15 { 0.5 } else { 0.002 });
        }
    }
    best
}
