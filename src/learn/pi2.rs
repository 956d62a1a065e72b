//! PI² — policy improvement with path integrals, as in the RAS Appendix (steps 1–6 as
//! printed) with two guards the Appendix does not have (below: a time step whose costs-to-go
//! are all equal contributes nothing; an epoch with fewer than two valid trials makes no
//! update).
//!
//! Exploration: for trial `k` draw `ε_k ∈ ℝ^L` from `N(0, σ_P²)`; at sample `t` only the
//! leading kernel `l(t)` is perturbed, `ε_{k,t} = ε_{k,l(t)} e_{l(t)}`, so each kernel's
//! noise value is held over its extent (note 2).
//!
//! Update, for every trial `k` and sample `t`:
//! 1. `M_{k,t} = R⁻¹ ψ_t ψ_tᵀ / (ψ_tᵀ R⁻¹ ψ_t)`;
//! 2. `S_{k,t} = q_term + Σ_{j≥t} q_{k,j} + ½ Σ_{j=t+1}^{T−1} (ω + M_{k,t} ε_{k,t})ᵀ R (ω + M_{k,t} ε_{k,t})`
//!    (as printed: the summand does not depend on `j`, so it is `(T−1−t)` times the
//!    quadratic form);
//! 3. `P_{k,t} = exp(−c (S_{k,t} − min_k S)/(max_k S − min_k S))` normalised over `k`,
//!    `c = 10`;
//! 4. `δω_t = Σ_k P_{k,t} M_{k,t} ε_{k,t}`;
//! 5. `δω = Σ_t (T − t) δω_t / Σ_t (T − t)` (RAS as printed, [`Pi2Average::Ras`]); or,
//!    with [`Pi2Average::KernelActivation`], Theodorou et al. 2010 (eq. of the parameter
//!    update, their Table 1): per kernel `l`, also weighted by its activation
//!    `a_{t,l}` (the basis row used for `M`),
//!    `δω_l = Σ_t (T − t) a_{t,l} δω_{t,l} / Σ_t (T − t) a_{t,l}`;
//! 6. `ω ← ω + γ_P δω`.
//!
//! σ_P is read as the standard deviation of the noise ([`NoiseReading::StdDev`], the
//! Appendix's `N(0, σ_P)`); Table 1 calls it a variance, [`NoiseReading::Variance`] draws
//! with standard deviation `√σ_P` instead.
//!
//! `R = r·I` with `r = 10⁻⁹` (Table 1). A time step at which the task costs-to-go of all
//! trials are equal carries no information and contributes `δω_t = 0` (otherwise the
//! min–max normalisation would blow the 10⁻⁹ control term up to full weight); an epoch with fewer than two valid
//! trials makes no update. (These two guards are ours; the Appendix does not say what
//! to do when `max_k S = min_k S`.) A kernel whose activation-weighted sum is zero gets
//! `δω_l = 0` under the Theodorou average.

use serde::{Deserialize, Serialize};

use super::{LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost, minmax_probabilities};
use crate::dmp::Basis;
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::Rng;

/// Step 5 of the PI² update: how the per-time-step updates are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Pi2Average {
    /// RAS Appendix step 5 as printed: over time, weighted by `T − t`.
    #[default]
    Ras,
    /// Theodorou et al. 2010: per kernel, weighted by `T − t` and by the kernel's
    /// activation.
    KernelActivation,
}

/// How an exploration noise parameter (σ_P) is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NoiseReading {
    /// σ is the standard deviation: the default, although RAS Table 1 says variance —
    /// read as a variance, Table 1's values do not reproduce RAS's own Fig. 5 (README,
    /// "Readings the papers leave open").
    #[default]
    StdDev,
    /// σ is the variance (RAS Table 1: "noise variance σ_P"): standard deviation `√σ`.
    Variance,
}

impl NoiseReading {
    /// The standard deviation for a noise parameter `sigma`.
    pub fn std_dev(self, sigma: f64) -> f64 {
        match self {
            NoiseReading::StdDev => sigma,
            NoiseReading::Variance => sigma.sqrt(),
        }
    }
}

