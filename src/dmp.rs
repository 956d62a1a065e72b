//! Discrete dynamic movement primitives (DMPs).
//!
//! Second order (RAS eq. 1–2, Humanoids eq. 1–3):
//!
//! ```text
//! τ v̇ = K (g − y) − D v + f(x)        τ ẏ = v        τ ẋ = −α x
//! f(x) = Σ_l ω_l ψ_l(x) / Σ_l ψ_l(x) · x,   ψ_l(x) = exp(−(x − c_l)² / (2 σ_D²))
//! ```
//!
//! Third order (Humanoids eq. 4) adds a first-order low-pass filter whose output `q` is
//! the trajectory: `τ q̇ = H (y − q)`.
//!
//! All degrees of freedom of a movement share one phase `x`, so the basis activations
//! depend only on the parameters and the number of samples: [`Basis`] precomputes them
//! once and a rollout is a loop over preallocated buffers (no allocation inside).
//!
//! Integration is explicit Euler with step `dt` (RAS Appendix, Definitions 1): sample
//! `t` is the state before step `t`, all derivatives of a step are evaluated at that
//! state, samples are numbered `t = 0 … T−1`, and the state after the last step is
//! returned so a following primitive can start from it ([`DmpState`], sequencing).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::{self, ParamError};

/// Order of the primitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Order {
    /// RAS eq. 1: position `y` is the output; velocity continuous when sequenced.
    #[default]
    Second,
    /// Humanoids eq. 4: filtered output `q`; acceleration continuous when sequenced.
    Third,
}

/// Parameters shared by every degree of freedom of a movement.
///
/// Defaults are RAS Table 1 ([`DmpParams::simulation`], [`DmpParams::robot`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DmpParams {
    /// Spring constant `K` pulling `y` towards the goal (> 0; Table 1: 36).
    pub k: f64,
    /// Damping `D`. Table 1's 3 with `K = 36` is under-damped (`2√K = 12` is critical).
    pub d: f64,
    /// Phase decay `α` of `τ ẋ = −α x` (> 0; Table 1: 0.1); `α·dt/τ` must stay below 1.
    pub alpha: f64,
    /// Temporal scaling `τ` (s).
    pub tau_s: f64,
    /// Number of Gaussian kernels `L`.
    pub kernels: usize,
    /// Kernel width `σ_D` in phase units.
    pub sigma_d: f64,
    /// Euler step `dt` (s).
    pub dt_s: f64,
    /// Number of samples `T`.
    pub steps: usize,
    /// Second or third order.
    pub order: Order,
    /// Filter constant `H` of the third-order DMP (ignored for second order).
    pub filter_h: f64,
}

impl Default for DmpParams {
    fn default() -> Self {
        Self::simulation()
    }
}

impl DmpParams {
    /// RAS Table 1, simulation column: `τ = 1`, `dt = 0.01 s`, `T = 120`.
    pub fn simulation() -> Self {
        Self {
            k: 36.0,
            d: 3.0,
            alpha: 0.1,
            tau_s: 1.0,
            kernels: 15,
            sigma_d: 0.005,
            dt_s: 0.01,
            steps: 120,
            order: Order::Second,
            filter_h: 10.0,
        }
    }

    /// RAS Table 1, real-robot column: `τ = 2`, `dt = 1/60 s`, `T = 300` (5 s at 60 Hz).
    pub fn robot() -> Self {
        Self { tau_s: 2.0, dt_s: 1.0 / 60.0, steps: 300, ..Self::simulation() }
    }

    /// Duration covered by the samples, `T · dt` (s).
    pub fn duration_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// Checks every value; the first bad one is reported by name.
    pub fn validate(&self) -> Result<(), ParamError> {
        error::positive("k", self.k)?;
        error::non_negative("d", self.d)?;
        error::positive("alpha", self.alpha)?;
        error::positive("tau_s", self.tau_s)?;
        error::count_at_least("kernels", self.kernels, 1)?;
        error::positive("sigma_d", self.sigma_d)?;
        error::positive("dt_s", self.dt_s)?;
        error::count_at_least("steps", self.steps, 2)?;
        if self.order == Order::Third {
            error::positive("filter_h", self.filter_h)?;
        }
        // Explicit Euler on the phase must keep x positive and decreasing.
        if self.alpha * self.dt_s / self.tau_s >= 1.0 {
            return Err(ParamError {
                name: "dt_s",
                value: self.dt_s,
                expected: "alpha * dt_s / tau_s < 1 (Euler phase step must stay stable)",
            });
        }
        Ok(())
    }

    /// The system matrix `A` of eq. 5 (Humanoids) for the state `(v, y, q)` without the
    /// forcing term: `d/dt (v, y, q) = A (v, y, q) + const`.
    pub fn system_matrix(&self) -> [[f64; 3]; 3] {
        let (k, d, h, tau) = (self.k, self.d, self.filter_h, self.tau_s);
        [[-d / tau, -k / tau, 0.0], [1.0 / tau, 0.0, 0.0], [0.0, h / tau, -h / tau]]
    }
}

/// Errors of building or running a primitive.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DmpError {
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A weight vector has the wrong length.
    #[error("{what} has {got} entries, expected {expected}")]
    Length {
        /// What has the wrong size (e.g. `weights`, `noise`, `forcing buffer`, `DOF count`).
        what: &'static str,
        /// The size found (for `DOF index`, the index asked for).
        got: usize,
        /// The length it needs.
        expected: usize,
    },
    /// A start state, goal or weight is NaN or infinite.
    #[error("{what} is not finite")]
    NonFinite {
        /// Name of the value (`start state`, `goal`, or a DOF's start, goal or weights).
        what: &'static str,
    },
}

/// Precomputed phase, kernel centres and normalised activations for `T` samples.
///
/// `activation(t)[l] = ψ_l(x_t) / Σ_j ψ_j(x_t) · x_t`, i.e. the row of the regression
/// matrix of Humanoids eq. 10 (with RAS eq. 2's factor `x`). The forcing term at sample
/// `t` is `activation(t) · ω`.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    kernels: usize,
    sigma_d: f64,
    steps: usize,
    phase: Vec<f64>,
    centres: Vec<f64>,
    /// Row-major `T × L`.
    activation: Vec<f64>,
    /// The same, column-major (`L × T`): kernel `l`'s activations over time, so that the
    /// forcing of many samples is computed side by side.
    by_kernel: Vec<f64>,
    /// Index of the kernel with the largest activation at each sample.
    leading: Vec<usize>,
}

