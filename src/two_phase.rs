//! The two-phase pouring trial of Humanoids 2009 (§II, §III.A): an approach DMP from the
//! start pose to the learned goal, then the fixed pouring movement, sequenced without a
//! stop.
//!
//! Phase 1 (approach) runs `join_steps` samples from the start state towards the approach
//! goal `g_a` with zero weights (a plain point-to-point movement). At the join the pour
//! takes over from the approach's *full* state `(v, y, q)` with a fresh phase `x = 1`
//! (the same hand-over as [`crate::dmp::sequence`], Fig. 2). The join may come before the
//! approach has come to rest, as in the paper ("start the pouring motion towards the end
//! of the approach trajectory").
//!
//! The pouring movement is a DMP fitted to a demonstration ([`PourMovement::fit`]). It is
//! attached to the learned goal: its goal is `g_a + (g_d − p_d)`, the demonstration's
//! displacement (end minus start) added to the approach goal, so a DMP fitted at one
//! place pours the same way anywhere (DMPs are translation invariant when start and goal
//! move together).
//!
//! With the same `K`, `D`, `τ`, `H` in both phases the output acceleration at the join
//! jumps by exactly
//!
//! * second order: `(K Δg + f_pour(1) − f_approach(x_J)) / τ²` (the spring's target moves
//!   from `g_a` to the pour's goal, and the forcing term switches);
//! * third order: 0 — the filtered output's acceleration `q̈ = H/τ (v/τ − q̇)` depends on
//!   the state alone, which is carried over.
//!
//! [`TwoPhaseTrial::acceleration_jumps`] reports the jump of every degree of freedom
//! with the trial, evaluated at the join state (no ordinary Euler step mixed in).

use thiserror::Error;

use crate::dmp::{Basis, DmpError, DmpParams, DmpState, Order, Track, integrate, output_derivatives};
use crate::error::ParamError;
use crate::lfd::{self, FitMethod, LfdError};

/// Errors of building or running a two-phase trial.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TwoPhaseError {
    /// A DMP parameter or input is bad.
    #[error(transparent)]
    Dmp(#[from] DmpError),
    /// A parameter is out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Fitting the demonstration failed.
    #[error(transparent)]
    Lfd(#[from] LfdError),
    /// The two phases disagree on a constant that the join needs to be shared.
    #[error("approach and pour must share {what} (approach {approach}, pour {pour})")]
    Mismatch {
        /// The constant's name: `order`, `k`, `d`, `tau_s`, `dt_s` or `filter_h`.
        what: &'static str,
        /// The approach's value (for `order`: 2.0 or 3.0).
        approach: f64,
        /// The pour's value, coded the same way.
        pour: f64,
    },
    /// Inputs of different lengths.
    #[error("{what}: {got} entries, expected {expected}")]
    Length {
        /// What has the wrong length, e.g. `"start states"`, `"pour weights"` or `"work buffers"`.
        what: &'static str,
        /// The number of entries it has.
        got: usize,
        /// The length it needs.
        expected: usize,
    },
}

/// One degree of freedom of the pouring movement.
#[derive(Debug, Clone, PartialEq)]
pub struct PourDof {
    /// Name (`x`, `y`, `z`, `phi`).
    pub name: String,
    /// Displacement from the movement's start to its goal, `g_d − p_d` (m or rad).
    pub displacement: f64,
    /// Fitted weights (length `params.kernels`).
    pub weights: Vec<f64>,
    /// RMS error of the fitted DMP's roll-out against the demonstration (0 for a DOF
    /// that holds still).
    pub rms_error: f64,
}

/// The fixed second phase: one DMP per degree of freedom, sharing `params`.
#[derive(Debug, Clone, PartialEq)]
pub struct PourMovement {
    /// Shared parameters; `steps` is the length of the pour.
    pub params: DmpParams,
    /// Degrees of freedom, in the order of the trial's.
    pub dofs: Vec<PourDof>,
}

impl PourMovement {
    /// Fits one DMP per column of a demonstration sampled with `params.dt_s` (each
    /// column `params.steps` long) with `method`; Humanoids uses third order and global
    /// regression (eq. 7–10).
    pub fn fit(params: &DmpParams, columns: &[(&str, &[f64])], method: FitMethod) -> Result<Self, TwoPhaseError> {
        let fitted = lfd::fit_set(params, columns, method)?;
        let dofs = fitted
            .dofs
            .into_iter()
            .zip(columns)
            .map(|(fitted, (name, pos))| PourDof {
                name: (*name).to_string(),
                displacement: fitted.spec.goal - pos.first().copied().unwrap_or(0.0),
                weights: fitted.spec.weights,
                rms_error: fitted.rms_error,
            })
            .collect();
        Ok(Self { params: params.clone(), dofs })
    }

    /// Adds a degree of freedom that the pour does not move (zero displacement and
    /// weights: it settles at the approach goal), inserted at `index`.
    pub fn with_still_dof(mut self, index: usize, name: &str) -> Self {
        let dof = PourDof {
            name: name.to_string(),
            displacement: 0.0,
            weights: vec![0.0; self.params.kernels],
            rms_error: 0.0,
        };
        let index = index.min(self.dofs.len());
        self.dofs.insert(index, dof);
        self
    }

    /// Index of the DOF called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d.name == name)
    }
}

