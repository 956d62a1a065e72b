//! Degenerate input never produces NaN weights or a panic: random costs (including NaN,
//! infinity and all-equal), single trials, zero noise (singular Fisher matrix).

use pourlab::dmp::{Basis, DmpParams};
use pourlab::learn::gp_goal::{GpGoal, GpGoalConfig};
use pourlab::learn::nac::{Nac, NacConfig};
use pourlab::learn::pi2::{Pi2, Pi2Config};
use pourlab::learn::pi2_cma::{Pi2Cma, Pi2CmaConfig};
use pourlab::learn::pibb::{PiBB, PiBBConfig};
use pourlab::learn::pibb_cma::{CovarianceUpdate, PiBBCma, PiBBCmaConfig};
use pourlab::learn::power::{Power, PowerConfig};
use pourlab::learn::schedule::{
    GoalLearning, Mode, RestartFromBest, Schedule, ScheduleConfig, ShapeConfig, Stage, TrialOutcome,
};
use pourlab::learn::vfa::{GoalDim, Vfa, VfaConfig};
use pourlab::learn::{Perturbation, ShapeLearner};
use pourlab::pouring::CostTrace;
use pourlab::rng;
use pourlab::task::Range;
use proptest::prelude::*;

const T: usize = 12;

fn cost_value() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(0.0), Just(1.0), 0.0..10.0f64]
}

fn costs() -> impl Strategy<Value = Vec<(Vec<f64>, f64, bool)>> {
    proptest::collection::vec((proptest::collection::vec(cost_value(), T), cost_value(), any::<bool>()), 0..9)
}

fn basis() -> Basis {
    Basis::new(&DmpParams { steps: T, kernels: 4, ..DmpParams::simulation() }).unwrap()
}

fn learners() -> Vec<Box<dyn ShapeLearner>> {
    let p = DmpParams { steps: T, kernels: 4, ..DmpParams::simulation() };
    let w = vec![0.5, -0.5, 1.0, 0.0];
    vec![
        Box::new(Pi2::new(Pi2Config::default(), w.clone()).unwrap()),
        Box::new(Nac::new(NacConfig { probes: 3, ..NacConfig::default() }, &p, w.clone()).unwrap()),
        Box::new(Power::new(PowerConfig::default(), w.clone()).unwrap()),
        Box::new(PiBB::new(PiBBConfig::default(), w.clone()).unwrap()),
        Box::new(PiBBCma::new(PiBBCmaConfig::default(), w.clone()).unwrap()),
        Box::new(Pi2Cma::new(Pi2CmaConfig::default(), w.clone()).unwrap()),
        Box::new(Pi2Cma::new(Pi2CmaConfig::mirrored_pairs(), w).unwrap()),
    ]
}

