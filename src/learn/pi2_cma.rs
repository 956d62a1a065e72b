//! PI²-CMA — PI² with an exploration noise that adapts per kernel and with the best
//! earlier rollouts reused, importance-weighted: a learner chosen for sample efficiency,
//! not one of the papers'.
//!
//! It keeps PI²'s structure (RAS Appendix; Theodorou, Buchli & Schaal 2010, "A generalized
//! path integral control approach to reinforcement learning", JMLR 11): noise on the
//! leading kernel only, probabilities per time step from the costs-to-go, and the
//! per-kernel, activation-weighted temporal average of the updates (their parameter update;
//! [`Pi2Average::KernelActivation`](super::pi2::Pi2Average) in [`pi2`](super::pi2)). What it
//! adds:
//!
//! * **Covariance adaptation** (Stulp & Sigaud 2012, "Path integral policy improvement
//!   with covariance matrix adaptation", ICML; its update of Σ): the new variance is
//!   the probability-weighted second moment of the exploration, averaged over time as the
//!   mean is. With noise on the leading kernel the per-step covariance is non-zero only
//!   on the leading kernel's diagonal entry, so what is adapted is one σ per kernel:
//!   `σ_l² ← (1 − λ) σ_l² + λ Σ_{t: l(t)=l} (T−t) Σ_k P_{k,t} d_{k,l}² / Σ_{t: l(t)=l} (T−t)`,
//!   over the informative steps only, clamped into `[σ_min, σ_max]` (a floor against
//!   premature convergence as dmpbbo's `UpdaterCovarAdaptation` base level; the cap is
//!   ours: an operator bounds what a trial may try).
//! * **Reuse** (Theodorou et al. 2010 keep the best rollouts of earlier updates for the
//!   next ones in their evaluations; PoWER, Kober & Peters 2009, does the same): the
//!   `reuse` best earlier rollouts (by total cost) join the `K` new ones. A reused rollout
//!   ran from other weights `θ_k` with other noise levels `σ_k`, so its exploration
//!   relative to the current weights is `d_k = θ_k + ε_k − θ`, and its probability at
//!   step `t` carries the truncated importance weight of the leading kernel's value,
//!   `w_{k,l} = min(1, N(x_{k,l}; θ_l, σ_l²) / N(x_{k,l}; θ_{k,l}, σ_{k,l}²))` with
//!   `x_k = θ_k + ε_k` (Ionides 2008, truncated importance sampling); new rollouts have
//!   `w = 1`.
//! * **Mirrored sampling** (Brockhoff, Auger, Hansen, Arnold & Hohm 2010, "Mirrored
//!   sampling and sequential selection for evolution strategies", PPSN XI; the symmetric
//!   sampling of PGPE, Sehnke et al. 2010, "Parameter-exploring policy gradients", Neural
//!   Networks 23(4)): the new rollouts come in pairs `θ + ε`, `θ − ε`, so that a pair
//!   explores both sides of one direction, kernel by kernel, in the costs-to-go (in the
//!   combined task the goal learner moves the goal between the two, so their difference
//!   is not the shape's alone). The update is PI²-CMA's unchanged: both members of a pair
//!   are new rollouts with `w = 1`. A pair is opened by an observed rollout and closed by
//!   the next observed one: when the first's reading is rejected the next trial draws
//!   anew, when the mirror's is the next trial runs the mirror again, and a trial drawn
//!   again after a safety check refused it draws new noise. With an odd number of
//!   explorations per epoch the last one is unpaired; pairs never span two epochs.
//!
//! The update, at every step `t` with leading kernel `l = l(t)` and activation row `ψ_t`:
//!
//! ```text
//! P_{k,t} = w_{k,l} exp(−c (S_{k,t} − min S)/(max S − min S)) / Σ_j (same)
//! δθ_t    = Σ_k P_{k,t} ψ_t ψ_{t,l} d_{k,l} / ψ_tᵀψ_t            (PI²'s M_{t} ε_{k,t})
//! θ_m    ← θ_m + γ Σ_t (T−t) ψ_{t,m} δθ_{t,m} / Σ_t (T−t) ψ_{t,m}
//! ```
//!
//! `S_{k,t}` is the task cost-to-go: the control term of RAS's step 2 is left out (with
//! `R = 10⁻⁹ I` it is below the rounding of the task costs, and PI² with the paper's
//! parameters never sees it either). A step whose costs-to-go are all equal contributes
//! nothing (as in [`pi2`](super::pi2)); a pool of fewer than two rollouts, or without a new
//! one (every reading of the epoch rejected), makes no update;
//! a non-finite cost is a typed error and changes nothing.

