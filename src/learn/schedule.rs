//! The combined goal + shape learning procedure (RAS §2.4.3, Fig. 3) as a trial-by-trial
//! state machine.
//!
//! An epoch is `K` exploration trials (fewer when sequential selection,
//! [`ScheduleConfig::sequential_ratio`], ends them early), then (PI², PoWER, PI^BB) the
//! shape update and one noise-free test trial, or (NAC) the natural gradient and `D` learning-rate probing
//! trials whose best stands as the test. In every exploration trial the goal comes from
//! the VFA learner (updated after each trial) and the weights carry exploration noise;
//! goal learning stops after `goal_epochs`, after which the goal stays at the best one.
//!
//! Use: [`Schedule::plan`] gives the next trial (the same one until it is reported),
//! run it anywhere, then [`Schedule::report`] its outcome — or `None` when the reading
//! was rejected, in which case the trial is excluded from learning and recorded as a gap.
//! The randomness of trial `n` comes from `rng::stream(seed, run, n)`, so the plan of a
//! trial depends only on the seed, the run, and the outcomes reported before it.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::gp_goal::{GpGoal, GpGoalConfig};
use super::nac::{Nac, NacConfig, NacReward};
use super::pi2::{Pi2, Pi2Config};
use super::pi2_cma::{Pi2Cma, Pi2CmaConfig};
use super::pibb::{PiBB, PiBBConfig};
use super::pibb_cma::{Exploration, PiBBCma, PiBBCmaConfig};
use super::power::{Power, PowerConfig};
use super::vfa::{GoalDim, Vfa, VfaConfig};
use super::{EpochLayout, LearnError, Method, Perturbation, ShapeLearner};
use crate::dmp::Basis;
use crate::error::ParamError;
use crate::pouring::CostTrace;
use crate::rng;
use crate::task::{DOFS, PourTask, TaskError, TrialShape};

/// Which DOFs have their goal and/or their shape learned, and in which epochs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Mode {
    /// Goals of y, z (VFA, 2-D) and the shape of φ, in the same trials (RAS Fig. 4A).
    #[default]
    Combined,
    /// Goals first for `goal_epochs`, then the shape only (RAS Fig. 5 row 6).
    GoalThenShape,
    /// Shape of φ only, goals fixed (RAS Fig. 6).
    ShapeOnly,
    /// Goals of y, z only, weights fixed (Humanoids).
    GoalOnly,
    /// Goals and weights of all three DMPs (VFA 3-D; RAS Fig. 4C, Fig. 5 row 8).
    Redundant,
}

/// The shape learner and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ShapeConfig {
    /// PI² (RAS Appendix): leading-kernel noise, per-step probabilities from the costs-to-go.
    Pi2(Pi2Config),
    /// Episodic natural actor-critic; its epochs end in learning-rate probes instead of a test.
    Nac(NacConfig),
    /// PoWER (Kober & Peters 2009): updates from the best rollouts so far, importance-sampled.
    Power(PowerConfig),
    /// PI^BB: noise on the whole weight vector, constant over a trial, scored by total cost.
    PiBB(PiBBConfig),
    /// PI^BB with covariance adaptation and reuse (not a learner of the papers).
    PiBBCma(PiBBCmaConfig),
    /// PI² with per-kernel noise adaptation and reuse (not a learner of the papers).
    Pi2Cma(Pi2CmaConfig),
}

impl Default for ShapeConfig {
    fn default() -> Self {
        ShapeConfig::Pi2(Pi2Config::default())
    }
}

impl ShapeConfig {
    /// Which [`Method`] this configuration selects, without building the learner.
    pub fn method(&self) -> Method {
        match self {
            ShapeConfig::Pi2(_) => Method::Pi2,
            ShapeConfig::Nac(_) => Method::Nac,
            ShapeConfig::Power(_) => Method::Power,
            ShapeConfig::PiBB(_) => Method::PiBB,
            ShapeConfig::PiBBCma(_) => Method::PiBBCma,
            ShapeConfig::Pi2Cma(_) => Method::Pi2Cma,
        }
    }

    /// Trials of one of its epochs that learn the shape: the exploration trials and the
    /// test, or for NAC the exploration trials and the probes (the schedule's
    /// [`Schedule::trials_in_epoch`] in those epochs; goal-only epochs have
    /// `explore_trials` and a test).
    pub fn trials_per_epoch(&self) -> usize {
        match self {
            ShapeConfig::Pi2(c) => c.trials + 1,
            ShapeConfig::Nac(c) => c.trials + c.probes,
            ShapeConfig::Power(c) => c.trials + 1,
            ShapeConfig::PiBB(c) => c.trials + 1,
            ShapeConfig::PiBBCma(c) => c.trials + 1,
            ShapeConfig::Pi2Cma(c) => c.trials + 1,
        }
    }

    fn with_sigma(&self, sigma: f64) -> ShapeConfig {
        match self {
            ShapeConfig::Pi2(c) => ShapeConfig::Pi2(Pi2Config { sigma, ..c.clone() }),
            ShapeConfig::Nac(c) => ShapeConfig::Nac(NacConfig { sigma, ..c.clone() }),
            ShapeConfig::Power(c) => ShapeConfig::Power(PowerConfig { sigma, ..c.clone() }),
            ShapeConfig::PiBB(c) => ShapeConfig::PiBB(PiBBConfig { sigma, ..c.clone() }),
            ShapeConfig::PiBBCma(c) => ShapeConfig::PiBBCma(PiBBCmaConfig {
                sigma,
                sigma_min: c.sigma_min * sigma / c.sigma,
                sigma_max: c.sigma_max * sigma / c.sigma,
                ..c.clone()
            }),
            ShapeConfig::Pi2Cma(c) => ShapeConfig::Pi2Cma(Pi2CmaConfig {
                sigma,
                sigma_min: c.sigma_min * sigma / c.sigma,
                sigma_max: c.sigma_max * sigma / c.sigma,
                ..c.clone()
            }),
        }
    }

    fn sigma(&self) -> f64 {
        match self {
            ShapeConfig::Pi2(c) => c.sigma,
            ShapeConfig::Nac(c) => c.sigma,
            ShapeConfig::Power(c) => c.sigma,
            ShapeConfig::PiBB(c) => c.sigma,
            ShapeConfig::PiBBCma(c) => c.sigma,
            ShapeConfig::Pi2Cma(c) => c.sigma,
        }
    }
}

/// How the goals of y and z are learned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub enum GoalLearning {
    /// Value-function approximation (RAS §2.4.1), the papers' goal learner.
    #[default]
    Vfa,
    /// The goal as two more parameters of a black-box search, updated from the total
    /// costs of the same exploration trials as the shape (goal learning by PI² as in
    /// Stulp, Theodorou & Schaal 2012, "Reinforcement learning with sequences of motion
    /// primitives for robust manipulation", IEEE T-RO 28(6): the goal's update uses the
    /// cost-to-go from the start, i.e. the total cost), with covariance
    /// adaptation and reuse ([`PiBBCma`], σ in metres, σ_max at most the workspace's
    /// extent; `trials` must equal the epoch's exploration trials, which sequential selection
    /// can cut short: the update then uses the samples it has). Modes with a 2-D goal
    /// only. A sample clamped into the workspace is kept as the clamped goal, with the
    /// Gaussian's density there (an approximation once samples are clamped and reused).
    Cma(PiBBCmaConfig),
    /// A Gaussian-process model of the reward over the goal, forgetting older epochs by a
    /// factor ρ per epoch (by default 1: none), and
    /// the next goal by its upper confidence bound in a trust region around the best
    /// observed goal ([`GpGoal`]; not a learner of the papers). Modes with a 2-D goal only.
    Gp(GpGoalConfig),
}

