//! Goal learning by value-function approximation (RAS §2.4.1, Humanoids §III.B–D).
//!
//! The value of a goal `s` is `V(s) = Σ_k θ_k Φ_k(s) / Σ_k Φ_k(s)` (eq. 7) with spherical
//! Gaussian kernels `Φ_k` (σ_V = 2 cm) on a uniform grid over the goal box. After a trial
//! at goal `s` with reward `r` (the amount poured into the glass):
//!
//! 1. the next goal `s'` is chosen: with probability `p` a random direction, otherwise
//!    `A = c Δ + (1 − c) A_prev` (eq. 8–10) with `Δ` the unit gradient of `V` at `s` and
//!    `A_prev` the previous action; the step has length `step` in that direction, and
//!    `s'` is clamped to the workspace;
//! 2. `θ_k ← θ_k + μ [r + γ_V V(s') − θ_k] Φ_N^k(s)` (eq. 11–12, the averaging rule), with
//!    `V(s')` from the weights before the update.
//!
//! After every epoch `c` falls by 0.1, `p` by 0.05, and (after the first two epochs) the
//! step shrinks by a factor 0.85; the next epoch restarts from the best goal of the
//! previous one (Humanoids §III.D). Goal dimensions are measured in metres; a dimension
//! in other units (the tilt goal of the redundant set-up, in radians) gets a `scale` that
//! maps it to metre-like units (0.1 m/rad: the tilt signals are ten times larger, RAS §3.2).

use serde::{Deserialize, Serialize};

use crate::error::{self, ParamError};
use crate::rng::{self, Rng};
use crate::task::Range;

/// VFA parameters (RAS Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VfaConfig {
    /// Number of kernels N (200 in 2-D, 2000 in 3-D); the grid gets as close as it can.
    pub kernels: usize,
    /// Kernel width σ_V (m).
    pub sigma_m: f64,
    /// Learning rate μ of the averaging update (eq. 11–12), ≥ 0; default 0.7.
    pub mu: f64,
    /// Discount γ_V on `V(s')` in the update (eq. 11), ≥ 0; default 0.7.
    pub gamma: f64,
    /// Initial smoothing `c` of eq. 10.
    pub smoothing: f64,
    /// Decrease of `c` per epoch.
    pub smoothing_decrease: f64,
    /// Initial probability of a random exploration step.
    pub random_p: f64,
    /// Decrease of `p` per epoch.
    pub random_p_decrease: f64,
    /// First length of a goal step in scaled units (m), > 0; × `step_decay` per epoch from
    /// `step_decay_after` on.
    pub step_m: f64,
    /// Factor applied to the step after each epoch, from `step_decay_after` on.
    pub step_decay: f64,
    /// Number of epochs before the step starts to shrink.
    pub step_decay_after: usize,
}

impl Default for VfaConfig {
    fn default() -> Self {
        Self {
            kernels: 200,
            sigma_m: 0.02,
            mu: 0.7,
            gamma: 0.7,
            smoothing: 1.5,
            smoothing_decrease: 0.1,
            random_p: 0.5,
            random_p_decrease: 0.05,
            step_m: 0.022,
            step_decay: 0.85,
            step_decay_after: 2,
        }
    }
}

impl VfaConfig {
    /// The 3-D variant (N = 2000).
    pub fn three_d() -> Self {
        Self { kernels: 2000, ..Self::default() }
    }

    /// Checks `kernels` ≥ 1; `sigma_m`, `step_m`, `step_decay` finite and > 0; `mu`, `gamma`,
    /// `random_p` and both decreases finite and ≥ 0; `smoothing` finite. Returns the first failure.
    pub fn validate(&self) -> Result<(), ParamError> {
        error::count_at_least("kernels", self.kernels, 1)?;
        error::positive("sigma_m", self.sigma_m)?;
        error::non_negative("mu", self.mu)?;
        error::non_negative("gamma", self.gamma)?;
        error::finite("smoothing", self.smoothing)?;
        error::non_negative("smoothing_decrease", self.smoothing_decrease)?;
        error::non_negative("random_p", self.random_p)?;
        error::non_negative("random_p_decrease", self.random_p_decrease)?;
        error::positive("step_m", self.step_m)?;
        error::positive("step_decay", self.step_decay)?;
        Ok(())
    }
}