impl Basis {
    /// Builds the basis for `params` (validated first).
    ///
    /// Centres are placed uniformly in *time* over the phase actually covered:
    /// `c_l = exp(−α t_l / τ)` with `t_l` spread evenly over `[0, (T−1) dt]` (with one
    /// kernel, at the middle). With α = 0.1 the phase barely leaves 1, which is why
    /// centres evenly spaced in `x ∈ [0, 1]` would leave all but one kernel unused.
    pub fn new(params: &DmpParams) -> Result<Self, ParamError> {
        params.validate()?;
        let (l_count, steps) = (params.kernels, params.steps);
        let decay = 1.0 - params.alpha * params.dt_s / params.tau_s;
        let mut phase = Vec::with_capacity(steps);
        let mut x = 1.0;
        for _ in 0..steps {
            phase.push(x);
            x *= decay;
        }
        let span_s = (steps - 1) as f64 * params.dt_s;
        let centres: Vec<f64> = (0..l_count)
            .map(|l| {
                let frac = if l_count == 1 { 0.5 } else { l as f64 / (l_count - 1) as f64 };
                (-params.alpha * frac * span_s / params.tau_s).exp()
            })
            .collect();
        let inv_two_var = 1.0 / (2.0 * params.sigma_d * params.sigma_d);
        let mut activation = vec![0.0; steps * l_count];
        let mut by_kernel = vec![0.0; steps * l_count];
        let mut leading = vec![0; steps];
        let mut exponents = vec![0.0; l_count];
        for (t, &x) in phase.iter().enumerate() {
            // Normalise in log space: ψ_l / Σψ = exp(a_l − a_max) / Σ exp(a_j − a_max),
            // exact and free of underflow even for very narrow kernels.
            for (e, c) in exponents.iter_mut().zip(&centres) {
                *e = -(x - c) * (x - c) * inv_two_var;
            }
            // the first of the largest
            let mut best = 0;
            for (l, &e) in exponents.iter().enumerate() {
                if e > exponents[best] {
                    best = l;
                }
            }
            let a_max = exponents[best];
            let row = &mut activation[t * l_count..(t + 1) * l_count];
            for (r, a) in row.iter_mut().zip(&exponents) {
                *r = (a - a_max).exp();
            }
            let sum: f64 = row.iter().sum();
            for r in row.iter_mut() {
                *r = *r / sum * x;
            }
            leading[t] = best;
        }
        for (t, row) in activation.chunks_exact(l_count).enumerate() {
            for (l, &a) in row.iter().enumerate() {
                by_kernel[l * steps + t] = a;
            }
        }
        Ok(Self { kernels: l_count, sigma_d: params.sigma_d, steps, phase, centres, activation, by_kernel, leading })
    }

    /// Number of kernels `L`.
    pub fn kernels(&self) -> usize {
        self.kernels
    }

    /// Number of samples `T`.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Phase `x_t` for every sample (Euler-integrated, `x_0 = 1`).
    pub fn phase(&self) -> &[f64] {
        &self.phase
    }

    /// Kernel centres `c_l` in phase units, evenly spaced in time (see [`Basis::new`]).
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// Normalised activations times phase at sample `t` (length `L`).
    pub fn activation(&self, t: usize) -> &[f64] {
        &self.activation[t * self.kernels..(t + 1) * self.kernels]
    }

    /// The whole activation matrix column-major (`L` columns of `T` samples: kernel `l`
    /// over time is `[l T, (l + 1) T)`).
    pub fn activations_by_kernel(&self) -> &[f64] {
        &self.by_kernel
    }

    /// The whole `T × L` activation matrix, row-major.
    pub fn activations(&self) -> &[f64] {
        &self.activation
    }

    /// Raw (unnormalised) Gaussian activation `ψ_l(x_t)`.
    pub fn kernel(&self, t: usize, l: usize) -> f64 {
        let d = self.phase[t] - self.centres[l];
        (-d * d / (2.0 * self.sigma_d * self.sigma_d)).exp()
    }

    /// Index of the leading (most active) kernel at each sample.
    pub fn leading(&self) -> &[usize] {
        &self.leading
    }

    /// Writes `f_t = activation(t) · weights` for every sample into `out` (length `T`).
    pub fn forcing_into(&self, weights: &[f64], out: &mut [f64]) -> Result<(), DmpError> {
        self.check_lengths(weights, out)?;
        self.dot_all(weights, out);
        Ok(())
    }

    /// Like [`Basis::forcing_into`], with exploration noise on the leading kernel only
    /// (Theodorou et al. 2010, RAS Appendix note 2): at sample `t` the weights are
    /// `ω + ε_{l(t)} e_{l(t)}`, so each kernel's noise value is held for as long as that
    /// kernel leads.
    pub fn forcing_leading_noise_into(&self, weights: &[f64], noise: &[f64], out: &mut [f64]) -> Result<(), DmpError> {
        self.check_lengths(weights, out)?;
        if noise.len() != self.kernels {
            return Err(DmpError::Length { what: "noise", got: noise.len(), expected: self.kernels });
        }
        self.dot_all(weights, out);
        self.add_leading_noise(noise, out);
        Ok(())
    }

    /// `out[t] += a_{t, l(t)} ε_{l(t)}` (lengths checked by the caller).
    fn add_leading_noise(&self, noise: &[f64], out: &mut [f64]) {
        for (t, f) in out.iter_mut().enumerate() {
            let lead = self.leading[t];
            *f += self.activation[t * self.kernels + lead] * noise[lead];
        }
    }

    /// `out[t] = Σ_l a_{t,l} ω_l` for every `t` ([`forcing_all`]).
    fn dot_all(&self, weights: &[f64], out: &mut [f64]) {
        forcing_all(&self.by_kernel, &self.activation, self.steps, weights, out);
    }

    fn check_lengths(&self, weights: &[f64], out: &[f64]) -> Result<(), DmpError> {
        if weights.len() != self.kernels {
            return Err(DmpError::Length { what: "weights", got: weights.len(), expected: self.kernels });
        }
        if out.len() != self.steps {
            return Err(DmpError::Length { what: "forcing buffer", got: out.len(), expected: self.steps });
        }
        Ok(())
    }
}

