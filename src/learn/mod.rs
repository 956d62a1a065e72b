//! Learners: value-function goal learning and shape learning of DMP weights.
//!
//! * [`vfa`] — goal learning with value-function approximation (RAS §2.4.1,
//!   Humanoids §III.B–D), in 2-D or 3-D goal spaces; [`gp_goal`] — goal learning of the
//!   2-D goal with a Gaussian-process model and an upper confidence bound (not the
//!   papers': GP-UCB in a trust region, for fewer trials).
//! * Shape learners behind one interface, [`ShapeLearner`], all fed the same
//!   [`CostTrace`] of a trial: [`pi2`] (RAS Appendix), [`nac`] (episodic NAC with a
//!   time-variant baseline and learning-rate probing), [`power`] (PoWER, Kober & Peters
//!   2009) and [`pibb`] (PI^BB, a black-box baseline: reward-weighted averaging of
//!   perturbations of the whole weight vector), and [`pibb_cma`] (PI^BB with
//!   covariance-matrix adaptation and reuse of the best earlier rollouts: not a learner
//!   of the papers, chosen for sample efficiency), and [`pi2_cma`] (PI² with a noise
//!   level adapted per kernel and the best earlier rollouts reused, importance-weighted).
//! * [`schedule`] — the combined goal + shape procedure (RAS §2.4.3, Fig. 3) as a
//!   trial-by-trial state machine: ask it for the next trial, run the trial anywhere
//!   (pouring model, simulated or real robot), report the outcome.
//!
//! Every learner is deterministic given its inputs; noise is drawn only from the
//! [`Rng`] passed in. Degenerate input (all costs equal, a single
//! trial, a NaN cost, a singular matrix) leaves a learner unchanged or returns a typed
//! [`LearnError`] — never NaN weights, never a panic.

/// The part of a [`ShapeLearner`] impl every learner here writes alike: its [`Method`], its
/// `weights` field read and replaced; with `pi2_like`, also an epoch of `cfg.trials`
/// explorations and a noise-free test (every learner but NAC, which probes).
macro_rules! shape_learner_basics {
    ($method:expr) => {
        fn method(&self) -> $crate::learn::Method {
            $method
        }

        fn weights(&self) -> &[f64] {
            &self.weights
        }

        fn set_weights(&mut self, weights: &[f64]) -> Result<(), $crate::learn::LearnError> {
            $crate::learn::replace_weights(&mut self.weights, weights)
        }
    };
    ($method:expr, pi2_like) => {
        shape_learner_basics!($method);

        fn layout(&self) -> $crate::learn::EpochLayout {
            $crate::learn::EpochLayout { explore: self.cfg.trials, probe: 0, test: true }
        }
    };
}

pub mod gp_goal;
pub mod nac;
pub mod pi2;
pub mod pi2_cma;
pub mod pibb;
pub mod pibb_cma;
pub mod power;
pub mod schedule;
pub mod vfa;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dmp::Basis;
use crate::error::ParamError;
use crate::pouring::CostTrace;
use crate::rng::Rng;

/// Errors of a learning update.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LearnError {
    /// A trial's cost contains NaN or infinity (for example from a bad reading).
    #[error("trial {trial} has a non-finite cost; the update was skipped")]
    NonFiniteCost {
        /// Index of the trial within the epoch.
        trial: usize,
    },
    /// A trial's cost has a different number of steps than the basis.
    #[error("trial {trial} has {got} cost steps, expected {expected}")]
    CostLength {
        /// Index of the trial within the epoch.
        trial: usize,
        /// Steps in the cost.
        got: usize,
        /// Steps of the basis.
        expected: usize,
    },
    /// A matrix needed by the update is singular beyond repair.
    #[error("{0}: matrix is singular; the update was skipped")]
    Singular(&'static str),
    /// The update produced non-finite weights; it was discarded.
    #[error("the update produced non-finite weights; it was discarded")]
    NonFiniteUpdate,
    /// A parameter is invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A call came in the wrong order (e.g. a probe before the gradient).
    #[error("learner protocol: {0}")]
    Protocol(&'static str),
}

/// Which algorithm learns a DMP's shape weights; [`Method::name`] is its name in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// Policy improvement with path integrals.
    Pi2,
    /// Natural actor-critic (Peters & Schaal 2008) with RAS's learning-rate probing.
    Nac,
    /// Policy learning by weighting exploration with the returns.
    Power,
    /// Black-box PI (reward-weighted averaging of whole-vector perturbations).
    PiBB,
    /// PI^BB with covariance-matrix adaptation and reuse of earlier rollouts.
    PiBBCma,
    /// PI² with per-kernel noise adaptation and reuse of earlier rollouts.
    Pi2Cma,
}

