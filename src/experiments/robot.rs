//! The real-robot experiments of RAS §3.3 (Fig. 6–8), run through the session state
//! machine against the simulated PA-10 and scale (T = 300, τ = 2, grams, scale noise
//! ±10 g, one false zero in 20, tilt check), exactly as a real session would run.

use crate::dmp::{DmpParams, Order};
use crate::learn::pi2::Pi2Config;
use crate::learn::schedule::{Mode, ShapeConfig};
use crate::lfd::{self, FitMethod};
use crate::session::config::{FlaggedPolicy, Policy, SessionConfig};
use crate::session::machine::{Session, SessionError, State};
use crate::session::protocol::{Event, OperatorEvent};
use crate::session::record::{SessionTrial, TrialStatus};
use crate::session::sim::{Harness, headless_operator};
use crate::task::DOFS;

/// One panel of a robot figure.
#[derive(Debug, Clone)]
pub struct RobotPanel {
    /// The panel's letter in the figure (`"A"`, `"B"`, …); error messages name the panel by it.
    pub panel: &'static str,
    /// The set-up in words for captions and legends, e.g. `"combined, σ 30, γ 5"`.
    pub label: String,
    /// Sessions run one after the other, each starting from the previous one's final
    /// weights and goal when `chain` is set (relearning after a bottle change).
    pub stages: Vec<SessionConfig>,
    /// Start each stage from the previous stage's result.
    pub chain: bool,
}

/// Everything a panel run produced.
#[derive(Debug, Clone)]
pub struct PanelRun {
    /// Trials of every stage, in order.
    pub trials: Vec<SessionTrial>,
    /// Number of trials of each stage.
    pub stage_lengths: Vec<usize>,
    /// Per trial (as `trials`), the true cost (g): the fill less the grams truly in the
    /// glass at its reading (RAS eq. 14 before the scale's noise, rounding and false zeros:
    /// what was spilled or left in the bottle;
    /// [`crate::session::sim::SimDevices::in_glass_at_reading_g`]); `None` where no reading
    /// was taken. Only a simulator knows it; no learner sees it.
    pub true_cost_g: Vec<Option<f64>>,
}

/// Runs the stages of a panel with session seed `seed`.
pub fn run_panel(panel: &RobotPanel, seed: u64) -> Result<PanelRun, SessionError> {
    let mut trials = Vec::new();
    let mut stage_lengths = Vec::new();
    let mut true_cost_g = Vec::new();
    let mut carry: Option<([f64; DOFS], [Vec<f64>; DOFS])> = None;
    for stage in &panel.stages {
        let mut cfg = stage.clone();
        cfg.seed = seed.wrapping_add(cfg.seed);
        if panel.chain
            && let Some((goal, weights)) = carry.take()
        {
            cfg.schedule.task.initial_goal = goal;
            cfg.schedule.initial_weights = weights;
        }
        let mut h = Harness::new(Session::new(cfg)?, headless_operator());
        h.save_hook = Some(Box::new(|_| Ok(())));
        h.feed(Event::Operator(OperatorEvent::Start))?;
        h.run(usize::MAX);
        if h.session.state() != State::Finished {
            return Err(SessionError::Inconsistent(format!(
                "panel {} stopped in {:?}",
                panel.panel,
                h.session.state()
            )));
        }
        carry = Some((h.session.schedule().best_goal(), h.session.schedule().weights()));
        stage_lengths.push(h.session.trials().len());
        let fill_g = h.session.config().fill_g;
        true_cost_g.extend(
            h.session
                .trials()
                .iter()
                .map(|t| h.devices.in_glass_at_reading_g(t.index).map(|g| crate::pouring::robot_cost_g(fill_g, g))),
        );
        trials.extend(h.session.trials().iter().cloned());
    }
    Ok(PanelRun { trials, stage_lengths, true_cost_g })
}

