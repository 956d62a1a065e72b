//! Episodic natural actor-critic with a time-variant baseline (Peters & Schaal 2008), with
//! the RAS Appendix's learning-rate probing and independent annealing of σ_N.
//!
//! Exploration: the weights are used as they are and noise `ξ_{k,t} ~ N(0, σ_N²)` is
//! added to the acceleration `v̇` at every sample. The policy is `v̇ ~ N(v̄, σ_N²)`, so the
//! log-policy derivative with respect to `ω_l` is `δ_{k,t,l} = ξ_{k,t}/σ_N² · a_{t,l}/τ`
//! with `a_t` the basis row (σ_N is annealed independently, not learned, as in RAS).
//!
//! Update (Appendix steps 1–11; `η_{k,t} = Σ_{j≤t} δ_{k,j}`, rewards `r_{k,t} = −q_{k,t}`).
//! By default the reward is RAS §2.4.2's "correctly poured amount of liquid in each
//! discrete time step" ([`NacReward::PouredPerStep`], for which the schedule hands NAC the
//! cost `q_t = −a_target(t)`); [`NacReward::NegativeCost`] gives it eq. 13's cost with the
//! terminal cost in the last step, so that NAC optimises the same cost as PI²:
//!
//! ```text
//! F = Σ_k Σ_t η_{k,t} η_{k,t}ᵀ          g = Σ_k Σ_t η_{k,t} r_{k,t}
//! H = [Σ_k η_{k,t}]_t  (L × T)          ϑ_t = Σ_k r_{k,t}
//! Q = K⁻¹ (I + Hᵀ (K F − H Hᵀ)⁻¹ H)     b = Q (ϑ − Hᵀ F⁻¹ g)
//! g_NG = F⁻¹ (g − H b)
//! ```
//!
//! With `F = Σ η ηᵀ` this closed form is the least-squares solution of the baseline
//! regression `r_{k,t} ≈ η_{k,t}ᵀ w + b_t` (tested against a direct solve). The RAS
//! Appendix prints `F = Σ_t η_{k,t} δ_{k,t}ᵀ` in step 2 instead, and Peters & Schaal's
//! episodic NAC regresses returns on `[Σ_t δ_t, 1]`: the three are open readings
//! ([`NacFisher`]), `Σ η ηᵀ` the default.
//! Inverses are SVD pseudo-inverses: a singular F gives a minimum-norm gradient, never a
//! panic.
//!
//! Probing: `D` noise-free trials with `ω + γ_d g_NG`, `γ_d` evenly spaced over
//! `[γ_min, γ_max]` = [0.1, 1]; the best (lowest cost) is committed and stands as the
//! epoch's test trial. Then `σ_N ← 0.85 σ_N`.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::{EpochLayout, LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost};
use crate::dmp::{Basis, DmpParams};
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::{self, Rng};

/// NAC's immediate reward `r_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NacReward {
    /// `r_t = −q_t`, terminal cost in the last step: the cost PI² minimises (the reading
    /// of the code before the readings became options).
    NegativeCost,
    /// `r_t` = volume poured into the glass at step `t` (RAS §2.4.2, "the correctly poured
    /// amount of liquid in each discrete time step"): the default. On the robot only the
    /// total is known; it is given to the last step.
    #[default]
    PouredPerStep,
}

/// Which Fisher matrix NAC's natural gradient uses. With `η_{k,t} = Σ_{j≤t} δ_{k,j}`:
///
/// * [`NacFisher::BaselineRegression`] — `F = Σ_k Σ_t η_{k,t} η_{k,t}ᵀ` in the closed form
///   of steps 9–11, which is then exactly the least-squares solution of the per-step
///   regression `r_{k,t} ≈ η_{k,t}ᵀ w + b_t` (a time-variant baseline). It weighs an early
///   kernel's noise once per remaining step, so its `F` is several times the Fisher
///   information and its step correspondingly short. The reading of this code before the
///   readings became options, and still the default, so that every figure made with it
///   stays as it was.
/// * [`NacFisher::Printed`] — RAS Appendix, "Parameter update rule for the NAC", step 2 as
///   printed: `F = Σ_k Σ_t η_{k,t} δ_{k,t}ᵀ`, whose expectation is the trajectory's
///   Fisher information `Σ_t E[δ_t δ_tᵀ]` (the noise is independent across steps); `g`,
///   `H`, `ϑ` and steps 9–11 as above.
/// * [`NacFisher::EpisodicRegression`] — the episodic NAC of Peters & Schaal (2008,
///   "Natural Actor-Critic", Neurocomputing 71, Table 2): regress each trial's return
///   `R_k = Σ_t r_{k,t}` on `[Σ_t δ_{k,t}, 1]` (least squares by pseudo-inverse, minimum
///   norm when `K ≤ L`); the coefficients of `Σ δ` are the natural gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NacFisher {
    /// `Σ η ηᵀ`: the per-step baseline regression's exact solution.
    #[default]
    BaselineRegression,
    /// `Σ η δᵀ`: RAS Appendix step 2 as printed.
    Printed,
    /// Returns regressed on `[Σ_t δ_t, 1]` (Peters & Schaal 2008).
    EpisodicRegression,
}