/// Everything that defines one learning run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScheduleConfig {
    /// The task (DMPs, start, initial goals, workspace, geometry).
    pub task: PourTask,
    /// Which goals and shapes are learned (default [`Mode::Combined`]).
    pub mode: Mode,
    /// Shape learner (default PI²); in [`Mode::Redundant`] σ is φ's, scaled by `redundant_sigma`.
    pub shape: ShapeConfig,
    /// Epochs in the run (at least 1; default 9); the run is done after the last one.
    pub epochs: usize,
    /// Epochs with goal learning (Combined: 6; GoalThenShape: the goal-only epochs).
    pub goal_epochs: usize,
    /// Exploration trials per epoch when no shape learner sets it (goal-only epochs).
    pub explore_trials: usize,
    /// VFA parameters (2-D); the 3-D variant uses `vfa3`.
    pub vfa: VfaConfig,
    /// VFA parameters of the redundant set-up (3-D).
    pub vfa3: VfaConfig,
    /// Scale of the φ goal in the 3-D VFA (m per rad).
    pub phi_goal_scale: f64,
    /// Exploration σ per DOF in the redundant set-up (RAS §3.2: 3, 3, 30).
    pub redundant_sigma: [f64; DOFS],
    /// Initial weights per DOF (zero, or from a demonstration).
    pub initial_weights: [Vec<f64>; DOFS],
    /// How the goals of y and z are learned (default: VFA, as the papers).
    #[serde(skip_serializing_if = "super::is_default")]
    pub goal_learning: GoalLearning,
    /// Restart from the best test (default off, as the papers): see [`RestartFromBest`].
    #[serde(skip_serializing_if = "super::is_default")]
    pub restart: RestartFromBest,
    /// Sequential selection, in [0, 1] (default 0 = off; needs the restart on and a shape
    /// learner, so not [`Mode::GoalOnly`]): whenever an observed exploration closes a pair
    /// (the epoch's observed explorations are then even in number, as PI²-CMA's mirrored
    /// pairs are counted) and the pair's cheaper rollout cost less than `sequential_ratio`
    /// × the best test's cost, the exploration stage ends and the update and test follow
    /// at once. As in Brockhoff et al. 2010 ("Mirrored sampling and sequential selection
    /// for evolution strategies", PPSN XI), where an iteration ends as soon as an offspring
    /// beats its parent; here the parent is the best test and "beats" is "costs less than
    /// this fraction of it". In the pouring model that is far below; on the robot, with a
    /// best test of a few grams and the scale's ±10 g, the threshold lies within the
    /// reading noise, so a lucky reading can end an epoch, and a best test of 0 g or less
    /// never lets one end early. In [`Mode::GoalThenShape`] it acts in the shape epochs.
    /// Epochs so shortened leave trials of the run unused: the run still ends after
    /// `epochs` epochs.
    #[serde(skip_serializing_if = "super::is_default")]
    pub sequential_ratio: f64,
}

/// Whether an epoch whose test is worse than the best test so far hands the next epoch
/// the best test's weights (and, once goal learning has ended, its goal) instead of its
/// own. Not in the papers: an elitist guard against an update or a goal change that made
/// the pour worse (the "restart from the best" of evolution strategies, e.g. the elitist
/// (1+λ)-ES; Beyer & Schwefel 2002, "Evolution strategies — A comprehensive
/// introduction", §4.1.1). Only test trials count: a test is a pour the operator runs
/// anyway, and it measures the noise-free weights with the goal the run would end with.
///
/// What it does not do: a test whose reading was rejected leaves the epoch's own (untested)
/// update in place; with `goal_epochs ≥ epochs` goal learning never ends, so no goal is
/// handed back; and on noisy readings (the robot's scale, ±10 g) the best test is the
/// lowest reading, which favours a lucky one — later, better updates that read higher are
/// then thrown back to it. A margin of the scale's noise, or testing the best again, would
/// guard against that; neither is done. The "final test cost" of a run stays the last
/// epoch's test, not the cost of the weights it ends with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RestartFromBest {
    /// Every epoch goes on from its own update (the papers).
    #[default]
    Off,
    /// The weights of the best test when an epoch's test is worse; the goal of the best
    /// test once goal learning has ended (for [`GoalLearning::Cma`], its search's mean).
    WeightsAndFinalGoal,
}

/// The best test trial so far: its cost, goal and weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BestTest {
    /// Its total cost (per step + terminal); only a strictly lower test cost replaces it.
    pub cost: f64,
    /// The goal it ran at.
    pub goal: [f64; DOFS],
    /// The weights it ran with.
    pub weights: [Vec<f64>; DOFS],
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        let task = PourTask::simulation();
        let l = task.dmp.kernels;
        Self {
            task,
            mode: Mode::Combined,
            shape: ShapeConfig::default(),
            epochs: 9,
            goal_epochs: 6,
            explore_trials: 7,
            vfa: VfaConfig::default(),
            vfa3: VfaConfig::three_d(),
            phi_goal_scale: 0.1,
            redundant_sigma: [3.0, 3.0, 30.0],
            initial_weights: [vec![0.0; l], vec![0.0; l], vec![0.0; l]],
            goal_learning: GoalLearning::Vfa,
            restart: RestartFromBest::Off,
            sequential_ratio: 0.0,
        }
    }
}

/// Errors of the schedule.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScheduleError {
    /// A schedule, VFA or DMP basis parameter is invalid (e.g. `epochs` 0, wrong weight count).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The task (DMP parameters, geometry, start, initial goal) failed [`PourTask::validate`].
    #[error(transparent)]
    Task(#[from] TaskError),
    /// A shape learner or the goal search rejected its configuration or a weight vector.
    #[error(transparent)]
    Learn(#[from] LearnError),
    /// `report` without a planned trial, or after the last epoch.
    #[error("no trial is pending")]
    NothingPending,
}

/// Where a trial sits in its epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage {
    /// Exploration trial `k` (noise on goal and/or weights).
    Explore(usize),
    /// Learning-rate probing trial `d` (NAC).
    Probe(usize),
    /// Noise-free trial at the best goal that ends the epoch (NAC epochs end in probes instead).
    Test,
}

impl Stage {
    /// `explore`, `probe` or `test`.
    pub fn kind(self) -> &'static str {
        match self {
            Stage::Explore(_) => "explore",
            Stage::Probe(_) => "probe",
            Stage::Test => "test",
        }
    }
}

/// A trial to run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialPlan {
    /// Global trial index (0-based).
    pub index: usize,
    /// Epoch of the trial, from 0 (the [`Schedule::epoch`] it was planned in).
    pub epoch: usize,
    /// Stage within the epoch.
    pub stage: Stage,
    /// Goals (y, z, φ).
    pub goal: [f64; DOFS],
    /// Weights per DOF (including constant weight perturbations).
    pub weights: [Vec<f64>; DOFS],
    /// Perturbation per DOF as the learner drew it.
    pub perturbation: [Perturbation; DOFS],
}

impl TrialPlan {
    /// The trial in the form the [`Evaluator`](crate::task::Evaluator) runs.
    pub fn shape(&self) -> TrialShape<'_> {
        fn leading(p: &Perturbation) -> Option<&[f64]> {
            match p {
                Perturbation::LeadingKernel(v) => Some(v.as_slice()),
                _ => None,
            }
        }
        fn accel(p: &Perturbation) -> Option<&[f64]> {
            match p {
                Perturbation::Acceleration(v) => Some(v.as_slice()),
                _ => None,
            }
        }
        TrialShape {
            goal: self.goal,
            weights: [&self.weights[0], &self.weights[1], &self.weights[2]],
            noise: [leading(&self.perturbation[0]), leading(&self.perturbation[1]), leading(&self.perturbation[2])],
            accel_noise: [accel(&self.perturbation[0]), accel(&self.perturbation[1]), accel(&self.perturbation[2])],
        }
    }

    /// True for a noise-free trial that measures the current performance.
    pub fn is_test(&self) -> bool {
        self.stage == Stage::Test
    }
}

/// What a trial produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialOutcome {
    /// Cost of the trial (per step + terminal).
    pub cost: CostTrace,
    /// Reward of the goal learner: amount poured into the glass.
    pub reward: f64,
    /// Amount poured into the glass in each step, when known (the pouring model); NAC's
    /// reward under [`NacReward::PouredPerStep`]. `None` on the robot (scale total only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poured_per_step: Option<Vec<f64>>,
}

impl TrialOutcome {
    /// An outcome whose per-step pour is unknown (the robot).
    pub fn new(cost: CostTrace, reward: f64) -> Self {
        Self { cost, reward, poured_per_step: None }
    }

