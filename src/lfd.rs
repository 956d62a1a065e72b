//! Learning a DMP from a sampled demonstration (Humanoids §II.A, RAS §3.3.4).
//!
//! 1. Differentiate the uniformly sampled positions numerically ([`derivatives`]:
//!    second-order central differences, one-sided at the ends, applied repeatedly).
//! 2. Build the target forcing term ([`target_forcing`]):
//!    * second order: `f* = τ² ÿ + D τ ẏ + K (y − g)`,
//!    * third order (eq. 7): `f* = τ³/H q⃛ + τ²(1 + D/H) q̈ + τ(K/H + D) q̇ + K(q − g)`.
//! 3. Fit the weights ([`fit_weights`]) so that `A ω ≈ f*`, with `A` the basis matrix
//!    (eq. 10): global least squares (eq. 8; the `L × L` normal equations `AᵀA ω = Aᵀf*`
//!    by Cholesky, falling back to an SVD of `A` when `AᵀA` is ill-conditioned, see
//!    [`LeastSquares`]), recursive least squares (eq. 11–12) or locally weighted
//!    regression (eq. 9, one independent fit per kernel).
//!
//! [`fit_set`] fits several columns sampled together (one demonstration) on one basis
//! and one factorisation.
//!
//! The goal is the last demonstrated position, the start state reproduces the first
//! sample's position, velocity and acceleration ([`DmpState::from_output`]).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dmp::{Basis, DmpError, DmpParams, DmpState, DofRun, DofSpec, Order, Rollout, Track};
use crate::error::ParamError;

/// Regression method for the weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum FitMethod {
    /// Global least squares (Humanoids eq. 8–10): Cholesky of the normal equations, or
    /// nalgebra's SVD when they are ill-conditioned ([`LeastSquares`]).
    LeastSquares,
    /// Recursive least squares (eq. 11–12) starting from `P₀ = p0 · I`, `ω₀ = 0`.
    /// Large `p0` makes the result equal to batch least squares.
    Recursive {
        /// `P₀ = p0 · I`: the initial inverse-covariance scale, finite and > 0 (default 10⁸).
        p0: f64,
    },
    /// Locally weighted regression (eq. 9): `ω_j = Σ ψ_j x f* / Σ ψ_j x²`.
    LocallyWeighted,
}

impl FitMethod {
    /// RLS with the default `P₀ = 10⁸ I`.
    pub fn recursive() -> Self {
        FitMethod::Recursive { p0: 1e8 }
    }
}

/// Errors of learning from a demonstration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LfdError {
    /// Fewer samples than the differentiation and regression need.
    #[error("demonstration has {got} samples; at least {min} are needed")]
    TooShort {
        /// Samples given (when resampling: the fewer of the input's and the requested count).
        got: usize,
        /// The minimum, [`MIN_SAMPLES`] (5).
        min: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} of the demonstration is not finite ({value})")]
    NonFinite {
        /// Index of the sample.
        index: usize,
        /// The offending value (NaN or ±∞) of the positions or the target forcing.
        value: f64,
    },
    /// Two series that must have equal lengths do not.
    #[error("{what}: lengths differ ({a} vs {b})")]
    Mismatched {
        /// The two series, e.g. `"time vs values"` or `"params.steps vs demonstration samples"`.
        what: &'static str,
        /// Length of the first series named in `what`.
        a: usize,
        /// Length of the second series named in `what`.
        b: usize,
    },
    /// A parameter is invalid.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Rolling the fitted primitive out failed.
    #[error(transparent)]
    Dmp(#[from] DmpError),
    /// The regression could not be solved (degenerate basis).
    #[error("regression failed: {0}")]
    Solve(&'static str),
}

/// Minimum number of samples of a demonstration (enough for third derivatives).
pub const MIN_SAMPLES: usize = 5;

/// Velocity, acceleration and jerk of a sampled series.
pub type Derivatives = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Velocity, acceleration and jerk of uniformly sampled `pos` with spacing `dt_s`.
pub fn derivatives(pos: &[f64], dt_s: f64) -> Result<Derivatives, LfdError> {
    crate::error::positive("dt_s", dt_s)?;
    check_samples(pos)?;
    let vel = gradient(pos, dt_s);
    let acc = gradient(&vel, dt_s);
    let jerk = gradient(&acc, dt_s);
    Ok((vel, acc, jerk))
}

fn check_samples(pos: &[f64]) -> Result<(), LfdError> {
    if pos.len() < MIN_SAMPLES {
        return Err(LfdError::TooShort { got: pos.len(), min: MIN_SAMPLES });
    }
    if let Some((index, &value)) = pos.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(LfdError::NonFinite { index, value });
    }
    Ok(())
}

