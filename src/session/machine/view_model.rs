//! How a [`Session`] makes its view model ([`super::super::view`]): a child of the
//! machine, so it reads the session's state directly; the view's types and their
//! documentation live in `session::view`.

use super::super::fault::FaultKind;
use super::super::protocol::Motion;
use super::super::record::TrialStatus;
use super::super::timer::Timer;
use super::super::view::*;
use super::{ArmStatus, Session, ShownTrajectory, State};
use crate::learn::schedule::Stage;

impl Session {
    /// The view model of the session now (see the module docs).
    pub fn view(&self) -> SessionView {
        self.view_with(&ViewOptions::default())
    }

    /// [`Session::view`] with options. The value field is computed afresh: a caller that
    /// draws views again and again keeps a [`FieldCache`] and calls [`Session::view_cached`].
    pub fn view_with(&self, opts: &ViewOptions) -> SessionView {
        self.view_cached(opts, &mut FieldCache::default())
    }

    /// [`Session::view_with`], with the value field from `cache` when the learners and the
    /// slice are those it was computed for (a view of a session whose goals are learned
    /// costs microseconds instead of milliseconds then).
    pub fn view_cached(&self, opts: &ViewOptions, cache: &mut FieldCache) -> SessionView {
        let now_s = opts.now_s.filter(|t| t.is_finite()).map_or(self.now_s, |t| t.max(self.now_s));
        let phase = self.phase();
        let costs: Vec<CostPoint> = self
            .record
            .trials
            .iter()
            .map(|t| CostPoint {
                trial: t.index,
                epoch: t.epoch,
                cost_g: if t.status == TrialStatus::Accepted { t.cost_g } else { None },
                test: t.stage == Some(Stage::Test),
                status: t.status,
                faults: t.faults.len(),
                refused_readings: t.readings.iter().filter(|r| r.grams.is_none() || !r.flags.is_empty()).count(),
            })
            .collect();
        let epoch_tests = self
            .snapshots
            .iter()
            .map(|s| EpochTest { epoch: s.epoch, trial: s.after_trial, cost_g: s.test_cost_g })
            .collect();
        let goals = self
            .record
            .trials
            .iter()
            .chain(self.current.iter())
            .map(|t| GoalPoint { trial: t.index, goal: t.goal, test: t.stage == Some(Stage::Test) })
            .collect();
        SessionView {
            now_s,
            state: self.state,
            progress: self.progress(),
            paused: self.paused,
            prompt: self.prompt.clone(),
            actions: self.actions(),
            trial: self.trial_view(now_s),
            initial: self.initial.as_ref().map(|s| reference(s, None)),
            best: self.best.as_ref().map(|(c, s)| reference(s, Some(*c))),
            costs,
            epoch_tests,
            goals,
            learner: self.learner_view(opts, cache),
            devices: DevicesView {
                arm: ArmStatus { lost: self.arm_lost.clone(), ..self.arm.status() },
                robot_request: self.robot_request(),
                scale: self.scale.clone(),
                scale_request: self.scale_request(),
                save_request: self.save_req,
                save_failed: self.save_failed,
                deadline: self.next_timer(),
                ignored: self.record.ignored.len(),
                last_ignored: self.record.ignored.last().cloned(),
            },
            setup: SetupView {
                name: self.cfg.name.clone(),
                fill_g: self.cfg.fill_g,
                tilt_threshold_rad: self.cfg.tilt.min_mean_rad,
                tilt_tail_fraction: self.cfg.tilt.tail_fraction,
                phi_limit_rad: self.cfg.schedule.task.workspace.phi_rad,
                workspace: self.cfg.schedule.task.workspace,
                geometry: self.cfg.schedule.task.geometry.clone(),
                dt_s: self.cfg.schedule.task.dmp.dt_s,
                arm: self.arm_model.clone(),
            },
            log: self.log.iter().skip(self.log.len().saturating_sub(VIEW_LOG)).cloned().collect(),
            counts: self.record.counts(),
            phase,
        }
    }

    fn phase(&self) -> Phase {
        let motion = |r: Option<super::RobotRequest>| {
            r.and_then(|r| r.motion()).map(|(p, since_s)| (since_s, p.duration_s)).unwrap_or((self.now_s, 0.0))
        };
        match self.state {
            State::Idle if self.paused => Phase::Paused,
            State::Idle => Phase::Idle,
            State::WaitingForRobot => Phase::WaitingForRobot { why: self.waiting_why() },
            State::Returning => {
                let (since_s, duration_s) = motion(self.robot_req);
                Phase::Returning { since_s, duration_s }
            }
            State::Preparing => Phase::Preparing,
            State::Taring => Phase::Taring,
            State::Uploading => Phase::Uploading,
            State::Moving => {
                let (since_s, duration_s) = motion(self.robot_req);
                Phase::Moving { since_s, duration_s }
            }
            State::Settling => Phase::Settling { until_s: self.timers.get(Timer::Settle).unwrap_or(self.now_s) },
            State::Reading => Phase::Reading { attempt: self.reading_attempts },
            State::Deciding | State::Confirming => {
                let r = self.current.as_ref().and_then(|c| c.readings.last());
                let flags = r.map(|r| r.flags.clone()).unwrap_or_default();
                match (self.state, r.and_then(|r| r.grams)) {
                    (State::Confirming, Some(grams)) => Phase::Confirming { grams, flags },
                    (_, grams) => Phase::Deciding { grams, flags },
                }
            }
            State::Saving => Phase::Saving,
            State::Faulted => match &self.fault {
                Some(f) => Phase::Faulted { kind: f.kind, message: f.message.clone() },
                None => Phase::Faulted { kind: FaultKind::Internal, message: "fault without record".into() },
            },
            State::Finished => Phase::Finished,
            State::Aborted => Phase::Aborted,
        }
    }