impl NacFisher {
    /// The three readings, the default first; the tests run each of them.
    pub const ALL: [NacFisher; 3] = [Self::BaselineRegression, Self::Printed, Self::EpisodicRegression];

    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::BaselineRegression => "Σ ηηᵀ (baseline regression)",
            Self::Printed => "Σ ηδᵀ (RAS step 2 as printed)",
            Self::EpisodicRegression => "episodic regression (Peters & Schaal 2008)",
        }
    }
}

/// NAC parameters (RAS Table 1: K = 7, D = 10, σ_N = 10, decay 0.85, γ_N ∈ [0.1, 1]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NacConfig {
    /// Initial σ_N, the standard deviation of the acceleration noise; > 0, default 10.
    pub sigma: f64,
    /// Factor applied to σ_N after each gradient.
    pub sigma_decay: f64,
    /// Exploration trials K per epoch, each with fresh acceleration noise; ≥ 1, default 7.
    pub trials: usize,
    /// Probing trials D per epoch, learning rates evenly over `[gamma_min, gamma_max]`; default 10.
    pub probes: usize,
    /// Smallest probed learning rate.
    pub gamma_min: f64,
    /// Largest probed learning rate.
    pub gamma_max: f64,
    /// Relative singular-value cut-off of the pseudo-inverses.
    pub pinv_eps: f64,
    /// The immediate reward (default: the amount poured per step, RAS §2.4.2).
    #[serde(skip_serializing_if = "super::is_default")]
    pub reward: NacReward,
    /// The Fisher matrix of the natural gradient ([`NacFisher`]).
    #[serde(skip_serializing_if = "super::is_default")]
    pub fisher: NacFisher,
}

impl Default for NacConfig {
    fn default() -> Self {
        Self {
            sigma: 10.0,
            sigma_decay: 0.85,
            trials: 7,
            probes: 10,
            gamma_min: 0.1,
            gamma_max: 1.0,
            pinv_eps: 1e-10,
            reward: NacReward::PouredPerStep,
            fisher: NacFisher::BaselineRegression,
        }
    }
}

impl NacConfig {
    /// Checks `trials`, `probes` ≥ 1 and `sigma`, `sigma_decay`, `gamma_min`, `gamma_max`,
    /// `pinv_eps` finite and > 0; returns the first failure.
    pub fn validate(&self) -> Result<(), LearnError> {
        error::positive("sigma", self.sigma)?;
        error::positive("sigma_decay", self.sigma_decay)?;
        error::count_at_least("trials", self.trials, 1)?;
        error::count_at_least("probes", self.probes, 1)?;
        error::positive("gamma_min", self.gamma_min)?;
        error::positive("gamma_max", self.gamma_max)?;
        error::positive("pinv_eps", self.pinv_eps)?;
        Ok(())
    }

    /// Learning rate of probe `d`.
    pub fn probe_gamma(&self, d: usize) -> f64 {
        if self.probes <= 1 {
            return self.gamma_max;
        }
        self.gamma_min + (self.gamma_max - self.gamma_min) * d as f64 / (self.probes - 1) as f64
    }
}

/// The NAC learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nac {
    cfg: NacConfig,
    tau_s: f64,
    weights: Vec<f64>,
    sigma: f64,
    explored: Vec<(Vec<f64>, CostTrace)>,
    gradient: Option<Vec<f64>>,
    probe_costs: Vec<Option<f64>>,
}