    /// The cost a shape learner sees: the trial cost, or for NAC with
    /// [`NacReward::PouredPerStep`] `q_t = −poured(t)` (so `r_t = −q_t` is the amount
    /// poured in step `t`; without a per-step record the total goes to the last step).
    fn learner_cost(&self, learner: &AnyShapeLearner) -> std::borrow::Cow<'_, CostTrace> {
        match learner {
            AnyShapeLearner::Nac(n) if n.config().reward == NacReward::PouredPerStep => {
                let steps = self.cost.per_step.len();
                let per_step = match &self.poured_per_step {
                    Some(p) if p.len() == steps => p.iter().map(|a| -a).collect(),
                    _ => {
                        let mut v = vec![0.0; steps];
                        if let Some(last) = v.last_mut() {
                            *last = -self.reward;
                        }
                        v
                    }
                };
                std::borrow::Cow::Owned(CostTrace { per_step, terminal: 0.0 })
            }
            _ => std::borrow::Cow::Borrowed(&self.cost),
        }
    }
}

/// The record of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialRecord {
    /// Global trial index (0-based), copied from [`TrialPlan::index`].
    pub index: usize,
    /// Epoch of the trial, from 0.
    pub epoch: usize,
    /// Where the trial sat in its epoch, copied from [`TrialPlan::stage`].
    pub stage: Stage,
    /// Goals (y, z, φ) the trial ran at, copied from [`TrialPlan::goal`].
    pub goal: [f64; DOFS],
    /// Total cost; `None` when the outcome was rejected.
    pub cost: Option<f64>,
    /// Reward; `None` when rejected.
    pub reward: Option<f64>,
}

/// A learner of the schedule: one of the shape learners, behind [`ShapeLearner`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AnyShapeLearner {
    /// A [`Pi2`] learner, built from [`ShapeConfig::Pi2`].
    Pi2(Pi2),
    /// A [`Nac`] learner, built from [`ShapeConfig::Nac`]; its epochs end in probes, not a test.
    Nac(Nac),
    /// A [`Power`] learner, built from [`ShapeConfig::Power`].
    Power(Power),
    /// A [`PiBB`] learner, built from [`ShapeConfig::PiBB`].
    PiBB(PiBB),
    /// A [`PiBBCma`] learner, built from [`ShapeConfig::PiBBCma`].
    PiBBCma(PiBBCma),
    /// A [`Pi2Cma`] learner, built from [`ShapeConfig::Pi2Cma`].
    Pi2Cma(Pi2Cma),
}

impl AnyShapeLearner {
    fn inner(&self) -> &dyn ShapeLearner {
        match self {
            AnyShapeLearner::Pi2(l) => l,
            AnyShapeLearner::Nac(l) => l,
            AnyShapeLearner::Power(l) => l,
            AnyShapeLearner::PiBB(l) => l,
            AnyShapeLearner::PiBBCma(l) => l,
            AnyShapeLearner::Pi2Cma(l) => l,
        }
    }

    fn inner_mut(&mut self) -> &mut dyn ShapeLearner {
        match self {
            AnyShapeLearner::Pi2(l) => l,
            AnyShapeLearner::Nac(l) => l,
            AnyShapeLearner::Power(l) => l,
            AnyShapeLearner::PiBB(l) => l,
            AnyShapeLearner::PiBBCma(l) => l,
            AnyShapeLearner::Pi2Cma(l) => l,
        }
    }

    fn new(cfg: &ShapeConfig, task: &PourTask, weights: Vec<f64>) -> Result<Self, LearnError> {
        Ok(match cfg {
            ShapeConfig::Pi2(c) => AnyShapeLearner::Pi2(Pi2::new(c.clone(), weights)?),
            ShapeConfig::Nac(c) => AnyShapeLearner::Nac(Nac::new(c.clone(), &task.dmp, weights)?),
            ShapeConfig::Power(c) => AnyShapeLearner::Power(Power::new(c.clone(), weights)?),
            ShapeConfig::PiBB(c) => AnyShapeLearner::PiBB(PiBB::new(c.clone(), weights)?),
            ShapeConfig::PiBBCma(c) => AnyShapeLearner::PiBBCma(PiBBCma::new(c.clone(), weights)?),
            ShapeConfig::Pi2Cma(c) => AnyShapeLearner::Pi2Cma(Pi2Cma::new(c.clone(), weights)?),
        })
    }
}

impl ShapeLearner for AnyShapeLearner {
    fn method(&self) -> Method {
        self.inner().method()
    }
    fn weights(&self) -> &[f64] {
        self.inner().weights()
    }
    fn set_weights(&mut self, weights: &[f64]) -> Result<(), LearnError> {
        self.inner_mut().set_weights(weights)
    }
    fn layout(&self) -> EpochLayout {
        self.inner().layout()
    }
    fn explore(&mut self, rng: &mut rng::Rng, steps: usize) -> Perturbation {
        self.inner_mut().explore(rng, steps)
    }
    fn explore_again(&mut self, rng: &mut rng::Rng, steps: usize) -> Perturbation {
        self.inner_mut().explore_again(rng, steps)
    }
    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        self.inner_mut().observe_explore(perturbation, cost)
    }
    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError> {
        self.inner_mut().end_exploration(basis)
    }
    fn probe_weights(&self, d: usize) -> Option<Vec<f64>> {
        self.inner().probe_weights(d)
    }
    fn observe_probe(&mut self, d: usize, cost: Option<&CostTrace>) {
        self.inner_mut().observe_probe(d, cost)
    }
    fn end_probing(&mut self) -> Result<Option<usize>, LearnError> {
        self.inner_mut().end_probing()
    }
    fn end_epoch(&mut self) {
        self.inner_mut().end_epoch()
    }
    fn noise_level(&self) -> f64 {
        self.inner().noise_level()
    }
}

/// Result of reporting a trial.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Reported {
    /// Set when this trial completed an epoch: the epoch's test cost (`None` if the test
    /// reading was rejected or no probe was valid).
    pub epoch_done: Option<(usize, Option<f64>)>,
    /// Updates that were skipped, with the reason.
    pub skipped: Vec<LearnError>,
}

/// The learning run's complete state (serialisable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    cfg: ScheduleConfig,
    seed: u64,
    run: u64,
    vfa: Option<Vfa>,
    /// The black-box goal learner of y, z ([`GoalLearning::Cma`]), in place of the VFA.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    goal_search: Option<PiBBCma>,
    /// The GP goal learner of y, z ([`GoalLearning::Gp`]), in place of the VFA.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    goal_model: Option<GpGoal>,
    /// A learner per shaped DOF (0 = y, 1 = z, 2 = φ): φ; y, z, φ in Redundant; none in GoalOnly.
    shape: Vec<(usize, AnyShapeLearner)>,
    /// Weights of DOFs without a shape learner.
    fixed_weights: [Vec<f64>; DOFS],
    /// Goal used when the goal is not learned (or no longer).
    fixed_goal: [f64; DOFS],
    epoch: usize,
    /// Position within the epoch: explore trials done, probes done, test done.
    explored: usize,
    probed: usize,
    next_index: usize,
    pending: Option<TrialPlan>,
    /// Regeneration attempt of the pending plan (0 = first draw).
    #[serde(default)]
    pending_attempt: u32,
    probe_costs: Vec<Option<f64>>,
    epoch_tests: Vec<Option<f64>>,
    history: Vec<TrialRecord>,
    /// The best test so far (kept with [`RestartFromBest`] on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    best_test: Option<BestTest>,
}