/// A panel's session: headless, and a flagged reading is rejected at once, without the
/// operator's default re-read, as the paper ran them (RAS §3.3: "The missing values stand
/// for the trials where the scale was giving incorrect readings"), so a false reading
/// makes a gap in the figure.
fn robot_cfg(mode: Mode, sigma: f64, gamma: f64, gamma_decay: f64, sigma_decay: f64, epochs: usize) -> SessionConfig {
    let policy = Policy { on_flagged: FlaggedPolicy::Reject, ..Policy::headless() };
    let mut cfg = SessionConfig { policy, ..SessionConfig::default() };
    cfg.schedule.mode = mode;
    cfg.schedule.epochs = epochs;
    cfg.schedule.shape = ShapeConfig::Pi2(Pi2Config { sigma, gamma, gamma_decay, sigma_decay, ..Pi2Config::default() });
    cfg
}

/// RAS Fig. 6: shape only, the goal set on purpose behind the glass (σ_P = 30, γ_P = 5).
pub fn fig6() -> Vec<RobotPanel> {
    let mut cfg = robot_cfg(Mode::ShapeOnly, 30.0, 5.0, 1.0, 1.0, 6);
    cfg.schedule.task.initial_goal = [-0.27, -0.05, 2.44];
    vec![RobotPanel {
        panel: "A",
        label: "shape only, goal behind the glass (σ 30, γ 5)".into(),
        stages: vec![cfg],
        chain: false,
    }]
}

/// RAS Fig. 7: combined goal + shape; A, B constant σ_P = 30, γ_P = 5; C σ_P = 40,
/// γ_P = 3 × 0.85 per epoch; D like C with σ_P × 0.85 per epoch too.
pub fn fig7() -> Vec<RobotPanel> {
    let mut b = robot_cfg(Mode::Combined, 30.0, 5.0, 1.0, 1.0, 9);
    b.seed = 1000; // a second session with the same parameters
    vec![
        RobotPanel {
            panel: "A",
            label: "combined, σ 30, γ 5".into(),
            stages: vec![robot_cfg(Mode::Combined, 30.0, 5.0, 1.0, 1.0, 9)],
            chain: false,
        },
        RobotPanel {
            panel: "B", label: "combined, σ 30, γ 5 (second session)".into(), stages: vec![b], chain: false
        },
        RobotPanel {
            panel: "C",
            label: "combined, σ 40, γ 3 × 0.85/epoch".into(),
            stages: vec![robot_cfg(Mode::Combined, 40.0, 3.0, 0.85, 1.0, 9)],
            chain: false,
        },
        RobotPanel {
            panel: "D",
            label: "like C, σ × 0.85/epoch too".into(),
            stages: vec![robot_cfg(Mode::Combined, 40.0, 3.0, 0.85, 0.85, 9)],
            chain: false,
        },
    ]
}

/// Fig. 7's set-up with the sample-efficient learner: A the paper's learner as fig7 A
/// (PI², σ_P = 30, γ_P = 5), B the sample-efficient learner of [`super::learning::efficient`]
/// (mirrored PI²-CMA, its goal learning, restart and sequential selection; chosen in the
/// pouring model, not on the robot) on the same session seeds — the same scale, noise, false readings
/// and gaps.
pub fn fig7_efficient() -> Vec<RobotPanel> {
    beside_the_papers(
        super::learning::efficient,
        "PI²-CMA (mirrored; its goal learning, restart, sequential selection)",
    )
}

/// [`fig7_efficient`] with B's goal learned by the GP model instead of the VFA
/// ([`super::learning::efficient_goal_by_gp`], compare's row
/// [`super::learning::GOAL_BY_GP`]; its settings chosen on the robot's session seeds 11–19,
/// README "Fewer pours"), A the same.
pub fn fig7_efficient_goal_by_gp() -> Vec<RobotPanel> {
    beside_the_papers(
        super::learning::efficient_goal_by_gp,
        "PI²-CMA with the goal by GP (mirrored; restart, sequential selection)",
    )
}

/// Panel A, fig7 A's paper's learner, and panel B, fig7 A's schedule made the learner
/// `learner` makes of it, labelled `label`.
fn beside_the_papers(
    learner: fn(crate::learn::schedule::ScheduleConfig) -> crate::learn::schedule::ScheduleConfig,
    label: &str,
) -> Vec<RobotPanel> {
    let mut b = robot_cfg(Mode::Combined, 30.0, 5.0, 1.0, 1.0, 9);
    b.schedule = learner(b.schedule);
    vec![
        RobotPanel {
            panel: "A",
            label: "the paper's PI² (σ 30, γ 5)".into(),
            stages: vec![robot_cfg(Mode::Combined, 30.0, 5.0, 1.0, 1.0, 9)],
            chain: false,
        },
        RobotPanel { panel: "B", label: label.into(), stages: vec![b], chain: false },
    ]
}