proptest! {
    #[test]
    fn shape_learners_never_produce_nan_weights(trials in costs(), seed in any::<u64>(), zero_noise in any::<bool>()) {
        let b = basis();
        for mut l in learners() {
            let before = l.weights().to_vec();
            let mut rng = rng::seeded(seed);
            for (per_step, terminal, rejected) in &trials {
                let mut p = l.explore(&mut rng, T);
                if zero_noise {
                    p = match p {
                        Perturbation::LeadingKernel(v) => Perturbation::LeadingKernel(vec![0.0; v.len()]),
                        Perturbation::Weights(v) => Perturbation::Weights(vec![0.0; v.len()]),
                        Perturbation::Acceleration(v) => Perturbation::Acceleration(vec![0.0; v.len()]),
                        Perturbation::None => Perturbation::None,
                    };
                }
                let c = CostTrace { per_step: per_step.clone(), terminal: *terminal };
                l.observe_explore(&p, if *rejected { None } else { Some(&c) });
            }
            let result = l.end_exploration(&b);
            for d in 0..l.layout().probe {
                let c = CostTrace { per_step: vec![0.1 * d as f64; T], terminal: 0.0 };
                l.observe_probe(d, Some(&c));
            }
            let _ = l.end_probing();
            l.end_epoch();
            prop_assert!(l.weights().iter().all(|w| w.is_finite()), "{:?}: {:?}", l.method(), l.weights());
            if result.is_err() {
                prop_assert_eq!(l.weights(), &before[..], "{:?} changed weights on error", l.method());
            }
        }
    }

    #[test]
    fn vfa_stays_finite_and_in_bounds(rewards in proptest::collection::vec(cost_value(), 1..40), seed in any::<u64>()) {
        let dims = vec![GoalDim { range: Range::new(-0.4, -0.1), scale: 1.0 }, GoalDim { range: Range::new(-0.15, 0.15), scale: 1.0 }];
        let mut v = Vfa::new(VfaConfig::default(), dims.clone(), &[-0.2, 0.0]).unwrap();
        let mut rng = rng::seeded(seed);
        for (i, r) in rewards.iter().enumerate() {
            let g = v.current().to_vec();
            v.observe(&g, *r, &mut rng);
            if i % 7 == 6 {
                v.end_epoch();
            }
            prop_assert!(v.theta().iter().all(|t| t.is_finite()));
            let c = v.current();
            prop_assert!(dims[0].range.contains(c[0]) && dims[1].range.contains(c[1]));
        }
    }

    #[test]
    fn schedule_survives_any_outcome_sequence(
        outcomes in proptest::collection::vec(prop_oneof![Just(None), cost_value().prop_map(Some)], 1..60),
        method in 0usize..7,
        mode in 0usize..5,
        goal_learner in 0usize..3,
    ) {
        let shape = match method {
            0 => ShapeConfig::Pi2(Pi2Config::default()),
            1 => ShapeConfig::Nac(NacConfig::default()),
            2 => ShapeConfig::Power(PowerConfig::default()),
            3 => ShapeConfig::PiBB(PiBBConfig::default()),
            4 => ShapeConfig::PiBBCma(PiBBCmaConfig::default()),
            5 => ShapeConfig::Pi2Cma(Pi2CmaConfig::default()),
            _ => ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs()),
        };
        let mode = [Mode::Combined, Mode::GoalThenShape, Mode::ShapeOnly, Mode::GoalOnly, Mode::Redundant][mode];
        // the 2-D goal by CMA or by the GP model instead of the VFA where the mode has one
        let two_d = matches!(mode, Mode::Combined | Mode::GoalThenShape | Mode::GoalOnly);
        // every epoch explores as many trials as the shape learner does (goal-only ones too),
        // so that the goal by CMA can learn from all of them
        let explore_trials = match &shape { ShapeConfig::Nac(n) => n.trials, s => s.trials_per_epoch() - 1 };
        let goal_learning = match goal_learner {
            1 if two_d => GoalLearning::Cma(PiBBCmaConfig { sigma: 0.02, sigma_min: 0.002, sigma_max: 0.05, trials: explore_trials, ..PiBBCmaConfig::default() }),
            2 if two_d => GoalLearning::Gp(GpGoalConfig::default()),
            _ => GoalLearning::Vfa,
        };
        let cfg = ScheduleConfig { shape, mode, epochs: 3, explore_trials, goal_learning, ..ScheduleConfig::default() };
        let mut s = Schedule::new(cfg, 1, 0).unwrap();
        let steps = s.config().task.dmp.steps;
        for o in &outcomes {
            if s.plan().is_none() {
                break;
            }
            let outcome = o.map(|c| TrialOutcome::new(CostTrace { per_step: vec![c / steps as f64; steps], terminal: c }, 1.0 - c / 10.0));
            s.report(outcome.as_ref()).unwrap();
            prop_assert!(s.weights().iter().flatten().all(|w| w.is_finite()));
            let g = s.best_goal();
            prop_assert!(g.iter().all(|v| v.is_finite()) && s.config().task.workspace.clamp(g) == g, "{g:?}");
        }
    }

    /// The GP goal learner, whatever the rewards (equal, huge, repeated at one goal) and
    /// epochs: its goals stay in the box, the next one within the trust radius of the best,
    /// the best one of the goals it saw, and the posterior finite with σ in [0, 1].
    #[test]
    fn gp_goals_stay_in_the_box_and_the_trust_region(
        trials in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, prop_oneof![Just(1.0), -1e6f64..1e6], any::<bool>()), 1..40),
        radius in 0.005f64..0.05,
        forget in 0.05f64..1.0,
    ) {
        let ranges = [pourlab::task::Range::new(-0.30, -0.26), pourlab::task::Range::new(-0.08, -0.03)];
        let cfg = GpGoalConfig { radius_m: radius, forget, ..GpGoalConfig::default() };
        let mut gp = GpGoal::new(cfg, ranges, [-0.28, -0.05]).unwrap();
        for (u, v, reward, end) in trials {
            let goal = [-0.30 + 0.04 * u, -0.08 + 0.05 * v];
            gp.observe(goal, reward).unwrap();
            if end {
                gp.end_epoch().unwrap();
            }
            let (next, best) = (gp.current(), gp.best());
            for g in [next, best] {
                prop_assert!(ranges[0].contains(g[0]) && ranges[1].contains(g[1]), "{g:?}");
            }
            prop_assert!(gp.observations().iter().any(|o| o.goal == best));
            let d = ((next[0] - best[0]).powi(2) + (next[1] - best[1]).powi(2)).sqrt();
            prop_assert!(d <= radius * (1.0 + 1e-6), "{d} > {radius}");
            let (m, sd) = gp.predict(next).unwrap();
            prop_assert!(m.is_finite() && (0.0..=1.0).contains(&sd), "{m} {sd}");
        }
    }

    /// With restart on, after every epoch whose test was read the weights are the best
    /// test's, its cost is the lowest test so far, and once goal learning has ended the
    /// goal is the best test's: whatever the outcomes (rejected, NaN, ties), the mode, the
    /// shape learner and the goal learner (VFA, CMA or GP).
    #[test]
    fn restart_always_leaves_the_best_tests_weights(
        outcomes in proptest::collection::vec(prop_oneof![Just(None), cost_value().prop_map(Some)], 1..80),
        method in 0usize..3,
        mode in 0usize..5,
        goal_learner in 0usize..3,
    ) {
        let shape = match method {
            0 => ShapeConfig::Pi2(Pi2Config::default()),
            1 => ShapeConfig::Power(PowerConfig::default()),
            _ => ShapeConfig::Pi2Cma(Pi2CmaConfig::default()),
        };
        let mode = [Mode::Combined, Mode::GoalThenShape, Mode::ShapeOnly, Mode::GoalOnly, Mode::Redundant][mode];
        let two_d = matches!(mode, Mode::Combined | Mode::GoalThenShape | Mode::GoalOnly);
        let goal_learning = match goal_learner {
            1 if two_d => GoalLearning::Cma(PiBBCmaConfig { sigma: 0.02, sigma_min: 0.002, sigma_max: 0.05, trials: 7, ..PiBBCmaConfig::default() }),
            2 if two_d => GoalLearning::Gp(GpGoalConfig::default()),
            _ => GoalLearning::Vfa,
        };
        let cfg = ScheduleConfig {
            shape, mode, epochs: 6, goal_epochs: 3, goal_learning, restart: RestartFromBest::WeightsAndFinalGoal, ..ScheduleConfig::default()
        };
        let mut s = Schedule::new(cfg, 2, 0).unwrap();
        let steps = s.config().task.dmp.steps;
        let mut lowest = f64::INFINITY;
        for o in &outcomes {
            let Some(plan) = s.plan() else { break };
            let is_test = plan.stage == Stage::Test;
            let outcome = o.map(|c| TrialOutcome::new(CostTrace { per_step: vec![c / steps as f64; steps], terminal: c }, 1.0 - c / 10.0));
            s.report(outcome.as_ref()).unwrap();
            let Some(best) = s.best_test() else { continue };
            let read = outcome.as_ref().map(|o| o.cost.total()).filter(|c| c.is_finite());
            if is_test && let Some(c) = read {
                lowest = lowest.min(c);
                prop_assert_eq!(&s.weights(), &best.weights);
            }
            prop_assert_eq!(best.cost, lowest);
            if s.epoch() >= 3 && is_test {
                prop_assert_eq!(s.best_goal(), best.goal);
            }
        }
    }

    /// Whatever the costs and however many epochs, PI^BB-CMA's covariance stays symmetric
    /// positive definite with every eigenvalue between σ_min² and σ_max², and PI²-CMA's σ
    /// stays in [σ_min, σ_max].
    #[test]
    fn adapted_noise_stays_positive_definite_and_bounded(
        epochs in proptest::collection::vec(proptest::collection::vec((cost_value(), any::<bool>()), 0..9), 1..6),
        seed in any::<u64>(),
        covariance in 0usize..3,
        reuse in 0usize..4,
    ) {
        let b = basis();
        let covariance = [CovarianceUpdate::Off, CovarianceUpdate::Diagonal, CovarianceUpdate::Full][covariance];
        let bb_cfg = PiBBCmaConfig { covariance, reuse, sigma: 5.0, sigma_min: 0.5, sigma_max: 8.0, ..PiBBCmaConfig::default() };
        let pi2_cfg = Pi2CmaConfig { reuse, sigma: 5.0, sigma_min: 0.5, sigma_max: 8.0, ..Pi2CmaConfig::default() };
        let mut bb = PiBBCma::new(bb_cfg, vec![0.5, -0.5, 1.0, 0.0]).unwrap();
        let mut p2 = Pi2Cma::new(pi2_cfg, vec![0.5, -0.5, 1.0, 0.0]).unwrap();
        let mut rng = rng::seeded(seed);
        for trials in &epochs {
            for (j, rejected) in trials {
                let c = CostTrace { per_step: vec![j / T as f64; T], terminal: *j };
                let c = if *rejected { None } else { Some(&c) };
                let p = bb.explore(&mut rng, T);
                bb.observe_explore(&p, c);
                let p = p2.explore(&mut rng, T);
                p2.observe_explore(&p, c);
            }
            let _ = bb.end_exploration(&b);
            let _ = p2.end_exploration(&b);
            let cov = bb.covariance();
            prop_assert!((&cov - cov.transpose()).amax() <= 1e-9 * cov.amax());
            let eig = cov.clone().symmetric_eigen().eigenvalues;
            prop_assert!(eig.iter().all(|v| *v >= 0.25 * (1.0 - 1e-9) && *v <= 64.0 * (1.0 + 1e-9)), "{eig:?}");
            prop_assert!(cov.cholesky().is_some());
            prop_assert!(p2.sigmas().iter().all(|s| (0.5..=8.0).contains(s)), "{:?}", p2.sigmas());
            prop_assert!(bb.weights().iter().chain(p2.weights()).all(|w| w.is_finite()));
        }
    }
}