impl Schedule {
    /// A new run with seed `seed`, run number `run`.
    pub fn new(cfg: ScheduleConfig, seed: u64, run: u64) -> Result<Self, ScheduleError> {
        cfg.task.validate()?;
        crate::error::count_at_least("epochs", cfg.epochs, 1)?;
        crate::error::count_at_least("explore_trials", cfg.explore_trials, 1)?;
        crate::error::positive("phi_goal_scale", cfg.phi_goal_scale)?;
        let l = cfg.task.dmp.kernels;
        for w in &cfg.initial_weights {
            if w.len() != l {
                return Err(ScheduleError::Param(ParamError {
                    name: "initial_weights",
                    value: w.len() as f64,
                    expected: "one weight per kernel",
                }));
            }
        }
        let ws = cfg.task.workspace;
        let goal0 = ws.clamp(cfg.task.initial_goal);
        let two_d = matches!(cfg.mode, Mode::Combined | Mode::GoalThenShape | Mode::GoalOnly);
        let goal_model = match &cfg.goal_learning {
            GoalLearning::Gp(c) if two_d => Some(GpGoal::new(c.clone(), [ws.y_m, ws.z_m], [goal0[0], goal0[1]])?),
            GoalLearning::Gp(_) => {
                return Err(ScheduleError::Param(ParamError {
                    name: "goal_learning",
                    value: f64::NAN,
                    expected: "Vfa in modes ShapeOnly and Redundant (Gp learns the 2-D goal of Combined, GoalThenShape, GoalOnly)",
                }));
            }
            _ => None,
        };
        let goal_search = match &cfg.goal_learning {
            GoalLearning::Vfa | GoalLearning::Gp(_) => None,
            GoalLearning::Cma(c) if c.exploration != Exploration::Weights => {
                return Err(ScheduleError::Param(ParamError {
                    name: "goal_learning",
                    value: f64::NAN,
                    expected: "Cma with exploration: Weights (a goal has no kernels)",
                }));
            }
            GoalLearning::Cma(c) if two_d => {
                // the search lives in metres: a σ_max beyond the workspace would clamp every
                // sample to its edges
                let extent = (ws.y_m.max - ws.y_m.min).max(ws.z_m.max - ws.z_m.min);
                if c.sigma_max > extent {
                    return Err(ScheduleError::Param(ParamError {
                        name: "goal_learning.sigma_max",
                        value: c.sigma_max,
                        expected: "at most the workspace's extent in y or z (m): the goal's σ is in metres",
                    }));
                }
                let shape_trials = if cfg.mode == Mode::GoalOnly {
                    cfg.explore_trials
                } else {
                    AnyShapeLearner::new(&cfg.shape, &cfg.task, vec![0.0; l])?.layout().explore
                };
                if c.trials != shape_trials || (cfg.mode == Mode::GoalThenShape && c.trials != cfg.explore_trials) {
                    return Err(ScheduleError::Param(ParamError {
                        name: "goal_learning.trials",
                        value: c.trials as f64,
                        expected: "the epoch's exploration trials (the shape learner's, and explore_trials in goal-only epochs): the goal is updated from the same trials",
                    }));
                }
                Some(PiBBCma::new(c.clone(), goal0[..2].to_vec())?)
            }
            GoalLearning::Cma(_) => {
                return Err(ScheduleError::Param(ParamError {
                    name: "goal_learning",
                    value: f64::NAN,
                    expected: "Vfa in modes ShapeOnly and Redundant (Cma learns the 2-D goal of Combined, GoalThenShape, GoalOnly)",
                }));
            }
        };
        crate::error::in_range(
            "sequential_ratio",
            cfg.sequential_ratio,
            0.0,
            1.0,
            "in [0, 1] (0 = off): the fraction of the best test's cost a pair must beat",
        )?;
        if cfg.sequential_ratio > 0.0 && cfg.mode == Mode::GoalOnly {
            return Err(ScheduleError::Param(ParamError {
                name: "sequential_ratio",
                value: cfg.sequential_ratio,
                expected: "0 in mode GoalOnly (no shape learner: no pair of explorations to end an epoch on)",
            }));
        }
        if cfg.sequential_ratio > 0.0 && cfg.restart == RestartFromBest::Off {
            return Err(ScheduleError::Param(ParamError {
                name: "sequential_ratio",
                value: cfg.sequential_ratio,
                expected: "0 unless restart is on (sequential selection compares with the best test, which only the restart keeps)",
            }));
        }
        if cfg.restart != RestartFromBest::Off && matches!(cfg.shape, ShapeConfig::Nac(_)) {
            return Err(ScheduleError::Param(ParamError {
                name: "restart",
                value: f64::NAN,
                expected: "Off with Nac (its epochs end in probing trials, not in a test the restart could keep)",
            }));
        }
        let vfa = match cfg.mode {
            _ if goal_search.is_some() || goal_model.is_some() => None,
            Mode::Combined | Mode::GoalThenShape | Mode::GoalOnly => Some(Vfa::new(
                cfg.vfa.clone(),
                vec![GoalDim { range: ws.y_m, scale: 1.0 }, GoalDim { range: ws.z_m, scale: 1.0 }],
                &goal0[..2],
            )?),
            Mode::Redundant => Some(Vfa::new(
                cfg.vfa3.clone(),
                vec![
                    GoalDim { range: ws.y_m, scale: 1.0 },
                    GoalDim { range: ws.z_m, scale: 1.0 },
                    GoalDim { range: ws.phi_rad, scale: cfg.phi_goal_scale },
                ],
                &goal0,
            )?),
            Mode::ShapeOnly => None,
        };
        let dofs: Vec<usize> = match cfg.mode {
            Mode::Combined | Mode::GoalThenShape | Mode::ShapeOnly => vec![2],
            Mode::Redundant => vec![0, 1, 2],
            Mode::GoalOnly => vec![],
        };
        let mut shape = Vec::new();
        for dof in dofs {
            let c = if cfg.mode == Mode::Redundant {
                let ratio = cfg.redundant_sigma[dof] / cfg.redundant_sigma[2].max(f64::MIN_POSITIVE);
                cfg.shape.with_sigma(cfg.shape.sigma() * ratio)
            } else {
                cfg.shape.clone()
            };
            shape.push((dof, AnyShapeLearner::new(&c, &cfg.task, cfg.initial_weights[dof].clone())?));
        }
        Ok(Self {
            fixed_weights: cfg.initial_weights.clone(),
            fixed_goal: goal0,
            seed,
            run,
            vfa,
            goal_search,
            goal_model,
            shape,
            epoch: 0,
            explored: 0,
            probed: 0,
            next_index: 0,
            pending: None,
            pending_attempt: 0,
            probe_costs: Vec::new(),
            epoch_tests: Vec::new(),
            history: Vec::new(),
            best_test: None,
            cfg,
        })
    }

    /// The configuration the run was created with; learning never changes it.
    pub fn config(&self) -> &ScheduleConfig {
        &self.cfg
    }

    /// True once every epoch has finished.
    pub fn is_done(&self) -> bool {
        self.epoch >= self.cfg.epochs
    }

    /// Epoch of the next trial, from 0; equals `config().epochs` once the run is done.
    pub fn epoch(&self) -> usize {
        self.epoch
    }

    /// Every trial reported so far.
    pub fn history(&self) -> &[TrialRecord] {
        &self.history
    }

    /// Test cost of every finished epoch.
    pub fn epoch_tests(&self) -> &[Option<f64>] {
        &self.epoch_tests
    }

    /// The best test so far, kept with [`RestartFromBest`] on.
    pub fn best_test(&self) -> Option<&BestTest> {
        self.best_test.as_ref()
    }

    /// The goal learner, if goals are learned.
    pub fn vfa(&self) -> Option<&Vfa> {
        self.vfa.as_ref()
    }

    /// The black-box goal learner, when goals are learned by [`GoalLearning::Cma`].
    pub fn goal_search(&self) -> Option<&PiBBCma> {
        self.goal_search.as_ref()
    }

    /// The GP goal learner, when goals are learned by [`GoalLearning::Gp`].
    pub fn goal_model(&self) -> Option<&GpGoal> {
        self.goal_model.as_ref()
    }

    /// The goal the goal learner would try next (the VFA's or the GP model's current
    /// goal) while goals are learned; `None` otherwise and for the goal by CMA, whose next
    /// goal is a random draw.
    pub fn next_goal(&self) -> Option<Vec<f64>> {
        if !self.goal_active() {
            return None;
        }
        if let Some(m) = &self.goal_model {
            return Some(m.current().to_vec());
        }
        self.vfa.as_ref().map(|v| v.current().to_vec())
    }

    /// The shape learners with the DOF each one shapes.
    pub fn shape_learners(&self) -> &[(usize, AnyShapeLearner)] {
        &self.shape
    }

    /// Current noise-free weights of every DOF.
    pub fn weights(&self) -> [Vec<f64>; DOFS] {
        let mut w = self.fixed_weights.clone();
        for (dof, l) in &self.shape {
            w[*dof] = l.weights().to_vec();
        }
        w
    }

