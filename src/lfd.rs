//! Learning a DMP from a sampled demonstration (Humanoids §II.A, RAS §3.3.4).
//!
//! 1. Differentiate the uniformly sampled positions numerically ([`derivatives`]:
//!    second-order central differences, one-sided at the ends, applied repeatedly).
//! 2. Build the target forcing term ([`target_forcing`]):
//!    * second order: `f* = τ² ÿ + D τ ẏ + K (y − g)`,
//!    * third order (eq. 7): `f* = τ³/H q⃛ + τ²(1 + D/H) q̈ + τ(K/H + D) q̇ + K(q − g)`.
//! 3. Fit the weights ([`fit_weights`]) so that `A ω ≈ f*`, with `A` the basis matrix
//!    (eq. 10): global least squares (eq. 8, solved by SVD), recursive least squares
//!    (eq. 11–12) or locally weighted regression (eq. 9, one independent fit per kernel).
//!
//! The goal is the last demonstrated position, the start state reproduces the first
//! sample's position, velocity and acceleration ([`DmpState::from_output`]).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dmp::{Basis, DmpError, DmpParams, DmpState, DofSpec, Order, Track, integrate};
use crate::error::ParamError;

/// Regression method for the weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum FitMethod {
    /// Global least squares (Humanoids eq. 8–10), solved with nalgebra's SVD.
    LeastSquares,
    /// Recursive least squares (eq. 11–12) starting from `P₀ = p0 · I`, `ω₀ = 0`.
    /// Large `p0` makes the result equal to batch least squares.
    Recursive {
        /// Initial inverse-covariance scale.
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
        /// Number of samples.
        got: usize,
        /// Minimum number.
        min: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} of the demonstration is not finite ({value})")]
    NonFinite {
        /// Index of the sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// Two series that must have equal lengths do not.
    #[error("{what}: lengths differ ({a} vs {b})")]
    Mismatched {
        /// Which series.
        what: &'static str,
        /// First length.
        a: usize,
        /// Second length.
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
    for i in 1..n - 1 {
        d[i] = (y[i + 1] - y[i - 1]) / (2.0 * dt);
    }
    d[0] = (-3.0 * y[0] + 4.0 * y[1] - y[2]) / (2.0 * dt);
    d[n - 1] = (3.0 * y[n - 1] - 4.0 * y[n - 2] + y[n - 3]) / (2.0 * dt);
    d
}

/// The target forcing term `f*` for every sample of the demonstration.
pub fn target_forcing(params: &DmpParams, pos: &[f64], goal: f64) -> Result<Vec<f64>, LfdError> {
    let (vel, acc, jerk) = derivatives(pos, params.dt_s)?;
    let (k, d, tau) = (params.k, params.d, params.tau_s);
    Ok(match params.order {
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
    })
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
        FitMethod::LeastSquares => {
            let a = DMatrix::from_row_slice(t_count, l_count, basis.activations());
            let b = DVector::from_column_slice(f_target);
            let svd = a.svd(true, true);
            let w = svd.solve(&b, 1e-12).map_err(LfdError::Solve)?;
            Ok(w.iter().copied().collect())
        }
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

/// One fitted degree of freedom with its reproduction error.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedDof {
    /// The primitive: start state, goal, weights.
    pub spec: DofSpec,
    /// RMS error between the demonstrated and the reproduced positions.
    pub rms_error: f64,
    /// The reproduced trajectory.
    pub reproduction: Track,
}

/// Fits one DOF to the uniformly sampled positions `pos` (spacing `params.dt_s`, and
/// `params.steps` must equal `pos.len()`), then rolls the result out to measure the
/// reproduction error.
pub fn fit_dof(params: &DmpParams, name: &str, pos: &[f64], method: FitMethod) -> Result<FittedDof, LfdError> {
    check_samples(pos)?;
    if params.steps != pos.len() {
        return Err(LfdError::Mismatched {
            what: "params.steps vs demonstration samples",
            a: params.steps,
            b: pos.len(),
        });
    }
    let basis = Basis::new(params)?;
    let goal = pos[pos.len() - 1];
    let f_target = target_forcing(params, pos, goal)?;
    let weights = fit_weights(&basis, &f_target, method)?;
    let (vel, acc, _) = derivatives(pos, params.dt_s)?;
    let start = DmpState::from_output(params, pos[0], vel[0], acc[0]);
    let mut forcing = vec![0.0; basis.steps()];
    basis.forcing_into(&weights, &mut forcing)?;
    let mut reproduction = Track::default();
    integrate(params, start, goal, &forcing, &mut reproduction)?;
    let rms_error = rms(&reproduction.position, pos);
    Ok(FittedDof { spec: DofSpec { name: name.to_string(), start, goal, weights }, rms_error, reproduction })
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