/// PI² parameters (RAS Table 1 defaults: σ_P = 30, γ_P = 10 (opt.), R = 10⁻⁹, K = 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pi2Config {
    /// Standard deviation of the exploration noise σ_P.
    pub sigma: f64,
    /// Initial learning rate γ_P of `ω ← ω + γ_P δω`, in [0, 1e6]; × `gamma_decay` each epoch.
    pub gamma: f64,
    /// Diagonal element of the control penalty R.
    pub control_penalty: f64,
    /// Exponent constant `c` of the min–max probabilities.
    pub c: f64,
    /// Exploration trials per epoch `K`.
    pub trials: usize,
    /// Factor applied to γ_P after every epoch (1 = constant; RAS Fig. 7C uses 0.85).
    pub gamma_decay: f64,
    /// Factor applied to σ_P after every epoch (1 = constant; RAS Fig. 7D uses 0.85).
    pub sigma_decay: f64,
    /// Step 5's average (default: RAS as printed).
    #[serde(skip_serializing_if = "super::is_default")]
    pub average: Pi2Average,
    /// Whether σ_P is a standard deviation (default) or a variance.
    #[serde(skip_serializing_if = "super::is_default")]
    pub sigma_reading: NoiseReading,
}

impl Default for Pi2Config {
    fn default() -> Self {
        Self {
            sigma: 30.0,
            gamma: 10.0,
            control_penalty: 1e-9,
            c: 10.0,
            trials: 7,
            gamma_decay: 1.0,
            sigma_decay: 1.0,
            average: Pi2Average::Ras,
            sigma_reading: NoiseReading::StdDev,
        }
    }
}

impl Pi2Config {
    /// Checks `sigma`, `gamma` and `control_penalty` in [0, 1e6], `c` in (0, 700], `trials` ≥ 1
    /// and both decays finite and > 0; returns the first failure.
    pub fn validate(&self) -> Result<(), LearnError> {
        error::in_range("sigma", self.sigma, 0.0, 1e6, "in [0, 1e6]")?;
        error::in_range("gamma", self.gamma, 0.0, 1e6, "in [0, 1e6]")?;
        error::in_range("control_penalty", self.control_penalty, 0.0, 1e6, "in [0, 1e6]")?;
        error::positive("c", self.c)?;
        // exp(−c·S) of normalised costs S ∈ [0, 1]: beyond c ≈ 700 every weight but the
        // best's underflows to 0, and PI² degenerates to "keep the best trial"
        error::in_range("c", self.c, 0.0, 700.0, "in (0, 700] (larger underflows exp(−c·S))")?;
        error::count_at_least("trials", self.trials, 1)?;
        error::positive("gamma_decay", self.gamma_decay)?;
        error::positive("sigma_decay", self.sigma_decay)?;
        Ok(())
    }
}

/// One exploration trial as PI² remembers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pi2Trial {
    /// Noise per kernel `ε_k`.
    pub noise: Vec<f64>,
    /// The trial's per-step and terminal cost, from which its costs-to-go `S` are summed.
    pub cost: CostTrace,
}

/// The PI² shape learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pi2 {
    cfg: Pi2Config,
    weights: Vec<f64>,
    sigma: f64,
    gamma: f64,
    trials: Vec<Pi2Trial>,
}