    /// The best current goal (what a test trial uses).
    pub fn best_goal(&self) -> [f64; DOFS] {
        let mut g = self.fixed_goal;
        if let Some(search) = &self.goal_search {
            g[..2].copy_from_slice(search.weights());
            return self.cfg.task.workspace.clamp(g);
        }
        if self.goal_active()
            && let Some(m) = &self.goal_model
        {
            g[..2].copy_from_slice(&m.best());
        }
        if self.goal_active()
            && let Some(v) = &self.vfa
        {
            for (gi, b) in g.iter_mut().zip(v.best()) {
                *gi = b;
            }
        }
        g
    }

    /// Whether the goal is still being learned: goals are learned (VFA, CMA or GP) and the
    /// epoch is before `goal_epochs`; afterwards every trial runs at the best goal.
    pub fn goal_learning_active(&self) -> bool {
        self.goal_active()
    }

    fn goal_active(&self) -> bool {
        (self.vfa.is_some() || self.goal_search.is_some() || self.goal_model.is_some())
            && self.epoch < self.cfg.goal_epochs
    }

    fn shape_active(&self) -> bool {
        let goal_phase_only = self.cfg.mode == Mode::GoalThenShape && self.epoch < self.cfg.goal_epochs;
        !self.shape.is_empty() && !goal_phase_only
    }

    fn layout(&self) -> EpochLayout {
        match self.shape.first() {
            Some((_, l)) if self.shape_active() => l.layout(),
            _ => EpochLayout { explore: self.cfg.explore_trials, probe: 0, test: true },
        }
    }

    /// Trials in the current epoch (exploration, probes, test): the layout's, or once
    /// sequential selection has ended the exploration early, the explorations it ran and
    /// the rest.
    pub fn trials_in_epoch(&self) -> usize {
        let l = self.layout();
        let ran = self.explorations_this_epoch().count();
        let explore = if self.explored >= l.explore { ran.min(l.explore) } else { l.explore };
        explore + l.probe + usize::from(l.test)
    }

    /// The next trial to run (the same plan until it is reported), or `None` when done.
    pub fn plan(&mut self) -> Option<&TrialPlan> {
        if self.is_done() {
            return None;
        }
        if self.pending.is_none() {
            let plan = self.make_plan(self.pending_attempt);
            self.pending = Some(plan);
        }
        self.pending.as_ref()
    }

    /// The next trial drawn afresh as regeneration `attempt` (0 = the first draw): the
    /// exploration noise comes from a stream that depends on the attempt too, so a
    /// trajectory rejected by a safety check can be replaced by a new one that is still
    /// reproducible. Goals and noise-free trials do not change with the attempt.
    pub fn plan_attempt(&mut self, attempt: u32) -> Option<&TrialPlan> {
        if self.is_done() {
            return None;
        }
        if self.pending.is_none() || self.pending_attempt != attempt {
            self.pending_attempt = attempt;
            let plan = self.make_plan(attempt);
            self.pending = Some(plan);
        }
        self.pending.as_ref()
    }

    /// Regeneration attempt of the pending plan.
    pub fn pending_attempt(&self) -> u32 {
        self.pending_attempt
    }

    fn make_plan(&mut self, attempt: u32) -> TrialPlan {
        let layout = self.layout();
        let index = self.next_index;
        let seed = if attempt == 0 { self.seed } else { self.seed ^ (0xA77E_4D00_0000_0000 | u64::from(attempt)) };
        let mut rng = rng::stream(seed, self.run, index as u64);
        let steps = self.cfg.task.dmp.steps;
        let mut weights = self.weights();
        let mut perturbation = [Perturbation::None, Perturbation::None, Perturbation::None];
        let stage = if self.explored < layout.explore {
            Stage::Explore(self.explored)
        } else if self.probed < layout.probe {
            Stage::Probe(self.probed)
        } else {
            Stage::Test
        };
        let goal = match stage {
            Stage::Explore(_) if self.goal_active() => {
                let mut g = self.fixed_goal;
                if let Some(search) = &mut self.goal_search {
                    // its own stream: the shape's noise is the same with either goal learner
                    // and the seed, not the attempt's: a regenerated trajectory keeps its goal
                    let mut goal_rng = rng::stream(self.seed ^ 0x474F_414C, self.run, index as u64);
                    if let Perturbation::Weights(eps) = search.explore(&mut goal_rng, steps) {
                        for ((gi, m), e) in g.iter_mut().zip(search.weights()).zip(&eps) {
                            *gi = m + e;
                        }
                    }
                    g = self.cfg.task.workspace.clamp(g);
                }
                if let Some(v) = &self.vfa {
                    for (gi, c) in g.iter_mut().zip(v.current()) {
                        *gi = *c;
                    }
                }
                if let Some(m) = &self.goal_model {
                    g[..2].copy_from_slice(&m.current());
                }
                g
            }
            _ => self.best_goal(),
        };
        match stage {
            Stage::Explore(_) if self.shape_active() => {
                for (dof, l) in &mut self.shape {
                    let p = if attempt == 0 { l.explore(&mut rng, steps) } else { l.explore_again(&mut rng, steps) };
                    if let Perturbation::Weights(eps) = &p {
                        for (w, e) in weights[*dof].iter_mut().zip(eps) {
                            *w += e;
                        }
                    }
                    perturbation[*dof] = p;
                }
            }
            Stage::Probe(d) => {
                for (dof, l) in &self.shape {
                    if let Some(w) = l.probe_weights(d) {
                        weights[*dof] = w;
                    }
                }
            }
            _ => {}
        }
        TrialPlan { index, epoch: self.epoch, stage, goal, weights, perturbation }
    }

    /// Reports the outcome of the pending trial (`None`: rejected, excluded from learning).
    pub fn report(&mut self, outcome: Option<&TrialOutcome>) -> Result<Reported, ScheduleError> {
        let plan = self.pending.take().ok_or(ScheduleError::NothingPending)?;
        self.pending_attempt = 0;
        let mut rep = Reported::default();
        // a non-finite outcome is a rejected one: learners never see it
        let outcome = outcome.filter(|o| o.reward.is_finite() && o.cost.total().is_finite());
        self.history.push(TrialRecord {
            index: plan.index,
            epoch: plan.epoch,
            stage: plan.stage,
            goal: plan.goal,
            cost: outcome.map(|o| o.cost.total()),
            reward: outcome.map(|o| o.reward),
        });
        self.next_index += 1;
        let layout = self.layout();
        match plan.stage {
            Stage::Explore(_) => {
                if self.goal_active()
                    && let (Some(v), Some(o)) = (&mut self.vfa, outcome)
                {
                    let dims = v.dims().len();
                    let mut rng = rng::stream(self.seed ^ 0x5646_4100, self.run, plan.index as u64);
                    v.observe(&plan.goal[..dims], o.reward, &mut rng);
                }
                if self.goal_active()
                    && let (Some(m), Some(o)) = (&mut self.goal_model, outcome)
                    && let Err(e) = m.observe([plan.goal[0], plan.goal[1]], o.reward)
                {
                    rep.skipped.push(e);
                }
                if self.goal_active()
                    && let Some(search) = &mut self.goal_search
                {
                    // the sample is the goal the trial ran at (clamped into the workspace)
                    let eps: Vec<f64> = plan.goal.iter().zip(search.weights()).map(|(g, m)| g - m).collect();
                    search.observe_explore(&Perturbation::Weights(eps), outcome.map(|o| &o.cost));
                }
                if self.shape_active() {
                    for (dof, l) in &mut self.shape {
                        let cost = outcome.map(|o| o.learner_cost(l));
                        l.observe_explore(&plan.perturbation[*dof], cost.as_deref());
                    }
                }
                self.explored += 1;
                if self.beats_the_best_test() {
                    self.explored = layout.explore;
                }
                if self.explored == layout.explore
                    && self.goal_active()
                    && let Some(search) = &mut self.goal_search
                {
                    let basis = Basis::new(&self.cfg.task.dmp)?;
                    if let Err(e) = search.end_exploration(&basis) {
                        rep.skipped.push(e);
                    }
                }
                if self.explored == layout.explore && self.shape_active() {
                    let basis = Basis::new(&self.cfg.task.dmp)?;
                    for (_, l) in &mut self.shape {
                        if let Err(e) = l.end_exploration(&basis) {
                            rep.skipped.push(e);
                        }
                    }
                    self.probe_costs = vec![None; layout.probe];
                }
            }
            Stage::Probe(d) => {
                for (_, l) in &mut self.shape {
                    let cost = outcome.map(|o| o.learner_cost(l));
                    l.observe_probe(d, cost.as_deref());
                }
                if let Some(slot) = self.probe_costs.get_mut(d) {
                    *slot = outcome.map(|o| o.cost.total());
                }
                self.probed += 1;
                if self.probed == layout.probe {
                    let mut best = None;
                    for (_, l) in &mut self.shape {
                        match l.end_probing() {
                            Ok(b) => best = best.or(b),
                            Err(e) => rep.skipped.push(e),
                        }
                    }
                    let test = best.and_then(|d| self.probe_costs.get(d).copied().flatten());
                    self.finish_epoch(test, &mut rep);
                }
            }
            Stage::Test => {
                let test = outcome.map(|o| o.cost.total());
                let best_goal = self.keep_best(&plan, test)?;
                self.finish_epoch(test, &mut rep);
                if let Some(goal) = best_goal
                    && !self.goal_active()
                {
                    self.fixed_goal = goal;
                    // the goal by CMA is its search's mean: put it at the best test's goal
                    if let Some(search) = &mut self.goal_search {
                        search.set_weights(&goal[..2])?;
                    }
                }
            }
        }
        Ok(rep)
    }

