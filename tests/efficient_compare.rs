//! The README's "Fewer pours" figures, pinned: `pourlab experiment compare --runs 20
//! --seed 1` for the paper's PI² and for the sample-efficient learner (PI²-CMA with
//! mirrored sampling, its goal learning, restart and sequential selection) — final median test cost, trials to a
//! test cost ≤ 0.1 and runs reaching it — against the goal (median ≤ 24, 20 of 20 runs),
//! which the efficient learner meets on seed 1 (22.5, 20 of 20) and on one of the four
//! held-out seeds.

use pourlab::experiments::learning::{self, RunResult};
use pourlab::experiments::robot::{self, PanelRun, RobotGoal, RobotPanel};
use pourlab::experiments::summary;

const RUNS: u64 = 20;
const SEED: u64 = 1;

fn method(name: &str) -> Vec<RunResult> {
    method_with_seed(name, SEED)
}

fn method_with_seed(name: &str, seed: u64) -> Vec<RunResult> {
    let cfg = compare_row(name);
    (0..RUNS).map(|r| learning::run(&cfg, seed, r).unwrap()).collect()
}

fn figures(runs: &[RunResult]) -> (f64, Option<f64>, usize) {
    let last: Vec<f64> = runs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
    let (reach, reached) = summary::reach_over_runs(runs, 0.1);
    (summary::quartiles(&last).1, reach, reached)
}

fn compare_row(name: &str) -> pourlab::learn::schedule::ScheduleConfig {
    learning::efficient_methods().into_iter().find(|(n, _)| *n == name).expect("a compare row").1
}

/// `panel`'s runs on every session seed of `seeds`, 20 each, seeded as the robot figure.
fn robot_runs(panel: &RobotPanel, seeds: &[u64]) -> Vec<PanelRun> {
    seeds
        .iter()
        .flat_map(|s| (0..RUNS).map(move |r| (*s, r)))
        .map(|(s, r)| robot::run_panel(panel, s.wrapping_mul(7919).wrapping_add(r)).unwrap())
        .collect()
}

/// (median, mean, runs above 15 g) of the true cost of each run's last test poured within
/// `trials`, to a tenth of a gram.
fn true_figures(runs: &[PanelRun], trials: usize) -> (f64, f64, usize) {
    let c: Vec<f64> = runs.iter().filter_map(|r| r.last_true_test_within(trials)).collect();
    let tenths = |v: f64| (v * 10.0).round() / 10.0;
    let (median, mean) = summary::median_and_mean(&c);
    (tenths(median), tenths(mean), c.iter().filter(|v| **v > 15.0).count())
}

/// fig7-efficient's B changed as `change` says.
fn efficient_robot_panel(change: impl FnOnce(&mut pourlab::learn::schedule::ScheduleConfig)) -> RobotPanel {
    let mut panel = robot::fig7_efficient()[1].clone();
    change(&mut panel.stages[0].schedule);
    panel
}

/// B with the papers' goal learning (RAS Table 1's VFA for 6 epochs; `papers_goal=1`).
fn with_papers_goal() -> RobotPanel {
    efficient_robot_panel(|s| {
        s.vfa = pourlab::learn::vfa::VfaConfig::default();
        s.goal_epochs = 6;
    })
}

/// B's shape alone at a goal given by hand, `(y, z)` m (`fixed_goal_y/z`).
fn shape_alone_at(goal: [f64; 2]) -> RobotPanel {
    efficient_robot_panel(|s| {
        s.mode = pourlab::learn::schedule::Mode::ShapeOnly;
        s.task.initial_goal[..2].copy_from_slice(&goal);
    })
}

/// B's shape alone at (−0.27, −0.06) m, near the goals the runs' tests use.
fn shape_alone_at_a_good_goal() -> RobotPanel {
    shape_alone_at([-0.27, -0.06])
}

