//! Goal learning by Gaussian-process regression with an upper confidence bound, in a
//! trust region around the best goal, forgetting old trials (not a learner of the papers:
//! an alternative to the VFA of [`super::vfa`], chosen to find a better goal in fewer
//! trials).
//!
//! The reward `r` of every exploration trial at goal `g` in epoch `t` is one noisy
//! observation of an unknown function of the goal that drifts as the shape is learned.
//! Its model is a zero-mean Gaussian process over (goal, epoch) on the standardised
//! rewards `y = (r − mean) / sd` with the covariance
//!
//! `k((g, t), (g', t')) = exp(−|g − g'|² / (2 ℓ²)) · ρ^|t − t'|`
//!
//! (the squared-exponential kernel over the goal, Rasmussen & Williams 2006, *Gaussian
//! Processes for Machine Learning*, eq. 2.31, times the time-varying bandit's forgetting
//! factor of Bogunovic, Scarlett & Cevher 2016, "Time-varying Gaussian process bandit
//! optimization", AISTATS, eq. 2 with `1 − ε = ρ²`), and noise of variance `η` on every
//! observation. The posterior mean and variance at epoch `T` are the standard ones
//! (Rasmussen & Williams eq. 2.25–2.26: `μ = k*ᵀ (K + η I)⁻¹ y`,
//! `σ² = 1 − k*ᵀ (K + η I)⁻¹ k*`), computed with a Cholesky factor (their Algorithm 2.1).
//!
//! * **The goal of the next exploration** maximises the upper confidence bound
//!   `μ + β σ` (GP-UCB, Srinivas, Krause, Kakade & Seeger 2010, "Gaussian process
//!   optimization in the bandit setting", ICML, eq. 6, but with `β` falling by
//!   `beta_decay` per epoch, not growing as theirs does, so their regret bounds do not
//!   apply) over a grid of candidates with spacing `grid_m`, within `radius_m` of the best
//!   goal and inside the workspace (a trust region of fixed radius, where TuRBO, Eriksson
//!   et al. 2019, NeurIPS, adapts its size).
//! * **The best goal** (what a test trial uses) is the observed goal with the highest
//!   posterior mean now: the denoised best of what has been tried, never a goal the model
//!   has only imagined.
//!
//! Nothing is random: the same observations give the same goals. Ties between candidates
//! go to the first in the grid's order (y, then z, from the lowest). What it does not do:
//! fit its hyperparameters (ℓ, ρ, η are configuration, as the VFA's σ_V is); it is a
//! learner of the 2-D goal (y, z) of the combined task only.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{self, ParamError};
use crate::learn::LearnError;
use crate::task::Range;

/// Parameters of the GP goal learner; every field has its range in its documentation. The
/// defaults are those chosen for the sample-efficient learner by a random search on the
/// simulated robot (session seeds 11–19) and the combined task (its tuning seeds), README
/// "Fewer pours".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpGoalConfig {
    /// Length scale ℓ of the kernel over the goal (m), in [0.0001, 1]; default 0.01.
    pub length_m: f64,
    /// Forgetting per epoch ρ, in (0, 1] (1: the reward does not drift); default 1.
    pub forget: f64,
    /// Observation noise η, as a fraction of the standardised rewards' variance, in
    /// [0.000001, 10] (at least a little: a goal tried twice must not make the model
    /// singular); default 0.1.
    pub noise: f64,
    /// β of the upper confidence bound in the first epoch, in [0, 10]; default 1.0.
    pub beta: f64,
    /// Factor on β after every epoch, in [0, 1]; default 0.5.
    pub beta_decay: f64,
    /// Radius of the trust region around the best goal (m), in [0.001, 1]; default 0.03.
    pub radius_m: f64,
    /// Spacing of the candidate grid (m), in [0.0005, `radius_m`]; default 0.002.
    pub grid_m: f64,
}