    /// With [`RestartFromBest`] on: records a test that beats the best so far, or puts the
    /// best test's weights back after one that does not, and returns the best test's goal.
    fn keep_best(&mut self, plan: &TrialPlan, test: Option<f64>) -> Result<Option<[f64; DOFS]>, ScheduleError> {
        if self.cfg.restart == RestartFromBest::Off {
            return Ok(None);
        }
        let Some(cost) = test else { return Ok(self.best_test.as_ref().map(|b| b.goal)) };
        match &self.best_test {
            Some(best) if best.cost <= cost => {
                for (dof, l) in &mut self.shape {
                    l.set_weights(&best.weights[*dof])?;
                }
            }
            _ => self.best_test = Some(BestTest { cost, goal: plan.goal, weights: plan.weights.clone() }),
        }
        Ok(self.best_test.as_ref().map(|b| b.goal))
    }

    /// Sequential selection ([`ScheduleConfig::sequential_ratio`]): whether the exploration
    /// just reported closed a pair that ends the exploration stage. Pairs are counted over
    /// the epoch's observed explorations, as PI²-CMA's mirrored pairs are: a rejected
    /// reading neither opens nor closes one.
    fn beats_the_best_test(&self) -> bool {
        let ratio = self.cfg.sequential_ratio;
        if ratio <= 0.0 || !self.shape_active() || self.explored >= self.layout().explore {
            return false;
        }
        let Some(best) = self.best_test.as_ref().filter(|b| b.cost > 0.0) else { return false };
        if self.history.last().is_none_or(|r| r.cost.is_none()) {
            return false;
        }
        let observed: Vec<f64> = self.explorations_this_epoch().filter_map(|r| r.cost).collect();
        if observed.is_empty() || !observed.len().is_multiple_of(2) {
            return false;
        }
        let pair = observed[observed.len() - 2..].iter().copied().fold(f64::INFINITY, f64::min);
        pair < ratio * best.cost
    }

    /// The current epoch's exploration trials reported so far, rejected ones included.
    fn explorations_this_epoch(&self) -> impl Iterator<Item = &TrialRecord> {
        self.history.iter().filter(|r| r.epoch == self.epoch && matches!(r.stage, Stage::Explore(_)))
    }

    fn finish_epoch(&mut self, test: Option<f64>, rep: &mut Reported) {
        let was_goal_active = self.goal_active();
        if self.shape_active() {
            for (_, l) in &mut self.shape {
                l.end_epoch();
            }
        }
        if was_goal_active && let Some(v) = &mut self.vfa {
            v.end_epoch();
            for (g, c) in self.fixed_goal.iter_mut().zip(v.current()) {
                *g = *c;
            }
        }
        if was_goal_active && let Some(m) = &mut self.goal_model {
            // the goal a test would use: once goal learning ends, every trial runs there
            // (with restart on, the best test's goal replaces it after the test)
            self.fixed_goal[..2].copy_from_slice(&m.best());
            if let Err(e) = m.end_epoch() {
                rep.skipped.push(e);
            }
        }
        self.epoch_tests.push(test);
        rep.epoch_done = Some((self.epoch, test));
        self.epoch += 1;
        self.explored = 0;
        self.probed = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Evaluator;

    fn run(cfg: ScheduleConfig, seed: u64) -> Schedule {
        let mut s = Schedule::new(cfg, seed, 0).unwrap();
        let mut ev = Evaluator::new(&s.config().task).unwrap();
        while let Some(plan) = s.plan() {
            let plan = plan.clone();
            ev.evaluate(&plan.shape()).unwrap();
            let outcome = TrialOutcome {
                cost: ev.cost().clone(),
                reward: ev.pour().total_target(),
                poured_per_step: Some(ev.pour().target.clone()),
            };
            s.report(Some(&outcome)).unwrap();
        }
        s
    }

    /// PI²-CMA's mirrored pairs through the schedule: the second exploration of an epoch
    /// runs the first one's noise negated, a regenerated attempt of it draws new noise (a
    /// safety check refused the mirror), and a pair left open at the end of an epoch (its
    /// mirror's reading rejected) is not closed in the next.
    #[test]
    fn mirrored_pairs_reach_the_plans_and_a_regenerated_mirror_is_new() {
        let cfg = ScheduleConfig {
            epochs: 2,
            shape: ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs()),
            ..ScheduleConfig::default()
        };
        let mut s = Schedule::new(cfg, 4, 0).unwrap();
        let mut ev = Evaluator::new(&s.config().task).unwrap();
        let noise = |p: &TrialPlan| match &p.perturbation[2] {
            Perturbation::LeadingKernel(e) => e.clone(),
            other => panic!("leading-kernel noise, not {other:?}"),
        };
        let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<f64>>();
        let mut per_epoch: Vec<Vec<Vec<f64>>> = vec![Vec::new(), Vec::new()];
        while let Some(plan) = s.plan() {
            let mut plan = plan.clone();
            if plan.stage == Stage::Explore(1) && plan.epoch == 0 {
                let again = s.plan_attempt(1).unwrap().clone();
                assert_ne!(noise(&again), neg(&per_epoch[0][0]), "a regenerated mirror is a new draw");
                assert_eq!(s.plan_attempt(0).unwrap(), &plan, "attempt 0 is the mirror again");
                plan = s.plan().unwrap().clone();
            }
            if let Stage::Explore(_) = plan.stage {
                per_epoch[plan.epoch].push(noise(&plan));
            }
            ev.evaluate(&plan.shape()).unwrap();
            let outcome =
                TrialOutcome { cost: ev.cost().clone(), reward: ev.pour().total_target(), poured_per_step: None };
            // epoch 0's last mirror is rejected: the epoch ends with its last pair open
            let rejected = plan.epoch == 0 && plan.stage == Stage::Explore(5);
            s.report(if rejected { None } else { Some(&outcome) }).unwrap();
        }
        for e in &per_epoch {
            assert_eq!(e.len(), 6);
            for pair in e.chunks(2) {
                assert_eq!(pair[1], neg(&pair[0]));
            }
            assert_ne!(e[2], neg(&e[1]), "a pair does not straddle two pairs");
        }
        assert_ne!(per_epoch[1][0], neg(&per_epoch[0][4]), "an open pair does not span two epochs");
    }