/// RAS Fig. 8: A relearning after a change to a bottle with a wider neck (learn 6 epochs
/// with the regular bottle, then 4 with the new one, starting from what was learned);
/// B start from weights fitted to a human demonstration (`demo_positions` per DOF,
/// resampled to the robot's T = 300), σ_P = 40, γ_P = 3 × 0.85.
///
/// The shipped demonstration's wrist path (y, z) was recorded from another start pose
/// than the task's, so only its tilt weights are used; replaying its y, z weights from
/// the task's start pose costs 130–160 g and does not improve within 6 epochs.
pub fn fig8(demo_positions: Option<[Vec<f64>; DOFS]>) -> Result<Vec<RobotPanel>, lfd::LfdError> {
    let first = robot_cfg(Mode::Combined, 40.0, 3.0, 0.85, 1.0, 6);
    let mut second = robot_cfg(Mode::Combined, 40.0, 3.0, 0.85, 1.0, 4);
    second.schedule.task.geometry.neck_radius_m = 0.016;
    second.seed = 2000;
    let mut panels = vec![RobotPanel {
        panel: "A",
        label: "relearning after a bottle change (neck radius 1.2 cm, then 1.6 cm)".into(),
        stages: vec![first, second],
        chain: true,
    }];
    if let Some(demo) = demo_positions {
        let mut cfg = robot_cfg(Mode::Combined, 40.0, 3.0, 0.85, 1.0, 6);
        let p = DmpParams { order: Order::Second, ..cfg.schedule.task.dmp.clone() };
        for (i, pos) in demo.iter().enumerate().skip(2) {
            // φ only: see the function's documentation
            let fitted = lfd::fit_dof(&p, "demo", pos, FitMethod::LeastSquares)?;
            cfg.schedule.initial_weights[i] = fitted.spec.weights;
        }
        panels.push(RobotPanel {
            panel: "B",
            label: "start from a human demonstration (regression)".into(),
            stages: vec![cfg],
            chain: false,
        });
    }
    Ok(panels)
}

/// Whether a trial's cost is missing (rejected reading or skipped).
pub fn is_gap(t: &SessionTrial) -> bool {
    t.status != TrialStatus::Accepted
}

/// A test trial of a panel run, as [`PanelRun::tests_within`] gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestPour {
    /// Trials used up to and including it, every trial counted (1 for a run's first trial;
    /// a trial the tilt check gave up on counts too, though nothing was poured).
    pub trials_used: usize,
    /// Its cost as the scale read it (g); `None` where the reading was rejected or none
    /// was taken.
    pub read_cost_g: Option<f64>,
    /// Its true cost (g), [`PanelRun::true_cost_g`]; `None` where no reading was taken.
    pub true_cost_g: Option<f64>,
}

impl PanelRun {
    /// The test trials among the first `trials` trials, in order.
    pub fn tests_within(&self, trials: usize) -> impl Iterator<Item = TestPour> + '_ {
        self.trials.iter().enumerate().take(trials).filter(|(_, t)| t.stage.map(|s| s.kind()) == Some("test")).map(
            |(i, t)| TestPour {
                trials_used: i + 1,
                read_cost_g: t.cost_g.filter(|_| !is_gap(t)),
                true_cost_g: self.true_cost_g.get(i).copied().flatten(),
            },
        )
    }

    /// The cost the scale read for the last test within the first `trials` trials whose
    /// reading was accepted.
    pub fn last_read_test_within(&self, trials: usize) -> Option<f64> {
        self.tests_within(trials).filter_map(|t| t.read_cost_g).last()
    }

    /// The true cost of the last test poured within the first `trials` trials (its reading
    /// accepted or not: the pour happened whatever the scale reported).
    pub fn last_true_test_within(&self, trials: usize) -> Option<f64> {
        self.tests_within(trials).filter_map(|t| t.true_cost_g).last()
    }

    /// The trials used (every trial counted) up to the first test whose true cost is at
    /// most `cost_g`, if any is.
    pub fn trials_to_true_test_at_most(&self, cost_g: f64) -> Option<usize> {
        self.tests_within(usize::MAX).find(|t| t.true_cost_g.is_some_and(|c| c <= cost_g)).map(|t| t.trials_used)
    }
}

