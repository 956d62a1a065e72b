//! A timeline over a saved session: the state after trial `n` (cost curve so far, that
//! trial's trajectory, the latest learner snapshot, the path of goals) — what the GUI's
//! and TUI's replay views draw.

use super::file::{FileError, SessionFile};
use super::machine::{Session, Trajectory, trajectory_of};
use super::record::{EpochSnapshot, TrialStatus};
use crate::learn::schedule::{Stage, TrialPlan};
use crate::task::{DOFS, Evaluator};

/// One point of the cost curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CostPoint {
    /// Trial index.
    pub trial: usize,
    /// Cost (g); `None` for rejected or skipped trials (a gap).
    pub cost_g: Option<f64>,
    /// Noise-free test trial.
    pub test: bool,
}

/// The state of the session after some trials.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Number of trials completed at this frame.
    pub trials_done: usize,
    /// Cost curve up to here.
    pub costs: Vec<CostPoint>,
    /// Trajectory of the last trial of the frame.
    pub trajectory: Option<Trajectory>,
    /// Latest learner snapshot at or before this frame.
    pub snapshot: Option<EpochSnapshot>,
    /// Goals tried up to here.
    pub goals: Vec<[f64; DOFS]>,
}

/// Replay model of a saved session.
#[derive(Debug, Clone)]
pub struct Timeline {
    file: SessionFile,
    plans: Vec<TrialPlan>,
    evaluator: Evaluator,
}

impl Timeline {
    /// Replays the file once, keeping what regenerates each trial.
    pub fn new(file: SessionFile) -> Result<Self, FileError> {
        let mut plans = Vec::with_capacity(file.trials.len());
        Session::restore_with(
            file.config.clone(),
            file.trials.clone(),
            Vec::new(),
            Vec::new(),
            &mut |plan: &TrialPlan, _| plans.push(plan.clone()),
        )?;
        let evaluator = Evaluator::new(&file.config.schedule.task).map_err(super::machine::SessionError::from)?;
        Ok(Self { file, plans, evaluator })
    }

    /// Number of completed trials.
    pub fn len(&self) -> usize {
        self.file.trials.len()
    }

    /// True for a session without trials.
    pub fn is_empty(&self) -> bool {
        self.file.trials.is_empty()
    }

    /// The file.
    pub fn file(&self) -> &SessionFile {
        &self.file
    }

    /// The state after `n` trials (clamped to the session's length).
    pub fn frame(&mut self, n: usize) -> Frame {
        let n = n.min(self.len());
        let costs = self.file.trials[..n]
            .iter()
            .map(|t| CostPoint {
                trial: t.index,
                cost_g: if t.status == TrialStatus::Accepted { t.cost_g } else { None },
                test: t.stage == Some(Stage::Test),
            })
            .collect();
        let trajectory = n
            .checked_sub(1)
            .and_then(|i| self.plans.get(i))
            .and_then(|p| trajectory_of(&mut self.evaluator, p, self.file.config.schedule.task.workspace.phi_rad).ok());
        let last_trial = n.checked_sub(1).map(|i| self.file.trials[i].index);
        let snapshot =
            last_trial.and_then(|lt| self.file.snapshots.iter().rev().find(|s| s.after_trial <= lt).cloned());
        let goals = self.file.trials[..n].iter().map(|t| t.goal).collect();
        Frame { trials_done: n, costs, trajectory, snapshot, goals }
    }
}