/// One dimension of the goal space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalDim {
    /// Allowed range (the workspace).
    pub range: Range,
    /// Metres per unit of this dimension (1 for positions).
    pub scale: f64,
}

/// The goal learner's complete state (serialisable for session snapshots).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vfa {
    cfg: VfaConfig,
    dims: Vec<GoalDim>,
    /// Kernel centres in scaled units, row-major `N × d`.
    centres: Vec<f64>,
    theta: Vec<f64>,
    current: Vec<f64>,
    prev_action: Vec<f64>,
    smoothing: f64,
    random_p: f64,
    step_m: f64,
    epoch: usize,
    epoch_best: Option<(Vec<f64>, f64)>,
    path: Vec<Vec<f64>>,
}

impl Vfa {
    /// A learner over `dims` starting at `start` (clamped into the box).
    pub fn new(cfg: VfaConfig, dims: Vec<GoalDim>, start: &[f64]) -> Result<Self, ParamError> {
        cfg.validate()?;
        error::count_at_least("goal dimensions", dims.len(), 1)?;
        if start.len() != dims.len() {
            return Err(ParamError {
                name: "start",
                value: start.len() as f64,
                expected: "one value per goal dimension",
            });
        }
        for d in &dims {
            error::positive("scale", d.scale)?;
            error::finite("range.min", d.range.min)?;
            error::finite("range.max", d.range.max)?;
            if d.range.max < d.range.min {
                return Err(ParamError { name: "range.max", value: d.range.max, expected: ">= range.min" });
            }
        }
        for v in start {
            error::finite("start", *v)?;
        }
        let widths: Vec<f64> = dims.iter().map(|d| (d.range.width() * d.scale).max(1e-9)).collect();
        let volume: f64 = widths.iter().product();
        let spacing = (volume / cfg.kernels as f64).powf(1.0 / dims.len() as f64);
        let counts: Vec<usize> = widths.iter().map(|w| ((w / spacing).round() as usize).max(1)).collect();
        let total: usize = counts.iter().product();
        let mut centres = Vec::with_capacity(total * dims.len());
        for idx in 0..total {
            let mut rest = idx;
            for (i, d) in dims.iter().enumerate() {
                let j = rest % counts[i];
                rest /= counts[i];
                let cell = d.range.width() / counts[i] as f64;
                centres.push((d.range.min + (j as f64 + 0.5) * cell) * d.scale);
            }
        }
        let current: Vec<f64> = start.iter().zip(&dims).map(|(v, d)| d.range.clamp(*v)).collect();
        Ok(Self {
            smoothing: cfg.smoothing,
            random_p: cfg.random_p,
            step_m: cfg.step_m,
            theta: vec![0.0; total],
            prev_action: vec![0.0; dims.len()],
            path: vec![current.clone()],
            cfg,
            dims,
            centres,
            current,
            epoch: 0,
            epoch_best: None,
        })
    }

    /// The goal dimensions as given to [`Vfa::new`]: each one's range and metres per unit.
    pub fn dims(&self) -> &[GoalDim] {
        &self.dims
    }

    /// Number of kernels actually placed.
    pub fn kernel_count(&self) -> usize {
        self.theta.len()
    }

