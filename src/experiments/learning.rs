//! Learning experiments in the pouring model: one run = one [`Schedule`] driven to the
//! end against the simulator. The figure definitions (fig4, fig5 rows, compare, hoap3)
//! are configurations of the same runner.

use serde::{Deserialize, Serialize};

use crate::dmp::Track;
use crate::learn::gp_goal::GpGoalConfig;
use crate::learn::nac::NacConfig;
use crate::learn::pi2::Pi2Config;
use crate::learn::pi2_cma::Pi2CmaConfig;
use crate::learn::pibb::PiBBConfig;
use crate::learn::pibb_cma::PiBBCmaConfig;
use crate::learn::power::PowerConfig;
use crate::learn::schedule::{
    GoalLearning, Mode, RestartFromBest, Schedule, ScheduleConfig, ScheduleError, ShapeConfig, TrialOutcome,
    TrialRecord,
};
use crate::learn::vfa::VfaConfig;
use crate::task::{DOFS, Evaluator, TrialShape};

/// Everything one run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunResult {
    /// Every trial, in order.
    pub trials: Vec<TrialRecord>,
    /// Test cost of each epoch (`None` = missing).
    pub epoch_tests: Vec<Option<f64>>,
    /// Noise-free trajectories (y, z, φ positions) before learning.
    pub before: Vec<Track>,
    /// Noise-free trajectories after learning (best goal, final weights).
    pub after: Vec<Track>,
    /// The goal `(y, z, φ)` the schedule held best at the end (m, m, rad); `after` is run to it.
    pub final_goal: [f64; DOFS],
    /// Noise-free kernel weights of each DOF at the end (the fixed ones for DOFs not learned).
    pub final_weights: [Vec<f64>; DOFS],
    /// The goal learner at the end (value function, path of goals), if goals were learned.
    pub vfa: Option<crate::learn::vfa::Vfa>,
    /// Learner updates that were skipped (degenerate epochs), with the reason.
    pub skipped_updates: Vec<String>,
}

/// Runs one learning run in the pouring model.
pub fn run(cfg: &ScheduleConfig, seed: u64, run: u64) -> Result<RunResult, ScheduleError> {
    let mut schedule = Schedule::new(cfg.clone(), seed, run)?;
    let mut ev = Evaluator::new(&cfg.task)?;
    let w0 = cfg.initial_weights.clone();
    ev.roll(&TrialShape::plain(cfg.task.workspace.clamp(cfg.task.initial_goal), [&w0[0], &w0[1], &w0[2]]))?;
    let before = ev.tracks().to_vec();
    let mut skipped_updates = Vec::new();
    while let Some(plan) = schedule.plan() {
        let plan = plan.clone();
        ev.evaluate(&plan.shape())?;
        let outcome = TrialOutcome {
            cost: ev.cost().clone(),
            reward: ev.pour().total_target(),
            poured_per_step: Some(ev.pour().target.clone()),
        };
        let rep = schedule.report(Some(&outcome))?;
        skipped_updates.extend(rep.skipped.iter().map(|e| e.to_string()));
    }
    let final_goal = schedule.best_goal();
    let final_weights = schedule.weights();
    ev.roll(&TrialShape::plain(final_goal, [&final_weights[0], &final_weights[1], &final_weights[2]]))?;
    Ok(RunResult {
        trials: schedule.history().to_vec(),
        epoch_tests: schedule.epoch_tests().to_vec(),
        before,
        after: ev.tracks().to_vec(),
        final_goal,
        final_weights,
        vfa: schedule.vfa().cloned(),
        skipped_updates,
    })
}

/// PI² combined learning with σ_P and γ_P.
pub fn pi2_combined(sigma: f64, gamma: f64) -> ScheduleConfig {
    ScheduleConfig {
        shape: ShapeConfig::Pi2(Pi2Config { sigma, gamma, ..Pi2Config::default() }),
        ..ScheduleConfig::default()
    }
}

/// One row of RAS Fig. 5 (rows 1–8 as in the paper, 9 = σ_P 10, 10 = γ_P 15).
#[derive(Debug, Clone, PartialEq)]
pub struct Fig5Row {
    /// Row number 1–10 (1–8 as in the paper); the findings call the set-up `row<N>`.
    pub row: usize,
    /// Label naming the parameters.
    pub label: String,
    /// The schedule this row runs: learner, σ_P and γ_P, mode and epochs.
    pub config: ScheduleConfig,
    /// Epochs after which the histograms are taken.
    pub snapshots: [usize; 3],
}