impl Pi2 {
    /// A learner starting from `weights`.
    pub fn new(cfg: Pi2Config, weights: Vec<f64>) -> Result<Self, LearnError> {
        cfg.validate()?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Self { sigma: cfg.sigma, gamma: cfg.gamma, cfg, weights, trials: Vec::new() })
    }

    /// Current learning rate γ_P.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The PI² update direction `δω` for the given trials (steps 1–5), or `None` when the
    /// trials carry no information (fewer than two, or all costs equal).
    pub fn delta(
        basis: &Basis,
        weights: &[f64],
        trials: &[Pi2Trial],
        cfg: &Pi2Config,
    ) -> Result<Option<Vec<f64>>, LearnError> {
        let (t_count, l_count) = (basis.steps(), basis.kernels());
        for (k, tr) in trials.iter().enumerate() {
            check_cost(k, &tr.cost, t_count)?;
            if tr.noise.len() != l_count || !all_finite(&tr.noise) {
                return Err(LearnError::Protocol("noise vector of wrong length or non-finite"));
            }
        }
        if trials.len() < 2 {
            return Ok(None);
        }
        let k_count = trials.len();
        // cost-to-go Σ_{j≥t} q_{k,j} + q_term, by reverse cumulative sums
        let to_go = super::costs_to_go(trials.iter().map(|t| &t.cost), t_count);
        let r = cfg.control_penalty;
        let leading = basis.leading();
        let mut s = vec![0.0; k_count];
        let mut p = Vec::with_capacity(k_count);
        let mut m_eps = vec![0.0; k_count * l_count];
        let mut delta = vec![0.0; l_count];
        let mut informative = false;
        let mut weight_sum = 0.0;
        let kernel_average = cfg.average == Pi2Average::KernelActivation;
        let mut kernel_weight_sum = vec![0.0; l_count];
        for t in 0..t_count {
            let psi = basis.activation(t);
            let psi_sq: f64 = psi.iter().map(|v| v * v).sum();
            let lead = leading[t];
            for (k, tr) in trials.iter().enumerate() {
                // M_{k,t} ε_{k,t} = ψ_t (ψ_tᵀ ε_{k,t}) / (ψ_tᵀ ψ_t)   (R = r I cancels)
                let proj = if psi_sq > 0.0 { psi[lead] * tr.noise[lead] / psi_sq } else { 0.0 };
                let row = &mut m_eps[k * l_count..(k + 1) * l_count];
                let mut quad = 0.0;
                for l in 0..l_count {
                    row[l] = psi[l] * proj;
                    let u = weights[l] + row[l];
                    quad += u * u * r;
                }
                s[k] = to_go[k * t_count + t] + 0.5 * (t_count - 1 - t) as f64 * quad;
            }
            let time_weight = (t_count - t) as f64;
            weight_sum += time_weight;
            if kernel_average {
                for (acc, a) in kernel_weight_sum.iter_mut().zip(psi) {
                    *acc += time_weight * a;
                }
            }
            // no information at t when the task costs-to-go of all trials are equal
            // (the tiny control term alone must not decide, min–max would magnify it)
            let (lo, hi) = (0..k_count)
                .map(|k| to_go[k * t_count + t])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            if hi - lo <= 1e-12 * hi.abs().max(lo.abs()) || minmax_probabilities(&s, cfg.c, &mut p).is_none() {
                continue;
            }
            informative = true;
            for k in 0..k_count {
                let row = &m_eps[k * l_count..(k + 1) * l_count];
                for l in 0..l_count {
                    let w = if kernel_average { time_weight * psi[l] } else { time_weight };
                    delta[l] += w * p[k] * row[l];
                }
            }
        }
        if !informative {
            return Ok(None);
        }
        if kernel_average {
            for (d, w) in delta.iter_mut().zip(&kernel_weight_sum) {
                *d = if *w > 0.0 { *d / w } else { 0.0 };
            }
        } else {
            for d in &mut delta {
                *d /= weight_sum;
            }
        }
        Ok(Some(delta))
    }
}

impl ShapeLearner for Pi2 {
    shape_learner_basics!(Method::Pi2, pi2_like);

    fn explore(&mut self, rng: &mut Rng, _steps: usize) -> Perturbation {
        let std_dev = self.cfg.sigma_reading.std_dev(self.sigma);
        Perturbation::LeadingKernel(super::gaussian_vector(rng, std_dev, self.weights.len()))
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        if let (Perturbation::LeadingKernel(noise), Some(cost)) = (perturbation, cost) {
            self.trials.push(Pi2Trial { noise: noise.clone(), cost: cost.clone() });
        }
    }

    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError> {
        let trials = std::mem::take(&mut self.trials);
        let cfg = Pi2Config { gamma: self.gamma, ..self.cfg.clone() };
        match Self::delta(basis, &self.weights, &trials, &cfg)? {
            Some(delta) => super::apply_step(&mut self.weights, &delta, self.gamma),
            None => Ok(()),
        }
    }