impl Default for GpGoalConfig {
    fn default() -> Self {
        Self { length_m: 0.01, forget: 1.0, noise: 0.1, beta: 1.0, beta_decay: 0.5, radius_m: 0.03, grid_m: 0.002 }
    }
}

impl GpGoalConfig {
    /// Checks every field against the range its documentation states; returns the first failure.
    pub fn validate(&self) -> Result<(), ParamError> {
        error::in_range("length_m", self.length_m, 1e-4, 1.0, "in [0.0001, 1] m")?;
        error::in_range("forget", self.forget, f64::MIN_POSITIVE, 1.0, "in (0, 1]")?;
        error::in_range("noise", self.noise, 1e-6, 10.0, "in [0.000001, 10]")?;
        error::in_range("beta", self.beta, 0.0, 10.0, "in [0, 10]")?;
        error::in_range("beta_decay", self.beta_decay, 0.0, 1.0, "in [0, 1]")?;
        error::in_range("radius_m", self.radius_m, 0.001, 1.0, "in [0.001, 1] m")?;
        error::in_range("grid_m", self.grid_m, 0.0005, self.radius_m, "in [0.0005, radius_m] m")?;
        Ok(())
    }
}

/// One exploration trial the model has seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalObservation {
    /// The goal (y, z) the trial ran at (m).
    pub goal: [f64; 2],
    /// Its reward (the papers' goal reward: the amount poured into the glass).
    pub reward: f64,
    /// The epoch it ran in, from 0.
    pub epoch: usize,
}

/// The GP goal learner's complete state (serialisable, as the schedule that holds it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpGoal {
    cfg: GpGoalConfig,
    ranges: [Range; 2],
    observations: Vec<GoalObservation>,
    epoch: usize,
    current: [f64; 2],
    best: [f64; 2],
}

/// The Cholesky factor of `K + ηI` and `α = (K + ηI)⁻¹ y`.
struct Fit {
    chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    alpha: DVector<f64>,
}