/// B with the goal by CMA of compare's "pi2-cma, goal by cma" row (`goal_cma=0.02`).
fn with_goal_by_cma() -> RobotPanel {
    efficient_robot_panel(|s| s.goal_learning = compare_row("pi2-cma, goal by cma").goal_learning)
}

#[test]
fn pi2_cma_meets_the_goal_on_seed_1() {
    let (paper_final, paper_reach, paper_runs) = figures(&method("pi2"));
    let efficient = method(learning::EFFICIENT);
    let (final_cost, reach, runs) = figures(&efficient);
    assert_eq!((format!("{paper_final:.3}"), paper_reach, paper_runs), ("0.086".into(), Some(36.0), 15));
    assert_eq!((format!("{final_cost:.3}"), reach, runs), ("0.026".into(), Some(22.5), 20));
    // the goal: a median of at most 24 trials to a test cost ≤ 0.1 and 20 of 20 runs; 11
    // runs get there within 24 trials
    let by_24 = efficient.iter().filter(|r| summary::trials_to_reach(r, 0.1).is_some_and(|t| t <= 24)).count();
    assert_eq!(by_24, 11);
    // within the papers' budget of 72 trials; sequential selection ends some epochs early
    assert!(efficient.iter().all(|r| r.trials.len() <= 70));
    assert_eq!(efficient.iter().map(|r| r.trials.len()).min(), Some(58));
}

#[test]
fn the_ablations_are_what_the_readme_says() {
    let rows = [
        ("pi2-cma, no mirroring", "0.040", Some(27.0), 16),
        ("pi2-cma, no sequential selection", "0.018", Some(24.5), 20),
        ("pi2-cma, no adaptation", "0.034", Some(24.0), 18),
        ("pi2-cma, no reuse", "0.038", Some(26.5), 20),
        ("pi2-cma, no restart", "0.033", Some(28.0), 19),
        ("pi2-cma, the papers' goal learning", "0.031", Some(24.0), 14),
        ("pi2 with pi2-cma's goal learning and restart", "0.043", Some(32.0), 19),
        ("pibb-cma", "0.039", Some(40.0), 15),
        ("pi2-cma, goal by cma", "0.030", Some(43.0), 12),
        (learning::GOAL_BY_GP, "0.022", Some(18.0), 20),
    ];
    for (name, final_cost, reach, runs) in rows {
        let (f, m, n) = figures(&method(name));
        assert_eq!((format!("{f:.3}").as_str(), m, n), (final_cost, reach, runs), "{name}");
    }
}

/// One seed's figures: the final test cost's quartiles, and the trials to 0.1 with the runs
/// reaching it.
type SeedFigures = ((f64, f64, f64), (Option<f64>, usize));

/// The README's held-out table (`cargo run --release --example learner_seeds`): on seeds
/// 2–5 the efficient learner needs fewer trials to 0.1 than PI², gets there in more runs
/// (20, 20, 20, 18 against 15 or 16), and ends lower (median and q3) on every seed; the
/// goal (≤ 24 and 20 of 20) is met on seed 2 only.
#[test]
fn held_out_seeds_are_what_the_readme_says() {
    // every learner and seed run once: the final quartiles and the trials to 0.1 of each
    let per_seed = |name: &str| -> Vec<SeedFigures> {
        (2..=5)
            .map(|seed| {
                let runs = method_with_seed(name, seed);
                let last: Vec<f64> = runs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
                let (_, m, n) = figures(&runs);
                (summary::quartiles(&last), (m, n))
            })
            .collect()
    };
    let (cma, paper) = (per_seed(learning::EFFICIENT), per_seed("pi2"));
    let reach = |v: &[SeedFigures]| v.iter().map(|x| x.1).collect::<Vec<_>>();
    assert_eq!(reach(&cma), [(Some(24.0), 20), (Some(26.0), 20), (Some(33.0), 20), (Some(28.0), 18)]);
    assert_eq!(reach(&paper), [(Some(36.0), 15), (Some(32.0), 16), (Some(36.0), 15), (Some(48.0), 15)]);
    for (i, ((c, (cm, cn)), (p, (pm, pn)))) in cma.iter().zip(&paper).enumerate() {
        assert!(c.1 < p.1 && c.2 < p.2, "seed {}: PI²-CMA {c:?} vs PI² {p:?}", i + 2);
        assert!(cm < pm && cn > pn, "seed {}: trials {cm:?} vs {pm:?}, runs {cn} vs {pn}", i + 2);
    }
}