/// The robot goal of the sample-efficient learner, in true cost (the grams that truly did
/// not reach the glass): within a third of the paper's learner's trials, its last test
/// costs at most what the paper's learner's last test costs at the end — the median and
/// the mean over runs both. True cost, because readings with the scale's ±10 g cannot
/// settle a difference of a few grams.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotGoal {
    /// Trials of the paper's learner's runs (the most any run used).
    pub paper_trials: usize,
    /// A third of them, rounded down: where the efficient learner is measured.
    pub third: usize,
    /// Median and mean true cost (g) of the paper's learner's last test (NaN without one).
    pub paper_final_g: (f64, f64),
    /// Median and mean true cost (g) of the efficient learner's last test within `third`
    /// (NaN without one).
    pub efficient_g: (f64, f64),
    /// Runs of the paper's learner with no test poured at all (left out of its figures).
    pub paper_missing: usize,
    /// Runs of the efficient learner with no test poured within `third` (every one refused
    /// by the safety checks); they count as not meeting the goal.
    pub efficient_missing: usize,
    /// The 95 % paired bootstrap interval (g) of the efficient learner's mean less the
    /// paper's ([`super::summary::bootstrap_paired_mean_difference`] over the runs with a
    /// test on both sides, run `i` of one paired with run `i` of the other: they ran with
    /// the same session seed, so the same scale noise and false readings;
    /// [`BOOTSTRAP_RESAMPLES`] resamples, seed [`BOOTSTRAP_SEED`]); `None` without such a
    /// pair. It says whether these runs settle the comparison of the means (the interval
    /// excludes 0) or not (it holds 0); the verdict itself compares the medians and means as
    /// measured.
    pub mean_difference_interval_g: Option<(f64, f64)>,
}

/// Resamples of [`RobotGoal::mean_difference_interval_g`].
pub const BOOTSTRAP_RESAMPLES: usize = 100_000;
/// Seed of [`RobotGoal::mean_difference_interval_g`]'s resampling.
pub const BOOTSTRAP_SEED: u64 = 1;

impl RobotGoal {
    /// Measures `efficient` against `paper`: runs of the same session seeds, run `i` of
    /// each with the same one.
    pub fn measure(paper: &[PanelRun], efficient: &[PanelRun]) -> Self {
        let paper_trials = paper.iter().map(|r| r.trials.len()).max().unwrap_or(0);
        let third = paper_trials / 3;
        let per_paper: Vec<Option<f64>> = paper.iter().map(|r| r.last_true_test_within(usize::MAX)).collect();
        let per_efficient: Vec<Option<f64>> = efficient.iter().map(|r| r.last_true_test_within(third)).collect();
        let finals: Vec<f64> = per_paper.iter().flatten().copied().collect();
        let within: Vec<f64> = per_efficient.iter().flatten().copied().collect();
        let pairs: Vec<(f64, f64)> =
            per_paper.iter().zip(&per_efficient).filter_map(|(p, e)| Some(((*p)?, (*e)?))).collect();
        Self {
            paper_trials,
            third,
            paper_final_g: super::summary::median_and_mean(&finals),
            efficient_g: super::summary::median_and_mean(&within),
            paper_missing: paper.len() - finals.len(),
            efficient_missing: efficient.len() - within.len(),
            mean_difference_interval_g: super::summary::bootstrap_paired_mean_difference(
                &pairs,
                BOOTSTRAP_RESAMPLES,
                BOOTSTRAP_SEED,
            ),
        }
    }

    /// Whether the goal is met: no run without a test, and the median and the mean at or
    /// below the paper's learner's (a NaN never compares as met).
    pub fn met(&self) -> bool {
        self.efficient_missing == 0
            && self.efficient_g.0 <= self.paper_final_g.0
            && self.efficient_g.1 <= self.paper_final_g.1
    }

