//! Core benchmarks: `cargo bench -p pourlab`.

// a benchmark of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use criterion::{Criterion, criterion_group, criterion_main};
use pourlab::task::{Evaluator, PourTask, TrialShape};
use std::hint::black_box;

fn rollout_and_pour(c: &mut Criterion) {
    let w: Vec<f64> = (0..15).map(|i| (i as f64 - 7.0) * 3.0).collect();
    let noise: Vec<f64> = (0..15).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
    // one 3-DOF rollout of T = 300 (robot settings) plus the pouring model and cost,
    // and the same at the simulation's T = 120
    let robot = PourTask { dmp: pourlab::dmp::DmpParams::robot(), ..PourTask::simulation() };
    for (name, task) in
        [("rollout_3dof_T300_plus_pouring", robot), ("rollout_3dof_T120_plus_pouring", PourTask::simulation())]
    {
        let mut ev = Evaluator::new(&task).unwrap();
        c.bench_function(name, |b| {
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
}

fn pi2_update(c: &mut Criterion) {
    use pourlab::dmp::{Basis, DmpParams};
    use pourlab::learn::pi2::{Pi2, Pi2Config, Pi2Trial};
    use pourlab::pouring::CostTrace;
    // K = 7 trials, T = 300 samples, L = 15 kernels (robot settings)
    let p = DmpParams { steps: 300, kernels: 15, ..DmpParams::robot() };
    let basis = Basis::new(&p).unwrap();
    let mut rng = pourlab::rng::seeded(3);
    let trials: Vec<Pi2Trial> = (0..7)
        .map(|k| Pi2Trial {
            noise: (0..15).map(|_| pourlab::rng::normal(&mut rng, 30.0)).collect(),
            cost: CostTrace {
                per_step: (0..300).map(|t| ((t * (k + 1)) % 17) as f64 * 1e-3).collect(),
                terminal: 0.1 * k as f64,
            },
        })
        .collect();
    let cfg = Pi2Config::default();
    let w = vec![0.0; 15];
    c.bench_function("pi2_update_K7_T300_L15", |b| {
        b.iter(|| black_box(Pi2::delta(&basis, &w, &trials, &cfg).unwrap()))
    });

    // PI²-CMA: the same 7 rollouts plus one reused from other weights and noise levels
    use pourlab::learn::pi2_cma::{Pi2Cma, Pi2CmaConfig, Rollout};
    let rollout = |t: &Pi2Trial, base: f64, sigma: f64| Rollout {
        base: vec![base; 15],
        noise: t.noise.clone(),
        sigma: vec![sigma; 15],
        cost: t.cost.clone(),
    };
    let fresh: Vec<Rollout> = trials.iter().map(|t| rollout(t, 0.0, 40.0)).collect();
    let reused = vec![rollout(&trials[3], 5.0, 30.0)];
    let cma = Pi2CmaConfig::default();
    let sigma = vec![40.0; 15];
    c.bench_function("pi2_cma_update_K7_reuse1_T300_L15", |b| {
        b.iter(|| black_box(Pi2Cma::update(&cma, &basis, &w, &sigma, &fresh, &reused).unwrap()))
    });

    // the efficient learner's pool: 3 mirrored pairs (θ ± ε) and one reused rollout
    // (the mirror of trial k gets trial k + 3's costs: a pair whose sides differ)
    let mirrored: Vec<Rollout> = trials[..3]
        .iter()
        .enumerate()
        .flat_map(|(k, t)| {
            let mut minus = rollout(t, 0.0, 40.0);
            minus.noise.iter_mut().for_each(|e| *e = -*e);
            minus.cost = trials[k + 3].cost.clone();
            [rollout(t, 0.0, 40.0), minus]
        })
        .collect();
    c.bench_function("pi2_cma_update_K6_mirrored_reuse1_T300_L15", |b| {
        b.iter(|| black_box(Pi2Cma::update(&cma, &basis, &w, &sigma, &mirrored, &reused).unwrap()))
    });

    // PI^BB-CMA: 7 new and 7 reused samples of 15 weights, full covariance (eigen-clamped)
    use pourlab::learn::pibb_cma::{PiBBCma, PiBBCmaConfig, Sample};
    let cov = nalgebra::DMatrix::<f64>::from_diagonal_element(15, 15, 1600.0);
    let sample = |k: usize, shift: f64| {
        let x: Vec<f64> = trials[k].noise.iter().map(|e| e + shift).collect();
        let log_density = PiBBCma::log_density(&x, &[shift; 15], &cov).unwrap();
        Sample { x, log_density, cost: trials[k].cost.total() + shift }
    };
    let new: Vec<Sample> = (0..7).map(|k| sample(k, 0.0)).collect();
    let old: Vec<Sample> = (0..7).map(|k| sample(k, 3.0)).collect();
    let bb = PiBBCmaConfig::default();
    c.bench_function("pibb_cma_update_K7_reuse7_L15", |b| {
        b.iter(|| black_box(PiBBCma::update(&bb, &w, &cov, &new, &old).unwrap()))
    });

    // the GP goal model's update: its 24th observation (4 goal epochs of 6 explorations,
    // the efficient learner's), the posterior at the goals tried and at the trust region's
    // candidate grid (709 goals)
    use pourlab::learn::gp_goal::{GpGoal, GpGoalConfig};
    use pourlab::task::Range;
    let ranges = [Range::new(-0.40, -0.10), Range::new(-0.15, 0.05)];
    let mut gp = GpGoal::new(GpGoalConfig::default(), ranges, [-0.28, -0.05]).unwrap();
    for k in 0..23 {
        let goal = [-0.28 + 0.002 * (k % 7) as f64, -0.05 - 0.003 * (k % 5) as f64];
        gp.observe(goal, 100.0 + ((k * 37) % 29) as f64).unwrap();
        if k % 6 == 5 {
            gp.end_epoch().unwrap();
        }
    }
    c.bench_function("gp_goal_observe_n24", |b| {
        b.iter(|| {
            let mut g = gp.clone();
            black_box(g.observe([-0.27, -0.06], 120.0).unwrap())
        })
    });
}

fn learning_runs(c: &mut Criterion) {
    use pourlab::experiments::learning;
    let cfg = learning::pi2_combined(30.0, 10.0);
    c.bench_function("combined_run_pi2_9_epochs", |b| b.iter(|| black_box(learning::run(&cfg, 1, 0).unwrap())));
    let rows = learning::fig5_rows();
    let mut group = c.benchmark_group("fig5");
    group.sample_size(10);
    group.bench_function("fig5_grid_10_rows_x_20_runs_one_thread", |b| {
        b.iter(|| {
            for row in &rows {
                for r in 0..20 {
                    black_box(learning::run(&row.config, 1, r).unwrap());
                }
            }
        })
    });
    group.finish();
}

fn session_files(c: &mut Criterion) {
    use pourlab::session::config::{Policy, SessionConfig};
    use pourlab::session::file::SessionFile;
    use pourlab::session::machine::Session;
    use pourlab::session::protocol::{Event, OperatorEvent};
    use pourlab::session::sim::{Harness, headless_operator};
    // a 1000-trial session (125 epochs of 7 + 1) against the simulated devices
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 125;
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.save_hook = Some(Box::new(|_: &SessionFile| Ok(())));
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(usize::MAX);
    let file = h.session.to_file(h.now_s);
    assert_eq!(file.record.trials.len(), 1000);
    let text = file.to_ron().unwrap();
    eprintln!("1000-trial session file: {} bytes", text.len());
    let mut group = c.benchmark_group("session_1000_trials");
    group.sample_size(20);
    group.bench_function("autosave_serialise", |b| b.iter(|| black_box(h.session.to_file(1.0).to_ron().unwrap())));
    group.bench_function("load_parse", |b| b.iter(|| black_box(SessionFile::from_ron(&text).unwrap())));
    group.bench_function("load_parse_and_restore_learners", |b| {
        b.iter(|| black_box(SessionFile::from_ron(&text).unwrap().restore().unwrap()))
    });
    // the view model both UIs draw, every frame: target ≤ 1 ms
    let mut cache = pourlab::session::view::FieldCache::default();
    let opts = pourlab::session::view::ViewOptions::default();
    group.bench_function("session_view", |b| b.iter(|| black_box(h.session.view_cached(&opts, &mut cache))));
    // the same with the value field recomputed (after every trial that changes the learners)
    group.bench_function("session_view_with_new_value_field", |b| {
        let mut k = 0u64;
        b.iter(|| {
            k += 1;
            let opts = pourlab::session::view::ViewOptions { field_slice_phi_rad: Some(k as f64 * 1e-9), now_s: None };
            black_box(h.session.view_with(&opts))
        })
    });
    group.finish();
}

/// A smooth 3-DOF demonstration of `n` samples over 2 s (minimum-jerk moves plus bumps).
fn demo_3dof(n: usize) -> Vec<Vec<f64>> {
    (0..3)
        .map(|d| {
            (0..n)
                .map(|i| {
                    let s = i as f64 / (n - 1) as f64;
                    let mj = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
                    0.1 * d as f64 + 0.3 * mj + 0.05 * (std::f64::consts::PI * (d + 1) as f64 * s).sin().powi(2)
                })
                .collect()
        })
        .collect()
}

/// Fitting a 1001-sample 3-DOF demonstration with 20 kernels, and one 3-DOF rollout (T = 300,
/// L = 15): the README's fit and rollout rows.
fn fit_and_rollout(c: &mut Criterion) {
    use pourlab::dmp::{Basis, DmpParams, DmpState, DofRun, Rollout};
    use pourlab::lfd::{self, FitMethod};
    // fit: 1001 samples, 3 DOF, 20 kernels, least squares, with fit-demo's parameters
    // (τ = 1, dt = 2 ms, σ_D = 0.6 × the centre spacing in phase)
    let n = 1001;
    let span = 2.0;
    let x_end = (-0.1f64 * span).exp();
    let p = DmpParams {
        kernels: 20,
        steps: n,
        dt_s: span / (n - 1) as f64,
        sigma_d: 0.6 * (1.0 - x_end) / 19.0,
        ..DmpParams::simulation()
    };
    let demo = demo_3dof(n);
    let columns: Vec<(&str, &[f64])> =
        ["y", "z", "phi"].iter().copied().zip(demo.iter().map(|c| c.as_slice())).collect();
    // the whole fit: basis, derivatives, targets, regression, reproduction and RMS
    c.bench_function("fit_lsq_3dof_T1001_L20", |b| {
        b.iter(|| black_box(lfd::fit_set(black_box(&p), &columns, FitMethod::LeastSquares).unwrap()))
    });
    // the regression alone on a given basis: normal equations, factorisation with the
    // condition estimate, three right-hand sides
    let basis = Basis::new(&p).unwrap();
    let targets: Vec<Vec<f64>> = demo.iter().map(|c| lfd::target_forcing(&p, c, c[n - 1]).unwrap()).collect();
    c.bench_function("fit_lsq_3dof_T1001_L20_regression_only", |b| {
        b.iter(|| {
            let ls = lfd::LeastSquares::new(black_box(&basis)).unwrap();
            black_box(targets.iter().map(|f| ls.solve(&basis, f).unwrap()).collect::<Vec<_>>())
        })
    });
    // rollout: 3 DOF, T = 300, L = 15 (robot settings), DMP integration only
    let p = DmpParams::robot();
    let basis = Basis::new(&p).unwrap();
    let w: Vec<f64> = (0..15).map(|i| (i as f64 - 7.0) * 3.0).collect();
    let mut ws = Rollout::new(&basis, 3);
    c.bench_function("dmp_rollout_3dof_T300_L15", |b| {
        b.iter(|| {
            let runs: [DofRun<'_>; 3] = std::array::from_fn(|i| DofRun {
                start: DmpState::at_rest(0.1 * i as f64),
                goal: black_box(0.5),
                weights: &w,
                noise: None,
                accel_noise: None,
            });
            black_box(ws.run_dofs(&p, &basis, &runs).unwrap()[2])
        })
    });
}

/// Inverse kinematics of a 300-sample pour (5 s at 60 Hz: the start pose to a goal behind
/// the glass, tilting to 2.2 rad) on the PA-10 model, and the whole gate with the model.
fn kinematics(c: &mut Criterion) {
    use pourlab::kinematics::ArmModel;
    use pourlab::session::safety::{self, AxisLimits, Pose, SafetyLimits};
    let arm = ArmModel::pa10();
    let limits = SafetyLimits {
        max_speed: AxisLimits::new(10.0, 10.0, 100.0),
        max_accel: AxisLimits::new(1000.0, 1000.0, 10_000.0),
        arm: Some(Box::new(arm.clone())),
        ..SafetyLimits::default()
    };
    let from = Pose::new(-0.18, 0.10, 0.0);
    let t = safety::min_jerk_move(from, Pose::new(-0.30, -0.05, 2.2), 1.0 / 60.0, &limits, 1.0, 299.0 / 60.0);
    assert_eq!(t.samples.len(), 300);
    c.bench_function("ik_path_300_samples", |b| b.iter(|| black_box(arm.solve_path(black_box(&t.samples)))));
    c.bench_function("gate_with_joints_300_samples", |b| {
        b.iter(|| black_box(safety::check(black_box(t.clone()), &limits, from).is_ok()))
    });
}

criterion_group!(benches, fit_and_rollout, rollout_and_pour, pi2_update, learning_runs, session_files, kinematics);
criterion_main!(benches);