/// The ten rows of the fig5 experiment.
pub fn fig5_rows() -> Vec<Fig5Row> {
    let row = |row: usize, label: &str, config: ScheduleConfig| Fig5Row {
        row,
        label: label.into(),
        config,
        snapshots: [3, 6, 9],
    };
    vec![
        row(1, "PI2 sigma=30 gamma=1", pi2_combined(30.0, 1.0)),
        row(2, "PI2 sigma=80 gamma=1", pi2_combined(80.0, 1.0)),
        row(3, "PI2 sigma=130 gamma=1", pi2_combined(130.0, 1.0)),
        row(4, "PI2 sigma=30 gamma=3", pi2_combined(30.0, 3.0)),
        row(5, "PI2 sigma=30 gamma=10", pi2_combined(30.0, 10.0)),
        row(
            6,
            "goal then shape (4+5 epochs) sigma=30 gamma=10",
            ScheduleConfig { mode: Mode::GoalThenShape, goal_epochs: 4, ..pi2_combined(30.0, 10.0) },
        ),
        Fig5Row {
            row: 7,
            label: "NAC sigma_N=10 gamma_N in [0.1,1]".into(),
            config: ScheduleConfig {
                shape: ShapeConfig::Nac(NacConfig::default()),
                epochs: 6,
                goal_epochs: 6,
                ..ScheduleConfig::default()
            },
            snapshots: [2, 4, 6],
        },
        row(8, "redundant sigma=3/3/30 gamma=10", ScheduleConfig { mode: Mode::Redundant, ..pi2_combined(30.0, 10.0) }),
        row(9, "PI2 sigma=10 gamma=1", pi2_combined(10.0, 1.0)),
        row(10, "PI2 sigma=30 gamma=15", pi2_combined(30.0, 15.0)),
    ]
}

/// fig4 panels: A = combined (goal y, z + shape φ), C = redundant.
pub fn fig4_panels() -> Vec<(&'static str, ScheduleConfig)> {
    vec![("A", pi2_combined(30.0, 10.0)), ("C", ScheduleConfig { mode: Mode::Redundant, ..pi2_combined(30.0, 10.0) })]
}

/// Shape learners compared on the combined task (same seeds).
pub fn compare_methods() -> Vec<(&'static str, ScheduleConfig)> {
    let base = ScheduleConfig::default();
    vec![
        ("pi2", pi2_combined(30.0, 10.0)),
        ("nac", ScheduleConfig { shape: ShapeConfig::Nac(NacConfig::default()), epochs: 6, ..base.clone() }),
        ("power", ScheduleConfig { shape: ShapeConfig::Power(PowerConfig::default()), ..base.clone() }),
        ("pibb", ScheduleConfig { shape: ShapeConfig::PiBB(PiBBConfig::default()), ..base }),
    ]
}

/// The name of the sample-efficient learner in `compare`, the robot figure and the
/// README.
pub const EFFICIENT: &str = "pi2-cma";

/// The goal learning of the sample-efficient learner: the papers' VFA (RAS §2.4.1, the
/// same rules and kernels) with a step of 1.1 cm instead of 2.2 cm, a random step with
/// probability 0.27 instead of 0.5, μ 0.68 instead of 0.7, smoothing c from 1.0 instead
/// of 1.5 and a step that shrinks by 0.94 instead of 0.85 per epoch: chosen with the
/// shape learner's parameters (README, "Fewer pours").
pub fn efficient_vfa() -> VfaConfig {
    VfaConfig { step_m: 0.011, random_p: 0.27, mu: 0.68, smoothing: 1.0, step_decay: 0.94, ..VfaConfig::default() }
}

/// `base` made the sample-efficient learner: PI²-CMA (see [`crate::learn::pi2_cma`]) with
/// [`Pi2CmaConfig::mirrored_pairs`] (6 mirrored explorations per epoch), goals by the VFA
/// of [`efficient_vfa`] for 7 epochs instead of 6, [`RestartFromBest::WeightsAndFinalGoal`]
/// and sequential selection ([`SEQUENTIAL_RATIO`]). The trial budget stays `base`'s when every
/// epoch of `base` learns a shape (Combined, ShapeOnly, Redundant: the modes without
/// goal-only epochs): the epochs become the most whose trials fit in `base`'s, at least 1
/// (the papers' 9 epochs of 8 trials = 72 become 10 of 7 = 70). The VFA and σ parameters
/// were chosen by a random search on seeds 1 and 11–19 (20 runs each), the pick checked on
/// seeds 21–30; mirroring and 6 trials were then chosen on the same tuning seeds; seeds
/// 2–5 are held out (`examples/learner_seeds.rs`). The task stays `base`'s.
pub fn efficient(base: ScheduleConfig) -> ScheduleConfig {
    let shape = ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs());
    ScheduleConfig {
        epochs: epochs_within(&base, &shape),
        shape,
        goal_epochs: 7,
        vfa: efficient_vfa(),
        restart: RestartFromBest::WeightsAndFinalGoal,
        sequential_ratio: SEQUENTIAL_RATIO,
        ..base
    }
}