/// The README's robot table (`pourlab experiment fig7-efficient --runs 20 --seed 1`): per
/// run, the efficient learner's last test within a third of the paper's 72 trials (the
/// epochs are 7 trials or, ended early by sequential selection, fewer). As read by the
/// scale, its median (5 g) is within the scale's ±10 g of the paper's final one (−2 g) but
/// above it, and its runs are spread three times as far. In true cost (the grams truly not
/// in the glass, before the scale's noise; every test with a reading) the goal is missed
/// too: a median
/// of 1.8 g against the paper's final 1.1 g, a mean of 11.9 g against 1.7 g (3 of its 20
/// runs above 15 g), and it ends at 1.5 g — it does not reach the paper's final median
/// even in all 70 trials. In the operator's count B is faster to a first good pour: a test
/// truly at most 5 g after 13.5 trials against the paper's 32.
#[test]
fn the_robot_goal_is_missed_as_the_readme_says() {
    let runs = |panel: &RobotPanel| robot_runs(panel, &[SEED]);
    let median_and_spread = |c: &[f64]| {
        (summary::quartiles(c).1.round(), (c.iter().map(|v| v.abs()).sum::<f64>() / c.len() as f64).round())
    };
    // as read: the last test whose reading was accepted
    let last_read = |runs: &[PanelRun], trials: usize| -> Vec<f64> {
        runs.iter().filter_map(|r| r.last_read_test_within(trials)).collect()
    };
    let last_true = true_figures;
    let panels = robot::fig7_efficient();
    let b = &panels[1].stages[0].schedule;
    assert_eq!((b.epochs, b.shape.trials_per_epoch()), (10, 7), "B: 10 epochs of at most 7 trials");
    let (paper, cma) = (runs(&panels[0]), runs(&panels[1]));
    let paper_final = last_read(&paper, 72);
    assert_eq!(median_and_spread(&paper_final), (-2.0, 5.0), "the paper's learner at the end");
    let third = last_read(&cma, 24);
    assert_eq!(third.len(), 20, "every run has a test read within 24 trials");
    assert_eq!(median_and_spread(&third), (5.0, 15.0), "PI²-CMA within 24 trials");
    assert_eq!(median_and_spread(&last_read(&cma, 36)), (0.0, 4.0), "PI²-CMA within 36 trials");
    assert_eq!(median_and_spread(&last_read(&cma, 72)), (0.0, 5.0), "PI²-CMA at the end");
    assert_eq!(median_and_spread(&last_read(&cma, 28)), (6.0, 7.0), "PI²-CMA within 28 trials");
    assert!(
        (median_and_spread(&third).0 - median_and_spread(&paper_final).0).abs() <= 10.0,
        "medians within the scale's noise"
    );
    assert!(median_and_spread(&third).1 > 2.0 * median_and_spread(&paper_final).1, "but three times the spread");
    // the true cost
    assert_eq!(last_true(&paper, 72), (1.1, 1.7, 0), "the paper's learner at the end, truly");
    assert_eq!(last_true(&cma, 24), (1.8, 11.9, 3), "PI²-CMA within 24 trials, truly");
    assert_eq!(last_true(&cma, 28), (2.0, 3.4, 0), "PI²-CMA within 28 trials, truly");
    assert_eq!(last_true(&cma, 36), (2.2, 3.0, 0), "PI²-CMA within 36 trials, truly");
    assert_eq!(last_true(&cma, 72), (1.5, 3.1, 1), "PI²-CMA at the end, truly");
    // the operator's count: every trial until the first test that truly costs at most 5 g
    let to_five = |runs: &[PanelRun]| {
        let n: Vec<f64> =
            runs.iter().map(|r| r.trials_to_true_test_at_most(5.0).map_or(f64::INFINITY, |n| n as f64)).collect();
        (summary::quartiles(&n).1, n.iter().filter(|v| v.is_finite()).count())
    };
    assert_eq!((to_five(&paper), to_five(&cma)), ((32.0, 19), (13.5, 20)), "trials to a test truly ≤ 5 g");
    // the efficient learner with the papers' goal learning
    let p = runs(&with_papers_goal());
    assert_eq!(
        (last_true(&p, 24), last_true(&p, 72)),
        ((1.5, 11.5, 4), (0.9, 2.0, 1)),
        "with the papers' goal learning"
    );
    // no goal learning: the shape alone at a goal given by hand
    assert_eq!(last_true(&runs(&shape_alone_at_a_good_goal()), 24), (0.0, 1.5, 1), "the shape alone at a good goal");
    // the goal by CMA (compare's "pi2-cma, goal by cma" row) meets the robot goal on this
    // seed, where it misses the combined task's (43 trials, 12 of 20 runs)
    let c = runs(&with_goal_by_cma());
    assert_eq!(last_true(&c, 24), (0.0, 0.6, 0), "PI²-CMA with the goal by CMA within 24 trials");
    let with_cma = RobotGoal::measure(&paper, &c);
    assert!(with_cma.met(), "{}", with_cma.sentence());
    let model = figures(&method("pi2-cma, goal by cma"));
    assert_eq!((model.1, model.2), (Some(43.0), 12), "and on the combined task it misses that goal");
    // the verdict `experiment fig7-efficient` prints
    let goal = RobotGoal::measure(&paper, &cma);
    assert_eq!((goal.paper_trials, goal.third, goal.efficient_missing), (72, 24, 0));
    assert!(!goal.met(), "{}", goal.sentence());
    assert!(goal.sentence().contains("missed — B 1.8 g (mean 11.9 g), A 1.1 g (mean 1.7 g)"), "{}", goal.sentence());
    // and these runs settle the mean's miss: its paired bootstrap interval excludes 0
    let tail = "B's mean less A's +10.2 g, 95 % paired bootstrap interval over runs [+1.3, +21.5] g: excludes 0";
    assert!(goal.sentence().ends_with(tail), "{}", goal.sentence());
}

