//! Trajectory generation for a session's trials, and the pouring model's prediction of a
//! trajectory for the pour side view. Pure functions of a plan and the configuration, so
//! live sessions and the replay timeline regenerate exactly the same numbers.

use serde::{Deserialize, Serialize};

use super::safety::Trajectory;
use crate::learn::schedule::TrialPlan;
use crate::pouring::{self, PourGeometry, PourTrace};
use crate::task::{Evaluator, Range, TaskError};

/// The Cartesian trajectory of `plan`, with φ hard-limited to `phi_limit` (the robot's
/// [0, 7π/9], RAS §3.3.2; this limit is part of the paper's trajectory generation, the
/// safety gate afterwards refuses and never clamps).
pub fn trajectory_of(evaluator: &mut Evaluator, plan: &TrialPlan, phi_limit: Range) -> Result<Trajectory, TaskError> {
    evaluator.roll(&plan.shape())?;
    let dt = evaluator.task().dmp.dt_s;
    let tracks = evaluator.tracks();
    let samples = (0..tracks[0].len())
        .map(|i| [i as f64 * dt, tracks[0].position[i], tracks[1].position[i], phi_limit.clamp(tracks[2].position[i])])
        .collect();
    Ok(Trajectory { dt_s: dt, samples })
}

/// What the pouring model predicts for a trajectory, step by step (fractions of the
/// fill): what the pour side view animates.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PourPrediction {
    /// Time between steps (s), copied from the trajectory's `dt_s`.
    pub dt_s: f64,
    /// Liquid left in the bottle after each step.
    pub bottle: Vec<f64>,
    /// Liquid in the glass after each step.
    pub in_glass: Vec<f64>,
    /// Liquid spilled after each step.
    pub spilled: Vec<f64>,
    /// Where the stream crossed the rim height in each step (m); NaN when nothing flowed.
    pub landing_y_m: Vec<f64>,
}

impl PourPrediction {
    /// Runs the pouring model along `trajectory`; `None` when the model refuses it.
    pub fn of(geometry: &PourGeometry, trajectory: &Trajectory) -> Option<Self> {
        let col = |i: usize| -> Vec<f64> { trajectory.samples.iter().map(|s| s[i]).collect() };
        let mut trace = PourTrace::default();
        pouring::simulate_into(geometry, &col(1), &col(2), &col(3), trajectory.dt_s, &mut trace).ok()?;
        let n = trace.target.len();
        let (mut bottle, mut in_glass, mut spilled) =
            (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        let (mut g, mut s) = (0.0, 0.0);
        for i in 0..n {
            g += trace.target[i];
            s += trace.spill[i];
            in_glass.push(g);
            spilled.push(s);
            bottle.push((1.0 - g - s).max(0.0));
        }
        Some(Self { dt_s: trajectory.dt_s, bottle, in_glass, spilled, landing_y_m: trace.landing_y_m })
    }

    /// The step at time `t_s` into the trajectory (clamped).
    pub fn step_at(&self, t_s: f64) -> usize {
        if self.bottle.is_empty() || t_s.is_nan() || t_s <= 0.0 {
            return 0;
        }
        ((t_s / self.dt_s) as usize).min(self.bottle.len() - 1)
    }
}

/// FNV-1a, 64 bit, over little-endian bit patterns: the session digest.
pub(crate) struct Fnv(u64);

impl Fnv {
    pub(crate) fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    pub(crate) fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    pub(crate) fn finish(&self) -> u64 {
        self.0
    }
}
