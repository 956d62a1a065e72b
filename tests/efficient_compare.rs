//! The README's "Fewer pours" figures, pinned: `pourlab experiment compare --runs 20
//! --seed 1` for the paper's PI² and for PI²-CMA — final median test cost, trials to a
//! test cost ≤ 0.1 and runs reaching it — against the goal (median ≤ 24, 20 of 20 runs),
//! which the median meets and the runs miss.

use pourlab::experiments::learning::{self, RunResult};
use pourlab::experiments::summary;

const RUNS: u64 = 20;
const SEED: u64 = 1;

fn method(name: &str) -> Vec<RunResult> {
    method_with_seed(name, SEED)
}

fn method_with_seed(name: &str, seed: u64) -> Vec<RunResult> {
    let (_, cfg) = learning::efficient_methods().into_iter().find(|(n, _)| *n == name).expect("a compare row");
    (0..RUNS).map(|r| learning::run(&cfg, seed, r).unwrap()).collect()
}

fn figures(runs: &[RunResult]) -> (f64, Option<f64>, usize) {
    let last: Vec<f64> = runs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
    let (reach, reached) = summary::reach_over_runs(runs, 0.1);
    (summary::quartiles(&last).1, reach, reached)
}

#[test]
fn pi2_cma_halves_the_final_cost_and_reaches_it_in_two_thirds_of_the_trials() {
    let (paper_final, paper_reach, paper_runs) = figures(&method("pi2"));
    let (final_cost, reach, runs) = figures(&method(learning::EFFICIENT));
    assert_eq!((format!("{paper_final:.3}"), paper_reach, paper_runs), ("0.086".into(), Some(36.0), 15));
    // the goal (median ≤ 24, 20 of 20): the median is met, the runs are not
    assert_eq!((format!("{final_cost:.3}"), reach, runs), ("0.034".into(), Some(24.0), 18));
}

#[test]
fn the_ablations_are_what_the_readme_says() {
    let rows = [
        ("pi2-cma, no adaptation", "0.026", Some(32.0), 18),
        ("pi2-cma, no reuse", "0.042", Some(28.0), 19),
        ("pi2-cma, neither", "0.052", Some(32.0), 19),
        ("pibb-cma", "0.040", Some(44.0), 13),
        ("pi2-cma, goal by cma", "0.027", Some(44.0), 16),
    ];
    for (name, final_cost, reach, runs) in rows {
        let (f, m, n) = figures(&method(name));
        assert_eq!((format!("{f:.3}").as_str(), m, n), (final_cost, reach, runs), "{name}");
    }
}

/// One seed's figures: the final test cost's quartiles, and the trials to 0.1 with the runs
/// reaching it.
type SeedFigures = ((f64, f64, f64), (Option<f64>, usize));

/// The README's held-out table (`cargo run --release --example learner_seeds`): the
/// trials to 0.1 on seeds 2–5 and the final cost, which is lower than PI²'s on every seed.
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
    assert_eq!(reach(&cma), [(Some(32.0), 19), (Some(32.0), 17), (Some(32.0), 17), (Some(48.0), 14)]);
    assert_eq!(reach(&paper), [(Some(36.0), 15), (Some(32.0), 16), (Some(36.0), 15), (Some(48.0), 15)]);
    for (i, ((c, _), (p, _))) in cma.iter().zip(&paper).enumerate() {
        assert!(c.1 < p.1 && c.2 < p.2, "seed {}: PI²-CMA {c:?} vs PI² {p:?}", i + 2);
    }
}

/// The README's robot table (`pourlab experiment fig7-efficient --runs 20 --seed 1`): after
/// 24 trials PI²-CMA's median test is within the scale's ±10 g of the paper's final one,
/// but its runs are spread five times as far (mean |cost| 25 g against 5 g) — the goal of
/// a third of the trials is not met.
#[test]
fn the_robot_goal_is_missed_as_the_readme_says() {
    use pourlab::experiments::robot::{self, is_gap};
    let per_epoch = |panel: &robot::RobotPanel| -> Vec<(f64, f64)> {
        let mut tests: Vec<Vec<f64>> = Vec::new();
        for r in 0..RUNS {
            let run = robot::run_panel(panel, SEED.wrapping_mul(7919).wrapping_add(r)).unwrap();
            let t: Vec<Option<f64>> = run
                .trials
                .iter()
                .filter(|t| t.stage.map(|s| s.kind()) == Some("test"))
                .map(|t| if is_gap(t) { None } else { t.cost_g })
                .collect();
            for (e, c) in t.iter().enumerate() {
                if tests.len() <= e {
                    tests.push(Vec::new());
                }
                tests[e].extend(c);
            }
        }
        tests
            .iter()
            .map(|c| (summary::quartiles(c).1, c.iter().map(|v| v.abs()).sum::<f64>() / c.len() as f64))
            .collect()
    };
    let panels = robot::fig7_efficient();
    let (paper, cma) = (per_epoch(&panels[0]), per_epoch(&panels[1]));
    let r = |v: f64| v.round();
    assert_eq!((r(paper[8].0), r(paper[8].1)), (-2.0, 5.0), "the paper's learner at the end");
    assert_eq!((r(cma[2].0), r(cma[2].1)), (4.0, 25.0), "PI²-CMA after 24 trials");
    assert!((cma[2].0 - paper[8].0).abs() <= 10.0, "medians within the scale's noise");
    assert!(cma[2].1 > 2.0 * paper[8].1, "but the runs are spread far wider");
}
