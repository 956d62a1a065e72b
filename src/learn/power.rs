//! PoWER — policy learning by weighting exploration with the returns (Kober & Peters
//! 2009), with noise on the leading kernel as in PI² (RAS §4.3).
//!
//! Every exploration rollout is remembered with the weights it was run from (`θ_k`) and
//! its noise `ε_k`; the update uses the `n_best` best rollouts seen so far (importance
//! sampling), with the perturbation relative to the *current* weights,
//! `ε'_{k,t} = (θ_k − θ) + ε_{k,l(t)} e_{l(t)}`:
//!
//! ```text
//! θ ← θ + γ (Σ_k Σ_t W_t Q_{k,t})⁻¹ Σ_k Σ_t W_t ε'_{k,t} Q_{k,t},   W_t = ψ_t ψ_tᵀ / ψ_tᵀψ_t
//! ```
//!
//! PoWER needs positive returns; costs-to-go `S_{k,t}` are turned into
//! `Q_{k,t} = exp(−c (S_{k,t} − min_k S)/(max_k S − min_k S))` over the selected rollouts
//! (the same transform PI² uses, so the two differ only in memory / importance sampling
//! and in the absence of PI²'s (T−t) weighting).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::{LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost, minmax_probabilities};
use crate::dmp::Basis;
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::Rng;

/// PoWER parameters, checked by [`Power::new`]; defaults σ 30, 7 trials, 10 kept, `c` 10.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PowerConfig {
    /// Exploration noise σ on the leading kernel.
    pub sigma: f64,
    /// Exploration trials per epoch.
    pub trials: usize,
    /// Rollouts kept for importance sampling.
    pub n_best: usize,
    /// Exponent constant of the return transform.
    pub c: f64,
    /// Step factor (1 = the PoWER update as published).
    pub gamma: f64,
    /// Factor applied to σ after every epoch.
    pub sigma_decay: f64,
}

impl Default for PowerConfig {
    fn default() -> Self {
        Self { sigma: 30.0, trials: 7, n_best: 10, c: 10.0, gamma: 1.0, sigma_decay: 1.0 }
    }
}

/// One exploration rollout: the weights it ran from, its leading-kernel noise, its cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Rollout {
    base: Vec<f64>,
    noise: Vec<f64>,
    cost: CostTrace,
}

/// The PoWER learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Power {
    cfg: PowerConfig,
    weights: Vec<f64>,
    sigma: f64,
    memory: Vec<Rollout>,
}

impl Power {
    /// A learner starting from `weights`.
    pub fn new(cfg: PowerConfig, weights: Vec<f64>) -> Result<Self, LearnError> {
        error::non_negative("sigma", cfg.sigma)?;
        error::count_at_least("trials", cfg.trials, 1)?;
        error::count_at_least("n_best", cfg.n_best, 1)?;
        error::positive("c", cfg.c)?;
        error::positive("gamma", cfg.gamma)?;
        error::positive("sigma_decay", cfg.sigma_decay)?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Self { sigma: cfg.sigma, cfg, weights, memory: Vec::new() })
    }

    /// The update `δθ` from `rollouts` (base weights, noise, cost), relative to `weights`.
    fn delta(basis: &Basis, weights: &[f64], rollouts: &[&Rollout], c: f64) -> Result<Option<Vec<f64>>, LearnError> {
        let (t_count, l_count) = (basis.steps(), basis.kernels());
        if rollouts.len() < 2 {
            return Ok(None);
        }
        let k_count = rollouts.len();
        let to_go = super::costs_to_go(rollouts.iter().map(|r| &r.cost), t_count);
        let mut num = DVector::<f64>::zeros(l_count);
        let mut den = DMatrix::<f64>::zeros(l_count, l_count);
        let mut s = vec![0.0; k_count];
        let mut q = Vec::with_capacity(k_count);
        let mut informative = false;
        for t in 0..t_count {
            for k in 0..k_count {
                s[k] = to_go[k * t_count + t];
            }
            if minmax_probabilities(&s, c, &mut q).is_none() {
                continue;
            }
            informative = true;
            let psi = DVector::from_column_slice(basis.activation(t));
            let psi_sq = psi.dot(&psi);
            if psi_sq <= 0.0 {
                continue;
            }
            let lead = basis.leading()[t];
            let qsum: f64 = q.iter().sum();
            den.ger(qsum / psi_sq, &psi, &psi, 1.0);
            for (k, r) in rollouts.iter().enumerate() {
                let mut offset = DVector::from_iterator(l_count, r.base.iter().zip(weights).map(|(b, w)| b - w));
                offset[lead] += r.noise[lead];
                let proj = psi.dot(&offset) / psi_sq;
                num.axpy(q[k] * proj, &psi, 1.0);
            }
        }
        if !informative {
            return Ok(None);
        }
        let scale = den.amax().max(f64::MIN_POSITIVE);
        let inv = den.pseudo_inverse(1e-12 * scale).map_err(|_| LearnError::Singular("PoWER denominator"))?;
        let d: Vec<f64> = (inv * num).iter().copied().collect();
        if !all_finite(&d) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Some(d))
    }
}