use serde::{Deserialize, Serialize};

use super::{LearnError, Method, Perturbation, ShapeLearner, all_finite, check_cost, minmax_probabilities};
use crate::dmp::Basis;
use crate::error;
use crate::pouring::CostTrace;
use crate::rng::Rng;

/// PI²-CMA parameters, each checked by [`Pi2CmaConfig::validate`] against the range it
/// states; the defaults were tuned on the combined task, not taken from a paper, without
/// mirroring; [`Pi2CmaConfig::mirrored_pairs`] is the sample-efficient learner's setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pi2CmaConfig {
    /// Initial standard deviation σ of every kernel's noise, in (0, 1e4].
    pub sigma: f64,
    /// Step factor γ (1 = the reward-weighted average), in (0, 100].
    pub gamma: f64,
    /// Exponent constant `c` of the probabilities, in (0, 700].
    pub c: f64,
    /// New rollouts per epoch `K`, in [1, 1000].
    pub trials: usize,
    /// Whether σ adapts per kernel (off: σ stays, PI² with reuse).
    pub adapt: bool,
    /// Low-pass factor λ of the variance update, in (0, 1].
    pub adapt_rate: f64,
    /// Smallest σ of a kernel, in (0, σ_max].
    pub sigma_min: f64,
    /// Largest σ of a kernel, in [σ, 1e4].
    pub sigma_max: f64,
    /// Best earlier rollouts reused in every update, in [0, 1000] (0 = none).
    pub reuse: usize,
    /// Mirrored sampling (off by default): when the epoch has an odd number of observed
    /// rollouts, the next exploration runs the last one's noise negated, `−ε`; otherwise
    /// it draws anew (module docs).
    pub mirrored: bool,
}

impl Default for Pi2CmaConfig {
    fn default() -> Self {
        // chosen on the combined task together with the goal learning of
        // `experiments::learning::efficient` (README "Fewer pours"), checked on held-out seeds
        Self {
            sigma: 52.0,
            gamma: 1.2,
            c: 10.0,
            trials: 7,
            adapt: true,
            adapt_rate: 0.6,
            sigma_min: 40.0,
            sigma_max: 53.0,
            reuse: 1,
            mirrored: false,
        }
    }
}

impl Pi2CmaConfig {
    /// The sample-efficient learner's setting: the defaults with 6 explorations per epoch
    /// in 3 mirrored pairs (chosen on the combined task, README "Fewer pours").
    pub fn mirrored_pairs() -> Self {
        Self { trials: 6, mirrored: true, ..Self::default() }
    }

    /// Checks every value against its stated range.
    pub fn validate(&self) -> Result<(), LearnError> {
        error::in_range("sigma", self.sigma, f64::MIN_POSITIVE, 1e4, "in (0, 1e4]")?;
        error::in_range("gamma", self.gamma, f64::MIN_POSITIVE, 100.0, "in (0, 100]")?;
        error::in_range("c", self.c, f64::MIN_POSITIVE, 700.0, "in (0, 700] (larger underflows exp(−c·S))")?;
        error::in_range("trials", self.trials as f64, 1.0, 1000.0, "in [1, 1000]")?;
        error::in_range("adapt_rate", self.adapt_rate, f64::MIN_POSITIVE, 1.0, "in (0, 1]")?;
        error::in_range("sigma_max", self.sigma_max, self.sigma, 1e4, "in [sigma, 1e4]")?;
        error::in_range("sigma_min", self.sigma_min, f64::MIN_POSITIVE, self.sigma_max, "in (0, sigma_max]")?;
        error::in_range("reuse", self.reuse as f64, 0.0, 1000.0, "in [0, 1000]")?;
        Ok(())
    }
}