/// The README's "what makes the difference" (`cargo run --release --example learner_seeds
/// -- --ablations`): pooled over the 20 seeds the parameters were chosen (1, 11–19) and
/// checked on (21–30), the runs reaching 0.1 (of 400), the mean of the seeds' median trials
/// to 0.1 and the mean of their median final test costs.
#[test]
fn the_twenty_seed_study_is_what_the_readme_says() {
    const SEEDS: [u64; 20] = [1, 11, 12, 13, 14, 15, 16, 17, 18, 19, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30];
    let pooled = |name: &str| -> (usize, String, String) {
        let (mut reached, mut trials, mut finals) = (0, 0.0, 0.0);
        for seed in SEEDS {
            let runs = method_with_seed(name, seed);
            let (f, m, n) = figures(&runs);
            reached += n;
            trials += m.expect("every seed's median reaches 0.1");
            finals += f;
        }
        (reached, format!("{:.1}", trials / 20.0), format!("{:.3}", finals / 20.0))
    };
    let rows = [
        ("pi2", 302, "42.0", "0.079"),
        (learning::EFFICIENT, 382, "25.3", "0.025"),
        ("pi2-cma, no mirroring", 354, "28.5", "0.030"),
        ("pi2-cma, no sequential selection", 382, "26.1", "0.023"),
        ("pi2-cma, no adaptation", 364, "25.2", "0.031"),
        ("pi2-cma, no reuse", 380, "25.7", "0.046"),
        ("pi2-cma, no restart", 364, "26.6", "0.038"),
        ("pi2-cma, the papers' goal learning", 335, "28.2", "0.025"),
        ("pi2 with pi2-cma's goal learning and restart", 333, "37.8", "0.062"),
        ("pibb-cma", 275, "53.8", "0.041"),
        ("pi2-cma, goal by cma", 305, "34.0", "0.031"),
    ];
    for (name, reached, trials, finals) in rows {
        assert_eq!(pooled(name), (reached, trials.to_string(), finals.to_string()), "{name}");
    }
}