/// The two-phase trial's set-up: approach parameters, join, the fixed pour.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoPhase {
    /// Parameters of the approach; `steps` is ignored (the approach runs `join_steps`).
    /// `order`, `k`, `d`, `tau_s`, `dt_s` and (third order) `filter_h` must equal the
    /// pour's.
    pub approach: DmpParams,
    /// Samples of the approach before the pour takes over (join time = `join_steps · dt`).
    pub join_steps: usize,
    /// The fixed pouring movement.
    pub pour: PourMovement,
}

/// One degree of freedom at the join.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DofJoin {
    /// State after the approach's last step.
    pub end_of_approach: DmpState,
    /// State the pour started from (the same state: the hand-over is exact).
    pub start_of_pour: DmpState,
    /// Goal of the approach.
    pub approach_goal: f64,
    /// Goal of the pour (`approach_goal + displacement`).
    pub pour_goal: f64,
    /// Output acceleration at the join state as the approach would have continued.
    pub acceleration_before: f64,
    /// Output acceleration at the join state under the pour.
    pub acceleration_after: f64,
}

impl DofJoin {
    /// Signed acceleration jump `a_after − a_before` at the join (units/s²).
    pub fn acceleration_jump(&self) -> f64 {
        self.acceleration_after - self.acceleration_before
    }
}

/// A rolled-out two-phase trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoPhaseTrial {
    /// Concatenated output per DOF (approach samples, then pour samples).
    pub tracks: Vec<Track>,
    /// Index of the first pour sample.
    pub join: usize,
    /// The join of every DOF.
    pub joins: Vec<DofJoin>,
}

impl TwoPhaseTrial {
    /// Signed acceleration jump of every DOF at the join.
    pub fn acceleration_jumps(&self) -> Vec<f64> {
        self.joins.iter().map(DofJoin::acceleration_jump).collect()
    }

    /// Largest |acceleration jump| over the DOFs.
    pub fn largest_acceleration_jump(&self) -> f64 {
        self.joins.iter().map(|j| j.acceleration_jump().abs()).fold(0.0, f64::max)
    }
}

/// Reusable buffers for [`TwoPhase::run_into`] (allocation-free after the first trial).
#[derive(Debug, Clone)]
pub struct TwoPhaseWork {
    zero_forcing: Vec<f64>,
    pour_forcing: Vec<Vec<f64>>,
    approach_track: Track,
    pour_track: Track,
}

impl TwoPhase {
    /// Checks that the join can be continuous: same order, gains, `τ`, `dt`, `H`.
    pub fn validate(&self) -> Result<(), TwoPhaseError> {
        let (a, p) = (&self.approach, &self.pour.params);
        crate::error::count_at_least("join_steps", self.join_steps, 2)?;
        let approach = DmpParams { steps: self.join_steps, ..a.clone() };
        approach.validate()?;
        p.validate()?;
        if a.order != p.order {
            let code = |o: Order| if o == Order::Second { 2.0 } else { 3.0 };
            return Err(TwoPhaseError::Mismatch { what: "order", approach: code(a.order), pour: code(p.order) });
        }
        let mut pairs = vec![("k", a.k, p.k), ("d", a.d, p.d), ("tau_s", a.tau_s, p.tau_s), ("dt_s", a.dt_s, p.dt_s)];
        if a.order == Order::Third {
            pairs.push(("filter_h", a.filter_h, p.filter_h));
        }
        for (what, x, y) in pairs {
            if x != y {
                return Err(TwoPhaseError::Mismatch { what, approach: x, pour: y });
            }
        }
        for dof in &self.pour.dofs {
            if dof.weights.len() != p.kernels {
                return Err(TwoPhaseError::Length {
                    what: "pour weights",
                    got: dof.weights.len(),
                    expected: p.kernels,
                });
            }
        }
        Ok(())
    }

    /// Number of samples of a trial (approach + pour).
    pub fn steps(&self) -> usize {
        self.join_steps + self.pour.params.steps
    }

