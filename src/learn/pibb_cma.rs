//! PI^BB-CMA — black-box policy improvement with covariance-matrix adaptation and reuse
//! of the best earlier rollouts: a learner chosen for sample efficiency, not one of the
//! papers' (RAS runs PI² and NAC only).
//!
//! Sources:
//! * the reward-weighted averaging of whole-vector samples is PI^BB (Stulp & Sigaud 2012,
//!   "Policy improvement methods: between black-box optimization and episodic
//!   reinforcement learning": PI² with the cost of a whole rollout and parameter noise
//!   constant over it; the covariance adaptation is that of their PI²-CMA, ICML 2012);
//! * the covariance update and its low-pass filter are those of dmpbbo's
//!   `UpdaterCovarAdaptation` (Stulp, DmpBbo, `bbo/updaters/UpdaterCovarAdaptation.cpp`):
//!   `Σ_new = Σ_k P_k (x_k − θ)(x_k − θ)ᵀ` around the *current* mean (as CMA-ES's rank-μ
//!   update, Hansen 2016, "The CMA Evolution Strategy: A Tutorial", without the
//!   evolution paths), optionally its diagonal only, then `Σ ← (1 − λ) Σ + λ Σ_new`; its
//!   relative eigenvalue floor `ρ · λ_max` is that file's `relative_lower_bound` (its
//!   absolute floor is a base level on the diagonal; ours raises every eigenvalue to
//!   `σ_min²`, and the cap `σ_max²` is ours too);
//! * reuse of earlier rollouts follows PoWER (Kober & Peters 2009, "Policy search for motor
//!   primitives in robotics", §3: the best rollouts so far enter every update), here with
//!   an explicit, truncated importance weight `w_k = min(1, N(x_k; θ, Σ) / q_k(x_k))`,
//!   `q_k` the density the rollout was drawn from (truncated importance sampling, Ionides
//!   2008, "Truncated importance sampling", J. Comput. Graph. Stat. 17(2)), so a rollout
//!   the current distribution would rarely draw counts less.
//!
//! One epoch: draw `K` samples `x_k = θ + ε_k`, `ε_k ~ N(0, Σ)` (`ε = C z` with `C` the
//! Cholesky factor of Σ and `z ~ N(0, I)`); run them with the perturbation applied either
//! to every weight over the whole trial ([`Exploration::Weights`], as PI^BB) or, as PI²
//! does, to the leading kernel only ([`Exploration::LeadingKernel`]); the pool of the
//! update is the `K` new rollouts and the `reuse` best earlier ones, with costs `J_k` (the
//! trial's total cost) and importance weights `w_k` (1 for the new ones);
//!
//! ```text
//! P_k = w_k exp(−h (J_k − min J)/(max J − min J)) / Σ_j w_j exp(−h (J_j − min J)/(max J − min J))
//! θ  ← θ + γ Σ_k P_k (x_k − θ)
//! Σ  ← clamp((1 − λ) Σ + λ Σ_k P_k (x_k − θ_old)(x_k − θ_old)ᵀ)
//! ```
//!
//! The clamp keeps every eigenvalue in `[max(σ_min², ρ λ_max), σ_max²]`, so Σ stays
//! symmetric positive definite whatever the costs (σ_min > 0 is required), and the
//! exploration never grows past σ_max per direction — an operator bounds what a trial may
//! try. A pool with fewer than two rollouts, without a new one, or whose costs are all
//! equal makes no update;
//! a non-finite cost is a typed error and leaves θ, Σ and the memory unchanged.
//!
//! Not done here: CMA-ES's evolution paths and step-size control (the cumulative path
//! needs more generations than a session has epochs), per-time-step probabilities
//! (PI²-CMA proper; with leading-kernel noise its per-step covariance is rank one).

use nalgebra::{Cholesky, DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

use super::{LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost, minmax_probabilities};
use crate::dmp::Basis;
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::{self, Rng};

/// Which part of the covariance is adapted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum CovarianceUpdate {
    /// Σ stays σ² I (no adaptation: PI^BB with reuse).
    Off,
    /// The diagonal only (one σ per kernel).
    Diagonal,
    /// The whole matrix (correlations between kernels).
    #[default]
    Full,
}