/// The README's true-cost rows on other session seeds (`cargo run --release --example
/// robot_search -- stdin`, seeds 11–19 and, with `SEEDS=2,3,4,5`, the held-out ones; and
/// `papers_goal=1` for the efficient learner with the papers' goal learning,
/// `fixed_goal_y=-0.27,fixed_goal_z=-0.06` for its shape alone at a goal given by hand):
/// per seed set, the paper's learner at the end, the efficient learner within 24 trials
/// and at the end, the same with the papers' goal learning, the shape alone within 24
/// trials, and the efficient learner with the goal by CMA (`goal_cma=0.02`) within 24
/// trials — (median, mean) true cost with the runs above 15 g — and the verdicts.
#[test]
fn the_robot_figures_on_other_seeds_are_what_the_readme_says() {
    let (runs, at) = (robot_runs, true_figures);
    let panels = robot::fig7_efficient();
    let (papers_goal, fixed, by_cma) = (with_papers_goal(), shape_alone_at_a_good_goal(), with_goal_by_cma());
    type Three = (f64, f64, usize);
    type Row = (Three, Three, Three, Three, Three, Three, Three);
    // the row, whether the shipped learner meets the goal, and whether the one with the goal
    // by CMA does, with its runs that poured no test within 24 trials
    let row = |seeds: &[u64]| -> (Row, bool, (bool, usize)) {
        let (a, b, p) = (runs(&panels[0], seeds), runs(&panels[1], seeds), runs(&papers_goal, seeds));
        let c = runs(&by_cma, seeds);
        let (goal, goal_c) = (RobotGoal::measure(&a, &b), RobotGoal::measure(&a, &c));
        (
            (at(&a, 72), at(&b, 24), at(&b, 72), at(&p, 24), at(&p, 72), at(&runs(&fixed, seeds), 24), at(&c, 24)),
            goal.met(),
            (goal_c.met(), goal_c.efficient_missing),
        )
    };
    let tuning: Vec<u64> = (11..20).collect();
    assert_eq!(
        row(&tuning),
        (
            (
                (0.0, 2.7, 4),
                (1.5, 12.5, 30),
                (1.3, 4.2, 12),
                (1.0, 11.3, 29),
                (0.5, 3.0, 6),
                (0.4, 1.3, 3),
                (0.8, 11.3, 34)
            ),
            false,
            (false, 2)
        ),
        "seeds 11–19"
    );
    assert_eq!(
        row(&[2, 3, 4, 5]),
        (
            (
                (0.3, 3.3, 2),
                (1.6, 12.5, 15),
                (1.1, 4.0, 3),
                (0.8, 14.7, 17),
                (0.2, 1.6, 1),
                (0.7, 2.9, 4),
                (0.0, 7.0, 11)
            ),
            false,
            (false, 0)
        ),
        "seeds 2–5"
    );
}