/// The most epochs of `shape` whose trials fit in `base`'s (its epochs × its trials per
/// epoch), at least 1.
fn epochs_within(base: &ScheduleConfig, shape: &ShapeConfig) -> usize {
    (base.epochs * base.shape.trials_per_epoch() / shape.trials_per_epoch()).max(1)
}

/// The sample-efficient learner's sequential selection
/// ([`ScheduleConfig::sequential_ratio`]): an epoch's exploration ends after a pair of
/// observed explorations (in PI²-CMA a mirrored pair) whose cheaper rollout cost less than
/// 0.4 × the best test's; chosen on the tuning seeds from 0.2–1.0 (README, "Fewer pours").
pub const SEQUENTIAL_RATIO: f64 = 0.4;

/// The sample-efficient learner on the combined task ([`efficient`] of the default).
pub fn efficient_combined() -> ScheduleConfig {
    efficient(ScheduleConfig::default())
}

/// `compare`'s learners: the four of [`compare_methods`], then PI²-CMA and its ablations
/// (mirroring off, sequential selection off, noise adaptation off, reuse off, restart and
/// with it sequential selection off, the papers' goal learning instead of its own), the
/// paper's PI² with PI²-CMA's goal learning and restart, PI^BB-CMA (the black-box learner
/// with a full covariance, the same goal learning and restart) and PI²-CMA with the goal
/// learned by CMA
/// instead of VFA, and with the goal by the GP model ([`efficient_goal_by_gp`]); same seeds, every row but NAC's (6 epochs of 7 explorations and 10
/// probes, 102 trials) within the papers' 72 trials.
pub fn efficient_methods() -> Vec<(&'static str, ScheduleConfig)> {
    let pi2_cma = |f: fn(&mut Pi2CmaConfig)| {
        let mut c = Pi2CmaConfig::mirrored_pairs();
        f(&mut c);
        ScheduleConfig { shape: ShapeConfig::Pi2Cma(c), ..efficient_combined() }
    };
    // another shape learner with the efficient learner's goal learning and restart (not its
    // sequential selection), its epochs set to the papers' budget of trials
    let with_shape = |shape: ShapeConfig| ScheduleConfig {
        epochs: epochs_within(&ScheduleConfig::default(), &shape),
        shape,
        sequential_ratio: 0.0,
        ..efficient_combined()
    };
    let trials = Pi2CmaConfig::mirrored_pairs().trials;
    let goal_cma =
        PiBBCmaConfig { sigma: 0.02, sigma_min: 0.002, sigma_max: 0.05, reuse: 0, trials, ..PiBBCmaConfig::default() };
    let papers = ScheduleConfig::default();
    let mut methods = compare_methods();
    methods.push((EFFICIENT, efficient_combined()));
    methods.push(("pi2-cma, no mirroring", pi2_cma(|c| c.mirrored = false)));
    methods
        .push(("pi2-cma, no sequential selection", ScheduleConfig { sequential_ratio: 0.0, ..efficient_combined() }));
    methods.push(("pi2-cma, no adaptation", pi2_cma(|c| c.adapt = false)));
    methods.push(("pi2-cma, no reuse", pi2_cma(|c| c.reuse = 0)));
    // sequential selection compares with the best test, which only the restart keeps
    methods.push((
        "pi2-cma, no restart",
        ScheduleConfig { restart: RestartFromBest::Off, sequential_ratio: 0.0, ..efficient_combined() },
    ));
    methods.push((
        "pi2-cma, the papers' goal learning",
        ScheduleConfig { vfa: papers.vfa.clone(), goal_epochs: papers.goal_epochs, ..efficient_combined() },
    ));
    methods.push(("pi2 with pi2-cma's goal learning and restart", with_shape(pi2_combined(30.0, 10.0).shape)));
    methods.push(("pibb-cma", with_shape(ShapeConfig::PiBBCma(PiBBCmaConfig::default()))));
    methods.push((
        "pi2-cma, goal by cma",
        ScheduleConfig { goal_learning: GoalLearning::Cma(goal_cma), ..efficient_combined() },
    ));
    methods.push((GOAL_BY_GP, efficient_goal_by_gp(ScheduleConfig::default())));
    methods
}

/// `compare`'s row of the sample-efficient learner with the goal by the GP model.
pub const GOAL_BY_GP: &str = "pi2-cma, goal by gp";

/// [`efficient`] of `base` with the goal learned by the GP model ([`GpGoalConfig`]'s
/// defaults) for 4 epochs instead of the VFA for 7: chosen by a random search on the
/// simulated robot (session seeds 11–19) among settings also run on the combined task's
/// tuning seeds (README, "Fewer pours"; `examples/learner_search_configs.py gp`).
pub fn efficient_goal_by_gp(base: ScheduleConfig) -> ScheduleConfig {
    ScheduleConfig { goal_learning: GoalLearning::Gp(GpGoalConfig::default()), goal_epochs: 4, ..efficient(base) }
}