    /// Kernel weights θ_k of eq. 7, one per placed kernel ([`Vfa::kernel_count`]); all 0 at first.
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }

    /// Kernel centres in goal units, one `Vec` per kernel.
    pub fn centre(&self, k: usize) -> Vec<f64> {
        let d = self.dims.len();
        self.centres[k * d..(k + 1) * d].iter().zip(&self.dims).map(|(c, g)| c / g.scale).collect()
    }

    /// The goal the next trial should use.
    pub fn current(&self) -> &[f64] {
        &self.current
    }

    /// Goals visited so far, in order.
    pub fn path(&self) -> &[Vec<f64>] {
        &self.path
    }

    /// Best goal of the current epoch so far (or the current goal if none yet).
    pub fn best(&self) -> Vec<f64> {
        self.epoch_best.as_ref().map(|b| b.0.clone()).unwrap_or_else(|| self.current.clone())
    }

    /// Current exploration parameters `(c, p, step_m)`.
    pub fn exploration(&self) -> (f64, f64, f64) {
        (self.smoothing, self.random_p, self.step_m)
    }

    fn scaled(&self, goal: &[f64]) -> Vec<f64> {
        goal.iter().zip(&self.dims).map(|(v, d)| v * d.scale).collect()
    }

    /// Unnormalised activations Φ_k at a scaled point, and their sum.
    fn activations(&self, s: &[f64], out: &mut Vec<f64>) -> f64 {
        let d = self.dims.len();
        let inv = 1.0 / (2.0 * self.cfg.sigma_m * self.cfg.sigma_m);
        out.clear();
        let mut sum = 0.0;
        for c in self.centres.chunks_exact(d) {
            let dist2: f64 = c.iter().zip(s).map(|(a, b)| (a - b) * (a - b)).sum();
            let phi = (-dist2 * inv).exp();
            sum += phi;
            out.push(phi);
        }
        sum
    }

    /// `V(goal)` (eq. 7); 0 where no kernel reaches.
    pub fn value(&self, goal: &[f64]) -> f64 {
        let mut phi = Vec::new();
        let sum = self.activations(&self.scaled(goal), &mut phi);
        if sum <= 0.0 {
            return 0.0;
        }
        phi.iter().zip(&self.theta).map(|(p, t)| p * t).sum::<f64>() / sum
    }

    /// `∇V` at `goal`, in value per metre of the scaled space.
    pub fn gradient(&self, goal: &[f64]) -> Vec<f64> {
        let d = self.dims.len();
        let s = self.scaled(goal);
        let mut phi = Vec::new();
        let sum = self.activations(&s, &mut phi);
        let mut grad = vec![0.0; d];
        if sum <= 0.0 {
            return grad;
        }
        let v = phi.iter().zip(&self.theta).map(|(p, t)| p * t).sum::<f64>() / sum;
        let inv_var = 1.0 / (self.cfg.sigma_m * self.cfg.sigma_m);
        // ∂V/∂s = Σ_k (θ_k − V) ∂Φ_k/∂s / ΣΦ,   ∂Φ_k/∂s = −Φ_k (s − c_k)/σ²
        for (k, c) in self.centres.chunks_exact(d).enumerate() {
            let w = (self.theta[k] - v) * phi[k] * inv_var / sum;
            for i in 0..d {
                grad[i] -= w * (s[i] - c[i]);
            }
        }
        grad
    }

    /// Reports the reward of a trial at `goal` and moves to the next goal. Non-finite
    /// rewards are ignored (no update, no move) and reported as `false`.
    pub fn observe(&mut self, goal: &[f64], reward: f64, rng: &mut Rng) -> bool {
        if !reward.is_finite() || goal.len() != self.dims.len() || goal.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let d = self.dims.len();
        // 1. next goal
        let direction = {
            let explore_randomly = rng::uniform(rng) < self.random_p;
            let mut a = vec![0.0; d];
            if !explore_randomly {
                let g = self.gradient(goal);
                let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
                if norm > 1e-12 {
                    for i in 0..d {
                        a[i] = self.smoothing * g[i] / norm + (1.0 - self.smoothing) * self.prev_action[i];
                    }
                }
            }
            let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > 1e-12 { a.iter().map(|v| v / norm).collect() } else { random_unit(rng, d) }
        };
        let next: Vec<f64> = goal
            .iter()
            .zip(&self.dims)
            .zip(&direction)
            .map(|((v, dim), u)| dim.range.clamp(v + self.step_m * u / dim.scale))
            .collect();
        // 2. averaging update with V(s') before the update
        let v_next = self.value(&next);
        let mut phi = Vec::new();
        let sum = self.activations(&self.scaled(goal), &mut phi);
        if sum > 0.0 {
            for (t, p) in self.theta.iter_mut().zip(&phi) {
                *t += self.cfg.mu * (reward + self.cfg.gamma * v_next - *t) * (p / sum);
            }
        }
        if self.epoch_best.as_ref().is_none_or(|b| reward > b.1) {
            self.epoch_best = Some((goal.to_vec(), reward));
        }
        self.prev_action = direction;
        self.current = next;
        self.path.push(self.current.clone());
        true
    }

    /// Ends an epoch: anneal `c`, `p` and the step, restart from the epoch's best goal.
    pub fn end_epoch(&mut self) {
        self.epoch += 1;
        self.smoothing = (self.smoothing - self.cfg.smoothing_decrease).max(0.0);
        self.random_p = (self.random_p - self.cfg.random_p_decrease).max(0.0);
        if self.epoch >= self.cfg.step_decay_after {
            self.step_m *= self.cfg.step_decay;
        }
        if let Some((best, _)) = self.epoch_best.take() {
            self.current = best;
            self.path.push(self.current.clone());
        }
        self.prev_action.iter_mut().for_each(|a| *a = 0.0);
    }
}