    fn waiting_why(&self) -> String {
        if let Some(why) = self.arm.why_not() {
            why
        } else if self.hold_after_reset() {
            "reset done: resume (or retry) to move the arm — a reset never restarts motion".into()
        } else if self.robot_req.is_some() {
            "waiting for the arm to confirm the stop".into()
        } else {
            "waiting".into()
        }
    }

    fn progress(&self) -> Progress {
        let per_epoch = self.schedule.trials_in_epoch().max(1);
        let epochs = self.cfg.schedule.epochs;
        let done = self.record.trials.len();
        let epoch = self.current.as_ref().map(|c| c.epoch).unwrap_or(self.schedule.epoch()).min(epochs);
        let in_epoch = self.record.trials.iter().filter(|t| t.epoch == epoch).count();
        let finished_epochs = self.snapshots.len();
        let left_in_epoch = if self.schedule.is_done() { 0 } else { per_epoch.saturating_sub(in_epoch) };
        let total = done + left_in_epoch + epochs.saturating_sub(finished_epochs + 1) * per_epoch;
        let first = self.record.trials.first().map(|t| t.started_s).or(self.current.as_ref().map(|c| c.started_s));
        let elapsed = first.map(|f| (self.now_s - f).max(0.0)).unwrap_or(0.0);
        let span = self.record.trials.first().zip(self.record.trials.last()).map(|(a, b)| b.finished_s - a.started_s);
        let per_trial = span.filter(|s| *s > 0.0 && done > 0).map(|s| s / done as f64);
        Progress {
            epoch,
            epochs,
            trial_in_epoch: in_epoch,
            trials_per_epoch: per_epoch,
            stage: self.current.as_ref().and_then(|c| c.stage),
            trials_done: done,
            trials_total: total.max(done),
            elapsed_s: elapsed,
            trials_per_minute: per_trial.map(|p| 60.0 / p),
            eta_s: per_trial.map(|p| p * total.saturating_sub(done) as f64),
        }
    }

    fn trial_view(&self, now_s: f64) -> Option<TrialView> {
        let (t, in_flight) = match (&self.current, self.record.trials.last()) {
            (Some(c), _) => (c, true),
            (None, Some(l)) => (l, false),
            (None, None) => return None,
        };
        let shown = self.shown.as_ref().filter(|s| s.trial == t.index);
        let motion_t_s = self
            .robot_req
            .and_then(|r| r.motion())
            .filter(|(p, _)| p.motion == Motion::Trial(t.index) && self.state == State::Moving)
            .map(|(p, since_s)| (now_s - since_s).clamp(0.0, p.duration_s));
        Some(TrialView {
            index: t.index,
            epoch: t.epoch,
            stage: t.stage,
            goal: t.goal,
            in_flight,
            status: t.status,
            cost_g: t.cost_g,
            trajectory: shown.map(|s| s.trajectory.clone()),
            pour: shown.and_then(|s| s.pour.clone()),
            joints: shown.and_then(|s| s.joints.clone()),
            motion_t_s,
            attempts: t.tilt_attempts.clone(),
            readings: t.readings.clone(),
            decisions: t.decisions.clone(),
            faults: t.faults.clone(),
        })
    }

    fn learner_view(&self, opts: &ViewOptions, cache: &mut FieldCache) -> LearnerView {
        let vfa = self.schedule.vfa();
        let field = vfa.map(|v| cache.get(v, self.schedule.history().len(), opts.field_slice_phi_rad));
        LearnerView {
            weights: self.schedule.weights(),
            // once goal learning has ended the goal learner's next goal is never tried
            current_goal: self.schedule.next_goal(),
            best_goal: self.schedule.best_goal(),
            noise: self
                .schedule
                .shape_learners()
                .iter()
                .map(|(d, l)| (*d, crate::learn::ShapeLearner::noise_level(l)))
                .collect(),
            field,
        }
    }
}

fn reference(s: &ShownTrajectory, cost_g: Option<f64>) -> ReferenceTrajectory {
    ReferenceTrajectory { trial: s.trial, cost_g, trajectory: s.trajectory.clone() }
}