impl Nac {
    /// A learner for a DMP with parameters `dmp` starting from `weights`.
    pub fn new(cfg: NacConfig, dmp: &DmpParams, weights: Vec<f64>) -> Result<Self, LearnError> {
        cfg.validate()?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Self {
            sigma: cfg.sigma,
            tau_s: dmp.tau_s,
            cfg,
            weights,
            explored: Vec::new(),
            gradient: None,
            probe_costs: Vec::new(),
        })
    }

    /// The parameters the learner was built with; σ_N now is [`ShapeLearner::noise_level`].
    pub fn config(&self) -> &NacConfig {
        &self.cfg
    }

    /// The last natural gradient, if computed this epoch.
    pub fn gradient(&self) -> Option<&[f64]> {
        self.gradient.as_deref()
    }

    /// Cumulative log-policy derivatives `η_{k,t}` (row-major `T × L`) of one trial.
    pub fn eligibility(basis: &Basis, noise: &[f64], sigma: f64, tau_s: f64) -> Vec<f64> {
        let (t_count, l_count) = (basis.steps(), basis.kernels());
        let mut eta = vec![0.0; t_count * l_count];
        let mut acc = vec![0.0; l_count];
        for t in 0..t_count {
            let scale = noise[t] / (sigma * sigma) / tau_s;
            for (l, a) in basis.activation(t).iter().enumerate() {
                acc[l] += scale * a;
            }
            eta[t * l_count..(t + 1) * l_count].copy_from_slice(&acc);
        }
        eta
    }

    /// Rewards `r_t = −q_t`, terminal cost in the last step.
    pub fn rewards(cost: &CostTrace) -> Vec<f64> {
        let mut r: Vec<f64> = cost.per_step.iter().map(|q| -q).collect();
        if let Some(last) = r.last_mut() {
            *last -= cost.terminal;
        }
        r
    }

    /// The Fisher matrix `F` of `reading` (`L × L`) from eligibilities `eta[k]` (`T × L`
    /// each); `None` for [`NacFisher::EpisodicRegression`], which has none of its own.
    pub fn fisher_matrix(eta: &[Vec<f64>], l_count: usize, reading: NacFisher) -> Option<DMatrix<f64>> {
        let mut f = DMatrix::<f64>::zeros(l_count, l_count);
        for e in eta {
            let t_count = e.len() / l_count.max(1);
            let mut prev = DVector::<f64>::zeros(l_count);
            for t in 0..t_count {
                let row = DVector::from_column_slice(&e[t * l_count..(t + 1) * l_count]);
                match reading {
                    NacFisher::BaselineRegression => f.ger(1.0, &row, &row, 1.0),
                    NacFisher::Printed => f.ger(1.0, &row, &(&row - &prev), 1.0),
                    NacFisher::EpisodicRegression => return None,
                }
                prev = row;
            }
        }
        Some(f)
    }

    /// Steps 1–11: the natural gradient from eligibilities `eta[k]` (`T × L` each) and
    /// rewards `rewards[k]` (length `T` each), with the Fisher matrix of `reading`.
    pub fn natural_gradient(
        eta: &[Vec<f64>],
        rewards: &[Vec<f64>],
        l_count: usize,
        pinv_eps: f64,
        reading: NacFisher,
    ) -> Result<Vec<f64>, LearnError> {
        let k_count = eta.len();
        if k_count == 0 || rewards.len() != k_count {
            return Err(LearnError::Protocol("natural gradient needs one reward series per trial"));
        }
        let t_count = rewards[0].len();
        if eta.iter().any(|e| e.len() != t_count * l_count) || rewards.iter().any(|r| r.len() != t_count) {
            return Err(LearnError::Protocol("natural gradient needs T × L eligibilities and T rewards per trial"));
        }
        let pinv = |m: DMatrix<f64>, what: &'static str| -> Result<DMatrix<f64>, LearnError> {
            let scale = m.amax().max(f64::MIN_POSITIVE);
            m.pseudo_inverse(pinv_eps * scale).map_err(|_| LearnError::Singular(what))
        };
        let out: Vec<f64> = match Self::fisher_matrix(eta, l_count, reading) {
            None => {
                // returns on [Σ_t δ_t, 1] = [η_{k,T}, 1]
                let mut psi = DMatrix::<f64>::zeros(k_count, l_count + 1);
                let mut returns = DVector::<f64>::zeros(k_count);
                for (k, (e, r)) in eta.iter().zip(rewards).enumerate() {
                    for l in 0..l_count {
                        psi[(k, l)] = e[(t_count - 1) * l_count + l];
                    }
                    psi[(k, l_count)] = 1.0;
                    returns[k] = r.iter().sum();
                }
                let coef = pinv(psi, "returns regression [Σ δ, 1]")? * returns;
                coef.iter().take(l_count).copied().collect()
            }
            Some(f) => {
                let mut g = DVector::<f64>::zeros(l_count);
                let mut h = DMatrix::<f64>::zeros(l_count, t_count);
                let mut theta = DVector::<f64>::zeros(t_count);
                for (e, r) in eta.iter().zip(rewards) {
                    for t in 0..t_count {
                        let row = DVector::from_column_slice(&e[t * l_count..(t + 1) * l_count]);
                        g.axpy(r[t], &row, 1.0);
                        let mut col = h.column_mut(t);
                        col += &row;
                        theta[t] += r[t];
                    }
                }
                let f_inv = pinv(f.clone(), "Fisher matrix F")?;
                let kf_hh = &f * k_count as f64 - &h * h.transpose();
                let inner = pinv(kf_hh, "K F − H Hᵀ")?;
                let q = (DMatrix::<f64>::identity(t_count, t_count) + h.transpose() * inner * &h) / k_count as f64;
                let f_inv_g = &f_inv * &g;
                let b = &q * (&theta - h.transpose() * &f_inv_g);
                let g_ng = &f_inv * (&g - &h * &b);
                g_ng.iter().copied().collect()
            }
        };
        if !all_finite(&out) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(out)
    }
}

