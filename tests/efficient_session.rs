//! A robot session with the sample-efficient learner (PI²-CMA) is a session like any
//! other: selected in the configuration file (strictly), it learns with PI²-CMA, and a
//! recorded file resumes from any autosave and replays to the same learner, bit for bit.

use pourlab::experiments::learning;
use pourlab::learn::pi2_cma::Pi2CmaConfig;
use pourlab::learn::schedule::{AnyShapeLearner, RestartFromBest, ShapeConfig, Stage};
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::file::SessionFile;
use pourlab::session::machine::{Session, State};
use pourlab::session::replay::Timeline;
use pourlab::session::sim::Harness;

const SHIPPED: &str = include_str!("../sessions/sim-robot-pi2-cma.ron");
const PAPER: &str = include_str!("../sessions/sim-robot.ron");

fn config() -> SessionConfig {
    let mut cfg: SessionConfig = ron::from_str(SHIPPED).unwrap();
    cfg.policy = Policy::headless();
    cfg.schedule.epochs = 2;
    cfg.seed = 15;
    cfg.sim.false_zero_one_in = 5; // flagged readings and re-reads
    cfg.sim.robot_fault_trials = vec![5];
    cfg.sim.scale_timeout_trials = vec![9];
    cfg
}

fn run_to_end(session: Session) -> Harness<'static> {
    let h = Harness::headless_to_end(session).unwrap();
    assert_eq!(h.session.state(), State::Finished);
    h
}

#[test]
fn the_shipped_configuration_is_the_robot_one_with_pi2_cma() {
    let efficient: SessionConfig = ron::from_str(SHIPPED).unwrap();
    let mut paper: SessionConfig = ron::from_str(PAPER).unwrap();
    assert_eq!(efficient.schedule.shape, ShapeConfig::Pi2Cma(Pi2CmaConfig::mirrored_pairs()));
    assert_eq!(efficient.schedule.restart, RestartFromBest::WeightsAndFinalGoal);
    paper.schedule = learning::efficient(paper.schedule);
    paper.name = efficient.name.clone();
    assert_eq!(paper, efficient, "only the learner (and the name) differ from sessions/sim-robot.ron");
    efficient.validate().unwrap();
    // strict: a misspelt or out-of-range learner setting is an error, not a default
    let typo = SHIPPED.replace("adapt_rate: 0.6", "adapt_rat: 0.6");
    assert!(ron::from_str::<SessionConfig>(&typo).unwrap_err().to_string().contains("adapt_rat"));
    let mut bad = efficient.clone();
    bad.schedule.shape = ShapeConfig::Pi2Cma(Pi2CmaConfig { sigma_min: 0.0, ..Pi2CmaConfig::default() });
    let Err(e) = Session::new(bad) else { panic!("σ_min = 0 is refused") };
    let e = e.to_string();
    assert!(e.contains("sigma_min"), "{e}");
}