    /// Time of the join after the trial's start: `join_steps · dt_s` of the approach (s).
    pub fn join_s(&self) -> f64 {
        self.join_steps as f64 * self.approach.dt_s
    }

    /// Buffers for [`TwoPhase::run_into`] (validates first).
    pub fn work(&self) -> Result<TwoPhaseWork, TwoPhaseError> {
        self.validate()?;
        let pour_basis = Basis::new(&self.pour.params)?;
        let mut pour_forcing = Vec::with_capacity(self.pour.dofs.len());
        for dof in &self.pour.dofs {
            let mut f = vec![0.0; pour_basis.steps()];
            pour_basis.forcing_into(&dof.weights, &mut f)?;
            pour_forcing.push(f);
        }
        Ok(TwoPhaseWork {
            zero_forcing: vec![0.0; self.join_steps],
            approach_track: Track::with_steps(self.join_steps),
            pour_track: Track::with_steps(pour_basis.steps()),
            pour_forcing,
        })
    }

    /// Runs the trial from `start` (one state per DOF) to the approach goals `goal`.
    pub fn run(&self, start: &[DmpState], goal: &[f64]) -> Result<TwoPhaseTrial, TwoPhaseError> {
        let mut work = self.work()?;
        let mut out = TwoPhaseTrial { tracks: Vec::new(), join: 0, joins: Vec::new() };
        self.run_into(&mut work, start, goal, &mut out)?;
        Ok(out)
    }

    /// Like [`TwoPhase::run`] with reusable buffers.
    pub fn run_into(
        &self,
        work: &mut TwoPhaseWork,
        start: &[DmpState],
        goal: &[f64],
        out: &mut TwoPhaseTrial,
    ) -> Result<(), TwoPhaseError> {
        let n = self.pour.dofs.len();
        for (what, got) in [("start states", start.len()), ("approach goals", goal.len())] {
            if got != n {
                return Err(TwoPhaseError::Length { what, got, expected: n });
            }
        }
        if work.pour_forcing.len() != n || work.zero_forcing.len() != self.join_steps {
            return Err(TwoPhaseError::Length { what: "work buffers", got: work.pour_forcing.len(), expected: n });
        }
        let steps = self.steps();
        out.tracks.resize_with(n, Track::default);
        out.joins.clear();
        out.join = self.join_steps;
        let approach = &self.approach;
        let pour = &self.pour.params;
        // zero approach weights: f_approach(x_J) = 0; the pour's forcing at x = 1 is f[0]
        for (i, dof) in self.pour.dofs.iter().enumerate() {
            let end = integrate(approach, start[i], goal[i], &work.zero_forcing, &mut work.approach_track)?;
            let pour_goal = goal[i] + dof.displacement;
            let f_pour_0 = work.pour_forcing[i].first().copied().unwrap_or(0.0);
            integrate(pour, end, pour_goal, &work.pour_forcing[i], &mut work.pour_track)?;
            let (_, acceleration_before) = output_derivatives(approach, &end, goal[i], 0.0);
            let (_, acceleration_after) = output_derivatives(pour, &end, pour_goal, f_pour_0);
            let tr = &mut out.tracks[i];
            if tr.len() != steps {
                *tr = Track::with_steps(steps);
            }
            let j = self.join_steps;
            tr.position[..j].copy_from_slice(&work.approach_track.position);
            tr.velocity[..j].copy_from_slice(&work.approach_track.velocity);
            tr.acceleration[..j].copy_from_slice(&work.approach_track.acceleration);
            tr.position[j..].copy_from_slice(&work.pour_track.position);
            tr.velocity[j..].copy_from_slice(&work.pour_track.velocity);
            tr.acceleration[j..].copy_from_slice(&work.pour_track.acceleration);
            out.joins.push(DofJoin {
                end_of_approach: end,
                start_of_pour: end,
                approach_goal: goal[i],
                pour_goal,
                acceleration_before,
                acceleration_after,
            });
        }
        Ok(())
    }

    /// The analytical acceleration jump of DOF `index` at the join: second order
    /// `(K Δg + f_pour(1)) / τ²` with `Δg` the pour's displacement (zero-weight
    /// approach), third order 0. Independent of where the join happens.
    pub fn analytical_jump(&self, index: usize) -> Option<f64> {
        let dof = self.pour.dofs.get(index)?;
        let p = &self.pour.params;
        match p.order {
            Order::Third => Some(0.0),
            Order::Second => {
                let basis = Basis::new(p).ok()?;
                let f0: f64 = basis.activation(0).iter().zip(&dof.weights).map(|(a, w)| a * w).sum();
                Some((p.k * dof.displacement + f0) / (p.tau_s * p.tau_s))
            }
        }
    }
}