impl Method {
    /// Short name used in files (`pi2`, `nac`, `power`, `pibb`, `pibb-cma`, `pi2-cma`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Pi2 => "pi2",
            Method::Nac => "nac",
            Method::Power => "power",
            Method::PiBB => "pibb",
            Method::PiBBCma => "pibb-cma",
            Method::Pi2Cma => "pi2-cma",
        }
    }
}

/// How an exploration trial perturbs a DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Perturbation {
    /// The DMP runs its noise-free weights (test and probing trials, DOFs not explored).
    None,
    /// Noise on the leading kernel only, one value per kernel, held while it leads
    /// (PI², PoWER).
    LeadingKernel(Vec<f64>),
    /// Noise added to every weight, constant over the trial (PI^BB).
    Weights(Vec<f64>),
    /// Noise on the acceleration at every sample (NAC), length `T`.
    Acceleration(Vec<f64>),
}

/// Trials of one epoch for a shape learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpochLayout {
    /// Exploration trials `K` per epoch, each perturbed by [`ShapeLearner::explore`].
    pub explore: usize,
    /// Learning-rate probing trials `D` (NAC); 0 otherwise.
    pub probe: usize,
    /// Whether the epoch ends with a noise-free test trial (PI²-like learners).
    pub test: bool,
}

/// One shape learner for the weights of one DMP.
///
/// The protocol of an epoch: `explore` + `observe_explore` for each of the
/// `layout().explore` trials (or fewer, when the schedule's sequential selection ends the
/// exploration early); then `end_exploration` (PI²: the update; NAC: the natural
/// gradient); then, if `layout().probe > 0`, `probe_weights(d)` + `observe_probe` for each
/// probing trial and `end_probing`; then `end_epoch` (annealing). A trial whose outcome
/// is missing (a rejected reading) is observed as `None` and is left out of the update.
pub trait ShapeLearner: Send {
    /// Which method this is.
    fn method(&self) -> Method;
    /// The current noise-free weights.
    fn weights(&self) -> &[f64];
    /// Replaces the weights (start from a demonstration, relearning).
    fn set_weights(&mut self, weights: &[f64]) -> Result<(), LearnError>;
    /// Trials of an epoch.
    fn layout(&self) -> EpochLayout;
    /// Draws the perturbation of the next exploration trial of a `steps`-sample movement.
    fn explore(&mut self, rng: &mut Rng, steps: usize) -> Perturbation;
    /// Draws the perturbation of an exploration trial planned again because its first
    /// draw was refused (a safety check, [`Schedule::plan_attempt`](schedule::Schedule::plan_attempt)):
    /// the same as `explore` unless a learner's draw depends on the trials before it
    /// (mirrored sampling), which must then draw afresh.
    fn explore_again(&mut self, rng: &mut Rng, steps: usize) -> Perturbation {
        self.explore(rng, steps)
    }
    /// Reports the outcome of the last exploration trial (`None`: no valid reading).
    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>);
    /// Ends the exploration stage: updates the weights (PI²-like) or computes the
    /// gradient (NAC). On error the weights are unchanged.
    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError>;
    /// Weights of probing trial `d` (NAC), or `None` when the learner does not probe.
    fn probe_weights(&self, d: usize) -> Option<Vec<f64>> {
        let _ = d;
        None
    }
    /// Reports the outcome of probing trial `d`.
    fn observe_probe(&mut self, d: usize, cost: Option<&CostTrace>) {
        let _ = (d, cost);
    }
    /// Ends the probing stage: commits the best learning rate. Returns the index of the
    /// probe whose cost stands as the epoch's test cost.
    fn end_probing(&mut self) -> Result<Option<usize>, LearnError> {
        Ok(None)
    }
    /// Ends the epoch (annealing of noise / learning rate).
    fn end_epoch(&mut self);
    /// Current exploration noise level (σ_P, σ_N, …) for display.
    fn noise_level(&self) -> f64;
}