#[test]
fn a_pi2_cma_session_learns_with_pi2_cma_and_resumes_bit_exactly() {
    let full = run_to_end(Session::new(config()).unwrap());
    let learners = full.session.schedule().shape_learners();
    assert!(matches!(learners[0].1, AnyShapeLearner::Pi2Cma(_)));
    let AnyShapeLearner::Pi2Cma(l) = &learners[0].1 else { unreachable!("checked above") };
    assert!(l.sigmas().iter().any(|s| *s != 52.0), "σ adapted: {:?}", l.sigmas());
    // the restart from the best test took effect: epoch 1's test was worse than epoch 0's,
    // so the session ends with epoch 0's weights
    let tests = full.session.schedule().epoch_tests();
    assert!(tests[1] > tests[0], "the premise: the second test spilt more ({tests:?})");
    let Some(best) = full.session.schedule().best_test() else { panic!("the best test is kept") };
    assert_eq!(full.session.schedule().weights()[2], best.weights[2]);
    assert_eq!(l.memory().len(), 1, "the best rollout is kept for reuse");
    assert!(full.session.trials().iter().any(|t| t.readings.len() > 1), "re-reads happened");
    assert!(full.session.trials().iter().any(|t| !t.faults.is_empty()), "a fault happened");
    // the tilt check refused a mirror (the second of a pair) and it was drawn again: the
    // resumes and the replay below regenerate it exactly
    let refused_mirror = |t: &&pourlab::session::record::SessionTrial| {
        matches!(t.stage, Some(Stage::Explore(k)) if k % 2 == 1) && t.tilt_attempts.len() > 1
    };
    assert!(full.session.trials().iter().any(|t| refused_mirror(&t)), "a refused mirror was drawn again");
    // sequential selection ended an epoch's exploration early: the resumes and the
    // replay below make the same decision again
    let explorations_of = |e: usize| {
        full.session.trials().iter().filter(|t| t.epoch == e && matches!(t.stage, Some(Stage::Explore(_)))).count()
    };
    assert!(
        (0..2).any(|e| explorations_of(e) < 6),
        "an epoch ended early: {} and {}",
        explorations_of(0),
        explorations_of(1)
    );
    // another learner, the same seed: another session
    let mut paper = config();
    paper.schedule.shape = ron::from_str::<SessionConfig>(PAPER).unwrap().schedule.shape;
    assert_ne!(run_to_end(Session::new(paper).unwrap()).session.digest(), full.session.digest());
    // resume from every third autosave, through the text on disk
    let digest = full.session.digest();
    assert!(full.saves.len() > 10, "{} saves", full.saves.len());
    for (_, file) in full.saves.iter().step_by(3) {
        let text = file.to_ron().unwrap();
        let resumed = run_to_end(SessionFile::from_ron(&text).unwrap().restore().unwrap());
        assert_eq!(resumed.session.digest(), digest, "resumed after {} trials diverged", file.record.trials.len());
        // the same trials and readings (the clock of a resumed session runs on from its save)
        let grams = |h: &Harness<'_>| h.session.trials().iter().map(|t| (t.index, t.accepted_g)).collect::<Vec<_>>();
        assert_eq!(grams(&resumed), grams(&full));
    }
    // replay: the finished file's timeline ends at the live learner
    let file = SessionFile::from_ron(&full.session.to_file(0.0).to_ron().unwrap()).unwrap();
    let tl = Timeline::new(file).unwrap();
    let last = tl.view(usize::MAX).unwrap();
    assert_eq!(last.costs.len(), full.session.trials().iter().filter(|t| t.stage.is_some()).count());
    assert_eq!(last.learner.weights, full.session.schedule().weights());
}

/// A configuration written before mirroring existed (`trials: 7`, no `mirrored` field)
/// explores as it did then: every exploration is a new draw, none the negation of the one
/// before; the shipped file's pairs are mirrored.
#[test]
fn a_file_without_mirrored_explores_unmirrored_and_the_shipped_one_in_pairs() {
    use pourlab::learn::Perturbation;
    use pourlab::learn::schedule::{Schedule, TrialOutcome};
    use pourlab::task::Evaluator;
    let old_text = SHIPPED.replace("   mirrored: true,\n", "").replace("   trials: 6,\n", "   trials: 7,\n");
    assert_ne!(old_text, SHIPPED, "the shipped file spells both fields");
    let explorations = |text: &str| -> Vec<Vec<f64>> {
        let cfg: SessionConfig = ron::from_str(text).unwrap();
        let mut s = Schedule::new(cfg.schedule, 3, 0).unwrap();
        let mut ev = Evaluator::new(&s.config().task).unwrap();
        let mut noise = Vec::new();
        while let Some(plan) = s.plan() {
            let plan = plan.clone();
            if plan.epoch > 0 {
                break;
            }
            if let (Stage::Explore(_), Perturbation::LeadingKernel(e)) = (plan.stage, &plan.perturbation[2]) {
                noise.push(e.clone());
            }
            ev.evaluate(&plan.shape()).unwrap();
            s.report(Some(&TrialOutcome::new(ev.cost().clone(), ev.pour().total_target()))).unwrap();
        }
        noise
    };
    let negated = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| *x == -*y);
    let old = explorations(&old_text);
    assert_eq!(old.len(), 7);
    assert!(old.windows(2).all(|w| !negated(&w[0], &w[1])), "no exploration mirrors the one before");
    let shipped = explorations(SHIPPED);
    assert_eq!(shipped.len(), 6);
    assert!(shipped.chunks(2).all(|p| negated(&p[0], &p[1])), "the shipped learner explores in pairs");
}

