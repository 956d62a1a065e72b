//! NAC's exploration is noise on the acceleration (RAS Appendix). These tests pin that
//! the noise the schedule draws for an exploration trial is the noise the rollout applies
//! — in the experiments' path (the pouring model) and in a session (the trajectory
//! uploaded to the robot) — and that, with it, NAC's natural gradient points towards the
//! optimum of a problem whose optimum is known.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::dmp::{Basis, DmpParams, DmpState, DofRun, Rollout};
use pourlab::learn::nac::{Nac, NacConfig, NacFisher};
use pourlab::learn::schedule::{Mode, Schedule, ScheduleConfig, ShapeConfig, Stage, TrialPlan};
use pourlab::learn::{Perturbation, ShapeLearner};
use pourlab::pouring::CostTrace;
use pourlab::rng;
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::Session;
use pourlab::session::protocol::{Command, Event, Motion, OperatorEvent, RobotCommand};
use pourlab::session::sim::{Harness, Logged, headless_operator};
use pourlab::task::{Evaluator, PourTask, TrialShape};

fn nac_config() -> ScheduleConfig {
    ScheduleConfig { shape: ShapeConfig::Nac(NacConfig::default()), epochs: 6, ..ScheduleConfig::default() }
}

fn acceleration_noise(plan: &TrialPlan) -> &[f64] {
    match &plan.perturbation[2] {
        Perturbation::Acceleration(xi) => xi,
        other => panic!("NAC exploration draws acceleration noise on φ, got {other:?}"),
    }
}