/// How a sample perturbs the movement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Exploration {
    /// Every weight, constant over the trial (PI^BB).
    #[default]
    Weights,
    /// The leading kernel only, each kernel's value held while it leads (PI²).
    LeadingKernel,
}

/// PI^BB-CMA parameters, each checked by [`PiBBCmaConfig::validate`] against the range it
/// states; the defaults are the best of a small grid on the combined task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PiBBCmaConfig {
    /// Initial standard deviation σ of every weight (Σ₀ = σ² I), in weight units; in (0, 1e4].
    pub sigma: f64,
    /// New rollouts per epoch `K`, in [1, 1000].
    pub trials: usize,
    /// Eliteness `h` of the exponentiated costs, in (0, 700].
    pub h: f64,
    /// Step factor γ of the mean update (1 = reward-weighted averaging), in (0, 10].
    pub gamma: f64,
    /// What of Σ is adapted.
    pub covariance: CovarianceUpdate,
    /// Low-pass factor λ of the covariance update, in (0, 1] (1 = replace).
    pub covariance_rate: f64,
    /// Smallest standard deviation in any direction σ_min, in (0, σ_max].
    pub sigma_min: f64,
    /// Largest standard deviation in any direction σ_max, in [σ, 1e4].
    pub sigma_max: f64,
    /// Smallest eigenvalue relative to the largest ρ, in [0, 1].
    pub relative_floor: f64,
    /// Best earlier rollouts kept and reused in every update, in [0, 1000] (0 = none).
    pub reuse: usize,
    /// How a sample perturbs the movement.
    pub exploration: Exploration,
}

impl Default for PiBBCmaConfig {
    fn default() -> Self {
        // the best of a small grid on the combined task, seed 1 (README, "Fewer pours")
        Self {
            sigma: 40.0,
            trials: 7,
            h: 40.0,
            gamma: 1.0,
            covariance: CovarianceUpdate::Full,
            covariance_rate: 1.0,
            sigma_min: 1.0,
            sigma_max: 80.0,
            relative_floor: 0.05,
            reuse: 7,
            exploration: Exploration::Weights,
        }
    }
}

impl PiBBCmaConfig {
    /// Checks every value against its stated range.
    pub fn validate(&self) -> Result<(), LearnError> {
        error::in_range("sigma", self.sigma, f64::MIN_POSITIVE, 1e4, "in (0, 1e4]")?;
        error::in_range("trials", self.trials as f64, 1.0, 1000.0, "in [1, 1000]")?;
        error::in_range("h", self.h, f64::MIN_POSITIVE, 700.0, "in (0, 700] (larger underflows exp(−h·J))")?;
        error::in_range("gamma", self.gamma, f64::MIN_POSITIVE, 10.0, "in (0, 10]")?;
        error::in_range("covariance_rate", self.covariance_rate, f64::MIN_POSITIVE, 1.0, "in (0, 1]")?;
        error::in_range("sigma_max", self.sigma_max, self.sigma, 1e4, "in [sigma, 1e4]")?;
        error::in_range("sigma_min", self.sigma_min, f64::MIN_POSITIVE, self.sigma_max, "in (0, sigma_max]")?;
        error::in_range("relative_floor", self.relative_floor, 0.0, 1.0, "in [0, 1]")?;
        error::in_range("reuse", self.reuse as f64, 0.0, 1000.0, "in [0, 1000]")?;
        Ok(())
    }
}

/// One rollout as the learner remembers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    /// The weights it ran with, `x = θ + ε`.
    pub x: Vec<f64>,
    /// `ln q(x)`: the log density of `x` under the distribution it was drawn from.
    pub log_density: f64,
    /// The trial's total cost `J`.
    pub cost: f64,
}