/// `out[t] = Σ_l a_{t,l} ω_l` for every `t`, summed in the order `l = 0 … L−1` from
/// `−0.0` (exactly [`dot`] of each row), but sixteen samples at a time from the
/// column-major copy `by_kernel`, which the compiler turns into vector instructions.
/// Compiled for several instruction sets and chosen at run time; the lanes are samples,
/// so every version computes the same sums in the same order and the result does not
/// depend on the CPU.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn forcing_all(by_kernel: &[f64], rows: &[f64], steps: usize, weights: &[f64], out: &mut [f64]) {
    const BLOCK: usize = 16;
    let kernels = weights.len();
    let mut blocks = out.chunks_exact_mut(BLOCK);
    let mut t0 = 0;
    for block in &mut blocks {
        let mut acc = [-0.0f64; BLOCK];
        for (l, &w) in weights.iter().enumerate() {
            let col = &by_kernel[l * steps + t0..l * steps + t0 + BLOCK];
            for j in 0..BLOCK {
                acc[j] += col[j] * w;
            }
        }
        block.copy_from_slice(&acc);
        t0 += BLOCK;
    }
    for (j, f) in blocks.into_remainder().iter_mut().enumerate() {
        let t = t0 + j;
        *f = dot(&rows[t * kernels..(t + 1) * kernels], weights);
    }
}

/// `Σ a_i b_i` in index order from `−0.0` (the neutral element `Iterator::sum` uses).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(-0.0, |s, (x, y)| s + x * y)
}

/// Full state of one degree of freedom: `v` (scaled velocity), `y` (spring position)
/// and, for third order, the filter output `q`. For second order `q` mirrors `y`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DmpState {
    /// Scaled velocity `v` (`ẏ = v / τ`).
    pub v: f64,
    /// Position `y` of the second-order system.
    pub y: f64,
    /// Filtered output `q` (third order); equals `y` for second order.
    pub q: f64,
}

impl DmpState {
    /// At rest at `position`.
    pub fn at_rest(position: f64) -> Self {
        Self { v: 0.0, y: position, q: position }
    }

    /// The state whose output has the given position, velocity and acceleration.
    ///
    /// Second order: `y = p`, `v = τ ṗ` (the acceleration is set by the dynamics).
    /// Third order: `q = p`, `y = q + τ/H q̇`, `v = τ q̇ + τ²/H q̈` (from eq. 4), the
    /// initial state of a primitive that starts with continuous acceleration.
    pub fn from_output(params: &DmpParams, position: f64, velocity: f64, acceleration: f64) -> Self {
        let tau = params.tau_s;
        match params.order {
            Order::Second => Self { v: tau * velocity, y: position, q: position },
            Order::Third => {
                let h = params.filter_h;
                Self { v: tau * velocity + tau * tau / h * acceleration, y: position + tau / h * velocity, q: position }
            }
        }
    }

    /// The output position (`y` for second order, `q` for third order).
    pub fn output(&self, order: Order) -> f64 {
        match order {
            Order::Second => self.y,
            Order::Third => self.q,
        }
    }

    fn is_finite(&self) -> bool {
        self.v.is_finite() && self.y.is_finite() && self.q.is_finite()
    }
}

/// Output derivatives of a state under goal `g` and forcing `f`.
///
/// Second order: `ẏ = v/τ`, `ÿ = (K(g − y) − D v + f) / τ²`.
/// Third order: `q̇ = H/τ (y − q)`, `q̈ = H/τ (v/τ − q̇)`.
pub fn output_derivatives(params: &DmpParams, s: &DmpState, goal: f64, forcing: f64) -> (f64, f64) {
    let tau = params.tau_s;
    match params.order {
        Order::Second => {
            let vel = s.v / tau;
            let acc = (params.k * (goal - s.y) - params.d * s.v + forcing) / (tau * tau);
            (vel, acc)
        }
        Order::Third => {
            let h = params.filter_h;
            let qdot = h / tau * (s.y - s.q);
            let qddot = h / tau * (s.v / tau - qdot);
            (qdot, qddot)
        }
    }
}

/// One explicit Euler step of length `dt` from `s` under goal `g` and forcing `f`.
pub fn euler_step(params: &DmpParams, s: &DmpState, goal: f64, forcing: f64) -> DmpState {
    let (tau, dt) = (params.tau_s, params.dt_s);
    let vdot = (params.k * (goal - s.y) - params.d * s.v + forcing) / tau;
    let ydot = s.v / tau;
    let v = s.v + dt * vdot;
    let y = s.y + dt * ydot;
    let q = match params.order {
        Order::Second => y,
        Order::Third => s.q + dt * params.filter_h / tau * (s.y - s.q),
    };
    DmpState { v, y, q }
}

/// Sampled output of one degree of freedom: position, velocity, acceleration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Track {
    /// Output position per sample.
    pub position: Vec<f64>,
    /// Output velocity per sample (analytic, from the state).
    pub velocity: Vec<f64>,
    /// Output acceleration per sample (analytic, from the state).
    pub acceleration: Vec<f64>,
}

impl Track {
    /// A track with room for `steps` samples (all zero).
    pub fn with_steps(steps: usize) -> Self {
        Self { position: vec![0.0; steps], velocity: vec![0.0; steps], acceleration: vec![0.0; steps] }
    }