/// `V` and `∇V` sampled on a grid over the first two goal dimensions (y, z), for the
/// value-function heat map and its vector field (Humanoids Fig. 5–7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValueField {
    /// Grid coordinates along dimension 0 (m).
    pub xs: Vec<f64>,
    /// Grid coordinates along dimension 1 (m).
    pub ys: Vec<f64>,
    /// `V` at `(xs[i], ys[j])`, row-major by `j` (`values[j * xs.len() + i]`).
    pub values: Vec<f64>,
    /// `∇V` (first two components) at the same points.
    pub gradients: Vec<[f64; 2]>,
}

impl Vfa {
    /// Samples `V` and `∇V` on an `nx × ny` grid spanning the first two goal dimensions;
    /// further dimensions are held at `rest` (e.g. the current φ goal of the 3-D learner).
    pub fn field(&self, nx: usize, ny: usize, rest: &[f64]) -> ValueField {
        let (nx, ny) = (nx.max(2), ny.max(2));
        let span = |r: Range, n: usize| -> Vec<f64> {
            (0..n).map(|i| if i == n - 1 { r.max } else { r.min + r.width() * i as f64 / (n - 1) as f64 }).collect()
        };
        let xs = span(self.dims[0].range, nx);
        let ys = if self.dims.len() > 1 { span(self.dims[1].range, ny) } else { vec![0.0] };
        let mut values = Vec::with_capacity(xs.len() * ys.len());
        let mut gradients = Vec::with_capacity(xs.len() * ys.len());
        let mut goal = vec![0.0; self.dims.len()];
        for (i, g) in goal.iter_mut().enumerate().skip(2) {
            *g = rest.get(i - 2).copied().unwrap_or(self.current[i]);
        }
        for y in &ys {
            for x in &xs {
                goal[0] = *x;
                if goal.len() > 1 {
                    goal[1] = *y;
                }
                values.push(self.value(&goal));
                let g = self.gradient(&goal);
                gradients.push([g[0], g.get(1).copied().unwrap_or(0.0)]);
            }
        }
        ValueField { xs, ys, values, gradients }
    }
}