impl ShapeLearner for Nac {
    shape_learner_basics!(Method::Nac);

    fn layout(&self) -> EpochLayout {
        EpochLayout { explore: self.cfg.trials, probe: self.cfg.probes, test: false }
    }

    fn explore(&mut self, rng: &mut Rng, steps: usize) -> Perturbation {
        Perturbation::acceleration(rng, self.sigma, steps)
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        if let (Perturbation::Acceleration(xi), Some(cost)) = (perturbation, cost) {
            self.explored.push((xi.clone(), cost.clone()));
        }
    }

    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError> {
        self.gradient = None;
        self.probe_costs = vec![None; self.cfg.probes];
        let explored = std::mem::take(&mut self.explored);
        let steps = basis.steps();
        let mut eta = Vec::with_capacity(explored.len());
        let mut rewards = Vec::with_capacity(explored.len());
        for (k, (xi, cost)) in explored.iter().enumerate() {
            check_cost(k, cost, steps)?;
            if xi.len() != steps {
                return Err(LearnError::Protocol("acceleration noise of wrong length"));
            }
            eta.push(Self::eligibility(basis, xi, self.sigma, self.tau_s));
            rewards.push(Self::rewards(cost));
        }
        let result = if explored.len() < 2 {
            Ok(None)
        } else {
            Self::natural_gradient(&eta, &rewards, basis.kernels(), self.cfg.pinv_eps, self.cfg.fisher).map(Some)
        };
        // σ_N is annealed after the gradient whatever happened (RAS Appendix step c)
        self.sigma *= self.cfg.sigma_decay;
        self.gradient = result?;
        Ok(())
    }

    fn probe_weights(&self, d: usize) -> Option<Vec<f64>> {
        let gamma = self.cfg.probe_gamma(d);
        Some(match &self.gradient {
            Some(g) => self.weights.iter().zip(g).map(|(w, gi)| w + gamma * gi).collect(),
            None => self.weights.clone(),
        })
    }

    fn observe_probe(&mut self, d: usize, cost: Option<&CostTrace>) {
        if let Some(slot) = self.probe_costs.get_mut(d) {
            *slot = cost.map(CostTrace::total).filter(|c| c.is_finite());
        }
    }