    /// Number of samples `T`: the length of `position`.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

/// Integrates one degree of freedom from `start` towards `goal` with the per-sample
/// forcing `forcing` (length `T`), writing the output into `out` (resized to `T`
/// only if needed). Returns the state after the last step, from which a following
/// primitive continues.
///
/// Allocation-free when `out` already has `T` samples.
///
/// The arithmetic is that of [`output_derivatives`] and [`euler_step`], operation for
/// operation, with one change that cannot alter a bit: a division by `τ` or `τ²` is a
/// multiplication by the reciprocal when `τ` is a power of two (the reciprocal is then
/// exact and both round the same real number). `τ = 1` and `τ = 2` (RAS Table 1) take
/// that path; a test compares both paths with the step functions bit for bit.
pub fn integrate(
    params: &DmpParams,
    start: DmpState,
    goal: f64,
    forcing: &[f64],
    out: &mut Track,
) -> Result<DmpState, DmpError> {
    if !start.is_finite() {
        return Err(DmpError::NonFinite { what: "start state" });
    }
    if !goal.is_finite() {
        return Err(DmpError::NonFinite { what: "goal" });
    }
    if out.len() != forcing.len() {
        *out = Track::with_steps(forcing.len());
    }
    let c = StepConstants::new(params);
    Ok(match (params.order, c.exact) {
        (Order::Second, true) => run_steps::<false, true>(&c, start, goal, forcing, out),
        (Order::Second, false) => run_steps::<false, false>(&c, start, goal, forcing, out),
        (Order::Third, true) => run_steps::<true, true>(&c, start, goal, forcing, out),
        (Order::Third, false) => run_steps::<true, false>(&c, start, goal, forcing, out),
    })
}

/// Whether `1/x` is exact (x a positive power of two with a normal reciprocal).
fn has_exact_reciprocal(x: f64) -> bool {
    let r = 1.0 / x;
    let mantissa_zero = |v: f64| v.to_bits() & ((1u64 << 52) - 1) == 0;
    x.is_normal() && r.is_normal() && x > 0.0 && mantissa_zero(x) && mantissa_zero(r)
}

/// Loop invariants of [`euler_step`] and [`output_derivatives`], computed as they are.
struct StepConstants {
    k: f64,
    d: f64,
    dt: f64,
    tau: f64,
    tau2: f64,
    inv_tau: f64,
    inv_tau2: f64,
    /// `H / τ` (third order).
    h_over_tau: f64,
    /// `dt · H / τ` (third order).
    dt_h_over_tau: f64,
    /// Whether `1/τ` and `1/τ²` are exact.
    exact: bool,
}

impl StepConstants {
    fn new(p: &DmpParams) -> Self {
        let tau = p.tau_s;
        Self {
            k: p.k,
            d: p.d,
            dt: p.dt_s,
            tau,
            tau2: tau * tau,
            inv_tau: 1.0 / tau,
            inv_tau2: 1.0 / (tau * tau),
            h_over_tau: p.filter_h / tau,
            dt_h_over_tau: p.dt_s * p.filter_h / tau,
            exact: has_exact_reciprocal(tau) && has_exact_reciprocal(tau * tau),
        }
    }
}

/// The Euler loop, monomorphised on the order and on whether `τ` divides exactly.
#[inline(always)]
fn run_steps<const THIRD: bool, const EXACT: bool>(
    c: &StepConstants,
    start: DmpState,
    goal: f64,
    forcing: &[f64],
    out: &mut Track,
) -> DmpState {
    let mut s = start;
    let samples = out.position.iter_mut().zip(out.velocity.iter_mut()).zip(out.acceleration.iter_mut());
    for (&f, ((pos, vel), acc)) in forcing.iter().zip(samples) {
        let (sample, next) = step::<THIRD, EXACT>(c, s, goal, f);
        (*pos, *vel, *acc) = sample;
        s = next;
    }
    s
}

/// One sample and one Euler step: `(position, velocity, acceleration)` of the output at
/// `s` ([`output_derivatives`]) and the next state ([`euler_step`]).
#[inline(always)]
fn step<const THIRD: bool, const EXACT: bool>(
    c: &StepConstants,
    s: DmpState,
    goal: f64,
    f: f64,
) -> ((f64, f64, f64), DmpState) {
    let by_tau = |x: f64| if EXACT { x * c.inv_tau } else { x / c.tau };
    let by_tau2 = |x: f64| if EXACT { x * c.inv_tau2 } else { x / c.tau2 };
    let DmpState { v, y, q } = s;
    let spring = c.k * (goal - y) - c.d * v + f;
    let sample = if THIRD {
        let qdot = c.h_over_tau * (y - q);
        (q, qdot, c.h_over_tau * (by_tau(v) - qdot))
    } else {
        (y, by_tau(v), by_tau2(spring))
    };
    let v_next = v + c.dt * by_tau(spring);
    let y_next = y + c.dt * by_tau(v);
    let q_next = if THIRD { q + c.dt_h_over_tau * (y - q) } else { y_next };
    (sample, DmpState { v: v_next, y: y_next, q: q_next })
}

/// The Euler loops of several degrees of freedom interleaved sample by sample (their
/// recursions are independent, so the processor overlaps them), on the precomputed
/// forcing (`forcing[d]`, length `T`) plus `τ ξ_t` where there is acceleration noise.
/// `states` holds the start states on entry and the final states on return.
#[inline(always)]
fn run_steps_interleaved<const THIRD: bool, const EXACT: bool>(
    c: &StepConstants,
    runs: &[DofRun<'_>],
    forcing: &[Vec<f64>],
    tracks: &mut [Track],
    states: &mut [DmpState],
) {
    let steps = forcing.first().map_or(0, Vec::len);
    for t in 0..steps {
        for (((run, f), track), state) in runs.iter().zip(forcing).zip(tracks.iter_mut()).zip(states.iter_mut()) {
            let mut f = f[t];
            if let Some(xi) = run.accel_noise {
                f += c.tau * xi[t];
            }
            let (sample, next) = step::<THIRD, EXACT>(c, *state, run.goal, f);
            track.position[t] = sample.0;
            track.velocity[t] = sample.1;
            track.acceleration[t] = sample.2;
            *state = next;
        }
    }
}

/// One degree of freedom of a [`Rollout::run_dofs`] call.
#[derive(Debug, Clone, Copy)]
pub struct DofRun<'a> {
    /// State `(v, y, q)` the DOF starts from (finite; usually [`DmpState::at_rest`]).
    pub start: DmpState,
    /// Goal `g` the spring pulls the DOF towards (finite), in the DOF's own unit.
    pub goal: f64,
    /// Forcing-term weights `ω`, one per kernel (length `L`, else [`DmpError::Length`]).
    pub weights: &'a [f64],
    /// Leading-kernel exploration noise (length `L`), see [`Basis::forcing_leading_noise_into`].
    pub noise: Option<&'a [f64]>,
    /// Per-sample acceleration noise (length `T`), see [`Rollout::run_dof`].
    pub accel_noise: Option<&'a [f64]>,
}

impl DofRun<'_> {
    fn check(&self, basis: &Basis) -> Result<(), DmpError> {
        if self.weights.len() != basis.kernels {
            return Err(DmpError::Length { what: "weights", got: self.weights.len(), expected: basis.kernels });
        }
        if let Some(eps) = self.noise
            && eps.len() != basis.kernels
        {
            return Err(DmpError::Length { what: "noise", got: eps.len(), expected: basis.kernels });
        }
        if let Some(xi) = self.accel_noise
            && xi.len() != basis.steps
        {
            return Err(DmpError::Length { what: "acceleration noise", got: xi.len(), expected: basis.steps });
        }
        if !self.start.is_finite() {
            return Err(DmpError::NonFinite { what: "start state" });
        }
        if !self.goal.is_finite() {
            return Err(DmpError::NonFinite { what: "goal" });
        }
        Ok(())
    }
}