/// The README's "with a goal given by hand at (−0.26, −0.06) m": B's shape alone there
/// (`fixed_goal_y=-0.26,fixed_goal_z=-0.06`; a goal given by hand after looking at the true
/// cost over goals, so a diagnostic, not a learner) meets the robot goal on seed 1, on
/// 11–19 and on the held-out 2–5: (median, mean, runs above 15 g) of the last test's true
/// cost within 24 trials against the paper's learner's at the end.
#[test]
fn with_the_goal_known_the_shape_alone_meets_the_robot_goal() {
    let paper = &robot::fig7_efficient()[0];
    let nearer = shape_alone_at([-0.26, -0.06]);
    let tuning: Vec<u64> = (11..20).collect();
    for (seeds, want_paper, want_nearer) in [
        (&[SEED][..], (1.1, 1.7, 0), (0.0, 0.1, 0)),
        (&tuning[..], (0.0, 2.7, 4), (0.0, 0.4, 1)),
        (&[2, 3, 4, 5][..], (0.3, 3.3, 2), (0.0, 0.8, 1)),
    ] {
        let (a, b) = (robot_runs(paper, seeds), robot_runs(&nearer, seeds));
        assert_eq!((true_figures(&a, 72), true_figures(&b, 24)), (want_paper, want_nearer), "seeds {seeds:?}");
        let goal = RobotGoal::measure(&a, &b);
        assert_eq!(goal.third, 24, "the figures above are within the third the verdict uses");
        assert!(goal.met(), "seeds {seeds:?}: {}", goal.sentence());
    }
}

/// The README's "goal by the GP model" (compare's "pi2-cma, goal by gp" row; on the robot
/// `gp=1,goal_epochs=4`): on seed 1 it meets the combined task's goal (18 trials, 20 of 20
/// runs); on the robot it meets the robot goal on the session seeds it was chosen on
/// (11–19) and misses it on seed 1 and, in the mean, on the held-out 2–5; and on the
/// held-out seeds of the combined task fewer of its runs reach 0.1 than the VFA pick's
/// (59 of 80 against 78).
#[test]
fn the_goal_by_gp_meets_the_combined_goal_on_seed_1_and_the_robot_goal_on_its_tuning_seeds() {
    let (f, m, n) = figures(&method(learning::GOAL_BY_GP));
    assert_eq!((format!("{f:.3}"), m, n), ("0.022".into(), Some(18.0), 20), "the combined task, seed 1");
    let held_out: usize = [2, 3, 4, 5].iter().map(|s| figures(&method_with_seed(learning::GOAL_BY_GP, *s)).2).sum();
    assert_eq!(held_out, 59, "runs of seeds 2–5 reaching 0.1");
    // `experiment fig7-efficient-gp`'s panels
    let panels = robot::fig7_efficient_goal_by_gp();
    let (paper, by_gp) = (&panels[0], &panels[1]);
    assert_eq!(
        by_gp.stages[0].schedule,
        learning::efficient_goal_by_gp(robot::fig7_efficient()[1].stages[0].schedule.clone()),
        "B is fig7-efficient's B with the goal by GP"
    );
    let tuning: Vec<u64> = (11..20).collect();
    // with the 95 % paired bootstrap interval of B's mean less A's: on no seed set do these
    // runs settle the comparison of the means (seed 1's lower end, −0.1 g, only just)
    for (seeds, want_paper, want_gp, met, interval) in [
        (&[SEED][..], (1.1, 1.7, 0), (1.5, 7.0, 1), false, (-0.1, 13.8)),
        (&tuning[..], (0.0, 2.7, 4), (0.0, 1.9, 6), true, (-3.2, 1.1)),
        (&[2, 3, 4, 5][..], (0.3, 3.3, 2), (0.0, 4.1, 8), false, (-4.2, 5.1)),
    ] {
        let (a, g) = (robot_runs(paper, seeds), robot_runs(by_gp, seeds));
        assert_eq!((true_figures(&a, 72), true_figures(&g, 24)), (want_paper, want_gp), "seeds {seeds:?}");
        let goal = RobotGoal::measure(&a, &g);
        assert_eq!((goal.third, goal.met()), (24, met), "seeds {seeds:?}: {}", goal.sentence());
        let tenths = |v: f64| (v * 10.0).round() / 10.0;
        let got = goal.mean_difference_interval_g.map(|(lo, hi)| (tenths(lo), tenths(hi)));
        assert_eq!(got, Some(interval), "seeds {seeds:?}: {}", goal.sentence());
        assert!(goal.sentence().ends_with("holds 0, not settled by these runs"), "{}", goal.sentence());
    }
}