fn random_unit(rng: &mut Rng, d: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..d).map(|_| rng::normal(rng, 1.0)).collect();
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-9 {
            return v.into_iter().map(|x| x / n).collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane() -> Vec<GoalDim> {
        vec![
            GoalDim { range: Range::new(-0.4, -0.1), scale: 1.0 },
            GoalDim { range: Range::new(-0.15, 0.15), scale: 1.0 },
        ]
    }

    #[test]
    fn grid_has_about_n_kernels() {
        let v = Vfa::new(VfaConfig::default(), plane(), &[-0.15, 0.05]).unwrap();
        assert_eq!(v.kernel_count(), 196);
        let three = vec![plane()[0], plane()[1], GoalDim { range: Range::new(0.0, std::f64::consts::PI), scale: 0.1 }];
        let v3 = Vfa::new(VfaConfig::three_d(), three, &[-0.15, 0.05, 2.2]).unwrap();
        assert!((1800..=2200).contains(&v3.kernel_count()), "{}", v3.kernel_count());
    }

    /// Hand computation with two kernels 2 cm apart (1-D): θ update and gradient.
    #[test]
    fn theta_update_and_gradient_match_hand_computation() {
        let cfg = VfaConfig { kernels: 2, ..VfaConfig::default() };
        let dims = vec![GoalDim { range: Range::new(0.0, 0.04), scale: 1.0 }];
        let mut v = Vfa::new(cfg, dims, &[0.01]).unwrap();
        assert_eq!(v.centre(0), vec![0.01]);
        assert_eq!(v.centre(1), vec![0.03]);
        // at s = 0.01: Φ = (1, e^-0.5), Φ_N = (1, e^-0.5)/(1 + e^-0.5)
        let e = (-0.5f64).exp();
        let (n0, n1) = (1.0 / (1.0 + e), e / (1.0 + e));
        let mut rng = rng::seeded(1);
        assert!(v.observe(&[0.01], 1.0, &mut rng));
        // V(s') = 0 with θ = 0 before the update, so θ_k = μ r Φ_N^k
        assert!((v.theta()[0] - 0.7 * n0).abs() < 1e-12);
        assert!((v.theta()[1] - 0.7 * n1).abs() < 1e-12);
        // gradient at the midpoint 0.02: Φ equal, V = mean θ, ∂V/∂s = (θ1 − θ0)/2 · (0.01/σ²) … :
        // ∂V/∂s = Σ (θ_k − V) Φ_k (c_k − s)/σ² / ΣΦ = (θ1 − θ0)/2 · 0.01/0.0004
        let g = v.gradient(&[0.02]);
        let expect = (v.theta()[1] - v.theta()[0]) / 2.0 * 0.01 / 0.0004;
        assert!((g[0] - expect).abs() < 1e-9, "{} vs {expect}", g[0]);
        // and the numerical derivative agrees
        let h = 1e-7;
        let num = (v.value(&[0.02 + h]) - v.value(&[0.02 - h])) / (2.0 * h);
        assert!((num - g[0]).abs() < 1e-5);
    }

    #[test]
    fn steps_have_the_configured_length_and_stay_in_the_workspace() {
        let mut v = Vfa::new(VfaConfig::default(), plane(), &[-0.11, 0.14]).unwrap();
        let mut rng = rng::seeded(5);
        for _ in 0..50 {
            let g = v.current().to_vec();
            v.observe(&g, 0.5, &mut rng);
            let n = v.current();
            assert!(plane()[0].range.contains(n[0]) && plane()[1].range.contains(n[1]));
            let len = ((n[0] - g[0]).powi(2) + (n[1] - g[1]).powi(2)).sqrt();
            assert!(len <= 0.022 + 1e-12);
        }
    }

    /// After rewards at two goals, the gradient between them points to the better one
    /// (the vector field of Humanoids Fig. 5–7).
    #[test]
    fn gradient_points_towards_better_explored_goals() {
        let mut v = Vfa::new(VfaConfig { random_p: 0.0, ..VfaConfig::default() }, plane(), &[-0.2, 0.0]).unwrap();
        let mut rng = rng::seeded(1);
        v.observe(&[-0.30, 0.0], 1.0, &mut rng);
        v.observe(&[-0.20, 0.0], 0.2, &mut rng);
        let g = v.gradient(&[-0.25, 0.0]);
        assert!(g[0] < 0.0, "towards y = −0.30: {g:?}");
        assert!(g[0].abs() > 10.0 * g[1].abs(), "{g:?}");
    }

    /// With zero-initialised θ and non-negative rewards the gradient points into the
    /// explored region, so the learner climbs by random steps and restarts from the best
    /// goal: slowly, but it does climb.
    #[test]
    fn climbs_towards_higher_reward() {
        // reward peaks at (−0.3, 0.0); from (−0.15, 0.1) the learner gets closer
        let peak = [-0.3, 0.0];
        let reward =
            |g: &[f64]| (-((g[0] - peak[0]).powi(2) + (g[1] - peak[1]).powi(2)) / (2.0 * 0.08f64.powi(2))).exp();
        let d0 = ((-0.15f64 + 0.3).powi(2) + 0.1f64.powi(2)).sqrt();
        let mut d: Vec<f64> = (0..10)
            .map(|seed| {
                let mut v = Vfa::new(VfaConfig::default(), plane(), &[-0.15, 0.1]).unwrap();
                let mut rng = rng::seeded(seed);
                for _ in 0..9 {
                    for _ in 0..7 {
                        let g = v.current().to_vec();
                        v.observe(&g, reward(&g), &mut rng);
                    }
                    v.end_epoch();
                }
                let g = v.current();
                ((g[0] + 0.3).powi(2) + g[1].powi(2)).sqrt()
            })
            .collect();
        d.sort_by(f64::total_cmp);
        assert!(d[5] < 0.9 * d0, "median distance {} vs start {d0}", d[5]);
    }

    #[test]
    fn annealing_and_restart_from_best() {
        let mut v = Vfa::new(VfaConfig::default(), plane(), &[-0.2, 0.0]).unwrap();
        let mut rng = rng::seeded(2);
        v.observe(&[-0.2, 0.0], 0.9, &mut rng);
        let g = v.current().to_vec();
        v.observe(&g, 0.1, &mut rng);
        v.end_epoch();
        assert_eq!(v.current(), &[-0.2, 0.0]);
        let (c, p, step) = v.exploration();
        assert!((c - 1.4).abs() < 1e-12 && (p - 0.45).abs() < 1e-12 && (step - 0.022).abs() < 1e-12);
        v.end_epoch();
        assert!((v.exploration().2 - 0.022 * 0.85).abs() < 1e-12);
    }

    #[test]
    fn field_samples_value_and_gradient_on_a_grid() {
        let mut v = Vfa::new(VfaConfig { random_p: 0.0, ..VfaConfig::default() }, plane(), &[-0.2, 0.0]).unwrap();
        let mut rng = rng::seeded(1);
        v.observe(&[-0.30, 0.0], 1.0, &mut rng);
        let f = v.field(7, 5, &[]);
        assert_eq!((f.xs.len(), f.ys.len(), f.values.len(), f.gradients.len()), (7, 5, 35, 35));
        assert_eq!((f.xs[0], f.xs[6], f.ys[0], f.ys[4]), (-0.4, -0.1, -0.15, 0.15));
        for (k, (val, grad)) in f.values.iter().zip(&f.gradients).enumerate() {
            let (i, j) = (k % 7, k / 7);
            assert_eq!(*val, v.value(&[f.xs[i], f.ys[j]]));
            let g = v.gradient(&[f.xs[i], f.ys[j]]);
            assert_eq!(*grad, [g[0], g[1]]);
        }
        // the arrow right of the rewarded goal points back to it (towards −y)
        let k = 2 * 7 + 4; // (y = −0.25, z = 0)
        assert!(f.gradients[k][0] < 0.0);
    }

    #[test]
    fn non_finite_reward_changes_nothing() {
        let mut v = Vfa::new(VfaConfig::default(), plane(), &[-0.2, 0.0]).unwrap();
        let before = v.clone();
        assert!(!v.observe(&[-0.2, 0.0], f64::NAN, &mut rng::seeded(1)));
        assert_eq!(v, before);
    }
}
