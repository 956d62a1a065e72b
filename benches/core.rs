//! Core benchmarks: `cargo bench -p pourlab`.

use criterion::{Criterion, criterion_group, criterion_main};
use pourlab::task::{Evaluator, PourTask, TrialShape};
use std::hint::black_box;

fn rollout_and_pour(c: &mut Criterion) {
    // one 3-DOF rollout of T = 300 (robot settings) plus the pouring model and cost
    let task = PourTask {
        dmp: pourlab::dmp::DmpParams { steps: 300, ..pourlab::dmp::DmpParams::robot() },
        ..PourTask::simulation()
    };
    let mut ev = Evaluator::new(&task).unwrap();
    let w: Vec<f64> = (0..15).map(|i| (i as f64 - 7.0) * 3.0).collect();
    let noise: Vec<f64> = (0..15).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
    c.bench_function("rollout_3dof_T300_plus_pouring", |b| {
        b.iter(|| {
            let shape = TrialShape {
                goal: black_box([-0.27, 0.04, 2.2]),
                weights: [&w, &w, &w],
                noise: [None, None, Some(&noise)],
                accel_noise: [None; 3],
            };
            black_box(ev.evaluate(&shape).unwrap())
        })
    });
    let sim = PourTask::simulation();
    let mut ev = Evaluator::new(&sim).unwrap();
    c.bench_function("rollout_3dof_T120_plus_pouring", |b| {
        b.iter(|| {
            let shape = TrialShape {
                goal: black_box([-0.27, 0.04, 2.2]),
                weights: [&w, &w, &w],
                noise: [None, None, Some(&noise)],
                accel_noise: [None; 3],
            };
            black_box(ev.evaluate(&shape).unwrap())
        })
    });
}

criterion_group!(benches, rollout_and_pour);
criterion_main!(benches);