/// One degree of freedom of a movement: where it starts, where it goes, its shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DofSpec {
    /// Name (`y`, `z`, `phi`, …), used in files and plots.
    pub name: String,
    /// State `(v, y, q)` the DOF starts from; must be finite ([`DmpSet::validate`]).
    pub start: DmpState,
    /// Goal `g` the spring pulls the DOF towards; must be finite ([`DmpSet::validate`]).
    pub goal: f64,
    /// Weights `ω` (length `L`).
    pub weights: Vec<f64>,
}

/// Several DMPs sharing one phase: a multi-DOF movement (for pouring: y, z, φ).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpSet {
    /// Parameters shared by every DOF: one phase, one basis, `kernels` weights per DOF.
    pub params: DmpParams,
    /// One entry per degree of freedom.
    pub dofs: Vec<DofSpec>,
}

impl DmpSet {
    /// Validates parameters, lengths and finiteness of every DOF.
    pub fn validate(&self) -> Result<(), DmpError> {
        self.params.validate()?;
        for dof in &self.dofs {
            if dof.weights.len() != self.params.kernels {
                return Err(DmpError::Length {
                    what: "weights",
                    got: dof.weights.len(),
                    expected: self.params.kernels,
                });
            }
            if !dof.start.is_finite() || !dof.goal.is_finite() || dof.weights.iter().any(|w| !w.is_finite()) {
                return Err(DmpError::NonFinite { what: "start, goal or weights of a DOF" });
            }
        }
        Ok(())
    }

    /// Rolls every DOF out (allocating; for tight loops use [`Rollout`]).
    pub fn rollout(&self) -> Result<Vec<Track>, DmpError> {
        self.validate()?;
        let basis = Basis::new(&self.params)?;
        let mut ws = Rollout::new(&basis, self.dofs.len());
        for (i, dof) in self.dofs.iter().enumerate() {
            let run =
                DofRun { start: dof.start, goal: dof.goal, weights: &dof.weights, noise: None, accel_noise: None };
            ws.run_dof(&self.params, &basis, i, run)?;
        }
        Ok(ws.tracks)
    }
}

/// Reusable buffers for rolling out a multi-DOF movement without allocating.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// One output track per DOF.
    pub tracks: Vec<Track>,
    /// One forcing buffer per DOF.
    forcing: Vec<Vec<f64>>,
    /// Final states of the last [`Rollout::run_dofs`].
    states: Vec<DmpState>,
}

impl Rollout {
    /// Buffers for `dofs` degrees of freedom over the basis's `T` samples.
    pub fn new(basis: &Basis, dofs: usize) -> Self {
        Self {
            tracks: vec![Track::with_steps(basis.steps()); dofs],
            forcing: vec![vec![0.0; basis.steps()]; dofs],
            states: Vec::with_capacity(dofs),
        }
    }

    /// Integrates DOF `index` alone as `run` says: its start, goal and weights, with
    /// leading-kernel noise (length `L`) and per-sample noise on the acceleration `v̇`
    /// (length `T`; the exploration of NAC, RAS Appendix: the forcing becomes `f_t + τ ξ_t`)
    /// where given. Returns the final state.
    pub fn run_dof(
        &mut self,
        params: &DmpParams,
        basis: &Basis,
        index: usize,
        run: DofRun<'_>,
    ) -> Result<DmpState, DmpError> {
        let start = run.start;
        if index >= self.tracks.len() {
            return Err(DmpError::Length { what: "DOF index", got: index, expected: self.tracks.len() });
        }
        // one DOF through the same loop as all of them
        self.forcing.resize(self.tracks.len(), Vec::new());
        let (tracks, forcing) = (&mut self.tracks[index..index + 1], &mut self.forcing[index..index + 1]);
        let mut state = [start];
        Self::run_into(params, basis, &[run], tracks, forcing, &mut state)?;
        Ok(state[0])
    }

    /// Rolls out DOFs `0..runs.len()` at once, interleaved sample by sample (the rollout
    /// of [`crate::task::Evaluator`] and of a fitted set). Each DOF gets exactly the
    /// samples and final state [`Rollout::run_dof`] would give it alone.
    /// Returns the final states.
    pub fn run_dofs(
        &mut self,
        params: &DmpParams,
        basis: &Basis,
        runs: &[DofRun<'_>],
    ) -> Result<&[DmpState], DmpError> {
        let d = runs.len();
        if self.tracks.len() < d {
            return Err(DmpError::Length { what: "DOF count", got: d, expected: self.tracks.len() });
        }
        self.forcing.resize(self.tracks.len(), Vec::new());
        self.states.clear();
        self.states.extend(runs.iter().map(|r| r.start));
        Self::run_into(params, basis, runs, &mut self.tracks[..d], &mut self.forcing[..d], &mut self.states)?;
        Ok(&self.states)
    }

    fn run_into(
        params: &DmpParams,
        basis: &Basis,
        runs: &[DofRun<'_>],
        tracks: &mut [Track],
        forcing: &mut [Vec<f64>],
        states: &mut [DmpState],
    ) -> Result<(), DmpError> {
        for ((run, track), f) in runs.iter().zip(tracks.iter_mut()).zip(forcing.iter_mut()) {
            run.check(basis)?;
            if track.len() != basis.steps {
                *track = Track::with_steps(basis.steps);
            }
            f.resize(basis.steps, 0.0);
            basis.dot_all(run.weights, f);
            if let Some(eps) = run.noise {
                basis.add_leading_noise(eps, f);
            }
        }
        let c = StepConstants::new(params);
        match (params.order, c.exact) {
            (Order::Second, true) => run_steps_interleaved::<false, true>(&c, runs, forcing, tracks, states),
            (Order::Second, false) => run_steps_interleaved::<false, false>(&c, runs, forcing, tracks, states),
            (Order::Third, true) => run_steps_interleaved::<true, true>(&c, runs, forcing, tracks, states),
            (Order::Third, false) => run_steps_interleaved::<true, false>(&c, runs, forcing, tracks, states),
        }
        Ok(())
    }
}

/// Two primitives joined: the second starts from the full final state of the first.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequenced {
    /// Concatenated output (first primitive's samples, then the second's).
    pub track: Track,
    /// Index of the first sample of the second primitive.
    pub join: usize,
}

impl Sequenced {
    /// `|a(join) − a(join − 1)|`: the change of acceleration across the join, which
    /// contains the discontinuity (if any) plus one step of ordinary change.
    pub fn acceleration_jump(&self) -> f64 {
        (self.track.acceleration[self.join] - self.track.acceleration[self.join - 1]).abs()
    }