/// Second-order accurate finite differences (central inside, one-sided at both ends).
fn gradient(y: &[f64], dt: f64) -> Vec<f64> {
    let n = y.len();
    let mut d = vec![0.0; n];
    let two_dt = 2.0 * dt;
    for (di, (next, prev)) in d[1..n - 1].iter_mut().zip(y[2..].iter().zip(&y[..n - 2])) {
        *di = (next - prev) / two_dt;
    }
    d[0] = (-3.0 * y[0] + 4.0 * y[1] - y[2]) / two_dt;
    d[n - 1] = (3.0 * y[n - 1] - 4.0 * y[n - 2] + y[n - 3]) / two_dt;
    d
}

/// The target forcing term `f*` for every sample of the demonstration.
pub fn target_forcing(params: &DmpParams, pos: &[f64], goal: f64) -> Result<Vec<f64>, LfdError> {
    let derivs = derivatives(pos, params.dt_s)?;
    Ok(target_forcing_from(params, pos, &derivs, goal))
}

/// [`target_forcing`] from derivatives already computed.
fn target_forcing_from(params: &DmpParams, pos: &[f64], (vel, acc, jerk): &Derivatives, goal: f64) -> Vec<f64> {
    let (k, d, tau) = (params.k, params.d, params.tau_s);
    match params.order {
        Order::Second => (0..pos.len()).map(|i| tau * tau * acc[i] + d * tau * vel[i] + k * (pos[i] - goal)).collect(),
        Order::Third => {
            let h = params.filter_h;
            (0..pos.len())
                .map(|i| {
                    tau.powi(3) / h * jerk[i]
                        + tau * tau * (1.0 + d / h) * acc[i]
                        + tau * (k / h + d) * vel[i]
                        + k * (pos[i] - goal)
                })
                .collect()
        }
    }
}

/// Fits weights to `f_target` (length `T`) on `basis` with `method`.
pub fn fit_weights(basis: &Basis, f_target: &[f64], method: FitMethod) -> Result<Vec<f64>, LfdError> {
    let (t_count, l_count) = (basis.steps(), basis.kernels());
    if f_target.len() != t_count {
        return Err(LfdError::Mismatched { what: "target forcing vs basis samples", a: f_target.len(), b: t_count });
    }
    if let Some((index, &value)) = f_target.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(LfdError::NonFinite { index, value });
    }
    match method {
        FitMethod::LeastSquares => LeastSquares::new(basis)?.solve(basis, f_target),
        FitMethod::Recursive { p0 } => {
            crate::error::positive("p0", p0)?;
            let mut p = DMatrix::<f64>::identity(l_count, l_count) * p0;
            let mut w = DVector::<f64>::zeros(l_count);
            let mut pa = DVector::<f64>::zeros(l_count);
            for (t, &ft) in f_target.iter().enumerate() {
                let a = DVector::from_column_slice(basis.activation(t));
                p.mul_to(&a, &mut pa);
                let denom = 1.0 + a.dot(&pa);
                // eq. 11: P_i = P_{i−1} − P a aᵀ P / (1 + aᵀ P a)   (P symmetric)
                p.ger(-1.0 / denom, &pa, &pa, 1.0);
                // eq. 12: w_i = w_{i−1} + (f* − aᵀ w) P_i a
                let err = ft - a.dot(&w);
                let gain = &p * &a;
                w.axpy(err, &gain, 1.0);
            }
            if w.iter().any(|v| !v.is_finite()) {
                return Err(LfdError::Solve("recursive least squares diverged"));
            }
            Ok(w.iter().copied().collect())
        }
        FitMethod::LocallyWeighted => {
            // eq. 9 with the raw Gaussians ψ_j as weights of the local model f ≈ ω_j x.
            let x = basis.phase();
            let mut w = vec![0.0; l_count];
            for (j, wj) in w.iter_mut().enumerate() {
                let (mut num, mut den) = (0.0, 0.0);
                for (t, &ft) in f_target.iter().enumerate() {
                    let psi = basis.kernel(t, j);
                    num += psi * x[t] * ft;
                    den += psi * x[t] * x[t];
                }
                if den <= 0.0 || !den.is_finite() {
                    return Err(LfdError::Solve("a kernel has no support in the demonstration"));
                }
                *wj = num / den;
            }
            Ok(w)
        }
    }
}