    /// Sequential selection by hand (best test 1.0 after a full first epoch): in epoch 1
    /// the first reading is rejected, so 0.3 and 0.9 are the first pair and it ends the
    /// exploration after 3 trials (0.3 < 0.4 × 1.0); in epoch 2 (best 0.8) a cheap first
    /// rollout (0.1) waits for its mirror, then the pair ends it after 2; in epoch 3 a pair
    /// at 0.5 (≥ 0.32) does not. Off, nothing ends early; a ratio without the restart or
    /// in goal-only learning is refused.
    #[test]
    fn a_pair_far_below_the_best_test_ends_the_exploration() {
        let cfg = |ratio: f64| ScheduleConfig {
            shape: ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs()),
            restart: RestartFromBest::WeightsAndFinalGoal,
            sequential_ratio: ratio,
            epochs: 4,
            ..ScheduleConfig::default()
        };
        let steps = ScheduleConfig::default().task.dmp.steps;
        let outcome =
            |c: f64| TrialOutcome::new(CostTrace { per_step: vec![c / steps as f64; steps], terminal: 0.0 }, 1.0);
        let run = |ratio: f64| {
            let mut s = Schedule::new(cfg(ratio), 2, 0).unwrap();
            let mut explorations = [0; 4];
            let mut test_epoch_lengths = Vec::new();
            while let Some(plan) = s.plan() {
                let plan = plan.clone();
                let cost = match (plan.epoch, plan.stage) {
                    (0, _) => Some(1.0),
                    (1, Stage::Explore(0)) => None,
                    (1, Stage::Explore(1)) => Some(0.3),
                    (1, Stage::Test) => Some(0.8),
                    (2, Stage::Explore(0)) => Some(0.1),
                    (3, Stage::Explore(0)) => Some(0.5),
                    _ => Some(0.9),
                };
                match plan.stage {
                    Stage::Explore(_) => explorations[plan.epoch] += 1,
                    _ => test_epoch_lengths.push(s.trials_in_epoch()),
                }
                s.report(cost.map(outcome).as_ref()).unwrap();
            }
            (explorations, test_epoch_lengths)
        };
        assert_eq!(run(0.4), ([6, 3, 2, 6], vec![7, 4, 3, 7]), "explorations, and the epoch's trials at its test");
        assert_eq!(run(0.0).0, [6, 6, 6, 6]);
        let no_restart = ScheduleConfig { restart: RestartFromBest::Off, ..cfg(0.4) };
        let Err(e) = Schedule::new(no_restart, 1, 0) else { panic!("sequential selection needs the restart") };
        assert!(e.to_string().contains("sequential_ratio"), "{e}");
        assert!(Schedule::new(ScheduleConfig { mode: Mode::GoalOnly, ..cfg(0.4) }, 1, 0).is_err());
        assert!(Schedule::new(cfg(1.5), 1, 0).is_err());
    }

    /// The count a configuration states is the count its schedule runs, for every learner.
    #[test]
    fn trials_per_epoch_is_what_the_schedule_plans() {
        for shape in [
            ShapeConfig::Pi2(Pi2Config::default()),
            ShapeConfig::Nac(NacConfig::default()),
            ShapeConfig::Power(PowerConfig { trials: 5, ..PowerConfig::default() }),
            ShapeConfig::PiBB(PiBBConfig::default()),
            ShapeConfig::PiBBCma(PiBBCmaConfig::default()),
            ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs()),
        ] {
            let want = shape.trials_per_epoch();
            let s = Schedule::new(ScheduleConfig { shape: shape.clone(), ..ScheduleConfig::default() }, 1, 0).unwrap();
            assert_eq!(s.trials_in_epoch(), want, "{shape:?}");
            let ran = run(ScheduleConfig { shape: shape.clone(), epochs: 1, ..ScheduleConfig::default() }, 1);
            assert_eq!(ran.history().len(), want, "{shape:?}");
        }
    }

    #[test]
    fn pi2_epoch_is_seven_explorations_and_one_test() {
        let s = run(ScheduleConfig { epochs: 2, ..ScheduleConfig::default() }, 1);
        let kinds: Vec<&str> = s.history().iter().map(|r| r.stage.kind()).collect();
        assert_eq!(kinds.len(), 16);
        assert_eq!(kinds.iter().filter(|k| **k == "test").count(), 2);
        assert_eq!(kinds[7], "test");
        assert_eq!(s.epoch_tests().len(), 2);
    }

    #[test]
    fn nac_epoch_is_seven_explorations_and_ten_probes() {
        let cfg =
            ScheduleConfig { epochs: 1, shape: ShapeConfig::Nac(NacConfig::default()), ..ScheduleConfig::default() };
        let s = run(cfg, 1);
        assert_eq!(s.history().len(), 17);
        assert!(s.history()[7..].iter().all(|r| matches!(r.stage, Stage::Probe(_))));
    }

    #[test]
    fn same_seed_same_run_different_seed_different_run() {
        let a = run(ScheduleConfig { epochs: 2, ..ScheduleConfig::default() }, 4);
        let b = run(ScheduleConfig { epochs: 2, ..ScheduleConfig::default() }, 4);
        let c = run(ScheduleConfig { epochs: 2, ..ScheduleConfig::default() }, 5);
        assert_eq!(a, b);
        assert_ne!(a.history(), c.history());
    }

    /// Drives four epochs (goal learning in the first two) with the simulator's outcomes for
    /// the exploration trials and the given test costs; returns the schedule after each
    /// epoch and every test's plan.
    fn with_test_costs(restart: RestartFromBest, tests: [f64; 4]) -> (Vec<Schedule>, Vec<TrialPlan>) {
        let cfg = ScheduleConfig {
            shape: ShapeConfig::Pi2Cma(Pi2CmaConfig::default()),
            epochs: 4,
            goal_epochs: 2,
            restart,
            ..ScheduleConfig::default()
        };
        let mut s = Schedule::new(cfg, 3, 0).unwrap();
        let mut ev = Evaluator::new(&s.config().task).unwrap();
        let (mut after, mut plans) = (Vec::new(), Vec::new());
        while let Some(plan) = s.plan() {
            let plan = plan.clone();
            let outcome = if plan.is_test() {
                plans.push(plan.clone());
                let steps = s.config().task.dmp.steps;
                TrialOutcome::new(CostTrace::terminal_only(steps, tests[plan.epoch]), 1.0 - tests[plan.epoch])
            } else {
                ev.evaluate(&plan.shape()).unwrap();
                TrialOutcome::new(ev.cost().clone(), ev.pour().total_target())
            };
            s.report(Some(&outcome)).unwrap();
            if plan.is_test() {
                after.push(s.clone());
            }
        }
        (after, plans)
    }

    #[test]
    fn a_worse_test_hands_the_next_epoch_the_best_tests_weights_and_after_goal_learning_its_goal() {
        let (after, tests) = with_test_costs(RestartFromBest::WeightsAndFinalGoal, [0.5, 0.9, 0.3, 0.4]);
        let w = |s: &Schedule| s.weights()[2].clone();
        // epoch 0's test is the best so far: its weights stand
        assert_eq!(w(&after[0]), tests[0].weights[2]);
        // epoch 1's update was tested worse (0.9 > 0.5): epoch 2 starts from epoch 0's
        // weights, and goal learning has ended, so from epoch 0's goal too
        assert_ne!(tests[1].weights[2], tests[0].weights[2], "the update of epoch 1 moved the weights");
        assert_eq!(w(&after[1]), tests[0].weights[2]);
        assert_eq!(after[1].best_goal(), tests[0].goal);
        assert_eq!(tests[2].goal, tests[0].goal, "epoch 2's test runs at the best test's goal");
        // epoch 2 is the new best (0.3); epoch 3 worse (0.4): back to epoch 2's
        assert_eq!(w(&after[2]), tests[2].weights[2]);
        assert_ne!(tests[3].weights[2], tests[2].weights[2]);
        assert_eq!(w(&after[3]), tests[2].weights[2]);
        assert_eq!(after[3].best_goal(), tests[2].goal);
        // the final weights are the best test's: what a run ends with was tested at 0.3
        let Some(best) = &after[3].best_test else { panic!("a best test is kept") };
        assert_eq!((best.cost, best.goal), (0.3, tests[2].goal));
    }

    #[test]
    fn without_restart_every_epoch_goes_on_from_its_own_update() {
        let (after, tests) = with_test_costs(RestartFromBest::Off, [0.5, 0.9, 0.3, 0.4]);
        assert_eq!(after[1].weights()[2], tests[1].weights[2]);
        assert_eq!(after[3].weights()[2], tests[3].weights[2]);
        assert!(after[3].best_test.is_none());
        // and the recorded form of a schedule without restart has no trace of it
        let text = ron::to_string(&after[3]).unwrap();
        assert!(!text.contains("restart") && !text.contains("best_test"), "{text}");
    }

    #[test]
    fn restart_with_nac_is_refused() {
        let cfg = ScheduleConfig {
            shape: ShapeConfig::Nac(NacConfig::default()),
            restart: RestartFromBest::WeightsAndFinalGoal,
            ..ScheduleConfig::default()
        };
        let Err(e) = Schedule::new(cfg, 1, 0) else { panic!("NAC has no test to restart from") };
        assert!(e.to_string().contains("restart"), "{e}");
    }

    #[test]
    fn rejected_trials_are_gaps_and_do_not_break_learning() {
        let mut s = Schedule::new(ScheduleConfig { epochs: 2, ..ScheduleConfig::default() }, 1, 0).unwrap();
        let mut ev = Evaluator::new(&s.config().task).unwrap();
        let mut n = 0;
        while let Some(plan) = s.plan() {
            let plan = plan.clone();
            ev.evaluate(&plan.shape()).unwrap();
            let outcome = TrialOutcome::new(ev.cost().clone(), ev.pour().total_target());
            // every third reading rejected; one NaN reading
            let o = if n % 3 == 0 {
                None
            } else if n == 4 {
                Some(TrialOutcome { reward: f64::NAN, ..outcome })
            } else {
                Some(outcome)
            };
            s.report(o.as_ref()).unwrap();
            n += 1;
        }
        // n % 3 == 0 for n in 0..16 (6 trials) plus the NaN reading
        assert_eq!(s.history().iter().filter(|r| r.cost.is_none()).count(), 7);
        assert!(s.weights().iter().flatten().all(|w| w.is_finite()));
    }

    #[test]
    fn goal_only_keeps_weights_and_goal_stops_after_goal_epochs() {
        let s = run(ScheduleConfig { mode: Mode::GoalOnly, epochs: 3, goal_epochs: 2, ..ScheduleConfig::default() }, 2);
        assert!(s.weights().iter().flatten().all(|w| *w == 0.0));
        let last_epoch: Vec<_> = s.history().iter().filter(|r| r.epoch == 2).map(|r| r.goal).collect();
        assert!(last_epoch.windows(2).all(|w| w[0] == w[1]), "goal frozen in epoch 3");
    }

    #[test]
    fn nac_poured_reward_sees_the_pour_not_the_cost() {
        let outcome = TrialOutcome {
            cost: CostTrace { per_step: vec![0.5, 0.25, 0.0], terminal: 0.1 },
            reward: 0.7,
            poured_per_step: Some(vec![0.0, 0.3, 0.4]),
        };
        let task = PourTask::simulation();
        let nac = |reward| {
            AnyShapeLearner::new(
                &ShapeConfig::Nac(NacConfig { reward, ..NacConfig::default() }),
                &task,
                vec![0.0; task.dmp.kernels],
            )
            .unwrap()
        };
        // NegativeCost: the trial cost itself (PouredPerStep is the default)
        assert_eq!(*outcome.learner_cost(&nac(NacReward::NegativeCost)), outcome.cost);
        // RAS: q_t = −poured(t), so r_t = −q_t is the amount poured in step t
        let poured = outcome.learner_cost(&nac(NacReward::PouredPerStep)).into_owned();
        assert_eq!(poured, CostTrace { per_step: vec![-0.0, -0.3, -0.4], terminal: 0.0 });
        assert_eq!(Nac::rewards(&poured), vec![0.0, 0.3, 0.4]);
        // the robot: only the total, in the last step
        let robot = TrialOutcome::new(outcome.cost.clone(), 0.7);
        let c = robot.learner_cost(&nac(NacReward::PouredPerStep)).into_owned();
        assert_eq!(c.per_step, vec![0.0, 0.0, -0.7]);
        // PI² is never affected
        let pi2 = AnyShapeLearner::new(&ShapeConfig::default(), &task, vec![0.0; task.dmp.kernels]).unwrap();
        assert_eq!(*outcome.learner_cost(&pi2), outcome.cost);
        // and a whole epoch learns differently
        let cfg = |reward| ScheduleConfig {
            epochs: 1,
            shape: ShapeConfig::Nac(NacConfig { reward, ..NacConfig::default() }),
            ..ScheduleConfig::default()
        };
        let (a, b) = (run(cfg(NacReward::NegativeCost), 3), run(cfg(NacReward::PouredPerStep), 3));
        assert_ne!(a.weights()[2], b.weights()[2]);
    }

    #[test]
    fn redundant_sigma_scales_the_yz_weight_noise() {
        let plan_noise = |redundant_sigma| {
            let cfg = ScheduleConfig { mode: Mode::Redundant, redundant_sigma, ..ScheduleConfig::default() };
            let mut s = Schedule::new(cfg, 7, 0).unwrap();
            let plan = s.plan().unwrap().clone();
            plan.perturbation.map(|p| match p {
                Perturbation::LeadingKernel(v) => v,
                _ => Vec::new(),
            })
        };
        let ras = plan_noise([3.0, 3.0, 30.0]);
        let low = plan_noise([0.3, 0.3, 30.0]);
        // φ unchanged, y and z ten times smaller, drawn from the same stream
        assert_eq!(ras[2], low[2]);
        for dof in 0..2 {
            assert!(!ras[dof].is_empty());
            for (a, b) in ras[dof].iter().zip(&low[dof]) {
                assert!((a - 10.0 * b).abs() <= 1e-12 * a.abs().max(1.0));
            }
        }
    }

    #[test]
    fn goal_by_cma_explores_around_its_mean_and_tests_the_mean() {
        let goal = PiBBCmaConfig { sigma: 0.02, sigma_min: 0.002, sigma_max: 0.05, ..PiBBCmaConfig::default() };
        let cfg =
            ScheduleConfig { epochs: 2, goal_learning: GoalLearning::Cma(goal.clone()), ..ScheduleConfig::default() };
        let s = run(cfg.clone(), 3);
        assert!(s.vfa().is_none());
        let first: Vec<[f64; DOFS]> = s.history()[..7].iter().map(|r| r.goal).collect();
        // exploration goals scatter around the start goal, inside the workspace
        let start = ScheduleConfig::default().task.initial_goal;
        assert!(first.windows(2).all(|w| w[0] != w[1]));
        for g in &first {
            assert!(cfg.task.workspace.clamp(*g) == *g && (g[0] - start[0]).abs() < 0.2, "{g:?}");
            assert_eq!(g[2], start[2], "the tilt goal is not searched");
        }
        // the test trial runs at the updated mean: a probability-weighted average of the
        // goals tried, so inside their bounding box, and none of them
        let test = s.history()[7].goal;
        assert_eq!(s.history()[7].stage, Stage::Test);
        assert!(test != start && first.iter().all(|g| *g != test));
        for d in 0..2 {
            let (lo, hi) =
                first.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), g| (a.min(g[d]), b.max(g[d])));
            assert!((lo..=hi).contains(&test[d]), "dof {d}: {test:?} outside {lo}..{hi}");
        }
        // a regenerated attempt keeps its goal (only the shape's noise is drawn again)
        let mut a = Schedule::new(cfg.clone(), 3, 0).unwrap();
        let g0 = a.plan_attempt(0).unwrap().goal;
        assert_eq!(a.plan_attempt(2).unwrap().goal, g0);
        assert_eq!(run(cfg, 3), s, "deterministic");
        // the tilt goal and the 3-D set-up keep the VFA; a goal has no kernels
        for (mode, exploration) in
            [(Mode::Redundant, Exploration::Weights), (Mode::Combined, Exploration::LeadingKernel)]
        {
            let c = ScheduleConfig {
                mode,
                goal_learning: GoalLearning::Cma(PiBBCmaConfig { exploration, ..goal.clone() }),
                ..ScheduleConfig::default()
            };
            assert!(matches!(Schedule::new(c, 1, 0), Err(ScheduleError::Param(p)) if p.name == "goal_learning"));
        }
        // a σ in weight units (the shape's default) or another epoch length is refused
        for (bad, name) in [
            (PiBBCmaConfig::default(), "goal_learning.sigma_max"),
            (PiBBCmaConfig { trials: 5, ..goal.clone() }, "goal_learning.trials"),
        ] {
            let c = ScheduleConfig { goal_learning: GoalLearning::Cma(bad), ..ScheduleConfig::default() };
            assert!(matches!(Schedule::new(c, 1, 0), Err(ScheduleError::Param(p)) if p.name == name), "{name}");
        }
    }

    #[test]
    fn report_without_plan_is_an_error() {
        let mut s = Schedule::new(ScheduleConfig::default(), 1, 0).unwrap();
        assert_eq!(s.report(None), Err(ScheduleError::NothingPending));
    }
}