    /// Largest sample-to-sample change of acceleration away from the join.
    pub fn largest_ordinary_acceleration_change(&self) -> f64 {
        self.track
            .acceleration
            .windows(2)
            .enumerate()
            .filter(|(i, _)| i + 1 != self.join)
            .map(|(_, w)| (w[1] - w[0]).abs())
            .fold(0.0, f64::max)
    }
}

/// A primitive to sequence: goal, weights and its own parameters (the order and gains
/// should agree between the two; `steps` may differ).
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Parameters of this segment.
    pub params: DmpParams,
    /// Goal `g` of this segment (the next segment starts from the state reached, not from it).
    pub goal: f64,
    /// Forcing-term weights `ω` of this segment, on its own basis (length `params.kernels`).
    pub weights: Vec<f64>,
}

/// Runs `first` from `start`, then `second` from the full state `(v, y, q)` the first
/// reached, with a fresh phase (`x = 1`).
///
/// For second order this is Pastor et al.'s sequencing (continuous position and
/// velocity, acceleration jumps by `(K Δg + Δf)/τ²`); for third order the filtered
/// output also has continuous acceleration (Humanoids Fig. 2).
pub fn sequence(start: DmpState, first: &Segment, second: &Segment) -> Result<Sequenced, DmpError> {
    let mut tracks = Vec::with_capacity(2);
    let mut state = start;
    for seg in [first, second] {
        let basis = Basis::new(&seg.params)?;
        let mut f = vec![0.0; basis.steps()];
        basis.forcing_into(&seg.weights, &mut f)?;
        let mut tr = Track::with_steps(basis.steps());
        state = integrate(&seg.params, state, seg.goal, &f, &mut tr)?;
        tracks.push(tr);
    }
    let join = tracks[0].len();
    let mut track = tracks.remove(0);
    let second_track = tracks.remove(0);
    track.position.extend_from_slice(&second_track.position);
    track.velocity.extend_from_slice(&second_track.velocity);
    track.acceleration.extend_from_slice(&second_track.acceleration);
    Ok(Sequenced { track, join })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn critically_damped(order: Order) -> DmpParams {
        DmpParams { d: 12.0, order, steps: 1000, dt_s: 0.01, ..DmpParams::simulation() }
    }

    /// The rollout as the step functions define it: one call of each per sample.
    fn reference_integrate(p: &DmpParams, start: DmpState, goal: f64, forcing: &[f64]) -> (Track, DmpState) {
        let mut tr = Track::default();
        let mut s = start;
        for &f in forcing {
            let (vel, acc) = output_derivatives(p, &s, goal, f);
            tr.position.push(s.output(p.order));
            tr.velocity.push(vel);
            tr.acceleration.push(acc);
            s = euler_step(p, &s, goal, f);
        }
        (tr, s)
    }

    fn same_bits(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    proptest::proptest! {
        /// The fast loop (reciprocals for power-of-two τ, monomorphised per order) gives
        /// the step functions' samples and final state bit for bit, for τ that are and
        /// are not powers of two.
        #[test]
        fn integrate_is_the_step_functions_bit_for_bit(
            tau_index in 0usize..6,
            third in proptest::bool::ANY,
            k in 1.0f64..100.0,
            d in 0.0f64..20.0,
            goal in -2.0f64..2.0,
            v0 in -1.0f64..1.0,
            y0 in -1.0f64..1.0,
            forcing in proptest::collection::vec(-50.0f64..50.0, 2..200),
        ) {
            let tau_s = [1.0, 2.0, 0.5, 4.0, 1.3, 0.7][tau_index];
            let order = if third { Order::Third } else { Order::Second };
            let p = DmpParams { k, d, tau_s, order, steps: forcing.len(), ..DmpParams::simulation() };
            let start = DmpState { v: v0, y: y0, q: y0 * 0.5 };
            let (want, want_end) = reference_integrate(&p, start, goal, &forcing);
            let mut got = Track::default();
            let end = integrate(&p, start, goal, &forcing, &mut got).unwrap();
            proptest::prop_assert!(same_bits(&got.position, &want.position));
            proptest::prop_assert!(same_bits(&got.velocity, &want.velocity));
            proptest::prop_assert!(same_bits(&got.acceleration, &want.acceleration));
            proptest::prop_assert!(same_bits(&[end.v, end.y, end.q], &[want_end.v, want_end.y, want_end.q]));
        }

        /// The blocked, column-major forcing is each row's dot product (summed with
        /// `Iterator::sum`) bit for bit, for any T (whole blocks and a remainder) and with
        /// leading-kernel noise.
        #[test]
        fn blocked_forcing_is_the_row_dot_products_bit_for_bit(
            steps in 2usize..90,
            kernels in 1usize..25,
            seed in 0u64..1000,
            sigma_d in 0.001f64..0.05,
        ) {
            let p = DmpParams { steps, kernels, sigma_d, ..DmpParams::simulation() };
            let basis = Basis::new(&p).unwrap();
            let mut rng = crate::rng::seeded(seed);
            let w: Vec<f64> = (0..kernels).map(|_| crate::rng::normal(&mut rng, 30.0)).collect();
            let eps: Vec<f64> = (0..kernels).map(|_| crate::rng::normal(&mut rng, 5.0)).collect();
            let mut got = vec![0.0; steps];
            basis.forcing_into(&w, &mut got).unwrap();
            let want: Vec<f64> =
                (0..steps).map(|t| basis.activation(t).iter().zip(&w).map(|(a, b)| a * b).sum()).collect();
            proptest::prop_assert!(same_bits(&got, &want));
            basis.forcing_leading_noise_into(&w, &eps, &mut got).unwrap();
            let want: Vec<f64> = (0..steps)
                .map(|t| {
                    let row = basis.activation(t);
                    let lead = basis.leading()[t];
                    row.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() + row[lead] * eps[lead]
                })
                .collect();
            proptest::prop_assert!(same_bits(&got, &want));
        }
    }

    /// `run_dofs` (all DOFs interleaved, as the task evaluator runs them) gives each DOF
    /// what it gets alone, and alone is the forcing buffer plus `τ ξ` through `integrate`.
    #[test]
    fn interleaved_rollout_gives_each_dof_what_it_gets_alone() {
        for (order, tau_s) in [(Order::Second, 2.0), (Order::Third, 1.0), (Order::Second, 1.3)] {
            let p = DmpParams { order, tau_s, steps: 77, ..DmpParams::robot() };
            let basis = Basis::new(&p).unwrap();
            let mut rng = crate::rng::seeded(7);
            let w: Vec<Vec<f64>> =
                (0..3).map(|_| (0..p.kernels).map(|_| crate::rng::normal(&mut rng, 20.0)).collect()).collect();
            let eps: Vec<f64> = (0..p.kernels).map(|_| crate::rng::normal(&mut rng, 5.0)).collect();
            let xi: Vec<f64> = (0..p.steps).map(|_| crate::rng::normal(&mut rng, 1.0)).collect();
            let runs = [
                DofRun { start: DmpState::at_rest(0.1), goal: 0.4, weights: &w[0], noise: None, accel_noise: None },
                DofRun {
                    start: DmpState::at_rest(-0.2),
                    goal: 0.0,
                    weights: &w[1],
                    noise: Some(&eps),
                    accel_noise: None,
                },
                DofRun {
                    start: DmpState::at_rest(0.3),
                    goal: 2.0,
                    weights: &w[2],
                    noise: Some(&eps),
                    accel_noise: Some(&xi),
                },
            ];
            let mut together = Rollout::new(&basis, 3);
            let ends = together.run_dofs(&p, &basis, &runs).unwrap().to_vec();
            for (i, run) in runs.iter().enumerate() {
                let mut alone = Rollout::new(&basis, 3);
                let end = alone.run_dof(&p, &basis, i, *run).unwrap();
                assert_eq!(end, ends[i], "{order:?} τ {tau_s}: DOF {i}");
                assert_eq!(alone.tracks[i], together.tracks[i], "{order:?} τ {tau_s}: DOF {i}");
                // and alone is: forcing buffer, + τ ξ, integrate
                let mut f = vec![0.0; p.steps];
                match run.noise {
                    None => basis.forcing_into(run.weights, &mut f).unwrap(),
                    Some(e) => basis.forcing_leading_noise_into(run.weights, e, &mut f).unwrap(),
                }
                if let Some(xi) = run.accel_noise {
                    for (fi, x) in f.iter_mut().zip(xi) {
                        *fi += tau_s * x;
                    }
                }
                let (want, want_end) = reference_integrate(&p, run.start, run.goal, &f);
                assert_eq!(want_end, end);
                assert!(same_bits(&want.position, &alone.tracks[i].position));
            }
        }
    }

    #[test]
    fn phase_decays_as_euler_of_exponential() {
        let p = DmpParams::simulation();
        let b = Basis::new(&p).unwrap();
        let x = b.phase();
        assert_eq!(x[0], 1.0);
        // x_{t+1} = x_t (1 − α dt / τ) = x_t · 0.999
        assert!((x[1] - 0.999).abs() < 1e-15);
        assert!((x[2] - 0.999 * 0.999).abs() < 1e-15);
        // close to the analytic exp(−α t / τ) over the 1.19 s covered
        let t_end = (p.steps - 1) as f64 * p.dt_s;
        assert!((x[p.steps - 1] - (-p.alpha * t_end / p.tau_s).exp()).abs() < 1e-4);
        assert!(x.windows(2).all(|w| w[1] < w[0] && w[1] > 0.0));
    }

    #[test]
    fn centres_span_covered_phase_uniformly_in_time() {
        let p = DmpParams::simulation();
        let b = Basis::new(&p).unwrap();
        let c = b.centres();
        assert_eq!(c.len(), 15);
        assert_eq!(c[0], 1.0);
        let t_end = (p.steps - 1) as f64 * p.dt_s;
        assert!((c[14] - (-0.1 * t_end).exp()).abs() < 1e-12);
        // uniform in time: log-centres evenly spaced
        let d0 = c[0].ln() - c[1].ln();
        for w in c.windows(2) {
            assert!(((w[0].ln() - w[1].ln()) - d0).abs() < 1e-12);
        }
        // every kernel leads somewhere
        for l in 0..15 {
            assert!(b.leading().contains(&l), "kernel {l} never leads");
        }
    }

    #[test]
    fn activations_are_normalised_times_phase() {
        let b = Basis::new(&DmpParams::simulation()).unwrap();
        for t in [0, 37, 119] {
            let s: f64 = b.activation(t).iter().sum();
            assert!((s - b.phase()[t]).abs() < 1e-12);
        }
    }

    #[test]
    fn euler_step_matches_hand_computation() {
        // K = 36, D = 3, τ = 1, dt = 0.01, g = 1, f = 2, from y = 0, v = 0.5:
        // v̇ = 36·1 − 3·0.5 + 2 = 36.5 → v' = 0.5 + 0.365 = 0.865; y' = 0 + 0.01·0.5 = 0.005
        let p = DmpParams::simulation();
        let s = DmpState { v: 0.5, y: 0.0, q: 0.0 };
        let n = euler_step(&p, &s, 1.0, 2.0);
        assert!((n.v - 0.865).abs() < 1e-15);
        assert!((n.y - 0.005).abs() < 1e-15);
        // third order, H = 10: q' = q + dt H/τ (y − q) with y = 0.2, q = 0.1 → 0.11
        let p3 = DmpParams { order: Order::Third, ..p };
        let s3 = DmpState { v: 0.5, y: 0.2, q: 0.1 };
        let n3 = euler_step(&p3, &s3, 1.0, 2.0);
        assert!((n3.q - 0.11).abs() < 1e-15);
        assert!((n3.y - 0.205).abs() < 1e-15);
        // τ = 2 halves every derivative
        let p2 = DmpParams { tau_s: 2.0, ..DmpParams::simulation() };
        let n2 = euler_step(&p2, &s, 1.0, 2.0);
        assert!((n2.v - (0.5 + 0.01 * 36.5 / 2.0)).abs() < 1e-15);
        assert!((n2.y - 0.0025).abs() < 1e-15);
    }

    fn converges(order: Order) {
        let p = critically_damped(order);
        let basis = Basis::new(&p).unwrap();
        let mut f = vec![0.0; p.steps];
        // non-zero weights: the forcing decays with x, but here x stays near 1 with
        // α = 0.1, so use a fast phase to test convergence *with* a forcing term.
        let fast = DmpParams { alpha: 4.0, ..p.clone() };
        let fb = Basis::new(&fast).unwrap();
        fb.forcing_into(&[50.0; 15], &mut f).unwrap();
        let mut tr = Track::default();
        let end = integrate(&fast, DmpState::at_rest(0.0), 1.0, &f, &mut tr).unwrap();
        assert!((end.output(order) - 1.0).abs() < 1e-3, "{order:?} ended at {end:?}");
        assert!(end.v.abs() < 1e-2);
        // and with zero weights from any start
        basis.forcing_into(&[0.0; 15], &mut f).unwrap();
        let end = integrate(&p, DmpState::at_rest(-2.0), 0.5, &f, &mut tr).unwrap();
        assert!((end.output(order) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn second_order_converges_to_goal() {
        converges(Order::Second);
    }

    #[test]
    fn third_order_converges_to_goal() {
        converges(Order::Third);
    }

    #[test]
    fn third_order_system_matrix_has_negative_eigenvalues_when_critically_damped() {
        for (k, h, tau) in [(36.0, 10.0, 1.0), (100.0, 3.0, 2.0), (1.0, 50.0, 0.3)] {
            let p = DmpParams { k, d: 2.0 * f64::sqrt(k), filter_h: h, tau_s: tau, ..DmpParams::simulation() };
            let a = nalgebra::Matrix3::from_fn(|i, j| p.system_matrix()[i][j]);
            let eig = a.complex_eigenvalues();
            for e in eig.iter() {
                assert!(e.re < 0.0, "eigenvalue {e} for K={k}, H={h}, τ={tau}");
            }
            // eq. 6: −√K/τ (double) and −H/τ
            let mut re: Vec<f64> = eig.iter().map(|e| e.re).collect();
            re.sort_by(f64::total_cmp);
            let mut expected = vec![-k.sqrt() / tau, -k.sqrt() / tau, -h / tau];
            expected.sort_by(f64::total_cmp);
            for (r, x) in re.iter().zip(&expected) {
                assert!((r - x).abs() < 1e-4 * x.abs().max(1.0), "{re:?} vs {expected:?}");
            }
        }
    }

    fn jump_for(order: Order) -> Sequenced {
        let p = DmpParams { d: 12.0, order, steps: 50, ..DmpParams::simulation() };
        let first = Segment { params: p.clone(), goal: 1.0, weights: vec![0.0; 15] };
        let second = Segment { params: DmpParams { steps: 100, ..p }, goal: 0.0, weights: vec![0.0; 15] };
        sequence(DmpState::at_rest(0.0), &first, &second).unwrap()
    }

    #[test]
    fn sequencing_third_order_has_at_least_ten_times_smaller_acceleration_jump() {
        let s2 = jump_for(Order::Second);
        let s3 = jump_for(Order::Third);
        // both continuous in position and velocity
        for s in [&s2, &s3] {
            let j = s.join;
            assert!((s.track.position[j] - s.track.position[j - 1]).abs() < 0.05);
            assert!((s.track.velocity[j] - s.track.velocity[j - 1]).abs() < 0.5);
        }
        let (j2, j3) = (s2.acceleration_jump(), s3.acceleration_jump());
        assert!(j2 > 10.0 * j3, "2nd order jump {j2}, 3rd order jump {j3}");
        // the 2nd order jump is the goal change K Δg / τ² (plus one ordinary step)
        assert!((j2 - 36.0).abs() < 3.0, "{j2}");
        // the 3rd order join is no worse than an ordinary step of its own trajectory
        assert!(j3 <= 1.5 * s3.largest_ordinary_acceleration_change(), "{j3}");
    }

    #[test]
    fn from_output_reproduces_requested_derivatives() {
        let p = DmpParams { order: Order::Third, ..DmpParams::simulation() };
        let s = DmpState::from_output(&p, 0.3, -0.2, 1.5);
        let (v, a) = output_derivatives(&p, &s, 0.0, 0.0);
        assert!((s.q - 0.3).abs() < 1e-15 && (v + 0.2).abs() < 1e-12 && (a - 1.5).abs() < 1e-12);
    }

    #[test]
    fn bad_parameters_are_named() {
        let cases: Vec<(DmpParams, &str)> = vec![
            (DmpParams { k: f64::NAN, ..DmpParams::simulation() }, "k"),
            (DmpParams { tau_s: 0.0, ..DmpParams::simulation() }, "tau_s"),
            (DmpParams { d: -1.0, ..DmpParams::simulation() }, "d"),
            (DmpParams { steps: 0, ..DmpParams::simulation() }, "steps"),
            (DmpParams { kernels: 0, ..DmpParams::simulation() }, "kernels"),
            (DmpParams { dt_s: f64::INFINITY, ..DmpParams::simulation() }, "dt_s"),
            (DmpParams { sigma_d: -0.1, ..DmpParams::simulation() }, "sigma_d"),
            (DmpParams { order: Order::Third, filter_h: 0.0, ..DmpParams::simulation() }, "filter_h"),
            (DmpParams { dt_s: 20.0, ..DmpParams::simulation() }, "dt_s"),
        ];
        for (p, name) in cases {
            assert_eq!(Basis::new(&p).unwrap_err().name, name);
        }
    }

    #[test]
    fn rollout_rejects_wrong_lengths_and_non_finite() {
        let p = DmpParams::simulation();
        let set = DmpSet {
            params: p.clone(),
            dofs: vec![DofSpec { name: "y".into(), start: DmpState::at_rest(0.0), goal: 1.0, weights: vec![0.0; 3] }],
        };
        assert!(matches!(set.rollout(), Err(DmpError::Length { .. })));
        let set = DmpSet {
            params: p,
            dofs: vec![DofSpec {
                name: "y".into(),
                start: DmpState::at_rest(0.0),
                goal: f64::NAN,
                weights: vec![0.0; 15],
            }],
        };
        assert!(matches!(set.rollout(), Err(DmpError::NonFinite { .. })));
    }
}