/// The view's "current goal" is where goal exploration stands: shown while goals are
/// learned, gone once goal learning has ended, when every trial runs at the best goal
/// (with the restart, the best test's) — the view does not show a goal no trial will try.
#[test]
fn the_current_goal_is_shown_only_while_goals_are_learned() {
    let mut cfg = config();
    cfg.schedule.goal_epochs = 1;
    let mut h = Harness::new(Session::new(cfg).unwrap(), pourlab::session::sim::headless_operator());
    h.feed(pourlab::session::protocol::Event::Operator(pourlab::session::protocol::OperatorEvent::Start)).unwrap();
    assert!(h.run_until(|s| !s.trials().is_empty()));
    let during = h.session.view().learner;
    assert!(h.session.schedule().goal_learning_active());
    assert_eq!(during.current_goal.as_deref(), h.session.schedule().vfa().map(|v| v.current()));
    assert!(h.run_until(|s| s.schedule().epoch() >= 1));
    h.run(usize::MAX);
    assert_eq!(h.session.state(), State::Finished);
    let after = h.session.view().learner;
    assert!(!h.session.schedule().goal_learning_active());
    assert_eq!(after.current_goal, None);
    // the trials after goal learning ran at the goal the view calls best
    let last = h.session.trials().last().unwrap();
    assert_eq!(last.goal, after.best_goal);
}

/// The goal by the GP model in a robot session: its goals are the model's (the next one
/// shown while goals are learned), and a recorded file resumes from any autosave and
/// replays to the same learner, bit for bit, faults and re-reads included.
#[test]
fn a_session_with_the_goal_by_gp_resumes_and_replays_bit_exactly() {
    use pourlab::learn::gp_goal::GpGoalConfig;
    use pourlab::learn::schedule::GoalLearning;
    let mut cfg = config();
    cfg.schedule.goal_learning = GoalLearning::Gp(GpGoalConfig::default());
    let text = ron::to_string(&cfg).unwrap();
    assert!(text.contains("goal_learning:Gp("), "the file says which goal learner ran");
    let cfg: SessionConfig = ron::from_str(&text).unwrap();
    let full = run_to_end(Session::new(cfg.clone()).unwrap());
    let model = full.session.schedule().goal_model().expect("the GP model learns the goal");
    assert!(full.session.schedule().vfa().is_none());
    // every exploration whose reading was accepted, and nothing else (no test trial)
    let read =
        full.session.schedule().history().iter().filter(|r| matches!(r.stage, Stage::Explore(_)) && r.reward.is_some());
    assert_eq!(model.observations().len(), read.count());
    // the 2 epochs are within its goal epochs: the view shows the model's next goal
    assert!(full.session.schedule().goal_learning_active());
    assert_eq!(full.session.view().learner.current_goal, Some(model.current().to_vec()));
    let goals: std::collections::BTreeSet<String> =
        full.session.trials().iter().map(|t| format!("{:.4} {:.4}", t.goal[0], t.goal[1])).collect();
    assert!(goals.len() > 3, "the model moved the goal: {goals:?}");
    // another goal learner, the same seed: another session
    let mut vfa = cfg.clone();
    vfa.schedule.goal_learning = GoalLearning::Vfa;
    assert_ne!(run_to_end(Session::new(vfa).unwrap()).session.digest(), full.session.digest());
    let digest = full.session.digest();
    for (_, file) in full.saves.iter().step_by(3) {
        let resumed = run_to_end(SessionFile::from_ron(&file.to_ron().unwrap()).unwrap().restore().unwrap());
        assert_eq!(resumed.session.digest(), digest, "resumed after {} trials diverged", file.record.trials.len());
        assert_eq!(resumed.session.schedule().goal_model(), Some(model));
    }
    let file = SessionFile::from_ron(&full.session.to_file(0.0).to_ron().unwrap()).unwrap();
    let last = Timeline::new(file).unwrap().view(usize::MAX).unwrap();
    assert_eq!(last.learner.weights, full.session.schedule().weights());
    assert_eq!(last.learner.best_goal, full.session.schedule().best_goal());
}