/// One rollout as PI²-CMA remembers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rollout {
    /// The weights it ran from, `θ_k`.
    pub base: Vec<f64>,
    /// Its noise per kernel, `ε_k`.
    pub noise: Vec<f64>,
    /// The σ per kernel it was drawn with.
    pub sigma: Vec<f64>,
    /// Its per-step and terminal cost: the total ranks it for reuse, its costs-to-go set `P_{k,t}`.
    pub cost: CostTrace,
}

/// The outcome of one update.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// The step `δθ` (before γ).
    pub delta: Vec<f64>,
    /// The new σ per kernel.
    pub sigma: Vec<f64>,
    /// Importance weight `w_{k,l}` of every pooled rollout (new first), row-major `K × L`.
    pub importance: Vec<f64>,
}

/// The PI²-CMA learner for one DMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pi2Cma {
    cfg: Pi2CmaConfig,
    weights: Vec<f64>,
    sigma: Vec<f64>,
    fresh: Vec<Rollout>,
    memory: Vec<Rollout>,
}

/// `ln N(x; m, s²)` of one value.
fn log_normal(x: f64, m: f64, s: f64) -> f64 {
    let z = (x - m) / s;
    -0.5 * z * z - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

impl Pi2Cma {
    /// A learner starting from `weights`, every kernel at σ.
    pub fn new(cfg: Pi2CmaConfig, weights: Vec<f64>) -> Result<Self, LearnError> {
        cfg.validate()?;
        if !all_finite(&weights) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Self { sigma: vec![cfg.sigma; weights.len()], cfg, weights, fresh: Vec::new(), memory: Vec::new() })
    }

    /// The current σ of every kernel.
    pub fn sigmas(&self) -> &[f64] {
        &self.sigma
    }

    /// The earlier rollouts kept for reuse, best first.
    pub fn memory(&self) -> &[Rollout] {
        &self.memory
    }

    /// The update from the new rollouts `fresh` and the reused `reused` around `weights`
    /// with noise levels `sigma` (module docs), or `None` when the pool carries no
    /// information.
    pub fn update(
        cfg: &Pi2CmaConfig,
        basis: &Basis,
        weights: &[f64],
        sigma: &[f64],
        fresh: &[Rollout],
        reused: &[Rollout],
    ) -> Result<Option<Update>, LearnError> {
        let (t_count, l_count) = (basis.steps(), basis.kernels());
        let pool: Vec<&Rollout> = fresh.iter().chain(reused).collect();
        for (k, r) in pool.iter().enumerate() {
            check_cost(k, &r.cost, t_count)?;
            let ok = |v: &[f64]| v.len() == l_count && all_finite(v);
            if !ok(&r.base) || !ok(&r.noise) || !ok(&r.sigma) || r.sigma.iter().any(|s| *s <= 0.0) {
                return Err(LearnError::Protocol("rollout of wrong length or non-finite"));
            }
        }
        // the memory alone (every new reading rejected) is old news: no update
        if pool.len() < 2 || fresh.is_empty() {
            return Ok(None);
        }
        let k_count = pool.len();
        // exploration relative to the current weights, and the importance weights
        let mut d = vec![0.0; k_count * l_count];
        let mut importance = vec![1.0; k_count * l_count];
        for (k, r) in pool.iter().enumerate() {
            for l in 0..l_count {
                let x = r.base[l] + r.noise[l];
                d[k * l_count + l] = x - weights[l];
                if k >= fresh.len() {
                    importance[k * l_count + l] = super::truncated_ratio(
                        log_normal(x, weights[l], sigma[l]) - log_normal(x, r.base[l], r.sigma[l]),
                    );
                }
            }
        }
        let to_go = super::costs_to_go(pool.iter().map(|r| &r.cost), t_count);
        let leading = basis.leading();
        let mut s = vec![0.0; k_count];
        let mut p = Vec::with_capacity(k_count);
        let (mut num, mut den) = (vec![0.0; l_count], vec![0.0; l_count]);
        let (mut var_num, mut var_den) = (vec![0.0; l_count], vec![0.0; l_count]);
        let mut informative = false;
        for t in 0..t_count {
            let psi = basis.activation(t);
            let psi_sq: f64 = psi.iter().map(|v| v * v).sum();
            let lead = leading[t];
            let time_weight = (t_count - t) as f64;
            for (m, a) in psi.iter().enumerate() {
                den[m] += time_weight * a;
            }
            for (k, sk) in s.iter_mut().enumerate() {
                *sk = to_go[k * t_count + t];
            }
            if psi_sq <= 0.0 || minmax_probabilities(&s, cfg.c, &mut p).is_none() {
                continue;
            }
            for (k, pk) in p.iter_mut().enumerate() {
                *pk *= importance[k * l_count + lead];
            }
            let total: f64 = p.iter().sum();
            if !(total > 0.0 && total.is_finite()) {
                continue;
            }
            informative = true;
            // only informative steps weigh in the variance: a step that says nothing must
            // not pull σ down
            var_den[lead] += time_weight;
            for k in 0..k_count {
                let pk = p[k] / total;
                let dl = d[k * l_count + lead];
                let proj = psi[lead] * dl / psi_sq;
                for (m, a) in psi.iter().enumerate() {
                    num[m] += time_weight * a * pk * a * proj;
                }
                var_num[lead] += time_weight * pk * dl * dl;
            }
        }
        if !informative {
            return Ok(None);
        }
        let delta: Vec<f64> = num.iter().zip(&den).map(|(n, w)| if *w > 0.0 { n / w } else { 0.0 }).collect();
        let new_sigma: Vec<f64> = (0..l_count)
            .map(|l| {
                if !cfg.adapt || var_den[l] <= 0.0 {
                    return sigma[l];
                }
                let var = (1.0 - cfg.adapt_rate) * sigma[l] * sigma[l] + cfg.adapt_rate * var_num[l] / var_den[l];
                var.sqrt().clamp(cfg.sigma_min, cfg.sigma_max)
            })
            .collect();
        if !all_finite(&delta) || !all_finite(&new_sigma) {
            return Err(LearnError::NonFiniteUpdate);
        }
        Ok(Some(Update { delta, sigma: new_sigma, importance }))
    }
}