/// Checks a trial's cost for finiteness and length.
pub(crate) fn check_cost(trial: usize, cost: &CostTrace, steps: usize) -> Result<(), LearnError> {
    if cost.per_step.len() != steps {
        return Err(LearnError::CostLength { trial, got: cost.per_step.len(), expected: steps });
    }
    if !cost.terminal.is_finite() || cost.per_step.iter().any(|q| !q.is_finite()) {
        return Err(LearnError::NonFiniteCost { trial });
    }
    Ok(())
}

/// Min–max exponentiated probabilities of RAS Appendix step 3:
/// `P_k ∝ exp(−c (S_k − min S) / (max S − min S))`, normalised over `k`.
///
/// Returns `None` when all `S_k` are equal (no information) — the caller then makes no
/// update for that time step.
pub fn minmax_probabilities(s: &[f64], c: f64, out: &mut Vec<f64>) -> Option<()> {
    let (lo, hi) = s.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let range = hi - lo;
    if range.is_nan() || range <= 0.0 || !range.is_finite() || range <= 1e-12 * hi.abs().max(lo.abs()) {
        return None;
    }
    out.clear();
    out.extend(s.iter().map(|v| (-c * (v - lo) / range).exp()));
    let sum: f64 = out.iter().sum();
    for p in out.iter_mut() {
        *p /= sum;
    }
    Some(())
}

/// Replaces `current` by `new` (same length, finite), the shared `set_weights`.
pub(crate) fn replace_weights(current: &mut [f64], new: &[f64]) -> Result<(), LearnError> {
    if new.len() != current.len() || !all_finite(new) {
        return Err(LearnError::Protocol("weights of wrong length or non-finite"));
    }
    current.copy_from_slice(new);
    Ok(())
}

/// `ω ← ω + γ δω`, refusing (and leaving ω unchanged) if the result is not finite.
pub(crate) fn apply_step(weights: &mut Vec<f64>, delta: &[f64], gamma: f64) -> Result<(), LearnError> {
    let new: Vec<f64> = weights.iter().zip(delta).map(|(w, d)| w + gamma * d).collect();
    if new.len() != weights.len() || !all_finite(&new) {
        return Err(LearnError::NonFiniteUpdate);
    }
    *weights = new;
    Ok(())
}

/// Costs-to-go `S_{k,t} = q_term + Σ_{j≥t} q_{k,j}` of every trial, row-major `K × T`
/// (reverse cumulative sums), shared by PI² and PoWER.
pub(crate) fn costs_to_go<'a>(costs: impl Iterator<Item = &'a CostTrace>, steps: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for c in costs {
        let start = out.len();
        out.resize(start + steps, 0.0);
        let mut acc = c.terminal;
        for t in (0..steps).rev() {
            acc += c.per_step[t];
            out[start + t] = acc;
        }
    }
    out
}

/// `len` independent draws from `N(0, σ²)`: the exploration noise of PI², PoWER, PI^BB.
pub(crate) fn gaussian_vector(rng: &mut Rng, sigma: f64, len: usize) -> Vec<f64> {
    (0..len).map(|_| crate::rng::normal(rng, sigma)).collect()
}

/// True for a value equal to its default: configuration options added later are left out
/// of written files while they keep their default, so older files stay byte-identical.
pub(crate) fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// `min(1, e^{log_ratio})`, the truncated importance weight of a reused rollout (PI²-CMA,
/// PI^BB-CMA); 0 only for NaN (a ratio that overflows is above 1 and so exactly 1).
pub(crate) fn truncated_ratio(log_ratio: f64) -> f64 {
    if log_ratio.is_nan() { 0.0 } else { log_ratio.min(0.0).exp() }
}

/// Checks that every value is finite.
pub(crate) fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// 3 kernels, 4 steps, widely separated centres: the activation rows are (almost) one-hot —
/// kernel 0 leads at t = 0, kernel 1 at t = 1, kernel 2 at t = 2 and 3 — so `M ε` is the
/// leading kernel's noise and every number of an update can be followed by hand (the
/// learners' hand-case tests).
#[cfg(test)]
pub(crate) fn tiny_basis() -> Basis {
    let p = crate::dmp::DmpParams {
        kernels: 3,
        steps: 4,
        sigma_d: 1e-4,
        alpha: 20.0,
        dt_s: 0.01,
        ..crate::dmp::DmpParams::simulation()
    };
    // the parameters are valid: a failure here is a broken test set-up
    Basis::new(&p).expect("the tiny basis")
}