    fn end_probing(&mut self) -> Result<Option<usize>, LearnError> {
        let best = self
            .probe_costs
            .iter()
            .enumerate()
            .filter_map(|(d, c)| c.map(|c| (d, c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(d, _)| d);
        if let (Some(d), Some(_)) = (best, &self.gradient)
            && let Some(w) = self.probe_weights(d)
        {
            self.weights = w;
        }
        self.gradient = None;
        Ok(best)
    }

    fn end_epoch(&mut self) {}

    fn noise_level(&self) -> f64 {
        self.sigma
    }
}

impl Perturbation {
    /// An `Acceleration` perturbation of length `steps` with `N(0, σ²)` draws.
    pub fn acceleration(rng: &mut Rng, sigma: f64, steps: usize) -> Perturbation {
        Perturbation::Acceleration((0..steps).map(|_| rng::normal(rng, sigma)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny_basis() -> Basis {
        let p = DmpParams { kernels: 3, steps: 4, sigma_d: 0.05, alpha: 20.0, dt_s: 0.01, ..DmpParams::simulation() };
        Basis::new(&p).unwrap()
    }

    /// The closed form of steps 9–11 equals the least-squares solution of
    /// `r_{k,t} ≈ η_{k,t}ᵀ w + b_t`, solved directly as one (L + T)-dimensional system.
    #[test]
    fn natural_gradient_equals_direct_regression_solve() {
        let b = tiny_basis();
        let noises = [[1.0, -0.5, 0.3, 2.0], [-0.7, 0.2, 1.1, -0.4], [0.4, 0.9, -1.3, 0.6]];
        let costs = [[0.1, 0.0, 0.2, 0.3], [0.0, 0.4, 0.1, 0.0], [0.3, 0.1, 0.0, 0.2]];
        let (t_count, l_count) = (4, 3);
        let eta: Vec<Vec<f64>> = noises.iter().map(|n| Nac::eligibility(&b, n, 1.0, 1.0)).collect();
        let rewards: Vec<Vec<f64>> = costs.iter().map(|c| c.iter().map(|q| -q).collect()).collect();
        let g_ng = Nac::natural_gradient(&eta, &rewards, l_count, 1e-12, NacFisher::BaselineRegression).unwrap();
        // direct: rows [η_{k,t}ᵀ, e_tᵀ], targets r_{k,t}
        let mut a = DMatrix::<f64>::zeros(3 * t_count, l_count + t_count);
        let mut y = DVector::<f64>::zeros(3 * t_count);
        for k in 0..3 {
            for t in 0..t_count {
                let row = k * t_count + t;
                for l in 0..l_count {
                    a[(row, l)] = eta[k][t * l_count + l];
                }
                a[(row, l_count + t)] = 1.0;
                y[row] = rewards[k][t];
            }
        }
        let sol = a.svd(true, true).solve(&y, 1e-12).unwrap();
        for l in 0..l_count {
            assert!((g_ng[l] - sol[l]).abs() < 1e-8 * sol[l].abs().max(1.0), "{g_ng:?} vs {sol}");
        }
    }

    /// The three readings on a hand case: 2 trials, 2 kernels, 3 steps, every matrix
    /// written out. η₁ = [1,0], [1,2], [3,2] (δ₁ = [1,0], [0,2], [2,0]);
    /// η₂ = [0,1], [−1,1], [−1,0] (δ₂ = [0,1], [−1,0], [0,−1]).
    #[test]
    fn the_three_fisher_readings_on_a_hand_case() {
        let eta = vec![vec![1.0, 0.0, 1.0, 2.0, 3.0, 2.0], vec![0.0, 1.0, -1.0, 1.0, -1.0, 0.0]];
        let m = |a: [f64; 4]| DMatrix::from_row_slice(2, 2, &a);
        // Σ ηηᵀ = [11 8; 8 8] + [2 −1; −1 2]
        assert_eq!(Nac::fisher_matrix(&eta, 2, NacFisher::BaselineRegression), Some(m([13.0, 7.0, 7.0, 10.0])));
        // Σ ηδᵀ = ([1 0; 0 0] + [0 2; 0 4] + [6 0; 4 0]) + ([0 0; 0 1] + [1 0; −1 0] + [0 1; 0 0])
        assert_eq!(Nac::fisher_matrix(&eta, 2, NacFisher::Printed), Some(m([8.0, 3.0, 3.0, 5.0])));
        assert_eq!(Nac::fisher_matrix(&eta, 2, NacFisher::EpisodicRegression), None);
        // episodic: returns R = [3, 0] on Ψ = [3 2 1; −1 0 1]; the minimum-norm solution
        // Ψᵀ(ΨΨᵀ)⁻¹R = Ψᵀ [0.25, 0.25] = [0.5, 0.5, 0.5]
        let rewards = vec![vec![1.0, 0.0, 2.0], vec![0.0, 1.0, -1.0]];
        let g = Nac::natural_gradient(&eta, &rewards, 2, 1e-12, NacFisher::EpisodicRegression).unwrap();
        assert!((g[0] - 0.5).abs() < 1e-12 && (g[1] - 0.5).abs() < 1e-12, "{g:?}");
        // the printed F enters the same closed form: it changes the gradient
        let printed = Nac::natural_gradient(&eta, &rewards, 2, 1e-12, NacFisher::Printed).unwrap();
        let baseline = Nac::natural_gradient(&eta, &rewards, 2, 1e-12, NacFisher::BaselineRegression).unwrap();
        assert!(printed.iter().zip(&baseline).any(|(a, b)| (a - b).abs() > 1e-6), "{printed:?} {baseline:?}");
    }

    #[test]
    fn eligibility_is_cumulative_log_derivative() {
        let b = tiny_basis();
        let eta = Nac::eligibility(&b, &[2.0, 0.0, 0.0, 0.0], 2.0, 1.0);
        // δ_0 = ξ_0/σ² · a_0 = 0.5 a_0, then constant
        for l in 0..3 {
            assert!((eta[l] - 0.5 * b.activation(0)[l]).abs() < 1e-15);
            assert!((eta[9 + l] - eta[l]).abs() < 1e-15);
        }
    }

    #[test]
    fn singular_fisher_gives_minimum_norm_gradient_not_panic() {
        let b = tiny_basis();
        // zero noise: η = 0, F = 0
        let eta = vec![Nac::eligibility(&b, &[0.0; 4], 1.0, 1.0); 3];
        let rewards = vec![vec![-0.1; 4]; 3];
        for reading in NacFisher::ALL {
            let g = Nac::natural_gradient(&eta, &rewards, 3, 1e-10, reading).unwrap();
            assert!(g.iter().all(|v| v.is_finite()), "{reading:?}");
            assert!(g.iter().all(|v| v.abs() < 1e-12), "{reading:?}");
        }
    }

    #[test]
    fn probing_commits_best_learning_rate_and_anneals_sigma() {
        let b = tiny_basis();
        let p = DmpParams { kernels: 3, steps: 4, ..DmpParams::simulation() };
        let mut nac = Nac::new(NacConfig { probes: 3, ..NacConfig::default() }, &p, vec![0.0; 3]).unwrap();
        let mut rng = rng::seeded(3);
        for k in 0..3 {
            let pert = Perturbation::acceleration(&mut rng, 10.0, 4);
            let cost = CostTrace { per_step: vec![0.1 * k as f64; 4], terminal: 0.0 };
            nac.observe_explore(&pert, Some(&cost));
        }
        nac.end_exploration(&b).unwrap();
        assert!((nac.noise_level() - 8.5).abs() < 1e-12);
        let g = nac.gradient().unwrap().to_vec();
        // probe 1 (γ = 0.55) is best
        for (d, c) in [(0, 0.5), (1, 0.1), (2, 0.3)] {
            nac.observe_probe(d, Some(&CostTrace { per_step: vec![c; 4], terminal: 0.0 }));
        }
        assert_eq!(nac.end_probing().unwrap(), Some(1));
        for (w, gi) in nac.weights().iter().zip(&g) {
            assert!((w - 0.55 * gi).abs() < 1e-12);
        }
    }

    #[test]
    fn nan_cost_is_a_typed_error_and_weights_stay() {
        let b = tiny_basis();
        let p = DmpParams { kernels: 3, steps: 4, ..DmpParams::simulation() };
        let mut nac = Nac::new(NacConfig::default(), &p, vec![1.0; 3]).unwrap();
        let mut rng = rng::seeded(3);
        nac.observe_explore(
            &Perturbation::acceleration(&mut rng, 10.0, 4),
            Some(&CostTrace { per_step: vec![0.1; 4], terminal: 0.0 }),
        );
        nac.observe_explore(
            &Perturbation::acceleration(&mut rng, 10.0, 4),
            Some(&CostTrace { per_step: vec![f64::NAN; 4], terminal: 0.0 }),
        );
        assert!(matches!(nac.end_exploration(&b), Err(LearnError::NonFiniteCost { .. })));
        assert_eq!(nac.end_probing().unwrap(), None);
        assert_eq!(nac.weights(), &[1.0; 3]);
    }
}