/// The posterior at some goals: mean and standard deviation of the standardised reward.
struct Posterior {
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl GpGoal {
    /// A learner over the box `ranges` (y, z) starting at `start` (clamped into it).
    pub fn new(cfg: GpGoalConfig, ranges: [Range; 2], start: [f64; 2]) -> Result<Self, ParamError> {
        cfg.validate()?;
        for r in &ranges {
            error::finite("range.min", r.min)?;
            error::finite("range.max", r.max)?;
            if r.max < r.min {
                return Err(ParamError { name: "range.max", value: r.max, expected: ">= range.min" });
            }
        }
        for v in start {
            error::finite("start", v)?;
        }
        let start = [ranges[0].clamp(start[0]), ranges[1].clamp(start[1])];
        Ok(Self { cfg, ranges, observations: Vec::new(), epoch: 0, current: start, best: start })
    }

    /// The configuration it was created with.
    pub fn config(&self) -> &GpGoalConfig {
        &self.cfg
    }

    /// The goal the next exploration trial should use.
    pub fn current(&self) -> [f64; 2] {
        self.current
    }

    /// The best goal: the observed goal with the highest posterior mean now (the start
    /// before any observation).
    pub fn best(&self) -> [f64; 2] {
        self.best
    }

    /// Every observation so far, in order.
    pub fn observations(&self) -> &[GoalObservation] {
        &self.observations
    }

    /// Epochs ended so far.
    pub fn epoch(&self) -> usize {
        self.epoch
    }

    /// β of the current epoch.
    pub fn beta(&self) -> f64 {
        self.cfg.beta * self.cfg.beta_decay.powi(self.epoch.min(i32::MAX as usize) as i32)
    }

    /// Reports the reward of an exploration trial at `goal` and chooses the next goal.
    /// A non-finite goal or reward is ignored (`Ok(false)`); a model that cannot be
    /// factorised leaves the goals where they were (`Err`, the observation kept).
    pub fn observe(&mut self, goal: [f64; 2], reward: f64) -> Result<bool, LearnError> {
        if !reward.is_finite() || goal.iter().any(|v| !v.is_finite()) {
            return Ok(false);
        }
        self.observations.push(GoalObservation { goal, reward, epoch: self.epoch });
        self.choose()?;
        Ok(true)
    }

    /// Ends an epoch: older observations count less from now on (ρ), β shrinks, and the
    /// next exploration starts from the choice the model makes at the new epoch.
    pub fn end_epoch(&mut self) -> Result<(), LearnError> {
        self.epoch += 1;
        self.choose()
    }

    /// The posterior mean and standard deviation of the standardised reward at `goal`
    /// now (0 and 1 before any observation).
    pub fn predict(&self, goal: [f64; 2]) -> Result<(f64, f64), LearnError> {
        let p = self.posterior(self.fit()?.as_ref(), &[goal])?;
        Ok((p.mean[0], p.sd[0]))
    }

    fn kernel(&self, a: [f64; 2], ta: usize, b: [f64; 2], tb: usize) -> f64 {
        let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        let dt = ta.abs_diff(tb).min(i32::MAX as usize) as i32;
        (-d2 / (2.0 * self.cfg.length_m * self.cfg.length_m)).exp() * self.cfg.forget.powi(dt)
    }

    /// The factorised model of Rasmussen & Williams Algorithm 2.1 (`None` before any
    /// observation): computed once per choice, then read at any number of goals.
    fn fit(&self) -> Result<Option<Fit>, LearnError> {
        let n = self.observations.len();
        if n == 0 {
            return Ok(None);
        }
        let rewards: Vec<f64> = self.observations.iter().map(|o| o.reward).collect();
        let mean_r = rewards.iter().sum::<f64>() / n as f64;
        let var_r = rewards.iter().map(|r| (r - mean_r).powi(2)).sum::<f64>() / n as f64;
        let sd_r = if var_r.sqrt() > 1e-12 * mean_r.abs().max(1.0) { var_r.sqrt() } else { 1.0 };
        let y = DVector::from_iterator(n, rewards.iter().map(|r| (r - mean_r) / sd_r));
        let k = DMatrix::from_fn(n, n, |i, j| {
            let (a, b) = (&self.observations[i], &self.observations[j]);
            self.kernel(a.goal, a.epoch, b.goal, b.epoch) + if i == j { self.cfg.noise } else { 0.0 }
        });
        let chol = k.cholesky().ok_or(LearnError::Singular("GP goal model"))?;
        let alpha = chol.solve(&y);
        Ok(Some(Fit { chol, alpha }))
    }

    /// `k*`: the covariance of a goal now with every observation.
    fn k_star(&self, g: [f64; 2]) -> DVector<f64> {
        DVector::from_iterator(
            self.observations.len(),
            self.observations.iter().map(|o| self.kernel(g, self.epoch, o.goal, o.epoch)),
        )
    }

    /// The posterior mean `k*ᵀ α` at each goal of `at` (0 before any observation).
    fn means(&self, fit: Option<&Fit>, at: &[[f64; 2]]) -> Result<Vec<f64>, LearnError> {
        let Some(fit) = fit else { return Ok(vec![0.0; at.len()]) };
        let mean: Vec<f64> = at.iter().map(|g| self.k_star(*g).dot(&fit.alpha)).collect();
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(mean)
    }

    /// The posterior mean and standard deviation at each goal of `at`.
    fn posterior(&self, fit: Option<&Fit>, at: &[[f64; 2]]) -> Result<Posterior, LearnError> {
        let Some(fit) = fit else { return Ok(Posterior { mean: vec![0.0; at.len()], sd: vec![1.0; at.len()] }) };
        let mut mean = Vec::with_capacity(at.len());
        let mut sd = Vec::with_capacity(at.len());
        for &g in at {
            let ks = self.k_star(g);
            mean.push(ks.dot(&fit.alpha));
            let v = fit.chol.l().solve_lower_triangular(&ks).ok_or(LearnError::Singular("GP goal model"))?;
            sd.push((1.0 - v.norm_squared()).max(0.0).sqrt());
        }
        if mean.iter().chain(&sd).any(|v| !v.is_finite()) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Posterior { mean, sd })
    }