/// How a least-squares fit was solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LsSolver {
    /// Cholesky factorisation of the `L × L` normal equations `AᵀA ω = Aᵀf*`.
    Cholesky,
    /// Singular value decomposition of the `T × L` basis matrix (minimum-norm solution,
    /// singular values below `1e-12` treated as zero).
    Svd,
}

/// Largest estimated condition number of `AᵀA` solved by Cholesky. The normal equations
/// square the condition of `A`, so their relative error is about `cond(AᵀA) · 2⁻⁵²`:
/// at most ≈ 1e-8 here. Worse-conditioned bases (kernels with little support in the
/// demonstration) go to the SVD.
pub const CHOLESKY_CONDITION_LIMIT: f64 = 1e8;

/// Global least squares on one basis, factorised once and reused for every column.
///
/// Forming `AᵀA` costs `T·L²/2` and its Cholesky `L³/3`, against `≈ 4 T L²` and more
/// for the SVD of `A`: for a 1001-sample demonstration with 20 kernels the whole 3-DOF
/// fit drops from 2.3 ms to the figure in the README. The condition of `AᵀA` is
/// estimated by power iteration (largest eigenvalue) and inverse iteration through the
/// factor (smallest); above [`CHOLESKY_CONDITION_LIMIT`], or when the factorisation
/// fails, the SVD of `A` is used instead, so an ill-conditioned basis still gets the
/// minimum-norm solution it got before.
#[derive(Debug, Clone)]
pub struct LeastSquares {
    factor: Factor,
    /// Estimated condition number of `AᵀA` (`∞` when it is singular).
    pub condition: f64,
}

#[derive(Debug, Clone)]
enum Factor {
    Cholesky {
        chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
        /// Each kernel's samples above [`SUPPORT_FLOOR`].
        support: Vec<(usize, usize)>,
    },
    Svd(Box<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>>),
}

impl LeastSquares {
    /// Factorises the normal equations of `basis` (or, if they are ill-conditioned,
    /// decomposes the basis matrix itself).
    pub fn new(basis: &Basis) -> Result<Self, LfdError> {
        let (t_count, l_count) = (basis.steps(), basis.kernels());
        // column-major T × L: kernel l's activations over time are contiguous
        let cols = basis.activations_by_kernel();
        let support = supports(cols, t_count);
        let gram = gram_matrix(cols, t_count, &support);
        let largest = largest_eigenvalue(&gram);
        if let Some(chol) = nalgebra::Cholesky::new(gram) {
            let smallest = smallest_eigenvalue(&chol);
            let condition = if smallest > 0.0 { largest / smallest } else { f64::INFINITY };
            if condition.is_finite() && condition <= CHOLESKY_CONDITION_LIMIT {
                return Ok(Self { factor: Factor::Cholesky { chol, support }, condition });
            }
            let a = DMatrix::from_column_slice(t_count, l_count, cols);
            return Ok(Self { factor: Factor::Svd(Box::new(a.svd(true, true))), condition });
        }
        let a = DMatrix::from_column_slice(t_count, l_count, cols);
        Ok(Self { factor: Factor::Svd(Box::new(a.svd(true, true))), condition: f64::INFINITY })
    }

    /// Which solver the basis got.
    pub fn solver(&self) -> LsSolver {
        match self.factor {
            Factor::Cholesky { .. } => LsSolver::Cholesky,
            Factor::Svd(_) => LsSolver::Svd,
        }
    }

    /// The least-squares weights for `f_target` (length `T`, checked by the caller).
    pub fn solve(&self, basis: &Basis, f_target: &[f64]) -> Result<Vec<f64>, LfdError> {
        let t_count = basis.steps();
        let cols = basis.activations_by_kernel();
        let w = match &self.factor {
            Factor::Cholesky { chol, support } => {
                let mut rhs = DVector::zeros(basis.kernels());
                project(cols, t_count, support, f_target, rhs.as_mut_slice());
                chol.solve_mut(&mut rhs);
                rhs
            }
            Factor::Svd(svd) => svd.solve(&DVector::from_column_slice(f_target), 1e-12).map_err(LfdError::Solve)?,
        };
        if w.iter().any(|v| !v.is_finite()) {
            return Err(LfdError::Solve("least squares gave non-finite weights"));
        }
        Ok(w.iter().copied().collect())
    }
}