impl ShapeLearner for Pi2Cma {
    shape_learner_basics!(Method::Pi2Cma, pi2_like);

    /// With mirroring, the negated noise of the last observed rollout when the epoch has
    /// an odd number of them (its pair is open); otherwise, and without mirroring, a new
    /// draw `ε_l ~ N(0, σ_l²)`.
    fn explore(&mut self, rng: &mut Rng, steps: usize) -> Perturbation {
        if self.cfg.mirrored
            && self.fresh.len() % 2 == 1
            && let Some(last) = self.fresh.last()
        {
            return Perturbation::LeadingKernel(last.noise.iter().map(|e| -e).collect());
        }
        self.explore_again(rng, steps)
    }

    /// Always a new draw: a mirrored trial that a safety check refused is replaced by new
    /// noise, not by the same mirror again.
    fn explore_again(&mut self, rng: &mut Rng, _steps: usize) -> Perturbation {
        Perturbation::LeadingKernel(self.sigma.iter().map(|s| crate::rng::normal(rng, *s)).collect())
    }

    fn observe_explore(&mut self, perturbation: &Perturbation, cost: Option<&CostTrace>) {
        if let (Perturbation::LeadingKernel(noise), Some(cost)) = (perturbation, cost) {
            self.fresh.push(Rollout {
                base: self.weights.clone(),
                noise: noise.clone(),
                sigma: self.sigma.clone(),
                cost: cost.clone(),
            });
        }
    }

