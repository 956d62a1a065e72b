//! A timeline over a saved session: the [`SessionView`] after trial `n`, the same type a
//! live session gives, so the GUI and the TUI draw replay and live with one code path.

use super::file::{FileError, SessionFile};
use super::machine::Session;
use super::record::SessionRecord;
use super::view::{Phase, SessionView, ViewOptions};

/// Replay model of a saved session.
#[derive(Debug, Clone)]
pub struct Timeline {
    file: SessionFile,
}

impl Timeline {
    /// Checks that the file replays (every goal, stage and snapshot) and keeps it.
    pub fn new(file: SessionFile) -> Result<Self, FileError> {
        file.restore()?;
        Ok(Self { file })
    }

    /// Number of completed trials.
    pub fn len(&self) -> usize {
        self.file.record.trials.len()
    }

    /// True for a session without trials.
    pub fn is_empty(&self) -> bool {
        self.file.record.trials.is_empty()
    }

    /// The saved session as given to [`Timeline::new`]: its config and every trial's record.
    pub fn file(&self) -> &SessionFile {
        &self.file
    }

    /// The view after `n` trials (clamped to the session's length): the learners, cost
    /// curve, goal path and value field as they were then, and trial `n`'s trajectory.
    pub fn view(&self, n: usize) -> Result<SessionView, FileError> {
        self.view_with(n, &ViewOptions::default())
    }

    /// [`Timeline::view`] with `opts` (the value field's φ slice, the time to draw at); the view's
    /// phase is `Replay` and it offers no actions.
    pub fn view_with(&self, n: usize, opts: &ViewOptions) -> Result<SessionView, FileError> {
        let n = n.min(self.len());
        let trials = self.file.record.trials[..n].to_vec();
        let s = Session::restore(self.file.config.clone(), SessionRecord { trials, ..SessionRecord::default() })?;
        let mut v = s.view_with(opts);
        v.phase = Phase::Replay { trials_done: n, of: self.len() };
        v.actions.clear();
        Ok(v)
    }
}