/// Activations below `ε²` (≈ 4.9e-32) are left out of the normal equations. Activations
/// are at most 1, so this changes no entry of `AᵀA` or `Aᵀf*` by more than `T ε²` times
/// the largest `|f*|` — for a 1001-sample demonstration ≈ 5e-29 relative, far below the
/// rounding of the entries themselves — and it skips the long tails of the Gaussians
/// (most of the products of a wide basis).
pub const SUPPORT_FLOOR: f64 = f64::EPSILON * f64::EPSILON;

/// Per kernel, the samples `[lo, hi)` from the first to the last activation above
/// [`SUPPORT_FLOOR`] (an interval: a kernel's activation rises and falls once).
fn supports(cols: &[f64], t_count: usize) -> Vec<(usize, usize)> {
    cols.chunks_exact(t_count)
        .map(|c| {
            let lo = c.iter().position(|&a| a > SUPPORT_FLOOR).unwrap_or(0);
            let hi = c.iter().rposition(|&a| a > SUPPORT_FLOOR).map_or(lo, |i| i + 1);
            (lo, hi)
        })
        .collect()
}

/// `AᵀA` from the column-major `T × L` matrix `cols` over the kernels' supports (lower
/// triangle, mirrored).
fn gram_matrix(cols: &[f64], t_count: usize, support: &[(usize, usize)]) -> DMatrix<f64> {
    let l_count = support.len();
    let mut lower = vec![0.0; l_count * l_count];
    gram_lower(cols, t_count, support, &mut lower);
    DMatrix::from_fn(l_count, l_count, |i, j| if j <= i { lower[i * l_count + j] } else { lower[j * l_count + i] })
}

/// The lower triangle of `AᵀA` (row-major into `out`). Compiled for several instruction
/// sets and chosen at run time; every version computes the same sums in the same order
/// (the lanes of [`dot_wide`] are explicit), so the result does not depend on the CPU.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn gram_lower(cols: &[f64], t_count: usize, support: &[(usize, usize)], out: &mut [f64]) {
    let l_count = support.len();
    for i in 0..l_count {
        for j in 0..=i {
            let (lo, hi) = (support[i].0.max(support[j].0), support[i].1.min(support[j].1));
            out[i * l_count + j] = if lo < hi {
                dot_wide(&cols[i * t_count + lo..i * t_count + hi], &cols[j * t_count + lo..j * t_count + hi])
            } else {
                0.0
            };
        }
    }
}

/// `out[l] = Σ_t a_{t,l} f_t` over each kernel's support (see [`gram_lower`] on the
/// versions).
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn project(cols: &[f64], t_count: usize, support: &[(usize, usize)], f: &[f64], out: &mut [f64]) {
    for (l, (o, &(lo, hi))) in out.iter_mut().zip(support).enumerate() {
        *o = dot_wide(&cols[l * t_count + lo..l * t_count + hi], &f[lo..hi]);
    }
}

/// Dot product with sixteen running sums in fixed lanes (vectorisable at any width, the
/// same result at every width), then a fixed reduction order.
#[inline(always)]
fn dot_wide(a: &[f64], b: &[f64]) -> f64 {
    const LANES: usize = 16;
    let mut acc = [0.0f64; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..LANES {
            acc[k] += x[k] * y[k];
        }
    }
    let mut width = LANES;
    while width > 1 {
        width /= 2;
        for k in 0..width {
            acc[k] += acc[k + width];
        }
    }
    acc[0] + tail
}

/// Iterations of the power and inverse iterations of the condition estimate.
const EIGEN_ITERATIONS: usize = 8;

/// Largest eigenvalue of a symmetric positive semi-definite matrix by power iteration.
fn largest_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let mut x = DVector::<f64>::from_element(m.nrows(), 1.0 / (m.nrows() as f64).sqrt());
    let mut y = DVector::<f64>::zeros(m.nrows());
    let mut lambda = 0.0;
    for _ in 0..EIGEN_ITERATIONS {
        m.mul_to(&x, &mut y);
        lambda = y.norm(); // ‖M x‖ with ‖x‖ = 1
        if lambda == 0.0 || !lambda.is_finite() {
            return lambda;
        }
        x.copy_from(&y);
        x /= lambda;
    }
    lambda
}