    fn end_exploration(&mut self, basis: &Basis) -> Result<(), LearnError> {
        let fresh = std::mem::take(&mut self.fresh);
        let update = Self::update(&self.cfg, basis, &self.weights, &self.sigma, &fresh, &self.memory)?;
        if let Some(u) = update {
            super::apply_step(&mut self.weights, &u.delta, self.cfg.gamma)?;
            self.sigma = u.sigma;
        }
        // the new rollouts join the memory once the update has stood
        self.memory.extend(fresh);
        self.memory.sort_by(|a, b| a.cost.total().total_cmp(&b.cost.total()));
        self.memory.truncate(self.cfg.reuse);
        Ok(())
    }

    fn end_epoch(&mut self) {}

    /// The root mean square of the kernels' σ.
    fn noise_level(&self) -> f64 {
        let n = self.sigma.len().max(1) as f64;
        (self.sigma.iter().map(|s| s * s).sum::<f64>() / n).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::learn::tiny_basis;

    fn rollout(base: [f64; 3], noise: [f64; 3], sigma: f64, per_step: [f64; 4], terminal: f64) -> Rollout {
        Rollout {
            base: base.to_vec(),
            noise: noise.to_vec(),
            sigma: vec![sigma; 3],
            cost: CostTrace { per_step: per_step.to_vec(), terminal },
        }
    }

    fn cfg() -> Pi2CmaConfig {
        Pi2CmaConfig {
            sigma: 1.0,
            sigma_min: 1e-3,
            sigma_max: 10.0,
            adapt_rate: 1.0,
            gamma: 1.0,
            ..Pi2CmaConfig::default()
        }
    }

    /// Two new rollouts, A cheap at every step and B dear: `P_A = 1/(1+e^{−10})` at every
    /// step. With one-hot rows the per-kernel average of a constant is that constant, so
    /// `δθ_l = P_A ε_{A,l} + P_B ε_{B,l}`, and the new variance of kernel l is
    /// `P_A ε_{A,l}² + P_B ε_{B,l}²` (λ = 1).
    #[test]
    fn mean_and_variance_update_by_hand() {
        let b = tiny_basis();
        let fresh = [
            rollout([0.0; 3], [1.0, 2.0, 3.0], 1.0, [0.0; 4], 0.0),
            rollout([0.0; 3], [-1.0, -0.5, 0.0], 1.0, [1.0, 0.0, 0.0, 0.0], 1.0),
        ];
        let u = Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &fresh, &[]).unwrap().unwrap();
        let pa = 1.0 / (1.0 + (-10.0f64).exp());
        let pb = 1.0 - pa;
        let want_delta = [pa - pb, 2.0 * pa - 0.5 * pb, 3.0 * pa];
        let want_sigma = [(pa + pb).sqrt(), (4.0 * pa + 0.25 * pb).sqrt(), (9.0 * pa).sqrt()];
        for l in 0..3 {
            assert!((u.delta[l] - want_delta[l]).abs() < 1e-9, "{:?}", u.delta);
            assert!((u.sigma[l] - want_sigma[l]).abs() < 1e-9, "{:?}", u.sigma);
        }
        // adaptation off: σ stays; a floor above the result clamps it
        let off = Pi2Cma::update(&Pi2CmaConfig { adapt: false, ..cfg() }, &b, &[0.0; 3], &[1.0; 3], &fresh, &[])
            .unwrap()
            .unwrap();
        assert_eq!(off.sigma, vec![1.0; 3]);
        let floor = Pi2CmaConfig { sigma: 1.5, sigma_min: 1.5, adapt_rate: 1.0, ..cfg() };
        let u = Pi2Cma::update(&floor, &b, &[0.0; 3], &[1.5; 3], &fresh, &[]).unwrap().unwrap();
        assert_eq!(u.sigma[0], 1.5);
        assert!((u.sigma[2] - want_sigma[2]).abs() < 1e-9);
    }

