//! The pouring task: three DMPs (wrist `y`, `z`, tilt `φ`) sharing one phase, executed
//! in the pouring model and scored with the task cost.
//!
//! [`PourTask`] holds everything that defines the task (DMP parameters, start pose,
//! initial goals, workspace, geometry); [`Evaluator`] owns every buffer a trial needs, so
//! evaluating a trial allocates nothing.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dmp::{Basis, DmpError, DmpParams, DmpState, DofRun, Rollout, Track};
use crate::error::ParamError;
use crate::pouring::{self, CostTrace, PourError, PourGeometry, PourTrace};

/// Number of degrees of freedom of the pouring movement (y, z, φ).
pub const DOFS: usize = 3;
/// Names of the degrees of freedom, in order.
pub const DOF_NAMES: [&str; DOFS] = ["y", "z", "phi"];

/// Closed interval `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// Lower bound, included; [`Range::clamp`] panics unless `min <= max` (and neither is NaN).
    pub min: f64,
    /// Upper bound, included: [`Range::contains`] is true at `max`.
    pub max: f64,
}

impl Range {
    /// The interval `[min, max]`, unchecked: nothing here tests `min <= max`.
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }

    /// Clamps `v` into the range.
    pub fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.min, self.max)
    }

    /// Width `max − min`.
    pub fn width(&self) -> f64 {
        self.max - self.min
    }

    /// True when `v` lies inside.
    pub fn contains(&self, v: f64) -> bool {
        v >= self.min && v <= self.max
    }
}

/// Robot workspace (RAS Table 1): wrist side displacement `y`, height `z`, tilt `φ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Range of `y` (m).
    pub y_m: Range,
    /// Range of `z` (m).
    pub z_m: Range,
    /// Range of `φ` (rad).
    pub phi_rad: Range,
}

impl Workspace {
    /// Simulation column of Table 1.
    pub fn simulation() -> Self {
        Self {
            y_m: Range::new(-0.4, -0.1),
            z_m: Range::new(-0.15, 0.15),
            phi_rad: Range::new(0.0, std::f64::consts::PI),
        }
    }

    /// Real-robot column of Table 1.
    pub fn robot() -> Self {
        Self {
            y_m: Range::new(-0.35, -0.1),
            z_m: Range::new(-0.1, 0.1),
            phi_rad: Range::new(0.0, 7.0 * std::f64::consts::PI / 9.0),
        }
    }

    /// The range of DOF `i` (0 = y, 1 = z, 2 = φ).
    pub fn range(&self, i: usize) -> Range {
        match i {
            0 => self.y_m,
            1 => self.z_m,
            _ => self.phi_rad,
        }
    }

    /// Clamps a goal into the workspace, DOF by DOF.
    pub fn clamp(&self, goal: [f64; DOFS]) -> [f64; DOFS] {
        [self.y_m.clamp(goal[0]), self.z_m.clamp(goal[1]), self.phi_rad.clamp(goal[2])]
    }
}

/// Everything that defines the pouring task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PourTask {
    /// DMP parameters shared by the three DOFs.
    pub dmp: DmpParams,
    /// Glass, bottle and physics constants of the pouring model (SI units).
    pub geometry: PourGeometry,
    /// Workspace; goals are clamped into it.
    pub workspace: Workspace,
    /// Start pose `(y, z, φ)`, at rest.
    pub start: [f64; DOFS],
    /// Goals `(g_y, g_z, g_φ)` learning starts from.
    pub initial_goal: [f64; DOFS],
}

impl Default for PourTask {
    fn default() -> Self {
        Self::simulation()
    }
}

impl PourTask {
    /// The simulated task of RAS §3.1 (T = 120, τ = 1, dt = 0.01 s), calibrated geometry.
    pub fn simulation() -> Self {
        Self {
            dmp: DmpParams::simulation(),
            geometry: PourGeometry::simulation(),
            workspace: Workspace::simulation(),
            start: SIM_START,
            initial_goal: SIM_INITIAL_GOAL,
        }
    }

    /// The simulated robot task of RAS §3.3 (T = 300, τ = 2, dt = 1/60 s).
    pub fn robot() -> Self {
        Self {
            dmp: DmpParams::robot(),
            geometry: PourGeometry::robot(),
            workspace: Workspace::robot(),
            start: SIM_START,
            initial_goal: SIM_INITIAL_GOAL,
        }
    }

    /// Validates DMP parameters, geometry, and that start and goals are finite.
    pub fn validate(&self) -> Result<(), TaskError> {
        self.dmp.validate()?;
        self.geometry.validate()?;
        for (i, v) in self.start.iter().chain(&self.initial_goal).enumerate() {
            if !v.is_finite() {
                return Err(TaskError::Param(ParamError {
                    name: if i < DOFS { "start" } else { "initial_goal" },
                    value: *v,
                    expected: "finite",
                }));
            }
        }
        Ok(())
    }
}

