//! PI^BB — black-box policy improvement (Stulp & Sigaud 2012) as the baseline that
//! ignores the temporal structure: perturb the whole weight vector, `ε_k ~ N(0, σ² I)`,
//! constant over the trial; score each trial by its total cost `J_k`;
//! `P_k = exp(−h (J_k − min J)/(max J − min J))` normalised; `ω ← ω + Σ_k P_k ε_k`.
//! σ decays by `sigma_decay` per epoch (this variant has no covariance adaptation).

use serde::{Deserialize, Serialize};

use super::{LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost, minmax_probabilities};
use crate::dmp::Basis;
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::Rng;

/// PI^BB parameters, checked by [`PiBB::new`]; defaults σ 20, 7 trials, `h` 10, decay 0.9.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PiBBConfig {
    /// Initial σ of the weight perturbation.
    pub sigma: f64,
    /// Exploration trials per epoch.
    pub trials: usize,
    /// Exponent constant `h` of `P_k = exp(−h (J_k − min J)/(max J − min J))`; finite and > 0.
    pub h: f64,
    /// Factor applied to σ after every epoch.
    pub sigma_decay: f64,
}

impl Default for PiBBConfig {
    fn default() -> Self {
        Self { sigma: 20.0, trials: 7, h: 10.0, sigma_decay: 0.9 }
    }
}

/// The PI^BB learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PiBB {
    cfg: PiBBConfig,
    weights: Vec<f64>,
    sigma: f64,
    trials: Vec<(Vec<f64>, f64)>,
    bad_trial: Option<usize>,
}

impl PiBB {
    /// A learner starting from `weights`.
    pub fn new(cfg: PiBBConfig, weights: Vec<f64>) -> Result<Self, LearnError> {
        error::non_negative("sigma", cfg.sigma)?;
        error::count_at_least("trials", cfg.trials, 1)?;
        error::positive("h", cfg.h)?;
        error::positive("sigma_decay", cfg.sigma_decay)?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Self { sigma: cfg.sigma, cfg, weights, trials: Vec::new(), bad_trial: None })
    }
}

impl ShapeLearner for PiBB {
    shape_learner_basics!(Method::PiBB, pi2_like);

    fn explore(&mut self, rng: &mut Rng, _steps: usize) -> Perturbation {
        Perturbation::Weights(super::gaussian_vector(rng, self.sigma, self.weights.len()))
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        if let (Perturbation::Weights(eps), Some(cost)) = (perturbation, cost) {
            let index = self.trials.len();
            if check_cost(index, cost, cost.per_step.len()).is_err() {
                self.bad_trial.get_or_insert(index);
            }
            self.trials.push((eps.clone(), cost.total()));
        }
    }

    fn end_exploration(&mut self, _basis: &Basis) -> Result<(), LearnError> {
        let trials = std::mem::take(&mut self.trials);
        if let Some(trial) = self.bad_trial.take() {
            return Err(LearnError::NonFiniteCost { trial });
        }
        if trials.len() < 2 {
            return Ok(());
        }
        let j: Vec<f64> = trials.iter().map(|t| t.1).collect();
        let mut p = Vec::new();
        if minmax_probabilities(&j, self.cfg.h, &mut p).is_none() {
            return Ok(());
        }
        let mut delta = vec![0.0; self.weights.len()];
        for ((eps, _), pk) in trials.iter().zip(&p) {
            for (d, e) in delta.iter_mut().zip(eps) {
                *d += pk * e;
            }
        }
        super::apply_step(&mut self.weights, &delta, 1.0)
    }

    fn end_epoch(&mut self) {
        self.sigma *= self.cfg.sigma_decay;
    }

    fn noise_level(&self) -> f64 {
        self.sigma
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::DmpParams;

    #[test]
    fn update_is_probability_weighted_perturbation() {
        let b = Basis::new(&DmpParams { kernels: 2, steps: 3, ..DmpParams::simulation() }).unwrap();
        let mut l = PiBB::new(PiBBConfig::default(), vec![0.0, 0.0]).unwrap();
        let c = |j: f64| CostTrace { per_step: vec![0.0; 3], terminal: j };
        l.observe_explore(&Perturbation::Weights(vec![1.0, 0.0]), Some(&c(0.0)));
        l.observe_explore(&Perturbation::Weights(vec![0.0, 1.0]), Some(&c(1.0)));
        l.end_exploration(&b).unwrap();
        let pa = 1.0 / (1.0 + (-10.0f64).exp());
        assert!((l.weights()[0] - pa).abs() < 1e-12 && (l.weights()[1] - (1.0 - pa)).abs() < 1e-12);
    }
}
