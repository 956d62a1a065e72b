//! Humanoids 2009 §III as the paper runs it: goal learning for a two-phase pouring action
//! — an approach DMP to the learned goal, sequenced without a stop into the fixed,
//! demonstrated pour ([`crate::two_phase`]).
//!
//! * HOAP-3: the learner explores `(x, y)`; the height follows the plane of eq. 13,
//!   `z = 0.5 ((x − 0.1) + (−0.14 − y)) + 0.01`; σ_V = 0.5 cm, N = 2000.
//! * PA-10: the learner explores `(y, z)` at a fixed `x`; σ_V = 2.1 cm, N = 2000.
//!
//! Both run 10 exploratory paths ("trials") of 8 pouring attempts with the paper's
//! improvements (§III.D, all in [`Vfa`]): the next path restarts from the best goal of the
//! previous one, the step shortens path by path, the smoothing `c` falls by 0.1 per path.
//! The reward is the fraction of the fill that lands in the glass.
//!
//! The pouring model is planar in `(y, z)` (the stream leaves sideways, towards −y); the
//! wrist's forward offset `x − x_glass` enters as the offset of the stream's plane from the
//! glass axis, taken at the first sample at which liquid flows (`φ > π/2`). By then the
//! approach's x has settled (the pour does not move x).

use thiserror::Error;

use crate::dmp::{DmpParams, DmpState, Order};
use crate::error::ParamError;
use crate::learn::vfa::{GoalDim, Vfa, VfaConfig};
use crate::lfd::FitMethod;
use crate::pouring::{PourError, PourGeometry, PourTrace, simulate_into};
use crate::task::Range;
use crate::two_phase::{PourMovement, TwoPhase, TwoPhaseError, TwoPhaseTrial, TwoPhaseWork};

/// Errors of the hoap3 experiment.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Hoap3Error {
    /// The two-phase trial could not be built or run.
    #[error(transparent)]
    TwoPhase(#[from] TwoPhaseError),
    /// The pouring model refused the trajectory.
    #[error(transparent)]
    Pour(#[from] PourError),
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The demonstration lacks a column.
    #[error("the pouring demonstration needs a `{0}` column")]
    MissingColumn(&'static str),
}

/// A demonstration sampled uniformly (the binary reads and resamples the CSV).
#[derive(Debug, Clone, PartialEq)]
pub struct UniformDemo {
    /// Sample spacing (s).
    pub dt_s: f64,
    /// Columns by name (`y`, `z`, `phi`), each with the same number of samples.
    pub columns: Vec<(String, Vec<f64>)>,
}

/// DMP parameters of both phases: critically damped (`D = 2√K`, as Humanoids requires
/// for sequencing), `τ = 1`, `H = 10`, 15 kernels, `dt` of the demonstration.
pub fn phase_params(order: Order, dt_s: f64, steps: usize) -> DmpParams {
    DmpParams { k: 36.0, d: 12.0, tau_s: 1.0, dt_s, steps, order, filter_h: 10.0, ..DmpParams::simulation() }
}

/// Fits the pouring movement (columns `y`, `z`, `phi`) with global regression (Humanoids
/// eq. 8–10) in the given order, and adds a still `x` in front: DOFs `[x, y, z, phi]`.
pub fn pour_movement(demo: &UniformDemo, order: Order) -> Result<PourMovement, Hoap3Error> {
    let col = |name: &'static str| -> Result<&[f64], Hoap3Error> {
        demo.columns.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice()).ok_or(Hoap3Error::MissingColumn(name))
    };
    let (y, z, phi) = (col("y")?, col("z")?, col("phi")?);
    let params = phase_params(order, demo.dt_s, y.len());
    let pour = PourMovement::fit(&params, &[("y", y), ("z", z), ("phi", phi)], FitMethod::LeastSquares)?;
    Ok(pour.with_still_dof(0, "x"))
}