/// The PI^BB-CMA learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PiBBCma {
    cfg: PiBBCmaConfig,
    weights: Vec<f64>,
    /// Σ, row-major `L × L`.
    covariance: Vec<f64>,
    fresh: Vec<Sample>,
    memory: Vec<Sample>,
    bad_trial: Option<usize>,
}

/// The outcome of one update, for tests and displays.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// New mean θ (`θ + γ Σ_k P_k (x_k − θ)`), which becomes the learner's weights.
    pub mean: Vec<f64>,
    /// New covariance Σ, row-major.
    pub covariance: Vec<f64>,
    /// Probability `P_k` of every pooled rollout (new ones first, then the reused).
    pub probabilities: Vec<f64>,
    /// Importance weight `w_k` of every pooled rollout.
    pub importance: Vec<f64>,
}

impl PiBBCma {
    /// A learner starting from `weights` with Σ = σ² I.
    pub fn new(cfg: PiBBCmaConfig, weights: Vec<f64>) -> Result<Self, LearnError> {
        cfg.validate()?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        let l = weights.len();
        let covariance = DMatrix::<f64>::from_diagonal_element(l, l, cfg.sigma * cfg.sigma);
        Ok(Self {
            covariance: covariance.as_slice().to_vec(),
            cfg,
            weights,
            fresh: Vec::new(),
            memory: Vec::new(),
            bad_trial: None,
        })
    }

    /// The parameters the learner was built with; Σ as adapted is [`PiBBCma::covariance`].
    pub fn config(&self) -> &PiBBCmaConfig {
        &self.cfg
    }

    /// The current covariance Σ (`L × L`).
    pub fn covariance(&self) -> DMatrix<f64> {
        let l = self.weights.len();
        DMatrix::from_row_slice(l, l, &self.covariance)
    }

    /// The earlier rollouts kept for reuse, best first.
    pub fn memory(&self) -> &[Sample] {
        &self.memory
    }

    /// `ln N(x; mean, Σ)`, or `None` when Σ is not positive definite.
    pub fn log_density(x: &[f64], mean: &[f64], covariance: &DMatrix<f64>) -> Option<f64> {
        let l = mean.len();
        let chol = Cholesky::new(covariance.clone())?;
        let d = DVector::from_iterator(l, x.iter().zip(mean).map(|(a, b)| a - b));
        let z = chol.l().solve_lower_triangular(&d)?;
        let log_det: f64 = chol.l().diagonal().iter().map(|v| 2.0 * v.ln()).sum();
        let value = -0.5 * (z.dot(&z) + log_det + l as f64 * (2.0 * std::f64::consts::PI).ln());
        value.is_finite().then_some(value)
    }