    fn end_epoch(&mut self) {
        self.gamma *= self.cfg.gamma_decay;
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

    fn trial(noise: [f64; 3], per_step: [f64; 4], terminal: f64) -> Pi2Trial {
        Pi2Trial { noise: noise.to_vec(), cost: CostTrace { per_step: per_step.to_vec(), terminal } }
    }

    #[test]
    fn probabilities_and_update_match_hand_computation() {
        let b = tiny_basis();
        // phase 1, 0.8, 0.64, 0.512 against centres 1, 0.741, 0.549
        assert_eq!(b.leading(), &[0, 1, 2, 2]);
        // trial A cheap, trial B expensive, at every time step
        let trials = vec![
            trial([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0], 0.0),
            trial([-1.0, -2.0, -3.0], [1.0, 0.0, 0.0, 0.0], 1.0),
        ];
        let cfg = Pi2Config { control_penalty: 0.0, ..Pi2Config::default() };
        let d = Pi2::delta(&b, &[0.0; 3], &trials, &cfg).unwrap().unwrap();
        // S_A = 0 at every t, S_B = 2, 1, 1, 1 → P_A = 1/(1+e^-10), P_B = e^-10/(1+e^-10)
        let pa = 1.0 / (1.0 + (-10.0f64).exp());
        let pb = 1.0 - pa;
        // δω_t (leading kernel l(t)): ε_A,l P_A + ε_B,l P_B = ε_l (P_A − P_B)
        let q = pa - pb;
        // time weights T − t = 4, 3, 2, 1 (sum 10): kernel 0 at t=0, 1 at t=1, 2 at t=2,3
        let expected = [4.0 * 1.0 * q / 10.0, 3.0 * 2.0 * q / 10.0, (2.0 + 1.0) * 3.0 * q / 10.0];
        for (got, want) in d.iter().zip(&expected) {
            assert!((got - want).abs() < 1e-9, "{d:?} vs {expected:?}");
        }
        // learning rate: ω ← ω + γ δω
        let mut l = Pi2::new(Pi2Config { gamma: 2.0, ..cfg }, vec![0.0; 3]).unwrap();
        for t in &trials {
            l.observe_explore(&Perturbation::LeadingKernel(t.noise.clone()), Some(&t.cost));
        }
        l.end_exploration(&b).unwrap();
        for (w, e) in l.weights().iter().zip(&expected) {
            assert!((w - 2.0 * e).abs() < 1e-9);
        }
    }

    #[test]
    fn theodorou_average_weights_each_kernel_by_its_activation() {
        // The hand case above under both step-5 readings. With (almost) one-hot rows each
        // kernel leads over its own stretch of time, where δω_{t,l} = ε_l (P_A − P_B).
        // RAS: Σ_t (T−t) δω_t / Σ_t (T−t) shrinks each kernel by its share of the time
        // weights (4/10, 3/10, 3/10); Theodorou: the per-kernel average of a constant is
        // that constant, so δω = ε (P_A − P_B) = (1, 2, 3) q.
        let b = tiny_basis();
        let trials = vec![
            trial([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0], 0.0),
            trial([-1.0, -2.0, -3.0], [1.0, 0.0, 0.0, 0.0], 1.0),
        ];
        let pa = 1.0 / (1.0 + (-10.0f64).exp());
        let q = pa - (1.0 - pa);
        let ras = Pi2Config { control_penalty: 0.0, ..Pi2Config::default() };
        let theo = Pi2Config { average: Pi2Average::KernelActivation, ..ras.clone() };
        let d_ras = Pi2::delta(&b, &[0.0; 3], &trials, &ras).unwrap().unwrap();
        let d_theo = Pi2::delta(&b, &[0.0; 3], &trials, &theo).unwrap().unwrap();
        let want_ras = [0.4 * q, 0.6 * q, 0.9 * q];
        let want_theo = [q, 2.0 * q, 3.0 * q];
        for l in 0..3 {
            assert!((d_ras[l] - want_ras[l]).abs() < 1e-9, "{d_ras:?}");
            assert!((d_theo[l] - want_theo[l]).abs() < 1e-9, "{d_theo:?}");
        }
    }

    #[test]
    fn variance_reading_draws_with_the_square_root() {
        let draw = |reading| {
            let cfg = Pi2Config { sigma: 30.0, sigma_reading: reading, ..Pi2Config::default() };
            let mut l = Pi2::new(cfg, vec![0.0; 5]).unwrap();
            match l.explore(&mut crate::rng::stream(3, 0, 0), 4) {
                Perturbation::LeadingKernel(v) => v,
                _ => unreachable!("PI² perturbs the leading kernel"),
            }
        };
        let (sd, var) = (draw(NoiseReading::StdDev), draw(NoiseReading::Variance));
        // same stream: the draws differ exactly by the factor σ / √σ = √30
        for (a, b) in sd.iter().zip(&var) {
            assert!((a - b * 30f64.sqrt()).abs() < 1e-9 * a.abs().max(1.0), "{sd:?} {var:?}");
        }
        assert_eq!(NoiseReading::Variance.std_dev(100.0), 10.0);
        assert_eq!(NoiseReading::StdDev.std_dev(100.0), 100.0);
    }

    #[test]
    fn config_is_strict_and_defaults_to_ras() {
        let c: Pi2Config = ron::from_str("()").unwrap();
        assert_eq!((c.average, c.sigma_reading), (Pi2Average::Ras, NoiseReading::StdDev));
        let t: Pi2Config = ron::from_str("(average: KernelActivation, sigma_reading: Variance)").unwrap();
        assert_eq!((t.average, t.sigma_reading), (Pi2Average::KernelActivation, NoiseReading::Variance));
        assert!(ron::from_str::<Pi2Config>("(normalisation: Ras)").is_err());
    }

    #[test]
    fn control_cost_enters_s_as_written() {
        // R = 1: S_{k,t} = to_go + ½ (T−1−t) (ω + Mε)ᵀ R (ω + Mε). Trial B (noise 5) is
        // cheaper by 0.1 in task cost but pays ½ (T−1−t) · 25 for its perturbation, so A
        // wins at t = 0, 1, 2 and B only at t = 3, where T−1−t = 0.
        let b = tiny_basis();
        let trials = vec![trial([0.0; 3], [0.0; 4], 1.0), trial([5.0; 3], [0.0; 4], 0.9)];
        let cfg = Pi2Config { control_penalty: 1.0, ..Pi2Config::default() };
        let d = Pi2::delta(&b, &[0.0; 3], &trials, &cfg).unwrap().unwrap();
        let pa = 1.0 / (1.0 + (-10.0f64).exp());
        let pb = 1.0 - pa;
        let expected = [4.0 * 5.0 * pb / 10.0, 3.0 * 5.0 * pb / 10.0, (2.0 * 5.0 * pb + 1.0 * 5.0 * pa) / 10.0];
        for (got, want) in d.iter().zip(&expected) {
            assert!((got - want).abs() < 1e-9, "{d:?} vs {expected:?}");
        }
    }

    #[test]
    fn degenerate_epochs_leave_weights_unchanged() {
        let b = tiny_basis();
        let mut l = Pi2::new(Pi2Config::default(), vec![1.0, 2.0, 3.0]).unwrap();
        // all costs equal
        for n in [1.0, -1.0, 3.0] {
            l.observe_explore(
                &Perturbation::LeadingKernel(vec![n; 3]),
                Some(&CostTrace { per_step: vec![0.5; 4], terminal: 0.0 }),
            );
        }
        l.end_exploration(&b).unwrap();
        assert_eq!(l.weights(), &[1.0, 2.0, 3.0]);
        // one trial
        l.observe_explore(
            &Perturbation::LeadingKernel(vec![9.0; 3]),
            Some(&CostTrace { per_step: vec![0.1; 4], terminal: 0.0 }),
        );
        l.end_exploration(&b).unwrap();
        assert_eq!(l.weights(), &[1.0, 2.0, 3.0]);
        // NaN cost: typed error, weights unchanged
        l.observe_explore(
            &Perturbation::LeadingKernel(vec![1.0; 3]),
            Some(&CostTrace { per_step: vec![0.1; 4], terminal: 0.0 }),
        );
        l.observe_explore(
            &Perturbation::LeadingKernel(vec![1.0; 3]),
            Some(&CostTrace { per_step: vec![f64::NAN; 4], terminal: 0.0 }),
        );
        assert!(matches!(l.end_exploration(&b), Err(LearnError::NonFiniteCost { trial: 1 })));
        assert_eq!(l.weights(), &[1.0, 2.0, 3.0]);
        // rejected readings (None) are left out
        l.observe_explore(&Perturbation::LeadingKernel(vec![1.0; 3]), None);
        l.end_exploration(&b).unwrap();
        assert_eq!(l.weights(), &[1.0, 2.0, 3.0]);
    }

    #[test]
    fn annealing_multiplies_gamma_and_sigma() {
        let mut l =
            Pi2::new(Pi2Config { gamma_decay: 0.85, sigma_decay: 0.5, ..Pi2Config::default() }, vec![0.0; 3]).unwrap();
        l.end_epoch();
        assert!((l.gamma() - 8.5).abs() < 1e-12);
        assert!((l.noise_level() - 15.0).abs() < 1e-12);
    }
}