    /// The verdict in words, with the numbers it rests on, then the difference of the means
    /// with its paired bootstrap interval and whether it holds 0 (these runs do not settle
    /// the comparison of the means) or excludes it.
    pub fn sentence(&self) -> String {
        let missing = |n: usize| if n > 0 { format!("; runs without a test poured: {n}") } else { String::new() };
        let spread = match self.mean_difference_interval_g {
            Some((lo, hi)) => format!(
                "; B's mean less A's {:+.1} g, 95 % paired bootstrap interval over runs [{lo:+.1}, {hi:+.1}] g: {}",
                self.efficient_g.1 - self.paper_final_g.1,
                if lo <= 0.0 && 0.0 <= hi { "holds 0, not settled by these runs" } else { "excludes 0" }
            ),
            None => String::new(),
        };
        format!(
            "the goal (B's true cost within a third of A's {} trials, {}, at or below A's final, median and mean): {} — \
             B {:.1} g (mean {:.1} g{}), A {:.1} g (mean {:.1} g{}){spread}",
            self.paper_trials,
            self.third,
            if self.met() { "met" } else { "missed" },
            self.efficient_g.0,
            self.efficient_g.1,
            missing(self.efficient_missing),
            self.paper_final_g.0,
            self.paper_final_g.1,
            missing(self.paper_missing),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// As the paper ran them, a flagged reading is rejected without a re-read, so the
    /// scale's false readings leave gaps in the figures (fig6 with seed 1: 3 of 54 trials).
    #[test]
    fn a_flagged_reading_is_a_gap_without_a_re_read() {
        let run = run_panel(&fig6()[0], 1).unwrap();
        let gaps: Vec<&SessionTrial> = run.trials.iter().filter(|t| is_gap(t)).collect();
        assert_eq!(gaps.len(), 3, "gaps in fig6 A, seed 1");
        for t in gaps {
            assert_eq!(t.status, TrialStatus::Rejected, "trial {}", t.index);
            assert_eq!(t.readings.len(), 1, "trial {}: one reading, not re-read", t.index);
            assert!(!t.readings[0].flags.is_empty(), "trial {}: rejected for a flag", t.index);
            assert_eq!(t.cost_g, None);
        }
    }

    /// The true cost is the simulated pour before the scale: an accepted reading differs
    /// from it by the scale's noise (±10 g, rounded to 0.1 g) and somewhere by more than a
    /// gram; a rejected false zero still has the pour's true cost, not the whole fill.
    #[test]
    fn the_true_cost_is_the_pour_before_the_scale() {
        let panel = &fig6()[0];
        let (fill_g, noise_g) = (panel.stages[0].fill_g, panel.stages[0].sim.noise_g);
        let run = run_panel(panel, 1).unwrap();
        assert_eq!(run.true_cost_g.len(), run.trials.len());
        let mut off_by_more_than_a_gram = 0;
        for (t, truth) in run.trials.iter().zip(&run.true_cost_g) {
            let truth = truth.unwrap_or_else(|| panic!("trial {}: a reading was taken", t.index));
            match t.cost_g {
                Some(read) => {
                    assert!((read - truth).abs() <= noise_g + 0.05, "trial {}: read {read}, truly {truth}", t.index);
                    off_by_more_than_a_gram += usize::from((read - truth).abs() > 1.0);
                }
                None => assert!(
                    truth < fill_g - 10.0,
                    "trial {}: a false zero, the glass truly held {} g",
                    t.index,
                    fill_g - truth
                ),
            }
        }
        assert!(off_by_more_than_a_gram > 10, "the noise reaches the readings ({off_by_more_than_a_gram} trials)");
    }

    /// The goal's arithmetic by hand: a third of the paper's trials, the last test within
    /// it (not one just after), median and mean both at or below the paper's final, a run
    /// without a test missing, readings kept apart from the truth.
    #[test]
    fn the_robot_goal_compares_the_last_tests_true_cost() {
        use crate::learn::schedule::Stage;
        // one trial per entry: (a test?, its true cost); the scale reads 1 g more
        let run = |trials: &[(bool, f64)]| PanelRun {
            trials: trials
                .iter()
                .map(|(test, c)| SessionTrial {
                    stage: Some(if *test { Stage::Test } else { Stage::Explore(0) }),
                    cost_g: Some(c + 1.0),
                    status: TrialStatus::Accepted,
                    ..SessionTrial::default()
                })
                .collect(),
            stage_lengths: vec![trials.len()],
            true_cost_g: trials.iter().map(|(_, c)| Some(*c)).collect(),
        };
        let (x, t) = (false, true);
        let paper = [run(&[(x, 9.0), (t, 9.0), (x, 9.0), (t, 9.0), (x, 9.0), (t, 2.0)]), run(&[(x, 9.0), (t, 4.0)])];
        // within 6 / 3 = 2 trials the efficient runs' last tests cost 1 and 3 g; the tests
        // at trial 3 (0 g) come after the third
        let efficient = [run(&[(x, 50.0), (t, 1.0), (t, 0.0)]), run(&[(x, 50.0), (t, 3.0), (t, 0.0)])];
        let g = RobotGoal::measure(&paper, &efficient);
        assert_eq!((g.paper_trials, g.third), (6, 2));
        assert_eq!((g.paper_final_g, g.efficient_g), ((3.0, 3.0), (2.0, 2.0)));
        assert_eq!((g.paper_missing, g.efficient_missing), (0, 0));
        assert!(g.met(), "{}", g.sentence());
        assert_eq!(efficient[0].last_read_test_within(2), Some(2.0), "the reading, not the truth");
        assert_eq!(efficient[0].last_true_test_within(3), Some(0.0));
        assert_eq!(efficient[1].trials_to_true_test_at_most(2.0), Some(3), "the test at trial 3 costs 0 g");
        assert_eq!(paper[1].trials_to_true_test_at_most(2.0), None);
        // a mean above the paper's misses it, though the median is below
        let worse = [run(&[(x, 50.0), (t, 0.0)]), run(&[(x, 50.0), (t, 0.5)]), run(&[(x, 50.0), (t, 20.0)])];
        let g = RobotGoal::measure(&paper, &worse);
        assert!(g.efficient_g.0 < g.paper_final_g.0 && !g.met(), "{}", g.sentence());
        // a run with no test by then misses it, and an empty set has no mean
        let late = [run(&[(x, 0.0), (t, 0.0)]), run(&[(x, 0.0), (x, 0.0), (t, 0.0)])];
        let g = RobotGoal::measure(&paper, &late);
        assert_eq!(g.efficient_missing, 1);
        assert!(!g.met() && g.sentence().contains("runs without a test poured: 1"), "{}", g.sentence());
        let none = RobotGoal::measure(&paper, &[run(&[(x, 0.0), (x, 0.0)])]);
        assert!(none.efficient_g.1.is_nan() && !none.met(), "{}", none.sentence());
        assert_eq!(none.mean_difference_interval_g, None);
        // the means' difference with its paired bootstrap interval, run i with run i: against
        // the paper's 2 and 4 g, runs at 0 and 20 g differ by −2 and +16 g, so a resample's
        // mean is −2, +7 or +16 g (probabilities ¼, ½, ¼) and the interval [−2, +16] holds 0;
        // runs at 50 g differ by +48 and +46 g: [+46, +48], which excludes it
        let mixed = [run(&[(x, 50.0), (t, 0.0)]), run(&[(x, 50.0), (t, 20.0)])];
        let g = RobotGoal::measure(&paper, &mixed);
        assert_eq!(g.mean_difference_interval_g, Some((-2.0, 16.0)));
        let tail = "B's mean less A's +7.0 g, 95 % paired bootstrap interval over runs [-2.0, +16.0] g: holds 0, \
                    not settled by these runs";
        assert!(g.sentence().ends_with(tail), "{}", g.sentence());
        let far = [run(&[(t, 50.0)]), run(&[(t, 50.0)])];
        let g = RobotGoal::measure(&paper, &far);
        assert_eq!(g.mean_difference_interval_g, Some((46.0, 48.0)));
        assert!(
            g.sentence().ends_with("+47.0 g, 95 % paired bootstrap interval over runs [+46.0, +48.0] g: excludes 0"),
            "{}",
            g.sentence()
        );
    }
}