/// Smallest eigenvalue of `L Lᵀ` by inverse iteration through the factor.
fn smallest_eigenvalue(chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>) -> f64 {
    let n = chol.l_dirty().nrows();
    // a start vector with every eigen-component (alternating signs, growing entries)
    let mut x = DVector::<f64>::from_fn(n, |i, _| if i % 2 == 0 { 1.0 + i as f64 } else { -1.0 - i as f64 });
    x /= x.norm();
    let mut mu = f64::INFINITY;
    for _ in 0..EIGEN_ITERATIONS {
        chol.solve_mut(&mut x);
        mu = x.norm(); // ‖(AᵀA)⁻¹ x‖ with ‖x‖ = 1 → 1/λ_min
        if mu == 0.0 || !mu.is_finite() {
            return 0.0;
        }
        x /= mu;
    }
    1.0 / mu
}

/// One fitted degree of freedom with its reproduction error.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedDof {
    /// The primitive: start state, goal, weights.
    pub spec: DofSpec,
    /// RMS error between the demonstrated and the reproduced positions.
    pub rms_error: f64,
    /// The fitted DMP rolled out noise-free from the demonstration's first state towards its last
    /// position (the goal); `rms_error` compares its positions with the demonstration's.
    pub reproduction: Track,
}

/// Fits one DOF to the uniformly sampled positions `pos` (spacing `params.dt_s`, and
/// `params.steps` must equal `pos.len()`), then rolls the result out to measure the
/// reproduction error.
pub fn fit_dof(params: &DmpParams, name: &str, pos: &[f64], method: FitMethod) -> Result<FittedDof, LfdError> {
    let mut set = fit_set(params, &[(name, pos)], method)?;
    set.dofs.pop().ok_or(LfdError::Solve("no column was fitted"))
}

/// Several degrees of freedom fitted on one basis.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedSet {
    /// One per column, in order.
    pub dofs: Vec<FittedDof>,
    /// For [`FitMethod::LeastSquares`]: the solver used and the estimated condition
    /// number of `AᵀA`.
    pub least_squares: Option<(LsSolver, f64)>,
}

/// Fits one DMP per column (each `params.steps` samples with spacing `params.dt_s`): one
/// basis, and for least squares one factorisation, serve every column.
pub fn fit_set(params: &DmpParams, columns: &[(&str, &[f64])], method: FitMethod) -> Result<FittedSet, LfdError> {
    for (_, pos) in columns {
        check_samples(pos)?;
        if params.steps != pos.len() {
            return Err(LfdError::Mismatched {
                what: "params.steps vs demonstration samples",
                a: params.steps,
                b: pos.len(),
            });
        }
    }
    let basis = Basis::new(params)?;
    let ls = match method {
        FitMethod::LeastSquares => Some(LeastSquares::new(&basis)?),
        _ => None,
    };
    let mut fitted = Vec::with_capacity(columns.len());
    for (name, pos) in columns {
        let goal = pos[pos.len() - 1];
        let derivs = derivatives(pos, params.dt_s)?;
        let f_target = target_forcing_from(params, pos, &derivs, goal);
        let weights = match &ls {
            Some(ls) => ls.solve(&basis, &f_target)?,
            None => fit_weights(&basis, &f_target, method)?,
        };
        let start = DmpState::from_output(params, pos[0], derivs.0[0], derivs.1[0]);
        fitted.push(DofSpec { name: name.to_string(), start, goal, weights });
    }
    // the reproductions, all columns in one interleaved rollout
    let mut rollout = Rollout::new(&basis, fitted.len());
    let runs: Vec<DofRun<'_>> = fitted
        .iter()
        .map(|spec| DofRun {
            start: spec.start,
            goal: spec.goal,
            weights: &spec.weights,
            noise: None,
            accel_noise: None,
        })
        .collect();
    rollout.run_dofs(params, &basis, &runs)?;
    let dofs = fitted
        .into_iter()
        .zip(rollout.tracks)
        .zip(columns)
        .map(|((spec, reproduction), (_, pos))| FittedDof {
            rms_error: rms(&reproduction.position, pos),
            spec,
            reproduction,
        })
        .collect();
    Ok(FittedSet { dofs, least_squares: ls.map(|ls| (ls.solver(), ls.condition)) })
}

/// Root-mean-square difference of two equally long series.
pub fn rms(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / n as f64).sqrt()
}