impl ShapeLearner for Power {
    shape_learner_basics!(Method::Power, pi2_like);

    fn explore(&mut self, rng: &mut Rng, _steps: usize) -> Perturbation {
        Perturbation::LeadingKernel(super::gaussian_vector(rng, self.sigma, self.weights.len()))
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        if let (Perturbation::LeadingKernel(noise), Some(cost)) = (perturbation, cost) {
            self.memory.push(Rollout { base: self.weights.clone(), noise: noise.clone(), cost: cost.clone() });
        }
    }

    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError> {
        for (k, r) in self.memory.iter().enumerate() {
            if let Err(e) = check_cost(k, &r.cost, basis.steps()) {
                // a bad rollout must not poison later epochs either
                self.memory.retain(|r| check_cost(0, &r.cost, basis.steps()).is_ok());
                return Err(e);
            }
        }
        self.memory.sort_by(|a, b| a.cost.total().total_cmp(&b.cost.total()));
        self.memory.truncate(self.cfg.n_best);
        let selected: Vec<&Rollout> = self.memory.iter().collect();
        match Self::delta(basis, &self.weights, &selected, self.cfg.c)? {
            Some(d) => super::apply_step(&mut self.weights, &d, self.cfg.gamma),
            None => Ok(()),
        }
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

    use crate::learn::tiny_basis;

    /// With one-hot activations, PoWER's update of kernel l is the Q-weighted mean of the
    /// noise of l over the steps where l leads.
    #[test]
    fn weights_are_return_weighted_noise_means() {
        let b = tiny_basis();
        let mut p = Power::new(PowerConfig::default(), vec![0.0; 3]).unwrap();
        let cheap = CostTrace { per_step: vec![0.0; 4], terminal: 0.0 };
        let dear = CostTrace { per_step: vec![0.0; 4], terminal: 1.0 };
        p.observe_explore(&Perturbation::LeadingKernel(vec![1.0, 2.0, 3.0]), Some(&cheap));
        p.observe_explore(&Perturbation::LeadingKernel(vec![-1.0, -2.0, -3.0]), Some(&dear));
        p.end_exploration(&b).unwrap();
        // Q_cheap = 1, Q_dear = e^-10 at every step → δ_l = ε_l (1 − e^-10)/(1 + e^-10)
        let f = (1.0 - (-10.0f64).exp()) / (1.0 + (-10.0f64).exp());
        for (w, e) in p.weights().iter().zip([1.0, 2.0, 3.0]) {
            assert!((w - e * f).abs() < 1e-9, "{:?}", p.weights());
        }
    }

    #[test]
    fn equal_costs_make_no_update() {
        let b = tiny_basis();
        let mut p = Power::new(PowerConfig::default(), vec![0.5; 3]).unwrap();
        let c = CostTrace { per_step: vec![0.1; 4], terminal: 0.0 };
        p.observe_explore(&Perturbation::LeadingKernel(vec![1.0; 3]), Some(&c));
        p.observe_explore(&Perturbation::LeadingKernel(vec![-1.0; 3]), Some(&c));
        p.end_exploration(&b).unwrap();
        assert_eq!(p.weights(), &[0.5; 3]);
    }
}