/// Start pose of the simulated task: wrist at y = −0.18 m, z = 0.10 m, bottle upright
/// (7 cm beside the glass axis, see README "Pouring model geometry").
pub const SIM_START: [f64; DOFS] = [-0.18, 0.10, 0.0];
/// Initial goals of the simulated task (see README, "Pouring model geometry").
pub const SIM_INITIAL_GOAL: [f64; DOFS] = [-0.28, -0.05, 2.6];

/// Errors of evaluating a trial.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TaskError {
    /// A DMP or geometry parameter is out of range, or the start or a goal is not finite.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The rollout refused a DOF: wrong weight or noise length, or a non-finite start or goal.
    #[error(transparent)]
    Dmp(#[from] DmpError),
    /// The pouring model refused the rolled-out trajectory or its own geometry.
    #[error(transparent)]
    Pour(#[from] PourError),
}

/// The shape of one trial: goals and weights of the three DOFs plus optional
/// leading-kernel noise per DOF.
#[derive(Debug, Clone, Copy)]
pub struct TrialShape<'a> {
    /// Goals `(g_y, g_z, g_φ)`.
    pub goal: [f64; DOFS],
    /// Weights per DOF (length `L` each).
    pub weights: [&'a [f64]; DOFS],
    /// Leading-kernel noise per DOF (length `L` each), if any.
    pub noise: [Option<&'a [f64]>; DOFS],
    /// Per-sample acceleration noise per DOF (length `T` each), if any (NAC).
    pub accel_noise: [Option<&'a [f64]>; DOFS],
}

impl<'a> TrialShape<'a> {
    /// Goals and weights without any noise.
    pub fn plain(goal: [f64; DOFS], weights: [&'a [f64]; DOFS]) -> Self {
        Self { goal, weights, noise: [None; DOFS], accel_noise: [None; DOFS] }
    }
}

/// Reusable buffers and the basis for evaluating trials of one task.
#[derive(Debug, Clone)]
pub struct Evaluator {
    task: PourTask,
    basis: Basis,
    rollout: Rollout,
    pour: PourTrace,
    cost: CostTrace,
}

impl Evaluator {
    /// Prepares the basis and buffers for `task` (validated).
    pub fn new(task: &PourTask) -> Result<Self, TaskError> {
        task.validate()?;
        let basis = Basis::new(&task.dmp)?;
        let rollout = Rollout::new(&basis, DOFS);
        Ok(Self { task: task.clone(), basis, rollout, pour: PourTrace::default(), cost: CostTrace::default() })
    }

    /// The task the evaluator was built with (validated, copied at construction).
    pub fn task(&self) -> &PourTask {
        &self.task
    }

    /// The basis the three DOFs share, built once from `task().dmp`.
    pub fn basis(&self) -> &Basis {
        &self.basis
    }

    /// Rolls the three DMPs out and runs the pouring model; returns the simulation cost
    /// (eq. 13 + terminal). The trajectories, pour trace and cost stay readable through
    /// [`Evaluator::tracks`], [`Evaluator::pour`] and [`Evaluator::cost`] until the next call.
    pub fn evaluate(&mut self, shape: &TrialShape<'_>) -> Result<f64, TaskError> {
        self.roll(shape)?;
        let [y, z, phi] = &self.rollout.tracks[..] else {
            return Err(TaskError::Dmp(DmpError::Length {
                what: "rollout tracks",
                got: self.rollout.tracks.len(),
                expected: DOFS,
            }));
        };
        pouring::simulate_into(
            &self.task.geometry,
            &y.position,
            &z.position,
            &phi.position,
            self.task.dmp.dt_s,
            &mut self.pour,
        )?;
        pouring::simulation_cost_into(&self.pour, &mut self.cost);
        Ok(self.cost.total())
    }

    /// Rolls the three DMPs out without running the pouring model, with the trial's
    /// leading-kernel noise and acceleration noise (NAC's exploration), so the trajectory
    /// is the one the learner is told about.
    pub fn roll(&mut self, shape: &TrialShape<'_>) -> Result<(), TaskError> {
        let runs: [DofRun<'_>; DOFS] = std::array::from_fn(|i| DofRun {
            start: DmpState::at_rest(self.task.start[i]),
            goal: shape.goal[i],
            weights: shape.weights[i],
            noise: shape.noise[i],
            accel_noise: shape.accel_noise[i],
        });
        self.rollout.run_dofs(&self.task.dmp, &self.basis, &runs)?;
        Ok(())
    }

    /// Output trajectories of the last trial (y, z, φ).
    pub fn tracks(&self) -> &[Track] {
        &self.rollout.tracks
    }

    /// Pour trace of the last trial.
    pub fn pour(&self) -> &PourTrace {
        &self.pour
    }

    /// Cost trace of the last trial.
    pub fn cost(&self) -> &CostTrace {
        &self.cost
    }
}