/// Resamples `(t, values)` (strictly increasing `t`) onto `n` uniform samples over the
/// same interval by linear interpolation. Returns the new spacing.
///
/// Used so that a demonstration recorded with jittery timestamps can be fitted; the
/// caller reports that it happened.
pub fn resample_uniform(t: &[f64], values: &[f64], n: usize) -> Result<(f64, Vec<f64>), LfdError> {
    if t.len() != values.len() {
        return Err(LfdError::Mismatched { what: "time vs values", a: t.len(), b: values.len() });
    }
    if t.len() < MIN_SAMPLES || n < MIN_SAMPLES {
        return Err(LfdError::TooShort { got: t.len().min(n), min: MIN_SAMPLES });
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let dt = (t1 - t0) / (n - 1) as f64;
    crate::error::positive("dt_s", dt)?;
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for i in 0..n {
        let ti = if i == n - 1 { t1 } else { t0 + i as f64 * dt };
        while seg + 2 < t.len() && t[seg + 1] < ti {
            seg += 1;
        }
        let (ta, tb) = (t[seg], t[seg + 1]);
        let u = ((ti - ta) / (tb - ta)).clamp(0.0, 1.0);
        out.push(values[seg] + u * (values[seg + 1] - values[seg]));
    }
    Ok((dt, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth demonstration: minimum-jerk move plus a bump, like an approach.
    fn demo(n: usize, dt: f64) -> Vec<f64> {
        let t_end = (n - 1) as f64 * dt;
        (0..n)
            .map(|i| {
                let s = i as f64 * dt / t_end;
                let mj = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
                0.2 + 0.3 * mj + 0.05 * (std::f64::consts::PI * s).sin().powi(2)
            })
            .collect()
    }

    #[test]
    fn derivatives_of_polynomial_are_exact_enough() {
        let dt = 0.01;
        let pos: Vec<f64> = (0..50).map(|i| (i as f64 * dt).powi(2)).collect();
        let (v, a, j) = derivatives(&pos, dt).unwrap();
        for i in 0..50 {
            assert!((v[i] - 2.0 * i as f64 * dt).abs() < 1e-9, "v[{i}] = {}", v[i]);
            assert!((a[i] - 2.0).abs() < 1e-6);
            assert!(j[i].abs() < 1e-3);
        }
    }

    #[test]
    fn target_forcing_of_second_order_matches_hand_computation() {
        // y = t², so ẏ = 2t, ÿ = 2; g = 0; K = 36, D = 3, τ = 1:
        // f*(t) = 2 + 3·2t + 36 t²; at t = 0.1: 2 + 0.6 + 0.36 = 2.96
        let p = DmpParams { steps: 30, ..DmpParams::simulation() };
        let pos: Vec<f64> = (0..30).map(|i| (i as f64 * 0.01).powi(2)).collect();
        let f = target_forcing(&p, &pos, 0.0).unwrap();
        assert!((f[10] - 2.96).abs() < 1e-6, "{}", f[10]);
    }

    #[test]
    fn target_forcing_of_third_order_is_eq_7() {
        // q = t³: q̇ = 3t², q̈ = 6t, q⃛ = 6; τ = 1, H = 10, K = 36, D = 3, g = 0, t = 0.2
        // f* = 6/10 + (1 + 0.3)·1.2 + (3.6 + 3)·0.12 + 36·0.008 = 0.6 + 1.56 + 0.792 + 0.288
        let p = DmpParams { steps: 40, order: Order::Third, ..DmpParams::simulation() };
        let pos: Vec<f64> = (0..40).map(|i| (i as f64 * 0.01).powi(3)).collect();
        let f = target_forcing(&p, &pos, 0.0).unwrap();
        // central differences of t³ carry an O(dt²) = 1e-4 error in q̇ (× 6.6 in f*)
        assert!((f[20] - 3.24).abs() < 1e-3, "{}", f[20]);
    }

    #[test]
    fn regression_reproduces_demonstration() {
        for order in [Order::Second, Order::Third] {
            let p = DmpParams { steps: 120, sigma_d: 0.004, order, ..DmpParams::simulation() };
            let pos = demo(120, 0.01);
            let fit = fit_dof(&p, "y", &pos, FitMethod::LeastSquares).unwrap();
            // amplitude is 0.3; a faithful reproduction is within 1 % of it
            assert!(fit.rms_error < 3e-3, "{order:?}: rms {}", fit.rms_error);
            assert_eq!(fit.spec.goal, pos[119]);
        }
    }

    /// fit-demo's basis for `n` samples over 2 s with `kernels` kernels.
    fn wide_basis_params(n: usize, kernels: usize, order: Order) -> DmpParams {
        let x_end = (-0.1f64 * 2.0).exp();
        DmpParams {
            kernels,
            steps: n,
            dt_s: 2.0 / (n - 1) as f64,
            sigma_d: 0.6 * (1.0 - x_end) / (kernels - 1) as f64,
            order,
            ..DmpParams::simulation()
        }
    }

    /// The previous solver: nalgebra's SVD of the whole `T × L` basis matrix.
    fn svd_weights(basis: &Basis, f: &[f64]) -> Vec<f64> {
        let a = DMatrix::from_row_slice(basis.steps(), basis.kernels(), basis.activations());
        a.svd(true, true).solve(&DVector::from_column_slice(f), 1e-12).unwrap().iter().copied().collect()
    }

    fn reproduction_rms(p: &DmpParams, basis: &Basis, pos: &[f64], w: &[f64]) -> f64 {
        let (vel, acc, _) = derivatives(pos, p.dt_s).unwrap();
        let start = DmpState::from_output(p, pos[0], vel[0], acc[0]);
        let mut f = vec![0.0; basis.steps()];
        basis.forcing_into(w, &mut f).unwrap();
        let mut tr = Track::default();
        crate::dmp::integrate(p, start, pos[pos.len() - 1], &f, &mut tr).unwrap();
        rms(&tr.position, pos)
    }

    /// The normal equations by Cholesky give the SVD's weights (to the
    /// precision their conditioning allows) and a reproduction at least as good, on the
    /// benchmark's workload (1001 samples, 20 kernels) and on narrower bases.
    #[test]
    fn cholesky_least_squares_matches_the_svd_at_equal_or_better_rms() {
        let cases = [
            (wide_basis_params(1001, 20, Order::Second), demo(1001, 0.002)),
            (wide_basis_params(1001, 20, Order::Third), demo(1001, 0.002)),
            (wide_basis_params(241, 15, Order::Third), demo(241, 2.0 / 240.0)),
            (DmpParams { steps: 120, sigma_d: 0.004, ..DmpParams::simulation() }, demo(120, 0.01)),
        ];
        for (p, pos) in cases {
            let basis = Basis::new(&p).unwrap();
            let ls = LeastSquares::new(&basis).unwrap();
            assert_eq!(
                ls.solver(),
                LsSolver::Cholesky,
                "{} kernels, T {}: condition {:e}",
                p.kernels,
                p.steps,
                ls.condition
            );
            let f = target_forcing(&p, &pos, pos[pos.len() - 1]).unwrap();
            let chol = ls.solve(&basis, &f).unwrap();
            let svd = svd_weights(&basis, &f);
            let norm = svd.iter().map(|w| w * w).sum::<f64>().sqrt();
            let diff = chol.iter().zip(&svd).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert!(diff <= 1e-7 * norm, "T {}: |chol − svd| = {diff:e}, |svd| = {norm:e}", p.steps);
            let (rms_chol, rms_svd) =
                (reproduction_rms(&p, &basis, &pos, &chol), reproduction_rms(&p, &basis, &pos, &svd));
            assert!(rms_chol <= rms_svd * (1.0 + 1e-9) + 1e-15, "T {}: rms {rms_chol:e} vs SVD {rms_svd:e}", p.steps);
            // and fit_set reports what the solver computed
            let set = fit_set(&p, &[("y", &pos)], FitMethod::LeastSquares).unwrap();
            assert_eq!(set.dofs[0].spec.weights, chol);
            assert_eq!(set.least_squares.map(|(s, _)| s), Some(LsSolver::Cholesky));
        }
    }

    /// Kernels far wider than the phase covered have nearly equal columns, and kernels
    /// with no sample near them have none: either way `AᵀA` is (nearly) singular, the fit
    /// falls back to the SVD and gets exactly its minimum-norm weights.
    #[test]
    fn an_ill_conditioned_basis_falls_back_to_the_svd() {
        let pos = demo(120, 0.01);
        for (kernels, sigma_d, steps) in [(15, 0.5, 120), (8, 0.05, 120), (200, 0.00005, 120)] {
            let p = DmpParams { steps, kernels, sigma_d, ..DmpParams::simulation() };
            let basis = Basis::new(&p).unwrap();
            let ls = LeastSquares::new(&basis).unwrap();
            assert_eq!(ls.solver(), LsSolver::Svd, "L {kernels}, σ {sigma_d}: condition {:e}", ls.condition);
            assert!(ls.condition > CHOLESKY_CONDITION_LIMIT);
            let f = target_forcing(&p, &pos, pos[119]).unwrap();
            assert_eq!(ls.solve(&basis, &f).unwrap(), svd_weights(&basis, &f));
        }
    }

    /// The condition estimate (power and inverse iteration) is within a factor 2 of the
    /// true condition of `AᵀA` and never above it by more than rounding.
    #[test]
    fn the_condition_estimate_is_close_to_the_true_condition() {
        for (n, kernels) in [(1001, 20), (241, 15), (300, 10), (120, 30)] {
            let p = wide_basis_params(n, kernels, Order::Second);
            let basis = Basis::new(&p).unwrap();
            let a = DMatrix::from_row_slice(basis.steps(), basis.kernels(), basis.activations());
            let eig = nalgebra::SymmetricEigen::new(a.transpose() * &a).eigenvalues;
            let truth = eig.max() / eig.min();
            let est = LeastSquares::new(&basis).unwrap().condition;
            assert!(est <= truth * 1.001 && est >= truth / 2.0, "T {n}, L {kernels}: estimate {est:e}, true {truth:e}");
        }
    }

    #[test]
    fn rls_equals_batch_least_squares() {
        for order in [Order::Second, Order::Third] {
            let p = DmpParams { steps: 120, order, ..DmpParams::simulation() };
            let basis = Basis::new(&p).unwrap();
            let pos = demo(120, 0.01);
            let f = target_forcing(&p, &pos, pos[119]).unwrap();
            let ls = fit_weights(&basis, &f, FitMethod::LeastSquares).unwrap();
            let rls = fit_weights(&basis, &f, FitMethod::recursive()).unwrap();
            let norm = ls.iter().map(|w| w * w).sum::<f64>().sqrt();
            let diff = ls.iter().zip(&rls).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert!(diff <= 1e-6 * norm, "{order:?}: |ls − rls| = {diff}, |ls| = {norm}");
        }
    }

    /// Humanoids §II.A: global regression needs fewer kernels than locally weighted
    /// regression for the same precision (kernels that overlap, as is usual).
    #[test]
    fn global_regression_needs_fewer_kernels_than_lwr() {
        let pos = demo(120, 0.01);
        let needed = |method: FitMethod| -> usize {
            for l in 2..=40 {
                let span = 1.0 - (-0.1f64 * 1.19).exp();
                let p = DmpParams { kernels: l, sigma_d: span / (l - 1) as f64, ..DmpParams::simulation() };
                let fit = fit_dof(&p, "y", &pos, method).unwrap();
                if fit.rms_error < 2e-3 {
                    return l;
                }
            }
            usize::MAX
        };
        let (ls, lwr) = (needed(FitMethod::LeastSquares), needed(FitMethod::LocallyWeighted));
        assert!(ls < lwr, "least squares needed {ls} kernels, LWR {lwr}");
    }

    #[test]
    fn bad_demonstrations_are_typed_errors() {
        let p = DmpParams { steps: 3, ..DmpParams::simulation() };
        assert!(matches!(fit_dof(&p, "y", &[0.0, 1.0, 2.0], FitMethod::LeastSquares), Err(LfdError::TooShort { .. })));
        let p = DmpParams { steps: 0, ..DmpParams::simulation() };
        assert!(matches!(fit_dof(&p, "y", &[], FitMethod::LeastSquares), Err(LfdError::TooShort { .. })));
        let p = DmpParams { steps: 10, ..DmpParams::simulation() };
        let mut pos = vec![0.0; 10];
        pos[4] = f64::NAN;
        assert!(matches!(fit_dof(&p, "y", &pos, FitMethod::LeastSquares), Err(LfdError::NonFinite { index: 4, .. })));
        assert!(matches!(fit_dof(&p, "y", &[0.0; 12], FitMethod::LeastSquares), Err(LfdError::Mismatched { .. })));
        assert!(matches!(
            fit_dof(&p, "y", &[0.0; 10], FitMethod::Recursive { p0: -1.0 }),
            Err(LfdError::Param(ParamError { name: "p0", .. }))
        ));
    }

    #[test]
    fn resampling_uniform_input_is_identity() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.5).collect();
        let v: Vec<f64> = t.iter().map(|x| x * x).collect();
        let (dt, r) = resample_uniform(&t, &v, 20).unwrap();
        assert!((dt - 0.5).abs() < 1e-12);
        for (a, b) in r.iter().zip(&v) {
            assert!((a - b).abs() < 1e-9);
        }
    }
}