/// φ rolled out directly from the DMP with acceleration noise `xi` (or none).
fn phi_rollout(task: &PourTask, goal: f64, weights: &[f64], xi: Option<&[f64]>) -> Vec<f64> {
    let basis = Basis::new(&task.dmp).unwrap();
    let mut r = Rollout::new(&basis, 1);
    let run = DofRun { start: DmpState::at_rest(task.start[2]), goal, weights, noise: None, accel_noise: xi };
    r.run_dof(&task.dmp, &basis, 0, run).unwrap();
    r.tracks[0].position.clone()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Was broken: `Evaluator::roll` dropped `TrialShape::accel_noise`, so every NAC
/// exploration trial was the noise-free rollout. An exploration trial with σ_N = 10 must
/// differ from the noise-free trial, in trajectory and cost, and be exactly the rollout
/// with the noise the schedule drew (and hands to the learner).
#[test]
fn nac_exploration_noise_reaches_the_rollout() {
    let cfg = nac_config();
    let mut schedule = Schedule::new(cfg.clone(), 1, 0).unwrap();
    let mut ev = Evaluator::new(&cfg.task).unwrap();
    for k in 0..7 {
        let plan = schedule.plan().unwrap().clone();
        assert_eq!(plan.stage, Stage::Explore(k));
        let xi = acceleration_noise(&plan);
        assert!(xi.iter().any(|x| x.abs() > 1.0), "σ_N = 10 draws sizeable noise");

        let noisy_cost = ev.evaluate(&plan.shape()).unwrap();
        let noisy = ev.tracks().to_vec();
        let outcome = pourlab::learn::schedule::TrialOutcome::new(ev.cost().clone(), ev.pour().total_target());
        let w = &plan.weights;
        let plain_cost = ev.evaluate(&TrialShape::plain(plan.goal, [&w[0], &w[1], &w[2]])).unwrap();
        let plain = ev.tracks().to_vec();

        // the consumer (the rollout) applied exactly the noise that was drawn
        let expected = phi_rollout(&cfg.task, plan.goal[2], &w[2], Some(xi));
        let off = max_abs_diff(&noisy[2].position, &expected);
        assert!(off == 0.0, "trial {k}: φ is {off} rad off the rollout with the drawn noise");
        let off = max_abs_diff(&plain[2].position, &phi_rollout(&cfg.task, plan.goal[2], &w[2], None));
        assert!(off == 0.0, "trial {k}: the noise-free φ is {off} rad off the noise-free rollout");
        let diff = max_abs_diff(&noisy[2].position, &plain[2].position);
        assert!(diff > 1e-3, "trial {k}: the noisy φ differs from the noise-free one by only {diff} rad");
        assert_ne!(noisy_cost, plain_cost, "trial {k}: the noise changes the cost");
        // y and z carry no noise in the combined set-up
        for dof in 0..2 {
            assert!(max_abs_diff(&noisy[dof].position, &plain[dof].position) == 0.0, "DOF {dof} carries no noise");
        }
        schedule.report(Some(&outcome)).unwrap();
    }
}

/// How well NAC's natural gradient points towards a known optimum, with the Fisher matrix
/// of `reading` and `kernels` kernels: a linear problem (φ's rollout is linear in the
/// weights, the cost per step is `(φ_t − φ*_t)²` with `φ*` the rollout of known weights
/// `ω*`), K = 7 exploration trials rolled out through the [`Evaluator`] (the path every
/// experiment and session uses), 20 seeds. Returns the mean cosine of the gradient with
/// `ω* − ω` and how many of the 20 point towards `ω*`.
fn direction_towards_the_optimum(kernels: usize, reading: NacFisher) -> (f64, usize) {
    // the simulated task's DMP (T = 120, σ_D = 0.005)
    let dmp = DmpParams { kernels, ..DmpParams::simulation() };
    let task = PourTask { dmp: dmp.clone(), ..PourTask::simulation() };
    let basis = Basis::new(&dmp).unwrap();
    let mut ev = Evaluator::new(&task).unwrap();
    let goal = [task.start[0], task.start[1], 2.0];
    let zero = vec![0.0; dmp.kernels];
    let optimum: Vec<f64> = if kernels == 4 {
        vec![40.0, -60.0, 80.0, -20.0]
    } else {
        (0..kernels).map(|l| 60.0 * (1.3 * l as f64 + 0.5).sin()).collect()
    };
    let w0 = vec![0.0; dmp.kernels];
    ev.roll(&TrialShape::plain(goal, [&zero, &zero, &optimum])).unwrap();
    let target = ev.tracks()[2].position.clone();
    let cost_of = |phi: &[f64]| CostTrace {
        per_step: phi.iter().zip(&target).map(|(p, t)| (p - t) * (p - t)).collect(),
        terminal: 0.0,
    };
    let towards: Vec<f64> = optimum.iter().zip(&w0).map(|(o, w)| o - w).collect();
    let cosine = |a: &[f64], b: &[f64]| {
        let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        let n = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        dot / (n(a) * n(b)).max(f64::MIN_POSITIVE)
    };
    let seeds = 20;
    let mut total = 0.0;
    let mut positive = 0;
    let cfg = NacConfig { fisher: reading, ..NacConfig::default() };
    for seed in 0..seeds {
        let mut nac = Nac::new(cfg.clone(), &dmp, w0.clone()).unwrap();
        let mut rng = rng::stream(7, seed, 0);
        for _ in 0..cfg.trials {
            let p = nac.explore(&mut rng, dmp.steps);
            let plan = TrialPlan {
                index: 0,
                epoch: 0,
                stage: Stage::Explore(0),
                goal,
                weights: [zero.clone(), zero.clone(), w0.clone()],
                perturbation: [Perturbation::None, Perturbation::None, p.clone()],
            };
            ev.roll(&plan.shape()).unwrap();
            let cost = cost_of(&ev.tracks()[2].position);
            nac.observe_explore(&p, Some(&cost));
        }
        nac.end_exploration(&basis).unwrap();
        let g = nac.gradient().unwrap();
        let c = cosine(g, &towards);
        total += c;
        positive += usize::from(c > 0.0);
    }
    (total / seeds as f64, positive)
}

/// With the noise reaching the rollout, the natural gradient points towards the known
/// optimum at 4 kernels for every reading of the Fisher matrix (with the noise dropped,
/// the bug this guards against, all trials are equal and the gradient is zero: mean cosine
/// −0.0007, a coin toss per seed). At the experiments' 15 kernels with K = 7 trials the
/// direction is measured and printed for each reading; the bounds pin the figures the
/// README quotes (mean cosine, positives out of 20).
#[test]
fn nac_natural_gradient_points_towards_the_known_optimum() {
    let mut table = Vec::new();
    for kernels in [4, 15] {
        for reading in NacFisher::ALL {
            let (mean, positive) = direction_towards_the_optimum(kernels, reading);
            eprintln!("L = {kernels:2}  {:45}  mean cosine {mean:+.2}  positive {positive}/20", reading.name());
            table.push((kernels, reading, mean, positive));
        }
    }
    // measured (seeded, so exact): mean cosine, positives out of 20
    //   L = 4:  Σ ηηᵀ +0.59 20/20   Σ ηδᵀ +0.12 11/20   episodic +0.73 20/20
    //   L = 15: Σ ηηᵀ +0.09 13/20   Σ ηδᵀ +0.05 10/20   episodic +0.29 20/20
    // The printed Σ ηδᵀ in steps 9–11 fails even at 4 kernels; only the episodic
    // regression keeps a sound direction at the experiments' 15 kernels.
    for (kernels, reading, mean, positive) in table {
        let ok = match (kernels, reading) {
            (4, NacFisher::BaselineRegression) => mean > 0.5 && positive == 20,
            (4, NacFisher::EpisodicRegression) => mean > 0.6 && positive == 20,
            (15, NacFisher::EpisodicRegression) => mean > 0.2 && positive >= 18,
            // no better than a coin toss in sign
            (_, NacFisher::Printed) | (15, NacFisher::BaselineRegression) => mean < 0.2 && positive <= 14,
            _ => unreachable!(),
        };
        assert!(ok, "L = {kernels}, {reading:?}: mean cosine {mean}, {positive}/20 positive");
    }
}

/// End to end in a session: every NAC exploration trial uploaded to the (simulated) robot
/// is the rollout with the acceleration noise of the plan the learner is told about, not
/// the noise-free trajectory.
#[test]
fn nac_session_uploads_the_noisy_trajectory_the_learner_fits() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.shape = ShapeConfig::Nac(NacConfig::default());
    cfg.schedule.mode = Mode::Combined;
    cfg.schedule.epochs = 1;
    cfg.sim.false_zero_one_in = 0;
    let task = cfg.schedule.task.clone();
    let phi_limit = task.workspace.phi_rad;
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    let mut seen = 0;
    let mut checked = 0;
    while checked < 7 {
        assert!(h.run(1) > 0, "the session stopped after {checked} exploration uploads");
        let uploads: Vec<(usize, Vec<[f64; 4]>)> = h.log[seen..]
            .iter()
            .filter_map(|l| match l {
                Logged::Command(
                    _,
                    Command::Robot(RobotCommand::Upload { motion: Motion::Trial(n), trajectory, .. }),
                ) => Some((*n, trajectory.samples().to_vec())),
                _ => None,
            })
            .collect();
        seen = h.log.len();
        for (n, samples) in uploads {
            // the pending plan is the one the schedule reports to the learner
            let mut schedule = h.session.schedule().clone();
            let attempt = schedule.pending_attempt();
            let plan = schedule.plan_attempt(attempt).unwrap().clone();
            assert_eq!(plan.index, n);
            let Stage::Explore(_) = plan.stage else { continue };
            let xi = acceleration_noise(&plan);
            let uploaded: Vec<f64> = samples.iter().map(|s| s[3]).collect();
            let noisy: Vec<f64> = phi_rollout(&task, plan.goal[2], &plan.weights[2], Some(xi))
                .iter()
                .map(|p| phi_limit.clamp(*p))
                .collect();
            let plain: Vec<f64> =
                phi_rollout(&task, plan.goal[2], &plan.weights[2], None).iter().map(|p| phi_limit.clamp(*p)).collect();
            let off = max_abs_diff(&uploaded, &noisy);
            assert!(off == 0.0, "trial {n}: the uploaded φ is {off} rad off the rollout with the plan's noise");
            let diff = max_abs_diff(&uploaded, &plain);
            assert!(diff > 1e-3, "trial {n}: uploaded φ differs from the noise-free one by only {diff} rad");
            checked += 1;
        }
    }
}