    /// The update from the new rollouts `fresh` and the reused `reused` around `mean`, Σ
    /// (steps of the module docs), or `None` when the pool carries no information.
    pub fn update(
        cfg: &PiBBCmaConfig,
        mean: &[f64],
        covariance: &DMatrix<f64>,
        fresh: &[Sample],
        reused: &[Sample],
    ) -> Result<Option<Update>, LearnError> {
        let l = mean.len();
        let pool: Vec<&Sample> = fresh.iter().chain(reused).collect();
        for (k, s) in pool.iter().enumerate() {
            if !s.cost.is_finite() {
                return Err(LearnError::NonFiniteCost { trial: k });
            }
            if s.x.len() != l || !all_finite(&s.x) {
                return Err(LearnError::Protocol("sample of wrong length or non-finite"));
            }
        }
        // the memory alone (every new reading rejected) is old news: no update
        if pool.len() < 2 || fresh.is_empty() {
            return Ok(None);
        }
        let mut importance = vec![1.0; fresh.len()];
        for s in reused {
            let now = Self::log_density(&s.x, mean, covariance).ok_or(LearnError::Singular("PI^BB-CMA covariance"))?;
            importance.push(super::truncated_ratio(now - s.log_density));
        }
        let costs: Vec<f64> = pool.iter().map(|s| s.cost).collect();
        let mut p = Vec::with_capacity(pool.len());
        if minmax_probabilities(&costs, cfg.h, &mut p).is_none() {
            return Ok(None);
        }
        for (pk, w) in p.iter_mut().zip(&importance) {
            *pk *= w;
        }
        let total: f64 = p.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return Ok(None);
        }
        for pk in &mut p {
            *pk /= total;
        }
        let mut step = DVector::<f64>::zeros(l);
        let mut spread = DMatrix::<f64>::zeros(l, l);
        for (s, pk) in pool.iter().zip(&p) {
            let d = DVector::from_iterator(l, s.x.iter().zip(mean).map(|(x, m)| x - m));
            step.axpy(*pk, &d, 1.0);
            spread.ger(*pk, &d, &d, 1.0);
        }
        let new_mean: Vec<f64> = mean.iter().zip(step.iter()).map(|(m, d)| m + cfg.gamma * d).collect();
        let new_cov = match cfg.covariance {
            CovarianceUpdate::Off => covariance.clone(),
            CovarianceUpdate::Diagonal | CovarianceUpdate::Full => {
                if cfg.covariance == CovarianceUpdate::Diagonal {
                    spread = DMatrix::from_diagonal(&spread.diagonal());
                }
                let mixed = covariance * (1.0 - cfg.covariance_rate) + spread * cfg.covariance_rate;
                clamp_eigenvalues(mixed, cfg)?
            }
        };
        if !all_finite(&new_mean) || !all_finite(new_cov.as_slice()) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Some(Update { mean: new_mean, covariance: row_major(&new_cov), probabilities: p, importance }))
    }

    fn noise_of(perturbation: &Perturbation) -> Option<&[f64]> {
        match perturbation {
            Perturbation::Weights(e) | Perturbation::LeadingKernel(e) => Some(e),
            _ => None,
        }
    }
}