    /// The best observed goal and, around it, the next goal by the upper confidence bound.
    fn choose(&mut self) -> Result<(), LearnError> {
        if self.observations.is_empty() {
            return Ok(());
        }
        let fit = self.fit()?;
        let tried: Vec<[f64; 2]> = self.observations.iter().map(|o| o.goal).collect();
        let at_tried = self.means(fit.as_ref(), &tried)?;
        let mut best = 0;
        for (i, m) in at_tried.iter().enumerate() {
            if *m > at_tried[best] {
                best = i;
            }
        }
        let centre = tried[best];
        let candidates = self.candidates(centre);
        let p = self.posterior(fit.as_ref(), &candidates)?;
        let beta = self.beta();
        let mut pick = 0;
        let mut pick_ucb = f64::NEG_INFINITY;
        for (i, (m, s)) in p.mean.iter().zip(&p.sd).enumerate() {
            let ucb = m + beta * s;
            if ucb > pick_ucb {
                pick = i;
                pick_ucb = ucb;
            }
        }
        self.best = centre;
        self.current = candidates[pick];
        Ok(())
    }

    /// The grid points within the trust radius of `centre` and inside the box (the centre
    /// among them when it lies in the box; the centre alone when no point does).
    fn candidates(&self, centre: [f64; 2]) -> Vec<[f64; 2]> {
        let (r, h) = (self.cfg.radius_m, self.cfg.grid_m);
        let steps = (r / h).floor() as i64;
        let mut out = Vec::new();
        for i in -steps..=steps {
            for j in -steps..=steps {
                let (dy, dz) = (i as f64 * h, j as f64 * h);
                if dy * dy + dz * dz > r * r * (1.0 + 1e-9) {
                    continue;
                }
                let g = [centre[0] + dy, centre[1] + dz];
                if self.ranges[0].contains(g[0]) && self.ranges[1].contains(g[1]) {
                    out.push(g);
                }
            }
        }
        if out.is_empty() {
            out.push(centre);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed() -> [Range; 2] {
        [Range::new(-0.40, -0.10), Range::new(-0.15, 0.05)]
    }

    /// One observation written out: with one point the posterior mean anywhere is
    /// `k(g, g₁) y₁ / (1 + η)` and the variance `1 − k² / (1 + η)`; a single reward
    /// standardises to 0 (its own mean), so the mean is 0 and only the variance speaks.
    #[test]
    fn one_observation_by_hand() {
        let cfg = GpGoalConfig { length_m: 0.01, noise: 0.25, forget: 0.8, ..GpGoalConfig::default() };
        let mut gp = GpGoal::new(cfg, boxed(), [-0.28, -0.05]).unwrap();
        assert!(gp.observe([-0.28, -0.05], 100.0).unwrap());
        let (m, s) = gp.predict([-0.27, -0.05]).unwrap();
        let k = (-0.5f64).exp(); // 1 cm away at ℓ = 1 cm
        assert!(m.abs() < 1e-12);
        assert!((s - (1.0 - k * k / 1.25).sqrt()).abs() < 1e-12, "{s}");
        // the same point one epoch later: ρ = 0.8 on the covariance
        gp.end_epoch().unwrap();
        let (_, s) = gp.predict([-0.28, -0.05]).unwrap();
        assert!((s - (1.0f64 - 0.64 / 1.25).sqrt()).abs() < 1e-12, "{s}");
    }

    /// Two observations 1 cm apart, rewards 0 and 2 (standardised −1 and +1), ℓ = 1 cm,
    /// η = 0.5, in the same epoch: `K + ηI = [[1.5, k], [k, 1.5]]` with `k = e^(−1/2)`,
    /// `α = (K + ηI)⁻¹ y = (−1, 1) / (1.5 − k)`, and at the better point `k* = (k, 1)`,
    /// so `μ = (1 − k) / (1.5 − k)`; at the worse one its negative.
    #[test]
    fn two_observations_by_hand_and_the_best_is_the_better() {
        let cfg = GpGoalConfig { length_m: 0.01, noise: 0.5, beta: 0.0, ..GpGoalConfig::default() };
        let mut gp = GpGoal::new(cfg, boxed(), [-0.28, -0.05]).unwrap();
        gp.observe([-0.28, -0.05], 0.0).unwrap();
        gp.observe([-0.27, -0.05], 2.0).unwrap();
        let k = (-0.5f64).exp();
        let expect = (1.0 - k) / (1.5 - k);
        let (m, _) = gp.predict([-0.27, -0.05]).unwrap();
        assert!((m - expect).abs() < 1e-12, "{m} vs {expect}");
        let (m0, _) = gp.predict([-0.28, -0.05]).unwrap();
        assert!((m0 + expect).abs() < 1e-12);
        assert_eq!(gp.best(), [-0.27, -0.05]);
        // with β = 0 the next goal is the mean's maximum within the trust radius (3 cm):
        // beyond the better point, away from the worse (the mean keeps rising past it,
        // then falls back)
        let next = gp.current();
        assert!(next[0] > -0.27 && next[0] <= -0.25 + 1e-12, "{next:?}");
        assert!((next[1] + 0.05).abs() < 1e-9, "{next:?}");
    }

    /// With β large the next goal goes where nothing was tried (the trust region's edge),
    /// and the candidates never leave the box.
    #[test]
    fn optimism_explores_and_stays_in_the_box() {
        let cfg = GpGoalConfig { beta: 5.0, radius_m: 0.02, ..GpGoalConfig::default() };
        let mut gp = GpGoal::new(cfg, boxed(), [-0.11, 0.04]).unwrap();
        gp.observe([-0.11, 0.04], 1.0).unwrap();
        let next = gp.current();
        let d = ((next[0] + 0.11).powi(2) + (next[1] - 0.04).powi(2)).sqrt();
        assert!(d > 0.015, "{next:?}");
        assert!(next[0] <= -0.10 && next[1] <= 0.05, "{next:?}");
    }

    #[test]
    fn bad_input_is_refused_or_ignored() {
        let bad = GpGoalConfig { forget: 0.0, ..GpGoalConfig::default() };
        assert_eq!(GpGoal::new(bad, boxed(), [0.0, 0.0]).unwrap_err().name, "forget");
        let bad = GpGoalConfig { grid_m: 0.05, ..GpGoalConfig::default() };
        assert_eq!(GpGoal::new(bad, boxed(), [0.0, 0.0]).unwrap_err().name, "grid_m");
        let bad = GpGoalConfig { noise: 1e-9, ..GpGoalConfig::default() };
        assert_eq!(GpGoal::new(bad, boxed(), [0.0, 0.0]).unwrap_err().name, "noise");
        // the smallest noise allowed, the same goal observed again and again: no singular model
        let tiny = GpGoalConfig { noise: 1e-6, beta: 0.0, ..GpGoalConfig::default() };
        let mut gp = GpGoal::new(tiny, boxed(), [-0.28, -0.05]).unwrap();
        for k in 0..20 {
            gp.observe([-0.28, -0.05], f64::from(k % 3)).unwrap();
        }
        let mut gp = GpGoal::new(GpGoalConfig::default(), boxed(), [-0.28, -0.05]).unwrap();
        assert!(!gp.observe([-0.28, -0.05], f64::NAN).unwrap());
        assert!(!gp.observe([f64::INFINITY, -0.05], 1.0).unwrap());
        assert!(gp.observations().is_empty());
        assert_eq!(gp.current(), [-0.28, -0.05]);
    }
}