    /// Costs whose ranks change from step to step, so that the per-step probabilities, the
    /// kernel each step belongs to and the (T − t) weights all show. A = (3, 0, 0, 1) with
    /// terminal 0, B = (0, 0, 2, 0) with terminal 0.5: costs-to-go A 4, 1, 1, 1 and B 2.5,
    /// 2.5, 2.5, 0.5, so B is cheaper at t = 0 and 3, A at t = 1 and 2. With
    /// `p = 1/(1+e^{−10})`, `q = 1 − p`: kernel 0 (t = 0) takes `q ε_A + p ε_B`, kernel 1
    /// (t = 1) `p ε_A + q ε_B`, kernel 2 leads at t = 2 (T−t = 2, A cheaper) and t = 3
    /// (T−t = 1, B cheaper): its mean step weighs the two by `(T−t) a_{t,2}`, its variance
    /// by `T−t`: `(2 (p ε_A² + q ε_B²) + (q ε_A² + p ε_B²)) / 3`.
    #[test]
    fn per_step_probabilities_and_time_weights_by_hand() {
        let b = tiny_basis();
        let (ea, eb) = ([1.0, 2.0, 3.0], [-2.0, 0.5, -1.0]);
        let fresh = [
            rollout([0.0; 3], ea, 1.0, [3.0, 0.0, 0.0, 1.0], 0.0),
            rollout([0.0; 3], eb, 1.0, [0.0, 0.0, 2.0, 0.0], 0.5),
        ];
        let u = Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &fresh, &[]).unwrap().unwrap();
        let p = 1.0 / (1.0 + (-10.0f64).exp());
        let q = 1.0 - p;
        // the mean's average also weighs each step by the kernel's activation (0.64 and
        // 0.512 here: the rows carry the phase), the variance's by T − t only
        let (a2, a3) = (b.activation(2)[2], b.activation(3)[2]);
        let want_delta = [
            q * ea[0] + p * eb[0],
            p * ea[1] + q * eb[1],
            (2.0 * a2 * (p * ea[2] + q * eb[2]) + a3 * (q * ea[2] + p * eb[2])) / (2.0 * a2 + a3),
        ];
        let sq = |a: f64, b: f64, wa: f64, wb: f64| wa * a * a + wb * b * b;
        let want_var = [
            sq(ea[0], eb[0], q, p),
            sq(ea[1], eb[1], p, q),
            (2.0 * sq(ea[2], eb[2], p, q) + sq(ea[2], eb[2], q, p)) / 3.0,
        ];
        for l in 0..3 {
            assert!((u.delta[l] - want_delta[l]).abs() < 1e-9, "δ {:?} vs {want_delta:?}", u.delta);
            assert!((u.sigma[l] - want_var[l].sqrt()).abs() < 1e-9, "σ {:?} vs {want_var:?}", u.sigma);
        }
        // a step where every cost-to-go is equal says nothing and does not weigh in σ: with
        // B's last step made equal to A's (S = 1 at t = 3), kernel 2's variance is t = 2's
        let even = [fresh[0].clone(), rollout([0.0; 3], eb, 1.0, [0.0, 0.0, 1.5, 0.0], 1.0)];
        let u = Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &even, &[]).unwrap().unwrap();
        assert!((u.sigma[2] - sq(ea[2], eb[2], p, q).sqrt()).abs() < 1e-9, "{:?}", u.sigma);
        // the memory alone is no update
        assert_eq!(Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &[], &fresh).unwrap(), None);
    }

    /// A reused rollout ran from θ_k = (1, 1, 1) with σ_k = 2 and noise (1, −1, 0), so
    /// `x_k = (2, 0, 1)`; now θ = 0 and σ = 1: per kernel
    /// `w = min(1, N(x; 0, 1)/N(x; 1, 4))`, i.e. `(1/√2π e^{−2}) / (1/(2√2π) e^{−1/8})`
    /// = `2 e^{−15/8}` for kernel 0, `2 e^{1/8}` → 1 for kernel 1 (x = 0), and
    /// `2 e^{−½}` → 1 for kernel 2 (x = 1 is the old mean). Its exploration relative to θ
    /// is `d = x − θ = (2, 0, 1)`.
    #[test]
    fn importance_weights_of_reused_rollouts_by_hand() {
        let b = tiny_basis();
        let fresh = [rollout([0.0; 3], [0.5, 0.5, 0.5], 1.0, [0.5, 0.0, 0.0, 0.0], 0.5)];
        let reused = [rollout([1.0; 3], [1.0, -1.0, 0.0], 2.0, [0.0; 4], 0.0)];
        let u = Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &fresh, &reused).unwrap().unwrap();
        assert_eq!(&u.importance[..3], &[1.0; 3]);
        let w0 = 2.0 * (-15.0f64 / 8.0).exp();
        assert!((u.importance[3] - w0).abs() < 1e-12, "{:?}", u.importance);
        assert_eq!(&u.importance[4..], &[1.0, 1.0]);
        // kernel 0 leads at t = 0, where the reused rollout is cheaper (S = 0 vs 1):
        // P ∝ (e^{−10}, w0) → δθ_0 = (e^{−10}·0.5 + w0·2) / (e^{−10} + w0)
        let e = (-10.0f64).exp();
        let want0 = (e * 0.5 + w0 * 2.0) / (e + w0);
        assert!((u.delta[0] - want0).abs() < 1e-9, "{:?}", u.delta);
        // kernel 1 (t = 1): the new rollout's cost-to-go is 0.5, the reused's 0 → weights
        // (e^{−10}, 1), d = (0.5, 0)
        let want1 = (e * 0.5) / (e + 1.0);
        assert!((u.delta[1] - want1).abs() < 1e-9, "{:?}", u.delta);
    }

    #[test]
    fn memory_keeps_the_best_and_errors_change_nothing() {
        let b = tiny_basis();
        let mut l = Pi2Cma::new(Pi2CmaConfig { reuse: 2, ..cfg() }, vec![0.0; 3]).unwrap();
        for (n, j) in [(1.0, 0.3), (-1.0, 0.1), (2.0, 0.2)] {
            l.observe_explore(
                &Perturbation::LeadingKernel(vec![n; 3]),
                Some(&CostTrace { per_step: vec![0.0; 4], terminal: j }),
            );
        }
        l.end_exploration(&b).unwrap();
        let kept: Vec<f64> = l.memory().iter().map(|r| r.cost.total()).collect();
        assert_eq!(kept, vec![0.1, 0.2]);
        let before = l.clone();
        l.observe_explore(&Perturbation::LeadingKernel(vec![1.0; 3]), None);
        l.observe_explore(
            &Perturbation::LeadingKernel(vec![1.0; 3]),
            Some(&CostTrace { per_step: vec![f64::NAN; 4], terminal: 0.0 }),
        );
        assert!(matches!(l.end_exploration(&b), Err(LearnError::NonFiniteCost { .. })));
        assert_eq!((l.weights(), l.sigmas(), l.memory()), (before.weights(), before.sigmas(), before.memory()));
    }

    #[test]
    fn exploration_draws_each_kernel_with_its_sigma() {
        let mut l = Pi2Cma::new(cfg(), vec![0.0; 3]).unwrap();
        l.sigma = vec![1.0, 2.0, 0.5];
        let (mut a, mut b) = (crate::rng::seeded(9), crate::rng::seeded(9));
        let Perturbation::LeadingKernel(e) = l.explore(&mut a, 4) else { unreachable!("leading-kernel noise") };
        for (e, s) in e.iter().zip([1.0, 2.0, 0.5]) {
            assert!((e - crate::rng::normal(&mut b, s)).abs() < 1e-15);
        }
    }

    /// Mirrored sampling by hand: a, −a, then a new draw; a rejected first reading opens
    /// no pair, a rejected mirror is run again; a trial drawn again after a refusal is a
    /// new draw, not the mirror.
    #[test]
    fn mirrored_explorations_come_in_pairs_opened_by_observed_rollouts() {
        let mut l = Pi2Cma::new(Pi2CmaConfig { mirrored: true, ..cfg() }, vec![0.0; 3]).unwrap();
        let mut rng = crate::rng::seeded(3);
        let cost = CostTrace { per_step: vec![0.0; 4], terminal: 1.0 };
        let mut draw = |l: &mut Pi2Cma, again: bool| {
            let p = if again { l.explore_again(&mut rng, 4) } else { l.explore(&mut rng, 4) };
            let Perturbation::LeadingKernel(e) = p else { unreachable!("leading-kernel noise") };
            e
        };
        let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<f64>>();
        let a = draw(&mut l, false);
        l.observe_explore(&Perturbation::LeadingKernel(a.clone()), Some(&cost));
        assert_eq!(draw(&mut l, false), neg(&a), "the second of a pair is the first negated");
        // a refused mirror is replaced by a new draw
        let again = draw(&mut l, true);
        assert_ne!(again, neg(&a));
        l.observe_explore(&Perturbation::LeadingKernel(again.clone()), Some(&cost));
        let c = draw(&mut l, false);
        assert!(c != neg(&again) && c != a, "two observed: a new pair starts");
        l.observe_explore(&Perturbation::LeadingKernel(c.clone()), None);
        let d = draw(&mut l, false);
        assert_ne!(d, neg(&c), "a rejected reading opens no pair");
        l.observe_explore(&Perturbation::LeadingKernel(d.clone()), Some(&cost));
        assert_eq!(draw(&mut l, false), neg(&d));
        // the mirror's reading rejected: the pair is still open, the mirror runs again
        l.observe_explore(&Perturbation::LeadingKernel(neg(&d)), None);
        assert_eq!(draw(&mut l, false), neg(&d));
        // without mirroring every draw is new
        let mut plain = Pi2Cma::new(Pi2CmaConfig { mirrored: false, ..cfg() }, vec![0.0; 3]).unwrap();
        let a = draw(&mut plain, false);
        plain.observe_explore(&Perturbation::LeadingKernel(a.clone()), Some(&cost));
        assert_ne!(draw(&mut plain, false), neg(&a));
    }

    /// What a mirrored pair does in PI²-CMA's (unchanged) update, by hand: it moves θ
    /// towards the cheaper side; with the pair the only rollouts and one-hot rows,
    /// `δθ_l = (P_+ − P_−) ε_l` with `P_+ = 1/(1+e^{−10})`.
    #[test]
    fn a_mirrored_pair_steps_towards_its_cheaper_side() {
        let b = tiny_basis();
        let eps = [0.5, -1.0, 2.0];
        let plus = rollout([0.0; 3], eps, 1.0, [0.0; 4], 0.0);
        let minus = rollout([0.0; 3], eps.map(|e| -e), 1.0, [1.0; 4], 0.0);
        let u = Pi2Cma::update(&cfg(), &b, &[0.0; 3], &[1.0; 3], &[plus, minus], &[]).unwrap().unwrap();
        let e = (-10.0f64).exp();
        let p_plus = 1.0 / (1.0 + e);
        for (l, want) in eps.iter().map(|x| (2.0 * p_plus - 1.0) * x).enumerate() {
            assert!((u.delta[l] - want).abs() < 1e-9, "kernel {l}: {:?}", u.delta);
        }
    }

    #[test]
    fn config_is_strict_and_ranged() {
        // a file written before mirroring existed reads with it off, as it ran
        let old: Pi2CmaConfig = ron::from_str("(sigma: 52, trials: 7)").unwrap();
        assert!(!old.mirrored && old == Pi2CmaConfig { sigma: 52.0, ..Pi2CmaConfig::default() });
        let pairs = Pi2CmaConfig::mirrored_pairs();
        assert!(pairs.mirrored && pairs.trials == 6 && pairs.validate().is_ok());
        assert!(ron::from_str::<Pi2CmaConfig>("(sigma: 20, reuse: 0, adapt: false)").is_ok());
        assert!(ron::from_str::<Pi2CmaConfig>("(h: 3)").is_err());
        for bad in [
            Pi2CmaConfig { sigma: -1.0, ..Pi2CmaConfig::default() },
            Pi2CmaConfig { sigma_max: 1.0, ..Pi2CmaConfig::default() },
            Pi2CmaConfig { sigma_min: 0.0, ..Pi2CmaConfig::default() },
            Pi2CmaConfig { adapt_rate: 0.0, ..Pi2CmaConfig::default() },
        ] {
            assert!(Pi2Cma::new(bad.clone(), vec![0.0; 3]).is_err(), "{bad:?}");
        }
    }
}