/// Σ with its eigenvalues clamped to `[max(σ_min², ρ λ_max), σ_max²]` and made exactly
/// symmetric.
fn clamp_eigenvalues(m: DMatrix<f64>, cfg: &PiBBCmaConfig) -> Result<DMatrix<f64>, LearnError> {
    if !all_finite(m.as_slice()) {
        return Err(LearnError::NonFiniteUpdate);
    }
    let sym = (&m + m.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let top = eig.eigenvalues.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = (cfg.sigma_min * cfg.sigma_min).max(cfg.relative_floor * top);
    let hi = cfg.sigma_max * cfg.sigma_max;
    let values = eig.eigenvalues.map(|v| v.clamp(lo.min(hi), hi));
    let v = &eig.eigenvectors;
    let out = v * DMatrix::from_diagonal(&values) * v.transpose();
    Ok((&out + out.transpose()) * 0.5)
}

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

impl ShapeLearner for PiBBCma {
    shape_learner_basics!(Method::PiBBCma, pi2_like);

    fn explore(&mut self, rng: &mut Rng, _steps: usize) -> Perturbation {
        let l = self.weights.len();
        let z = DVector::from_iterator(l, (0..l).map(|_| rng::normal(rng, 1.0)));
        let cov = self.covariance();
        // Σ is kept positive definite (clamp_eigenvalues); the diagonal is the fallback
        // should rounding ever defeat the factorisation
        let eps: Vec<f64> = match Cholesky::new(cov.clone()) {
            Some(c) => (c.l() * z).iter().copied().collect(),
            None => z.iter().zip(cov.diagonal().iter()).map(|(z, v)| z * v.max(0.0).sqrt()).collect(),
        };
        match self.cfg.exploration {
            Exploration::Weights => Perturbation::Weights(eps),
            Exploration::LeadingKernel => Perturbation::LeadingKernel(eps),
        }
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        let (Some(eps), Some(cost)) = (Self::noise_of(perturbation), cost) else {
            return;
        };
        let index = self.fresh.len();
        if eps.len() != self.weights.len() || check_cost(index, cost, cost.per_step.len()).is_err() {
            self.bad_trial.get_or_insert(index);
            return;
        }
        let x: Vec<f64> = self.weights.iter().zip(eps).map(|(w, e)| w + e).collect();
        let log_density = Self::log_density(&x, &self.weights, &self.covariance()).unwrap_or(f64::NEG_INFINITY);
        self.fresh.push(Sample { x, log_density, cost: cost.total() });
    }

    fn end_exploration(&mut self, _basis: &Basis) -> Result<(), LearnError> {
        let fresh = std::mem::take(&mut self.fresh);
        if let Some(trial) = self.bad_trial.take() {
            return Err(LearnError::NonFiniteCost { trial });
        }
        let update = Self::update(&self.cfg, &self.weights, &self.covariance(), &fresh, &self.memory)?;
        // the new rollouts join the memory whether or not they moved the mean
        self.memory.extend(fresh);
        self.memory.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        self.memory.truncate(self.cfg.reuse);
        if let Some(u) = update {
            self.weights = u.mean;
            self.covariance = u.covariance;
        }
        Ok(())
    }

    fn end_epoch(&mut self) {}

    /// The root mean square of the standard deviations of the weights, `√(tr Σ / L)`.
    fn noise_level(&self) -> f64 {
        let l = self.weights.len().max(1);
        let trace: f64 = (0..self.weights.len()).map(|i| self.covariance[i * self.weights.len() + i]).sum();
        (trace / l as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(x: [f64; 2], cost: f64) -> Sample {
        Sample { x: x.to_vec(), log_density: 0.0, cost }
    }

    fn cfg() -> PiBBCmaConfig {
        PiBBCmaConfig {
            sigma: 1.0,
            sigma_min: 1e-3,
            sigma_max: 10.0,
            relative_floor: 0.0,
            h: 10.0,
            ..PiBBCmaConfig::default()
        }
    }

    /// Three rollouts of a two-weight problem around θ = (0, 0), Σ = I, with costs 0, 0.5
    /// and 1: the min–max normalised costs are 0, ½, 1, so
    /// `P ∝ (1, e^{−5}, e^{−10})`; the mean moves to `Σ P_k x_k` and the covariance is
    /// `Σ P_k x_k x_kᵀ` (λ = 1), every number below written out by hand.
    #[test]
    fn covariance_update_on_three_rollouts_by_hand() {
        let fresh = [sample([1.0, 0.0], 0.0), sample([0.0, 2.0], 0.5), sample([-1.0, -1.0], 1.0)];
        let id = DMatrix::<f64>::identity(2, 2);
        let u = PiBBCma::update(&cfg(), &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        let (a, b, c) = (1.0, (-5.0f64).exp(), (-10.0f64).exp());
        let s = a + b + c;
        let p = [a / s, b / s, c / s];
        for (got, want) in u.probabilities.iter().zip(&p) {
            assert!((got - want).abs() < 1e-15);
        }
        // mean: P₁ (1, 0) + P₂ (0, 2) + P₃ (−1, −1)
        let mean = [p[0] - p[2], 2.0 * p[1] - p[2]];
        assert!((u.mean[0] - mean[0]).abs() < 1e-15 && (u.mean[1] - mean[1]).abs() < 1e-15, "{:?}", u.mean);
        // covariance: P₁ [[1,0],[0,0]] + P₂ [[0,0],[0,4]] + P₃ [[1,1],[1,1]]
        let want = [p[0] + p[2], p[2], p[2], 4.0 * p[1] + p[2]];
        for (got, w) in u.covariance.iter().zip(&want) {
            assert!((got - w).abs() < 1e-12, "{:?} vs {want:?}", u.covariance);
        }
        // the diagonal-only update drops the correlation p₃ and keeps the variances
        let diag = PiBBCmaConfig { covariance: CovarianceUpdate::Diagonal, ..cfg() };
        let u = PiBBCma::update(&diag, &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        assert!(u.covariance[1].abs() < 1e-15 && (u.covariance[0] - want[0]).abs() < 1e-12);
        // λ = ½ mixes with the old Σ = I; with the update off Σ stays I
        let half = PiBBCmaConfig { covariance_rate: 0.5, ..cfg() };
        let u = PiBBCma::update(&half, &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        assert!((u.covariance[0] - (0.5 + 0.5 * want[0])).abs() < 1e-12);
        assert!((u.covariance[1] - 0.5 * want[1]).abs() < 1e-12);
        let off = PiBBCmaConfig { covariance: CovarianceUpdate::Off, ..cfg() };
        let u = PiBBCma::update(&off, &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        assert_eq!(u.covariance, vec![1.0, 0.0, 0.0, 1.0]);
    }

    /// The floors: the hand case's covariance `[[P₁+P₃, P₃],[P₃, 4P₂+P₃]]` has eigenvalues
    /// ≈ 0.993 and ≈ 0.027; σ_min = 0.5 raises the small one to 0.25, and σ_max = 0.8 caps
    /// the large one at 0.64.
    #[test]
    fn eigenvalues_are_clamped_between_the_floors() {
        let fresh = [sample([1.0, 0.0], 0.0), sample([0.0, 2.0], 0.5), sample([-1.0, -1.0], 1.0)];
        let id = DMatrix::<f64>::identity(2, 2);
        let c = PiBBCmaConfig { sigma: 0.5, sigma_min: 0.5, sigma_max: 0.8, ..cfg() };
        let u = PiBBCma::update(&c, &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        let eig = SymmetricEigen::new(DMatrix::from_row_slice(2, 2, &u.covariance));
        let mut v: Vec<f64> = eig.eigenvalues.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        assert!((v[0] - 0.25).abs() < 1e-12 && (v[1] - 0.64).abs() < 1e-12, "{v:?}");
        // relative floor ρ = 0.5 of the largest eigenvalue (≈ 0.993)
        let c = PiBBCmaConfig { relative_floor: 0.5, ..cfg() };
        let u = PiBBCma::update(&c, &[0.0, 0.0], &id, &fresh, &[]).unwrap().unwrap();
        let eig = SymmetricEigen::new(DMatrix::from_row_slice(2, 2, &u.covariance));
        let (lo, hi) = eig.eigenvalues.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        assert!((lo - 0.5 * hi).abs() < 1e-12, "{lo} {hi}");
    }

    /// A reused rollout drawn from N((1, 0), I) at x = (1, 0), now that θ = (0, 0) and
    /// Σ = I: `w = N(x; θ, Σ) / N(x; θ_old, Σ_old) = e^{−½} / 1 = e^{−½}`. One drawn from a
    /// wider N(0, 4I) at x = (0, 0): ratio `(1/2π) / (1/8π) = 4`, truncated to 1.
    #[test]
    fn importance_weights_of_reused_rollouts_by_hand() {
        let id = DMatrix::<f64>::identity(2, 2);
        let old_narrow = PiBBCma::log_density(&[1.0, 0.0], &[1.0, 0.0], &id).unwrap();
        assert!((old_narrow - (-(2.0 * std::f64::consts::PI).ln())).abs() < 1e-15);
        let wide = id.clone() * 4.0;
        let old_wide = PiBBCma::log_density(&[0.0, 0.0], &[0.0, 0.0], &wide).unwrap();
        assert!((old_wide - (-(8.0 * std::f64::consts::PI).ln())).abs() < 1e-14);
        let fresh = [sample([0.5, 0.5], 0.2)];
        let reused = [
            Sample { x: vec![1.0, 0.0], log_density: old_narrow, cost: 0.0 },
            Sample { x: vec![0.0, 0.0], log_density: old_wide, cost: 1.0 },
        ];
        let u = PiBBCma::update(&cfg(), &[0.0, 0.0], &id, &fresh, &reused).unwrap().unwrap();
        assert_eq!(u.importance[0], 1.0);
        assert!((u.importance[1] - (-0.5f64).exp()).abs() < 1e-15, "{:?}", u.importance);
        assert_eq!(u.importance[2], 1.0);
        // the probabilities carry the weights: costs 0.2, 0, 1 → normalised 0.2, 0, 1
        let raw = [(-2.0f64).exp(), (-0.5f64).exp(), (-10.0f64).exp()];
        let s: f64 = raw.iter().sum();
        for (got, want) in u.probabilities.iter().zip(raw.iter().map(|r| r / s)) {
            assert!((got - want).abs() < 1e-15, "{:?}", u.probabilities);
        }
    }

    #[test]
    fn memory_keeps_the_best_rollouts_and_reuses_them() {
        let b =
            Basis::new(&crate::dmp::DmpParams { kernels: 2, steps: 3, ..crate::dmp::DmpParams::simulation() }).unwrap();
        let c = PiBBCmaConfig { reuse: 2, trials: 3, ..cfg() };
        let mut l = PiBBCma::new(c, vec![0.0, 0.0]).unwrap();
        let trace = |j: f64| CostTrace { per_step: vec![0.0; 3], terminal: j };
        for (e, j) in [([1.0, 0.0], 0.3), ([0.0, 1.0], 0.1), ([-1.0, 0.0], 0.2)] {
            l.observe_explore(&Perturbation::Weights(e.to_vec()), Some(&trace(j)));
        }
        l.end_exploration(&b).unwrap();
        let kept: Vec<f64> = l.memory().iter().map(|s| s.cost).collect();
        assert_eq!(kept, vec![0.1, 0.2]);
        // the kept samples are the weights they ran with
        assert_eq!(l.memory()[0].x, vec![0.0, 1.0]);
        // a rejected reading is no sample; a NaN cost is an error that changes nothing
        let before = l.clone();
        l.observe_explore(&Perturbation::Weights(vec![0.5, 0.5]), None);
        l.observe_explore(&Perturbation::Weights(vec![0.5, 0.5]), Some(&trace(f64::NAN)));
        assert!(matches!(l.end_exploration(&b), Err(LearnError::NonFiniteCost { trial: 0 })));
        assert_eq!((l.weights(), l.covariance(), l.memory()), (before.weights(), before.covariance(), before.memory()));
    }

    #[test]
    fn exploration_draws_with_the_covariance() {
        // Σ = diag(4, 0.25) after a diagonal update: the draws scale by 2 and 0.5
        let mut l = PiBBCma::new(cfg(), vec![0.0, 0.0]).unwrap();
        l.covariance = vec![4.0, 0.0, 0.0, 0.25];
        let mut a = rng::seeded(5);
        let mut b = rng::seeded(5);
        let Perturbation::Weights(e) = l.explore(&mut a, 3) else { unreachable!("weights exploration") };
        let z = [rng::normal(&mut b, 1.0), rng::normal(&mut b, 1.0)];
        assert!((e[0] - 2.0 * z[0]).abs() < 1e-15 && (e[1] - 0.5 * z[1]).abs() < 1e-15);
        assert!((l.noise_level() - (4.25f64 / 2.0).sqrt()).abs() < 1e-15);
        let lk =
            PiBBCma::new(PiBBCmaConfig { exploration: Exploration::LeadingKernel, ..cfg() }, vec![0.0; 2]).unwrap();
        assert!(matches!(lk.clone().explore(&mut a, 3), Perturbation::LeadingKernel(_)));
    }

    #[test]
    fn config_is_strict_and_ranged() {
        assert!(ron::from_str::<PiBBCmaConfig>("(sigma: 20, reuse: 0, covariance: Diagonal)").is_ok());
        assert!(ron::from_str::<PiBBCmaConfig>("(sigma_decay: 0.9)").is_err());
        for bad in [
            PiBBCmaConfig { sigma: 0.0, ..PiBBCmaConfig::default() },
            PiBBCmaConfig { sigma_min: 0.0, ..PiBBCmaConfig::default() },
            PiBBCmaConfig { sigma_max: 10.0, ..PiBBCmaConfig::default() },
            PiBBCmaConfig { covariance_rate: 1.5, ..PiBBCmaConfig::default() },
            PiBBCmaConfig { h: f64::NAN, ..PiBBCmaConfig::default() },
        ] {
            assert!(PiBBCma::new(bad.clone(), vec![0.0; 2]).is_err(), "{bad:?}");
        }
    }
}
